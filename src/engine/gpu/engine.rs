//! The engine itself: [`GpuEngine`], which opens the adapter ([`super::adapter`]), compiles the
//! shader and its pipelines ([`super::pipeline`]), sizes chunks to the device's limits and runs
//! batches ([`super::run`]), and falls back to the CPU engine with `--backend auto`.

use std::sync::{Arc, Mutex};

use super::adapter::default_arms_per_invocation;
use super::adapter::{self, adapter_json, choose_adapter, command_layout, instance, GpuError};
use super::pipeline::{PipelineKey, Pipelines};
use super::run::Runner;
use super::types::*;
use crate::engine::cpu::CpuEngine;
use crate::engine::progress::Progress;
use crate::engine::{ArmOutcomes, Engine};
use crate::physics::rollout::SimParams;
use crate::setup::plan::ArmJob;

/// The GPU engine: one device, one shader module, one pipeline per [`PipelineKey`] in use.
pub struct GpuEngine {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The shader module, its layouts and the pipelines compiled so far.
    pipelines: Pipelines,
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
    /// Control steps per segment, when forced (tests); otherwise from
    /// [`SUBMIT_ARM_STEPS`](super::sizing::SUBMIT_ARM_STEPS).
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
        let pipelines = Pipelines::new(&device, &info.name)?;
        let limits = device.limits();
        let cmd_layout = command_layout(&info);
        let arms_per_invocation = default_arms_per_invocation();
        let mut eng = GpuEngine {
            device,
            queue,
            pipelines,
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
        eng.pipelines
            .pipeline(&eng.device, PipelineKey::startup(arms_per_invocation))?;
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

    /// Forces the control steps per segment (`None`: from
    /// [`SUBMIT_ARM_STEPS`](super::sizing::SUBMIT_ARM_STEPS)), rounded down to an even number of
    /// at least 2 ([`even_segment`](super::sizing::even_segment)). Results do not change.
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

    /// Runs every trial of `jobs` on the GPU.
    pub fn run_gpu(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> Result<Vec<ArmOutcomes>, GpuError> {
        if jobs.is_empty() {
            return Ok(Vec::new());
        }
        let chunk = self.chunk_size(sim.steps)?.min(jobs.len() as u64) as usize;
        let mut runner = Runner {
            device: &self.device,
            queue: &self.queue,
            errors: &self.errors,
            pipelines: &mut self.pipelines,
            cmd_layout: self.cmd_layout,
            segment_steps: self.segment_steps,
            arms_per_invocation: self.arms_per_invocation,
        };
        runner.run(sim, jobs, chunk, progress)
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
            return CpuEngine::default().describe();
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
        CpuEngine::default().run_batch(sim, jobs, progress)
    }

    fn adapter_info(&self) -> Option<serde_json::Value> {
        Some(adapter_json(&self.info, &self.limits))
    }

    fn note(&self) -> Option<String> {
        self.fell_back.clone()
    }

    fn gpu_buffer_bytes(&self, sim: &SimParams, arms: u64) -> Option<u64> {
        // One chunk's buffers (run.rs): stored command, setups, trial inputs, state, readback.
        let n = self.chunk_size(sim.steps).ok()?.min(arms);
        let per_arm = command_bytes_per_arm(sim.steps)
            + (std::mem::size_of::<GpuArmSetup>()
                + std::mem::size_of::<GpuTrialInput>()
                + 2 * std::mem::size_of::<GpuArmState>()) as u64;
        Some(n * per_arm)
    }
}
