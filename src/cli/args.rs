//! The options several commands share: the configuration (`--preset`, `--set`, `--trials`,
//! `--seed`, a TOML file) and the engine (`--backend`, `--chunk-arms`, `--verify`, `-q`).

use crate::engine::backend::{self, Backend};
use crate::engine::Engine;
use crate::setup::plan::Plan;
use crate::setup::table;
use clap::Args;
use nalgebra::Vector4;
use std::path::PathBuf;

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
        let (cfg, _) = table::load(self.config.as_deref(), &self.preset, &sets)?;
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
    /// best adapter; under Slurm, CUDA_VISIBLE_DEVICES or SLURM_LOCALID among identical GPUs).
    #[arg(long, value_name = "N")]
    pub adapter: Option<usize>,
    /// Device memory the GPU engine's buffers may take, MiB (default: ILCSWEEP_GPU_MEMORY, else
    /// 24 GiB on a discrete GPU, 2 GiB otherwise; halved automatically when allocation fails).
    #[arg(long, value_name = "MIB")]
    pub gpu_memory: Option<u64>,
    /// Arms of a GPU run re-run on the f64 CPU engine to check it (0 to skip).
    #[arg(long, value_name = "N", default_value_t = 8)]
    pub verify: u64,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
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
    let mib = args
        .gpu_memory
        .or(config.and_then(|c| c.engine.gpu_memory_mib));
    let gpu = crate::engine::gpu::GpuOptions {
        chunk_arms: args.chunk_arms,
        adapter: args.adapter,
        memory_budget: mib.map(|m| m.saturating_mul(1 << 20)),
        fallback: false,
    };
    backend::select(args.backend, &gpu)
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
