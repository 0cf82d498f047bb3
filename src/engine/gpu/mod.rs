//! The GPU engine: the CPU reference's `rollout_trial` in WGSL (`shaders/common.wgsl` +
//! `shaders/rollout.wgsl`), one invocation per arm and trial, f32 throughout.
//!
//! What lives where (`docs/gpu.md`):
//! - on the GPU, per chunk of arms: the arms' setups (written once), the trial inputs (written
//!   before each trial), the per-arm state (plant state, metric accumulators, status; it persists
//!   between segments and trials) and the stored command `v_{j−1}(t_n)` (S × 2 f32 per arm,
//!   updated in place by the shader and never copied to the host);
//! - on the host: the jobs (initial states and rectifying vectors, drawn exactly as for the CPU
//!   engine) and, after each trial, the read-back per-arm state, from which `metric_finish`
//!   makes the metrics.
//!
//! Arms are split into chunks whose buffers each fit one storage binding; several chunks (up to
//! [`MEMORY_BUDGET`] bytes of stored command) run together, each with its own bind group, and each
//! trial is split into segments of control steps so that no submission runs long.
//!
//! The files: `adapter.rs` (errors, adapter choice, limits, device), `pipeline.rs` (the shader,
//! its bind group layout and pipelines), `run.rs` (a batch's groups, buffers, segments and
//! readback), `types.rs` (the structs shared with the WGSL); this file holds the engine itself.

mod adapter;
mod pipeline;
mod run;
pub mod types;

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

pub use self::adapter::{adapter_json, adapters, choose_adapter, instance, GpuError};
pub use self::adapter::{command_layout, default_arms_per_invocation};
pub use self::pipeline::{PipelineKey, SHADER_COMMON, SHADER_ROLLOUT};
pub use self::run::finish;

use self::types::*;
use super::{ArmOutcomes, Engine};
use crate::engine::progress::Progress;
use crate::physics::rollout::SimParams;
use crate::setup::plan::ArmJob;

/// Bytes of stored command held on the GPU at once (several chunks run together up to this).
pub const MEMORY_BUDGET: u64 = 2 << 30;
/// Arm-steps per submission at most (all chunks of a group together), so that no submission
/// runs long enough for a desktop driver's watchdog (about 2 s) even on a slow adapter.
pub const SUBMIT_ARM_STEPS: u64 = 1 << 24;
/// Loop iterations one invocation may run in a dispatch, counted over nested loops. llvmpipe
/// (lavapipe) ends any shader loop after 65,535 iterations (gallivm's loop limiter) and the
/// count includes inner loops: a longer segment silently stops early. Half of it, for margin.
pub const LOOP_ITERATIONS: u64 = 1 << 15;

/// The most control steps one segment may run, counting for each step one iteration of the
/// step loop and `substeps` of the RK4 loop per arm of the invocation (see
/// [`LOOP_ITERATIONS`]); an upper bound, since the step loop runs two steps per iteration and
/// the RK4 loop, with its trip count a pipeline constant, may be unrolled.
pub fn max_segment_steps(substeps: u32, arms_per_invocation: u32) -> u32 {
    let per_step = 1 + arms_per_invocation as u64 * substeps as u64;
    (LOOP_ITERATIONS / per_step).max(1) as u32
}

/// A segment length that keeps every segment's first step even (the shader handles two steps
/// per stored element, `stored` in `shaders/rollout.wgsl`): `len` rounded down to an even
/// number (at least 2), or the whole trial if `len` covers it.
pub fn even_segment(len: u32, steps: u32) -> u32 {
    if len >= steps {
        steps
    } else {
        (len & !1).max(2)
    }
}

/// The GPU engine: one device, one shader module, one pipeline per [`PipelineKey`] in use.
pub struct GpuEngine {
    device: wgpu::Device,
    queue: wgpu::Queue,
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    pipelines: HashMap<PipelineKey, wgpu::ComputePipeline>,
    layout: wgpu::BindGroupLayout,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    /// Arms per chunk, when forced (`--chunk-arms`).
    chunk_arms: Option<u64>,
    /// Errors reported outside an error scope (a lost device, an internal error).
    errors: Arc<Mutex<Vec<String>>>,
    /// With `--backend auto`: run on the CPU engine after a GPU failure instead of failing.
    fallback: bool,
    /// Set once the engine fell back to the CPU.
    fell_back: Option<String>,
    /// Arms run on the GPU so far (for the fallback note).
    arms_on_gpu: u64,
    /// Layout of the stored command: arm-major on a CPU adapter, step-major on a GPU.
    cmd_layout: CommandLayout,
    /// Control steps per segment, when forced (tests); otherwise from [`SUBMIT_ARM_STEPS`].
    segment_steps: Option<u32>,
    /// 1, or 2 on a CPU adapter (`PAIR` in `shaders/rollout.wgsl`).
    arms_per_invocation: u32,
}

impl GpuEngine {
    /// Opens the adapter chosen by [`choose_adapter`], with its own limits for buffer sizes.
    /// `fallback`: run on the CPU engine if the GPU fails later (`--backend auto`).
    pub fn new(chunk_arms: Option<u64>, fallback: bool) -> Result<GpuEngine, GpuError> {
        if chunk_arms == Some(0) {
            return Err(GpuError::Chunk(0, "must be at least 1".into()));
        }
        let inst = instance();
        let adapter = choose_adapter(&inst)?;
        let info = adapter.get_info();
        let al = adapter.limits();
        adapter::check_limits(&info.name, &al)?;
        let (device, queue) = adapter::open_device(&adapter, &al, &info.name)?;
        let errors = adapter::error_sink(&device);
        let shader = pipeline::compile_shader(&device, &info.name)?;
        let limits = device.limits();
        let cmd_layout = command_layout(&info);
        let arms_per_invocation = default_arms_per_invocation();
        let mut eng = GpuEngine {
            device,
            queue,
            module: shader.module,
            pipeline_layout: shader.pipeline_layout,
            pipelines: HashMap::new(),
            layout: shader.layout,
            info,
            limits,
            chunk_arms,
            errors,
            fallback,
            fell_back: None,
            arms_on_gpu: 0,
            cmd_layout,
            segment_steps: None,
            arms_per_invocation,
        };
        // Compile the paper's pipeline now, so that a shader problem shows at startup.
        eng.pipeline(PipelineKey::startup(arms_per_invocation))?;
        Ok(eng)
    }

    /// The adapter's description.
    pub fn info(&self) -> &wgpu::AdapterInfo {
        &self.info
    }

    /// The device's limits (as requested from the adapter).
    pub fn limits(&self) -> &wgpu::Limits {
        &self.limits
    }

    /// Forces the arms per chunk (`None`: as many as fit one binding). Results do not change.
    pub fn set_chunk_arms(&mut self, n: Option<u64>) {
        self.chunk_arms = n;
    }

    /// Forces the control steps per segment (`None`: from [`SUBMIT_ARM_STEPS`]), rounded down to
    /// an even number of at least 2 ([`even_segment`]). Results do not change.
    pub fn set_segment_steps(&mut self, n: Option<u32>) {
        self.segment_steps = n;
    }

    /// Forces one or two arms per invocation. Results do not change.
    pub fn set_arms_per_invocation(&mut self, n: u32) {
        self.arms_per_invocation = n.clamp(1, 2);
    }

    /// Forces the stored-command layout. Results do not change.
    pub fn set_command_layout(&mut self, l: CommandLayout) {
        self.cmd_layout = l;
    }

    /// The most arms one chunk can hold for `steps` control steps (each binding within the
    /// device's limits), or why none fits.
    pub fn max_chunk_arms(&self, steps: u32) -> Result<u64, GpuError> {
        let l = &self.limits;
        let bind = l.max_storage_buffer_binding_size.min(l.max_buffer_size);
        let per_arm_cmd = command_bytes_per_arm(steps);
        if per_arm_cmd > bind {
            return Err(GpuError::HorizonTooLong {
                steps,
                need: per_arm_cmd,
                have: bind,
            });
        }
        let per_arm = per_arm_cmd
            .max(std::mem::size_of::<GpuArmSetup>() as u64)
            .max(std::mem::size_of::<GpuArmState>() as u64);
        let by_dispatch = l.max_compute_workgroups_per_dimension as u64 * WORKGROUP_SIZE as u64;
        Ok((bind / per_arm).min(by_dispatch).min(u32::MAX as u64 / 2))
    }

    /// The chunk size for `steps` control steps: the forced one (checked) or the largest.
    pub fn chunk_size(&self, steps: u32) -> Result<u64, GpuError> {
        let fit = self.max_chunk_arms(steps)?;
        match self.chunk_arms {
            Some(0) => Err(GpuError::Chunk(0, "must be at least 1".into())),
            Some(n) if n > fit => Err(GpuError::Chunk(
                n,
                format!(
                    "{n} arms × S = {steps} steps do not fit one storage binding of this adapter ({} bytes); at most {fit}",
                    self.limits.max_storage_buffer_binding_size
                ),
            )),
            Some(n) => Ok(n),
            None => Ok(fit),
        }
    }

    fn take_errors(&self) -> Result<(), GpuError> {
        let mut v = self
            .errors
            .lock()
            .map_err(|_| GpuError::Lost("poisoned".into()))?;
        if v.is_empty() {
            Ok(())
        } else {
            let msg = v.join("; ");
            v.clear();
            Err(GpuError::Lost(msg))
        }
    }
}

impl Engine for GpuEngine {
    fn backend(&self) -> &'static str {
        if self.fell_back.is_some() {
            "cpu"
        } else {
            "gpu"
        }
    }

    fn describe(&self) -> String {
        if self.fell_back.is_some() {
            return super::cpu::CpuEngine::default().describe();
        }
        format!(
            "GPU engine (f32, {} via {:?}, {:?})",
            self.info.name, self.info.backend, self.info.device_type
        )
    }

    fn run_batch(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> anyhow::Result<Vec<ArmOutcomes>> {
        if self.fell_back.is_none() {
            match self.run_gpu(sim, jobs, progress) {
                Ok(o) => {
                    self.arms_on_gpu += jobs.len() as u64;
                    return Ok(o);
                }
                Err(e) if self.fallback => {
                    let note = format!(
                        "--backend auto: the GPU engine failed after {} arms ({e}); running the rest on the CPU engine",
                        self.arms_on_gpu
                    );
                    eprintln!("{note}");
                    self.fell_back = Some(note);
                }
                Err(e) => return Err(e.into()),
            }
        }
        super::cpu::CpuEngine::default().run_batch(sim, jobs, progress)
    }

    fn adapter_info(&self) -> Option<serde_json::Value> {
        Some(adapter_json(&self.info, &self.limits))
    }

    fn note(&self) -> Option<String> {
        self.fell_back.clone()
    }
}
