//! Adapters and devices: the [`GpuError`] every GPU step reports, the wgpu instance and adapter
//! choice, the limits the engine needs, opening the device (with its error sinks, and taking
//! what they collected), and the per-adapter defaults (stored-command layout, arms per
//! invocation).

use std::sync::{Arc, Mutex};

use serde_json::json;

use super::types::*;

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

/// Checks the adapter limits `al` of adapter `name` against what the shader binds and dispatches.
pub(super) fn check_limits(name: &str, al: &wgpu::Limits) -> Result<(), GpuError> {
    check_limit(
        name,
        "max_storage_buffers_per_shader_stage",
        al.max_storage_buffers_per_shader_stage as u64,
        STORAGE_BINDINGS as u64,
    )?;
    check_limit(
        name,
        "max_uniform_buffers_per_shader_stage",
        al.max_uniform_buffers_per_shader_stage as u64,
        UNIFORM_BINDINGS as u64,
    )?;
    check_limit(
        name,
        "max_compute_invocations_per_workgroup",
        al.max_compute_invocations_per_workgroup as u64,
        WORKGROUP_SIZE as u64,
    )?;
    check_limit(
        name,
        "max_compute_workgroup_size_x",
        al.max_compute_workgroup_size_x as u64,
        WORKGROUP_SIZE as u64,
    )?;
    Ok(())
}

/// Opens a device on `adapter` (named `name`) with the adapter's own limits `al` for buffer
/// sizes and dispatch counts, the downlevel defaults otherwise.
pub(super) fn open_device(
    adapter: &wgpu::Adapter,
    al: &wgpu::Limits,
    name: &str,
) -> Result<(wgpu::Device, wgpu::Queue), GpuError> {
    let base = wgpu::Limits::downlevel_defaults();
    let required = wgpu::Limits {
        max_storage_buffer_binding_size: al.max_storage_buffer_binding_size,
        max_buffer_size: al.max_buffer_size,
        max_compute_workgroups_per_dimension: al.max_compute_workgroups_per_dimension,
        ..base
    };
    pollster::block_on(adapter.request_device(&wgpu::DeviceDescriptor {
        label: Some("ilcsweep"),
        required_features: wgpu::Features::empty(),
        required_limits: required,
        experimental_features: wgpu::ExperimentalFeatures::disabled(),
        memory_hints: wgpu::MemoryHints::Performance,
        trace: wgpu::Trace::Off,
    }))
    .map_err(|e| GpuError::Device {
        adapter: name.to_string(),
        msg: one_line(&e.to_string()),
    })
}

/// Collects the errors `device` reports outside an error scope (an uncaptured error, a lost
/// device), one line each.
pub(super) fn error_sink(device: &wgpu::Device) -> Arc<Mutex<Vec<String>>> {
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
    errors
}

/// Takes the errors [`error_sink`] collected since the last call: none is `Ok`, any is one
/// [`GpuError::Lost`] with their messages joined.
pub(super) fn take_errors(errors: &Mutex<Vec<String>>) -> Result<(), GpuError> {
    let mut v = errors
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

/// `s` on one line (whitespace runs, newlines included, as one space).
pub(super) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}
