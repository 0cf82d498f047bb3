//! `ilcsweep tune`: arguments → [`TuneSpec`] → [`tune_study::tune`] → the rounds and the best
//! candidate (docs/tune.md).

use std::path::{Path, PathBuf};

use clap::Args;

use crate::cli::args::{ConfigArgs, EngineArgs, ObjectiveArgs};
use crate::cli::study_args::StudyArgs;
use crate::output::tune_files::{self as tune_out, TuneData};
use crate::runtime::tune_rounds::{Mode, Pending};
use crate::runtime::tune_study::{self, TuneOutcome};
use crate::runtime::Invocation;
use crate::setup::config::Rows;
use crate::setup::table;
use crate::stats::objective::Criterion;
use crate::study::grid;
use crate::study::spec::TuneSpec;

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
    Ok(())
}

/// `ilcsweep tune`.
pub fn cmd_tune(a: &TuneArgs) -> anyhow::Result<()> {
    check_flags(a)?;
    let (config, _) = table::load(a.cfg.config.as_deref(), &a.cfg.preset, &a.cfg.overrides())?;
    let spec = TuneSpec {
        config,
        space: a.space.clone(),
        grid: a.grid.clone(),
        candidates: a.candidates,
        design_seed: a.design_seed,
        first_arms: a.first_arms,
        budget: a.budget,
        max_rounds: a.max_rounds,
        objective: a.obj.spec(),
        chunk: a.study.chunk_units()?,
        engine: a.engine.choice(),
    };
    run_recorded(&spec, &invocation(a)?)
}

/// This invocation: `--out` (or `--resume DIR`), its shard, `--dry-run`, `-q`.
pub fn invocation(a: &TuneArgs) -> anyhow::Result<Invocation> {
    let mut inv = a.study.invocation(&a.out, a.engine.quiet)?;
    inv.dry_run = a.dry_run;
    Ok(inv)
}

/// Runs a tune spec (given, or recorded: a bare `--resume`) into `inv` and prints what it did.
pub fn run_recorded(spec: &TuneSpec, inv: &Invocation) -> anyhow::Result<()> {
    match tune_study::tune(spec, inv)? {
        TuneOutcome::Done(d) => print_summary(&d.data(), &d.criterion, &d.out),
        TuneOutcome::Pending(p, mode) => say_pending(&p, mode, &inv.out),
        TuneOutcome::Over(race, mode) => say_over(&race, mode, &inv.out),
    }
    Ok(())
}

/// What a shard or a dry run says when it stops at a round (`Pending`), on stdout.
fn say_pending(p: &Pending, mode: Mode, out: &Path) {
    let again = "run the shards again once all have (each then runs its part of the next round)";
    match (mode, p.ran) {
        (Mode::Shard(sh), Some(r)) if r == p.round => {
            println!("shard {}/{}: ran its part of {p}; {again}", sh.index, sh.count)
        }
        (Mode::Shard(sh), Some(r)) => println!(
            "shard {}/{}: ran its part of round {}, which completed it; next: {p}; run the shards again",
            sh.index,
            sh.count,
            r + 1
        ),
        (Mode::Shard(sh), None) => println!(
            "shard {}/{}: its part of round {} was committed before; waiting for the others: {p}",
            sh.index,
            sh.count,
            p.round + 1
        ),
        _ if !out.join("manifest.json").exists() => {
            println!("next: {p}; no tune is in {} yet", out.display())
        }
        _ => println!(
            "next: {p}; `ilcsweep tune --resume {} --shard I/N` runs a shard's part, `ilcsweep tune --resume {}` the rest",
            out.display(),
            out.display()
        ),
    }
}

/// What a shard or a dry run says when the race is over (every round it needs is complete).
fn say_over(race: &crate::stats::race::Race, mode: Mode, out: &Path) {
    let who = match mode {
        Mode::Shard(sh) => format!("shard {}/{}: ", sh.index, sh.count),
        _ => "next: none: ".into(),
    };
    println!(
        "{who}the race is over ({} after round {}); `ilcsweep tune --resume {}` writes the outputs",
        race.stop.text(),
        race.rounds.len(),
        out.display()
    );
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
