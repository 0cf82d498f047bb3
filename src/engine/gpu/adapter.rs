//! Adapters and devices: the [`GpuError`] every GPU step reports, the wgpu instance and adapter
//! choice, the limits the engine needs, opening the device (with its error sinks, and taking
//! what they collected), and the per-adapter defaults (stored-command layout, arms per
//! invocation). The adapter choice comes resolved ([`AdapterChoice`]); the only variables read
//! here are the Vulkan loader's own ([`instance`]).

use std::sync::{Arc, Mutex};

use serde_json::json;

use super::types::*;
use crate::engine::options::AdapterChoice;

/// Storage buffers a pipeline binds: `shaders/rollout.wgsl`'s five (group 0) and the gain
/// tables of `shaders/learn.wgsl` (group 1). WebGPU's default limit is 8; the downlevel
/// defaults' 4 is raised to this when the device is opened ([`open_device`]).
const STORAGE_BINDINGS: u32 = 6;
/// Uniform buffers a pipeline binds: rollout.wgsl's three and learn.wgsl's `Learn`.
const UNIFORM_BINDINGS: u32 = 4;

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
    /// A bad adapter choice (`--adapter`, `ILCSWEEP_ADAPTER`): a usage error.
    #[error("{0}")]
    Adapter(String),
    #[error("sim.t_end / sim.dt: S = {steps} control steps: a classical law's between-trial update runs {need} loop iterations per arm, beyond the {have} a CPU adapter (llvmpipe) runs in one dispatch (use a shorter trial, a GPU, or --backend cpu)")]
    LearnTooLong { steps: u32, need: u64, have: u64 },
    #[error("sim.t_end / sim.dt: S = {0} control steps; the GPU engine counts time as f32(n)·dt, exact only up to 2^24 = 16777216 steps (use a larger sim.dt or --backend cpu)")]
    StepsBeyondF32(u32),
}

/// A wgpu instance on the backends of `WGPU_BACKEND` (default: Vulkan, Metal, DX12).
///
/// The variables read here are not engine settings (they are not in
/// [`EngineOptions`](crate::engine::options::EngineOptions)): they are the switches of wgpu and
/// of the Vulkan loader, which read them from the process environment themselves, so this is
/// where the process's value is checked (and `NODEVICE_SELECT` set) before they do.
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

/// The best device type first: discrete, integrated, virtual, CPU, other.
fn rank(t: wgpu::DeviceType) -> u32 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 0,
        wgpu::DeviceType::IntegratedGpu => 1,
        wgpu::DeviceType::VirtualGpu => 2,
        wgpu::DeviceType::Cpu => 3,
        wgpu::DeviceType::Other => 4,
    }
}

/// The adapter the engine uses and its index in [`adapters`] (the numbers `ilcsweep devices`
/// prints); see [`choose_index`].
pub fn choose_adapter(
    inst: &wgpu::Instance,
    choice: &AdapterChoice,
) -> Result<(usize, wgpu::Adapter), GpuError> {
    let mut all = adapters(inst);
    let infos: Vec<wgpu::AdapterInfo> = all.iter().map(|a| a.get_info()).collect();
    let i = choose_index(&infos, choice)?;
    Ok((i, all.swap_remove(i)))
}

/// Which of the adapters `infos` to use (`choice` resolved by
/// [`EngineOptions::resolve`](crate::engine::options::EngineOptions::resolve)), in this order:
/// 1. `choice.index` (`--adapter N`, else `ILCSWEEP_ADAPTER=N`): that index (an error naming
///    the flag or variable if there is none);
/// 2. `choice.name` (`WGPU_ADAPTER_NAME=substring`, case-insensitive): the best-ranked adapter
///    whose name contains it;
/// 3. otherwise the best device type (discrete, integrated, virtual, CPU, other); where several
///    identical adapters (same name, type and backend) share the best place, as on a node with
///    eight identical GPUs, the one given by `choice.local_rank` (the first entry of
///    `CUDA_VISIBLE_DEVICES` if it is a number: Slurm sets it to the GPUs it bound to the task;
///    Vulkan, Metal and DX12 ignore it and list every GPU; else `SLURM_LOCALID`, the task's rank
///    on its node), modulo their number; else the first. They are taken in PCI bus order where
///    wgpu reports it, which is CUDA's order with `CUDA_DEVICE_ORDER=PCI_BUS_ID`.
pub fn choose_index(
    infos: &[wgpu::AdapterInfo],
    choice: &AdapterChoice,
) -> Result<usize, GpuError> {
    let names = || {
        if infos.is_empty() {
            "none".to_string()
        } else {
            let v: Vec<String> = infos
                .iter()
                .enumerate()
                .map(|(i, a)| format!("{i}: {}", a.name))
                .collect();
            v.join(", ")
        }
    };
    if let Some((src, r)) = &choice.index {
        let r = r.trim();
        return match r.parse::<usize>() {
            Ok(i) if i < infos.len() => Ok(i),
            _ => Err(GpuError::Adapter(format!(
                "{src} {r}: no such adapter (adapters: {}; see `ilcsweep devices`)",
                names()
            ))),
        };
    }
    let filter = choice.name.as_ref().map(|f| f.to_lowercase());
    let mut cands: Vec<usize> = (0..infos.len())
        .filter(|&i| match &filter {
            Some(f) => infos[i].name.to_lowercase().contains(f),
            None => true,
        })
        .collect();
    cands.sort_by_key(|&i| rank(infos[i].device_type));
    let Some(&best) = cands.first() else {
        return Err(match filter {
            Some(f) => GpuError::NoAdapter(format!(
                " whose name contains WGPU_ADAPTER_NAME={f:?} (adapters: {})",
                names()
            )),
            None => GpuError::NoAdapter(" (install a Vulkan driver, e.g. Mesa lavapipe)".into()),
        });
    };
    let b = &infos[best];
    let mut same: Vec<usize> = cands
        .into_iter()
        .filter(|&i| {
            let a = &infos[i];
            a.name == b.name && a.device_type == b.device_type && a.backend == b.backend
        })
        .collect();
    if same.len() < 2 || filter.is_some() {
        return Ok(best);
    }
    same.sort_by(|&x, &y| infos[x].device_pci_bus_id.cmp(&infos[y].device_pci_bus_id));
    Ok(match choice.local_rank {
        Some(p) => same[p % same.len()],
        None => same[0],
    })
}

/// The adapter's identity and the limits that matter to this engine, as JSON.
pub fn adapter_json(index: usize, info: &wgpu::AdapterInfo, l: &wgpu::Limits) -> serde_json::Value {
    json!({
        "index": index,
        "name": info.name,
        "backend": format!("{:?}", info.backend),
        "device_type": format!("{:?}", info.device_type),
        "driver": info.driver,
        "driver_info": info.driver_info,
        "vendor": info.vendor,
        "vendor_hex": format!("0x{:04x}", info.vendor),
        "device": info.device,
        "device_hex": format!("0x{:04x}", info.device),
        "device_pci_bus_id": info.device_pci_bus_id,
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
        max_storage_buffers_per_shader_stage: STORAGE_BINDINGS
            .max(base.max_storage_buffers_per_shader_stage),
        max_uniform_buffers_per_shader_stage: UNIFORM_BINDINGS
            .max(base.max_uniform_buffers_per_shader_stage),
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
/// a page apart and every step missed the caches), step-major (coalesced) on a GPU.
/// `ILCSWEEP_GPU_LAYOUT=arm|step` overrides it ([`EngineOptions::layout`](crate::engine::options::EngineOptions::layout)).
/// Results do not depend on it.
pub fn command_layout(info: &wgpu::AdapterInfo) -> CommandLayout {
    if info.device_type == wgpu::DeviceType::Cpu {
        CommandLayout::ArmMajor
    } else {
        CommandLayout::StepMajor
    }
}

/// Arms per invocation, on any adapter: one. Two arms in lockstep (`PAIR`) gave the compiler two
/// independent dependency chains and paid on lavapipe while the RK4 substep loop had a runtime
/// trip count; with it a pipeline constant, one arm per invocation is as fast or faster there
/// (+1 % to +18 % measured, docs/gpu.md) and a GPU keeps more invocations in flight.
/// `ILCSWEEP_GPU_ARMS_PER_INVOCATION=1|2` overrides it
/// ([`EngineOptions::arms_per_invocation`](crate::engine::options::EngineOptions::arms_per_invocation)).
pub fn default_arms_per_invocation() -> u32 {
    1
}

/// `s` on one line (whitespace runs, newlines included, as one space).
pub(super) fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn info(name: &str, t: wgpu::DeviceType, bus: &str) -> wgpu::AdapterInfo {
        wgpu::AdapterInfo {
            name: name.into(),
            device_pci_bus_id: bus.into(),
            ..wgpu::AdapterInfo::new(t, wgpu::Backend::Vulkan)
        }
    }

    fn pick(
        infos: &[wgpu::AdapterInfo],
        req: Option<usize>,
        env: &[(&str, &str)],
    ) -> Result<usize, GpuError> {
        use crate::engine::options::{EngineFlags, EngineOptions};
        let flags = EngineFlags {
            adapter: req,
            ..EngineFlags::default()
        };
        let env = |k: &str| {
            env.iter()
                .find(|(e, _)| *e == k)
                .map(|(_, v)| v.to_string())
        };
        let opts = EngineOptions::resolve(&flags, None, &env).expect("no bad values");
        choose_index(infos, &opts.adapter)
    }

    #[test]
    fn adapters_by_index_name_type_and_slurm() {
        use wgpu::DeviceType::*;
        let cpu = info("llvmpipe", Cpu, "");
        let h = |bus: &str| info("NVIDIA H100", DiscreteGpu, bus);
        // Eight identical GPUs, listed out of bus order, after a CPU adapter.
        let buses = [
            "0000:c1", "0000:01", "0000:41", "0000:81", "0000:e1", "0000:21", "0000:61", "0000:a1",
        ];
        let mut all = vec![cpu];
        all.extend(buses.iter().map(|b| h(b)));
        // Default: the first GPU in bus order (0000:01, index 2).
        assert_eq!(pick(&all, None, &[]).unwrap(), 2);
        // --adapter and ILCSWEEP_ADAPTER; --adapter wins.
        assert_eq!(
            pick(&all, Some(0), &[("ILCSWEEP_ADAPTER", "5")]).unwrap(),
            0
        );
        assert_eq!(pick(&all, None, &[("ILCSWEEP_ADAPTER", "5")]).unwrap(), 5);
        let e = pick(&all, Some(9), &[]).unwrap_err().to_string();
        assert!(
            e.starts_with("--adapter 9: no such adapter") && e.contains("8: NVIDIA H100"),
            "{e}"
        );
        let e = pick(&all, None, &[("ILCSWEEP_ADAPTER", "x")])
            .unwrap_err()
            .to_string();
        assert!(e.starts_with("ILCSWEEP_ADAPTER x:"), "{e}");
        // Slurm: CUDA_VISIBLE_DEVICES's first entry (in bus order), else SLURM_LOCALID.
        assert_eq!(
            pick(&all, None, &[("CUDA_VISIBLE_DEVICES", "3,4")]).unwrap(),
            7
        ); // bus order 3: 0000:61
        assert_eq!(pick(&all, None, &[("SLURM_LOCALID", "1")]).unwrap(), 6); // 0000:21
        assert_eq!(pick(&all, None, &[("SLURM_LOCALID", "9")]).unwrap(), 6); // modulo 8
        assert_eq!(
            pick(
                &all,
                None,
                &[("CUDA_VISIBLE_DEVICES", "0"), ("SLURM_LOCALID", "5")]
            )
            .unwrap(),
            2
        );
        // One GPU: Slurm's variables change nothing; a name filter wins over them.
        let two = vec![info("llvmpipe", Cpu, ""), h("0000:01")];
        assert_eq!(pick(&two, None, &[("SLURM_LOCALID", "3")]).unwrap(), 1);
        assert_eq!(
            pick(
                &all,
                None,
                &[("WGPU_ADAPTER_NAME", "llvm"), ("SLURM_LOCALID", "3")]
            )
            .unwrap(),
            0
        );
        assert!(pick(&[], None, &[]).is_err());
    }
}
