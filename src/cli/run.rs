//! `ilcsweep run`: arguments → [`RunSpec`] → [`run_study::run`] → the per-trial table.

use std::path::Path;

use crate::cli::args::{ConfigArgs, EngineArgs};
use crate::cli::study_args::StudyArgs;
use crate::physics::metric::{TAIL1, TAIL2, T_TRACK};
use crate::runtime::run_study::{self, RunOutcome};
use crate::runtime::Invocation;
use crate::stats::convergence::PointStats;
use crate::study::spec::RunSpec;

/// The run's arguments.
pub struct RunArgs<'a> {
    pub cfg: &'a ConfigArgs,
    pub arms: Option<u64>,
    pub engine: &'a EngineArgs,
    pub rows_plant: bool,
    pub point: Option<&'a str>,
    pub study: &'a StudyArgs,
    pub out: &'a Path,
}

/// `ilcsweep run`.
pub fn cmd_run(a: &RunArgs) -> anyhow::Result<()> {
    let spec = spec(a)?;
    let inv = a.study.invocation(a.out, a.engine.quiet)?;
    report(run_study::run(&spec, &inv)?);
    Ok(())
}

/// Runs a recorded run spec (a bare `--resume`, a merge) into `inv` and prints its table.
pub fn run_recorded(spec: &RunSpec, inv: &Invocation) -> anyhow::Result<()> {
    report(run_study::run(spec, inv)?);
    Ok(())
}

/// The run's spec: the configuration (a study point's, with `--point`) with `--arms`,
/// `--rows` and the `--set`s, and the engine.
fn spec(a: &RunArgs) -> anyhow::Result<RunSpec> {
    let mut extra: Vec<String> = a
        .arms
        .map(|n| format!("sim.arms={n}"))
        .into_iter()
        .collect();
    extra.extend(a.study.sets());
    let (plan, taken) = match a.cfg.resumed(a.study.resume.as_deref(), "run")? {
        Some(base) if a.point.is_none() => (a.cfg.plan_over(Some(base), &extra)?, None),
        _ => crate::cli::point::plan(a.cfg, a.point, &extra)?,
    };
    Ok(RunSpec {
        config: plan.config,
        rows_plant: a.rows_plant,
        chunk: a.study.chunk_units()?,
        engine: a.engine.choice(),
        from_point: taken.map(|t| t.record),
    })
}

/// The table and the one-line summary of a finished run, or a shard's line.
pub fn report(o: RunOutcome) {
    let d = match o {
        RunOutcome::Shard(s) => return println!("{s}"),
        RunOutcome::Done(d) => d,
    };
    print_run_table(&d.stats);
    println!(
        "{} arms × {} trials × {} steps on {} in {:.2} s ({:.3e} arm-steps/s); wrote {} ({})",
        d.plan.arms,
        d.plan.trials,
        d.plan.sim.steps,
        d.engine,
        d.engine_seconds,
        d.rate(),
        d.out.display(),
        d.files.join(", ")
    );
}

/// Prints the per-trial table of a run (trials numbered from 1): the shares of arms diverged and
/// never tracked, the tracking time over every arm (failed arms +∞, printed "inf") and the tail
/// errors' medians over every arm (a diverged arm +∞).
pub fn print_run_table(stats: &PointStats) {
    let f = |v: Option<f64>, p: usize| match v {
        Some(x) if x == f64::INFINITY => "inf".to_string(),
        Some(x) => format!("{x:.p$}"),
        None => "-".to_string(),
    };
    let e = |v: Option<f64>| match v {
        Some(x) if x == f64::INFINITY => "inf".to_string(),
        Some(x) => format!("{x:.2e}"),
        None => "-".to_string(),
    };
    println!(
        "trial  diverged   never  t_track p50 [p5, p95] (s)   tail1 p50 (rad)  tail2 p50 (rad)"
    );
    for s in &stats.trials {
        let t = &s.all[T_TRACK];
        println!(
            "{:>5}  {:>7.1}%  {:>5.1}%  {:>6} [{:>6}, {:>6}]        {:>10}       {:>10}",
            s.trial + 1,
            100.0 * s.diverged_fraction(),
            100.0 * s.never_fraction(),
            f(t.p50, 3),
            f(t.p5, 3),
            f(t.p95, 3),
            e(s.all[TAIL1].p50),
            e(s.all[TAIL2].p50),
        );
    }
}
