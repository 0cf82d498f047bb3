//! `ilcsweep trace`: one arm, every control step, on the f64 CPU reference: from given initial
//! states (`--x0`), or replaying one arm of a finished run or sweep (`--from DIR --arm I
//! [--point P]`, `study::replay`).

use std::path::{Path, PathBuf};

use clap::Args;
use nalgebra::Vector4;

use crate::cli::args::{parse_state, ConfigArgs};
use crate::engine::EngineKind;
use crate::output::{figures, files, run_files};
use crate::setup::plan::{ArmJob, Plan};
use crate::stats::trial::{tracking, Tracking};
use crate::study::manifest::{Manifest, ReplayRecord};
use crate::study::replay::{self, Agreement, RecordedTrial, Replay};
use crate::study::trace::{self, Trace};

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

/// What is traced: the plan, the arm's job, every initial state (one per trial, and the one
/// after the last with law.reference = next), and for a replay its source and recorded rows.
struct Subject {
    plan: Plan,
    job: ArmJob,
    states: Vec<Vector4<f64>>,
    replay: Option<(Replay, Vec<RecordedTrial>)>,
}

pub fn cmd_trace(a: &TraceArgs) -> anyhow::Result<()> {
    let s = match &a.from {
        Some(dir) => from_dir(a, dir)?,
        None => from_x0(a)?,
    };
    for w in &s.plan.warnings {
        eprintln!("warning: {w}");
    }
    let tr = trace::trace_job(&s.plan, &s.job);
    let agreement = s
        .replay
        .as_ref()
        .map(|(_, rows)| replay::agreement(rows, &tr.outcomes));
    let csv = trace::trace_csv(&tr)?;
    let point = s
        .replay
        .as_ref()
        .and_then(|(r, _)| r.point.as_ref().map(|p| p.0));
    let record = trace::trace_record(&s.job, &tr);
    let trials = run_files::arm_trials_csv(point, &record, &s.job.setup.plant)?;
    let man = manifest(&s, agreement.as_ref());
    files::prepare_dir(&a.out)?;
    files::write_atomic(&a.out.join("trace.csv"), &csv)?;
    files::write_atomic(&a.out.join("trials.csv"), &trials)?;
    figures::write_trace_svg(&a.out.join("trace.svg"), &tr, s.plan.trials)?;
    files::write_json(&a.out.join("manifest.json"), &man.to_value())?;
    println!("{}", crate::cli::validate::pulse_line(&s.plan));
    print_table(&tr, s.plan.config.metrics.tol);
    if let (Some((r, _)), Some(ag)) = (&s.replay, &agreement) {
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
    let states = x0_states(&plan, given)?;
    let job = plan.job_with_states(0, &states);
    Ok(Subject {
        plan,
        job,
        states,
        replay: None,
    })
}

/// The states of every trial from `--x0`: one state for all, or exactly one per trial (plus the
/// one after the last with law.reference = next). Never padded.
fn x0_states(plan: &Plan, given: Vec<Vector4<f64>>) -> anyhow::Result<Vec<Vector4<f64>>> {
    let need = plan.states_per_arm();
    match given.len() {
        1 => Ok(vec![given[0]; need]),
        n if n == need => Ok(given),
        n => {
            let k = plan.trials;
            let why = if need > k as usize {
                format!(
                    "one per trial of sim.trials = {k}, plus the state after the last trial, which law.reference = next compares with"
                )
            } else {
                format!("one per trial of sim.trials = {k}")
            };
            crate::usage!("--x0 given {n} times: give it once (the same state in every trial) or {need} times ({why})")
        }
    }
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
    // Whatever DIR lacks (manifest.json, its axes, trials.csv) is bad input, as is DIR itself.
    let bad_dir = |e: anyhow::Error| crate::setup::config::ConfigError::Usage(format!("{e:#}"));
    let r = replay::open(dir, arm, point).map_err(bad_dir)?;
    let rows = replay::recorded_trials(&r).map_err(bad_dir)?;
    let job = r.plan.job(arm);
    replay::check_states(&r, &job, &rows)?;
    if r.version != env!("CARGO_PKG_VERSION") {
        eprintln!(
            "warning: {} was written by ilcsweep {}, this is {}",
            dir.display(),
            r.version,
            env!("CARGO_PKG_VERSION")
        );
    }
    let states = (0..r.plan.states_per_arm() as u32)
        .map(|j| r.plan.initial_state(arm, j))
        .collect();
    Ok(Subject {
        plan: r.plan.clone(),
        job,
        states,
        replay: Some((r, rows)),
    })
}

/// The trace's manifest.json: the shared parts, the arm, every initial state, its plant, and
/// for a replay where it came from and how it agrees.
fn manifest(s: &Subject, agreement: Option<&Agreement>) -> Manifest {
    let plant = (run_files::PLANT_COLUMNS.iter())
        .zip(run_files::plant_values(&s.job.setup.plant))
        .map(|(k, v)| (k.trim_start_matches("plant_").to_string(), v))
        .collect();
    Manifest {
        argv: Some(std::env::args().collect()),
        backend: Some(EngineKind::Cpu),
        arm: Some(s.job.sample),
        x0: Some(
            s.states
                .iter()
                .map(|x| vec![x[0], x[1], x[2], x[3]])
                .collect(),
        ),
        plant: Some(plant),
        replay: s.replay.as_ref().map(|(r, _)| ReplayRecord {
            from: r.dir.display().to_string(),
            command: r.command.clone(),
            version: r.version.clone(),
            backend: r.backend_name().to_string(),
            arm: r.arm,
            point: r.point.as_ref().map(|p| p.0),
            params: r.point.as_ref().map(|p| p.1.clone()),
            agreement_with_trials_csv: agreement.copied(),
        }),
        ..Manifest::of_plan(&s.plan, "trace")
    }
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
