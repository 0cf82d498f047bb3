//! What `run` and `sweep` share as streamed studies: `--rows`, `--resume`, `--force`,
//! `--chunk`; the study's identity that resume compares; and the estimates of disk and memory
//! checked before any work starts.

use std::path::{Path, PathBuf};

use clap::Args;
use serde_json::{json, Value};

use crate::engine::EngineKind;
use crate::output::store::{check_out, STATE_FORMAT};
use crate::setup::config::{ConfigError, Rows};
use crate::stats::state::StatsMode;

/// Default work units (arms) per committed chunk.
pub const DEFAULT_CHUNK_UNITS: u64 = 16_384;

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
    /// `merge`: finish with the engine the shards recorded (backend, description); no arms run.
    #[arg(skip)]
    pub recorded_engine: Option<(EngineKind, String)>,
}

/// Shard `index` of `count` (`index` from 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    pub index: u64,
    pub count: u64,
}

fn parse_shard(flag: &str, s: &str) -> Result<Shard, ConfigError> {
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

fn env_u64(name: &str) -> Result<Option<u64>, ConfigError> {
    match std::env::var(name) {
        Ok(v) => v
            .trim()
            .parse()
            .map(Some)
            .map_err(|_| ConfigError::Usage(format!("{name}={v}: expected a whole number"))),
        Err(_) => Ok(None),
    }
}

impl StudyArgs {
    /// The shard this invocation runs: `--shard`, else a Slurm array task, else a Kubernetes
    /// Indexed Job's index with `--shards`; `None` for the whole study.
    pub fn shard(&self) -> Result<Option<Shard>, ConfigError> {
        if let Some(s) = &self.shard {
            return parse_shard("--shard", s).map(Some);
        }
        if let (Some(id), Some(count)) = (
            env_u64("SLURM_ARRAY_TASK_ID")?,
            env_u64("SLURM_ARRAY_TASK_COUNT")?,
        ) {
            let min = env_u64("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let text = format!("{}/{count}", id.saturating_sub(min) + 1);
            return parse_shard("SLURM_ARRAY_TASK_ID", &text).map(Some);
        }
        match (self.shards, env_u64("JOB_COMPLETION_INDEX")?) {
            (Some(n), Some(k)) => parse_shard("JOB_COMPLETION_INDEX", &format!("{}/{n}", k + 1)).map(Some),
            (Some(n), None) => Err(ConfigError::Usage(format!(
                "--shards {n}: the shard index comes from JOB_COMPLETION_INDEX, which is not set (use --shard I/{n})"
            ))),
            _ => Ok(None),
        }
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

/// Reads the manifest of the study to resume in `dir`, refusing one that is not a study of
/// `command` or is already complete.
pub fn resume_manifest(dir: &Path, command: &str) -> Result<Value, ConfigError> {
    let path = dir.join("manifest.json");
    let text = std::fs::read_to_string(&path).map_err(|_| {
        ConfigError::Usage(format!(
            "--resume {}: no manifest.json there (not the --out of a run or sweep)",
            dir.display()
        ))
    })?;
    let m: Value = serde_json::from_str(&text).map_err(|e| {
        ConfigError::Usage(format!(
            "--resume {}: manifest.json is damaged ({e})",
            dir.display()
        ))
    })?;
    let cmd = m["command"].as_str().unwrap_or("");
    if cmd != command {
        return Err(ConfigError::Usage(format!(
            "--resume {}: the study there is a `{cmd}`, not a `{command}`",
            dir.display()
        )));
    }
    if m["status"] == "complete" {
        return Err(ConfigError::Usage(format!(
            "--resume {}: the study there is complete; nothing to resume",
            dir.display()
        )));
    }
    if m.get("identity").is_none() {
        return Err(ConfigError::Usage(format!(
            "--resume {}: manifest.json has no study identity (written by another version)",
            dir.display()
        )));
    }
    Ok(m)
}

/// The recorded argv of a manifest's `resume` record (empty when there is none).
pub fn recorded_argv(resume: &Value) -> Vec<String> {
    resume["argv"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|v| v.as_str().map(String::from))
                .collect()
        })
        .unwrap_or_default()
}

/// The argv to re-parse for `--resume DIR` given alone: the one recorded, with its config file
/// resolved from the directory it was run in, and `--out DIR --resume DIR`.
pub fn resume_argv(m: &Value, dir: &Path) -> Vec<String> {
    let argv = recorded_argv(&m["resume"]);
    let mut out = argv;
    let d = dir.display().to_string();
    out.extend(["--out".into(), d.clone(), "--resume".into(), d]);
    out
}

/// What manifest.json records so that `--resume DIR` alone (and `merge`) can re-run the
/// command: its argv without `--out`, `--force`, `--resume` and `--shard(s)` (a shard's place is
/// recorded apart), and the directory it ran in.
pub fn resume_record() -> Value {
    let mut keep = Vec::new();
    let mut skip_value = false;
    for a in std::env::args() {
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
            _ => keep.push(a),
        }
    }
    json!({
        "argv": keep,
        "cwd": std::env::current_dir().map(|d| d.display().to_string()).unwrap_or_default(),
    })
}

/// The first place two JSON values differ, as `path` (there, here).
pub fn first_difference(a: &Value, b: &Value, path: &str) -> Option<(String, String, String)> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                first_difference(
                    &x.get(k).cloned().unwrap_or(Value::Null),
                    &y.get(k).cloned().unwrap_or(Value::Null),
                    &p,
                )
            })
        }
        _ if a == b => None,
        _ => Some((path.to_string(), a.to_string(), b.to_string())),
    }
}

/// Refuses to resume when the recorded identity differs from this invocation's.
pub fn check_identity(dir: &Path, recorded: &Value, here: &Value) -> Result<(), ConfigError> {
    match first_difference(recorded, here, "") {
        None => Ok(()),
        Some((path, there, now)) => Err(ConfigError::Usage(format!(
            "--resume {}: the study there differs in `{path}` ({there} there, {now} here)",
            dir.display()
        ))),
    }
}

/// A study's identity: everything its results depend on.
pub fn identity(
    command: &str,
    config: Value,
    extra: Value,
    chunk_units: u64,
    mode: StatsMode,
    backend: EngineKind,
) -> Value {
    let mut config = config;
    // [engine] says how the engines run, not what they compute.
    if let Some(o) = config.as_object_mut() {
        o.remove("engine");
    }
    json!({
        "tool": "ilcsweep",
        "version": env!("CARGO_PKG_VERSION"),
        "state_format": STATE_FORMAT,
        "command": command,
        "config": config,
        "study": extra,
        "chunk_units": chunk_units,
        "stats_mode": mode.name(),
        "backend": backend,
    })
}

/// Checks `--out` (or prepares a resume) before any work starts.
pub fn check_out_dir(out: &Path, a: &StudyArgs) -> anyhow::Result<()> {
    if a.resume.is_some() {
        return Ok(());
    }
    check_out(out, a.force)
}

/// Bytes a CSV row of trials.csv takes, about (13 floats in shortest form).
const CSV_ROW_BYTES: u64 = 260;
/// Bytes a Parquet row takes with zstd, about.
const PARQUET_ROW_BYTES: u64 = 110;
/// Host bytes per arm of a chunk in flight, per trial (job, outcomes, rows being encoded).
const HOST_BYTES_PER_ARM_TRIAL: u64 = 700;

pub fn gib(b: u64) -> String {
    format!("{:.2} GiB", b as f64 / (1u64 << 30) as f64)
}

/// The disk the rows and chunk states will take, and the host memory, estimated; refuses a
/// study that does not fit, naming the amount and what to change.
pub fn check_fits(
    out: &Path,
    rows: Rows,
    arm_trials: u64,
    values: u64,
    mode: StatsMode,
    points: u64,
    chunk_arm_trials: u64,
) -> Result<(), ConfigError> {
    let row_bytes = match rows {
        Rows::Csv => CSV_ROW_BYTES,
        Rows::Parquet => PARQUET_ROW_BYTES,
        Rows::None => 0,
    };
    let state_bytes = match mode {
        // The values, and every arm's values again for intervals and the paired test.
        StatsMode::Exact => values * 16,
        StatsMode::Sketched => points * 64 * 1024,
    };
    // The rows are written twice for a moment: the chunks', then the assembled file.
    let disk = arm_trials.saturating_mul(row_bytes).saturating_mul(2) + state_bytes;
    if let Some(free) = free_space(out) {
        if disk > free {
            return Err(ConfigError::Usage(format!(
                "--out {}: the study needs about {} of disk ({} rows of {}{}), and {} is free there; use --rows parquet or --rows none, fewer arms, or shards",
                out.display(),
                gib(disk),
                arm_trials,
                rows.name(),
                if rows == Rows::Csv { " at ~260 B" } else { "" },
                gib(free)
            )));
        }
    }
    let host = chunk_arm_trials
        .saturating_mul(HOST_BYTES_PER_ARM_TRIAL)
        .saturating_mul(2)
        + state_bytes * 2;
    if let Some(avail) = mem_available() {
        if host > avail {
            return Err(ConfigError::Usage(format!(
                "the study needs about {} of host memory (two chunks in flight and the statistics state), and {} is available; use a smaller --chunk, or metrics.exact_values lower",
                gib(host),
                gib(avail)
            )));
        }
    }
    Ok(())
}

/// The disk space free where `out` is or will be (its nearest existing ancestor), bytes.
pub fn free_space(out: &Path) -> Option<u64> {
    let mut probe = out.to_path_buf();
    while !probe.exists() {
        match probe.parent() {
            Some(p) if !p.as_os_str().is_empty() => probe = p.to_path_buf(),
            _ => {
                probe = PathBuf::from(".");
                break;
            }
        }
    }
    fs4::available_space(&probe).ok()
}

/// MemAvailable of /proc/meminfo, bytes (None where there is none).
pub fn mem_available() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/meminfo").ok()?;
    let line = s.lines().find(|l| l.starts_with("MemAvailable:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The peak resident memory of this process so far (VmHWM of /proc/self/status), bytes.
pub fn peak_rss_bytes() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = s.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kb: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kb * 1024)
}

/// The shard to run: this invocation's, or the one recorded in the study being resumed (they
/// must agree).
pub fn shard_for(a: &StudyArgs, recorded: Option<&Value>) -> Result<Option<Shard>, ConfigError> {
    let here = a.shard()?;
    let there = recorded.and_then(|m| {
        let s = &m["shard"];
        Some(Shard {
            index: s["index"].as_u64()?,
            count: s["count"].as_u64()?,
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

/// The engine a merge finishes with: the shards' recorded backend and description. It runs no
/// arms (every chunk is committed); verify re-runs its sample on the f64 CPU engine as usual.
pub struct RecordedEngine {
    backend: EngineKind,
    describe: String,
}

impl RecordedEngine {
    /// `gpu` as `gpu`; anything else (`gpu+cpu` included) as `cpu`.
    pub fn new(backend: EngineKind, describe: &str) -> RecordedEngine {
        RecordedEngine {
            backend: match backend {
                EngineKind::Gpu => EngineKind::Gpu,
                EngineKind::Cpu | EngineKind::GpuThenCpu => EngineKind::Cpu,
            },
            describe: describe.to_string(),
        }
    }
}

impl crate::engine::Engine for RecordedEngine {
    fn backend(&self) -> EngineKind {
        self.backend
    }
    fn describe(&self) -> String {
        self.describe.clone()
    }
    fn run_batch(
        &mut self,
        _: &crate::physics::rollout::SimParams,
        _: &[crate::setup::plan::ArmJob],
        _: &crate::engine::progress::Progress,
    ) -> anyhow::Result<Vec<crate::engine::ArmOutcomes>> {
        anyhow::bail!("merge: a chunk is missing from the shards (no arm is run in a merge)")
    }
}

/// The engine for a study: the recorded one for a merge, else `--backend`'s.
pub fn engine_for(
    a: &StudyArgs,
    eargs: &crate::cli::args::EngineArgs,
    config: &crate::setup::config::Config,
) -> anyhow::Result<(Box<dyn crate::engine::Engine>, Option<String>)> {
    match &a.recorded_engine {
        Some((b, d)) => Ok((Box::new(RecordedEngine::new(*b, d)), None)),
        None => crate::cli::args::select_engine_for(eargs, Some(config)),
    }
}

/// Refuses, before any work, what the chosen engine would refuse at its first batch
/// ([`Engine::refuses`](crate::engine::Engine::refuses)) for the study's longest trial,
/// `steps` control steps: a usage error, since the engine was asked for by name.
pub fn check_engine(engine: &dyn crate::engine::Engine, steps: u32) -> anyhow::Result<()> {
    if let Some(why) = engine.refuses(steps) {
        crate::usage!("{why}");
    }
    Ok(())
}

/// Arms the engine gets at once: the GPU engine's preferred batch (several chunks when it wants
/// more arms in flight than a chunk holds); one chunk for the CPU engines, which need no more.
pub fn batch_arms(engine: &dyn crate::engine::Engine) -> u64 {
    if engine.backend().is_gpu() {
        engine.preferred_chunk()
    } else {
        0
    }
}
