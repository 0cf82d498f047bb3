//! The engine a user chooses (`--backend`, [`Backend`]) and how it is opened from
//! [`EngineOptions`]: the GPU when an adapter is found, else the f64 CPU lane engine, with a note
//! saying so.

use crate::engine::options::EngineOptions;
use crate::engine::{cpu, gpu, lanes, Engine};

pub use crate::engine::options::Backend;

/// The engine `opts` ask for, and a note to print when `auto` fell back to the CPU. A bad
/// adapter choice is a usage error, whatever the backend (a bad chunk size or memory budget
/// already was, in [`EngineOptions::resolve`]).
pub fn select(opts: &EngineOptions) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    match opts.backend {
        Backend::Cpu => Ok((Box::new(lanes::LaneEngine::default()), None)),
        Backend::CpuScalar => Ok((Box::new(cpu::CpuEngine::default()), None)),
        Backend::Gpu => match gpu::GpuEngine::with_options(opts) {
            Ok(g) => Ok((Box::new(g), None)),
            Err(gpu::GpuError::Adapter(m)) => crate::usage!("{m}"),
            Err(e) => Err(anyhow::anyhow!("--backend gpu: {e}")),
        },
        Backend::Auto => match gpu::GpuEngine::with_options(opts) {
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
