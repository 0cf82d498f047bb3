//! Runs a plan's arms on an engine in chunks, so that memory for jobs stays bounded and a
//! later interruption/resume or sharding can split the work by arm range. Results depend only
//! on (seed, arm, trial), never on the chunking.

use std::time::Instant;

use crate::engine::progress::Progress;
use crate::engine::{ArmRecord, Engine};
use crate::setup::plan::{ArmJob, Plan};

/// A finished Monte Carlo run.
#[derive(Clone, Debug)]
pub struct RunResult {
    pub records: Vec<ArmRecord>,
    /// Seconds spent in the engine.
    pub engine_seconds: f64,
    /// Arm-steps simulated (diverged arms' skipped trials not counted).
    pub arm_steps: u64,
}

/// Runs the jobs `make(i)` for `i in 0..n` in chunks of `chunk` arms.
pub fn run_jobs(
    engine: &mut dyn Engine,
    plan: &Plan,
    n: u64,
    chunk: u64,
    make: &(dyn Fn(u64) -> ArmJob + Sync),
    progress: &Progress,
) -> anyhow::Result<RunResult> {
    use rayon::prelude::*;
    let mut records = Vec::with_capacity(n as usize);
    let mut engine_seconds = 0.0;
    let chunk = chunk.max(1);
    let mut start = 0;
    while start < n {
        let end = (start + chunk).min(n);
        let jobs: Vec<ArmJob> = (start..end).into_par_iter().map(make).collect();
        let t0 = Instant::now();
        let outs = engine.run_batch(&plan.sim, &jobs, progress)?;
        engine_seconds += t0.elapsed().as_secs_f64();
        for (i, (job, outcomes)) in jobs.into_iter().zip(outs).enumerate() {
            records.push(ArmRecord {
                arm: start + i as u64,
                x0: job.inputs.iter().map(|t| t.x0).collect(),
                outcomes,
            });
        }
        start = end;
    }
    Ok(RunResult {
        records,
        engine_seconds,
        arm_steps: progress.done(),
    })
}

/// Runs every arm of `plan`.
pub fn run_plan(
    engine: &mut dyn Engine,
    plan: &Plan,
    chunk: u64,
    progress: &Progress,
) -> anyhow::Result<RunResult> {
    run_jobs(engine, plan, plan.arms, chunk, &|i| plan.job(i), progress)
}
