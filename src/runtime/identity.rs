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

/// Refuses to resume when the recorded identity differs from this invocation's (compared as
/// values), naming the flag that sets the first key that differs, its value there and here.
pub fn check_identity(dir: &Path, recorded: &Identity, here: &Identity) -> Result<(), ConfigError> {
    match recorded.first_difference(here) {
        None => Ok(()),
        Some((path, there, now)) => Err(ConfigError::Usage(format!(
            "--resume {}: {} is {now} here and {there} in the study there (`{path}`); a resume continues the study as it was started: leave the flag out, or start a new study",
            dir.display(),
            flag_of(&path)
        ))),
    }
}

/// The flag that sets the identity key `path` (a configuration key: `--set KEY`).
pub fn flag_of(path: &str) -> String {
    let named = [
        ("config.sim.seed", "--seed"),
        ("config.sim.trials", "--trials"),
        ("config.sim.arms", "--arms"),
        ("config.output.rows", "--rows"),
        ("backend", "--backend"),
        ("chunk_units", "--chunk"),
        ("stats_mode", "metrics.exact_values (--set)"),
        ("study.verify", "--verify"),
        ("study.rows_plant", "--rows-plant"),
        ("study.axes", "--grid"),
        ("study.arms_per_point", "--arms-per-point"),
        ("study.candidates", "--space or --grid"),
        ("study.first_arms", "--first-arms"),
        ("study.budget", "--budget"),
        ("study.max_rounds", "--max-rounds"),
        ("study.objective", "--objective"),
        ("study.objective_over", "--objective-over"),
        ("study.objective_trial", "--objective-trial"),
        ("study.max_diverged", "--max-diverged"),
    ];
    let key = |k: &str| {
        path == k || path.starts_with(&format!("{k}.")) || path.starts_with(&format!("{k}["))
    };
    match named.iter().find(|(k, _)| key(k)) {
        Some((_, flag)) => flag.to_string(),
        None => match path.strip_prefix("config.") {
            Some(k) => format!("--set {}", k.split('[').next().unwrap_or(k)),
            None => format!("`{path}`"),
        },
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
    let m = Manifest::read(dir, &what, "not the --out of a study")?;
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
