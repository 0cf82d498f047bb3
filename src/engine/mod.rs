//! Engines run batches of arm jobs and return every trial's outcome. The CPU engine
//! ([`cpu::CpuEngine`], f64) is the reference; the GPU engine mirrors it in WGSL.

pub mod compare;
pub mod cpu;
pub mod gpu;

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
    /// The adapter the engine runs on (name, backend, limits), for manifest.json.
    fn adapter_info(&self) -> Option<serde_json::Value> {
        None
    }
    /// A note on how the run went that the manifest should record (e.g. a fallback to the CPU).
    fn note(&self) -> Option<String> {
        None
    }
}

use crate::cli::Backend;
use crate::plan::Plan;
use crate::runner::RunResult;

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

/// The arms a verify sample of `n` re-runs: `n` (at most all) evenly spaced over `0..arms`.
pub fn sample_arms(arms: u64, n: u64) -> Vec<u64> {
    let m = n.min(arms);
    match m {
        0 => Vec::new(),
        1 => vec![0],
        _ => (0..m).map(|k| k * (arms - 1) / (m - 1)).collect(),
    }
}

/// Re-runs up to `n` arms of a GPU run on the f64 CPU engine and reports the largest deviation
/// (JSON for manifest.json), warning on stderr beyond tolerance. Nothing to do for a CPU run.
pub fn verify_sample(
    engine: &dyn Engine,
    plan: &Plan,
    result: &RunResult,
    n: u64,
) -> anyhow::Result<serde_json::Value> {
    let (v, ok, arms) = verify_quiet(engine, plan, result, n)?;
    if !ok {
        eprintln!(
            "warning: on {arms} sampled arms the GPU run differs from the f64 CPU reference beyond tolerance in {} of {} metric values and {} divergence flags; see manifest.json verify (an ill-conditioned configuration amplifies f32 rounding: `ilcsweep check` tells the two apart, docs/gpu.md)",
            v["values_beyond_tolerance"],
            v["trials_compared"].as_u64().unwrap_or(0) * 9,
            v["divergence_flags_disagree"]
        );
    }
    Ok(v)
}

/// [`verify_sample`] without the warning: the JSON report, whether it is within tolerance, and
/// how many arms were compared.
pub fn verify_quiet(
    engine: &dyn Engine,
    plan: &Plan,
    result: &RunResult,
    n: u64,
) -> anyhow::Result<(serde_json::Value, bool, usize)> {
    if engine.backend() == "cpu" || n == 0 {
        let note = if n == 0 {
            "skipped (--verify 0)"
        } else {
            "not needed: the run is on the CPU reference"
        };
        return Ok((serde_json::json!({"arms": 0, "note": note}), true, 0));
    }
    let arms = sample_arms(plan.arms, n);
    let jobs: Vec<_> = arms.iter().map(|&a| plan.job(a)).collect();
    let mut cpu = cpu::CpuEngine::default();
    let outs = cpu.run_batch(&plan.sim, &jobs, &Progress::hidden())?;
    let mut dev = compare::Deviation::new(plan.sim.dt);
    for (&a, c) in arms.iter().zip(&outs) {
        let rec = result
            .records
            .iter()
            .find(|r| r.arm == a)
            .ok_or_else(|| anyhow::anyhow!("verify: arm {a} missing from the run's records"))?;
        dev.add(a, &rec.outcomes, c);
    }
    let mut v = dev.to_json();
    v["sampled_arms"] = serde_json::json!(arms);
    Ok((v, dev.ok(), arms.len()))
}
