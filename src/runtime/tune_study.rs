//! Tuning by racing ([`tune`]): successive halving with common random numbers over a space of
//! gains (docs/tune.md). Each round is a streamed sweep of its candidates over the arms it adds,
//! committed in `rounds/NN/` of the tune's directory (so a resume reloads the rounds already
//! done and finishes the one in progress); the race and its rule are `stats::race`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::output::claim::Claim;
use crate::output::files;
use crate::output::tune_files::{self as tune_out, TuneData};
use crate::runtime::tune_rounds::{self, LazyEngine, Mode, Pending, Rounds};
use crate::runtime::{checks, guard, identity, Invocation};
use crate::setup::config::Config;
use crate::stats::convergence::PointStats;
use crate::stats::objective::Criterion;
use crate::stats::race::Schedule;
use crate::stats::race::{self, Race, RaceSpec};
use crate::stats::state::StatsMode;
use crate::study::design;
use crate::study::grid::{self, Axis};
use crate::study::manifest::{
    CandidateAxis, Identity, IdentityStudy, Manifest, ResumeRecord, Status, Timings,
};
use crate::study::points::{self as sweep, Point};
use crate::study::spec::{StudySpec, TuneSpec};

/// The candidates: their axes (values per candidate), points and the design in words.
pub struct Candidates {
    pub axes: Vec<Axis>,
    pub points: Vec<Point>,
    pub design: String,
}

/// `--space` (a Latin hypercube) or `--grid` (its points), validated before any work.
fn candidates(a: &TuneSpec, base: &Config) -> anyhow::Result<Candidates> {
    let n0 = a.first_arms;
    if !a.space.is_empty() && !a.grid.is_empty() {
        crate::usage!("--space and --grid: give one of them (a design over a space, or a grid)");
    }
    if a.space.is_empty() && a.grid.is_empty() {
        crate::usage!("tune: give the space (--space KEY=LO:HI[:log], repeatable) or a --grid");
    }
    if a.grid.is_empty() {
        if a.candidates < 2 {
            crate::usage!("--candidates {}: need at least 2", a.candidates);
        }
        let dims = a
            .space
            .iter()
            .map(|s| design::parse_space(s))
            .collect::<Result<Vec<_>, _>>()?;
        let space_axes: Vec<Axis> = dims.iter().map(|d| d.axis.clone()).collect();
        grid::check_distinct("--space", &space_axes)?;
        let seed = a.design_seed.unwrap_or(base.sim.seed);
        let values = design::latin_hypercube(&dims, a.candidates, seed);
        let axes = design::candidate_axes(&dims, &values);
        let points = sweep::points_at(base, &axes, values, n0)?;
        let design = format!(
            "Latin hypercube of {} candidates, seed {seed}",
            a.candidates
        );
        return Ok(Candidates {
            axes,
            points,
            design,
        });
    }
    let grid_axes = a
        .grid
        .iter()
        .map(|g| grid::parse_grid_arg(g))
        .collect::<Result<Vec<_>, _>>()?;
    let grid_axes = grid::combine_axes(Vec::new(), grid_axes)?;
    let points = sweep::build_points(base, &grid_axes, n0)?;
    let values: Vec<Vec<f64>> = points.iter().map(|p| p.values.clone()).collect();
    let axes = grid_axes
        .iter()
        .enumerate()
        .map(|(k, ax)| Axis {
            values: values.iter().map(|v| v[k]).collect(),
            ..ax.clone()
        })
        .collect();
    Ok(Candidates {
        axes,
        design: format!("the {} points of the grid", points.len()),
        points,
    })
}

/// The spec's checks before anything else.
fn check_spec(a: &TuneSpec) -> anyhow::Result<()> {
    if let Some((word, _)) = a.objective.over.split_once(':') {
        crate::usage!(
            "--objective-over {}: tune takes single, worst or mean (over trials), not {word}:AXIS: its race drops candidates one by one, so the points a robust point combines would be eliminated apart, and a Latin-hypercube design has no grid values to group by; use `ilcsweep sweep --objective-over {}` (docs/tune.md)",
            a.objective.over,
            a.objective.over
        );
    }
    if a.first_arms == 0 {
        crate::usage!("--first-arms 0: need at least one arm");
    }
    if a.max_rounds == 0 {
        crate::usage!("--max-rounds 0: need at least one round");
    }
    Ok(())
}

/// How this invocation treats the rounds: `--dry-run`, a shard, or the whole tune.
fn mode(inv: &Invocation) -> Mode {
    if inv.dry_run {
        return Mode::DryRun;
    }
    inv.shard.map_or(Mode::Whole, Mode::Shard)
}

/// The most values the rounds keep in memory (every arm's, exact): the rounds as halving plans
/// them (eliminations only remove work), within the budget and `--max-rounds`.
fn planned_values(spec: &RaceSpec, trials: u32) -> u64 {
    let (mut alive, mut planned, mut units) = (spec.candidates, 0u64, 0u64);
    for r in 0..spec.max_rounds {
        let all: Vec<usize> = (0..alive).collect();
        let cost = race::round_cost(spec, r, &all);
        if spec.budget.is_some_and(|b| planned + cost > b) || alive == 0 {
            break;
        }
        planned += cost;
        let n = spec.schedule.arms(r);
        units = units.saturating_add(alive as u64 * (n.end - n.start));
        if alive <= 1 {
            break;
        }
        alive = Schedule::keep(alive);
    }
    units.saturating_mul(StatsMode::values_per_arm(trials))
}

/// The budget against the first round's cost, and the memory and disk the rounds need.
fn check_size(a: &TuneSpec, spec: &RaceSpec, cands: &Candidates, out: &Path) -> anyhow::Result<()> {
    let all: Vec<usize> = (0..cands.points.len()).collect();
    let first = race::round_cost(spec, 0, &all);
    if let Some(b) = a.budget.filter(|b| *b < first) {
        crate::usage!("--budget {b}: the first round alone needs {first} arm-steps ({} candidates × {} arms × trials × steps)", all.len(), a.first_arms);
    }
    let trials = (cands.points.iter().map(|p| p.plan.trials).max()).unwrap_or(1);
    check_fits(out, planned_values(spec, trials))
}

/// Refuses a tune whose rounds' states (every arm's values, kept exactly for the intervals and
/// the paired tests; `values` at most) would not fit in host memory or on the disk of `out`.
fn check_fits(out: &Path, values: u64) -> anyhow::Result<()> {
    // Each value twice (the metric's and the per-arm rows'), 8 bytes each; in memory, the
    // race's merged states and a round's being loaded.
    let state = values.saturating_mul(16);
    let fewer = "use fewer --candidates, fewer --first-arms, a --budget or fewer --max-rounds";
    if let Some(avail) = checks::mem_available().filter(|a| state.saturating_mul(2) > *a) {
        crate::usage!(
            "tune: the rounds' statistics (every arm's values, exact) need about {} of host memory, and {} is available; {fewer}",
            checks::gib(state.saturating_mul(2)),
            checks::gib(avail)
        );
    }
    if let Some(free) = checks::free_space(out).filter(|f| state > *f) {
        crate::usage!(
            "--out {}: the rounds' chunk states need about {} of disk, and {} is free there; {fewer}",
            out.display(),
            checks::gib(state),
            checks::gib(free)
        );
    }
    Ok(())
}

/// A finished tune: what its summary on stdout is made of.
pub struct TuneDone {
    pub axes: Vec<Axis>,
    pub race: Race,
    pub criterion: Criterion,
    pub stats: Vec<Option<PointStats>>,
    pub design: String,
    pub budget: Option<u64>,
    pub out: PathBuf,
}

impl TuneDone {
    /// The tune's data as its files take it.
    pub fn data(&self) -> TuneData<'_> {
        TuneData {
            axes: &self.axes,
            race: &self.race,
            criterion: &self.criterion,
            stats: &self.stats,
            design: &self.design,
            budget: self.budget,
        }
    }
}

/// What a tune invocation did.
pub enum TuneOutcome {
    Done(Box<TuneDone>),
    /// A shard or a dry run stopped at a round it does not finish.
    Pending(Pending, Mode),
    /// A shard or a dry run found the race over (the outputs are not written).
    Over(Box<Race>, Mode),
}

impl TuneOutcome {
    /// What a shard or a dry run says when it stops at a round or finds the race over (one
    /// line about the tune in `out`); `None` for a finished tune.
    pub fn stop_text(&self, out: &Path) -> Option<String> {
        match self {
            TuneOutcome::Done(_) => None,
            TuneOutcome::Pending(p, mode) => Some(pending_text(p, *mode, out)),
            TuneOutcome::Over(race, mode) => {
                let who = match mode {
                    Mode::Shard(sh) => format!("shard {}/{}: ", sh.index, sh.count),
                    _ => "next: none: ".into(),
                };
                Some(format!(
                    "{who}the race is over ({} after round {}); `ilcsweep tune --resume {}` writes the outputs",
                    race.stop.text(),
                    race.rounds.len(),
                    out.display()
                ))
            }
        }
    }
}

/// What a shard or a dry run says when it stops at the round `p`.
fn pending_text(p: &Pending, mode: Mode, out: &Path) -> String {
    let again = "run the shards again once all have (each then runs its part of the next round)";
    match (mode, p.ran) {
        (Mode::Shard(sh), Some(r)) if r == p.round => {
            format!("shard {}/{}: ran its part of {p}; {again}", sh.index, sh.count)
        }
        (Mode::Shard(sh), Some(r)) => format!(
            "shard {}/{}: ran its part of round {}, which completed it; next: {p}; run the shards again",
            sh.index,
            sh.count,
            r + 1
        ),
        (Mode::Shard(sh), None) => format!(
            "shard {}/{}: its part of round {} was committed before; waiting for the others: {p}",
            sh.index,
            sh.count,
            p.round + 1
        ),
        _ if !out.join("manifest.json").exists() => {
            format!("next: {p}; no tune is in {} yet", out.display())
        }
        _ => format!(
            "next: {p}; `ilcsweep tune --resume {} --shard I/N` runs a shard's part, `ilcsweep tune --resume {}` the rest",
            out.display(),
            out.display()
        ),
    }
}

/// Runs (or resumes, or runs a shard's part of, or dry-runs) the tune `a` into `inv.out`:
/// space → candidates (validated) → rounds (each one streamed engine batch) → the race's
/// files; its directory claimed around the work ([`guard`]: shared by the shards).
pub fn tune(a: &TuneSpec, inv: &Invocation) -> anyhow::Result<TuneOutcome> {
    let claim = guard::open(inv, guard::Study::Tune)?;
    let r = tune_claimed(a, inv, &claim);
    guard::close(claim, r)
}

fn tune_claimed(a: &TuneSpec, inv: &Invocation, claim: &Claim) -> anyhow::Result<TuneOutcome> {
    check_spec(a)?;
    let mode = mode(inv);
    let out = inv.out.as_path();
    let base = &a.config;
    let cands = candidates(a, base)?;
    let criterion = crate::runtime::sweep_study::criterion(&a.objective, base, &cands.points)?;
    let plan = |c: usize| &cands.points[c].plan;
    let steps = (cands.points.iter()).map(|p| p.plan.sim.steps).max();
    checks::check_horizon(a.engine.flags.backend, steps.unwrap_or(0))?;
    let arm_cost = |c: usize| plan(c).trials as u64 * plan(c).sim.steps as u64;
    let rho = |c: usize| (plan(c).rho.eq16, plan(c).rho.u_model);
    let spec = RaceSpec {
        criterion: &criterion,
        candidates: cands.points.len(),
        schedule: Schedule { n0: a.first_arms },
        budget: a.budget,
        arm_cost: &arm_cost,
        max_rounds: a.max_rounds,
        rho: &rho,
    };
    check_size(a, &spec, &cands, out)?;
    let joined = existing(inv, mode)?;
    let recorded_engine = joined.as_ref().map(|m| {
        let backend = (m.identity.as_ref()).map_or(crate::engine::EngineKind::Cpu, |i| i.backend);
        (backend, m.engine.clone().unwrap_or_default())
    });
    let mut eng = LazyEngine::new(&a.engine, base, inv, recorded_engine)?;
    eng.check(steps.unwrap_or(0))?;
    let ident = tune_identity(a, &cands, &criterion, eng.backend())?;
    if mode != Mode::DryRun {
        guard::begin(claim, inv)?;
    }
    let recorded = prepare_out(a, inv, &ident, joined.as_ref(), mode, &eng.describe())?;
    let t0 = Instant::now();
    let mut rounds = Rounds {
        out,
        points: &cands.points,
        chunk: a.chunk,
        quiet: inv.quiet,
        watch: inv.watch.clone(),
        mode,
        ran: None,
        engine_s: 0.0,
        stop: inv.stop.clone(),
        study: ident.hash(),
        claim: Some(claim),
    };
    let race = match race::race(&spec, |r, alive, arms| rounds.run(&mut eng, r, alive, arms)) {
        Ok(race) if mode == Mode::Whole => race,
        Ok(race) => return Ok(TuneOutcome::Over(Box::new(race), mode)),
        Err(e) => match e.downcast::<Pending>() {
            Ok(p) => return Ok(TuneOutcome::Pending(p, mode)),
            Err(e) => return Err(e),
        },
    };
    let stats: Vec<_> = (race.states.iter().enumerate())
        .map(|(c, s)| s.as_ref().map(|s| s.finish(rho(c))))
        .collect();
    let done = TuneDone {
        axes: cands.axes,
        race,
        criterion: criterion.clone(),
        stats,
        design: cands.design,
        budget: a.budget,
        out: out.to_path_buf(),
    };
    let mut man = tune_manifest(a, &ident, recorded, inv);
    man.backend = Some(eng.backend());
    man.engine = Some(eng.describe());
    man.timings = Some(Timings {
        wall_s: Some(t0.elapsed().as_secs_f64()),
        engine_s: Some(rounds.engine_s),
        ..Timings::default()
    });
    write_outputs(out, &done.data(), man)?;
    Ok(TuneOutcome::Done(Box::new(done)))
}

/// A tune's identity: everything its results depend on (resume compares it).
fn tune_identity(
    a: &TuneSpec,
    cands: &Candidates,
    c: &Criterion,
    backend: crate::engine::EngineKind,
) -> anyhow::Result<Identity> {
    let study = IdentityStudy {
        candidates: Some(
            (cands.axes.iter())
                .map(|x| CandidateAxis {
                    name: x.name.clone(),
                    values: x.values.clone(),
                })
                .collect(),
        ),
        first_arms: Some(a.first_arms),
        budget: Some(a.budget),
        max_rounds: Some(a.max_rounds),
        objective: Some(c.objective.name()),
        objective_over: Some(c.over.name().into()),
        objective_trial: Some(c.trial),
        max_diverged: Some(c.max_diverged),
        ..IdentityStudy::default()
    };
    identity::identity("tune", &a.config, study, a.chunk, StatsMode::Exact, backend)
}

/// The manifest of the tune this invocation continues: `--resume DIR`'s, or, for a shard or a
/// dry run, the tune already in `--out` (a sibling shard's); `None` for a new tune, whose
/// `--out` must be empty.
fn existing(inv: &Invocation, mode: Mode) -> anyhow::Result<Option<Manifest>> {
    if inv.resume {
        return Ok(Some(identity::resumable(&inv.out, "tune")?));
    }
    if mode != Mode::Whole {
        if let Some(m) = tune_rounds::joined_manifest(&inv.out)? {
            return Ok(Some(m));
        }
    }
    if mode != Mode::DryRun {
        checks::check_out_dir(&inv.out, false, inv.force)?;
    }
    Ok(None)
}

/// The tune's manifest: its identity, the command as first given and its spec.
fn tune_manifest(
    a: &TuneSpec,
    ident: &Identity,
    recorded: Option<ResumeRecord>,
    inv: &Invocation,
) -> Manifest {
    Manifest {
        version: None,
        identity: Some(ident.clone()),
        resume: Some(recorded.unwrap_or_else(|| inv.record())),
        spec: Some(StudySpec::Tune(a.clone())),
        ..Manifest::new("tune")
    }
}

/// Checks the identity of the tune being continued (`joined`) and writes the starting manifest
/// (a shard or a dry run joining a tune leaves it as it is); returns the recorded command of a
/// continued tune.
fn prepare_out(
    a: &TuneSpec,
    inv: &Invocation,
    ident: &Identity,
    joined: Option<&Manifest>,
    mode: Mode,
    engine: &str,
) -> anyhow::Result<Option<ResumeRecord>> {
    let out = inv.out.as_path();
    let recorded = match joined {
        Some(m) => {
            identity::check_identity(out, m.identity("--resume")?, ident)?;
            m.resume.clone()
        }
        None => None,
    };
    if mode == Mode::DryRun || (joined.is_some() && mode != Mode::Whole) {
        return Ok(recorded);
    }
    files::prepare_dir(out)?;
    let mut m = tune_manifest(a, ident, recorded.clone(), inv);
    m.status = Some(Status::Running);
    m.engine = Some(engine.into());
    files::write_json(&out.join("manifest.json"), &m.to_value())?;
    Ok(recorded)
}

/// candidates.csv, rounds.csv, best.json, the plots, report.md and manifest.json.
fn write_outputs(out: &Path, d: &TuneData, mut man: Manifest) -> anyhow::Result<()> {
    files::write_atomic(&out.join("candidates.csv"), &tune_out::candidates_csv(d)?)?;
    files::write_atomic(&out.join("rounds.csv"), &tune_out::rounds_csv(d)?)?;
    files::write_json(&out.join("best.json"), &tune_out::best_json(d))?;
    let mut figs = vec![tune_out::race_plot(out, d)?];
    figs.extend(tune_out::survivors_plot(out, d)?);
    let md = tune_out::report_md(d, &man.recorded_argv(), &figs);
    files::write_atomic(&out.join("report.md"), md.as_bytes())?;
    man.status = Some(Status::Complete);
    man.arm_steps = Some(d.race.arm_steps);
    man.arm_steps_planned = Some(d.race.planned);
    man.budget = Some(d.budget);
    man.stop = Some(d.race.stop.name().into());
    man.stop_reason = Some(d.race.stop.text().into());
    man.rounds = Some(d.race.rounds.len());
    man.best = Some(d.race.best());
    let mut written: Vec<String> = ["candidates.csv", "rounds.csv", "best.json", "report.md"]
        .map(String::from)
        .to_vec();
    written.extend(figs.iter().map(|f| f.file.clone()));
    written.push("manifest.json".into());
    man.files = Some(written);
    files::write_json(&out.join("manifest.json"), &man.to_value())
}
