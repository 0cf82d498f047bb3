//! `ilcsweep sweep`: a grid of configurations over the same sampled arms.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::bail;
use clap::Args;
use serde_json::json;

use crate::cli::args::{select_engine, ConfigArgs, EngineArgs};
use crate::engine::progress::Progress;
use crate::output::sweep as sweep_files;
use crate::output::{figures, files, run, sweep_report};
use crate::setup::config::Config;
use crate::setup::table;
use crate::stats::convergence::{self, PointStats};
use crate::stats::objective::{self, Objective};
use crate::study::grid::{self, Axis};
use crate::study::sweep::{self, Point, SweepRun};
use crate::study::{runner, verify};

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
    /// Adds each arm's sampled plant (plant_m1 … plant_g) to every row of trials.csv.
    #[arg(long)]
    pub rows_plant: bool,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
}

/// `ilcsweep sweep`: grid → validated points → one engine batch per group → statistics →
/// files and the ranking on stdout.
pub fn cmd_sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let sets = a.cfg.overrides();
    let (base, _) = table::load(a.cfg.config.as_deref(), &a.cfg.preset, &sets)?;
    let file_axes = grid::axes_from_config(&base.sweep.grid)?;
    let cli_axes = a
        .grid
        .iter()
        .map(|g| grid::parse_grid_arg(g))
        .collect::<Result<Vec<_>, _>>()?;
    let axes = grid::combine_axes(file_axes, cli_axes)?;
    let arms = a.arms_per_point.unwrap_or(base.sweep.arms_per_point);
    let obj_name = a.objective.clone().unwrap_or(base.sweep.objective.clone());
    let objective = Objective::parse(&obj_name)?;
    let heat = heatmap_spec(a, &axes, &objective)?;
    let points = sweep::build_points(&base, &axes, arms)?;
    let warned = warn_once(&axes, &points);
    let (mut eng, note) = select_engine(&a.engine)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let progress = sweep_progress(&points, arms, a.engine.quiet);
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
    let stats: Vec<PointStats> = points
        .iter()
        .zip(&run.records)
        .map(|(p, r)| convergence::point_stats(&p.plan, r))
        .collect();
    let order = objective::rank(&objective, &stats);
    let done = Finished {
        base: &base,
        axes: &axes,
        points: &points,
        run: &run,
        stats: &stats,
        order: &order,
        objective: &objective,
        backend: eng.backend(),
        engine: eng.describe(),
        note,
        warned,
        arms,
        rows_plant: a.rows_plant,
        t0,
    };
    write_outputs(&a.out, &done, verify, heat.as_ref())?;
    print_ranking(&done, &a.out);
    Ok(())
}

/// A finished sweep: everything its outputs are made of.
struct Finished<'a> {
    base: &'a Config,
    axes: &'a [Axis],
    points: &'a [Point],
    run: &'a SweepRun,
    stats: &'a [PointStats],
    order: &'a [usize],
    objective: &'a Objective,
    backend: &'static str,
    engine: String,
    note: Option<String>,
    warned: Vec<String>,
    arms: u64,
    /// `--rows-plant`.
    rows_plant: bool,
    /// When the engine started (the wall time runs to the writing of the files).
    t0: Instant,
}

impl Finished<'_> {
    fn rate(&self) -> f64 {
        self.run.arm_steps as f64 / self.run.engine_seconds.max(1e-12)
    }
}

/// `--heatmap` and `--heatmap-axes`: the summary drawn in heatmap.svg and its two axes (none
/// with a single axis).
fn heatmap_spec(
    a: &SweepArgs,
    axes: &[Axis],
    objective: &Objective,
) -> anyhow::Result<Option<figures::HeatmapSpec>> {
    let value = match &a.heatmap {
        Some(h) => Objective::parse(h).map_err(|e| {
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
    Ok(heat_axes.map(|(x, y)| figures::HeatmapSpec {
        value,
        x_axis: x,
        y_axis: y,
    }))
}

/// Prints each distinct plan warning once (naming the first point that has it) and returns them.
fn warn_once(axes: &[Axis], points: &[Point]) -> Vec<String> {
    let mut warned: Vec<String> = Vec::new();
    for p in points {
        for w in &p.plan.warnings {
            if !warned.contains(w) {
                eprintln!(
                    "warning: grid point {} ({}): {w}",
                    p.index,
                    grid::point_label(axes, &p.values)
                );
                warned.push(w.clone());
            }
        }
    }
    warned
}

/// The progress bar over every point's arm-steps (counting arms when all points are alike).
fn sweep_progress(points: &[Point], arms: u64, quiet: bool) -> Progress {
    let total: u64 = points
        .iter()
        .map(|p| arms * p.plan.trials as u64 * p.plan.sim.steps as u64)
        .sum();
    let sizes: Vec<u64> = points
        .iter()
        .map(|p| p.plan.trials as u64 * p.plan.sim.steps as u64)
        .collect();
    let mut progress = Progress::new(total, !quiet, "sweep");
    if sizes.iter().all(|s| *s == sizes[0]) {
        progress = progress.with_arm_size(sizes[0]);
    }
    progress
}

/// Writes points.csv, trials.csv, summary.csv, convergence.csv, best.json, the plots,
/// report.md and manifest.json.
fn write_outputs(
    out: &Path,
    d: &Finished,
    verify: serde_json::Value,
    heat: Option<&figures::HeatmapSpec>,
) -> anyhow::Result<()> {
    let trials_csv =
        sweep_files::trials_csv_plant(&d.run.records, d.rows_plant.then_some(d.points))?;
    let points_csv = sweep_files::points_csv(d.axes, d.points)?;
    let summary_csv = sweep_files::summary_csv(d.axes, d.points, d.stats)?;
    let conv_csv = sweep_files::convergence_csv(d.axes, d.points, d.stats)?;
    let best = sweep_files::best_json(d.axes, d.points, d.stats, d.objective, d.order, 10);
    let wall = d.t0.elapsed().as_secs_f64();
    let man = manifest(d, verify, wall);
    files::prepare_dir(out)?;
    files::write_atomic(&out.join("points.csv"), &points_csv)?;
    files::write_atomic(&out.join("trials.csv"), &trials_csv)?;
    files::write_atomic(&out.join("summary.csv"), &summary_csv)?;
    files::write_atomic(&out.join("convergence.csv"), &conv_csv)?;
    files::write_json(&out.join("best.json"), &best)?;
    let figs = figures::write_plots(
        out,
        d.axes,
        d.points,
        d.stats,
        &d.run.records,
        d.order,
        d.objective,
        heat,
    )?;
    let argv: Vec<String> = std::env::args().collect();
    let toml_text = toml::to_string(d.base).unwrap_or_default();
    let info = sweep_report::ReportInfo {
        backend: d.backend,
        engine: &d.engine,
        seed: d.base.sim.seed,
        arms_per_point: d.arms,
        trials: d.base.sim.trials,
        wall_s: wall,
        arm_steps_per_s: d.rate(),
        config_toml: &toml_text,
        argv: &argv,
    };
    let md = sweep_report::report_md(
        &info,
        d.axes,
        d.points,
        d.stats,
        d.objective,
        d.order,
        &figs,
        10,
    );
    files::write_atomic(&out.join("report.md"), md.as_bytes())?;
    files::write_json(&out.join("manifest.json"), &serde_json::Value::Object(man))
}

/// manifest.json of a sweep.
fn manifest(
    d: &Finished,
    verify: serde_json::Value,
    wall: f64,
) -> serde_json::Map<String, serde_json::Value> {
    let mut man = run::manifest_base(&d.points[0].plan, "sweep");
    man.insert("arms".into(), json!(d.arms * d.points.len() as u64));
    man.insert("arms_per_point".into(), json!(d.arms));
    man.insert("points".into(), json!(d.points.len()));
    man.insert(
        "axes".into(),
        json!(d
            .axes
            .iter()
            .map(|x| {
                let mut a = json!({"name": x.name, "keys": x.targets.iter().map(|t| t.display()).collect::<Vec<_>>(), "values": x.values});
                if x.is_categorical() {
                    a["labels"] = json!(x.labels);
                }
                a
            })
            .collect::<Vec<_>>()),
    );
    man.insert(
        "config".into(),
        serde_json::to_value(d.base).unwrap_or_default(),
    );
    man.insert("objective".into(), json!(d.objective.name()));
    man.insert("backend".into(), json!(d.backend));
    man.insert("engine".into(), json!(d.engine));
    man.insert("backend_note".into(), json!(d.note));
    man.insert("warnings".into(), json!(d.warned));
    man.insert("verify".into(), verify);
    man.insert(
        "timings".into(),
        json!({
            "wall_s": wall,
            "engine_s": d.run.engine_seconds,
            "arm_steps": d.run.arm_steps,
            "arm_steps_per_s": d.rate(),
            "batches": d.run.batches,
        }),
    );
    man
}

/// The top five points and the one-line summary, on stdout.
fn print_ranking(d: &Finished, out: &Path) {
    println!(
        "rank  point  objective {} ({})  params",
        d.objective.name(),
        d.objective.unit()
    );
    for (r, &i) in d.order.iter().take(5).enumerate() {
        println!(
            "{:>4}  {:>5}  {:>12}  {}",
            r + 1,
            i,
            d.stats[i]
                .trials
                .last()
                .and_then(|_| d.objective.value(&d.stats[i]))
                .map_or("-".to_string(), crate::output::plot::fmt_num),
            grid::point_label(d.axes, &d.points[i].values)
        );
    }
    println!(
        "{} points × {} arms × {} trials on {} in {:.2} s ({:.3e} arm-steps/s); wrote {}",
        d.points.len(),
        d.arms,
        d.base.sim.trials,
        d.engine,
        d.run.engine_seconds,
        d.rate(),
        out.display()
    );
}
