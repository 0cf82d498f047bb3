//! `ilcsweep sweep`: a grid of configurations over the same sampled arms.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use serde_json::json;

use crate::cli::args::{ConfigArgs, EngineArgs, ObjectiveArgs};
use crate::cli::stream::{self, Spec, Streamed};
use crate::cli::study::{self, Shard, StudyArgs};
use crate::engine::EngineKind;
use crate::output::rows::{self as rows_out, RowsLayout};
use crate::output::store::StudyDir;
use crate::output::sweep as sweep_files;
use crate::output::{files, run, study_figures, sweep_report};
use crate::setup::config::{Config, ConfigError};
use crate::setup::table;
use crate::stats::convergence::PointStats;
use crate::stats::interval;
use crate::stats::objective::{Criterion, Objective};
use crate::stats::ranking::{self, Stability};
use crate::stats::state::StatsMode;
use crate::study::chunks::WorkList;
use crate::study::grid::{self, Axis};
use crate::study::sweep::{self, Point};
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
    #[command(flatten)]
    pub obj: ObjectiveArgs,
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
    pub study: StudyArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Checks the grid and prints its size, the work and the arms the objective's interval
    /// needs, then stops: nothing runs and nothing is written.
    #[arg(long)]
    pub dry_run: bool,
}

/// `ilcsweep sweep`: grid → validated points → one engine batch per group → statistics →
/// files and the ranking on stdout.
pub fn cmd_sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let resume = a.study.resume.clone();
    let out: PathBuf = resume.clone().unwrap_or_else(|| a.out.clone());
    let mut sets = a.cfg.overrides();
    sets.extend(a.study.sets());
    let (base, _) = table::load(a.cfg.config.as_deref(), &a.cfg.preset, &sets)?;
    let axes = sweep_axes(a, &base)?;
    let arms = a.arms_per_point.unwrap_or(base.sweep.arms_per_point);
    let points = sweep::build_points(&base, &axes, arms)?;
    let criterion = a.obj.criterion(&base, &points)?;
    let heat = heatmap_spec(a, &axes, &criterion)?;
    let steps = points.iter().map(|p| p.plan.sim.steps).max().unwrap_or(0);
    a.engine.check_horizon(steps)?;
    let (chunk, recorded, mode, shard) = checks(a, &out, &base, &points)?;
    if a.dry_run {
        return dry_run(&base, &axes, &points, &criterion, arms);
    }
    let mut warned = warn_once(&axes, &points);
    if let Some(w) = interval::sample_size_warning(&criterion.objective, arms) {
        eprintln!("warning: {w}");
        warned.push(w);
    }
    let (mut eng, note) = study::engine_for(&a.study, &a.engine, &base)?;
    study::check_engine(eng.as_ref(), steps)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let plant = |p: usize, arm: u64| points[p].plan.plant_of(arm);
    let setup = Setup {
        a,
        base: &base,
        axes: &axes,
        points: &points,
        chunk,
        mode,
        recorded,
    };
    let mut spec = sweep_spec(&setup, eng.backend(), &plant)?;
    spec.shard = shard.map(|s| (s, spec.work.shard_chunks(s.index, s.count)));
    spec.batch_arms = study::batch_arms(eng.as_ref());
    let t0 = Instant::now();
    let dir = StudyDir::new(&out);
    let res = stream::stream(eng.as_mut(), &spec, &dir, resume.is_some())?;
    if spec.shard.is_some() {
        return stream::finish_shard(&spec, &dir, &res, eng.as_ref());
    }
    let verify = verify::verify_on_cpu(eng.backend(), &points, &res.sampled, a.engine.verify)?;
    let stats: Vec<PointStats> = points
        .iter()
        .zip(&res.states)
        .map(|(p, s)| s.finish((p.plan.rho.eq16, p.plan.rho.u_model)))
        .collect();
    let order = ranking::rank(&criterion, &stats);
    let stability = ranking::stability(&criterion, &stats, &order, 5);
    let inferred = inferred(&criterion, &stats, &res, &order);
    let done = Finished {
        inferred: &inferred,
        base: &base,
        axes: &axes,
        points: &points,
        run: &res,
        stats: &stats,
        order: &order,
        criterion: &criterion,
        stability: stability.as_ref(),
        backend: eng.backend(),
        engine: eng.describe(),
        adapter: eng.adapter_info(),
        arms_on_cpu: eng.arms_on_cpu(),
        note,
        warned,
        arms,
        t0,
    };
    write_outputs(&dir, &spec, &done, verify, heat.as_ref())?;
    dir.remove_rows()?;
    print_ranking(&done, &out);
    Ok(())
}

/// The grid's axes: the configuration's `[sweep.grid]`, then each `--grid`.
fn sweep_axes(a: &SweepArgs, base: &Config) -> anyhow::Result<Vec<Axis>> {
    let file_axes = grid::axes_from_config(&base.sweep.grid)?;
    let cli_axes = (a.grid.iter())
        .map(|g| grid::parse_grid_arg(g))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(grid::combine_axes(file_axes, cli_axes)?)
}

/// The intervals and paired comparisons of the ranking's top ten (from every arm's values,
/// sorted by arm, when the study kept them; else from the points' states).
fn inferred(
    c: &Criterion,
    stats: &[PointStats],
    res: &Streamed,
    order: &[usize],
) -> sweep_files::Inferred {
    let rows: Vec<_> = res.states.iter().map(|s| s.arm_rows()).collect();
    sweep_files::Inferred::new(c, stats, &rows, &res.states, order, 10)
}

/// The checks before any work: `--chunk`, `--out` (or the study to resume), the statistics
/// mode, and whether the rows and the state fit on disk and in memory.
fn checks(
    a: &SweepArgs,
    out: &Path,
    base: &Config,
    points: &[Point],
) -> anyhow::Result<(u64, Option<serde_json::Value>, StatsMode, Option<Shard>)> {
    let chunk = a.study.chunk_units()?;
    study::check_out_dir(out, &a.study)?;
    let recorded = match &a.study.resume {
        Some(d) => Some(study::resume_manifest(d, "sweep")?),
        None => None,
    };
    let shard = study::shard_for(&a.study, recorded.as_ref())?;
    let k = points.iter().map(|p| p.plan.trials).max().unwrap_or(1);
    let units = points.len() as u64 * points[0].plan.arms;
    let mode = StatsMode::for_study(units, k, base.metrics.exact_values);
    let values = units.saturating_mul(StatsMode::values_per_arm(k));
    let arm_trials = units.saturating_mul(k as u64) / shard.map_or(1, |s| s.count);
    let n = points.len() as u64;
    let rows = base.output.rows;
    study::check_fits(out, rows, arm_trials, values, mode, n, chunk * k as u64)?;
    Ok((chunk, recorded, mode, shard))
}

/// What a sweep's spec is made of.
struct Setup<'a> {
    a: &'a SweepArgs,
    base: &'a Config,
    axes: &'a [Axis],
    points: &'a [Point],
    chunk: u64,
    mode: StatsMode,
    recorded: Option<serde_json::Value>,
}

/// The streamed study of a sweep: its work list, rows, verify sample and starting manifest
/// (with the identity that resume checks).
fn sweep_spec<'a>(
    s: &Setup<'a>,
    backend: EngineKind,
    plant: rows_out::PlantOf<'a>,
) -> anyhow::Result<Spec<'a>> {
    let (a, points, arms) = (s.a, s.points, s.points[0].plan.arms);
    let mut man = run::manifest_base(&points[0].plan, "sweep");
    let extra = json!({"axes": axes_json(s.axes), "arms_per_point": arms, "rows_plant": a.rows_plant, "verify": a.engine.verify});
    let config = serde_json::to_value(s.base)?;
    let ident = study::identity("sweep", config, extra, s.chunk, s.mode, backend);
    if let (Some(m), Some(d)) = (&s.recorded, &a.study.resume) {
        study::check_identity(d, &m["identity"], &ident)?;
    }
    man.insert("identity".into(), ident);
    man.insert(
        "resume".into(),
        s.recorded
            .as_ref()
            .map_or_else(study::resume_record, |m| m["resume"].clone()),
    );
    let rows = s.base.output.rows;
    man.insert("rows".into(), json!(rows.name()));
    man.insert("statistics".into(), json!(s.mode.name()));
    Ok(Spec {
        work: WorkList::sweep(points, arms, s.chunk),
        points: points.len(),
        mode: s.mode,
        rows,
        layout: RowsLayout {
            with_point: true,
            plant: a.rows_plant.then_some(plant),
        },
        sampled: verify::sweep_sample(points.len(), arms, a.engine.verify)
            .into_iter()
            .collect(),
        manifest: man,
        quiet: a.engine.quiet,
        label: "sweep",
        shard: None,
        batch_arms: 0,
        resume_dir: None,
        shared: false,
    })
}

/// The grid axes as manifest.json records them.
fn axes_json(axes: &[Axis]) -> serde_json::Value {
    json!(axes
        .iter()
        .map(|x| {
            let mut a = json!({"name": x.name, "keys": x.targets.iter().map(|t| t.display()).collect::<Vec<_>>(), "values": x.values});
            if x.is_categorical() {
                a["labels"] = json!(x.labels);
            }
            a
        })
        .collect::<Vec<_>>())
}

/// A finished sweep: everything its outputs are made of.
struct Finished<'a> {
    base: &'a Config,
    axes: &'a [Axis],
    points: &'a [Point],
    run: &'a Streamed,
    stats: &'a [PointStats],
    order: &'a [usize],
    criterion: &'a Criterion,
    stability: Option<&'a Stability>,
    inferred: &'a sweep_files::Inferred,
    backend: EngineKind,
    engine: String,
    /// The adapter (manifest.json) and the arms that ran on the CPU after a GPU failure.
    adapter: Option<serde_json::Value>,
    arms_on_cpu: Vec<(u64, u64)>,
    note: Option<String>,
    warned: Vec<String>,
    arms: u64,
    /// When the engine started (the wall time runs to the writing of the files).
    t0: Instant,
}

impl Finished<'_> {
    fn rate(&self) -> f64 {
        self.run.arm_steps as f64 / self.run.engine_seconds.max(1e-12)
    }
}

/// `--heatmap` and `--heatmap-axes`: the summary drawn in heatmap.svg (with the objective's
/// trials and constraint) and its two axes (none with a single axis).
fn heatmap_spec(
    a: &SweepArgs,
    axes: &[Axis],
    criterion: &Criterion,
) -> anyhow::Result<Option<study_figures::HeatmapSpec>> {
    let value = match &a.heatmap {
        Some(h) => criterion.with(Objective::parse(h).map_err(|e| {
            ConfigError::Usage(e.to_string().replacen("--objective", "--heatmap", 1))
        })?),
        None => criterion.clone(),
    };

    let heat_axes = match &a.heatmap_axes {
        Some(s) => {
            let names: Vec<&str> = s.split(',').map(str::trim).collect();
            let find = |n: &str| axes.iter().position(|x| x.name == n);
            match names.as_slice() {
                [x, y] if x != y => match (find(x), find(y)) {
                    (Some(ix), Some(iy)) => Some((ix, iy)),
                    _ => crate::usage!(
                        "--heatmap-axes {s}: both must be grid axes (have: {})",
                        axes.iter()
                            .map(|x| x.name.as_str())
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                },
                _ => crate::usage!("--heatmap-axes {s}: expected two different axis names X,Y"),
            }
        }
        None => (axes.len() >= 2).then_some((0, 1)),
    };
    Ok(heat_axes.map(|(x, y)| study_figures::HeatmapSpec {
        value,
        x_axis: x,
        y_axis: y,
    }))
}

/// `sweep --dry-run`: the grid's size, its work, and the arms the objective's interval needs.
fn dry_run(
    base: &Config,
    axes: &[Axis],
    points: &[Point],
    c: &Criterion,
    arms: u64,
) -> anyhow::Result<()> {
    let steps: u64 = points.iter().map(|p| p.plan.sim.steps as u64).sum();
    println!(
        "{} points × {arms} arms per point × {} trials: {:.3e} arm-steps",
        points.len(),
        base.sim.trials,
        (steps * arms * base.sim.trials as u64) as f64
    );
    match interval::arms_needed(&c.objective) {
        Some((q, n)) => println!(
            "objective {}: a finite 95% interval of its {q}th percentile needs at least {n} arms per point (here {arms}{})",
            c.objective.name(),
            if arms < n as u64 { ": too few" } else { ": enough" }
        ),
        None => println!(
            "objective {}: not a quantile below the maximum; its interval needs no minimum count",
            c.objective.name()
        ),
    }
    warn_once(axes, points);
    println!("dry run: nothing ran and nothing was written");
    Ok(())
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

/// Writes points.csv, trials.csv, summary.csv, convergence.csv, best.json, the plots,
/// report.md and manifest.json.
fn write_outputs(
    dir: &StudyDir,
    spec: &Spec,
    d: &Finished,
    verify: serde_json::Value,
    heat: Option<&study_figures::HeatmapSpec>,
) -> anyhow::Result<()> {
    let out = dir.root.as_path();
    let points_csv = sweep_files::points_csv(d.axes, d.points)?;
    let summary_csv = sweep_files::summary_csv(d.axes, d.points, d.stats)?;
    let conv_csv = sweep_files::convergence_csv(d.axes, d.points, d.stats)?;
    let best = sweep_files::best_json(
        d.axes,
        d.points,
        d.stats,
        d.criterion,
        d.order,
        d.inferred,
        d.stability,
    );
    let wall = d.t0.elapsed().as_secs_f64();
    let mut man = manifest(d, verify, wall);
    let mut written = crate::cli::run::write_rows(dir, spec, spec.rows)?;
    files::write_atomic(&out.join("points.csv"), &points_csv)?;
    files::write_atomic(&out.join("summary.csv"), &summary_csv)?;
    files::write_atomic(&out.join("convergence.csv"), &conv_csv)?;
    files::write_json(&out.join("best.json"), &best)?;
    let figs = study_figures::write_plots(
        out,
        &study_figures::SweepPlots {
            axes: d.axes,
            points: d.points,
            stats: d.stats,
            states: &d.run.states,
            order: d.order,
            criterion: d.criterion,
            heat,
        },
    )?;
    write_report(out, spec, d, &figs)?;
    written.extend(
        [
            "points.csv",
            "summary.csv",
            "convergence.csv",
            "best.json",
            "report.md",
        ]
        .map(String::from),
    );
    written.extend(figs.iter().map(|f| f.file.clone()));
    written.push("manifest.json".into());
    man.insert("files".into(), json!(written));
    files::write_json(
        &out.join("manifest.json"),
        &stream::finish_manifest(spec, man),
    )
}

/// report.md, with the command as first given (a resumed or merged sweep's report is the
/// uninterrupted one's).
fn write_report(
    out: &Path,
    spec: &Spec,
    d: &Finished,
    figs: &[crate::output::figures::Figure],
) -> anyhow::Result<()> {
    // The command as first given (a resumed sweep's report is the uninterrupted one's).
    let argv = study::recorded_argv(&spec.manifest["resume"]);
    let toml_text = toml::to_string(d.base).unwrap_or_default();
    let info = sweep_report::ReportInfo {
        backend: d.backend,
        engine: &d.engine,
        seed: d.base.sim.seed,
        arms_per_point: d.arms,
        trials: d.base.sim.trials,
        config_toml: &toml_text,
        argv: &argv,
    };
    let md = sweep_report::report_md(
        &info,
        &sweep_report::ReportData {
            axes: d.axes,
            points: d.points,
            stats: d.stats,
            criterion: d.criterion,
            order: d.order,
            stability: d.stability,
            figs,
            inferred: d.inferred,
        },
    );
    files::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(())
}

/// manifest.json of a sweep.
fn manifest(
    d: &Finished,
    verify: serde_json::Value,
    wall: f64,
) -> serde_json::Map<String, serde_json::Value> {
    let mut man = serde_json::Map::new();
    man.insert("arms".into(), json!(d.arms * d.points.len() as u64));
    man.insert("arms_per_point".into(), json!(d.arms));
    man.insert("points".into(), json!(d.points.len()));
    man.insert("axes".into(), axes_json(d.axes));
    man.insert(
        "config".into(),
        serde_json::to_value(d.base).unwrap_or_default(),
    );
    man.insert("objective".into(), json!(d.criterion.objective.name()));
    man.insert(
        "objective_trial".into(),
        json!(d.criterion.trial.map(|j| j + 1)),
    );
    man.insert("objective_over".into(), json!(d.criterion.over.name()));
    man.insert("max_diverged".into(), json!(d.criterion.max_diverged));
    man.insert("backend".into(), json!(d.backend));
    man.insert("engine".into(), json!(d.engine));
    man.insert("adapter".into(), json!(d.adapter));
    man.insert("arms_on_cpu".into(), json!(d.arms_on_cpu));
    man.insert("backend_note".into(), json!(d.note));
    man.insert("warnings".into(), json!(d.warned));
    man.insert("verify".into(), verify);
    man.insert("timings".into(), crate::cli::run::timings(wall, d.run));
    man
}

/// The top five points and the one-line summary, on stdout: each with its value (or
/// "infeasible"), the arms it rests on and the shares of arms diverged and never tracked.
fn print_ranking(d: &Finished, out: &Path) {
    let c = d.criterion;
    println!(
        "rank  point  objective {} ({}, {})  95% interval  ≈best  n  diverged  never  params",
        c.objective.name(),
        c.objective.unit(),
        c.trials_text()
    );
    for (r, &i) in d.order.iter().take(5).enumerate() {
        let ps = &d.stats[i];
        let value = match study_figures::value_mark(c, ps) {
            (_, Some(m)) if m == "infeasible" => m,
            (Some(v), _) if v == f64::INFINITY => "inf".into(),
            (v, _) => v.map_or("-".to_string(), crate::output::plot::fmt_num),
        };
        let ts = ps.trials.get(c.shown_trial(ps.trials.len()));
        let inf = d.inferred.rows.get(r);
        println!(
            "{:>4}  {:>5}  {:>12}  {:>18}  {:>5}  {:>4}  {:>7}  {:>5}  {}",
            r + 1,
            i,
            value,
            sweep_report::ci_text(inf).replace('∞', "inf"),
            sweep_report::same_text(inf),
            c.arms(ps),
            study_figures::diverged_text(c, ps),
            ts.map_or("-".into(), |t| study_figures::pct(t.never_fraction())),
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
    if d.inferred.paired {
        println!(
            "≈: not distinguishably worse than the best on the same arms (not infeasible, not +inf, interval not above the best's, paired test p > 2.5%/(points − 1); best.json `intervals`); {} of {} points ≈",
            d.inferred.same_as_best.len(),
            d.points.len()
        );
    } else {
        println!(
            "≈: not infeasible, not +inf, interval not above the best's (the statistics are sketched, no arm's values kept: no paired test; best.json `intervals`); {} of {} points ≈",
            d.inferred.same_as_best.len(),
            d.points.len()
        );
    }
    if c.max_diverged.is_some() {
        println!("diverged (tN): the share at trial N that made the point infeasible");
    }
    if let Some(t) = &d.inferred.tie {
        println!("note: {t}");
    }
}
