//! The command line: raw arguments become a validated [`Plan`](crate::setup::plan::Plan) before
//! any work starts, and every error is one line naming the flag or key and the bad value.
//!
//! This is the top layer: the argument structs live here, and each command is a short
//! orchestration in a file of its own (arguments → plan → study → statistics → outputs).

mod args;
mod bench;
mod devices;
mod merge;
mod plot;
mod point;
mod reproduce;
mod run;
mod study_args;
mod sweep;
mod trace;
mod tune;
mod validate;

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::Ordering;

use clap::parser::ValueSource;
use clap::{ArgMatches, CommandFactory, FromArgMatches, Parser, Subcommand};

use crate::cli::args::{ConfigArgs, EngineArgs};
use crate::cli::devices::{cmd_check, cmd_devices};
use crate::cli::sweep::{cmd_sweep, SweepArgs};
use crate::cli::trace::{cmd_trace, TraceArgs};
use crate::cli::validate::cmd_validate;
use crate::runtime::error::Kind;
use crate::study::spec::StudySpec;

#[derive(Parser, Debug)]
#[command(
    name = "ilcsweep",
    version,
    about = "Monte Carlo studies of U-model iterative learning control of a 2-DOF arm"
)]
pub struct Cli {
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Subcommand, Debug)]
pub enum Command {
    /// A Monte Carlo run: every arm with its own random initial states.
    Run {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Number of arms (sets sim.arms).
        #[arg(long)]
        arms: Option<u64>,
        /// Adds each arm's sampled plant (plant_m1 … plant_g) to every row of trials.csv.
        #[arg(long)]
        rows_plant: bool,
        /// Runs a finished sweep's point or tune's candidate, at full precision: DIR (the
        /// best), DIR#RANK (rank from 1, as best.json ranks) or DIR@POINT (number from 0, as
        /// points.csv or candidates.csv numbers them); --set applies on top.
        #[arg(long, value_name = "DIR[#RANK|@POINT]")]
        point: Option<String>,
        #[command(flatten)]
        study: crate::cli::study_args::StudyArgs,
        #[command(flatten)]
        engine: EngineArgs,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// One arm, every control step, on the f64 CPU reference: trace.csv, trace.svg, trials.csv.
    /// From given initial states (--x0), or replaying one arm of a finished run or sweep
    /// (--from DIR --arm I [--point P]).
    Trace(TraceArgs),
    /// A grid sweep: every grid point a Monte Carlo run over the same sampled arms (docs/sweep.md).
    Sweep(SweepArgs),
    /// Tunes gains by racing: successive halving with common random numbers over a space
    /// (--space gamma=20:400:log) or a grid, with intervals on the result (docs/tune.md).
    Tune(crate::cli::tune::TuneArgs),
    /// Checks a configuration and prints it resolved, with the stability check and ρ of eq. 16.
    Validate {
        #[command(flatten)]
        cfg: ConfigArgs,
    },
    /// Reproduces the paper's experiments under every reading of its law: results/paper/.
    Reproduce {
        /// Output directory.
        #[arg(long, default_value = "results/paper")]
        out: PathBuf,
        /// Arms per case.
        #[arg(long, default_value_t = 1024)]
        arms: u64,
        /// Seed of every random draw (the same initial states in every case).
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Only the paper's literal reading (law current, reference next, kept), not all twelve.
        #[arg(long)]
        literal_only: bool,
        #[command(flatten)]
        engine: EngineArgs,
    },
    /// Redraws and overlays finished runs and sweeps from their files (no rerun): bands over
    /// trials, a sweep's heatmap and profiles, any metric, slices (--at h=0.05), log axes.
    Plot(crate::cli::plot::PlotArgs),
    /// Times the standard workload (paper preset, 16,384 arms, T = 10 s, 3 trials) on every
    /// engine side by side: arm-steps/s, s per trial, peak host memory, GPU buffer bytes.
    Bench(crate::cli::bench::BenchArgs),
    /// Joins the shards of one study (`run`/`sweep --shard I/N`) into the unsharded run's
    /// outputs, byte for byte (docs/cluster.md).
    Merge(crate::cli::merge::MergeArgs),
    /// Lists the GPU adapters wgpu sees, numbered, and probes the chosen one's arithmetic
    /// (choose one with --adapter N or ILCSWEEP_ADAPTER=N on any command).
    Devices,
    /// Runs arms on the GPU and on the f64 CPU reference and prints the largest deviations;
    /// exits non-zero beyond tolerance.
    Check {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Number of arms (sets sim.arms).
        #[arg(long, default_value_t = 32)]
        arms: u64,
        /// Arms per GPU chunk (default: as many as the adapter's limits allow).
        #[arg(long, value_name = "N")]
        chunk_arms: Option<u64>,
    },
}

/// Entry point of the binary.
pub fn main() -> ExitCode {
    // First of all: from here on a SIGINT or SIGTERM stops the study (exit code 130) instead of
    // killing the process, however early it comes.
    let stop = match crate::runtime::signals::on_signals() {
        Ok(s) => s,
        Err(e) => {
            eprintln!("error: cannot install the handlers of SIGINT and SIGTERM: {e:#}");
            return ExitCode::from(1);
        }
    };
    let parsed = Cli::command()
        .try_get_matches()
        .and_then(|m| Cli::from_arg_matches(&m).map(|c| (c, m)));
    let (cli, matches) = match parsed {
        Ok(c) => c,
        Err(e) => {
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    let bare_resume = matches.subcommand().is_some_and(|(name, m)| {
        Cli::command()
            .find_subcommand(name)
            .is_some_and(|c| bare(c, m))
    });
    if !cli.command.watches_stop() {
        exit_on_stop(stop.clone());
    }
    if stop.load(Ordering::Relaxed) {
        eprintln!("interrupted before any work; nothing was written");
        return ExitCode::from(Kind::Interrupted.exit_code());
    }
    match dispatch(cli.command, bare_resume) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            let kind = crate::runtime::error::kind(&e);
            if kind == Kind::Interrupted {
                eprintln!("{e:#}");
            } else {
                eprintln!("error: {e:#}");
            }
            ExitCode::from(kind.exit_code())
        }
    }
}

impl Command {
    /// Whether the command is a study that watches the stop flag (and stops with exit code 130
    /// and its work committed); the others end at once on a signal ([`exit_on_stop`]).
    fn watches_stop(&self) -> bool {
        matches!(
            self,
            Command::Run { .. } | Command::Sweep(_) | Command::Tune(_) | Command::Merge(_)
        )
    }
}

/// Ends the process with exit code 130 as soon as `stop` is set (a command that does not watch
/// the flag: SIGINT and SIGTERM end it as they did before the handlers, with the code of an
/// interruption).
fn exit_on_stop(stop: crate::runtime::signals::StopFlag) {
    std::thread::spawn(move || loop {
        if stop.load(Ordering::Relaxed) {
            eprintln!("interrupted");
            std::process::exit(Kind::Interrupted.exit_code().into());
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    });
}

/// The options that say how an invocation runs, not what the study is: with `--resume DIR`
/// and nothing else from the command line, the study recorded in DIR is resumed as it was
/// started.
const INVOCATION_ARGS: [&str; 7] = [
    "resume", "out", "force", "quiet", "shard", "shards", "dry_run",
];

/// Whether a subcommand's arguments are a bare `--resume DIR`: `--resume` given, and every
/// other argument given on the command line one of [`INVOCATION_ARGS`]. Any other flag,
/// including one added later, makes the invocation's own spec, which must then match the
/// recorded identity.
fn bare(cmd: &clap::Command, m: &ArgMatches) -> bool {
    let given = |id: &str| m.value_source(id) == Some(ValueSource::CommandLine);
    given("resume")
        && cmd.get_arguments().all(|a| {
            let id = a.get_id().as_str();
            INVOCATION_ARGS.contains(&id) || !given(id)
        })
}

/// Runs a command; `bare` says whether it is a bare `--resume DIR` ([`bare`]).
fn dispatch(cmd: Command, bare: bool) -> anyhow::Result<()> {
    let recorded = |dir: &Option<PathBuf>, command: &str| -> anyhow::Result<Option<StudySpec>> {
        match (bare, dir) {
            (true, Some(d)) => Ok(Some(crate::runtime::recorded_spec(d, command)?)),
            _ => Ok(None),
        }
    };
    match cmd {
        Command::Run {
            cfg,
            arms,
            rows_plant,
            point,
            study,
            engine,
            out,
        } => match recorded(&study.resume, "run")? {
            Some(StudySpec::Run(s)) => {
                crate::cli::run::run_recorded(&s, &study.invocation(&out, engine.quiet)?)
            }
            _ => crate::cli::run::cmd_run(&crate::cli::run::RunArgs {
                cfg: &cfg,
                arms,
                engine: &engine,
                rows_plant,
                point: point.as_deref(),
                study: &study,
                out: &out,
            }),
        },
        Command::Trace(args) => cmd_trace(&args),
        Command::Validate { cfg } => cmd_validate(&cfg),
        Command::Reproduce {
            out,
            arms,
            seed,
            literal_only,
            engine,
        } => crate::cli::reproduce::cmd_reproduce(&out, arms, seed, literal_only, &engine),
        Command::Sweep(args) => match recorded(&args.study.resume, "sweep")? {
            Some(StudySpec::Sweep(s)) => {
                let mut inv = args.study.invocation(&args.out, args.engine.quiet)?;
                inv.dry_run = args.dry_run;
                crate::cli::sweep::run_recorded(&s, &inv)
            }
            _ => cmd_sweep(&args),
        },
        Command::Tune(args) => match recorded(&args.study.resume, "tune")? {
            Some(StudySpec::Tune(s)) => {
                crate::cli::tune::run_recorded(&s, &crate::cli::tune::invocation(&args)?)
            }
            _ => crate::cli::tune::cmd_tune(&args),
        },
        Command::Plot(args) => crate::cli::plot::cmd_plot(&args),
        Command::Merge(args) => crate::cli::merge::cmd_merge(&args),
        Command::Bench(args) => crate::cli::bench::cmd_bench(&args),
        Command::Devices => cmd_devices(),
        Command::Check {
            cfg,
            arms,
            chunk_arms,
        } => cmd_check(&cfg, arms, chunk_arms),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Whether `argv` is a bare resume under the command line `cmd`.
    fn is_bare(cmd: clap::Command, argv: &[&str]) -> bool {
        let m = cmd.clone().try_get_matches_from(argv).unwrap();
        let (name, sub) = m.subcommand().unwrap();
        bare(cmd.find_subcommand(name).unwrap(), sub)
    }

    #[test]
    fn a_bare_resume_keeps_only_invocation_flags() {
        let argv = ["ilcsweep", "sweep", "--resume", "d", "-q", "--shard", "1/2"];
        assert!(is_bare(Cli::command(), &argv));
        let argv = ["ilcsweep", "run", "--resume", "d", "-q"];
        assert!(is_bare(Cli::command(), &argv));
        let argv = ["ilcsweep", "sweep", "--resume", "d", "--verify", "3"];
        assert!(
            !is_bare(Cli::command(), &argv),
            "--verify is part of the study"
        );
        let argv = ["ilcsweep", "tune", "--resume", "d", "--set", "gamma=1"];
        assert!(
            !is_bare(Cli::command(), &argv),
            "--set is part of the study"
        );
        assert!(
            !is_bare(Cli::command(), &["ilcsweep", "run", "--out", "d"]),
            "no --resume"
        );
    }

    #[test]
    fn a_flag_added_later_is_not_dropped_by_a_bare_resume() {
        // A flag that did not exist when `bare` was written: given with --resume, it makes the
        // invocation's own spec (checked against the recorded identity), never a silent drop.
        let cmd = Cli::command().mut_subcommand("sweep", |s| {
            s.arg(clap::Arg::new("brand_new").long("brand-new"))
        });
        assert!(!is_bare(
            cmd,
            &["ilcsweep", "sweep", "--resume", "d", "--brand-new", "x"]
        ));
    }
}
