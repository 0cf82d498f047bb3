//! `ilcsweep sweep`: a grid of configurations over the same sampled arms.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::bail;
use clap::Args;
use serde_json::json;


use crate::cli::select_engine;
use crate::cli::ConfigArgs;
use crate::cli::EngineArgs;
use crate::engine::progress::Progress;
use crate::output::figures;
use crate::output::files;
use crate::output::run;
use crate::output::sweep as sweep_files;
use crate::output::sweep_report;
use crate::setup::config;
use crate::stats::convergence;
use crate::stats::objective;
use crate::study::grid;
use crate::study::runner;
use crate::study::sweep;
use crate::study::verify;

/// Options of `sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// A grid axis KEY=VALUES: VALUES is v1,v2,... or start:stop:count; KEY an alias (gamma,
    /// gamma_p, gamma_d, gamma1, gamma_p2, a, h, ...) or any numeric key path (repeatable).
    #[arg(long = "grid", value_name = "KEY=VALUES")]
    pub grid: Vec<String>,
    /// Monte Carlo arms per grid point (sets sweep.arms_per_point).
    #[arg(long, value_name = "N")]
    pub arms_per_point: Option<u64>,
    /// What best.json minimises: STAT-METRIC (e.g. p95-t-track, p50-tail), diverged, or itc-STAT
    /// (sets sweep.objective).
    #[arg(long, value_name = "OBJECTIVE")]
    pub objective: Option<String>,
    /// The summary drawn in heatmap.svg, as an objective (default: the objective).
    #[arg(long, value_name = "OBJECTIVE")]
    pub heatmap: Option<String>,
    /// The heatmap's two axes X,Y by name (default: the first two axes).
    #[arg(long, value_name = "X,Y")]
    pub heatmap_axes: Option<String>,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
}

pub fn cmd_sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let sets = a.cfg.overrides();
    let (base, _) = config::load(a.cfg.config.as_deref(), &a.cfg.preset, &sets)?;
    let file_axes = grid::axes_from_config(&base.sweep.grid)?;
    let cli_axes = a
        .grid
        .iter()
        .map(|g| grid::parse_grid_arg(g))
        .collect::<Result<Vec<_>, _>>()?;
    let axes = grid::combine_axes(file_axes, cli_axes)?;
    let arms = a.arms_per_point.unwrap_or(base.sweep.arms_per_point);
    let obj_name = a.objective.clone().unwrap_or(base.sweep.objective.clone());
    let objective = objective::Objective::parse(&obj_name)?;
    let heat_value = match &a.heatmap {
        Some(h) => objective::Objective::parse(h).map_err(|e| {
            anyhow::anyhow!("{}", e.to_string().replace("--objective", "--heatmap"))
        })?,
        None => objective.clone(),
    };
    let heat_axes = match &a.heatmap_axes {
        Some(s) => {
            let names: Vec<&str> = s.split(',').map(str::trim).collect();
            let find = |n: &str| axes.iter().position(|x| x.name == n);
            match names.as_slice() {
                [x, y] if x != y => match (find(x), find(y)) {
                    (Some(ix), Some(iy)) => Some((ix, iy)),
                    _ => bail!(
                        "--heatmap-axes {s}: both must be grid axes (have: {})",
                        axes.iter()
                            .map(|x| x.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                },
                _ => bail!("--heatmap-axes {s}: expected two different axis names X,Y"),
            }
        }
        None => (axes.len() >= 2).then_some((0, 1)),
    };
    let points = sweep::build_points(&base, &axes, arms)?;
    let mut warned: Vec<String> = Vec::new();
    for p in &points {
        for w in &p.plan.warnings {
            if !warned.contains(w) {
                eprintln!(
                    "warning: grid point {} ({}): {w}",
                    p.index,
                    grid::point_label(&axes, &p.values)
                );
                warned.push(w.clone());
            }
        }
    }
    let (mut eng, note) = select_engine(&a.engine)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let total: u64 = points
        .iter()
        .map(|p| arms * p.plan.trials as u64 * p.plan.sim.steps as u64)
        .sum();
    let sizes: Vec<u64> = points
        .iter()
        .map(|p| p.plan.trials as u64 * p.plan.sim.steps as u64)
        .collect();
    let mut progress = Progress::new(total, !a.engine.quiet, "sweep");
    if sizes.iter().all(|s| *s == sizes[0]) {
        progress = progress.with_arm_size(sizes[0]);
    }
    let t0 = Instant::now();
    let run = sweep::run_points(
        eng.as_mut(),
        &points,
        arms,
        runner::DEFAULT_CHUNK,
        &progress,
    )?;
    progress.finish();
    let verify = verify::verify_on_cpu(eng.backend(), &points, &run.records, a.engine.verify)?;
    let stats: Vec<convergence::PointStats> = points
        .iter()
        .zip(&run.records)
        .map(|(p, r)| convergence::point_stats(&p.plan, r))
        .collect();
    let order = objective::rank(&objective, &stats);

    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(run::trials_header(true))?;
    for (p, recs) in run.records.iter().enumerate() {
        for r in recs {
            run::write_arm_rows(&mut w, Some(p as u64), r.arm, r)?;
        }
    }
    let trials_csv = w.into_inner()?;
    let points_csv = sweep_files::points_csv(&axes, &points)?;
    let summary_csv = sweep_files::summary_csv(&axes, &points, &stats)?;
    let conv_csv = sweep_files::convergence_csv(&axes, &points, &stats)?;
    let best = sweep_files::best_json(&axes, &points, &stats, &objective, &order, 10);
    let wall = t0.elapsed().as_secs_f64();
    let rate = run.arm_steps as f64 / run.engine_seconds.max(1e-12);

    let mut man = run::manifest_base(&points[0].plan, "sweep");
    man.insert("arms".into(), json!(arms * points.len() as u64));
    man.insert("arms_per_point".into(), json!(arms));
    man.insert("points".into(), json!(points.len()));
    man.insert(
        "axes".into(),
        json!(axes
            .iter()
            .map(|x| json!({"name": x.name, "keys": x.targets.iter().map(|t| t.display()).collect::<Vec<_>>(), "values": x.values}))
            .collect::<Vec<_>>()),
    );
    man.insert(
        "config".into(),
        serde_json::to_value(&base).unwrap_or_default(),
    );
    man.insert("objective".into(), json!(objective.name()));
    man.insert("backend".into(), json!(eng.backend()));
    man.insert("engine".into(), json!(eng.describe()));
    man.insert("backend_note".into(), json!(note));
    man.insert("warnings".into(), json!(warned));
    man.insert("verify".into(), verify);
    man.insert(
        "timings".into(),
        json!({
            "wall_s": wall,
            "engine_s": run.engine_seconds,
            "arm_steps": run.arm_steps,
            "arm_steps_per_s": rate,
            "batches": run.batches,
        }),
    );
    files::prepare_dir(&a.out)?;
    files::write_atomic(&a.out.join("points.csv"), &points_csv)?;
    files::write_atomic(&a.out.join("trials.csv"), &trials_csv)?;
    files::write_atomic(&a.out.join("summary.csv"), &summary_csv)?;
    files::write_atomic(&a.out.join("convergence.csv"), &conv_csv)?;
    files::write_json(&a.out.join("best.json"), &best)?;
    let heat = heat_axes.map(|(x, y)| figures::HeatmapSpec {
        value: heat_value.clone(),
        x_axis: x,
        y_axis: y,
    });
    let figs = figures::write_plots(
        &a.out,
        &axes,
        &points,
        &stats,
        &run.records,
        &order,
        &objective,
        heat.as_ref(),
    )?;
    let argv: Vec<String> = std::env::args().collect();
    let toml_text = toml::to_string(&base).unwrap_or_default();
    let info = sweep_report::ReportInfo {
        backend: eng.backend(),
        engine: &eng.describe(),
        seed: base.sim.seed,
        arms_per_point: arms,
        trials: base.sim.trials,
        wall_s: wall,
        arm_steps_per_s: rate,
        config_toml: &toml_text,
        argv: &argv,
    };
    let md = sweep_report::report_md(&info, &axes, &points, &stats, &objective, &order, &figs, 10);
    files::write_atomic(&a.out.join("report.md"), md.as_bytes())?;
    files::write_json(
        &a.out.join("manifest.json"),
        &serde_json::Value::Object(man),
    )?;

    println!(
        "rank  point  objective {} ({})  params",
        objective.name(),
        objective.unit()
    );
    for (r, &i) in order.iter().take(5).enumerate() {
        println!(
            "{:>4}  {:>5}  {:>12}  {}",
            r + 1,
            i,
            stats[i]
                .trials
                .last()
                .and_then(|_| objective.value(&stats[i]))
                .map_or("-".to_string(), crate::output::plot::fmt_num),
            grid::point_label(&axes, &points[i].values)
        );
    }
    println!(
        "{} points × {} arms × {} trials on {} in {:.2} s ({:.3e} arm-steps/s); wrote {}",
        points.len(),
        arms,
        base.sim.trials,
        eng.describe(),
        run.engine_seconds,
        rate,
        a.out.display()
    );
    Ok(())
}
