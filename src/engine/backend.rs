//! The engine a user chooses (`--backend`) and how it is opened: the GPU when an adapter is
//! found, else the f64 CPU lane engine, with a note saying so.

use crate::engine::{cpu, gpu, lanes, Engine};

/// Which engine runs the arms.
#[derive(
    clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "kebab-case")]
pub enum Backend {
    /// The GPU when an adapter is found, otherwise the CPU engine.
    Auto,
    /// The GPU engine (wgpu); an error if no adapter is found.
    Gpu,
    /// The f64 CPU engine, several arms per thread in SIMD lanes (same results as `cpu-scalar`).
    Cpu,
    /// The f64 CPU reference engine, one arm per thread in scalar code (the readable reference).
    CpuScalar,
}

/// The engine for a `--backend` choice, and a note to print when `auto` fell back to the CPU.
/// `gpu` says how to open the GPU engine (its `fallback` is set here). A bad adapter choice or
/// memory budget is a usage error, whatever the backend.
pub fn select(
    backend: Backend,
    gpu: &gpu::GpuOptions,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    if gpu.chunk_arms == Some(0) {
        crate::usage!("--chunk-arms 0: must be at least 1");
    }
    if gpu.memory_budget == Some(0) {
        crate::usage!("--gpu-memory 0: must be at least 1 MiB");
    }
    let open = |fallback: bool| {
        gpu::GpuEngine::with_options(&gpu::GpuOptions {
            fallback,
            ..gpu.clone()
        })
    };
    match backend {
        Backend::Cpu => Ok((Box::new(lanes::LaneEngine::default()), None)),
        Backend::CpuScalar => Ok((Box::new(cpu::CpuEngine::default()), None)),
        Backend::Gpu => match open(false) {
            Ok(g) => Ok((Box::new(g), None)),
            Err(gpu::GpuError::Adapter(m)) => crate::usage!("{m}"),
            Err(e) => Err(anyhow::anyhow!("--backend gpu: {e}")),
        },
        Backend::Auto => match open(true) {
            Ok(g) => Ok((Box::new(g), None)),
            Err(gpu::GpuError::Adapter(m)) => crate::usage!("{m}"),
            Err(e) => Ok((
                Box::new(lanes::LaneEngine::default()),
                Some(format!(
                    "--backend auto: no usable GPU ({e}); running on the CPU engine"
                )),
            )),
        },
    }
}
