//! A study's identity (what its results depend on), the checks resume and merge make against
//! the one recorded, and the manifest of a study to resume.

use std::path::Path;

use crate::engine::EngineKind;
use crate::output::store::STATE_FORMAT;
use crate::setup::config::{Config, ConfigError};
use crate::stats::state::StatsMode;
use crate::study::manifest::{Identity, IdentityStudy, Manifest, ResumeRecord, Status};

/// A study's identity: everything its results depend on.
pub fn identity(
    command: &str,
    config: &Config,
    study: IdentityStudy,
    chunk_units: u64,
    mode: StatsMode,
    backend: EngineKind,
) -> anyhow::Result<Identity> {
    let mut config = serde_json::to_value(config)?;
    // [engine] says how the engines run, not what they compute.
    if let Some(o) = config.as_object_mut() {
        o.remove("engine");
    }
    Ok(Identity {
        tool: "ilcsweep".into(),
        version: env!("CARGO_PKG_VERSION").into(),
        state_format: STATE_FORMAT,
        command: command.into(),
        config,
        study,
        chunk_units,
        stats_mode: mode.name().into(),
        backend,
    })
}

/// Refuses to resume when the recorded identity differs from this invocation's.
pub fn check_identity(dir: &Path, recorded: &Identity, here: &Identity) -> Result<(), ConfigError> {
    match recorded.first_difference(here) {
        None => Ok(()),
        Some((path, there, now)) => Err(ConfigError::Usage(format!(
            "--resume {}: the study there differs in `{path}` ({there} there, {now} here)",
            dir.display()
        ))),
    }
}

/// What manifest.json records of the command as first given (report.md quotes it): `argv`
/// without `--out`, `--force`, `--resume` and `--shard(s)` (a shard's place is recorded apart),
/// and the directory it ran in.
pub fn resume_record(argv: &[String], cwd: &Path) -> ResumeRecord {
    let mut keep = Vec::new();
    let mut skip_value = false;
    for a in argv {
        if skip_value {
            skip_value = false;
            continue;
        }
        match a.as_str() {
            "--out" | "--resume" | "--shard" | "--shards" => skip_value = true,
            "--force" => {}
            s if ["--out=", "--resume=", "--shard=", "--shards="]
                .iter()
                .any(|p| s.starts_with(p)) => {}
            _ => keep.push(a.clone()),
        }
    }
    ResumeRecord {
        argv: keep,
        cwd: cwd.display().to_string(),
    }
}

/// The manifest of the study to resume in `dir`, refusing one that is not a study of `command`
/// or is already complete.
pub fn resumable(dir: &Path, command: &str) -> Result<Manifest, ConfigError> {
    let what = format!("--resume {}", dir.display());
    if !dir.join("manifest.json").exists() {
        return Err(ConfigError::Usage(format!(
            "{what}: no manifest.json there (not the --out of a run or sweep)"
        )));
    }
    let m = Manifest::read(dir, &what)?;
    if m.command != command {
        return Err(ConfigError::Usage(format!(
            "{what}: the study there is a `{}`, not a `{command}`",
            m.command
        )));
    }
    if m.status == Some(Status::Complete) {
        return Err(ConfigError::Usage(format!(
            "{what}: the study there is complete; nothing to resume"
        )));
    }
    m.identity(&what)?;
    Ok(m)
}
