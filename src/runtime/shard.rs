//! Shards: a contiguous slice of a study's chunks, balanced by arm-steps (`--shard I/N`), from
//! the flag or from the scheduler's variables (Slurm array tasks, Kubernetes Indexed Jobs),
//! which the command line reads once and passes in.

use crate::setup::config::ConfigError;
use crate::study::manifest::Manifest;

/// Shard `index` of `count` (`index` from 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

pub fn parse_shard(flag: &str, s: &str) -> Result<Shard, ConfigError> {
    let bad = || {
        ConfigError::Usage(format!(
            "{flag} {s}: expected I/N with 1 ≤ I ≤ N (e.g. --shard 2/8)"
        ))
    };
    let (i, n) = s.split_once('/').ok_or_else(bad)?;
    let (i, n): (u64, u64) = (
        i.trim().parse().map_err(|_| bad())?,
        n.trim().parse().map_err(|_| bad())?,
    );
    if i == 0 || n == 0 || i > n {
        return Err(bad());
    }
    Ok(Shard { index: i, count: n })
}

/// The shard an invocation runs: `flag` (`--shard I/N`), else a Slurm array task
/// (`SLURM_ARRAY_TASK_ID` counted from `SLURM_ARRAY_TASK_MIN`, of `SLURM_ARRAY_TASK_COUNT`),
/// else a Kubernetes Indexed Job's `JOB_COMPLETION_INDEX` with `shards` (`--shards N`); `None`
/// for the whole study. `env` reads a variable.
pub fn resolve(
    flag: Option<&str>,
    shards: Option<u64>,
    env: &dyn Fn(&str) -> Option<String>,
) -> Result<Option<Shard>, ConfigError> {
    let num =
        |name: &str| -> Result<Option<u64>, ConfigError> {
            match env(name) {
                Some(v) => v.trim().parse().map(Some).map_err(|_| {
                    ConfigError::Usage(format!("{name}={v}: expected a whole number"))
                }),
                None => Ok(None),
            }
        };
    if let Some(s) = flag {
        return parse_shard("--shard", s).map(Some);
    }
    if let (Some(id), Some(count)) = (num("SLURM_ARRAY_TASK_ID")?, num("SLURM_ARRAY_TASK_COUNT")?) {
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let text = format!("{}/{count}", id.saturating_sub(min) + 1);
        return parse_shard("SLURM_ARRAY_TASK_ID", &text).map(Some);
    }
    match (shards, num("JOB_COMPLETION_INDEX")?) {
        (Some(n), Some(k)) => parse_shard("JOB_COMPLETION_INDEX", &format!("{}/{n}", k + 1)).map(Some),
        (Some(n), None) => Err(ConfigError::Usage(format!(
            "--shards {n}: the shard index comes from JOB_COMPLETION_INDEX, which is not set (use --shard I/{n})"
        ))),
        _ => Ok(None),
    }
}

/// The shard to run: this invocation's, or the one recorded in the study being resumed (they
/// must agree).
pub fn shard_for(
    here: Option<Shard>,
    recorded: Option<&Manifest>,
) -> Result<Option<Shard>, ConfigError> {
    let there = recorded.and_then(|m| {
        let s = m.shard.as_ref()?;
        Some(Shard {
            index: s.index?,
            count: s.count?,
        })
    });
    match (here, there, recorded) {
        (Some(h), Some(t), _) if h != t => Err(ConfigError::Usage(format!(
            "--resume: the directory holds shard {}/{}, not {}/{}",
            t.index, t.count, h.index, h.count
        ))),
        (Some(h), None, Some(_)) => Err(ConfigError::Usage(format!(
            "--resume: the directory holds the whole study, not shard {}/{}",
            h.index, h.count
        ))),
        (h, t, _) => Ok(h.or(t)),
    }
}
