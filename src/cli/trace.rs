//! `ilcsweep trace`: one arm, every control step, on the f64 CPU reference: from given initial
//! states (`--x0`), or replaying one arm of a finished run or sweep (`--from DIR --arm I
//! [--point P]`, `study::replay`).

use std::path::{Path, PathBuf};

use clap::Args;
use nalgebra::Vector4;

use crate::cli::args::{parse_state, ConfigArgs};
use crate::engine::EngineKind;
use crate::runtime::trace_arm::{self, Subject};
use crate::stats::trial::{tracking, Tracking};
use crate::study::replay::{Agreement, Replay};
use crate::study::trace::Trace;

/// Options of `trace`.
#[derive(Args, Debug)]
pub struct TraceArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// Initial state q1,q2,qd1,qd2 (rad, rad/s). Give it once (the same state in every trial
    /// and after the last) or once per trial in order, plus once more with law.reference = next
    /// (the state after the last trial, which eq. 15 compares with); any other count is refused.
    #[arg(long, value_name = "Q1,Q2,QD1,QD2")]
    pub x0: Vec<String>,
    /// Replays one arm of the run or sweep that wrote DIR exactly (its configuration, seed,
    /// initial states, perturbed plant, noise and grid point); takes no --x0, CONFIG, --preset,
    /// --set, --trials or --seed.
    #[arg(long, value_name = "DIR")]
    pub from: Option<PathBuf>,
    /// With --from: the arm to replay, as in DIR/trials.csv's arm column (from 0).
    #[arg(long, value_name = "I")]
    pub arm: Option<String>,
    /// With --from a sweep: the grid point, as in DIR/points.csv's point column (from 0).
    #[arg(long, value_name = "P")]
    pub point: Option<String>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
}

pub fn cmd_trace(a: &TraceArgs) -> anyhow::Result<()> {
    let s = match &a.from {
        Some(dir) => from_dir(a, dir)?,
        None => from_x0(a)?,
    };
    let d = trace_arm::trace(s, &a.out, std::env::args().collect())?;
    let s = &d.subject;
    println!("{}", crate::cli::validate::pulse_line(&s.plan));
    print_table(&d.trace, s.plan.config.metrics.tol);
    if let (Some((r, _)), Some(ag)) = (&s.replay, &d.agreement) {
        print_agreement(r, ag);
    }
    println!(
        "wrote trace.csv, trace.svg, trials.csv and manifest.json in {}",
        a.out.display()
    );
    Ok(())
}

/// An arm or point number (from 0).
fn parse_index(flag: &str, s: &str) -> anyhow::Result<u64> {
    s.trim().parse().map_err(|_| {
        crate::setup::config::ConfigError::Usage(format!(
            "{flag} {s}: expected a whole number ≥ 0 (numbered from 0)"
        ))
        .into()
    })
}

/// `--x0`: the plan of the configuration and the given states.
fn from_x0(a: &TraceArgs) -> anyhow::Result<Subject> {
    if let Some(i) = &a.arm {
        crate::usage!("--arm {i}: only with --from DIR (replaying an arm of a run or sweep)");
    }
    if let Some(p) = &a.point {
        crate::usage!("--point {p}: only with --from DIR (replaying an arm of a sweep)");
    }
    if a.x0.is_empty() {
        crate::usage!("--x0: give the initial state q1,q2,qd1,qd2 (once, or once per trial), or replay an arm with --from DIR --arm I");
    }
    let plan = a.cfg.plan(&["sim.arms=1".to_string()])?;
    let given: Vec<Vector4<f64>> =
        a.x0.iter()
            .map(|s| parse_state("--x0", s))
            .collect::<anyhow::Result<_>>()?;
    trace_arm::from_x0(plan, given)
}

/// `--from DIR --arm I [--point P]`: the run's plan rebuilt, the arm's job as the run had it,
/// checked against DIR/trials.csv's initial states.
fn from_dir(a: &TraceArgs, dir: &Path) -> anyhow::Result<Subject> {
    let not = "not with --from DIR, which replays the run's own";
    if let Some(x) = a.x0.first() {
        crate::usage!("--x0 {x}: {not} initial states");
    }
    let c = &a.cfg;
    if let Some(p) = &c.config {
        crate::usage!("{}: {not} configuration", p.display());
    }
    if let Some(s) = c.sets.first() {
        crate::usage!("--set {s}: {not} configuration");
    }
    if let Some(k) = c.trials {
        crate::usage!("--trials {k}: {not} trials");
    }
    if let Some(k) = c.seed {
        crate::usage!("--seed {k}: {not} seed");
    }
    if c.preset != "paper" {
        crate::usage!("--preset {}: {not} configuration", c.preset);
    }
    let arm = match &a.arm {
        Some(s) => parse_index("--arm", s)?,
        None => crate::usage!(
            "--arm: --from DIR needs the arm to replay (--arm I, as in DIR/trials.csv)"
        ),
    };
    let point = a
        .point
        .as_deref()
        .map(|s| parse_index("--point", s))
        .transpose()?;
    crate::runtime::trace_arm::from_dir(dir, arm, point)
}

/// The per-trial table on stdout, trials numbered from 1: t* of a trial that never tracked
/// (error above `tol` at T; `stats::trial`) is +∞, printed `inf` as `run` prints it (trials.csv
/// keeps the engines' t* = T, with end1 and end2 to tell).
fn print_table(tr: &Trace, tol: f64) {
    println!("trial  t_track (s)  sup1 (rad)  sup2 (rad)  tail1 (rad)  tail2 (rad)");
    for (j, o) in tr.outcomes.iter().enumerate() {
        let k = j + 1;
        let t = match tracking(o, tol) {
            Tracking::Tracked(t) => format!("{t:.3}"),
            Tracking::Never => "inf".into(),
            Tracking::Diverged => String::new(),
        };
        match o.metrics() {
            Some(m) => println!(
                "{k:>5}  {t:>11}  {:>10.3e}  {:>10.3e}  {:>11.3e}  {:>11.3e}",
                m.sup[0], m.sup[1], m.tail[0], m.tail[1]
            ),
            None => println!("{k:>5}  diverged"),
        }
    }
}

/// How the replay agrees with DIR/trials.csv (or trials.parquet), on stdout (a warning when DIR ran on the f64 CPU
/// engine and they differ at all).
fn print_agreement(r: &Replay, ag: &Agreement) {
    let at = r
        .point
        .as_ref()
        .map_or(String::new(), |p| format!(" at point {} ({})", p.0, p.1));
    println!(
        "replay of arm {}{at} of {} ({} on {}): {} metric values compared with its {}, max |difference| = {:e}; diverged in one and not the other: {} trials",
        r.arm,
        r.dir.display(),
        r.command,
        r.backend_name(),
        ag.values,
        r.rows_file(),
        ag.max_abs_deviation,
        ag.diverged_mismatch
    );
    if r.backend == Some(EngineKind::Cpu)
        && (ag.max_abs_deviation != 0.0 || ag.diverged_mismatch != 0)
    {
        eprintln!(
            "warning: the replay differs from {} although that run used the f64 CPU engine, as trace does",
            r.rows_file()
        );
    }
}
