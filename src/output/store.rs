//! The study directory on disk: `manifest.json`, and under `chunks/` one committed chunk per
//! pair of files, `NNNNNN.rows.csv` or `NNNNNN.rows.parquet` (its per-arm rows, none with
//! `--rows none`) and `NNNNNN.state` (its statistics state, the verify sample's records and its
//! timings, versioned).
//!
//! A chunk is committed by writing both files under temporary names, fsyncing them, renaming
//! the rows and then the state, and fsyncing the directory: a chunk without a `.state` does not
//! exist, so a `kill -9` or a power cut at any moment leaves a directory that resume accepts.
//!
//! Every chunk is self-verifying (format 3): its `.state` ends with the xxh3-64 of all its
//! bytes before, and seals ([`Seal`]) the hash of the study's identity and its rows file's
//! length, xxh3-64 and row count. [`StudyDir::verify`] checks all of it (Parquet rows are
//! decoded, not only hashed) and names the file of a [`ChunkFault`].

use std::collections::BTreeSet;
use std::fs::File;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde::{Deserialize, Serialize};

use crate::engine::ArmRecord;
use crate::physics::metric::{metric_from_values, metric_values, METRIC_COUNT};
use crate::physics::rollout::TrialOutcome;
use crate::setup::config::ConfigError;
use crate::stats::state::PointState;

/// The version of the `.state` format; a directory with another is refused by resume and merge.
pub const STATE_FORMAT: u32 = 3;
const MAGIC: &[u8; 8] = b"ILCSTATE";
/// Magic, format, and the trailing xxh3-64 of a `.state`.
const HEADER: usize = 12;
const TRAILER: usize = 8;

/// What a committed chunk seals besides its statistics: the study it belongs to and its rows.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Seal {
    /// The study's hash ([`Identity::hash`](crate::study::manifest::Identity::hash)).
    pub study: u64,
    /// The rows file, `None` with `--rows none`.
    pub rows: Option<RowsSeal>,
}

/// A rows file as committed.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RowsSeal {
    /// `csv` or `parquet`.
    pub ext: String,
    pub bytes: u64,
    pub xxh3: u64,
    /// Rows: one per arm and trial.
    pub rows: u64,
}

impl RowsSeal {
    pub fn of(ext: &str, bytes: &[u8], rows: u64) -> RowsSeal {
        RowsSeal {
            ext: ext.into(),
            bytes: bytes.len() as u64,
            xxh3: xxhash_rust::xxh3::xxh3_64(bytes),
            rows,
        }
    }
}

/// Why a committed chunk cannot be trusted; each names its file.
#[derive(Debug, thiserror::Error)]
pub enum ChunkFault {
    #[error("{0}: missing")]
    Missing(PathBuf),
    #[error("{0}: damaged ({1})")]
    Damaged(PathBuf, String),
    #[error("{0}: a chunk of another study (its study hash is {1:016x}, this study's {2:016x})")]
    Foreign(PathBuf, u64, u64),
}

impl ChunkFault {
    /// The file at fault.
    pub fn path(&self) -> &Path {
        match self {
            ChunkFault::Missing(p) | ChunkFault::Damaged(p, _) | ChunkFault::Foreign(p, ..) => p,
        }
    }
}

/// An arm's record as stored (the verify sample's arms, so that a resumed or merged GPU study
/// is verified on all of them).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct StoredRecord {
    pub point: u64,
    pub arm: u64,
    pub x0: Vec<[f64; 4]>,
    /// The nine metric values of each trial, `None` when diverged.
    pub outcomes: Vec<Option<[f64; METRIC_COUNT]>>,
}

impl StoredRecord {
    pub fn new(point: usize, r: &ArmRecord) -> StoredRecord {
        StoredRecord {
            point: point as u64,
            arm: r.arm,
            x0: r.x0.iter().map(|x| [x[0], x[1], x[2], x[3]]).collect(),
            outcomes: r
                .outcomes
                .iter()
                .map(|o| o.metrics().map(metric_values))
                .collect(),
        }
    }

    pub fn record(&self) -> ArmRecord {
        ArmRecord {
            arm: self.arm,
            x0: self.x0.iter().map(|x| (*x).into()).collect(),
            outcomes: self
                .outcomes
                .iter()
                .map(|o| match o {
                    Some(v) => TrialOutcome::Done(metric_from_values(v)),
                    None => TrialOutcome::Diverged,
                })
                .collect(),
        }
    }
}

/// What a committed chunk holds besides its rows.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ChunkState {
    pub index: u64,
    /// Its work units, `start..end`.
    pub units: (u64, u64),
    /// The state of every point the chunk touches.
    pub points: Vec<(u64, PointState)>,
    /// The verify sample's arms among its units.
    pub sampled: Vec<StoredRecord>,
    pub engine_seconds: f64,
    pub arm_steps: u64,
    pub seal: Seal,
}

/// A study directory.
#[derive(Clone, Debug)]
pub struct StudyDir {
    pub root: PathBuf,
}

fn fsync_dir(dir: &Path) -> anyhow::Result<()> {
    File::open(dir)
        .and_then(|f| f.sync_all())
        .with_context(|| format!("cannot sync {}", dir.display()))
}

fn remove_file(path: &Path) -> anyhow::Result<()> {
    std::fs::remove_file(path).with_context(|| format!("cannot remove {}", path.display()))
}

impl StudyDir {
    pub fn new(root: &Path) -> StudyDir {
        StudyDir {
            root: root.to_path_buf(),
        }
    }

    pub fn chunks_dir(&self) -> PathBuf {
        self.root.join("chunks")
    }

    pub fn state_path(&self, c: u64) -> PathBuf {
        self.chunks_dir().join(format!("{c:06}.state"))
    }

    /// The rows file of chunk `c` with extension `ext` (`csv` or `parquet`).
    pub fn rows_path(&self, c: u64, ext: &str) -> PathBuf {
        self.chunks_dir().join(format!("{c:06}.rows.{ext}"))
    }

    /// Creates the directory and `chunks/`.
    pub fn create(&self) -> anyhow::Result<()> {
        std::fs::create_dir_all(self.chunks_dir())
            .with_context(|| format!("--out {}: cannot create directory", self.root.display()))
    }

    /// Commits chunk `state.index`: its rows (extension, bytes) and its state.
    pub fn commit(&self, rows: Option<(&str, &[u8])>, state: &ChunkState) -> anyhow::Result<()> {
        let c = state.index;
        if let Some((ext, bytes)) = rows {
            let path = self.rows_path(c, ext);
            crate::output::files::write_via(
                &path.with_extension(format!("{ext}.tmp")),
                &path,
                bytes,
            )?;
        }
        let mut bytes = MAGIC.to_vec();
        bytes.extend_from_slice(&STATE_FORMAT.to_le_bytes());
        bytes.extend(postcard::to_stdvec(state).context("cannot encode a chunk state")?);
        let sum = xxhash_rust::xxh3::xxh3_64(&bytes);
        bytes.extend_from_slice(&sum.to_le_bytes());
        let path = self.state_path(c);
        crate::output::files::write_via(&path.with_extension("state.tmp"), &path, &bytes)?;
        fsync_dir(&self.chunks_dir())
    }

    /// The committed chunks (those with a `.state`).
    pub fn committed(&self) -> anyhow::Result<BTreeSet<u64>> {
        let mut out = BTreeSet::new();
        let dir = self.chunks_dir();
        if !dir.exists() {
            return Ok(out);
        }
        for e in
            std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?
        {
            let name = e
                .with_context(|| format!("cannot read {}", dir.display()))?
                .file_name();
            let name = name.to_string_lossy();
            if let Some(stem) = name.strip_suffix(".state") {
                if let Ok(c) = stem.parse::<u64>() {
                    out.insert(c);
                }
            }
        }
        Ok(out)
    }

    /// Reads chunk `c`'s state, refusing one whose checksum or format is not right.
    pub fn load(&self, c: u64) -> Result<ChunkState, ChunkFault> {
        let path = self.state_path(c);
        let damaged = |why: String| ChunkFault::Damaged(path.clone(), why);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(ChunkFault::Missing(path))
            }
            Err(e) => return Err(damaged(format!("cannot read it: {e}"))),
        };
        if bytes.len() < HEADER || &bytes[..8] != MAGIC {
            return Err(damaged("not a chunk state".into()));
        }
        let v = u32::from_le_bytes(bytes[8..HEADER].try_into().expect("4 bytes"));
        if v != STATE_FORMAT {
            return Err(damaged(format!(
                "chunk state format {v}, this ilcsweep reads {STATE_FORMAT}"
            )));
        }
        if bytes.len() < HEADER + TRAILER {
            return Err(damaged("truncated".into()));
        }
        let (body, sum) = bytes.split_at(bytes.len() - TRAILER);
        if xxhash_rust::xxh3::xxh3_64(body).to_le_bytes() != sum {
            return Err(damaged("its checksum does not match its bytes".into()));
        }
        postcard::from_bytes(&body[HEADER..]).map_err(|e| damaged(format!("cannot decode: {e}")))
    }

    /// Chunk `c` as committed by the study of hash `study`: its state (checksum, format, the
    /// study it belongs to) and its rows file (length, checksum, and its rows decoded and
    /// counted against the seal). Returns the state and the rows file's bytes.
    pub fn verify(&self, c: u64, study: u64) -> Result<(ChunkState, Option<Vec<u8>>), ChunkFault> {
        let st = self.load(c)?;
        if st.seal.study != study {
            return Err(ChunkFault::Foreign(
                self.state_path(c),
                st.seal.study,
                study,
            ));
        }
        let rows = match &st.seal.rows {
            Some(seal) => Some(self.verify_rows(c, seal, true)?),
            None => None,
        };
        Ok((st, rows))
    }

    /// Chunk `c`'s rows file, checked against its seal: its length and checksum, and its rows
    /// counted (Parquet decoded) when `decode`. The study that committed the chunk in this
    /// process decoded its Parquet rows before committing them; its final assembly only needs
    /// to know the bytes are still those.
    pub fn verify_rows(
        &self,
        c: u64,
        seal: &RowsSeal,
        decode: bool,
    ) -> Result<Vec<u8>, ChunkFault> {
        let path = self.rows_path(c, &seal.ext);
        let bytes = match std::fs::read(&path) {
            Ok(b) => b,
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => {
                return Err(ChunkFault::Missing(path))
            }
            Err(e) => return Err(ChunkFault::Damaged(path, format!("cannot read it: {e}"))),
        };
        check_rows(&bytes, seal, decode).map_err(|why| ChunkFault::Damaged(path, why))?;
        Ok(bytes)
    }

    /// Removes chunk `c`'s files (a damaged chunk, to be run again).
    pub fn forget(&self, c: u64) -> anyhow::Result<()> {
        let mut paths = vec![self.state_path(c)];
        paths.extend(["csv", "parquet"].map(|e| self.rows_path(c, e)));
        for p in paths {
            match std::fs::remove_file(&p) {
                Err(e) if e.kind() != std::io::ErrorKind::NotFound => {
                    return Err(anyhow::anyhow!("cannot remove {}: {e}", p.display()))
                }
                _ => {}
            }
        }
        Ok(())
    }

    /// Removes what an interrupted commit left: temporary files, and rows without a state.
    pub fn clean_partial(&self) -> anyhow::Result<()> {
        self.clean(|_| true)
    }

    /// As [`clean_partial`](Self::clean_partial), for the chunks `own` only (a directory shared
    /// by shards: the others' files in progress are theirs).
    pub fn clean_partial_of(&self, own: &std::ops::Range<u64>) -> anyhow::Result<()> {
        self.clean(|c| c.is_some_and(|c| own.contains(&c)))
    }

    /// Removes the temporary files and orphan rows of the chunks `mine` accepts (`None`: a
    /// file whose name holds no chunk number).
    fn clean(&self, mine: impl Fn(Option<u64>) -> bool) -> anyhow::Result<()> {
        let committed = self.committed()?;
        let dir = self.chunks_dir();
        if !dir.exists() {
            return Ok(());
        }
        let read = |e: std::io::Result<std::fs::DirEntry>| {
            e.with_context(|| format!("cannot read {}", dir.display()))
        };
        for e in
            std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?
        {
            let path = read(e)?.path();
            let name = path
                .file_name()
                .map(|n| n.to_string_lossy().to_string())
                .unwrap_or_default();
            let chunk = name.split('.').next().and_then(|s| s.parse::<u64>().ok());
            let orphan = chunk.is_some_and(|c| !committed.contains(&c));
            if (name.ends_with(".tmp") || orphan) && mine(chunk) {
                remove_file(&path)?;
            }
        }
        Ok(())
    }

    /// Removes the chunks' rows files (once trials.csv or trials.parquet holds them).
    pub fn remove_rows(&self) -> anyhow::Result<()> {
        let dir = self.chunks_dir();
        for e in
            std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?
        {
            let path = e
                .with_context(|| format!("cannot read {}", dir.display()))?
                .path();
            if path.to_string_lossy().contains(".rows.") {
                remove_file(&path)?;
            }
        }
        Ok(())
    }
}

/// Why `bytes` are not the rows `seal` describes, if they are not: length, checksum, then the
/// rows themselves (CSV lines; Parquet decoded column by column, when `decode`) against the
/// seal's count.
pub fn check_rows(bytes: &[u8], seal: &RowsSeal, decode: bool) -> Result<(), String> {
    if bytes.len() as u64 != seal.bytes {
        return Err(format!(
            "{} bytes, and the chunk committed {}",
            bytes.len(),
            seal.bytes
        ));
    }
    if xxhash_rust::xxh3::xxh3_64(bytes) != seal.xxh3 {
        return Err("its checksum does not match the one committed".into());
    }
    let rows = match seal.ext.as_str() {
        "csv" => bytes.iter().filter(|&&b| b == b'\n').count() as u64,
        "parquet" if !decode => seal.rows,
        "parquet" => crate::output::rows::parquet_rows(bytes).map_err(|e| format!("{e:#}"))?,
        other => return Err(format!("rows of an unknown kind `{other}`")),
    };
    if rows != seal.rows {
        return Err(format!(
            "{rows} rows, and the chunk committed {}",
            seal.rows
        ));
    }
    Ok(())
}

/// The lock file of a study directory (`output::claim`): not the study's, never removed.
pub const LOCK_FILE: &str = ".ilcsweep.lock";
/// Where `--force` keeps the old study until the new one commits (`output::claim`).
pub const REPLACED_DIR: &str = ".ilcsweep-replaced";

/// The files a run or sweep writes into its directory (replaced by `--force`).
const OWN_FILES: [&str; 15] = [
    "manifest.json",
    "candidates.csv",
    "rounds.csv",
    "race.svg",
    "trials.csv",
    "trials.parquet",
    "summary.csv",
    "summary.json",
    "points.csv",
    "convergence.csv",
    "best.json",
    "report.md",
    "convergence.svg",
    "hist_t_track.svg",
    "heatmap.svg",
];

/// The entries of `dir` that a study writes (its files, plots and `chunks/`, `rounds/`, and
/// temporary `.partial` files): what `--force` replaces, nothing else.
pub fn own_entries(dir: &Path) -> Vec<PathBuf> {
    let mut out: Vec<PathBuf> = OWN_FILES.iter().map(|f| dir.join(f)).collect();
    out.push(dir.join("chunks"));
    out.push(dir.join("rounds"));
    out.retain(|p| p.symlink_metadata().is_ok());
    if let Ok(d) = std::fs::read_dir(dir) {
        out.extend(
            d.flatten()
                .map(|e| e.path())
                .filter(|p| p.extension().is_some_and(|x| x == "svg" || x == "partial")),
        );
    }
    out.sort();
    out.dedup();
    out
}

/// Refuses an existing non-empty `--out` unless `force` (its lock file, `.ilcsweep.lock`, does
/// not count). Nothing is removed here: `--force` sets the old study aside only once the new
/// one starts (`output::claim`).
pub fn check_out(dir: &Path, force: bool) -> anyhow::Result<()> {
    let non_empty =
        std::fs::read_dir(dir).is_ok_and(|d| d.flatten().any(|e| e.file_name() != LOCK_FILE));
    if !non_empty || force {
        return Ok(());
    }
    Err(ConfigError::Usage(format!(
        "--out {}: the directory is not empty; give --force to replace what is there, or --resume {} to finish an unfinished run",
        dir.display(),
        dir.display()
    ))
    .into())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::output::files::tests::names;
    use crate::physics::rollout::TrialMetrics;
    use crate::stats::state::StatsMode;

    const V: [f64; 9] = [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.5];

    fn state(index: u64) -> ChunkState {
        ChunkState {
            index,
            units: (10 * index, 10 * index + 10),
            points: vec![(0, PointState::new(2, StatsMode::Exact))],
            sampled: vec![StoredRecord {
                point: 1,
                arm: 2,
                x0: vec![[0.5, 0.0, -1.0, 2.0], [0.25, 0.0, 0.0, 0.0]],
                outcomes: vec![Some(V), None],
            }],
            engine_seconds: 1.25,
            arm_steps: 4096,
            seal: Seal {
                study: 0xfeed,
                rows: None,
            },
        }
    }

    /// Chunk `index`'s state sealing the CSV rows `rows`.
    fn with_rows(index: u64, rows: &[u8]) -> ChunkState {
        let mut s = state(index);
        let n = rows.iter().filter(|&&b| b == b'\n').count() as u64;
        s.seal.rows = Some(RowsSeal::of("csv", rows, n));
        s
    }

    #[test]
    fn a_committed_chunk_loads_back_and_is_listed() {
        let d = tempfile::tempdir().unwrap();
        let s = StudyDir::new(&d.path().join("study"));
        assert!(s.committed().unwrap().is_empty(), "no chunks/ yet");
        s.create().unwrap();
        s.commit(Some(("csv", b"1,2\n")), &state(5)).unwrap();
        s.commit(None, &state(0)).unwrap();
        assert_eq!(s.committed().unwrap(), BTreeSet::from([0, 5]));
        assert_eq!(s.load(5).unwrap(), state(5));
        assert_eq!(s.load(0).unwrap(), state(0));
        assert_eq!(
            names(&s.chunks_dir()),
            ["000000.state", "000005.rows.csv", "000005.state"]
        );
        assert_eq!(std::fs::read(s.rows_path(5, "csv")).unwrap(), b"1,2\n");
        let bytes = std::fs::read(s.chunks_dir().join("000005.state")).unwrap();
        assert_eq!(&bytes[..12], b"ILCSTATE\x03\x00\x00\x00");
    }

    #[test]
    fn verify_catches_damage_in_either_file_and_a_chunk_of_another_study() {
        let d = tempfile::tempdir().unwrap();
        let s = StudyDir::new(d.path());
        s.create().unwrap();
        let rows = b"1,2\n3,4\n".to_vec();
        s.commit(Some(("csv", &rows)), &with_rows(2, &rows))
            .unwrap();
        let (st, got) = s.verify(2, 0xfeed).unwrap();
        assert_eq!((st, got), (with_rows(2, &rows), Some(rows.clone())));
        let msg = |e: ChunkFault| e.to_string();
        let foreign = msg(s.verify(2, 0xbeef).unwrap_err());
        assert!(
            foreign.contains("000002.state: a chunk of another study"),
            "{foreign}"
        );
        // Every single flipped bit of the state is caught by its checksum.
        let path = s.state_path(2);
        let good = std::fs::read(&path).unwrap();
        for i in 0..good.len() {
            let mut b = good.clone();
            b[i] ^= 1 << (i % 8);
            std::fs::write(&path, &b).unwrap();
            assert!(
                matches!(s.verify(2, 0xfeed), Err(ChunkFault::Damaged(..))),
                "bit {i} of the state"
            );
        }
        std::fs::write(&path, &good).unwrap();
        // The rows: one changed digit, a truncation, an empty file, none at all.
        let rows_path = s.rows_path(2, "csv");
        for (bad, why) in [
            (&b"1,2\n3,5\n"[..], "checksum"),
            (&b"1,2\n"[..], "bytes"),
            (&b""[..], "bytes"),
        ] {
            std::fs::write(&rows_path, bad).unwrap();
            let e = msg(s.verify(2, 0xfeed).unwrap_err());
            assert!(
                e.contains("000002.rows.csv: damaged") && e.contains(why),
                "{e}"
            );
        }
        std::fs::remove_file(&rows_path).unwrap();
        let e = msg(s.verify(2, 0xfeed).unwrap_err());
        assert!(e.contains("000002.rows.csv: missing"), "{e}");
        s.forget(2).unwrap();
        assert!(s.committed().unwrap().is_empty());
    }

    #[test]
    fn rows_are_counted_against_the_seal() {
        let rows = b"1\n2\n3\n";
        let mut seal = RowsSeal::of("csv", rows, 3);
        assert_eq!(check_rows(rows, &seal, true), Ok(()));
        seal.rows = 4;
        let e = check_rows(rows, &seal, false).unwrap_err();
        assert_eq!(e, "3 rows, and the chunk committed 4");
        // Parquet rows are decoded only when asked: otherwise the checksum is what is trusted
        // (the committing process decoded them before it sealed them).
        let not_parquet = b"PAR1 this is not a Parquet file PAR1";
        let seal = RowsSeal::of("parquet", not_parquet, 3);
        assert_eq!(check_rows(not_parquet, &seal, false), Ok(()));
        assert!(check_rows(not_parquet, &seal, true).is_err());
    }

    #[test]
    fn load_refuses_what_is_not_a_chunk_state_of_this_format() {
        let d = tempfile::tempdir().unwrap();
        let s = StudyDir::new(d.path());
        s.create().unwrap();
        let put = |bytes: &[u8]| std::fs::write(s.chunks_dir().join("000001.state"), bytes);
        let err = |s: &StudyDir| format!("{:#}", s.load(1).unwrap_err());
        put(b"hello").unwrap();
        assert!(
            err(&s).ends_with("000001.state: damaged (not a chunk state)"),
            "{}",
            err(&s)
        );
        put(b"ILCSTATE\x02\x00\x00\x00rest").unwrap();
        assert!(
            err(&s).ends_with("(chunk state format 2, this ilcsweep reads 3)"),
            "{}",
            err(&s)
        );
        put(b"ILCSTATE\x03\x00\x00\x00\xff").unwrap();
        assert!(err(&s).ends_with("damaged (truncated)"), "{}", err(&s));
        put(b"ILCSTATE\x03\x00\x00\x00\xff\x00\x00\x00\x00\x00\x00\x00\x00").unwrap();
        assert!(err(&s).contains("checksum does not match"), "{}", err(&s));
        let missing = format!("{:#}", s.load(7).unwrap_err());
        assert!(missing.ends_with("000007.state: missing"), "{missing}");
    }

    #[test]
    fn cleaning_removes_temporaries_and_orphan_rows_of_the_chunks_asked_only() {
        let d = tempfile::tempdir().unwrap();
        let s = StudyDir::new(d.path());
        s.create().unwrap();
        s.commit(Some(("csv", b"r\n")), &state(1)).unwrap();
        for f in [
            "000002.rows.csv",
            "000003.state.tmp",
            "000004.rows.parquet.tmp",
            "notes.txt",
        ] {
            std::fs::write(s.chunks_dir().join(f), b"x").unwrap();
        }
        // A shard owning chunks 2..4 leaves chunk 4's file in progress to its owner.
        s.clean_partial_of(&(2..4)).unwrap();
        assert_eq!(
            names(&s.chunks_dir()),
            [
                "000001.rows.csv",
                "000001.state",
                "000004.rows.parquet.tmp",
                "notes.txt"
            ]
        );
        s.clean_partial().unwrap();
        assert_eq!(
            names(&s.chunks_dir()),
            ["000001.rows.csv", "000001.state", "notes.txt"]
        );
        s.remove_rows().unwrap();
        assert_eq!(names(&s.chunks_dir()), ["000001.state", "notes.txt"]);
        assert_eq!(s.committed().unwrap(), BTreeSet::from([1]));
    }

    #[test]
    fn check_out_refuses_a_used_directory_and_our_entries_are_named_not_removed() {
        let d = tempfile::tempdir().unwrap();
        check_out(&d.path().join("absent"), false).unwrap();
        check_out(d.path(), false).unwrap();
        std::fs::write(d.path().join(LOCK_FILE), b"1\n").unwrap();
        check_out(d.path(), false).expect("the lock file alone is an empty study directory");
        std::fs::remove_file(d.path().join(LOCK_FILE)).unwrap();
        for f in [
            "manifest.json",
            "trials.csv",
            "a.svg",
            "x.partial",
            "notes.txt",
            "data.csv",
        ] {
            std::fs::write(d.path().join(f), b"x").unwrap();
        }
        for sub in ["chunks", "rounds", "mine"] {
            std::fs::create_dir(d.path().join(sub)).unwrap();
            std::fs::write(d.path().join(sub).join("000000.state"), b"x").unwrap();
        }
        let err = check_out(d.path(), false).unwrap_err();
        assert!(
            matches!(
                err.downcast_ref::<ConfigError>(),
                Some(ConfigError::Usage(_))
            ),
            "bad input, exit code 2"
        );
        let msg = err.to_string();
        assert!(msg.contains("--force") && msg.contains("--resume"), "{msg}");
        assert_eq!(names(d.path()).len(), 9, "a refusal removes nothing");
        check_out(d.path(), true).unwrap();
        assert_eq!(
            names(d.path()).len(),
            9,
            "--force removes nothing before the study starts"
        );
        let mut own: Vec<String> = own_entries(d.path())
            .iter()
            .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        own.sort();
        assert_eq!(
            own,
            [
                "a.svg",
                "chunks",
                "manifest.json",
                "rounds",
                "trials.csv",
                "x.partial"
            ]
        );
    }

    #[test]
    fn a_stored_record_keeps_the_metrics_in_their_columns_order() {
        let r = ArmRecord {
            arm: 11,
            x0: vec![[0.5, 0.0, -1.0, 2.0].into(), [0.0; 4].into()],
            outcomes: vec![
                TrialOutcome::Done(TrialMetrics {
                    sup: [1.0, 2.0],
                    rms: [3.0, 4.0],
                    tail: [5.0, 6.0],
                    end: [7.0, 8.0],
                    t_track: 9.5,
                }),
                TrialOutcome::Diverged,
            ],
        };
        let s = StoredRecord::new(3, &r);
        assert_eq!((s.point, s.arm), (3, 11));
        assert_eq!(s.x0, [[0.5, 0.0, -1.0, 2.0], [0.0; 4]]);
        assert_eq!(s.outcomes, [Some(V), None]);
        let back = s.record();
        assert_eq!(
            (back.arm, &back.x0, &back.outcomes),
            (r.arm, &r.x0, &r.outcomes)
        );
    }
}
