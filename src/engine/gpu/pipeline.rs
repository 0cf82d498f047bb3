//! The shader and its pipelines: the WGSL source (`shaders/common.wgsl` + `shaders/rollout.wgsl`),
//! its bind group layout, the pipeline constants ([`PipelineKey`]) and the pipelines compiled
//! from them, one per key in use ([`Pipelines`]).

use std::borrow::Cow;
use std::collections::HashMap;

use super::adapter::{one_line, GpuError};
use crate::physics::rollout::SimParams;
use crate::setup::plan::ArmJob;

/// The WGSL of the engine: the shared file, then the entry point.
pub const SHADER_COMMON: &str = include_str!("../../../shaders/common.wgsl");
pub const SHADER_ROLLOUT: &str = include_str!("../../../shaders/rollout.wgsl");
/// The classical laws' between-trial update (entry point `learn`).
pub const SHADER_LEARN: &str = include_str!("../../../shaders/learn.wgsl");

/// The pipeline constants of `shaders/rollout.wgsl` (keep in sync with its `override`s).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub struct PipelineKey {
    pub controller: u32,
    pub law: u32,
    pub keep_rectify: bool,
    /// `law.pulse` (`Pulse::code()`).
    pub pulse: u32,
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
            pulse: sim.pulse.code(),
            noisy: jobs
                .iter()
                .any(|j| j.setup.noise_q != 0.0 || j.setup.noise_qd != 0.0),
            dist_sine: jobs
                .iter()
                .any(|j| j.setup.dist.has_sine() || j.dists.iter().any(|d| d.has_sine())),
            pair: arms_per_invocation == 2,
            substeps: sim.substeps,
        }
    }

    fn constants(&self) -> [(&'static str, f64); 8] {
        let b = |x: bool| if x { 1.0 } else { 0.0 };
        [
            ("CONTROLLER", self.controller as f64),
            ("LAW", self.law as f64),
            ("KEEP_RECTIFY", b(self.keep_rectify)),
            ("PULSE", self.pulse as f64),
            ("NOISY", b(self.noisy)),
            ("DIST_SINE", b(self.dist_sine)),
            ("PAIR", b(self.pair)),
            ("SUBSTEPS", self.substeps as f64),
        ]
    }

    /// The key of the paper's pipeline, which [`GpuEngine::new`](super::GpuEngine::new) compiles
    /// at startup.
    pub(super) fn startup(arms_per_invocation: u32) -> Self {
        PipelineKey {
            controller: 0,
            law: 0,
            keep_rectify: true,
            pulse: 0,
            noisy: false,
            dist_sine: false,
            pair: arms_per_invocation == 2,
            substeps: 1,
        }
    }
}

/// The compiled shader (its module, its bind group layout and the pipeline layout on it) and
/// the pipelines compiled from it, one per [`PipelineKey`] in use.
pub(super) struct Pipelines {
    module: wgpu::ShaderModule,
    pipeline_layout: wgpu::PipelineLayout,
    cache: HashMap<(PipelineKey, &'static str), wgpu::ComputePipeline>,
    layout: wgpu::BindGroupLayout,
    /// Group 1 of the `learn` entry point (its uniform and gain tables) and its pipeline layout.
    learn_layout: wgpu::BindGroupLayout,
    learn_pipeline_layout: wgpu::PipelineLayout,
    /// The adapter's name, for the error messages.
    adapter: String,
}

impl Pipelines {
    /// Compiles the shader on `device` (of adapter `name`), or says why it does not compile.
    pub(super) fn new(device: &wgpu::Device, name: &str) -> Result<Pipelines, GpuError> {
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let source = format!("{SHADER_COMMON}\n{SHADER_ROLLOUT}\n{SHADER_LEARN}");
        let module = device.create_shader_module(wgpu::ShaderModuleDescriptor {
            label: Some("rollout.wgsl"),
            source: wgpu::ShaderSource::Wgsl(Cow::Owned(source)),
        });
        let layout = bind_group_layout(device);
        let pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("rollout"),
            bind_group_layouts: &[Some(&layout)],
            immediate_size: 0,
        });
        let learn_layout = learn_group_layout(device);
        let learn_pl = device.create_pipeline_layout(&wgpu::PipelineLayoutDescriptor {
            label: Some("learn"),
            bind_group_layouts: &[Some(&layout), Some(&learn_layout)],
            immediate_size: 0,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device {
                adapter: name.to_string(),
                msg: format!("the shader does not compile: {}", one_line(&e.to_string())),
            });
        }
        Ok(Pipelines {
            module,
            pipeline_layout: pl,
            cache: HashMap::new(),
            layout,
            learn_layout,
            learn_pipeline_layout: learn_pl,
            adapter: name.to_string(),
        })
    }

    /// The bind group layout of `shaders/rollout.wgsl`, which every chunk's bind group uses.
    pub(super) fn bind_group_layout(&self) -> &wgpu::BindGroupLayout {
        &self.layout
    }

    /// The bind group layout of group 1 of the `learn` entry point.
    pub(super) fn learn_group_layout(&self) -> &wgpu::BindGroupLayout {
        &self.learn_layout
    }

    /// The rollout pipeline for `key` on `device` (the one [`Pipelines::new`] compiled the
    /// shader on), compiled on first use.
    pub(super) fn pipeline(
        &mut self,
        device: &wgpu::Device,
        key: PipelineKey,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        self.compiled(device, key, "rollout")
    }

    /// The between-trial update's pipeline (entry point `learn`) for `key`'s law.
    pub(super) fn learn_pipeline(
        &mut self,
        device: &wgpu::Device,
        key: PipelineKey,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        self.compiled(device, key, "learn")
    }

    fn compiled(
        &mut self,
        device: &wgpu::Device,
        key: PipelineKey,
        entry: &'static str,
    ) -> Result<wgpu::ComputePipeline, GpuError> {
        if let Some(p) = self.cache.get(&(key, entry)) {
            return Ok(p.clone());
        }
        let scope = device.push_error_scope(wgpu::ErrorFilter::Validation);
        let constants = key.constants();
        let layout = if entry == "learn" {
            &self.learn_pipeline_layout
        } else {
            &self.pipeline_layout
        };
        let p = device.create_compute_pipeline(&wgpu::ComputePipelineDescriptor {
            label: Some(entry),
            layout: Some(layout),
            module: &self.module,
            entry_point: Some(entry),
            compilation_options: wgpu::PipelineCompilationOptions {
                constants: &constants,
                zero_initialize_workgroup_memory: false,
            },
            cache: None,
        });
        if let Some(e) = pollster::block_on(scope.pop()) {
            return Err(GpuError::Device {
                adapter: self.adapter.clone(),
                msg: format!("the shader does not compile: {}", one_line(&e.to_string())),
            });
        }
        self.cache.insert((key, entry), p.clone());
        Ok(p)
    }
}

pub(super) fn entry(binding: u32, buf: &wgpu::Buffer) -> wgpu::BindGroupEntry<'_> {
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
            storage(7, false),
        ],
    })
}

/// The layout of group 1 of `shaders/learn.wgsl` (keep in sync with its bindings): the
/// batch's `Learn` uniform and the norm-optimal gain tables.
fn learn_group_layout(d: &wgpu::Device) -> wgpu::BindGroupLayout {
    let entry = |b: u32, ty: wgpu::BufferBindingType| wgpu::BindGroupLayoutEntry {
        binding: b,
        visibility: wgpu::ShaderStages::COMPUTE,
        ty: wgpu::BindingType::Buffer {
            ty,
            has_dynamic_offset: false,
            min_binding_size: None,
        },
        count: None,
    };
    d.create_bind_group_layout(&wgpu::BindGroupLayoutDescriptor {
        label: Some("learn"),
        entries: &[
            entry(0, wgpu::BufferBindingType::Uniform),
            entry(1, wgpu::BufferBindingType::Storage { read_only: true }),
        ],
    })
}
