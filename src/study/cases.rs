//! The paper's cases (`setup::cases`) run: each a Monte Carlo run of the same sampled arms
//! ([`run_cases`]), and the typical arms replayed step by step for the figures
//! ([`typical_series`]). The claims over them are in `stats::claims`, the files in
//! `output::paper`.

use anyhow::Context;

use crate::engine::progress::Progress;
use crate::engine::Engine;
use crate::setup::cases::{Case, TRIALS};
use crate::setup::plan::Plan;
use crate::setup::table;
use crate::stats::claims::CaseRun;
use crate::study::runner;

/// Runs every case on `engine` with `arms` arms each.
pub fn run_cases(
    engine: &mut dyn Engine,
    cases: Vec<Case>,
    arms: u64,
    seed: u64,
    quiet: bool,
    verify: u64,
) -> anyhow::Result<Vec<CaseRun>> {
    let plans: Vec<Plan> = cases
        .iter()
        .map(|c| {
            let mut sets = c.sets();
            sets.push(format!("sim.arms={arms}"));
            sets.push(format!("sim.trials={TRIALS}"));
            sets.push(format!("sim.seed={seed}"));
            let (cfg, _) = table::load(None, "paper", &sets)?;
            Plan::new(cfg).with_context(|| format!("case {}", c.id()))
        })
        .collect::<anyhow::Result<_>>()?;
    let total: u64 = plans
        .iter()
        .map(|p| p.arms * p.trials as u64 * p.sim.steps as u64)
        .sum();
    let progress = Progress::new(total, !quiet, "reproduce");
    let mut out = Vec::new();
    for (case, plan) in cases.into_iter().zip(plans) {
        let batch = engine.preferred_chunk();
        let res = runner::run_plan(engine, &plan, batch, &progress)?;
        let (v, ok, _) = crate::study::verify::verify_quiet(engine, &plan, &res.records, verify)?;
        out.push(CaseRun {
            case,
            plan,
            records: res.records,
            verify: (v, ok),
        });
    }
    progress.finish();
    Ok(out)
}

/// A decimated time series of one arm: `(case, trial, t, q1, q2, yd1, yd2)` rows.
pub fn typical_series(
    case: &Case,
    plan: &Plan,
    arm: u64,
    trials: &[usize],
    every: usize,
) -> Vec<(String, usize, [f64; 5])> {
    let states: Vec<_> = (0..plan.states_per_arm() as u32)
        .map(|j| plan.initial_state(arm, j))
        .collect();
    let tr = crate::study::trace::trace_arm(plan, arm, &states);
    tr.samples
        .iter()
        .filter(|s| {
            trials.contains(&(s.trial as usize)) && (s.row.n as usize).is_multiple_of(every)
        })
        .map(|s| {
            (
                case.id(),
                s.trial as usize,
                [s.row.t, s.row.x[0], s.row.x[1], s.row.yd[0], s.row.yd[1]],
            )
        })
        .collect()
}
