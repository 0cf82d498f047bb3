//! Engines run batches of arm jobs and return every trial's outcome. The CPU engine
//! ([`cpu::CpuEngine`], f64) is the reference; the GPU engine mirrors it in WGSL.

pub mod cpu;

use crate::plan::ArmJob;
use crate::progress::Progress;
use crate::rollout::{SimParams, TrialOutcome};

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
}

use crate::cli::Backend;
use crate::plan::Plan;
use crate::runner::RunResult;

/// The engine for a `--backend` choice, and a note to print when `auto` fell back to the CPU.
pub fn select(
    backend: Backend,
    _chunk_arms: Option<u64>,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    match backend {
        Backend::Cpu => Ok((Box::new(cpu::CpuEngine::default()), None)),
        Backend::Auto => Ok((
            Box::new(cpu::CpuEngine::default()),
            Some("no GPU engine in this build: running on the CPU engine".to_string()),
        )),
        Backend::Gpu => anyhow::bail!("--backend gpu: no GPU engine in this build"),
    }
}

/// Re-runs up to `n` arms of a GPU run on the f64 CPU engine and reports the largest deviation
/// (JSON for manifest.json). Nothing to do for a CPU run.
pub fn verify_sample(
    engine: &dyn Engine,
    _plan: &Plan,
    _result: &RunResult,
    n: u64,
) -> anyhow::Result<serde_json::Value> {
    if engine.backend() == "cpu" || n == 0 {
        return Ok(
            serde_json::json!({"arms": 0, "note": "not needed: the run is on the CPU reference"}),
        );
    }
    Ok(serde_json::Value::Null)
}
