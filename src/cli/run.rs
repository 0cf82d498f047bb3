//! `ilcsweep run`: a Monte Carlo run of one configuration.

use std::path::Path;
use std::time::Instant;

use serde_json::json;

use crate::cli::args::{select_engine, ConfigArgs, EngineArgs};
use crate::engine::progress::Progress;
use crate::output::{files, run, study_figures};
use crate::stats::convergence::{self, PointStats};
use crate::study::{runner, verify};

pub fn cmd_run(
    cfg: &ConfigArgs,
    arms: Option<u64>,
    eargs: &EngineArgs,
    rows_plant: bool,
    out: &Path,
) -> anyhow::Result<()> {
    let extra: Vec<String> = arms.map(|a| format!("sim.arms={a}")).into_iter().collect();
    let plan = cfg.plan(&extra)?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let (mut eng, note) = select_engine(eargs)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let total = plan.arms * plan.trials as u64 * plan.sim.steps as u64;
    let progress = Progress::new(total, !eargs.quiet, "run");
    let t0 = Instant::now();
    let result = runner::run_plan(eng.as_mut(), &plan, runner::DEFAULT_CHUNK, &progress)?;
    progress.finish();
    let verify = verify::verify_sample(eng.as_ref(), &plan, &result.records, eargs.verify)?;
    let wall = t0.elapsed().as_secs_f64();
    let note = eng.note().or(note);

    let stats = convergence::point_stats(&plan, &result.records);
    let trials_csv = run::trials_csv_plant(&result.records, rows_plant.then_some(&plan))?;
    let summary_csv = run::summary_csv(&stats)?;
    let mut man = run::manifest_base(&plan, "run");
    man.insert("backend".into(), json!(eng.backend()));
    man.insert("engine".into(), json!(eng.describe()));
    man.insert("backend_note".into(), json!(note));
    man.insert("adapter".into(), json!(eng.adapter_info()));
    man.insert(
        "timings".into(),
        json!({
            "wall_s": wall,
            "engine_s": result.engine_seconds,
            "arm_steps": result.arm_steps,
            "arm_steps_per_s": result.arm_steps as f64 / result.engine_seconds.max(1e-12),
        }),
    );
    man.insert("verify".into(), verify);
    files::prepare_dir(out)?;
    files::write_atomic(&out.join("trials.csv"), &trials_csv)?;
    files::write_atomic(&out.join("summary.csv"), &summary_csv)?;
    files::write_json(&out.join("summary.json"), &run::summary_json(&stats))?;
    let figs = study_figures::write_run_plots(out, &stats, &result.records, plan.sim.tol)?;
    let mut written: Vec<String> = ["trials.csv", "summary.csv", "summary.json"]
        .map(String::from)
        .to_vec();
    written.extend(figs.iter().map(|f| f.file.clone()));
    written.push("manifest.json".into());
    man.insert(
        "plots".into(),
        json!(figs
            .iter()
            .map(|f| json!({"file": f.file, "caption": f.caption}))
            .collect::<Vec<_>>()),
    );
    man.insert("files".into(), json!(written));
    files::write_json(&out.join("manifest.json"), &serde_json::Value::Object(man))?;
    print_run_table(&stats);
    println!(
        "{} arms × {} trials × {} steps on {} in {:.2} s ({:.3e} arm-steps/s); wrote {} ({})",
        plan.arms,
        plan.trials,
        plan.sim.steps,
        eng.describe(),
        result.engine_seconds,
        result.arm_steps as f64 / result.engine_seconds.max(1e-12),
        out.display(),
        written.join(", ")
    );
    Ok(())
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
        let t = &s.all[8];
        println!(
            "{:>5}  {:>7.1}%  {:>5.1}%  {:>6} [{:>6}, {:>6}]        {:>10}       {:>10}",
            s.trial + 1,
            100.0 * s.diverged_fraction(),
            100.0 * s.never_fraction(),
            f(t.p50, 3),
            f(t.p5, 3),
            f(t.p95, 3),
            e(s.all[4].p50),
            e(s.all[5].p50),
        );
    }
}
