//! The study runtime: what runs a study, for the command line and any other caller (the Python
//! package). One entry point per study kind takes a typed spec ([`crate::study::spec`]) and an
//! [`Invocation`] and returns a typed result: [`run_study::run`], [`sweep_study::sweep`],
//! [`tune_study::tune`], [`merge_study::merge`] (then [`merge_study::finish`]). It owns the
//! streaming of chunks to the study directory with its writer thread ([`stream`]), the stop
//! flag and the signals that set it ([`signals`]; the runtime never exits the process), resume
//! from the recorded spec ([`recorded_spec`]), shards ([`shard`]), the checks before any work
//! ([`checks`]), the study's identity ([`identity`]), tune's rounds ([`tune_rounds`]), the
//! engine it runs on ([`engines`]), the kinds of failure ([`error`]: exit codes 2, 1, 130) and
//! what a study does with its directory around its work ([`guard`]: one writer, `--force` that
//! checks first and loses nothing, a manifest that says how the study stopped).
//!
//! May use: every layer below (physics … output). Prints warnings and notes on stderr; the
//! caller prints the results.

pub mod checks;
pub mod engines;
pub mod error;
pub mod guard;
pub mod identity;
pub mod merge_study;
pub mod run_study;
pub mod shard;
pub mod signals;
pub mod stream;
pub mod sweep_study;
pub mod trace_arm;
pub mod tune_rounds;
pub mod tune_study;

use std::path::{Path, PathBuf};

use crate::setup::config::ConfigError;
use crate::study::manifest::ResumeRecord;
use crate::study::spec::StudySpec;

/// How this invocation runs a study (what its results do not depend on).
#[derive(Clone, Debug)]
pub struct Invocation {
    /// The study directory (`--out`, or the directory resumed).
    pub out: PathBuf,
    /// Continues the unfinished study in `out` (`--resume`).
    pub resume: bool,
    /// Replaces what an earlier study wrote in `out` (`--force`).
    pub force: bool,
    /// Runs only this shard of the work.
    pub shard: Option<shard::Shard>,
    /// No progress bar.
    pub quiet: bool,
    /// The caller's own view of the progress, polled to draw its bar (the Python package).
    pub watch: Option<std::sync::Arc<crate::engine::progress::Watch>>,
    /// Stops the study when set.
    pub stop: signals::StopFlag,
    /// This invocation's argv (manifest.json `argv`) and working directory.
    pub argv: Vec<String>,
    pub cwd: PathBuf,
    /// A merge's: the engine the shards recorded (backend, description); no arm runs.
    pub recorded_engine: Option<(crate::engine::EngineKind, String)>,
    /// The environment variables the engine settings may come from (docs/gpu.md): the
    /// process's for the command line, read once at the top; none unless the caller gives them.
    pub env: std::collections::BTreeMap<String, String>,
    /// `--dry-run`: checks and reports, runs and writes nothing (sweep, tune).
    pub dry_run: bool,
}

impl Invocation {
    /// A plain invocation into `out`: new study, no shard, no progress bar, never stopped.
    pub fn new(out: &Path) -> Invocation {
        Invocation {
            out: out.to_path_buf(),
            resume: false,
            force: false,
            shard: None,
            quiet: true,
            watch: None,
            stop: signals::never(),
            argv: Vec::new(),
            cwd: std::env::current_dir().unwrap_or_default(),
            recorded_engine: None,
            dry_run: false,
            env: Default::default(),
        }
    }

    /// The resume record of a new study (the command as given).
    pub fn record(&self) -> ResumeRecord {
        identity::resume_record(&self.argv, &self.cwd)
    }
}

/// The spec recorded in the unfinished study of `command` in `dir`: what a bare `--resume DIR`
/// runs again.
pub fn recorded_spec(dir: &Path, command: &str) -> Result<StudySpec, ConfigError> {
    let m = identity::resumable(dir, command)?;
    m.spec.ok_or_else(|| {
        ConfigError::Usage(format!(
            "--resume {}: manifest.json records no study spec",
            dir.display()
        ))
    })
}
