//! A grid sweep ([`sweep`]): every grid point a Monte Carlo run over the same sampled arms,
//! streamed as one study; then the ranking, its intervals and paired comparisons, and the
//! sweep's files (points.csv, summary.csv, convergence.csv, best.json, plots, report.md).

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::engine::EngineKind;
use crate::output::claim::Claim;
use crate::output::store::StudyDir;
use crate::output::sweep_files;
use crate::output::sweep_robust::{self, RobustRanking};
use crate::output::{files, study_figures, sweep_report};
use crate::runtime::stream::{self, Ran, ShardDone, Spec, Streamed};
use crate::runtime::{checks, guard, identity, shard, Invocation};
use crate::setup::config::{Config, ConfigError};
use crate::stats::convergence::PointStats;
use crate::stats::interval;
use crate::stats::objective::{Criterion, Objective, Over};
use crate::stats::ranking::{self, Stability};
use crate::stats::state::StatsMode;
use crate::study::chunks::WorkList;
use crate::study::grid::{self, Axis};
use crate::study::manifest::{AxisRecord, IdentityStudy, Manifest};
use crate::study::points::{self as sweep, Point};
use crate::study::robust::RobustSpec;
use crate::study::spec::{ObjectiveSpec, StudySpec, SweepSpec};
use crate::study::verify;

/// A finished sweep: what its summary on stdout is made of.
pub struct SweepDone {
    pub base: Config,
    pub axes: Vec<Axis>,
    pub points: Vec<Point>,
    pub stats: Vec<PointStats>,
    /// The points, best first.
    pub order: Vec<usize>,
    pub criterion: Criterion,
    pub inferred: sweep_files::Inferred,
    /// The robust ranking (`--objective-over worst:AXIS` or `mean:AXIS`).
    pub robust: Option<RobustRanking>,
    pub engine: String,
    pub engine_seconds: f64,
    pub arm_steps: u64,
    pub arms: u64,
    pub out: PathBuf,
}

impl SweepDone {
    pub fn rate(&self) -> f64 {
        self.arm_steps as f64 / self.engine_seconds.max(1e-12)
    }
}

/// `--dry-run`: the grid's size and work, and the arms the objective's interval needs.
pub struct DryRun {
    pub points: usize,
    pub arms: u64,
    pub trials: u32,
    pub arm_steps: u64,
    pub objective: String,
    /// The objective's percentile and the arms a finite 95% interval of it needs.
    pub needed: Option<(f64, usize)>,
}

/// What a sweep invocation did.
pub enum SweepOutcome {
    Done(Box<SweepDone>),
    Shard(ShardDone),
    DryRun(DryRun),
}

/// The criterion of `o`: the objective (default: `sweep.objective` of `base`) with its trial,
/// its combination of trials and its constraint, checked against the points (the trial at most
/// the fewest trials any point has).
pub fn criterion(o: &ObjectiveSpec, base: &Config, points: &[Point]) -> anyhow::Result<Criterion> {
    let name = o.objective.as_deref().unwrap_or(&base.sweep.objective);
    let objective = Objective::parse(name)?;
    let Some(over) = Over::parse(&o.over) else {
        crate::usage!(
            "--objective-over {}: expected single, worst or mean",
            o.over
        );
    };
    let k = points.iter().map(|p| p.plan.trials).min().unwrap_or(1);
    let trial = match o.trial {
        Some(j) if j == 0 || j > k => crate::usage!(
            "--objective-trial {j}: trials are numbered 1 to {k} (sim.trials{})",
            if points.iter().any(|p| p.plan.trials != k) {
                ", the fewest of any point"
            } else {
                ""
            }
        ),
        Some(j) => Some(j as usize - 1),
        None => None,
    };
    if !objective.per_trial() && (trial.is_some() || over != Over::Single) {
        crate::usage!(
            "--objective {}: iterations to converge are over all trials; --objective-trial and --objective-over do not apply",
            objective.name()
        );
    }
    if let Some(f) = o.max_diverged {
        if !(0.0..=1.0).contains(&f) {
            crate::usage!("--max-diverged {f}: expected a share of arms from 0 to 1");
        }
    }
    Ok(Criterion {
        objective,
        trial,
        over,
        max_diverged: o.max_diverged,
    })
}

/// Runs (or resumes, or runs a shard of, or dry-runs) the sweep `spec` into `inv.out`: grid →
/// validated points → streamed chunks → statistics → files; its directory claimed around the
/// work ([`guard`]).
pub fn sweep(a: &SweepSpec, inv: &Invocation) -> anyhow::Result<SweepOutcome> {
    let claim = guard::open(inv, guard::Study::Streamed)?;
    let r = sweep_claimed(a, inv, &claim);
    guard::close(claim, r)
}

fn sweep_claimed(a: &SweepSpec, inv: &Invocation, claim: &Claim) -> anyhow::Result<SweepOutcome> {
    let base = &a.config;
    let axes = sweep_axes(a, base)?;
    let arms = a.arms_per_point.unwrap_or(base.sweep.arms_per_point);
    let points = sweep::build_points(base, &axes, arms)?;
    let (members, robust) = RobustSpec::split(&a.objective, &axes)?;
    let criterion = criterion(&members, base, &points)?;
    let heat = heatmap_spec(a, &axes, &criterion)?;
    let steps = points.iter().map(|p| p.plan.sim.steps).max().unwrap_or(0);
    checks::check_horizon(a.engine.flags.backend, steps)?;
    let (recorded, mode, shard) = precheck(a, inv, &points)?;
    if inv.dry_run {
        return Ok(SweepOutcome::DryRun(dry_run(
            base, &axes, &points, &criterion, arms,
        )));
    }
    let warned = warnings(&axes, &points, &criterion, arms);
    let (mut eng, note) = checks::open_engine(&a.engine, base, inv, steps)?;
    let plant = |p: usize, arm: u64| points[p].plan.plant_of(arm);
    let mut spec = sweep_spec(
        a,
        inv,
        &axes,
        &points,
        mode,
        recorded,
        eng.backend(),
        &plant,
    )?;
    spec.claim = Some(claim);
    let t0 = Instant::now();
    let dir = StudyDir::new(inv.out.as_path());
    let res = match stream::run_streamed(eng.as_mut(), &mut spec, shard, &dir, inv.resume)? {
        Ran::Whole(res) => res,
        Ran::Shard(done) => return Ok(SweepOutcome::Shard(done)),
    };
    let verify = verify::verify_on_cpu(eng.backend(), &points, &res.sampled, a.engine.verify)?;
    stream::check_stop(&spec, &dir)?;
    let stats = point_stats(&points, &res);
    let order = ranking::rank(&criterion, &stats);
    let stability = ranking::stability(&criterion, &stats, &order, 5);
    let (inferred, robust) = inferred(&criterion, &stats, &res, &order, (robust, &axes));
    let done = Finished {
        inferred: &inferred,
        robust: robust.as_ref(),
        base,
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
    Ok(SweepOutcome::Done(Box::new(SweepDone {
        base: base.clone(),
        engine: eng.describe(),
        engine_seconds: res.engine_seconds,
        arm_steps: res.arm_steps,
        arms,
        out: inv.out.clone(),
        axes,
        points,
        stats,
        order,
        criterion,
        inferred,
        robust,
    })))
}

/// The points' warnings (each once) and the objective's sample-size warning, printed and
/// returned for the manifest.
fn warnings(axes: &[Axis], points: &[Point], c: &Criterion, arms: u64) -> Vec<String> {
    let mut warned = warn_once(axes, points);
    if let Some(w) = interval::sample_size_warning(&c.objective, arms) {
        crate::engine::notes::note(&format!("warning: {w}"));
        warned.push(w);
    }
    warned
}

/// Every point's statistics from its merged state.
fn point_stats(points: &[Point], res: &Streamed) -> Vec<PointStats> {
    (points.iter().zip(&res.states))
        .map(|(p, s)| s.finish((p.plan.rho.eq16, p.plan.rho.u_model)))
        .collect()
}

/// `--dry-run`: the grid's size, its work, and the arms the objective's interval needs (the
/// points' warnings printed once).
fn dry_run(base: &Config, axes: &[Axis], points: &[Point], c: &Criterion, arms: u64) -> DryRun {
    warn_once(axes, points);
    let steps: u64 = points.iter().map(|p| p.plan.sim.steps as u64).sum();
    DryRun {
        points: points.len(),
        arms,
        trials: base.sim.trials,
        arm_steps: steps * arms * base.sim.trials as u64,
        objective: c.objective.name(),
        needed: interval::arms_needed(&c.objective),
    }
}

/// The grid's axes: the configuration's `[sweep.grid]`, then each `--grid`.
fn sweep_axes(a: &SweepSpec, base: &Config) -> anyhow::Result<Vec<Axis>> {
    let file_axes = grid::axes_from_config(&base.sweep.grid)?;
    let cli_axes = (a.grid.iter())
        .map(|g| grid::parse_grid_arg(g))
        .collect::<Result<Vec<_>, _>>()?;
    Ok(grid::combine_axes(file_axes, cli_axes)?)
}

/// The intervals and paired comparisons of the ranking's top ten (from every arm's values,
/// sorted by arm, when the study kept them; else from the points' states), and the robust
/// ranking of `robust` over the grid's `axes`.
fn inferred(
    c: &Criterion,
    stats: &[PointStats],
    res: &Streamed,
    order: &[usize],
    (robust, axes): (Option<RobustSpec>, &[Axis]),
) -> (sweep_files::Inferred, Option<RobustRanking>) {
    let rows: Vec<_> = res.states.iter().map(|s| s.arm_rows()).collect();
    let robust = robust.map(|r| RobustRanking::new(r, axes, c, stats, &rows, &res.states));
    let inferred = sweep_files::Inferred::new(c, stats, &rows, &res.states, order, 10);
    (inferred, robust)
}

/// The checks before any work: `--out` (or the study to resume), the shard, the statistics
/// mode, and whether the rows and the state fit on disk and in memory.
fn precheck(
    a: &SweepSpec,
    inv: &Invocation,
    points: &[Point],
) -> anyhow::Result<(Option<Manifest>, StatsMode, Option<shard::Shard>)> {
    let out = inv.out.as_path();
    let (recorded, shard) = checks::open_study(inv, "sweep")?;
    let k = points.iter().map(|p| p.plan.trials).max().unwrap_or(1);
    let units = points.len() as u64 * points[0].plan.arms;
    let mode = StatsMode::for_study(units, k, a.config.metrics.exact_values);
    let per = shard.map_or(1, |s| s.count);
    let chunks = WorkList::sweep(points, points[0].plan.arms, a.chunk)
        .chunks()
        .div_ceil(per);
    checks::check_fits(
        out,
        &checks::StudySize {
            rows: a.config.output.rows,
            arm_trials: units.saturating_mul(k as u64) / per,
            values: units.saturating_mul(StatsMode::values_per_arm(k)),
            mode,
            points: points.len() as u64,
            chunks,
            committed: checks::committed_chunks(inv)?,
            chunk_arm_trials: a.chunk * k as u64,
            trials: k,
            assembles: shard.is_none(),
        },
    )?;
    Ok((recorded, mode, shard))
}

/// The streamed study of a sweep: its work list, rows, verify sample and starting manifest
/// (with the identity that resume checks).
#[allow(clippy::too_many_arguments)]
fn sweep_spec<'a>(
    a: &SweepSpec,
    inv: &Invocation,
    axes: &[Axis],
    points: &'a [Point],
    mode: StatsMode,
    recorded: Option<Manifest>,
    backend: EngineKind,
    plant: crate::output::rows::PlantOf<'a>,
) -> anyhow::Result<Spec<'a>> {
    let arms = points[0].plan.arms;
    let mut man = Manifest::of_plan(&points[0].plan, "sweep");
    man.argv = Some(inv.argv.clone());
    let study = IdentityStudy {
        axes: Some(axis_records(axes)),
        arms_per_point: Some(arms),
        rows_plant: Some(a.rows_plant),
        verify: Some(a.engine.verify),
        ..IdentityStudy::default()
    };
    let ident = identity::identity("sweep", &a.config, study, a.chunk, mode, backend)?;
    if let Some(m) = &recorded {
        identity::check_identity(&inv.out, m.identity("--resume")?, &ident)?;
    }
    let hash = ident.hash();
    man.identity = Some(ident);
    man.resume = Some(
        recorded
            .as_ref()
            .and_then(|m| m.resume.clone())
            .unwrap_or_else(|| inv.record()),
    );
    man.spec = Some(StudySpec::Sweep(a.clone()));
    let rows = a.config.output.rows;
    man.rows = Some(rows);
    man.statistics = Some(mode.name().into());
    Ok(Spec {
        work: WorkList::sweep(points, arms, a.chunk),
        points: points.len(),
        mode,
        rows,
        layout: crate::output::rows::RowsLayout {
            with_point: true,
            plant: a.rows_plant.then_some(plant),
        },
        sampled: verify::sweep_sample(points.len(), arms, a.engine.verify)
            .into_iter()
            .collect(),
        manifest: man,
        study: hash,
        quiet: inv.quiet,
        watch: inv.watch.clone(),
        label: "sweep",
        shard: None,
        batch_arms: 0,
        resume_dir: None,
        shared: false,
        stop: inv.stop.clone(),
        claim: None,
    })
}

/// The grid axes as manifest.json records them.
pub fn axis_records(axes: &[Axis]) -> Vec<AxisRecord> {
    (axes.iter())
        .map(|x| AxisRecord {
            name: x.name.clone(),
            keys: x.targets.iter().map(|t| t.display()).collect(),
            values: x.values.clone(),
            labels: x.is_categorical().then(|| x.labels.clone()),
        })
        .collect()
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
    robust: Option<&'a RobustRanking>,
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

/// `--heatmap` and `--heatmap-axes`: the summary drawn in heatmap.svg (with the objective's
/// trials and constraint) and its two axes (none with a single axis).
fn heatmap_spec(
    a: &SweepSpec,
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

/// Prints each distinct plan warning once (naming the first point that has it) and returns them.
fn warn_once(axes: &[Axis], points: &[Point]) -> Vec<String> {
    let mut warned: Vec<String> = Vec::new();
    for p in points {
        for w in &p.plan.warnings {
            if !warned.contains(w) {
                crate::engine::notes::note(&format!(
                    "warning: grid point {} ({}): {w}",
                    p.index,
                    grid::point_label(axes, &p.values)
                ));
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
    let mut best = sweep_files::best_json(
        d.axes,
        d.points,
        d.stats,
        d.criterion,
        d.order,
        d.inferred,
        d.stability,
    );
    if let Some(r) = d.robust {
        best["objective_over"] = r.spec.given.clone().into();
        best["robust"] = sweep_robust::robust_json(d.axes, d.points, r);
    }
    let wall = d.t0.elapsed().as_secs_f64();
    let mut man = manifest(spec, d, verify, wall);
    let mut written = crate::runtime::run_study::write_rows(dir, spec, d.run, spec.rows)?;
    stream::check_stop(spec, dir)?;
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
    if let Some(r) = d.robust {
        let csv = sweep_robust::robust_csv(d.axes, d.points, r)?;
        files::write_atomic(&out.join("robust.csv"), &csv)?;
        written.push("robust.csv".into());
    }
    written.push("manifest.json".into());
    man.files = Some(written);
    stream::check_stop(spec, dir)?;
    files::write_json(&out.join("manifest.json"), &man.to_value())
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
    let argv = spec.manifest.recorded_argv();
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
            robust: d.robust,
        },
    );
    files::write_atomic(&out.join("report.md"), md.as_bytes())?;
    Ok(())
}

/// manifest.json of a finished sweep: the streamed study's, with the sweep's keys (its
/// configuration is the base one, its arms every point's).
fn manifest(spec: &Spec, d: &Finished, verify: serde_json::Value, wall: f64) -> Manifest {
    let mut m = stream::finish_manifest(spec);
    m.arms = Some(crate::study::manifest::ArmsField::Count(
        d.arms * d.points.len() as u64,
    ));
    m.arms_per_point = Some(d.arms);
    m.points = Some(d.points.len());
    m.axes = Some(axis_records(d.axes));
    m.config = Some(d.base.clone());
    m.objective = Some(d.criterion.objective.name());
    m.objective_trial = Some(d.criterion.trial.map(|j| j + 1));
    m.objective_over = Some(
        d.robust
            .map_or(d.criterion.over.name().into(), |r| r.spec.given.clone()),
    );
    m.max_diverged = Some(d.criterion.max_diverged);
    m.backend = Some(d.backend);
    m.engine = Some(d.engine.clone());
    m.adapter = Some(d.adapter.clone());
    m.arms_on_cpu = Some(d.arms_on_cpu.clone());
    m.backend_note = Some(d.note.clone());
    m.warnings = Some(d.warned.clone());
    m.verify = Some(verify);
    m.timings = Some(crate::runtime::run_study::timings(wall, d.run));
    m
}
