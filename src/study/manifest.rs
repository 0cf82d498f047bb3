//! `manifest.json`, typed: the contract between a study and everything that reads it later
//! (resume, merge, replay, `run --point`, tune's rounds, `plot`). It is written and read only
//! through [`Manifest`]; a key that is misspelt here does not compile, and a manifest of another
//! [`MANIFEST_VERSION`] is refused with one line.
//!
//! One struct serves every command: the keys a command does not write are `None` and left out
//! of the file, so each kind keeps exactly its keys (docs/streaming.md lists them). A few keys are
//! always written and may be `null` (`adapter`, `backend_note`, a sweep's `objective_trial` and
//! `max_diverged`, tune's `budget`): they are [`Nullable`].

use std::collections::BTreeMap;
use std::path::Path;

use serde::{Deserialize, Serialize};
use serde_json::Value;

use crate::engine::EngineKind;
use crate::physics::law::{Pulse, Rectify};
use crate::setup::config::{Config, ConfigError, Rows};
use crate::setup::plan::Plan;
use crate::setup::stability::{Rho, Stability};
use crate::study::spec::{FromPoint, StudySpec};
pub use crate::study::values::first_difference;
use crate::study::values::hash_value;

/// The version of the manifest's layout. Version 1 is the first typed one; a manifest without
/// the key was written before it (ilcsweep 0.1 before the typed manifest).
pub const MANIFEST_VERSION: u32 = 1;

/// A key that is written even when it has no value (`null`): `Some(None)` is written as
/// `null`, `None` leaves the key out.
pub type Nullable<T> = Option<Option<T>>;

/// Where a study stands.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Status {
    Running,
    Interrupted,
    Complete,
    /// A merge gathered every chunk; the outputs are being written.
    Merging,
    /// The study stopped on an error (`error` says which); `--resume` finishes it.
    Failed,
}

impl Status {
    pub fn name(self) -> &'static str {
        match self {
            Status::Running => "running",
            Status::Interrupted => "interrupted",
            Status::Complete => "complete",
            Status::Merging => "merging",
            Status::Failed => "failed",
        }
    }
}

/// The command that wrote a study, as given (without `--out`, `--force`, `--resume` and
/// `--shard(s)`), and the directory it ran in: what report.md quotes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ResumeRecord {
    pub argv: Vec<String>,
    pub cwd: String,
}

/// A grid axis as a sweep's manifest records it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct AxisRecord {
    pub name: String,
    /// The configuration keys it sets.
    pub keys: Vec<String>,
    pub values: Vec<f64>,
    /// A categorical axis's words (its values are their indices).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub labels: Option<Vec<String>>,
}

/// A tune candidate's axis in the tune's identity.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CandidateAxis {
    pub name: String,
    pub values: Vec<f64>,
}

/// What a study's results depend on besides the configuration (identity `study`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct IdentityStudy {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<Vec<AxisRecord>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arms_per_point: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows_plant: Option<bool>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verify: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidates: Option<Vec<CandidateAxis>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub first_arms: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub budget: Nullable<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub max_rounds: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective_over: Option<String>,
    /// From 0 (as the race counts trials).
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub objective_trial: Nullable<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub max_diverged: Nullable<f64>,
}

/// A study's identity: everything its results depend on. Resume and merge compare it key by
/// key ([`first_difference`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Identity {
    pub tool: String,
    pub version: String,
    pub state_format: u32,
    pub command: String,
    /// The resolved configuration without `[engine]` (how engines run, not what they compute).
    pub config: Value,
    pub study: IdentityStudy,
    pub chunk_units: u64,
    pub stats_mode: String,
    /// Where the arms run: `cpu` or `gpu`.
    pub backend: EngineKind,
}

impl Identity {
    /// The first key where `self` (recorded) and `here` differ as values (a number written
    /// `1` equals `1.0`): (path, there, here).
    pub fn first_difference(&self, here: &Identity) -> Option<(String, String, String)> {
        let v = |i: &Identity| serde_json::to_value(i).unwrap_or(Value::Null);
        first_difference(&v(self), &v(here), "")
    }

    /// The study's hash, sealed into every chunk it commits (xxh3-64 of the identity as
    /// values: key order and the spelling of numbers do not count, so a manifest rewritten
    /// by a JSON tool keeps it).
    pub fn hash(&self) -> u64 {
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        hash_value(&serde_json::to_value(self).unwrap_or(Value::Null), &mut h);
        h.digest()
    }
}

/// The chunks of a streamed study.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChunksRecord {
    pub total: u64,
    pub committed: u64,
    pub chunk_units: u64,
    pub units: u64,
}

/// A shard's place in its study (`index`/`count` from `--shard I/N`, its chunk range), or the
/// directories a partial merge joined.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ShardRecord {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub index: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub count: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chunks: Option<[u64; 2]>,
    /// The shards (of `count`) a partial merge holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shards: Option<Vec<u64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub merged: Option<Vec<String>>,
}

/// How long a study took and what it did (engine time over every chunk, resumed ones included;
/// wall time of the last invocation).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Timings {
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_steps: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_steps_per_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chunks: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chunks_resumed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub peak_rss_bytes: Nullable<u64>,
}

/// A figure and its caption.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PlotRecord {
    pub file: String,
    pub caption: String,
}

/// The rectifying pulse's area per trial, as the law applies it.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PulseRecord {
    pub pulse: Pulse,
    pub rectify: Rectify,
    pub note: String,
    pub trials: Vec<PulseTrial>,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PulseTrial {
    pub trial: u32,
    pub window_s: f64,
    pub area: f64,
}

impl PulseRecord {
    /// The pulse of `plan`'s law, trial by trial.
    pub fn of(plan: &Plan) -> PulseRecord {
        let l = &plan.config.law;
        PulseRecord {
            pulse: l.pulse,
            rectify: l.rectify,
            note: "area = sum over control steps n of pulse(n dt) dt, as the law applies it (eq. 14: 1); trials numbered from 1".into(),
            trials: (plan.pulse_areas().into_iter())
                .map(|(trial, window_s, area)| PulseTrial { trial, window_s, area })
                .collect(),
        }
    }
}

/// The paper's own numbers that `reproduce` reports: ρ of eq. 16 and eq. 32's mass matrix at
/// q = 0 as printed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PaperFacts {
    pub rho_eq16: f64,
    pub rho_u_model: f64,
    pub printed_m0: [[f64; 2]; 2],
    pub printed_det: f64,
    pub rectify: String,
}

/// How a replay's outcomes compare with the recorded ones.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Agreement {
    /// Metric values compared (trials where both ran to the end, times 9).
    pub values: usize,
    /// The largest absolute difference, in the units of trials.csv.
    pub max_abs_deviation: f64,
    /// Trials where one diverged and the other did not.
    pub diverged_mismatch: usize,
}

/// Where a trace's arm came from (`trace --from`) and how the replay agrees with its rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ReplayRecord {
    pub from: String,
    pub command: String,
    pub version: String,
    pub backend: String,
    pub arm: u64,
    pub point: Option<u64>,
    pub params: Option<String>,
    pub agreement_with_trials_csv: Option<Agreement>,
}

/// `arms`: a run's or sweep's count, or a tune round's range `[first, end)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(untagged)]
pub enum ArmsField {
    Count(u64),
    Range([u64; 2]),
}

/// manifest.json of any command (see the module's note on which keys each writes).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Manifest {
    #[serde(default)]
    pub manifest_version: u32,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tool: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub version: Option<String>,
    #[serde(default)]
    pub command: String,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub status: Option<Status>,
    /// Why a `failed` study stopped (the error, one line).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
    /// This invocation's argv, as given.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub argv: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub identity: Option<Identity>,
    /// The command as first given (report.md quotes it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub resume: Option<ResumeRecord>,
    /// The study's validated spec: what a bare `--resume` and `merge` run again.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub spec: Option<StudySpec>,

    // The plan (manifest_base): run, sweep (its first point's), trace.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arms: Option<ArmsField>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub trials: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub steps_per_trial: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub tail_start_sample: Option<u32>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub config: Option<Config>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stability: Option<Stability>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rho_eq16: Option<Rho>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub warnings: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rectifying_pulse: Option<PulseRecord>,

    // A streamed study.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rows: Option<Rows>,
    /// The statistics mode: `exact` or `sketched`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub statistics: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub chunks: Option<ChunksRecord>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub shard: Option<ShardRecord>,
    /// The chunk ranges `[first, end)` a shard or a partial merge holds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub coverage: Option<Vec<[u64; 2]>>,

    // The engine.
    /// Where the arms ran: `cpu`, `gpu` or `gpu+cpu`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub backend: Option<EngineKind>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub engine: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub backend_note: Nullable<String>,
    /// The adapter the GPU engine ran on, as the engine describes it.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub adapter: Nullable<Value>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arms_on_cpu: Option<Vec<(u64, u64)>>,
    /// The verify sample's report (`study::verify`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verify: Option<Value>,

    // A finished study.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub from_point: Option<FromPoint>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub timings: Option<Timings>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plots: Option<Vec<PlotRecord>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub files: Option<Vec<String>>,

    // A sweep.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arms_per_point: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub points: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub axes: Option<Vec<AxisRecord>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective: Option<String>,
    /// From 1.
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub objective_trial: Nullable<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub objective_over: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub max_diverged: Nullable<f64>,

    // A tune, and its rounds (`tune-round`: `candidates`, `arms` as a range).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_steps: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm_steps_planned: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none", with = "nullable")]
    pub budget: Nullable<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub best: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rounds: Option<usize>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub stop_reason: Option<String>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub candidates: Option<Vec<usize>>,

    // The others' records: reproduce (`arms_per_case`, `cases`, `paper`,
    // `verify_beyond_tolerance`, `wall_s`), trace (`arm`, `plant`, `x0`, `replay`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arms_per_case: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub cases: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub paper: Option<PaperFacts>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub verify_beyond_tolerance: Option<Vec<String>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub wall_s: Option<f64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub arm: Option<u64>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub plant: Option<BTreeMap<String, f64>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub x0: Option<Vec<Vec<f64>>>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub replay: Option<ReplayRecord>,
}

/// Why a manifest could not be read.
#[derive(Debug, thiserror::Error)]
pub enum ManifestError {
    /// `{what}: no manifest.json there ({what it is then not})`.
    #[error("{0}: no manifest.json there ({1})")]
    Missing(String, String),
    #[error("{0}: manifest.json is damaged ({1})")]
    Damaged(String, String),
    #[error("{0}: manifest.json was not written by ilcsweep")]
    NotOurs(String),
    #[error("{0}: manifest.json has manifest_version {1}, and this ilcsweep {2} reads version {MANIFEST_VERSION}{3}")]
    Version(String, u32, &'static str, &'static str),
}

impl From<ManifestError> for ConfigError {
    fn from(e: ManifestError) -> ConfigError {
        ConfigError::Usage(e.to_string())
    }
}

impl Manifest {
    /// A manifest of `command` at this version, tool and ilcsweep version set.
    pub fn new(command: &str) -> Manifest {
        Manifest {
            tool: Some("ilcsweep".into()),
            version: Some(env!("CARGO_PKG_VERSION").into()),
            ..Manifest::bare(command)
        }
    }

    /// The manifest of a part inside a study (a tune's round): its version and command, no
    /// `tool` or `version` (the study's own manifest carries them).
    pub fn bare(command: &str) -> Manifest {
        Manifest {
            manifest_version: MANIFEST_VERSION,
            command: command.into(),
            ..Manifest::default()
        }
    }

    /// The parts every command that runs a plan shares: the seed, the arms, the resolved
    /// configuration and the plan's checks (the caller sets `argv`).
    pub fn of_plan(plan: &Plan, command: &str) -> Manifest {
        Manifest {
            seed: Some(plan.seed),
            arms: Some(ArmsField::Count(plan.arms)),
            trials: Some(plan.trials),
            steps_per_trial: Some(plan.sim.steps),
            tail_start_sample: Some(plan.sim.tail_start),
            config: Some(plan.config.clone()),
            stability: Some(plan.stability.clone()),
            rho_eq16: Some(plan.rho.clone()),
            warnings: Some(plan.warnings.clone()),
            rectifying_pulse: Some(PulseRecord::of(plan)),
            ..Manifest::new(command)
        }
    }

    /// The manifest as JSON (keys in order).
    pub fn to_value(&self) -> Value {
        serde_json::to_value(self).expect("a manifest serializes")
    }

    /// Parses a manifest's text; `what` names it in errors (e.g. `--resume out/run`).
    pub fn parse(text: &str, what: &str) -> Result<Manifest, ManifestError> {
        let v: Value = serde_json::from_str(text)
            .map_err(|e| ManifestError::Damaged(what.into(), e.to_string()))?;
        if v.get("tool").and_then(Value::as_str) != Some("ilcsweep")
            && v.get("command").and_then(Value::as_str) != Some("tune-round")
        {
            return Err(ManifestError::NotOurs(what.into()));
        }
        let version = v.get("manifest_version").and_then(Value::as_u64);
        if version != Some(MANIFEST_VERSION as u64) {
            let found = version.unwrap_or(0) as u32;
            let hint = if found < MANIFEST_VERSION {
                " (it was written by an older ilcsweep: run the study again with this one)"
            } else {
                " (it was written by a newer ilcsweep: use that one)"
            };
            return Err(ManifestError::Version(
                what.into(),
                found,
                env!("CARGO_PKG_VERSION"),
                hint,
            ));
        }
        serde_path_to_error::deserialize(v).map_err(|e| {
            ManifestError::Damaged(what.into(), format!("`{}`: {}", e.path(), e.inner()))
        })
    }

    /// Reads `dir/manifest.json` (or the file `path` itself when it is not a directory); a
    /// missing one is refused as `{what}: no manifest.json there ({not})`, `not` saying what
    /// the directory then is not (e.g. "not a shard").
    pub fn read(path: &Path, what: &str, not: &str) -> Result<Manifest, ManifestError> {
        let file = if path.is_dir() {
            path.join("manifest.json")
        } else {
            path.to_path_buf()
        };
        let text = std::fs::read_to_string(&file)
            .map_err(|_| ManifestError::Missing(what.into(), not.into()))?;
        Manifest::parse(&text, what)
    }

    /// The identity, or a usage error naming `what` for a manifest without one.
    pub fn identity(&self, what: &str) -> Result<&Identity, ConfigError> {
        self.identity.as_ref().ok_or_else(|| {
            ConfigError::Usage(format!("{what}: manifest.json has no study identity"))
        })
    }

    /// The command as first given, or this invocation's argv when none is recorded.
    pub fn recorded_argv(&self) -> Vec<String> {
        self.resume
            .as_ref()
            .map(|r| r.argv.clone())
            .unwrap_or_default()
    }
}

/// Serde of a [`Nullable`] key: `Some(None)` is `null`.
mod nullable {
    use serde::{Deserialize, Deserializer, Serialize, Serializer};

    pub fn serialize<S: Serializer, T: Serialize>(
        v: &Option<Option<T>>,
        s: S,
    ) -> Result<S::Ok, S::Error> {
        match v {
            Some(x) => x.serialize(s),
            None => s.serialize_none(),
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>, T: Deserialize<'de>>(
        d: D,
    ) -> Result<Option<Option<T>>, D::Error> {
        Option::<T>::deserialize(d).map(Some)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nullable_keys_keep_null_and_absence_apart() {
        let mut m = Manifest::new("sweep");
        m.max_diverged = Some(None);
        m.objective_trial = Some(Some(5));
        let v = m.to_value();
        assert_eq!(v["max_diverged"], Value::Null);
        assert!(v.as_object().unwrap().contains_key("max_diverged"));
        assert!(!v.as_object().unwrap().contains_key("budget"));
        assert_eq!(v["objective_trial"], 5);
        let back = Manifest::parse(&v.to_string(), "t").unwrap();
        assert_eq!(back, m);
    }

    #[test]
    fn another_version_is_one_clear_line() {
        let mut v = Manifest::new("run").to_value();
        v["manifest_version"] = 7.into();
        let e = Manifest::parse(&v.to_string(), "--resume d").unwrap_err();
        let s = e.to_string();
        assert!(
            s.contains("manifest_version 7") && s.contains("newer"),
            "{s}"
        );
        assert!(!s.contains('\n'));
        v.as_object_mut().unwrap().remove("manifest_version");
        let s = Manifest::parse(&v.to_string(), "--resume d")
            .unwrap_err()
            .to_string();
        assert!(
            s.contains("manifest_version 0") && s.contains("older"),
            "{s}"
        );
    }

    #[test]
    fn a_misspelt_or_mistyped_key_is_named() {
        let mut v = Manifest::new("run").to_value();
        v["trials"] = "ten".into();
        let s = Manifest::parse(&v.to_string(), "d")
            .unwrap_err()
            .to_string();
        assert!(s.contains("`trials`"), "{s}");
    }

    #[test]
    fn first_difference_names_the_path() {
        let a = serde_json::json!({"config": {"law": {"gamma": 1}}, "x": 1});
        let b = serde_json::json!({"config": {"law": {"gamma": 2}}, "x": 1});
        let (p, there, here) = first_difference(&a, &b, "").unwrap();
        assert_eq!(
            (p.as_str(), there.as_str(), here.as_str()),
            ("config.law.gamma", "1", "2")
        );
        assert!(first_difference(&a, &a, "").is_none());
    }
}
