//! A Monte Carlo run of one configuration ([`run`]): the plan, the checks before any work, the
//! streamed chunks, the verify sample, and the files of a finished run.

use std::path::PathBuf;
use std::time::Instant;

use crate::engine::EngineKind;
use crate::output::claim::Claim;
use crate::output::rows::{self as rows_out, PlantOf, RowsLayout};
use crate::output::store::StudyDir;
use crate::output::{files, run_files, study_figures};
use crate::runtime::stream::{self, Ran, ShardDone, Spec, Streamed};
use crate::runtime::{checks, guard, identity, Invocation};
use crate::setup::config::Rows;
use crate::setup::plan::Plan;
use crate::stats::convergence::PointStats;
use crate::stats::state::StatsMode;
use crate::study::chunks::WorkList;
use crate::study::manifest::{IdentityStudy, Manifest, PlotRecord, Timings};
use crate::study::spec::{RunSpec, StudySpec};
use crate::study::verify;

/// A finished run.
pub struct RunDone {
    pub plan: Plan,
    pub stats: PointStats,
    /// The files written in the study directory.
    pub files: Vec<String>,
    /// The engine's description.
    pub engine: String,
    pub engine_seconds: f64,
    pub arm_steps: u64,
    pub out: PathBuf,
}

impl RunDone {
    pub fn rate(&self) -> f64 {
        self.arm_steps as f64 / self.engine_seconds.max(1e-12)
    }
}

/// What a run invocation did.
pub enum RunOutcome {
    Done(Box<RunDone>),
    /// A shard: its chunks are committed for `merge`.
    Shard(ShardDone),
}

/// Runs (or resumes, or runs a shard of) the run `spec` into `inv.out`, its directory claimed
/// around the work ([`guard`]).
pub fn run(spec: &RunSpec, inv: &Invocation) -> anyhow::Result<RunOutcome> {
    let claim = guard::open(inv, guard::Study::Streamed)?;
    let r = run_claimed(spec, inv, &claim);
    guard::close(claim, r)
}

fn run_claimed(spec: &RunSpec, inv: &Invocation, claim: &Claim) -> anyhow::Result<RunOutcome> {
    let plan = Plan::new(spec.config.clone())?;
    checks::check_horizon(spec.engine.flags.backend, plan.sim.steps)?;
    let out = inv.out.as_path();
    let (recorded, shard) = checks::open_study(inv, "run")?;
    let k = plan.trials as u64;
    let mode = StatsMode::for_study(plan.arms, plan.trials, plan.config.metrics.exact_values);
    let per = shard.map_or(1, |s| s.count);
    let chunks = WorkList::run(&plan, spec.chunk).chunks().div_ceil(per);
    checks::check_fits(
        out,
        &checks::StudySize {
            rows: plan.config.output.rows,
            arm_trials: plan.arms.saturating_mul(k) / per,
            values: (plan.arms).saturating_mul(StatsMode::values_per_arm(plan.trials)),
            mode,
            points: 1,
            chunks,
            committed: checks::committed_chunks(inv)?,
            chunk_arm_trials: spec.chunk * k,
            trials: plan.trials,
            assembles: shard.is_none(),
        },
    )?;
    for w in &plan.warnings {
        crate::engine::notes::note(&format!("warning: {w}"));
    }
    let (mut eng, note) = checks::open_engine(&spec.engine, &plan.config, inv, plan.sim.steps)?;
    let plant = |_: usize, a: u64| plan.plant_of(a);
    let mut ss = run_spec(&plan, spec, inv, mode, recorded, eng.backend(), &plant)?;
    ss.claim = Some(claim);
    let t0 = Instant::now();
    let dir = StudyDir::new(out);
    let res = match stream::run_streamed(eng.as_mut(), &mut ss, shard, &dir, inv.resume)? {
        Ran::Whole(res) => res,
        Ran::Shard(done) => return Ok(RunOutcome::Shard(done)),
    };
    let verify = verify::verify_sample(eng.as_ref(), &plan, &res.sampled[0], spec.engine.verify)?;
    stream::check_stop(&ss, &dir)?;
    let stats = res.states[0].finish((plan.rho.eq16, plan.rho.u_model));
    let mut m = stream::finish_manifest(&ss);
    m.backend = Some(eng.backend());
    m.engine = Some(eng.describe());
    m.backend_note = Some(eng.note().or(note));
    m.adapter = Some(eng.adapter_info());
    m.arms_on_cpu = Some(eng.arms_on_cpu());
    m.verify = Some(verify);
    m.from_point.clone_from(&spec.from_point);
    let written = write_run_files(&dir, &ss, &stats, &res, t0, m)?;
    Ok(RunOutcome::Done(Box::new(RunDone {
        engine: eng.describe(),
        engine_seconds: res.engine_seconds,
        arm_steps: res.arm_steps,
        out: out.to_path_buf(),
        files: written,
        stats,
        plan,
    })))
}

/// The streamed study of a run: its work list, rows, verify sample and starting manifest (with
/// the identity that resume checks against `recorded`).
fn run_spec<'a>(
    plan: &'a Plan,
    spec: &RunSpec,
    inv: &Invocation,
    mode: StatsMode,
    recorded: Option<Manifest>,
    backend: EngineKind,
    plant: PlantOf<'a>,
) -> anyhow::Result<Spec<'a>> {
    let rows = plan.config.output.rows;
    let study = IdentityStudy {
        rows_plant: Some(spec.rows_plant),
        verify: Some(spec.engine.verify),
        ..IdentityStudy::default()
    };
    let ident = identity::identity("run", &plan.config, study, spec.chunk, mode, backend)?;
    let mut man = Manifest::of_plan(plan, "run");
    man.argv = Some(inv.argv.clone());
    if let Some(m) = &recorded {
        identity::check_identity(
            &inv.out,
            m.identity(&inv.out.display().to_string())?,
            &ident,
        )?;
    }
    let study = ident.hash();
    man.identity = Some(ident);
    man.resume = Some(
        recorded
            .as_ref()
            .and_then(|m| m.resume.clone())
            .unwrap_or_else(|| inv.record()),
    );
    man.spec = Some(StudySpec::Run(spec.clone()));
    man.rows = Some(rows);
    man.statistics = Some(mode.name().into());
    Ok(Spec {
        work: WorkList::run(plan, spec.chunk),
        points: 1,
        mode,
        rows,
        layout: RowsLayout {
            with_point: false,
            plant: spec.rows_plant.then_some(plant),
        },
        sampled: verify::arms_to_keep(plan.arms, spec.engine.verify)
            .into_iter()
            .map(|a| (0, a))
            .collect(),
        manifest: man,
        study,
        quiet: inv.quiet,
        watch: inv.watch.clone(),
        label: "run",
        shard: None,
        batch_arms: 0,
        resume_dir: None,
        shared: false,
        stop: inv.stop.clone(),
        claim: None,
    })
}

/// Writes a finished run's files (rows, summaries, plots, the complete manifest `m`) and
/// removes the chunks' rows; returns the files written.
fn write_run_files(
    dir: &StudyDir,
    spec: &Spec,
    stats: &PointStats,
    res: &Streamed,
    t0: Instant,
    mut m: Manifest,
) -> anyhow::Result<Vec<String>> {
    let out = dir.root.as_path();
    let mut written = write_rows(dir, spec, res, spec.rows)?;
    stream::check_stop(spec, dir)?;
    files::write_atomic(&out.join("summary.csv"), &run_files::summary_csv(stats)?)?;
    files::write_json(&out.join("summary.json"), &run_files::summary_json(stats))?;
    let figs = study_figures::write_run_plots(out, stats, &res.states[0])?;
    written.extend(["summary.csv", "summary.json"].map(String::from));
    written.extend(figs.iter().map(|f| f.file.clone()));
    written.push("manifest.json".into());
    stream::check_stop(spec, dir)?;
    m.timings = Some(timings(t0.elapsed().as_secs_f64(), res));
    m.plots = Some(
        (figs.iter())
            .map(|f| PlotRecord {
                file: f.file.clone(),
                caption: f.caption.clone(),
            })
            .collect(),
    );
    m.files = Some(written.clone());
    files::write_json(&out.join("manifest.json"), &m.to_value())?;
    dir.remove_rows()?;
    Ok(written)
}

/// The timings of a streamed study for manifest.json (engine time over every chunk, resumed
/// ones included; wall time of this invocation).
pub fn timings(wall: f64, res: &Streamed) -> Timings {
    Timings {
        wall_s: Some(wall),
        engine_s: Some(res.engine_seconds),
        arm_steps: Some(res.arm_steps),
        arm_steps_per_s: Some(res.arm_steps as f64 / res.engine_seconds.max(1e-12)),
        chunks: Some(res.chunks),
        chunks_resumed: Some(res.resumed),
        peak_rss_bytes: Some(checks::peak_rss_bytes()),
    }
}

/// Assembles the chunks' rows into trials.csv or trials.parquet, each chunk's file verified
/// against the seal its state committed (`res.rows`: length, checksum, rows decoded and
/// counted); returns the file written. A chunk that cannot be trusted is refused, naming its
/// file (the study's resume runs it again).
pub fn write_rows(
    dir: &StudyDir,
    spec: &Spec,
    res: &Streamed,
    rows: Rows,
) -> anyhow::Result<Vec<String>> {
    let Some(ext) = stream::rows_ext(rows) else {
        return Ok(Vec::new());
    };
    let mut parts = (0..spec.work.chunks()).map(|c| {
        let seal = (res.rows.get(&c)).ok_or_else(|| {
            anyhow::anyhow!(
                "{}: chunk {c} committed no rows file",
                dir.state_path(c).display()
            )
        })?;
        (dir.verify_rows(c, seal, false))
            .map_err(|f| anyhow::anyhow!("{f}; `{}` runs the chunk again", spec.resume_hint(dir)))
    });
    let name = format!("trials.{ext}");
    let dest = dir.root.join(&name);
    match rows {
        Rows::Csv => {
            rows_out::assemble_csv(&dest, &rows_out::csv_header(spec.layout)?, &mut parts)?
        }
        _ => rows_out::assemble_parquet(&dest, spec.layout, &mut parts)?,
    }
    Ok(vec![name])
}
