//! The classical laws' between-trial pass on the GPU (`shaders/learn.wgsl`): per group of
//! arms, the `learn` pipeline of the group's law, the batch's `Learn` uniform and norm-optimal
//! gain tables (from `engine::learn::Learner`, the CPU engines' own, so both engines learn with
//! the same f64 design), and each arm's table pair. `dispatch` runs it after every trial but the
//! last, in the same submission as the trial's last segment.

use super::adapter::GpuError;
use super::pipeline::{entry, PipelineKey, Pipelines};
use super::types::{GpuLearn, GpuNoGain};
use crate::engine::learn::Learner;
use crate::physics::rollout::SimParams;
use crate::setup::plan::ArmJob;

/// A classical law's between-trial update for a group: its pipeline and its group 1 (the
/// `Learn` uniform and the norm-optimal tables), and each arm's table pair.
pub(super) struct LearnPass {
    pub pipeline: wgpu::ComputePipeline,
    pub bind: wgpu::BindGroup,
    pub tables_of: Vec<u32>,
}

/// A classical law's between-trial update for `jobs`: its pipeline, the batch's `Learn`
/// uniform and norm-optimal tables (`engine::learn::Learner`, the CPU engines' own), and
/// each arm's table pair; `None` for the paper's laws.
pub(super) fn learn_pass(
    device: &wgpu::Device,
    pipelines: &mut Pipelines,
    sim: &SimParams,
    jobs: &[ArmJob],
    key: PipelineKey,
) -> Result<Option<LearnPass>, GpuError> {
    let Some(learner) = Learner::new(sim, jobs) else {
        return Ok(None);
    };
    let pipeline = pipelines.learn_pipeline(device, key)?;
    let (tables_of, tables) = learner.table_pairs(jobs);
    let mut flat: Vec<GpuNoGain> = tables
        .iter()
        .flat_map(|t| t.iter().map(GpuNoGain::from))
        .collect();
    if flat.is_empty() {
        flat.push(GpuNoGain::default());
    }
    use wgpu::util::DeviceExt;
    let d = device;
    let uniform = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("learn"),
        contents: bytemuck::bytes_of(&GpuLearn::new(sim, learner.q())),
        usage: wgpu::BufferUsages::UNIFORM,
    });
    let table_buf = d.create_buffer_init(&wgpu::util::BufferInitDescriptor {
        label: Some("norm-optimal gains"),
        contents: bytemuck::cast_slice(&flat),
        usage: wgpu::BufferUsages::STORAGE,
    });
    let bind = d.create_bind_group(&wgpu::BindGroupDescriptor {
        label: Some("learn"),
        layout: pipelines.learn_group_layout(),
        entries: &[entry(0, &uniform), entry(1, &table_buf)],
    });
    Ok(Some(LearnPass {
        pipeline,
        bind,
        tables_of,
    }))
}
