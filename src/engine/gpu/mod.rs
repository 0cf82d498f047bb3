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

pub mod types;

use std::borrow::Cow;
use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use serde_json::json;
use wgpu::util::DeviceExt;

use self::types::*;
use super::{ArmOutcomes, Engine};
use crate::engine::progress::Progress;
use crate::physics::rollout::{metric_finish, MetricAcc, SimParams, TrialOutcome};
use crate::setup::plan::ArmJob;

/// The WGSL of the engine: the shared file, then the entry point.
pub const SHADER_COMMON: &str = include_str!("../../../shaders/common.wgsl");
pub const SHADER_ROLLOUT: &str = include_str!("../../../shaders/rollout.wgsl");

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

/// Storage buffers the shader binds (`shaders/rollout.wgsl`).
const STORAGE_BINDINGS: u32 = 4;
/// Uniform buffers the shader binds.
const UNIFORM_BINDINGS: u32 = 3;

/// What can go wrong on the GPU; every message is one line.
#[derive(Debug, thiserror::Error)]
pub enum GpuError {
    #[error("no GPU adapter found{0}")]
    NoAdapter(String),
    #[error("adapter {adapter}: {limit} = {have}, this engine needs at least {need}")]
    Limit {
        adapter: String,
        limit: &'static str,
        have: u64,
        need: u64,
    },
    #[error("adapter {adapter}: cannot open a device: {msg}")]
    Device { adapter: String, msg: String },
    #[error("sim.t_end / sim.dt: S = {steps} control steps need {need} bytes of stored command per arm, more than the adapter's largest storage binding ({have} bytes)")]
    HorizonTooLong { steps: u32, need: u64, have: u64 },
    #[error("--chunk-arms {0}: {1}")]
    Chunk(u64, String),
    #[error("GPU allocation of {bytes} bytes for {arms} arms failed: {msg}")]
    Alloc { bytes: u64, arms: u64, msg: String },
    #[error("GPU error (device lost?): {0}")]
    Lost(String),
}

/// A wgpu instance on the backends of `WGPU_BACKEND` (default: Vulkan, Metal, DX12).
///
/// Before the first instance of the process, this turns off Mesa's implicit Vulkan layer
/// `VK_LAYER_MESA_device_select` (by its own switch, `NODEVICE_SELECT=1`) unless the user
/// steers it (`NODEVICE_SELECT`, `MESA_VK_DEVICE_SELECT` or `DRI_PRIME` set). The layer only
/// reorders adapters, which [`choose_adapter`] ranks itself, but to find "the default GPU" it
/// connects to a Wayland display, and libwayland prints `error: XDG_RUNTIME_DIR is invalid or
/// not set in the environment.` to stderr whenever that variable is unset (containers, ssh,
/// cron, Slurm batch steps). See docs/gpu.md, "Adapter probing".
pub fn instance() -> wgpu::Instance {
    quiet_device_select();
    let mut desc = wgpu::InstanceDescriptor::new_without_display_handle_from_env();
    if std::env::var_os("WGPU_BACKEND").is_none() {
        desc.backends = wgpu::Backends::PRIMARY;
    }
    wgpu::Instance::new(desc)
}

/// Sets `NODEVICE_SELECT=1` once per process, before the Vulkan loader first reads the
/// environment (see [`instance`]). It runs under a `Once`, so no other thread of ours is inside
/// the loader while the environment changes.
fn quiet_device_select() {
    static ONCE: std::sync::Once = std::sync::Once::new();
    ONCE.call_once(|| {
        let steered = ["NODEVICE_SELECT", "MESA_VK_DEVICE_SELECT", "DRI_PRIME"]
            .iter()
            .any(|k| std::env::var_os(k).is_some());
        if !steered {
            std::env::set_var("NODEVICE_SELECT", "1");
        }
    });
}

/// Every adapter the instance sees.
pub fn adapters(inst: &wgpu::Instance) -> Vec<wgpu::Adapter> {
    pollster::block_on(inst.enumerate_adapters(wgpu::Backends::all()))
}

/// The adapter whose name contains `WGPU_ADAPTER_NAME` (case-insensitive) if set, otherwise the
/// first of the best device type (discrete, integrated, virtual, CPU, other).
pub fn choose_adapter(inst: &wgpu::Instance) -> Result<wgpu::Adapter, GpuError> {
    let all = adapters(inst);
    let names: Vec<String> = all.iter().map(|a| a.get_info().name).collect();
    let filter = std::env::var("WGPU_ADAPTER_NAME")
        .ok()
        .filter(|s| !s.is_empty());
    let rank = |t: wgpu::DeviceType| match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    };
    let mut cands: Vec<wgpu::Adapter> = match &filter {
        Some(f) => {
            let f = f.to_lowercase();
            all.into_iter()
                .filter(|a| a.get_info().name.to_lowercase().contains(&f))
                .collect()
        }
        None => all,
    };
    cands.sort_by_key(|a| rank(a.get_info().device_type));
    cands.into_iter().next().ok_or_else(|| {
        let seen = if names.is_empty() {
            "none".to_string()
        } else {
            names.join(", ")
        };
        match filter {
            Some(f) => GpuError::NoAdapter(format!(
                " whose name contains WGPU_ADAPTER_NAME={f:?} (adapters: {seen})"
            )),
            None => GpuError::NoAdapter(" (install a Vulkan driver, e.g. Mesa lavapipe)".into()),
        }
    })
}

/// The adapter's identity and the limits that matter to this engine, as JSON.
pub fn adapter_json(info: &wgpu::AdapterInfo, l: &wgpu::Limits) -> serde_json::Value {
    json!({
        "name": info.name,
        "backend": format!("{:?}", info.backend),
        "device_type": format!("{:?}", info.device_type),
        "driver": info.driver,
        "driver_info": info.driver_info,
        "vendor": info.vendor,
        "device": info.device,
        "max_storage_buffer_binding_size": l.max_storage_buffer_binding_size,
        "max_buffer_size": l.max_buffer_size,
        "max_storage_buffers_per_shader_stage": l.max_storage_buffers_per_shader_stage,
        "max_compute_workgroups_per_dimension": l.max_compute_workgroups_per_dimension,
        "max_compute_invocations_per_workgroup": l.max_compute_invocations_per_workgroup,
    })
}

/// The pipeline constants of `shaders/rollout.wgsl` (keep in sync with its `override`s).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PipelineKey {
    pub controller: u32,
    pub law: u32,
    pub keep_rectify: bool,
    /// Some arm of the batch has measurement noise.
    pub noisy: bool,
    /// Some arm of the batch has a sinusoidal disturbance.
    pub dist_sine: bool,
    /// Two arms per invocation.
    pub pair: bool,
    /// RK4 substeps per control step (`SUBSTEPS`: a compile-time trip count).
    pub substeps: u32,
}

impl PipelineKey {
    pub fn new(sim: &SimParams, jobs: &[ArmJob], arms_per_invocation: u32) -> Self {
        PipelineKey {
            controller: sim.controller.code(),
            law: sim.law.code(),
            keep_rectify: sim.keep_rectify,
            noisy: jobs
                .iter()
                .any(|j| j.setup.noise_q != 0.0 || j.setup.noise_qd != 0.0),
            dist_sine: jobs.iter().any(|j| j.setup.dist.has_sine()),
            pair: arms_per_invocation == 2,
            substeps: sim.substeps,
        }
    }

    fn constants(&self) -> [(&'static str, f64); 7] {
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        [
            ("CONTROLLER", self.controller as f64),
            ("LAW", self.law as f64),
            ("KEEP_RECTIFY", b(self.keep_rectify)),
            ("NOISY", b(self.noisy)),
            ("DIST_SINE", b(self.dist_sine)),
            ("PAIR", b(self.pair)),
            ("SUBSTEPS", self.substeps as f64),
        ]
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

fn check_limit(adapter: &str, limit: &'static str, have: u64, need: u64) -> Result<(), GpuError> {
    if have < need {
        return Err(GpuError::Limit {
            adapter: adapter.to_string(),
            limit,
            have,
            need,
        });
    }
    Ok(())
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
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
        let name = info.name.clone();
        check_limit(
            &name,
            "max_storage_buffers_per_shader_stage",
            al.max_storage_buffers_per_shader_stage as u64,
            STORAGE_BINDINGS as u64,
        )?;
        check_limit(
            &name,
            "max_uniform_buffers_per_shader_stage",
            al.max_uniform_buffers_per_shader_stage as u64,
            UNIFORM_BINDINGS as u64,
        )?;
        check_limit(
            &name,
            "max_compute_invocations_per_workgroup",
            al.max_compute_invocations_per_workgroup as u64,
            WORKGROUP_SIZE as u64,
        )?;
        check_limit(
            &name,
            "max_compute_workgroup_size_x",
            al.max_compute_workgroup_size_x as u64,
            WORKGROUP_SIZE as u64,
        )?;
        let base = wgpu::Limits::downlevel_defaults();
        let required = wgpu::Limits {
            max_storage_buffer_binding_size: al.max_storage_buffer_binding_size,
            max_buffer_size: al.max_buffer_size,
            max_compute_workgroups_per_dimension: al.max_compute_workgroups_per_dimension,
            ..base
        };
        let (device, queue) = pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
            label: Some("ilcsweep"),
            required_features: wgpu::Features::empty(),
            required_limits: required,
            experimental_features: wgpu::ExperimentalFeatures::disabled(),
            memory_hints: wgpu::MemoryHints::Performance,
            trace: wgpu::Trace::Off,
        }))
        .map_err(|e| GpuError::Device {
            adapter: name.clone(),
            msg: one_line(&e.to_string()),
        })?;
        let errors = Arc::new(Mutex::new(Vec::new()));
        {
            let errors = errors.clone();
            device.on_uncaptured_error(Arc::new(move |e: wgpu::Error| {
                if let Ok(mut v) = errors.lock() {
                    v.push(one_line(&e.to_string()));
                }
            }));
        }
        {
            let errors = errors.clone();
            device.set_device_lost_callback(move |reason, msg| {
                if let Ok(mut v) = errors.lock() {
                    v.push(format!("device lost ({reason:?}): {}", one_line(&msg)));
                }
            });
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let source = format!("{SHADER_COMMON}\n{SHADER_ROLLOUT}");
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("rollout.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Owned(source)),
        });
        let layout = bind_group_layout(&device);
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("rollout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device {
                adapter: name,
                msg: format!("the shader does not compile: {}", one_line(&e.to_string())),
            });
        }
        let limits = device.limits();
        let cmd_layout = command_layout(&info);
        let arms_per_invocation = default_arms_per_invocation();
        let mut eng = GpuEngine {
            device,
            queue,
            module,
            pipeline_layout: pl,
            pipelines: HashMap::new(),
            layout,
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
        eng.pipeline(PipelineKey {
            controller: 0,
            law: 0,
            keep_rectify: true,
            noisy: false,
            dist_sine: false,
            pair: arms_per_invocation == 2,
            substeps: 1,
        })?;
        Ok(eng)
    }

    /// The pipeline for `key`, compiled on first use.
    fn pipeline(&mut self, key: PipelineKey) -> Result<wgpu::ComputePipeline, GpuError> {
        if let Some(p) = self.pipelines.get(&key) {
            return Ok(p.clone());
        }
        let scope = self.device.push_error_scope(wgpu::ErrorFilter::Validation);
        let constants = key.constants();
        let p = self
            .device
            .create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
                label: Some("rollout"),
                layout: Some(&self.pipeline_layout),
                module: &self.module,
                entry_point: Some("rollout"),
                compilation_options: wgpu::PipelineCompilationOptions {
                    constants: &constants,
                    zero_initialize_workgroup_memory: false,
                },
                cache: None,
            });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device {
                adapter: self.info.name.clone(),
                msg: format!("the shader does not compile: {}", one_line(&e.to_string())),
            });
        }
        self.pipelines.insert(key, p.clone());
        Ok(p)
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
        let cmd_per_chunk = chunk as u64 * command_bytes_per_arm(sim.steps);
        let mut per_group = (MEMORY_BUDGET / cmd_per_chunk).max(1) as usize;
        let mut out = Vec::with_capacity(jobs.len());
        let mut start = 0;
        while start < jobs.len() {
            let group = &jobs[start..(start + chunk * per_group).min(jobs.len())];
            let pipeline = self.pipeline(PipelineKey::new(sim, group, self.arms_per_invocation))?;
            match self.run_group(sim, group, chunk, &pipeline, progress) {
                Ok(o) => out.extend(o),
                // Less device memory than the budget: fewer chunks at once (nothing ran yet).
                Err(GpuError::Alloc { .. }) if per_group > 1 => {
                    per_group /= 2;
                    continue;
                }
                Err(e) => return Err(e),
            }
            start += group.len();
        }
        Ok(out)
    }

    /// Runs a group of chunks (each of `chunk` arms, the last maybe fewer) through every trial.
    fn run_group(
        &self,
        sim: &SimParams,
        jobs: &[ArmJob],
        chunk: usize,
        pipeline: &wgpu::ComputePipeline,
        progress: &Progress,
    ) -> Result<Vec<ArmOutcomes>, GpuError> {
        let d = &self.device;
        let n = jobs.len();
        let steps = sim.steps;
        let trials = jobs[0].inputs.len();
        let state_size = std::mem::size_of::<GpuArmState>() as u64;
        let cmd_bytes = n as u64 * command_bytes_per_arm(steps);

        let oom = d.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let sim_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
            label: Some("sim"),
            contents: bytemuck::bytes_of(&GpuSim::from(sim)),
            usage: wgpu::BufferUsages::UNIFORM,
        });
        let seg_buf = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("segment"),
            size: std::mem::size_of::<GpuSegment>() as u64,
            usage: wgpu::BufferUsages::UNIFORM | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let readback = d.create_buffer(&wgpu::BufferDescriptor {
            label: Some("readback"),
            size: n as u64 * state_size,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        struct ChunkBufs {
            start: usize,
            len: usize,
            inputs: wgpu::Buffer,
            state: wgpu::Buffer,
            bind: wgpu::BindGroup,
        }
        let mut chunks = Vec::new();
        for (c, cj) in jobs.chunks(chunk).enumerate() {
            let len = cj.len();
            let setups: Vec<GpuArmSetup> = cj
                .iter()
                .map(|j| GpuArmSetup::new(&j.setup, j.sample))
                .collect();
            let setup_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("arms"),
                contents: bytemuck::cast_slice(&setups),
                usage: wgpu::BufferUsages::STORAGE,
            });
            let chunk_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
                label: Some("chunk"),
                contents: bytemuck::bytes_of(&GpuChunk::new(
                    len as u32,
                    steps,
                    self.cmd_layout,
                    self.arms_per_invocation,
                )),
                usage: wgpu::BufferUsages::UNIFORM,
            });
            let inputs = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("inputs"),
                size: len as u64 * std::mem::size_of::<GpuTrialInput>() as u64,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_DST,
                mapped_at_creation: false,
            });
            // wgpu zero-initialises buffers: status RUNNING, stored command v_{-1} = 0.
            let state = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("state"),
                size: len as u64 * state_size,
                usage: wgpu::BufferUsages::STORAGE | wgpu::BufferUsages::COPY_SRC,
                mapped_at_creation: false,
            });
            let stored = d.create_buffer(&wgpu::BufferDescriptor {
                label: Some("stored command"),
                size: len as u64 * command_bytes_per_arm(steps),
                usage: wgpu::BufferUsages::STORAGE,
                mapped_at_creation: false,
            });
            let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
                label: Some("rollout"),
                layout: &self.layout,
                entries: &[
                    entry(0, &sim_buf),
                    entry(1, &seg_buf),
                    entry(2, &chunk_buf),
                    entry(3, &setup_buf),
                    entry(4, &inputs),
                    entry(5, &state),
                    entry(6, &stored),
                ],
            });
            chunks.push(ChunkBufs {
                start: c * chunk,
                len,
                inputs,
                state,
                bind,
            });
        }
        let val_err = pollster::block_on(val.pop());
        let oom_err = pollster::block_on(oom.pop());
        if let Some(e) = oom_err.or(val_err) {
            return Err(GpuError::Alloc {
                bytes: cmd_bytes,
                arms: n as u64,
                msg: one_line(&e.to_string()),
            });
        }
        self.take_errors()?;

        let seg_max = max_segment_steps(sim.substeps, self.arms_per_invocation).min(steps);
        let seg_len = match self.segment_steps {
            Some(s) => s.clamp(1, seg_max),
            None => (SUBMIT_ARM_STEPS / n as u64).clamp(1, seg_max as u64) as u32,
        };
        let seg_len = even_segment(seg_len, steps);
        let mut outcomes: Vec<ArmOutcomes> = vec![Vec::with_capacity(trials); n];
        let mut diverged = vec![false; n];
        for trial in 0..trials {
            let active = diverged.iter().filter(|d| !**d).count();
            if active == 0 {
                for o in outcomes.iter_mut() {
                    o.push(TrialOutcome::Diverged);
                }
                continue;
            }
            for c in &chunks {
                let inp: Vec<GpuTrialInput> = jobs[c.start..c.start + c.len]
                    .iter()
                    .map(|j| GpuTrialInput::from(&j.inputs[trial]))
                    .collect();
                self.queue
                    .write_buffer(&c.inputs, 0, bytemuck::cast_slice(&inp));
            }
            let mut n0 = 0u32;
            while n0 < steps {
                let n1 = (n0 + seg_len).min(steps);
                let seg = GpuSegment {
                    n0,
                    n1,
                    trial: trial as u32,
                    _pad: 0,
                };
                self.queue
                    .write_buffer(&seg_buf, 0, bytemuck::bytes_of(&seg));
                let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
                    label: Some("segment"),
                });
                {
                    let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                        label: Some("rollout"),
                        timestamp_writes: None,
                    });
                    pass.set_pipeline(pipeline);
                    for c in &chunks {
                        pass.set_bind_group(0, &c.bind, &[]);
                        let lanes = (c.len as u32).div_ceil(self.arms_per_invocation);
                        pass.dispatch_workgroups(lanes.div_ceil(WORKGROUP_SIZE), 1, 1);
                    }
                }
                if n1 == steps {
                    for c in &chunks {
                        enc.copy_buffer_to_buffer(
                            &c.state,
                            0,
                            &readback,
                            c.start as u64 * state_size,
                            c.len as u64 * state_size,
                        );
                    }
                }
                self.queue.submit([enc.finish()]);
                n0 = n1;
            }
            let states = self.read_states(&readback)?;
            for (i, s) in states.iter().enumerate() {
                if diverged[i] || s.status == STATUS_DIVERGED {
                    diverged[i] = true;
                    outcomes[i].push(TrialOutcome::Diverged);
                } else if s.status == STATUS_DONE {
                    outcomes[i].push(TrialOutcome::Done(finish(s, sim)));
                } else {
                    return Err(GpuError::Lost(format!(
                        "arm {} of trial {trial} did not finish (status {})",
                        jobs[i].sample, s.status
                    )));
                }
            }
            progress.add(steps as u64 * active as u64);
        }
        Ok(outcomes)
    }

    fn read_states(&self, readback: &wgpu::Buffer) -> Result<Vec<GpuArmState>, GpuError> {
        let slice = readback.slice(..);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Lost(one_line(&e.to_string())))?;
        self.take_errors()?;
        rx.recv()
            .map_err(|e| GpuError::Lost(e.to_string()))?
            .map_err(|e| GpuError::Lost(format!("readback failed: {e}")))?;
        let states = {
            let view = slice
                .get_mapped_range()
                .map_err(|e| GpuError::Lost(format!("readback failed: {e}")))?;
            bytemuck::pod_collect_to_vec::<u8, GpuArmState>(&view)
        };
        readback.unmap();
        Ok(states)
    }
}

/// The stored-command layout for an adapter: arm-major on a CPU device (lavapipe: each
/// invocation streams through its own row, so hardware prefetchers keep up; step-major rows are
/// a page apart and every step missed the caches), step-major (coalesced) on a GPU. Override with
/// `ILCSWEEP_GPU_LAYOUT=arm|step`. Results do not depend on it.
pub fn command_layout(info: &wgpu::AdapterInfo) -> CommandLayout {
    match std::env::var("ILCSWEEP_GPU_LAYOUT").as_deref() {
        Ok("arm") => CommandLayout::ArmMajor,
        Ok("step") => CommandLayout::StepMajor,
        _ if info.device_type == wgpu::DeviceType::Cpu => CommandLayout::ArmMajor,
        _ => CommandLayout::StepMajor,
    }
}

/// Arms per invocation, on any adapter: one. Two arms in lockstep (`PAIR`) gave the compiler two
/// independent dependency chains and paid on lavapipe while the RK4 substep loop had a runtime
/// trip count; with it a pipeline constant, one arm per invocation is as fast or faster there
/// (+1 % to +18 % measured, docs/gpu.md) and a GPU keeps more invocations in flight. Override with
/// `ILCSWEEP_GPU_ARMS_PER_INVOCATION=1|2`.
pub fn default_arms_per_invocation() -> u32 {
    match std::env::var("ILCSWEEP_GPU_ARMS_PER_INVOCATION").as_deref() {
        Ok("2") => 2,
        _ => 1,
    }
}

/// The metrics of a finished trial from the read-back state (the CPU's `metric_finish`, fed
/// the shader's f32 accumulators).
pub fn finish(s: &GpuArmState, sim: &SimParams) -> crate::physics::rollout::TrialMetrics {
    let v = |a: [f32; 2]| nalgebra::Vector2::new(a[0], a[1]);
    let acc = MetricAcc::<f32> {
        sup: v(s.sup),
        sumsq: v(s.sumsq),
        tail: v(s.tail),
        last_bad: s.last_bad as i64,
    };
    metric_finish(&acc, v(s.end), sim)
}

fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
    wgpu::BindGroupEntry {
        binding,
        resource: buf.as_entire_binding(),
    }
}

/// The bind group layout of `shaders/rollout.wgsl` (keep in sync with its bindings).
fn bind_group_layout(d: &wgpu::Device) -> wgpu::BindGroupLayout {
    let uniform = |b: u32| wgpu::BindGroupLayoutEntry {
        binding: b,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Uniform,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    let storage = |b: u32, read_only: bool| wgpu::BindGroupLayoutEntry {
        binding: b,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty: wgpu::BufferBindingType::Storage { read_only },
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("rollout"),
        entries: &[
            uniform(0),
            uniform(1),
            uniform(2),
            storage(3, true),
            storage(4, true),
            storage(5, false),
            storage(6, false),
        ],
    })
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
