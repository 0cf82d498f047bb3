//! The options of `sweep` and `tune`, and those several commands share: the configuration
//! (`--preset`, `--set`, `--trials`, `--seed`, a TOML file), the engine (`--backend`,
//! `--chunk-arms`, `--verify`, `-q`) and what a ranking minimises (`--objective` and its
//! companions: `sweep`, `tune`).

use crate::cli::study_args::StudyArgs;
use crate::engine::backend::{self, Backend};
use crate::engine::options::{EngineFlags, EngineOptions};
use crate::engine::Engine;
use crate::setup::plan::Plan;
use crate::setup::table;
use crate::study::spec::{defaults, EngineChoice, ObjectiveSpec};
use clap::Args;
use nalgebra::Vector4;
use std::path::PathBuf;

/// What a ranking minimises (`sweep`, `tune`).
#[derive(Args, Debug, Clone)]
pub struct ObjectiveArgs {
    /// What best.json minimises: STAT-METRIC (e.g. p95-t-track, p50-tail), diverged, or itc-STAT
    /// (default: sweep.objective). Over every arm: a diverged arm counts as +inf, and so does
    /// the t* of an arm that never tracked.
    #[arg(long, value_name = "OBJECTIVE")]
    pub objective: Option<String>,
    /// The trial the objective is read at, numbered from 1 (default: the last; with
    /// --objective-over worst or mean, the first trial of the range, default 1).
    #[arg(long, value_name = "J")]
    pub objective_trial: Option<u32>,
    /// How the objective combines trials: single (at trial J), worst (the largest over the
    /// trials from J on) or mean (their mean). sweep also takes worst:AXIS or mean:AXIS (robust
    /// selection): each combination of the other grid axes ranked by the worst or the mean of
    /// its points' objectives (at trial J) over AXIS's values (robust.csv; docs/sweep.md).
    #[arg(long, value_name = "single|worst|mean|worst:AXIS|mean:AXIS", default_value = defaults::OBJECTIVE_OVER)]
    pub objective_over: String,
    /// A constraint instead of +inf: points with a larger share of arms diverged by the last
    /// trial are infeasible (ranked after every feasible point), and the objective is over the
    /// arms that did not diverge.
    #[arg(long, value_name = "FRACTION")]
    pub max_diverged: Option<f64>,
}

impl ObjectiveArgs {
    /// The objective as the study's spec records it (checked when the study starts).
    pub fn spec(&self) -> ObjectiveSpec {
        ObjectiveSpec {
            objective: self.objective.clone(),
            trial: self.objective_trial,
            over: self.objective_over.clone(),
            max_diverged: self.max_diverged,
        }
    }
}

/// Where the configuration comes from.
#[derive(Args, Debug, Clone)]
pub struct ConfigArgs {
    /// A TOML configuration file (keys in docs/config.md); unset keys take the preset's values.
    pub config: Option<PathBuf>,
    /// The base configuration.
    #[arg(long, default_value = "paper")]
    pub preset: String,
    /// Sets one key, e.g. --set law.rectify=fixed or --set gamma=400 (any key path, an element
    /// law.gamma_p.2, or a --grid alias; repeatable; applied in order, after the file).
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

    /// The configuration a `--resume DIR` with flags starts from: the resolved one the study
    /// there recorded (so the original file is not needed, and only the flags given can
    /// differ), unless a file or another preset is given.
    pub fn resumed(
        &self,
        resume: Option<&std::path::Path>,
        command: &str,
    ) -> anyhow::Result<Option<toml::Table>> {
        let Some(dir) = resume else {
            return Ok(None);
        };
        if self.config.is_some() || self.preset != "paper" {
            return Ok(None);
        }
        let config = match crate::runtime::recorded_spec(dir, command)? {
            crate::study::spec::StudySpec::Run(s) => s.config,
            crate::study::spec::StudySpec::Sweep(s) => s.config,
            crate::study::spec::StudySpec::Tune(s) => s.config,
        };
        Ok(Some(toml::Table::try_from(config)?))
    }

    /// The configuration: the file or preset (or `base`, a resumed study's) with the `--set`s,
    /// `--trials`, `--seed` and then `extra` applied.
    pub fn load(
        &self,
        base: Option<toml::Table>,
        extra: &[String],
    ) -> anyhow::Result<crate::setup::config::Config> {
        let mut sets = self.overrides();
        sets.extend_from_slice(extra);
        let (cfg, _) = match base {
            Some(b) => table::load_over(b, toml::Table::new(), &sets)?,
            None => table::load(self.config.as_deref(), &self.preset, &sets)?,
        };
        Ok(cfg)
    }

    pub fn plan(&self, extra: &[String]) -> anyhow::Result<Plan> {
        self.plan_over(None, extra)
    }

    /// [`plan`](Self::plan) over `base` (a study's point: `run --point`) instead of the file
    /// or preset, which must then be left out.
    pub fn plan_over(&self, base: Option<toml::Table>, extra: &[String]) -> anyhow::Result<Plan> {
        let mut sets = self.overrides();
        sets.extend_from_slice(extra);
        let (cfg, _) = match base {
            None => table::load(self.config.as_deref(), &self.preset, &sets)?,
            Some(b) => {
                if let Some(f) = &self.config {
                    crate::usage!(
                        "--point with the config file {}: the point's study gives the configuration (change keys with --set)",
                        f.display()
                    );
                }
                if self.preset != "paper" {
                    crate::usage!(
                        "--point with --preset {}: the point's study gives the configuration (change keys with --set)",
                        self.preset
                    );
                }
                table::load_over(b, toml::Table::new(), &sets)?
            }
        };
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
    /// GPU adapter to use: its number in `ilcsweep devices` (default: ILCSWEEP_ADAPTER, else the
    /// best adapter; under Slurm, CUDA_VISIBLE_DEVICES or SLURM_LOCALID among identical GPUs;
    /// docs/gpu.md lists every variable).
    #[arg(long, value_name = "N")]
    pub adapter: Option<usize>,
    /// Device memory the GPU engine's buffers may take, MiB (default: ILCSWEEP_GPU_MEMORY, else
    /// 24 GiB on a discrete GPU, 2 GiB otherwise; halved automatically when allocation fails).
    #[arg(long, value_name = "MIB")]
    pub gpu_memory: Option<u64>,
    /// Arms of a GPU run re-run on the f64 CPU engine to check it (0 to skip).
    #[arg(long, value_name = "N", default_value_t = defaults::VERIFY)]
    pub verify: u64,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

impl EngineArgs {
    /// The engine choice a study's spec records.
    pub fn choice(&self) -> EngineChoice {
        EngineChoice {
            flags: self.flags(),
            verify: self.verify,
        }
    }

    /// The engine flags as given.
    pub fn flags(&self) -> EngineFlags {
        EngineFlags {
            backend: self.backend,
            chunk_arms: self.chunk_arms,
            adapter: self.adapter,
            gpu_memory_mib: self.gpu_memory,
        }
    }

    /// The engine settings: these flags, else the `[engine]` keys of `config`, else the
    /// process's environment variables (docs/gpu.md, "Settings and environment variables").
    pub fn options(
        &self,
        config: Option<&crate::setup::config::Config>,
    ) -> anyhow::Result<EngineOptions> {
        engine_options(&self.flags(), config)
    }
}

/// [`EngineOptions::resolve`] of `flags` and the `[engine]` keys of `config` over the process's
/// environment: the one place a command reads the engine's environment variables.
pub fn engine_options(
    flags: &EngineFlags,
    config: Option<&crate::setup::config::Config>,
) -> anyhow::Result<EngineOptions> {
    let env = |k: &str| std::env::var(k).ok();
    Ok(EngineOptions::resolve(
        flags,
        config.map(|c| &c.engine),
        &env,
    )?)
}

/// Picks the engine; returns it with a note to print (and record) when `auto` fell back.
pub fn select_engine(args: &EngineArgs) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    select_engine_for(args, None)
}

/// [`select_engine`], with the `[engine]` keys of `config` where no flag overrides them.
pub fn select_engine_for(
    args: &EngineArgs,
    config: Option<&crate::setup::config::Config>,
) -> anyhow::Result<(Box<dyn Engine>, Option<String>)> {
    backend::select(&args.options(config)?)
}

/// Parses `q1,q2,qd1,qd2`.
pub fn parse_state(flag: &str, s: &str) -> anyhow::Result<Vector4<f64>> {
    let v: Vec<f64> = s
        .split(',')
        .map(|p| p.trim().parse::<f64>())
        .collect::<Result<_, _>>()
        .map_err(|_| {
            crate::setup::config::ConfigError::Usage(format!(
                "{flag} {s}: expected four numbers q1,q2,qd1,qd2"
            ))
        })?;
    if v.len() != 4 || !v.iter().all(|x| x.is_finite()) {
        crate::usage!("{flag} {s}: expected four finite numbers q1,q2,qd1,qd2");
    }
    Ok(Vector4::new(v[0], v[1], v[2], v[3]))
}

/// Options of `sweep`.
#[derive(Args, Debug)]
pub struct SweepArgs {
    #[command(flatten)]
    pub cfg: ConfigArgs,
    /// A grid axis KEY=VALUES: VALUES is v1,v2,... or start:stop:count; KEY an alias (gamma,
    /// gamma_p, gamma_d, gamma1, gamma_p2, a, h, ...) or any numeric key path (repeatable).
    #[arg(long = "grid", value_name = "KEY=VALUES")]
    pub grid: Vec<String>,
    /// Monte Carlo arms per grid point (sets sweep.arms_per_point).
    #[arg(long, value_name = "N")]
    pub arms_per_point: Option<u64>,
    #[command(flatten)]
    pub obj: ObjectiveArgs,
    /// The summary drawn in heatmap.svg, as an objective (default: the objective).
    #[arg(long, value_name = "OBJECTIVE")]
    pub heatmap: Option<String>,
    /// The heatmap's two axes X,Y by name (default: the first two axes).
    #[arg(long, value_name = "X,Y")]
    pub heatmap_axes: Option<String>,
    /// Adds each arm's sampled plant (plant_m1 … plant_g) to every row of trials.csv.
    #[arg(long)]
    pub rows_plant: bool,
    #[command(flatten)]
    pub study: StudyArgs,
    #[command(flatten)]
    pub engine: EngineArgs,
    /// Output directory.
    #[arg(long, default_value = "out/sweep")]
    pub out: PathBuf,
    /// Checks the grid and prints its size, the work and the arms the objective's interval
    /// needs, then stops: nothing runs and nothing is written.
    #[arg(long)]
    pub dry_run: bool,
}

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
    #[arg(long, default_value_t = defaults::CANDIDATES)]
    pub candidates: usize,
    /// Seed of the design (default: sim.seed).
    #[arg(long, value_name = "S")]
    pub design_seed: Option<u64>,
    /// Arms every candidate runs in the first round; each later round adds twice the last's.
    #[arg(long, default_value_t = defaults::FIRST_ARMS, value_name = "N")]
    pub first_arms: u64,
    /// The most arm-steps (arms × trials × steps, planned) the rounds may use in all.
    #[arg(long, value_name = "ARM-STEPS")]
    pub budget: Option<u64>,
    /// The most rounds.
    #[arg(long, default_value_t = defaults::MAX_ROUNDS, value_name = "R")]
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
