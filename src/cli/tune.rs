//! `ilcsweep tune`: successive halving with common random numbers over a space of gains
//! (docs/tune.md). Each round is a streamed sweep of its candidates over the arms it adds,
//! committed in `rounds/NN/` of `--out` (so `--resume` reloads the rounds already done and
//! finishes the one in progress); the race and its rule are `stats::race`.

use std::path::{Path, PathBuf};
use std::time::Instant;

use clap::Args;
use serde_json::json;

use crate::cli::args::{ConfigArgs, EngineArgs, ObjectiveArgs};
use crate::cli::study::{self, StudyArgs};
use crate::cli::tune_rounds::{self, LazyEngine, Mode, Pending, Rounds};
use crate::engine::EngineKind;
use crate::output::files;
use crate::output::tune::{self as tune_out, TuneData};
use crate::setup::config::{Config, Rows};
use crate::setup::table;
use crate::stats::objective::Criterion;
use crate::stats::race::{self, RaceSpec};
use crate::stats::state::StatsMode;
use crate::study::grid::{self, Axis};
use crate::study::sweep::{self, Point};
use crate::study::tune::{self as design, Schedule};

/// Options of `tune`.
#[derive(Args, Debug)]
pub struct TuneArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// A dimension of the space KEY=LO:HI[:log]: KEY as `sweep --grid` takes it (gamma, a, h,
    /// gamma_p1, any numeric key path); log samples log(value) uniformly (repeatable).
    #[arg(long = "space", value_name = "KEY=LO:HI[:log]")]
    pub space: Vec<String>,
    /// Candidates from a grid instead of a design: KEY=VALUES as `sweep --grid` (repeatable).
    #[arg(long = "grid", value_name = "KEY=VALUES")]
    pub grid: Vec<String>,
    /// Candidates of the Latin-hypercube design.
    #[arg(long, default_value_t = 64)]
    pub candidates: usize,
    /// Seed of the design (default: sim.seed).
    #[arg(long, value_name = "S")]
    pub design_seed: Option<u64>,
    /// Arms every candidate runs in the first round; each later round adds twice the last's.
    #[arg(long, default_value_t = 4, value_name = "N")]
    pub first_arms: u64,
    /// The most arm-steps (arms × trials × steps, planned) the rounds may use in all.
    #[arg(long, value_name = "ARM-STEPS")]
    pub budget: Option<u64>,
    /// The most rounds.
    #[arg(long, default_value_t = 12, value_name = "R")]
    pub max_rounds: usize,
    /// What the race minimises, as `sweep --objective` and its companions.
    #[command(flatten)]
    pub obj: ObjectiveArgs,
    /// Reads the rounds committed in --out (or --resume DIR) and prints what runs next (its last
    /// line starts `next: none` once the race is over); runs no arm, writes nothing.
    #[arg(long)]
    pub dry_run: bool,
    #[command(flatten)]
    pub study: StudyArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/tune")]
    pub out: PathBuf,
}

/// The candidates: their axes (values per candidate), points and the design in words.
struct Candidates {
    axes: Vec<Axis>,
    points: Vec<Point>,
    design: String,
}

/// `--space` (a Latin hypercube) or `--grid` (its points), validated before any work.
fn candidates(a: &TuneArgs, base: &Config) -> anyhow::Result<Candidates> {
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

/// The flags checked before anything else.
fn check_flags(a: &TuneArgs) -> anyhow::Result<()> {
    if a.study.force && (a.study.shard.is_some() || a.study.shards.is_some()) {
        crate::usage!(
            "--force with --shard: the shards share --out, and one shard would remove the others' work; empty it yourself"
        );
    }
    if let Some(r) = a.study.rows.filter(|r| *r != Rows::None) {
        crate::usage!(
            "--rows {}: tune keeps no per-arm rows (its rounds' states are in rounds/NN/)",
            r.name()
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
fn mode(a: &TuneArgs) -> anyhow::Result<Mode> {
    if a.dry_run {
        return Ok(Mode::DryRun);
    }
    Ok(a.study.shard()?.map_or(Mode::Whole, Mode::Shard))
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
fn check_size(a: &TuneArgs, spec: &RaceSpec, cands: &Candidates, out: &Path) -> anyhow::Result<()> {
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
    if let Some(avail) = study::mem_available().filter(|a| state.saturating_mul(2) > *a) {
        crate::usage!(
            "tune: the rounds' statistics (every arm's values, exact) need about {} of host memory, and {} is available; {fewer}",
            study::gib(state.saturating_mul(2)),
            study::gib(avail)
        );
    }
    if let Some(free) = study::free_space(out).filter(|f| state > *f) {
        crate::usage!(
            "--out {}: the rounds' chunk states need about {} of disk, and {} is free there; {fewer}",
            out.display(),
            study::gib(state),
            study::gib(free)
        );
    }
    Ok(())
}

/// `ilcsweep tune`: space → candidates (validated) → rounds (each one streamed engine batch)
/// → the race's files. A shard runs its part of one round; a dry run reads and prints.
pub fn cmd_tune(a: &TuneArgs) -> anyhow::Result<()> {
    check_flags(a)?;
    let mode = mode(a)?;
    let out: PathBuf = a.study.resume.clone().unwrap_or_else(|| a.out.clone());
    let (base, _) = table::load(a.cfg.config.as_deref(), &a.cfg.preset, &a.cfg.overrides())?;
    let cands = candidates(a, &base)?;
    let criterion = a.obj.criterion(&base, &cands.points)?;
    let plan = |c: usize| &cands.points[c].plan;
    let steps = (cands.points.iter()).map(|p| p.plan.sim.steps).max();
    a.engine.check_horizon(steps.unwrap_or(0))?;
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
    let chunk = a.study.chunk_units()?;
    check_size(a, &spec, &cands, &out)?;
    let joined = existing(&out, a, mode)?;
    let recorded_engine = recorded_engine(&out, joined.as_ref())?;
    let mut eng = LazyEngine::new(&a.study, &a.engine, &base, recorded_engine)?;
    eng.check(steps.unwrap_or(0))?;
    let ident = tune_identity(a, &base, &cands, &criterion, chunk, eng.backend())?;
    let recorded = prepare_out(&out, &ident, joined.as_ref(), mode, &eng.describe())?;
    let t0 = Instant::now();
    let mut rounds = Rounds {
        out: &out,
        points: &cands.points,
        chunk,
        quiet: a.engine.quiet,
        mode,
        ran: None,
        engine_s: 0.0,
    };
    let race = match race::race(&spec, |r, alive, arms| rounds.run(&mut eng, r, alive, arms)) {
        Ok(race) if mode == Mode::Whole => race,
        Ok(race) => {
            tune_rounds::say_over(&race, mode, &out);
            return Ok(());
        }
        Err(e) => match e.downcast_ref::<Pending>() {
            Some(p) => {
                tune_rounds::say_pending(p, mode, &out);
                return Ok(());
            }
            None => return Err(e),
        },
    };
    let stats: Vec<_> = (race.states.iter().enumerate())
        .map(|(c, s)| s.as_ref().map(|s| s.finish(rho(c))))
        .collect();
    let d = TuneData {
        axes: &cands.axes,
        race: &race,
        criterion: &criterion,
        stats: &stats,
        design: &cands.design,
        budget: a.budget,
    };
    let man = json!({
        "identity": ident,
        "resume": recorded.unwrap_or_else(study::resume_record),
        "backend": eng.backend(),
        "engine": eng.describe(),
        "timings": {"wall_s": t0.elapsed().as_secs_f64(), "engine_s": rounds.engine_s},
    });
    write_outputs(&out, &d, man.as_object().cloned().unwrap_or_default())?;
    print_summary(&d, &criterion, &out);
    Ok(())
}

/// The engine (the backend its identity names, its description) of the tune in `out` that this
/// invocation continues (its manifest `m`); `None` for a new tune.
fn recorded_engine(
    out: &Path,
    m: Option<&serde_json::Value>,
) -> anyhow::Result<Option<(EngineKind, String)>> {
    let Some(m) = m else { return Ok(None) };
    let engine = m["engine"].as_str().unwrap_or_default().to_string();
    let b = &m["identity"]["backend"];
    match EngineKind::of_json(b) {
        Some(k) => Ok(Some((k, engine))),
        None => crate::usage!(
            "{}: manifest.json's identity.backend {b} is none of cpu, gpu, gpu+cpu",
            out.display()
        ),
    }
}

/// A tune's identity: everything its results depend on (resume compares it).
fn tune_identity(
    a: &TuneArgs,
    base: &Config,
    cands: &Candidates,
    c: &Criterion,
    chunk: u64,
    backend: EngineKind,
) -> anyhow::Result<serde_json::Value> {
    let config = serde_json::to_value(base)?;
    let candidates: Vec<_> = (cands.axes.iter())
        .map(|x| json!({"name": x.name, "values": x.values}))
        .collect();
    let extra = json!({
        "candidates": candidates,
        "first_arms": a.first_arms,
        "budget": a.budget,
        "max_rounds": a.max_rounds,
        "objective": c.objective.name(),
        "objective_over": c.over.name(),
        "objective_trial": c.trial,
        "max_diverged": c.max_diverged,
    });
    let mode = StatsMode::Exact;
    Ok(study::identity("tune", config, extra, chunk, mode, backend))
}

/// The manifest of the tune this invocation continues: `--resume DIR`'s, or, for a shard or a
/// dry run, the tune already in `--out` (a sibling shard's); `None` for a new tune, whose
/// `--out` must be empty.
fn existing(out: &Path, a: &TuneArgs, mode: Mode) -> anyhow::Result<Option<serde_json::Value>> {
    if let Some(d) = &a.study.resume {
        return Ok(Some(study::resume_manifest(d, "tune")?));
    }
    if mode != Mode::Whole {
        if let Some(m) = tune_rounds::joined_manifest(out)? {
            return Ok(Some(m));
        }
    }
    if mode != Mode::DryRun {
        study::check_out_dir(out, &a.study)?;
    }
    Ok(None)
}

/// Checks the identity of the tune being continued (`joined`) and writes the starting manifest
/// (a shard or a dry run joining a tune leaves it as it is); returns the recorded command of a
/// continued tune.
fn prepare_out(
    out: &Path,
    ident: &serde_json::Value,
    joined: Option<&serde_json::Value>,
    mode: Mode,
    engine: &str,
) -> anyhow::Result<Option<serde_json::Value>> {
    let recorded = match joined {
        Some(m) => {
            study::check_identity(out, &m["identity"], ident)?;
            Some(m["resume"].clone())
        }
        None => None,
    };
    if mode == Mode::DryRun || (joined.is_some() && mode != Mode::Whole) {
        return Ok(recorded);
    }
    std::fs::create_dir_all(out)?;
    let m = json!({
        "tool": "ilcsweep",
        "command": "tune",
        "status": "running",
        "identity": ident,
        "resume": recorded.clone().unwrap_or_else(study::resume_record),
        "engine": engine,
    });
    files::write_json(&out.join("manifest.json"), &m)?;
    Ok(recorded)
}

/// candidates.csv, rounds.csv, best.json, the plots, report.md and manifest.json.
fn write_outputs(
    out: &Path,
    d: &TuneData,
    mut man: serde_json::Map<String, serde_json::Value>,
) -> anyhow::Result<()> {
    files::write_atomic(&out.join("candidates.csv"), &tune_out::candidates_csv(d)?)?;
    files::write_atomic(&out.join("rounds.csv"), &tune_out::rounds_csv(d)?)?;
    files::write_json(&out.join("best.json"), &tune_out::best_json(d))?;
    let mut figs = vec![tune_out::race_plot(out, d)?];
    figs.extend(tune_out::survivors_plot(out, d)?);
    let argv = crate::cli::study::recorded_argv(&man["resume"]);
    let md = tune_out::report_md(d, &argv, &figs);
    files::write_atomic(&out.join("report.md"), md.as_bytes())?;
    man.insert("tool".into(), json!("ilcsweep"));
    man.insert("command".into(), json!("tune"));
    man.insert("status".into(), json!("complete"));
    man.insert("arm_steps".into(), json!(d.race.arm_steps));
    man.insert("arm_steps_planned".into(), json!(d.race.planned));
    man.insert("budget".into(), json!(d.budget));
    man.insert("stop".into(), json!(d.race.stop.name()));
    man.insert("stop_reason".into(), json!(d.race.stop.text()));
    man.insert("rounds".into(), json!(d.race.rounds.len()));
    man.insert("best".into(), json!(d.race.best()));
    let mut written: Vec<String> = ["candidates.csv", "rounds.csv", "best.json", "report.md"]
        .map(String::from)
        .to_vec();
    written.extend(figs.iter().map(|f| f.file.clone()));
    written.push("manifest.json".into());
    man.insert("files".into(), json!(written));
    files::write_json(&out.join("manifest.json"), &serde_json::Value::Object(man))
}

/// The rounds and the best candidate on stdout.
fn print_summary(d: &TuneData, c: &Criterion, out: &Path) {
    println!(
        "round  arms  candidates  leader  objective {} ({})  dropped worse/halving",
        c.objective.name(),
        c.objective.unit()
    );
    for r in &d.race.rounds {
        println!(
            "{:>5}  {:>4}  {:>10}  {:>6}  {:>12}  {}/{}",
            r.round + 1,
            r.arms.end,
            r.ranked.len(),
            r.leader(),
            r.values[0].map_or("-".into(), crate::output::plot::fmt_num),
            r.dropped_worse.len(),
            r.dropped_halving.len()
        );
    }
    let best = d.race.best();
    let label = grid::point_label(
        d.axes,
        &d.axes.iter().map(|a| a.values[best]).collect::<Vec<_>>(),
    );
    println!(
        "best: candidate {best} ({label}); stopped: {}; {} arm-steps{}; wrote {}",
        d.race.stop.text(),
        d.race.arm_steps,
        d.budget.map_or(String::new(), |b| format!(" of {b}")),
        out.display()
    );
    if let Some(t) = (d.race.rounds.last()).and_then(|r| tune_out::tie_note_of(d, r)) {
        println!("note: {t}");
    }
}
