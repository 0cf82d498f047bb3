//! The engine itself: [`GpuEngine`], which opens the adapter ([`super::adapter`]), compiles the
//! shader and its pipelines ([`super::pipeline`]), sizes chunks to the device's limits and runs
//! batches ([`super::dispatch`]), and falls back to the CPU engine with `--backend auto`. It is opened
//! with [`EngineOptions`] and reads no environment variable.

use std::sync::{Arc, Mutex};

use super::adapter::default_arms_per_invocation;
use super::adapter::{self, adapter_json, choose_adapter, command_layout, instance, GpuError};
use super::dispatch::{device_bytes_per_arm, error_bytes_per_arm, Buffers, Runner};
use super::pipeline::{PipelineKey, Pipelines};
use super::sizing::{
    self, learn_loop_iterations, LOOP_ITERATIONS, MAX_BINDING_BYTES, MAX_GPU_STEPS,
    MIN_ARMS_IN_FLIGHT,
};
use super::types::*;
use crate::engine::cpu::CpuEngine;
use crate::engine::options::{Backend, EngineOptions};
use crate::engine::progress::Progress;
use crate::engine::{ArmOutcomes, Engine, EngineKind};
use crate::physics::rollout::SimParams;
use crate::setup::plan::ArmJob;

/// The GPU engine: one device, one shader module, one pipeline per [`PipelineKey`] in use, one
/// set of buffers reused by every batch that fits them.
pub struct GpuEngine {
    device: wgpu::Device,
    queue: wgpu::Queue,
    /// The shader module, its layouts and the pipelines compiled so far.
    pipelines: Pipelines,
    /// The adapter's index in [`super::adapters`] and its description.
    index: usize,
    info: wgpu::AdapterInfo,
    limits: wgpu::Limits,
    /// Arms per chunk, when forced (`--chunk-arms`).
    chunk_arms: Option<u64>,
    /// Errors reported outside an error scope (a lost device, an internal error).
    errors: Arc<Mutex<Vec<String>>>,
    /// With `--backend auto`: run on the CPU engine after a GPU failure instead of failing.
    fallback: bool,
    /// Set once the engine fell back to the CPU: the note (also printed on stderr).
    fell_back: Option<String>,
    /// Arms run on the GPU so far.
    arms_on_gpu: u64,
    /// The sample-index ranges `[first, last + 1)` of the arms run on the CPU engine after a
    /// fallback.
    cpu_ranges: Vec<(u64, u64)>,
    /// Device-memory budget, bytes.
    memory_budget: u64,
    /// Arms in flight at most (the adapter type's target; halved after allocation failures).
    flight: u64,
    /// The arms in flight of the last batch (within the memory budget at its S).
    last_flight: Option<u64>,
    /// The buffers of the last group, reused while groups fit them.
    bufs: Option<Buffers>,
    /// The last segment stamp submitted.
    stamp: u32,
    /// Layout of the stored command: arm-major on a CPU adapter, step-major on a GPU.
    cmd_layout: CommandLayout,
    /// Control steps per segment, when forced (tests); otherwise from
    /// [`SUBMIT_ARM_SUBSTEPS`](super::sizing::SUBMIT_ARM_SUBSTEPS).
    segment_steps: Option<u32>,
    /// 1, or 2 on a CPU adapter (`PAIR` in `shaders/rollout.wgsl`).
    arms_per_invocation: u32,
    /// Fault injection for tests (`ILCSWEEP_GPU_FAIL_AFTER=N`, [`GpuEngine::set_fail_after`]): a
    /// batch that would take the arms run on the GPU beyond N fails as a lost device would.
    #[cfg(feature = "fault-injection")]
    fail_after: Option<u64>,
    /// Device bytes an allocation may take at most, for tests
    /// ([`GpuEngine::set_alloc_limit`]): a larger one fails as out-of-memory would.
    #[cfg(feature = "fault-injection")]
    alloc_limit: Option<u64>,
}

impl GpuEngine {
    /// Opens the default adapter ([`choose_adapter`]) with its own limits for buffer sizes and
    /// every other setting at its default (no environment variable read).
    /// `fallback`: run on the CPU engine if the GPU fails later (`--backend auto`).
    pub fn new(chunk_arms: Option<u64>, fallback: bool) -> Result<GpuEngine, GpuError> {
        GpuEngine::with_options(&EngineOptions {
            backend: if fallback {
                Backend::Auto
            } else {
                Backend::Gpu
            },
            chunk_arms,
            ..EngineOptions::default()
        })
    }

    /// Opens the adapter `opts` choose, with its own limits for buffer sizes; with
    /// `opts.backend` `auto`, a later GPU failure runs the rest on the CPU engine.
    pub fn with_options(opts: &EngineOptions) -> Result<GpuEngine, GpuError> {
        if opts.chunk_arms == Some(0) {
            return Err(GpuError::Chunk(0, "must be at least 1".into()));
        }
        let inst = instance();
        let (index, adapter) = choose_adapter(&inst, &opts.adapter)?;
        let info = adapter.get_info();
        let al = adapter.limits();
        adapter::check_limits(&info.name, &al)?;
        let (device, queue) = adapter::open_device(&adapter, &al, &info.name)?;
        let errors = adapter::error_sink(&device);
        let pipelines = Pipelines::new(&device, &info.name)?;
        let limits = device.limits();
        let cmd_layout = opts.layout.unwrap_or_else(|| command_layout(&info));
        let arms_per_invocation = opts
            .arms_per_invocation
            .unwrap_or_else(default_arms_per_invocation);
        let memory_budget = opts
            .memory_budget
            .unwrap_or(sizing::default_memory_budget(info.device_type));
        let mut eng = GpuEngine {
            device,
            queue,
            pipelines,
            index,
            flight: sizing::target_arms_in_flight(info.device_type),
            last_flight: None,
            info,
            limits,
            chunk_arms: opts.chunk_arms,
            errors,
            fallback: opts.backend == Backend::Auto,
            fell_back: None,
            arms_on_gpu: 0,
            cpu_ranges: Vec::new(),
            memory_budget,
            bufs: None,
            stamp: 0,
            cmd_layout,
            segment_steps: None,
            arms_per_invocation,
            #[cfg(feature = "fault-injection")]
            fail_after: opts.fail_after,
            #[cfg(feature = "fault-injection")]
            alloc_limit: None,
        };
        // Compile the paper's pipeline now, so that a shader problem shows at startup.
        eng.pipelines
            .pipeline(&eng.device, PipelineKey::startup(arms_per_invocation))?;
        Ok(eng)
    }

    pub(super) fn device(&self) -> &wgpu::Device {
        &self.device
    }

    pub(super) fn queue(&self) -> &wgpu::Queue {
        &self.queue
    }

    pub(super) fn error_list(&self) -> &Mutex<Vec<String>> {
        &self.errors
    }

    /// The device-memory budget, bytes.
    pub fn memory_budget(&self) -> u64 {
        self.memory_budget
    }

    /// Arms in flight at `steps` control steps: the adapter's target, lowered by earlier
    /// allocation failures, within the memory budget (at least [`MIN_ARMS_IN_FLIGHT`]).
    pub fn arms_in_flight(&self, steps: u32, learning: bool) -> u64 {
        let by_budget = self.memory_budget / device_bytes_per_arm(steps, learning);
        self.flight.min(by_budget).max(MIN_ARMS_IN_FLIGHT)
    }

    /// Fault injection (tests; feature `fault-injection`): fail, as a lost device would, any
    /// batch that would take the arms run on the GPU beyond `arms` (`None`: never).
    /// `ILCSWEEP_GPU_FAIL_AFTER` sets it ([`EngineOptions::fail_after`]).
    #[cfg(feature = "fault-injection")]
    pub fn set_fail_after(&mut self, arms: Option<u64>) {
        self.fail_after = arms;
    }

    /// Simulates a device with less memory (tests; feature `fault-injection`): an allocation of
    /// more than `bytes` of buffers fails as out-of-memory would (`None`: the device decides).
    /// Frees the engine's buffers, so that the next batch allocates under the limit.
    #[cfg(feature = "fault-injection")]
    pub fn set_alloc_limit(&mut self, bytes: Option<u64>) {
        self.alloc_limit = bytes;
        self.bufs = None;
    }

    /// Sets the most arms in flight (tests: a halving is results-neutral). At least 1.
    pub fn set_arms_in_flight(&mut self, n: u64) {
        self.flight = n.max(1);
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
        self.max_chunk_arms_for(steps, false)
    }

    /// [`max_chunk_arms`](Self::max_chunk_arms), with a classical law's error buffer
    /// (`learning`), one more binding per chunk.
    pub fn max_chunk_arms_for(&self, steps: u32, learning: bool) -> Result<u64, GpuError> {
        let l = &self.limits;
        let bind = l
            .max_storage_buffer_binding_size
            .min(l.max_buffer_size)
            .min(MAX_BINDING_BYTES);
        let per_arm_cmd = command_bytes_per_arm(steps);
        if per_arm_cmd > bind {
            return Err(GpuError::HorizonTooLong {
                steps,
                need: per_arm_cmd,
                have: bind,
            });
        }
        let errs = if learning {
            error_bytes_per_arm(steps)
        } else {
            0
        };
        let per_arm = per_arm_cmd
            .max(errs)
            .max(std::mem::size_of::<GpuArmSetup>() as u64)
            .max(std::mem::size_of::<GpuArmState>() as u64);
        let by_dispatch = l.max_compute_workgroups_per_dimension as u64 * WORKGROUP_SIZE as u64;
        Ok((bind / per_arm).min(by_dispatch).min(u32::MAX as u64 / 2))
    }

    /// The chunk size for `steps` control steps: the forced one (checked) or the largest.
    pub fn chunk_size(&self, steps: u32) -> Result<u64, GpuError> {
        self.chunk_size_for(steps, false)
    }

    /// [`chunk_size`](Self::chunk_size) with a classical law's error buffer (`learning`).
    pub fn chunk_size_for(&self, steps: u32, learning: bool) -> Result<u64, GpuError> {
        let fit = self.max_chunk_arms_for(steps, learning)?;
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
        if sim.steps > MAX_GPU_STEPS {
            return Err(GpuError::StepsBeyondF32(sim.steps));
        }
        #[cfg(feature = "fault-injection")]
        if let Some(n) = self.fail_after {
            if self.arms_on_gpu + jobs.len() as u64 > n {
                return Err(GpuError::Lost(format!(
                    "injected failure (ILCSWEEP_GPU_FAIL_AFTER={n})"
                )));
            }
        }
        let chunk = self
            .chunk_size_for(sim.steps, sim.law.is_classical())?
            .min(jobs.len() as u64) as usize;
        let learning = sim.law.is_classical();
        if learning && self.info.device_type == wgpu::DeviceType::Cpu {
            let need = learn_loop_iterations(sim);
            if need > LOOP_ITERATIONS {
                return Err(GpuError::LearnTooLong {
                    steps: sim.steps,
                    need,
                    have: LOOP_ITERATIONS,
                });
            }
        }
        let start = self.arms_in_flight(sim.steps, learning);
        let mut flight = start;
        let mut runner = Runner {
            device: &self.device,
            queue: &self.queue,
            errors: &self.errors,
            pipelines: &mut self.pipelines,
            bufs: &mut self.bufs,
            stamp: &mut self.stamp,
            flight: &mut flight,
            cmd_layout: self.cmd_layout,
            segment_steps: self.segment_steps,
            arms_per_invocation: self.arms_per_invocation,
            loop_cap: self.info.device_type == wgpu::DeviceType::Cpu,
            #[cfg(feature = "fault-injection")]
            alloc_limit: self.alloc_limit,
        };
        let out = runner.run(sim, jobs, chunk, progress);
        // Remember a halving (not the budget's limit at this S) for later batches.
        if flight < start {
            self.flight = flight.max(1);
        }
        self.last_flight = Some(flight.min(jobs.len() as u64));
        out
    }

    /// Falls back to the CPU engine after `e` (`--backend auto`): warns on stderr and keeps the
    /// note for the manifest.
    fn fall_back(&mut self, e: &GpuError) {
        let note = format!(
            "--backend auto: the GPU engine failed after {} arms ({e}); running the remaining arms on the f64 CPU engine (manifest: adapter.ran_on_cpu)",
            self.arms_on_gpu
        );
        crate::engine::notes::note(&format!("warning: {note}"));
        self.fell_back = Some(note);
        self.bufs = None;
    }

    /// Records that `jobs` ran on the CPU engine (as sample-index ranges).
    fn record_cpu(&mut self, jobs: &[ArmJob]) {
        for j in jobs {
            match self.cpu_ranges.last_mut() {
                Some(r) if r.1 == j.sample => r.1 += 1,
                _ => self.cpu_ranges.push((j.sample, j.sample + 1)),
            }
        }
    }
}

impl Engine for GpuEngine {
    fn refuses(&self, steps: u32) -> Option<String> {
        if self.fallback {
            return None;
        }
        if steps > MAX_GPU_STEPS {
            return Some(format!(
                "--backend gpu: {}",
                GpuError::StepsBeyondF32(steps)
            ));
        }
        match self.chunk_size(steps) {
            Err(e @ GpuError::Chunk(..)) => Some(e.to_string()),
            Err(e) => Some(format!("--backend gpu: {e}")),
            Ok(_) => None,
        }
    }

    fn backend(&self) -> EngineKind {
        if self.fell_back.is_some() {
            EngineKind::GpuThenCpu
        } else {
            EngineKind::Gpu
        }
    }

    fn describe(&self) -> String {
        let gpu = format!(
            "GPU engine (f32, adapter {}: {} via {:?}, {:?})",
            self.index, self.info.name, self.info.backend, self.info.device_type
        );
        if self.fell_back.is_some() {
            return format!(
                "{gpu} for {} arms, then {} for the rest after a GPU failure",
                self.arms_on_gpu,
                CpuEngine::default().describe()
            );
        }
        gpu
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
                    // The failed batch reruns whole on the CPU (its progress counts twice).
                    self.fall_back(&e);
                }
                Err(e) => return Err(e.into()),
            }
        }
        self.record_cpu(jobs);
        CpuEngine::default().run_batch(sim, jobs, progress)
    }

    fn preferred_chunk(&self) -> u64 {
        self.flight
    }

    fn arms_on_cpu(&self) -> Vec<(u64, u64)> {
        self.cpu_ranges.clone()
    }

    /// The adapter (index, name, vendor, device id, driver, limits), the memory budget, the arms
    /// in flight at most and in the last batch, and after a fallback to the CPU (`--backend auto`) `ran_on_cpu`: the
    /// sample-index ranges `[first, end)` the CPU engine ran, and `arms_on_gpu`.
    fn adapter_info(&self) -> Option<serde_json::Value> {
        let mut v = adapter_json(self.index, &self.info, &self.limits);
        v["memory_budget"] = self.memory_budget.into();
        v["arms_in_flight_max"] = self.flight.into();
        v["arms_in_flight"] = self.last_flight.into();
        if self.fell_back.is_some() {
            v["arms_on_gpu"] = self.arms_on_gpu.into();
            v["ran_on_cpu"] = serde_json::json!(self.cpu_ranges);
        }
        Some(v)
    }

    fn note(&self) -> Option<String> {
        self.fell_back.clone()
    }

    fn gpu_buffer_bytes(&self) -> Option<u64> {
        self.bufs.as_ref().map(Buffers::bytes)
    }
}
