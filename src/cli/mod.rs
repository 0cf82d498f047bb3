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
mod stream;
mod study;
mod sweep;
mod trace;
mod tune;
mod tune_rounds;
mod validate;

use std::path::PathBuf;
use std::process::ExitCode;

use clap::{Parser, Subcommand};

use crate::cli::args::{ConfigArgs, EngineArgs};
use crate::cli::devices::{cmd_check, cmd_devices};
use crate::cli::run::cmd_run;
use crate::cli::sweep::{cmd_sweep, SweepArgs};
use crate::cli::trace::{cmd_trace, TraceArgs};
use crate::cli::validate::cmd_validate;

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
        study: crate::cli::study::StudyArgs,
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
    let cli = match Cli::try_parse() {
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
    match dispatch(cli.command) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            exit_code(&e)
        }
    }
}

fn dispatch(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Run {
            cfg,
            arms,
            rows_plant,
            point,
            study,
            engine,
            out,
        } => {
            let given = arms.is_some() || rows_plant || point.is_some();
            match bare_resume(&cfg, given, &study, "run")? {
                Some(cmd) => dispatch(cmd),
                None => cmd_run(
                    &cfg,
                    arms,
                    &engine,
                    rows_plant,
                    point.as_deref(),
                    &study,
                    &out,
                ),
            }
        }
        Command::Trace(args) => cmd_trace(&args),
        Command::Validate { cfg } => cmd_validate(&cfg),
        Command::Reproduce {
            out,
            arms,
            seed,
            literal_only,
            engine,
        } => crate::cli::reproduce::cmd_reproduce(&out, arms, seed, literal_only, &engine),
        Command::Sweep(args) => {
            let given = !args.grid.is_empty()
                || args.arms_per_point.is_some()
                || args.obj.given()
                || args.heatmap.is_some()
                || args.heatmap_axes.is_some()
                || args.rows_plant;
            match bare_resume(&args.cfg, given, &args.study, "sweep")? {
                Some(cmd) => dispatch(cmd),
                None => cmd_sweep(&args),
            }
        }
        Command::Tune(args) => match (
            &args.study.resume,
            args.space.is_empty() && args.grid.is_empty(),
        ) {
            (Some(dir), true) => dispatch(bare_tune_resume(&args, dir)?),
            _ => crate::cli::tune::cmd_tune(&args),
        },
        Command::Plot(args) => crate::cli::plot::cmd_plot(&args),
        Command::Merge(args) => match crate::cli::merge::cmd_merge(&args)? {
            None => Ok(()),
            Some((m, out)) => dispatch(merged_command(&m, &out, args.quiet)?),
        },
        Command::Bench(args) => crate::cli::bench::cmd_bench(&args),
        Command::Devices => cmd_devices(),
        Command::Check {
            cfg,
            arms,
            chunk_arms,
        } => cmd_check(&cfg, arms, chunk_arms),
    }
}

/// `tune --resume DIR` without the space: the command recorded in DIR, re-parsed, resuming into
/// DIR, with this invocation's shard, `--dry-run` and `-q`.
fn bare_tune_resume(
    args: &crate::cli::tune::TuneArgs,
    dir: &std::path::Path,
) -> anyhow::Result<Command> {
    let m = crate::cli::study::resume_manifest(dir, "tune")?;
    let what = format!("--resume {}: the recorded command", dir.display());
    let mut cmd = recorded_command(&m, dir, &what)?;
    if let Command::Tune(t) = &mut cmd {
        t.study.shard.clone_from(&args.study.shard);
        t.study.shards = args.study.shards;
        t.dry_run |= args.dry_run;
        t.engine.quiet |= args.engine.quiet;
    }
    Ok(cmd)
}

/// For `--resume DIR` given without a configuration: the command recorded in DIR, re-parsed,
/// resuming into DIR. `given` says whether the command's own options were given.
fn bare_resume(
    cfg: &ConfigArgs,
    given: bool,
    study: &crate::cli::study::StudyArgs,
    command: &str,
) -> anyhow::Result<Option<Command>> {
    let Some(dir) = &study.resume else {
        return Ok(None);
    };
    let bare = cfg.config.is_none()
        && cfg.preset == "paper"
        && cfg.sets.is_empty()
        && cfg.trials.is_none()
        && cfg.seed.is_none()
        && !given
        && study.rows.is_none()
        && study.chunk.is_none();
    if !bare {
        return Ok(None);
    }
    let m = crate::cli::study::resume_manifest(dir, command)?;
    let what = format!("--resume {}: the recorded command", dir.display());
    Ok(Some(recorded_command(&m, dir, &what)?))
}

/// The command a manifest `m` records (its `resume` record), re-parsed to resume into `dir`,
/// its relative config file resolved from the directory it ran in; `what` names the command
/// in the error when it does not parse.
fn recorded_command(
    m: &serde_json::Value,
    dir: &std::path::Path,
    what: &str,
) -> anyhow::Result<Command> {
    let argv = crate::cli::study::resume_argv(m, dir);
    let cli = Cli::try_parse_from(&argv).map_err(|e| {
        crate::setup::config::ConfigError::Usage(format!(
            "{what} does not parse ({})",
            e.to_string().lines().next().unwrap_or("")
        ))
    })?;
    let cwd = m["resume"]["cwd"].as_str().map(PathBuf::from);
    Ok(with_config_dir(cli.command, cwd))
}

/// The command that finishes a merge: the shards' recorded one, resuming `out`, with their
/// engine recorded (no arm runs).
fn merged_command(
    m: &serde_json::Value,
    out: &std::path::Path,
    quiet: bool,
) -> anyhow::Result<Command> {
    let mut cmd = recorded_command(m, out, "merge: the shards' recorded command")?;
    let backend = crate::engine::EngineKind::of_json(&m["backend"]);
    let engine = Some((
        backend.unwrap_or(crate::engine::EngineKind::Cpu),
        m["engine"].as_str().unwrap_or("").to_string(),
    ));
    match &mut cmd {
        Command::Run {
            study, engine: e, ..
        } => {
            study.recorded_engine = engine;
            e.quiet |= quiet;
        }
        Command::Sweep(a) => {
            a.study.recorded_engine = engine;
            a.engine.quiet |= quiet;
        }
        _ => {}
    }
    Ok(cmd)
}

/// Resolves a recorded relative config file against the directory the command ran in.
fn with_config_dir(mut cmd: Command, cwd: Option<PathBuf>) -> Command {
    let fix = |c: &mut ConfigArgs| {
        if let (Some(f), Some(d)) = (&c.config, &cwd) {
            if f.is_relative() {
                c.config = Some(d.join(f));
            }
        }
    };
    match &mut cmd {
        Command::Run { cfg, .. } => fix(cfg),
        Command::Sweep(a) => fix(&mut a.cfg),
        Command::Tune(a) => fix(&mut a.cfg),
        _ => {}
    }
    cmd
}

/// 2 for what the user asked for (a flag, a key, a value, a grid: `ConfigError`, `SweepError`),
/// 1 for a failure while running.
fn exit_code(e: &anyhow::Error) -> ExitCode {
    let usage = e.chain().any(|c| {
        c.is::<crate::setup::config::ConfigError>() || c.is::<crate::study::grid::SweepError>()
    });
    if usage {
        ExitCode::from(2)
    } else {
        ExitCode::FAILURE
    }
}
