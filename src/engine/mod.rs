//! Engines: what runs a batch of arm jobs and returns every trial's outcome. The [`Engine`]
//! trait, the [`Backend`] a user chooses and [`select`]ion between them; the f64 CPU reference
//! ([`cpu::CpuEngine`]), the GPU engine that mirrors it in WGSL ([`gpu::GpuEngine`]), the
//! tolerances between the two ([`compare`]) and the progress bar engines advance ([`progress`]).
//!
//! May use: `physics`, `setup`. Knows nothing of studies, statistics, files or the command line.

pub mod compare;
pub mod cpu;
pub mod gpu;
pub mod progress;

use crate::engine::progress::Progress;
use crate::physics::rollout::{SimParams, TrialOutcome};
use crate::setup::plan::ArmJob;

/// The outcomes of one arm, one per trial.
pub type ArmOutcomes = Vec<TrialOutcome>;

/// Something that runs arm jobs.
pub trait Engine {
    /// `"cpu"` or `"gpu"`.
    fn backend(&self) -> &'static str;
    /// A human-readable description (adapter name, precision, threads).
    fn describe(&self) -> String;
    /// Runs every trial of every job; the result is in the order of `jobs`. Results must not
    /// depend on how the caller splits jobs into batches.
    fn run_batch(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> anyhow::Result<Vec<ArmOutcomes>>;
    /// The adapter the engine runs on (name, backend, limits), for manifest.json.
    fn adapter_info(&self) -> Option<serde_json::Value> {
        None
    }
    /// A note on how the run went that the manifest should record (e.g. a fallback to the CPU).
    fn note(&self) -> Option<String> {
        None
    }
}

/// Which engine runs the arms.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// The GPU when an adapter is found, otherwise the CPU engine.
    Auto,
    /// The GPU engine (wgpu); an error if no adapter is found.
    Gpu,
    /// The f64 CPU reference engine.
    Cpu,
}

/// The engine for a `--backend` choice, and a note to print when `auto` fell back to the CPU.
pub fn select(
    backend: Backend,
    chunk_arms: Option<u64>,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    if chunk_arms == Some(0) {
        anyhow::bail!("--chunk-arms 0: must be at least 1");
    }
    match backend {
        Backend::Cpu => Ok((Box::new(cpu::CpuEngine::default()), None)),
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
                Box::new(cpu::CpuEngine::default()),
                Some(format!(
                    "--backend auto: no usable GPU ({e}); running on the CPU engine"
                )),
            )),
        },
    }
}
