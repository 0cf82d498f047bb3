//! The checks before any work: the output directory, whether a study fits on disk and in host
//! memory (estimates, refused with the amount and what to change), and what the engine would
//! refuse; and the memory this process has used (for the manifest).

use std::path::{Path, PathBuf};

use crate::output::store::check_out;
use crate::setup::config::{ConfigError, Rows};
use crate::stats::state::StatsMode;

/// Checks `--out` (or prepares a resume) before any work starts.
pub fn check_out_dir(out: &Path, resume: bool, force: bool) -> anyhow::Result<()> {
    if resume {
        return Ok(());
    }
    check_out(out, force)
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

/// Bytes of a chunk's `.state` per trial of its arms (sketched statistics; docs/cluster.md
/// measured about 100 KB per chunk at 3 trials and 300 KB at 10), and per exact value.
const STATE_BYTES_PER_CHUNK_TRIAL: u64 = 32 * 1024;
const STATE_BYTES_PER_VALUE: u64 = 8;

/// What a study will write and hold, for the checks before it runs.
pub struct StudySize {
    pub rows: Rows,
    /// Rows (arm-trials) of this invocation's share of the study (a shard's, or all).
    pub arm_trials: u64,
    /// Values of the statistics state: every arm's, when exact.
    pub values: u64,
    pub mode: StatsMode,
    pub points: u64,
    /// Chunks of this invocation's share, those already committed (a resume), and the rows
    /// and trials of one chunk.
    pub chunks: u64,
    pub committed: u64,
    pub chunk_arm_trials: u64,
    pub trials: u32,
    /// Whether this invocation assembles trials.csv or trials.parquet (a shard does not).
    pub assembles: bool,
}

impl StudySize {
    /// Disk still to be written: the rows of the chunks still to run, the assembled rows file
    /// (all rows again, for a moment both), and the chunks' states.
    pub fn disk(&self) -> u64 {
        let row_bytes = match self.rows {
            Rows::Csv => CSV_ROW_BYTES,
            Rows::Parquet => PARQUET_ROW_BYTES,
            Rows::None => 0,
        };
        let todo = self.chunks.saturating_sub(self.committed);
        let todo_rows = (self.arm_trials / self.chunks.max(1)).saturating_mul(todo);
        let assembled = if self.assembles { self.arm_trials } else { 0 };
        let per_state = match self.mode {
            StatsMode::Exact => {
                (self.values / self.chunks.max(1)).saturating_mul(STATE_BYTES_PER_VALUE)
            }
            StatsMode::Sketched => STATE_BYTES_PER_CHUNK_TRIAL.saturating_mul(self.trials as u64),
        };
        (todo_rows.saturating_add(assembled))
            .saturating_mul(row_bytes)
            .saturating_add(per_state.saturating_mul(todo))
    }

    /// Host memory: two chunks in flight and the statistics state.
    pub fn host(&self) -> u64 {
        let state = match self.mode {
            // The values, and every arm's values again for intervals and the paired test.
            StatsMode::Exact => self.values * 16,
            StatsMode::Sketched => self.points * 64 * 1024,
        };
        (self.chunk_arm_trials)
            .saturating_mul(HOST_BYTES_PER_ARM_TRIAL)
            .saturating_mul(2)
            .saturating_add(state.saturating_mul(2))
    }
}

/// Refuses a study whose disk still to write or host memory ([`StudySize`], estimated) does
/// not fit, naming the amount and what to change.
pub fn check_fits(out: &Path, size: &StudySize) -> Result<(), ConfigError> {
    let (disk, rows) = (size.disk(), size.rows);
    if let Some(free) = free_space(out) {
        if disk > free {
            return Err(ConfigError::Usage(format!(
                "--out {}: the study needs about {} more of disk ({} rows of {}{} and {} chunk states still to write), and {} is free there; use --rows parquet or --rows none, fewer arms, or shards",
                out.display(),
                gib(disk),
                size.arm_trials,
                rows.name(),
                if rows == Rows::Csv { " at ~260 B" } else { "" },
                size.chunks.saturating_sub(size.committed),
                gib(free)
            )));
        }
    }
    let host = size.host();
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

/// Chunks already committed in the study this invocation resumes (none for a new study).
pub fn committed_chunks(inv: &crate::runtime::Invocation) -> anyhow::Result<u64> {
    if !inv.resume {
        return Ok(0);
    }
    Ok(crate::output::store::StudyDir::new(&inv.out)
        .committed()?
        .len() as u64)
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

/// Refuses, before any work, `--backend gpu` for a horizon of more than
/// [`MAX_GPU_STEPS`](crate::engine::gpu::MAX_GPU_STEPS) control steps (`steps`: the longest
/// of the study's plans), which the GPU engine would refuse at its first batch; `auto` runs
/// such a horizon on the CPU engine, with a note.
pub fn check_horizon(backend: crate::engine::backend::Backend, steps: u32) -> anyhow::Result<()> {
    if backend == crate::engine::backend::Backend::Gpu && steps > crate::engine::gpu::MAX_GPU_STEPS
    {
        crate::usage!(
            "--backend gpu: {}",
            crate::engine::gpu::GpuError::StepsBeyondF32(steps)
        );
    }
    Ok(())
}

/// The checks every streamed study makes first: the output directory (or, resuming, the
/// study there: its manifest is returned) and the shard to run (this invocation's, agreeing
/// with the one recorded).
pub fn open_study(
    inv: &crate::runtime::Invocation,
    command: &str,
) -> anyhow::Result<(
    Option<crate::study::manifest::Manifest>,
    Option<crate::runtime::shard::Shard>,
)> {
    check_out_dir(&inv.out, inv.resume, inv.force)?;
    let recorded = match inv.resume {
        true => Some(crate::runtime::identity::resumable(&inv.out, command)?),
        false => None,
    };
    let shard = crate::runtime::shard::shard_for(inv.shard, recorded.as_ref())?;
    Ok((recorded, shard))
}

/// The study's engine (a merge's recorded one, else the choice's), refused before any work if
/// it would refuse trials of `steps` control steps; the note of a fallback is printed and
/// returned (for the manifest).
pub fn open_engine(
    choice: &crate::study::spec::EngineChoice,
    config: &crate::setup::config::Config,
    inv: &crate::runtime::Invocation,
    steps: u32,
) -> anyhow::Result<(Box<dyn crate::engine::Engine>, Option<String>)> {
    let (eng, note) = crate::runtime::engines::engine_for(choice, config, inv)?;
    check_engine(eng.as_ref(), steps)?;
    if let Some(n) = &note {
        crate::engine::notes::note(n);
    }
    Ok((eng, note))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn size(committed: u64, assembles: bool) -> StudySize {
        StudySize {
            rows: Rows::Csv,
            arm_trials: 1000,
            values: 0,
            mode: StatsMode::Sketched,
            points: 1,
            chunks: 10,
            committed,
            chunk_arm_trials: 100,
            trials: 2,
            assembles,
        }
    }

    #[test]
    fn the_disk_estimate_counts_what_is_still_to_write_and_the_states() {
        let state = 2 * STATE_BYTES_PER_CHUNK_TRIAL;
        // New: every chunk's rows, the assembled file, every chunk's state.
        assert_eq!(size(0, true).disk(), 2000 * CSV_ROW_BYTES + 10 * state);
        // Resumed at 6 of 10: 4 chunks' rows and states still to write, and the whole file.
        assert_eq!(size(6, true).disk(), 1400 * CSV_ROW_BYTES + 4 * state);
        // A shard assembles nothing.
        assert_eq!(size(6, false).disk(), 400 * CSV_ROW_BYTES + 4 * state);
        let exact = StudySize {
            mode: StatsMode::Exact,
            values: 5000,
            rows: Rows::None,
            ..size(0, true)
        };
        assert_eq!(exact.disk(), 5000 * STATE_BYTES_PER_VALUE);
    }
}
