//! The engine a user chooses (`--backend`) and how it is opened: the GPU when an adapter is
//! found, else the f64 CPU lane engine, with a note saying so.

use crate::engine::{cpu, gpu, lanes, Engine};

/// Which engine runs the arms.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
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
pub fn select(
    backend: Backend,
    chunk_arms: Option<u64>,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    if chunk_arms == Some(0) {
        crate::usage!("--chunk-arms 0: must be at least 1");
    }
    match backend {
        Backend::Cpu => Ok((Box::new(lanes::LaneEngine::default()), None)),
        Backend::CpuScalar => Ok((Box::new(cpu::CpuEngine::default()), None)),
        Backend::Gpu => Ok((
            Box::new(
                gpu::GpuEngine::new(chunk_arms, false)
                    .map_err(|e| anyhow::anyhow!("--backend gpu: {e}"))?,
            ),
            None,
        )),
        Backend::Auto => match gpu::GpuEngine::new(chunk_arms, true) {
            Ok(g) => Ok((Box::new(g), None)),
            Err(e) => Ok((
                Box::new(lanes::LaneEngine::default()),
                Some(format!(
                    "--backend auto: no usable GPU ({e}); running on the CPU engine"
                )),
            )),
        },
    }
}
