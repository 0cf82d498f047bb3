//! Running a batch on the GPU: groups of chunks up to [`MEMORY_BUDGET`] bytes of stored command
//! (fewer at once after an allocation failure), each chunk's buffers and bind group, every
//! trial's segments (one submission each, all chunks dispatched in order), and the readback of
//! the per-arm state into outcomes.

use std::sync::Mutex;

use wgpu::util::DeviceExt;

use super::adapter::{one_line, take_errors, GpuError};
use super::pipeline::{entry, PipelineKey, Pipelines};
use super::sizing::{even_segment, max_segment_steps, MEMORY_BUDGET, SUBMIT_ARM_STEPS};
use super::types::*;
use crate::engine::progress::Progress;
use crate::engine::ArmOutcomes;
use crate::physics::rollout::{metric_finish, MetricAcc, SimParams, TrialOutcome};
use crate::setup::plan::ArmJob;

/// Bytes of one arm's state on the GPU (and in the readback buffer).
const STATE_SIZE: u64 = std::mem::size_of::<GpuArmState>() as u64;

/// The buffers of one chunk that a trial touches, and its bind group (which holds the rest:
/// the setups, the chunk uniform, the stored command).
struct ChunkBufs {
    start: usize,
    len: usize,
    inputs: wgpu::Buffer,
    state: wgpu::Buffer,
    bind: wgpu::BindGroup,
}

/// The buffers of a group: its chunks', and those the chunks share.
struct GroupBufs {
    chunks: Vec<ChunkBufs>,
    /// Every arm's state after a trial, copied from the chunks' state buffers.
    readback: wgpu::Buffer,
    /// The segment uniform, rewritten before each segment.
    seg: wgpu::Buffer,
    /// The simulation uniform (bound by every chunk; kept for the group's lifetime).
    _sim: wgpu::Buffer,
}

/// What a batch runs with: the engine's device, queue, error sink and pipelines, and its
/// settings.
pub(super) struct Runner<'a> {
    pub device: &'a wgpu::Device,
    pub queue: &'a wgpu::Queue,
    /// Errors reported outside an error scope ([`super::adapter::error_sink`]).
    pub errors: &'a Mutex<Vec<String>>,
    pub pipelines: &'a mut Pipelines,
    /// Layout of the stored command.
    pub cmd_layout: CommandLayout,
    /// Control steps per segment, when forced; otherwise from [`SUBMIT_ARM_STEPS`].
    pub segment_steps: Option<u32>,
    /// 1 or 2 (`PAIR` in `shaders/rollout.wgsl`).
    pub arms_per_invocation: u32,
}

impl Runner<'_> {
    /// Runs every trial of `jobs` (not empty) on the GPU, in chunks of `chunk` arms.
    pub(super) fn run(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        chunk: usize,
        progress: &Progress,
    ) -> Result<Vec<ArmOutcomes>, GpuError> {
        let cmd_per_chunk = chunk as u64 * command_bytes_per_arm(sim.steps);
        let mut per_group = (MEMORY_BUDGET / cmd_per_chunk).max(1) as usize;
        let mut out = Vec::with_capacity(jobs.len());
        let mut start = 0;
        while start < jobs.len() {
            let group = &jobs[start..(start + chunk * per_group).min(jobs.len())];
            let key = PipelineKey::new(sim, group, self.arms_per_invocation);
            let pipeline = self.pipelines.pipeline(self.device, key)?;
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
        let n = jobs.len();
        let steps = sim.steps;
        let trials = jobs[0].inputs.len();
        let bufs = self.group_buffers(sim, jobs, chunk)?;
        let seg_len = self.segment_len(sim.substeps, steps, n);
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
            self.write_inputs(&bufs, jobs, trial);
            let mut n0 = 0u32;
            while n0 < steps {
                let n1 = (n0 + seg_len).min(steps);
                let seg = GpuSegment {
                    n0,
                    n1,
                    trial: trial as u32,
                    _pad: 0,
                };
                self.run_segment(&bufs, pipeline, &seg, n1 == steps);
                n0 = n1;
            }
            let states = self.read_states(&bufs.readback)?;
            record_trial(&states, jobs, sim, trial, &mut diverged, &mut outcomes)?;
            progress.add(steps as u64 * active as u64);
        }
        Ok(outcomes)
    }

    /// Creates the buffers and bind groups of a group (chunks of `chunk` arms of `jobs`) inside
    /// out-of-memory and validation error scopes: a failure is [`GpuError::Alloc`], which
    /// [`Runner::run`] answers with fewer chunks at once.
    fn group_buffers(
        &self,
        sim: &SimParams,
        jobs: &[ArmJob],
        chunk: usize,
    ) -> Result<GroupBufs, GpuError> {
        let d = self.device;
        let n = jobs.len();
        let cmd_bytes = n as u64 * command_bytes_per_arm(sim.steps);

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
            size: n as u64 * STATE_SIZE,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        let chunks: Vec<ChunkBufs> = jobs
            .chunks(chunk)
            .enumerate()
            .map(|(c, cj)| self.chunk_buffers(cj, c * chunk, sim.steps, &sim_buf, &seg_buf))
            .collect();
        let val_err = pollster::block_on(val.pop());
        let oom_err = pollster::block_on(oom.pop());
        if let Some(e) = oom_err.or(val_err) {
            return Err(GpuError::Alloc {
                bytes: cmd_bytes,
                arms: n as u64,
                msg: one_line(&e.to_string()),
            });
        }
        take_errors(self.errors)?;
        Ok(GroupBufs {
            chunks,
            readback,
            seg: seg_buf,
            _sim: sim_buf,
        })
    }

    /// Creates one chunk's buffers (`jobs`, the arms from `start` on) and its bind group.
    fn chunk_buffers(
        &self,
        jobs: &[ArmJob],
        start: usize,
        steps: u32,
        sim_buf: &wgpu::Buffer,
        seg_buf: &wgpu::Buffer,
    ) -> ChunkBufs {
        let d = self.device;
        let len = jobs.len();
        let setups: Vec<GpuArmSetup> = jobs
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
            size: len as u64 * STATE_SIZE,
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
            layout: self.pipelines.bind_group_layout(),
            entries: &[
                entry(0, sim_buf),
                entry(1, seg_buf),
                entry(2, &chunk_buf),
                entry(3, &setup_buf),
                entry(4, &inputs),
                entry(5, &state),
                entry(6, &stored),
            ],
        });
        ChunkBufs {
            start,
            len,
            inputs,
            state,
            bind,
        }
    }

    /// The control steps per segment for a group of `n` arms: the forced number or as many as
    /// [`SUBMIT_ARM_STEPS`] allows, within [`max_segment_steps`], made even ([`even_segment`]).
    fn segment_len(&self, substeps: u32, steps: u32, n: usize) -> u32 {
        let seg_max = max_segment_steps(substeps, self.arms_per_invocation).min(steps);
        let seg_len = match self.segment_steps {
            Some(s) => s.clamp(1, seg_max),
            None => (SUBMIT_ARM_STEPS / n as u64).clamp(1, seg_max as u64) as u32,
        };
        even_segment(seg_len, steps)
    }

    /// Writes each chunk's trial inputs of trial `trial`.
    fn write_inputs(&self, bufs: &GroupBufs, jobs: &[ArmJob], trial: usize) {
        for c in &bufs.chunks {
            let inp: Vec<GpuTrialInput> = jobs[c.start..c.start + c.len]
                .iter()
                .map(|j| GpuTrialInput::from(&j.inputs[trial]))
                .collect();
            self.queue
                .write_buffer(&c.inputs, 0, bytemuck::cast_slice(&inp));
        }
    }

    /// Submits one segment `seg`: every chunk's dispatch in one compute pass, then, after the
    /// trial's `last` segment, the copy of every chunk's state into the readback buffer.
    fn run_segment(
        &self,
        bufs: &GroupBufs,
        pipeline: &wgpu::ComputePipeline,
        seg: &GpuSegment,
        last: bool,
    ) {
        let d = self.device;
        self.queue
            .write_buffer(&bufs.seg, 0, bytemuck::bytes_of(seg));
        let mut enc = d.create_command_encoder(&wgpu::CommandEncoderDescriptor {
            label: Some("segment"),
        });
        {
            let mut pass = enc.begin_compute_pass(&wgpu::ComputePassDescriptor {
                label: Some("rollout"),
                timestamp_writes: None,
            });
            pass.set_pipeline(pipeline);
            for c in &bufs.chunks {
                pass.set_bind_group(0, &c.bind, &[]);
                let lanes = (c.len as u32).div_ceil(self.arms_per_invocation);
                pass.dispatch_workgroups(lanes.div_ceil(WORKGROUP_SIZE), 1, 1);
            }
        }
        if last {
            for c in &bufs.chunks {
                enc.copy_buffer_to_buffer(
                    &c.state,
                    0,
                    &bufs.readback,
                    c.start as u64 * STATE_SIZE,
                    c.len as u64 * STATE_SIZE,
                );
            }
        }
        self.queue.submit([enc.finish()]);
    }

    /// Waits for the submitted work, then maps the readback buffer: every arm's state.
    fn read_states(&self, readback: &wgpu::Buffer) -> Result<Vec<GpuArmState>, GpuError> {
        let slice = readback.slice(..);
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

/// Appends trial `trial`'s outcome to every arm's `outcomes` from the read-back `states`: an arm
/// that diverged in an earlier trial stays diverged; one neither done nor diverged is an error.
fn record_trial(
    states: &[GpuArmState],
    jobs: &[ArmJob],
    sim: &SimParams,
    trial: usize,
    diverged: &mut [bool],
    outcomes: &mut [ArmOutcomes],
) -> Result<(), GpuError> {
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
    Ok(())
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
