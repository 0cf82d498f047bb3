//! `ilcsweep tune`: arguments → [`TuneSpec`] → [`tune_study::tune`] → the rounds and the best
//! candidate (docs/tune.md).

use std::path::Path;

pub use crate::cli::args::TuneArgs;
use crate::output::tune_files::{self as tune_out, TuneData};
use crate::runtime::tune_study::{self, TuneOutcome};
use crate::runtime::Invocation;
use crate::setup::config::Rows;
use crate::stats::objective::Criterion;
use crate::study::grid;
use crate::study::spec::TuneSpec;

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
    let resumed = a.cfg.resumed(a.study.resume.as_deref(), "tune")?;
    let config = a.cfg.load(resumed, &[])?;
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
        o => println!("{}", o.stop_text(&inv.out).unwrap_or_default()),
    }
    Ok(())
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
