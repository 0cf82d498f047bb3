//! Running a batch on the GPU: groups of arms in flight (halved on an allocation failure), the
//! engine's buffers (allocated once and reused by every group and batch that fits them), every
//! trial's segments (one submission each, all chunks dispatched in order, every segment stamped)
//! and the readback of the per-arm state into outcomes, with the stamps checked.

use std::sync::Mutex;

use super::adapter::{one_line, take_errors, GpuError};
use super::learn_pass::{learn_pass, LearnPass};
use super::pipeline::{entry, PipelineKey, Pipelines};
use super::readback::{end_states, next_inputs, record_trial};
use super::sizing::{segment_len, MIN_ARMS_IN_FLIGHT};
use super::types::*;
use crate::engine::progress::Progress;
use crate::engine::ArmOutcomes;
use nalgebra::Vector4;

use crate::physics::rollout::{SimParams, TrialInput, TrialOutcome};
use crate::setup::plan::ArmJob;

/// Bytes of one arm's state on the GPU (and in the readback buffer).
const STATE_SIZE: u64 = std::mem::size_of::<GpuArmState>() as u64;
const SETUP_SIZE: u64 = std::mem::size_of::<GpuArmSetup>() as u64;
const INPUT_SIZE: u64 = std::mem::size_of::<GpuTrialInput>() as u64;

/// Device bytes per arm in flight at `steps` control steps: stored command, setup, trial input,
/// state and its readback, and with a classical law (`learning`) the trial's measured error.
pub fn device_bytes_per_arm(steps: u32, learning: bool) -> u64 {
    let errs = if learning {
        error_bytes_per_arm(steps)
    } else {
        0
    };
    command_bytes_per_arm(steps) + errs + SETUP_SIZE + INPUT_SIZE + 2 * STATE_SIZE
}

/// Bytes of one arm's measured error of a trial, `e_j[n]` for `n = 0..=S` (`errs` in
/// `shaders/rollout.wgsl`).
pub fn error_bytes_per_arm(steps: u32) -> u64 {
    (steps as u64 + 1) * 8
}

/// One chunk's buffers, for up to `cap` arms, and its bind group.
struct Slot {
    cap: usize,
    setups: wgpu::Buffer,
    chunk: wgpu::Buffer,
    inputs: wgpu::Buffer,
    state: wgpu::Buffer,
    stored: wgpu::Buffer,
    /// The trial's measured error (a classical law), else a placeholder.
    errs: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

/// The engine's buffers: `slots` chunks of `cap` arms each at `steps` control steps, and what
/// the chunks share. Kept by the engine between batches and reused while a batch fits.
pub(super) struct Buffers {
    steps: u32,
    /// Whether the chunks hold a classical law's error buffers.
    learning: bool,
    cap: usize,
    slots: Vec<Slot>,
    /// Every arm's state after a trial, copied from the chunks' state buffers.
    readback: wgpu::Buffer,
    /// The segment uniform, rewritten before each segment.
    seg: wgpu::Buffer,
    /// The simulation uniform, rewritten before each group.
    sim: wgpu::Buffer,
}

impl Buffers {
    /// Bytes of every buffer held: each chunk's, the readback and the uniforms.
    pub(super) fn bytes(&self) -> u64 {
        let chunks: u64 = self
            .slots
            .iter()
            .map(|s| {
                s.setups.size()
                    + s.chunk.size()
                    + s.inputs.size()
                    + s.state.size()
                    + s.stored.size()
                    + s.errs.size()
            })
            .sum();
        chunks + self.readback.size() + self.seg.size() + self.sim.size()
    }

    /// Whether a group of `n` arms at `steps` in chunks of at most `chunk` arms fits these.
    fn fits(&self, steps: u32, learning: bool, n: usize, chunk: usize) -> bool {
        self.steps == steps
            && self.learning == learning
            && self.cap >= chunk.min(n)
            && self.cap <= chunk
            && self.cap * self.slots.len() >= n
    }
}

/// What a batch runs with: the engine's device, queue, error sink, pipelines, buffers and
/// counters, and its settings.
pub(super) struct Runner<'a> {
    pub device: &'a wgpu::Device,
    pub queue: &'a wgpu::Queue,
    /// Errors reported outside an error scope ([`super::adapter::error_sink`]).
    pub errors: &'a Mutex<Vec<String>>,
    pub pipelines: &'a mut Pipelines,
    /// The engine's buffers, if allocated; replaced when a group does not fit them.
    pub bufs: &'a mut Option<Buffers>,
    /// The last segment stamp submitted ([`GpuSegment::stamp`]).
    pub stamp: &'a mut u32,
    /// Arms in flight at most; halved (and kept so) after an allocation failure.
    pub flight: &'a mut u64,
    /// Layout of the stored command.
    pub cmd_layout: CommandLayout,
    /// Control steps per segment, when forced; otherwise from the submission budget.
    pub segment_steps: Option<u32>,
    /// 1 or 2 (`PAIR` in `shaders/rollout.wgsl`).
    pub arms_per_invocation: u32,
    /// Whether llvmpipe's loop cap applies (a CPU adapter).
    pub loop_cap: bool,
    /// Tests: allocations beyond this many bytes fail as out-of-memory would.
    #[cfg(feature = "fault-injection")]
    pub alloc_limit: Option<u64>,
}

impl Runner<'_> {
    /// Runs every trial of `jobs` (not empty) on the GPU, `*flight` arms at a time, in chunks of
    /// at most `chunk` arms (one storage binding each).
    pub(super) fn run(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        chunk: usize,
        progress: &Progress,
    ) -> Result<Vec<ArmOutcomes>, GpuError> {
        let mut out = Vec::with_capacity(jobs.len());
        let mut start = 0;
        while start < jobs.len() {
            let n = (*self.flight as usize).min(jobs.len() - start);
            let group = &jobs[start..start + n];
            let key = PipelineKey::new(sim, group, self.arms_per_invocation);
            let pipeline = self.pipelines.pipeline(self.device, key)?;
            let learn = learn_pass(self.device, self.pipelines, sim, group, key)?;
            if let Err(e) = self.ensure_buffers(sim.steps, learn.is_some(), n, chunk) {
                // Less device memory than the budget: halve the arms in flight (nothing ran).
                let floor = MIN_ARMS_IN_FLIGHT.min(jobs.len() as u64);
                if n as u64 / 2 >= floor {
                    *self.flight = n as u64 / 2;
                    continue;
                }
                return Err(below_floor(e, floor));
            }
            out.extend(self.run_group(sim, group, &pipeline, learn.as_ref(), progress)?);
            start += n;
        }
        Ok(out)
    }

    /// Makes sure the engine's buffers hold a group of `n` arms at `steps` in chunks of at most
    /// `chunk`: keeps them if they do, else frees them and allocates new ones inside
    /// out-of-memory and validation error scopes (a failure is [`GpuError::Alloc`]).
    fn ensure_buffers(
        &mut self,
        steps: u32,
        learning: bool,
        n: usize,
        chunk: usize,
    ) -> Result<(), GpuError> {
        if self
            .bufs
            .as_ref()
            .is_some_and(|b| b.fits(steps, learning, n, chunk))
        {
            return Ok(());
        }
        *self.bufs = None;
        let d = self.device;
        let cap = chunk.min(n);
        let slots = n.div_ceil(cap);
        let bytes = (slots * cap) as u64 * device_bytes_per_arm(steps, learning);
        #[cfg(feature = "fault-injection")]
        if let Some(limit) = self.alloc_limit.filter(|&l| bytes > l) {
            return Err(GpuError::Alloc {
                bytes,
                arms: n as u64,
                msg: format!("simulated out-of-memory: more than {limit} bytes"),
            });
        }
        let oom = d.push_error_scope(wgpu::ErrorFilter::OutOfMemory);
        let val = d.push_error_scope(wgpu::ErrorFilter::Validation);
        let buf = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        use wgpu::BufferUsages as U;
        let sim = buf("sim", 32, U::UNIFORM | U::COPY_DST);
        let seg = buf("segment", 16, U::UNIFORM | U::COPY_DST);
        let readback = buf(
            "readback",
            (slots * cap) as u64 * STATE_SIZE,
            U::MAP_READ | U::COPY_DST,
        );
        let slots: Vec<Slot> = (0..slots)
            .map(|_| self.slot(cap, steps, learning, &sim, &seg))
            .collect();
        let val_err = pollster::block_on(val.pop());
        let oom_err = pollster::block_on(oom.pop());
        if let Some(e) = oom_err.or(val_err) {
            return Err(GpuError::Alloc {
                bytes,
                arms: n as u64,
                msg: one_line(&e.to_string()),
            });
        }
        take_errors(self.errors)?;
        *self.bufs = Some(Buffers {
            steps,
            learning,
            cap,
            slots,
            readback,
            seg,
            sim,
        });
        Ok(())
    }

    /// Creates one chunk's buffers for `cap` arms at `steps` and its bind group.
    fn slot(
        &self,
        cap: usize,
        steps: u32,
        learning: bool,
        sim: &wgpu::Buffer,
        seg: &wgpu::Buffer,
    ) -> Slot {
        use wgpu::BufferUsages as U;
        let d = self.device;
        let buf = |label: &str, size: u64, usage: wgpu::BufferUsages| {
            d.create_buffer(&wgpu::BufferDescriptor {
                label: Some(label),
                size,
                usage,
                mapped_at_creation: false,
            })
        };
        let n = cap as u64;
        let setups = buf("arms", n * SETUP_SIZE, U::STORAGE | U::COPY_DST);
        let chunk = buf("chunk", 16, U::UNIFORM | U::COPY_DST);
        let inputs = buf("inputs", n * INPUT_SIZE, U::STORAGE | U::COPY_DST);
        let state = buf(
            "state",
            n * STATE_SIZE,
            U::STORAGE | U::COPY_SRC | U::COPY_DST,
        );
        let stored = buf(
            "stored command",
            n * command_bytes_per_arm(steps),
            U::STORAGE | U::COPY_DST,
        );
        let err_bytes = if learning {
            n * error_bytes_per_arm(steps)
        } else {
            8
        };
        let errs = buf("measured error", err_bytes, U::STORAGE);
        let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
            label: Some("rollout"),
            layout: self.pipelines.bind_group_layout(),
            entries: &[
                entry(0, sim),
                entry(1, seg),
                entry(2, &chunk),
                entry(3, &setups),
                entry(4, &inputs),
                entry(5, &state),
                entry(6, &stored),
                entry(7, &errs),
            ],
        });
        Slot {
            cap,
            setups,
            chunk,
            inputs,
            state,
            stored,
            errs,
            bind,
        }
    }

    /// Runs a group of arms (at most the buffers' capacity) through every trial.
    fn run_group(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        pipeline: &wgpu::ComputePipeline,
        learn: Option<&LearnPass>,
        progress: &Progress,
    ) -> Result<Vec<ArmOutcomes>, GpuError> {
        let n = jobs.len();
        let steps = sim.steps;
        let trials = jobs[0].inputs.len();
        let bufs = self.bufs.take().expect("buffers ensured");
        let used = self.write_group(&bufs, sim, jobs, learn, 0);
        // A disturbance that varies between trials is in the setups: rewritten per trial.
        let varying = jobs.iter().any(|j| !j.dists.is_empty());
        let mut inputs: Vec<TrialInput<f64>> = jobs.iter().map(|j| j.inputs[0]).collect();
        let mut ends: Vec<Vector4<f64>> = inputs.iter().map(|i| i.x0).collect();
        let seg_len = segment_len(
            self.segment_steps,
            n as u64,
            steps,
            sim.substeps,
            self.arms_per_invocation,
            self.loop_cap,
        );
        let mut outcomes: Vec<ArmOutcomes> = vec![Vec::with_capacity(trials); n];
        let mut diverged = vec![false; n];
        let mut result = Ok(());
        for trial in 0..trials {
            let active = diverged.iter().filter(|d| !**d).count();
            if active == 0 {
                for o in outcomes.iter_mut() {
                    o.push(TrialOutcome::Diverged);
                }
                continue;
            }
            if varying && trial > 0 {
                self.write_group(&bufs, sim, jobs, learn, trial);
            }
            next_inputs(sim, jobs, trial, &mut inputs, &ends);
            self.write_inputs(&bufs, &inputs);
            // A classical law learns after every trial but the last.
            let learning = learn.filter(|_| trial + 1 < trials);
            self.run_trial(
                &bufs,
                &used,
                pipeline,
                steps,
                seg_len,
                trial as u32,
                learning,
            );
            result = self.read_states(&bufs.readback, n).and_then(|states| {
                end_states(&states, &mut ends);
                record_trial(
                    &states,
                    jobs,
                    sim,
                    trial,
                    *self.stamp,
                    &mut diverged,
                    &mut outcomes,
                )
            });
            if result.is_err() {
                break;
            }
            progress.add(steps as u64 * active as u64);
            if progress.cancelled() {
                // A stopped study discards this batch: the trials left are not run.
                break;
            }
        }
        *self.bufs = Some(bufs);
        result.map(|_| outcomes)
    }

    /// Submits trial `trial`'s segments of `seg_len` steps (see [`Self::run_segment`]), with
    /// the between-trial update `learning` after the last.
    #[allow(clippy::too_many_arguments)]
    fn run_trial(
        &mut self,
        bufs: &Buffers,
        used: &[usize],
        pipeline: &wgpu::ComputePipeline,
        steps: u32,
        seg_len: u32,
        trial: u32,
        learning: Option<&LearnPass>,
    ) {
        let mut n0 = 0u32;
        while n0 < steps {
            let n1 = (n0 + seg_len).min(steps);
            *self.stamp = self.stamp.wrapping_add(1);
            let seg = GpuSegment {
                n0,
                n1,
                trial,
                stamp: *self.stamp,
            };
            let clear = trial == 0 && n0 == 0;
            let last = n1 == steps;
            let learning = learning.filter(|_| last);
            self.run_segment(bufs, used, pipeline, &seg, clear, last, learning);
            n0 = n1;
        }
    }

    /// Writes a group's uniforms and setups (with trial `trial`'s disturbance); returns the
    /// arms of each slot in use.
    fn write_group(
        &self,
        bufs: &Buffers,
        sim: &SimParams,
        jobs: &[ArmJob],
        learn: Option<&LearnPass>,
        trial: usize,
    ) -> Vec<usize> {
        let q = self.queue;
        q.write_buffer(&bufs.sim, 0, bytemuck::bytes_of(&GpuSim::from(sim)));
        let mut used = Vec::new();
        for (c, (s, cj)) in bufs.slots.iter().zip(jobs.chunks(bufs.cap)).enumerate() {
            let setups: Vec<GpuArmSetup> = cj
                .iter()
                .enumerate()
                .map(|(k, j)| {
                    let mut g = GpuArmSetup::new(&j.trial_setup(trial), j.sample);
                    g.learn_table = learn.map_or(0, |l| l.tables_of[c * bufs.cap + k]);
                    g
                })
                .collect();
            q.write_buffer(&s.setups, 0, bytemuck::cast_slice(&setups));
            let c = GpuChunk::new(
                cj.len() as u32,
                sim.steps,
                self.cmd_layout,
                self.arms_per_invocation,
            );
            q.write_buffer(&s.chunk, 0, bytemuck::bytes_of(&c));
            used.push(cj.len());
        }
        used
    }

    /// Writes each chunk's trial inputs (one per arm of the group).
    fn write_inputs(&self, bufs: &Buffers, inputs: &[TrialInput<f64>]) {
        for (s, ci) in bufs.slots.iter().zip(inputs.chunks(bufs.cap)) {
            let inp: Vec<GpuTrialInput> = ci.iter().map(GpuTrialInput::from).collect();
            self.queue
                .write_buffer(&s.inputs, 0, bytemuck::cast_slice(&inp));
        }
    }

    /// Submits one segment `seg` on the slots in use (`used[i]` arms in slot i): with `clear`
    /// (a group's first segment) the zeroing of their state (status RUNNING, stamp 0) and stored
    /// command (v_{−1} = 0) first, in the same command buffer; every chunk's dispatch in one
    /// compute pass; then, after the trial's `last` segment, the copy of every chunk's state
    /// into the readback buffer.
    fn run_segment(
        &self,
        bufs: &Buffers,
        used: &[usize],
        pipeline: &wgpu::ComputePipeline,
        seg: &GpuSegment,
        clear: bool,
        last: bool,
        learn: Option<&LearnPass>,
    ) {
        let d = self.device;
        self.queue
            .write_buffer(&bufs.seg, 0, bytemuck::bytes_of(seg));
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("segment"),
        });
        let slots = || bufs.slots.iter().zip(used.iter().copied());
        if clear {
            for (s, len) in slots() {
                enc.clear_buffer(&s.state, 0, Some(len as u64 * STATE_SIZE));
                let cmd = len as u64 * command_bytes_per_arm(bufs.steps);
                enc.clear_buffer(&s.stored, 0, Some(cmd));
            }
        }
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rollout"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            for (s, len) in slots() {
                pass.set_bind_group(0, &s.bind, &[]);
                let lanes = (len as u32).div_ceil(self.arms_per_invocation);
                pass.dispatch_workgroups(lanes.div_ceil(WORKGROUP_SIZE), 1, 1);
            }
        }
        if let Some(l) = learn {
            // The between-trial update, after the trial's last segment, in its own pass.
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("learn"),
                timestamp_writes: None,
            });
            pass.set_pipeline(&l.pipeline);
            pass.set_bind_group(1, &l.bind, &[]);
            for (s, len) in slots() {
                pass.set_bind_group(0, &s.bind, &[]);
                pass.dispatch_workgroups((len as u32).div_ceil(WORKGROUP_SIZE), 1, 1);
            }
        }
        if last {
            for (i, (s, len)) in slots().enumerate() {
                enc.copy_buffer_to_buffer(
                    &s.state,
                    0,
                    &bufs.readback,
                    (i * s.cap) as u64 * STATE_SIZE,
                    len as u64 * STATE_SIZE,
                );
            }
        }
        self.queue.submit([enc.finish()]);
    }

    /// Waits for the submitted work, then maps the readback buffer: the first `n` arms' state.
    fn read_states(&self, readback: &wgpu::Buffer, n: usize) -> Result<Vec<GpuArmState>, GpuError> {
        let slice = readback.slice(..n as u64 * STATE_SIZE);
        let (tx, rx) = std::sync::mpsc::channel();
        slice.map_async(wgpu::MapMode::Read, move |r| {
            let _ = tx.send(r);
        });
        self.device
            .poll(wgpu::PollType::wait_indefinitely())
            .map_err(|e| GpuError::Lost(one_line(&e.to_string())))?;
        take_errors(self.errors)?;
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

/// The error for an allocation that failed even at the floor of arms in flight.
fn below_floor(e: GpuError, floor: u64) -> GpuError {
    match e {
        GpuError::Alloc { bytes, arms, msg } => GpuError::Alloc {
            bytes,
            arms,
            msg: format!(
                "{msg} (arms in flight already halved to the floor of {floor}; lower sim.t_end / sim.dt or --gpu-memory, or use --backend cpu)"
            ),
        },
        e => e,
    }
}
