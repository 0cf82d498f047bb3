//! `ilcsweep run`: a Monte Carlo run of one configuration.

use std::path::{Path, PathBuf};
use std::time::Instant;

use serde_json::json;

use crate::cli::args::{ConfigArgs, EngineArgs};
use crate::cli::stream::{self, Spec, Streamed};
use crate::cli::study::{self, StudyArgs};
use crate::engine::EngineKind;
use crate::output::rows::{self as rows_out, PlantOf, RowsLayout};
use crate::output::store::StudyDir;
use crate::output::{files, run, study_figures};
use crate::setup::config::Rows;
use crate::setup::plan::Plan;
use crate::stats::convergence::PointStats;
use crate::stats::state::StatsMode;
use crate::study::chunks::WorkList;
use crate::study::verify;

pub fn cmd_run(
    cfg: &ConfigArgs,
    arms: Option<u64>,
    eargs: &EngineArgs,
    rows_plant: bool,
    point: Option<&str>,
    sargs: &StudyArgs,
    out: &Path,
) -> anyhow::Result<()> {
    let resume = sargs.resume.clone();
    let out: PathBuf = resume.clone().unwrap_or_else(|| out.to_path_buf());
    let mut extra: Vec<String> = arms.map(|a| format!("sim.arms={a}")).into_iter().collect();
    extra.extend(sargs.sets());
    let (plan, taken) = crate::cli::point::plan(cfg, point, &extra)?;
    eargs.check_horizon(plan.sim.steps)?;
    let chunk = sargs.chunk_units()?;
    study::check_out_dir(&out, sargs)?;
    let recorded = match &resume {
        Some(d) => Some((d.as_path(), study::resume_manifest(d, "run")?)),
        None => None,
    };
    let shard = study::shard_for(sargs, recorded.as_ref().map(|(_, m)| m))?;
    let k = plan.trials as u64;
    let metrics = &plan.config.metrics;
    let mode = StatsMode::for_study(plan.arms, plan.trials, metrics.exact_values);
    let rows = plan.config.output.rows;
    let values = plan
        .arms
        .saturating_mul(StatsMode::values_per_arm(plan.trials));
    let arm_trials = plan.arms.saturating_mul(k) / shard.map_or(1, |s| s.count);
    study::check_fits(&out, rows, arm_trials, values, mode, 1, chunk * k)?;
    for w in &plan.warnings {
        eprintln!("warning: {w}");
    }
    let (mut eng, note) = study::engine_for(sargs, eargs, &plan.config)?;
    study::check_engine(eng.as_ref(), plan.sim.steps)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let plant = |_: usize, a: u64| plan.plant_of(a);
    let backend = eng.backend();
    let mut spec = run_spec(
        &plan, eargs, rows_plant, chunk, mode, recorded, backend, &plant,
    )?;
    spec.shard = shard.map(|s| (s, spec.work.shard_chunks(s.index, s.count)));
    spec.batch_arms = study::batch_arms(eng.as_ref());
    let t0 = Instant::now();
    let dir = StudyDir::new(&out);
    let res = stream::stream(eng.as_mut(), &spec, &dir, resume.is_some())?;
    if spec.shard.is_some() {
        return stream::finish_shard(&spec, &dir, &res, eng.as_ref());
    }
    let verify = verify::verify_sample(eng.as_ref(), &plan, &res.sampled[0], eargs.verify)?;
    let stats = res.states[0].finish((plan.rho.eq16, plan.rho.u_model));
    let mut extra = serde_json::Map::new();
    extra.insert("backend".into(), json!(eng.backend()));
    extra.insert("engine".into(), json!(eng.describe()));
    extra.insert("backend_note".into(), json!(eng.note().or(note)));
    extra.insert("adapter".into(), json!(eng.adapter_info()));
    extra.insert("arms_on_cpu".into(), json!(eng.arms_on_cpu()));
    extra.insert("verify".into(), verify);
    if let Some(t) = taken {
        extra.insert("from_point".into(), t.record);
    }
    let written = write_run_files(&dir, &spec, &stats, &res, t0, extra)?;
    print_run_table(&stats);
    println!(
        "{} arms × {} trials × {} steps on {} in {:.2} s ({:.3e} arm-steps/s); wrote {} ({})",
        plan.arms,
        plan.trials,
        plan.sim.steps,
        eng.describe(),
        res.engine_seconds,
        res.arm_steps as f64 / res.engine_seconds.max(1e-12),
        out.display(),
        written.join(", ")
    );
    Ok(())
}

/// The streamed study of a run: its work list, rows, verify sample and starting manifest (with
/// the identity that resume checks against `recorded`).
fn run_spec<'a>(
    plan: &'a Plan,
    eargs: &EngineArgs,
    rows_plant: bool,
    chunk: u64,
    mode: StatsMode,
    recorded: Option<(&Path, serde_json::Value)>,
    backend: EngineKind,
    plant: PlantOf<'a>,
) -> anyhow::Result<Spec<'a>> {
    let rows = plan.config.output.rows;
    let ident = study::identity(
        "run",
        serde_json::to_value(&plan.config)?,
        json!({"rows_plant": rows_plant, "verify": eargs.verify}),
        chunk,
        mode,
        backend,
    );
    if let Some((dir, m)) = &recorded {
        study::check_identity(dir, &m["identity"], &ident)?;
    }
    let mut man = run::manifest_base(plan, "run");
    man.insert("identity".into(), ident);
    man.insert(
        "resume".into(),
        recorded
            .as_ref()
            .map_or_else(study::resume_record, |(_, m)| m["resume"].clone()),
    );
    man.insert("rows".into(), json!(rows.name()));
    man.insert("statistics".into(), json!(mode.name()));
    let spec = Spec {
        work: WorkList::run(plan, chunk),
        points: 1,
        mode,
        rows,
        layout: RowsLayout {
            with_point: false,
            plant: rows_plant.then_some(plant),
        },
        sampled: verify::arms_to_keep(plan.arms, eargs.verify)
            .into_iter()
            .map(|a| (0, a))
            .collect(),
        manifest: man,
        quiet: eargs.quiet,
        label: "run",
        shard: None,
        batch_arms: 0,
        resume_dir: None,
        shared: false,
    };
    Ok(spec)
}

/// Writes a finished run's files (rows, summaries, plots, the complete manifest with `extra`)
/// and removes the chunks' rows; returns the files written.
fn write_run_files(
    dir: &StudyDir,
    spec: &Spec,
    stats: &PointStats,
    res: &Streamed,
    t0: Instant,
    mut extra: serde_json::Map<String, serde_json::Value>,
) -> anyhow::Result<Vec<String>> {
    let out = dir.root.as_path();
    let mut written = write_rows(dir, spec, spec.rows)?;
    files::write_atomic(&out.join("summary.csv"), &run::summary_csv(stats)?)?;
    files::write_json(&out.join("summary.json"), &run::summary_json(stats))?;
    let figs = study_figures::write_run_plots(out, stats, &res.states[0])?;
    written.extend(["summary.csv", "summary.json"].map(String::from));
    written.extend(figs.iter().map(|f| f.file.clone()));
    written.push("manifest.json".into());
    let plots: Vec<_> = figs
        .iter()
        .map(|f| json!({"file": f.file, "caption": f.caption}))
        .collect();
    extra.insert("timings".into(), timings(t0.elapsed().as_secs_f64(), res));
    extra.insert("plots".into(), json!(plots));
    extra.insert("files".into(), json!(written));
    files::write_json(
        &out.join("manifest.json"),
        &stream::finish_manifest(spec, extra),
    )?;
    dir.remove_rows()?;
    Ok(written)
}

/// The timings of a streamed study for manifest.json (engine time over every chunk, resumed
/// ones included; wall time of this invocation).
pub fn timings(wall: f64, res: &Streamed) -> serde_json::Value {
    json!({
        "wall_s": wall,
        "engine_s": res.engine_seconds,
        "arm_steps": res.arm_steps,
        "arm_steps_per_s": res.arm_steps as f64 / res.engine_seconds.max(1e-12),
        "chunks": res.chunks,
        "chunks_resumed": res.resumed,
        "peak_rss_bytes": study::peak_rss_bytes(),
    })
}

/// Assembles the chunks' rows into trials.csv or trials.parquet; returns the file written.
pub fn write_rows(dir: &StudyDir, spec: &Spec, rows: Rows) -> anyhow::Result<Vec<String>> {
    let Some(ext) = stream::rows_ext(rows) else {
        return Ok(Vec::new());
    };
    let parts: Vec<PathBuf> = (0..spec.work.chunks())
        .map(|c| dir.rows_path(c, ext))
        .collect();
    let name = format!("trials.{ext}");
    let dest = dir.root.join(&name);
    match rows {
        Rows::Csv => rows_out::assemble_csv(&dest, &rows_out::csv_header(spec.layout)?, &parts)?,
        _ => rows_out::assemble_parquet(&dest, spec.layout, &parts)?,
    }
    Ok(vec![name])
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
