//! The options `run`, `sweep` and `tune` share as streamed studies: `--rows`, `--resume`,
//! `--force`, `--chunk`, `--shard`/`--shards`, and the [`Invocation`] they make.

use std::path::{Path, PathBuf};

use clap::Args;

use crate::runtime::shard::Shard;
use crate::runtime::Invocation;
use crate::setup::config::{ConfigError, Rows};
use crate::study::chunks::DEFAULT_CHUNK_UNITS;

/// Options of a streamed study.
#[derive(Args, Debug, Clone, Default)]
pub struct StudyArgs {
    /// Per-arm rows: csv (trials.csv), parquet (trials.parquet, zstd) or none (summaries only);
    /// sets output.rows.
    #[arg(long, value_enum, value_name = "csv|parquet|none")]
    pub rows: Option<Rows>,
    /// Finishes the unfinished study in DIR (its --out), with the configuration recorded there;
    /// outputs are byte-identical to an uninterrupted run.
    #[arg(long, value_name = "DIR")]
    pub resume: Option<PathBuf>,
    /// Replaces what an earlier run or sweep wrote in --out.
    #[arg(long)]
    pub force: bool,
    /// Work units (arms) per committed chunk (default 16384); results do not depend on it.
    #[arg(long, value_name = "N")]
    pub chunk: Option<u64>,
    /// Runs shard I of N (I from 1): a contiguous slice of the work, balanced by arm-steps;
    /// `ilcsweep merge` joins the shards. Default: from SLURM_ARRAY_TASK_ID (counted from
    /// SLURM_ARRAY_TASK_MIN) and SLURM_ARRAY_TASK_COUNT, or JOB_COMPLETION_INDEX with --shards.
    #[arg(long, value_name = "I/N")]
    pub shard: Option<String>,
    /// The shard count N for a Kubernetes Indexed Job (the index from JOB_COMPLETION_INDEX).
    #[arg(long, value_name = "N")]
    pub shards: Option<u64>,
}

impl StudyArgs {
    /// The shard this invocation runs: `--shard`, else a Slurm array task, else a Kubernetes
    /// Indexed Job's index with `--shards`; `None` for the whole study (the variables are read
    /// here, once).
    pub fn shard(&self) -> Result<Option<Shard>, ConfigError> {
        let env = |k: &str| std::env::var(k).ok();
        crate::runtime::shard::resolve(self.shard.as_deref(), self.shards, &env)
    }

    /// The invocation of a study into `out` (`--resume DIR` resumes DIR) with this process's
    /// argv, the stop flag of SIGINT and SIGTERM and `-q`.
    pub fn invocation(&self, out: &Path, quiet: bool) -> anyhow::Result<Invocation> {
        Ok(Invocation {
            out: self.resume.clone().unwrap_or_else(|| out.to_path_buf()),
            resume: self.resume.is_some(),
            force: self.force,
            shard: self.shard()?,
            quiet,
            watch: None,
            stop: crate::runtime::signals::on_signals()?,
            argv: std::env::args().collect(),
            cwd: std::env::current_dir().unwrap_or_default(),
            recorded_engine: None,
            dry_run: false,
            env: std::env::vars().collect(),
        })
    }
}

impl StudyArgs {
    /// The `--set` that `--rows` stands for.
    pub fn sets(&self) -> Vec<String> {
        self.rows
            .map(|r| format!("output.rows=\"{}\"", r.name()))
            .into_iter()
            .collect()
    }

    pub fn chunk_units(&self) -> Result<u64, ConfigError> {
        match self.chunk {
            Some(0) => Err(ConfigError::Usage("--chunk 0: must be at least 1".into())),
            Some(n) => Ok(n),
            None => Ok(DEFAULT_CHUNK_UNITS),
        }
    }
}
