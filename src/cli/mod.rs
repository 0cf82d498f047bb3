//! The command line: raw arguments become a validated [`Plan`](crate::setup::plan::Plan) before
//! any work starts, and every error is one line naming the flag or key and the bad value.
//!
//! This is the top layer: the argument structs live here, and each command is a short
//! orchestration in a file of its own (arguments → plan → study → statistics → outputs).

mod devices;
mod reproduce;
mod run;
mod sweep;
mod trace;
mod validate;

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::bail;
use clap::{Args, Parser, Subcommand};
use nalgebra::Vector4;

use crate::engine::Engine;

use crate::cli::devices::{cmd_check, cmd_devices};
use crate::cli::run::cmd_run;
use crate::cli::sweep::{cmd_sweep, SweepArgs};
use crate::cli::trace::cmd_trace;
use crate::cli::validate::cmd_validate;
use crate::engine::{self, Backend};
use crate::setup::config;
use crate::setup::plan::Plan;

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

/// Where the configuration comes from.
#[derive(Args, Debug, Clone)]
pub struct ConfigArgs {
    /// A TOML configuration file (keys in docs/config.md); unset keys take the preset's values.
    pub config: Option<PathBuf>,
    /// The base configuration.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sets one key, e.g. --set law.rectify=fixed (repeatable; applied in order, after the file).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Number of trials K (sets sim.trials).
    #[arg(long)]
    pub trials: Option<u32>,
    /// Seed of every random draw (sets sim.seed).
    #[arg(long)]
    pub seed: Option<u64>,
}

impl ConfigArgs {
    /// The validated plan, with `extra` overrides (e.g. sim.arms) applied last.
    /// The `--set` overrides followed by those of `--trials` and `--seed`.
    pub fn overrides(&self) -> Vec<String> {
        let mut sets = self.sets.clone();
        if let Some(k) = self.trials {
            sets.push(format!("sim.trials={k}"));
        }
        if let Some(s) = self.seed {
            sets.push(format!("sim.seed={s}"));
        }
        sets
    }

    pub fn plan(&self, extra: &[String]) -> anyhow::Result<Plan> {
        let mut sets = self.overrides();
        sets.extend_from_slice(extra);
        let (cfg, _) = config::load(self.config.as_deref(), &self.preset, &sets)?;
        Ok(Plan::new(cfg)?)
    }
}

/// Options of the engine.
#[derive(Args, Debug, Clone)]
pub struct EngineArgs {
    /// Engine to run on.
    #[arg(long, value_enum, default_value = "auto")]
    pub backend: Backend,
    /// Arms per GPU chunk (default: as many as the adapter's limits allow).
    #[arg(long, value_name = "N")]
    pub chunk_arms: Option<u64>,
    /// Arms of a GPU run re-run on the f64 CPU engine to check it (0 to skip).
    #[arg(long, value_name = "N", default_value_t = 8)]
    pub verify: u64,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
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
        #[command(flatten)]
        engine: EngineArgs,
        /// Output directory.
        #[arg(long, default_value = "out/run")]
        out: PathBuf,
    },
    /// One arm, every control step: trace.csv.
    Trace {
        #[command(flatten)]
        cfg: ConfigArgs,
        /// Initial state q1,q2,qd1,qd2 (rad, rad/s): once for every trial, or once per trial
        /// (+1 after the last with law.reference = next).
        #[arg(long, value_name = "Q1,Q2,QD1,QD2", required = true)]
        x0: Vec<String>,
        /// Output directory.
        #[arg(long)]
        out: PathBuf,
    },
    /// A grid sweep: every grid point a Monte Carlo run over the same sampled arms (docs/sweep.md).
    Sweep(SweepArgs),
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
    /// Lists the GPU adapters wgpu sees (choose one with WGPU_ADAPTER_NAME=substring).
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
            ExitCode::FAILURE
        }
    }
}

fn dispatch(cmd: Command) -> anyhow::Result<()> {
    match cmd {
        Command::Run {
            cfg,
            arms,
            engine,
            out,
        } => cmd_run(&cfg, arms, &engine, &out),
        Command::Trace { cfg, x0, out } => cmd_trace(&cfg, &x0, &out),
        Command::Validate { cfg } => cmd_validate(&cfg),
        Command::Reproduce {
            out,
            arms,
            seed,
            literal_only,
            engine,
        } => crate::cli::reproduce::cmd_reproduce(&out, arms, seed, literal_only, &engine),
        Command::Sweep(args) => cmd_sweep(&args),
        Command::Devices => cmd_devices(),
        Command::Check {
            cfg,
            arms,
            chunk_arms,
        } => cmd_check(&cfg, arms, chunk_arms),
    }
}

/// Picks the engine; returns it with a note to print (and record) when `auto` fell back.
pub fn select_engine(args: &EngineArgs) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    engine::select(args.backend, args.chunk_arms)
}

/// Parses `q1,q2,qd1,qd2`.
pub fn parse_state(flag: &str, s: &str) -> anyhow::Result<Vector4<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("{flag} {s}: expected four numbers q1,q2,qd1,qd2"))?;
    if v.len() != 4 || !v.iter().all(|x| x.is_finite()) {
        bail!("{flag} {s}: expected four finite numbers q1,q2,qd1,qd2");
    }
    Ok(Vector4::new(v[0], v[1], v[2], v[3]))
}
