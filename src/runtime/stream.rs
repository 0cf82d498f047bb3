//! Streaming a study to its directory: the engine runs chunk after chunk on this thread while a
//! writer thread encodes each finished chunk's rows and statistics state and commits them
//! (`output::store`). The stop flag (set by a signal, [`super::signals`], or by the caller)
//! abandons the batch in flight, leaves a manifest that says `"status": "interrupted"` and
//! returns [`Interrupted`] (exit code 130 on the command line). Resume skips the committed
//! chunks.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::Ordering;
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Mutex;

use crate::engine::progress::Progress;
use crate::engine::ArmRecord;
use crate::engine::Engine;
use crate::output::claim::Claim;
use crate::output::files;
use crate::output::rows::{self, RowsLayout};
use crate::output::store::{ChunkFault, ChunkState, RowsSeal, Seal, StoredRecord, StudyDir};
use crate::runtime::error::Interrupted;
use crate::runtime::shard::Shard;
use crate::runtime::signals::StopFlag;
use crate::setup::config::{ConfigError, Rows};
use crate::stats::state::{PointState, StatsMode};
use crate::study::chunks::{ChunkResult, WorkList};
use crate::study::manifest::{ChunksRecord, Manifest, ShardRecord, Status, Timings};
use std::ops::Range;

/// What a streamed study is.
pub struct Spec<'a> {
    pub work: WorkList<'a>,
    pub points: usize,
    pub mode: StatsMode,
    pub rows: Rows,
    pub layout: RowsLayout<'a>,
    /// The verify sample: (point, arm) pairs whose records are kept.
    pub sampled: BTreeSet<(usize, u64)>,
    /// The study's identity (resume and merge compare it) and the manifest's other fields.
    pub manifest: Manifest,
    /// The study's hash, sealed into every chunk ([`Identity::hash`](crate::study::manifest::Identity::hash));
    /// a chunk sealed with another is refused as foreign.
    pub study: u64,
    pub quiet: bool,
    /// The caller's view of the progress ([`Invocation::watch`](super::Invocation::watch)).
    pub watch: Option<std::sync::Arc<crate::engine::progress::Watch>>,
    pub label: &'static str,
    /// Shard I/N and its chunks, or `None` for the whole study.
    pub shard: Option<(Shard, Range<u64>)>,
    /// Arms the engine wants in flight: that many consecutive chunks go to it at once.
    pub batch_arms: u64,
    /// The directory `--resume` takes after an interruption, when not the study's own (a tune
    /// round's is the tune's `--out`).
    pub resume_dir: Option<std::path::PathBuf>,
    /// The directory is shared by every shard of the work (a sharded tune's round): the other
    /// shards' chunks are left alone, and this shard's manifest is `shard-I-of-N.json`.
    pub shared: bool,
    /// Stops the study when set.
    pub stop: StopFlag,
    /// The claim on the study's directory, told of every commit (the first one removes what
    /// `--force` set aside).
    pub claim: Option<&'a Claim>,
}

impl Spec<'_> {
    /// Where this study's (or shard's) manifest goes in `dir`.
    pub fn manifest_path(&self, dir: &StudyDir) -> std::path::PathBuf {
        match (&self.shard, self.shared) {
            (Some((sh, _)), true) => dir
                .root
                .join(format!("shard-{}-of-{}.json", sh.index, sh.count)),
            _ => dir.root.join("manifest.json"),
        }
    }

    /// The chunks this invocation runs: its shard's, or all.
    fn own_chunks(&self) -> Range<u64> {
        self.shard
            .as_ref()
            .map_or(0..self.work.chunks(), |(_, r)| r.clone())
    }

    /// The command that resumes this study after an interruption.
    pub fn resume_hint(&self, dir: &StudyDir) -> String {
        let shard = match (&self.shard, self.shared) {
            (Some((sh, _)), true) => format!(" --shard {}/{}", sh.index, sh.count),
            _ => String::new(),
        };
        format!(
            "ilcsweep {} --resume {}{shard}",
            self.label,
            self.resume_dir.as_deref().unwrap_or(&dir.root).display()
        )
    }
}

/// A streamed study's results: every point's merged state, the verify sample's records and the
/// engine's totals (over every chunk, resumed ones included).
pub struct Streamed {
    pub states: Vec<PointState>,
    pub sampled: Vec<Vec<ArmRecord>>,
    pub engine_seconds: f64,
    pub arm_steps: u64,
    pub chunks: u64,
    /// Chunks found committed when the run started (resume).
    pub resumed: u64,
    /// Every chunk's rows file as committed (assembly checks each against it).
    pub rows: BTreeMap<u64, RowsSeal>,
}

impl Streamed {
    fn new(spec: &Spec) -> Streamed {
        Streamed {
            states: (0..spec.points)
                .map(|p| PointState::new(spec.work.plan(p).trials, spec.mode))
                .collect(),
            sampled: vec![Vec::new(); spec.points],
            engine_seconds: 0.0,
            arm_steps: 0,
            chunks: spec.work.chunks(),
            resumed: 0,
            rows: BTreeMap::new(),
        }
    }

    fn absorb(&mut self, st: &ChunkState) {
        for (p, s) in &st.points {
            self.states[*p as usize].merge(s);
        }
        for r in &st.sampled {
            self.sampled[r.point as usize].push(r.record());
        }
        self.engine_seconds += st.engine_seconds;
        self.arm_steps += st.arm_steps;
        if let Some(r) = &st.seal.rows {
            self.rows.insert(st.index, r.clone());
        }
    }
}

/// The extension of the rows files, none for `--rows none`.
pub fn rows_ext(rows: Rows) -> Option<&'static str> {
    match rows {
        Rows::Csv => Some("csv"),
        Rows::Parquet => Some("parquet"),
        Rows::None => None,
    }
}

/// The manifest with `status` and the committed chunks.
fn manifest_with(spec: &Spec, status: Status, committed: &BTreeSet<u64>) -> Manifest {
    let mut m = spec.manifest.clone();
    m.status = Some(status);
    if let Some((sh, r)) = &spec.shard {
        m.shard = Some(ShardRecord {
            index: Some(sh.index),
            count: Some(sh.count),
            chunks: Some([r.start, r.end]),
            shards: None,
            merged: None,
        });
    }
    m.chunks = Some(ChunksRecord {
        total: spec.work.chunks(),
        committed: committed.len() as u64,
        chunk_units: spec.work.chunk_size(),
        units: spec.work.units(),
    });
    m
}

/// A chunk's state and rows from its records.
fn encode(spec: &Spec, r: &ChunkResult) -> anyhow::Result<(ChunkState, Option<Vec<u8>>)> {
    let mut points: BTreeMap<usize, PointState> = BTreeMap::new();
    let mut sampled = Vec::new();
    for (p, rec) in &r.records {
        let plan = spec.work.plan(*p);
        points
            .entry(*p)
            .or_insert_with(|| PointState::new(plan.trials, spec.mode))
            .add(rec, plan.sim.tol, plan.config.metrics.epsilon);
        if spec.sampled.contains(&(*p, rec.arm)) {
            sampled.push(StoredRecord::new(*p, rec));
        }
    }
    let rows = match spec.rows {
        Rows::Csv => Some(rows::csv_chunk(&r.records, spec.layout)?),
        Rows::Parquet => Some(rows::parquet_chunk(&r.records, spec.layout)?),
        Rows::None => None,
    };
    let count: usize = r.records.iter().map(|(_, rec)| rec.outcomes.len()).sum();
    if let (Rows::Parquet, Some(b)) = (spec.rows, &rows) {
        // Decoded once before it is committed: a chunk's rows are trusted from then on by
        // their checksum (resume and merge decode them again).
        let n = rows::parquet_rows(b)?;
        anyhow::ensure!(
            n == count as u64,
            "chunk {}: its Parquet rows decode to {n} rows, not {count}",
            r.index
        );
    }
    let seal = Seal {
        study: spec.study,
        rows: (rows_ext(spec.rows).zip(rows.as_deref()))
            .map(|(ext, b)| RowsSeal::of(ext, b, count as u64)),
    };
    let state = ChunkState {
        index: r.index,
        units: (r.units.start, r.units.end),
        points: points.into_iter().map(|(p, s)| (p as u64, s)).collect(),
        sampled,
        engine_seconds: r.engine_seconds,
        arm_steps: r.arm_steps,
        seal,
    };
    Ok((state, rows))
}

/// The writer thread: commits every chunk it receives and merges it into `acc`.
fn writer(
    spec: &Spec,
    dir: &StudyDir,
    rx: Receiver<ChunkResult>,
    committed: &Mutex<BTreeSet<u64>>,
    mut acc: Streamed,
) -> anyhow::Result<Streamed> {
    let ext = rows_ext(spec.rows);
    for r in rx {
        let (state, rows) = encode(spec, &r)?;
        drop(r);
        let mut c = committed.lock().expect("commit lock");
        dir.commit(ext.zip(rows.as_deref()), &state)?;
        c.insert(state.index);
        drop(c);
        if let Some(claim) = spec.claim {
            claim.committed();
        }
        acc.absorb(&state);
    }
    Ok(acc)
}

/// Loads the chunks committed in `dir` (resume), each verified ([`verified`]). A damaged
/// chunk, or one whose rows are missing, is removed and runs again (with a warning); a chunk
/// of another study is refused. In a shared directory only this shard's chunks are loaded (and
/// cleaned); the others' are theirs.
fn load_committed(
    spec: &Spec,
    dir: &StudyDir,
    acc: &mut Streamed,
) -> anyhow::Result<BTreeSet<u64>> {
    let own = spec.own_chunks();
    if spec.shared {
        dir.clean_partial_of(&own)?;
    } else {
        dir.clean_partial()?;
    }
    let mut committed = dir.committed()?;
    if spec.shared {
        committed.retain(|c| own.contains(c));
    }
    if let Some(c) = committed.iter().find(|c| !own.contains(c)) {
        anyhow::bail!(
            "--resume {}: chunk {c} is not this shard's",
            dir.root.display()
        );
    }
    // Every chunk is verified before any is removed: a foreign one refuses the resume with the
    // directory as it was.
    let mut good = BTreeSet::new();
    let mut bad = Vec::new();
    for &c in &committed {
        match verified(spec, dir, c) {
            Ok(st) => {
                acc.absorb(&st);
                good.insert(c);
            }
            Err(f @ ChunkFault::Foreign(..)) => {
                return Err(ConfigError::Usage(f.to_string()).into())
            }
            Err(f) => bad.push((c, f)),
        }
    }
    for (c, f) in bad {
        crate::engine::notes::note(&format!("warning: {f}; chunk {c} runs again"));
        dir.forget(c)?;
    }
    acc.resumed = good.len() as u64;
    Ok(good)
}

/// Committed chunk `c` of `dir`, verified as this study's: its checksums and seal
/// ([`StudyDir::verify`]), its units, and its rows counted against the arms and trials of
/// those units.
pub fn verified(spec: &Spec, dir: &StudyDir, c: u64) -> Result<ChunkState, ChunkFault> {
    let (st, _) = dir.verify(c, spec.study)?;
    let damaged = |why: String| ChunkFault::Damaged(dir.state_path(c), why);
    if c >= spec.work.chunks() {
        return Err(damaged(format!(
            "this study has chunks 0..{} only",
            spec.work.chunks()
        )));
    }
    let want = spec.work.chunk_units(c);
    if st.index != c || st.units != (want.start, want.end) {
        return Err(damaged(format!(
            "it holds units {}..{}, and this study's chunk {c} is units {}..{}",
            st.units.0, st.units.1, want.start, want.end
        )));
    }
    if let Some(r) = &st.seal.rows {
        let rows: u64 = (want.clone())
            .map(|u| spec.work.plan(spec.work.unit(u).0).trials as u64)
            .sum();
        if r.rows != rows {
            return Err(damaged(format!(
                "its rows file holds {} rows, and its units make {rows}",
                r.rows
            )));
        }
    }
    Ok(st)
}

/// Every chunk's results when every chunk of `spec` is committed in `dir` (by any shard), read
/// in chunk order and verified without writing anything; `None` while some are missing or
/// cannot be trusted (named in a warning: the resume of their study or shard runs them again).
/// A chunk of another study is refused.
pub fn load_complete(spec: &Spec, dir: &StudyDir) -> anyhow::Result<Option<Streamed>> {
    let committed = dir.committed()?;
    if (0..spec.work.chunks()).any(|c| !committed.contains(&c)) {
        return Ok(None);
    }
    let mut acc = Streamed::new(spec);
    for c in 0..spec.work.chunks() {
        match verified(spec, dir, c) {
            Ok(st) => acc.absorb(&st),
            Err(f @ ChunkFault::Foreign(..)) => {
                return Err(ConfigError::Usage(f.to_string()).into())
            }
            Err(f) => {
                crate::engine::notes::note(&format!(
                    "warning: {f}; chunk {c} runs again when its study or shard is resumed"
                ));
                return Ok(None);
            }
        }
    }
    acc.resumed = acc.chunks;
    Ok(Some(acc))
}

/// The chunks to run, as ranges of consecutive chunks of at most `per` chunks.
fn batches(todo: &[u64], per: u64) -> Vec<Range<u64>> {
    let mut out: Vec<Range<u64>> = Vec::new();
    for &c in todo {
        match out.last_mut() {
            Some(r) if r.end == c && r.end - r.start < per => r.end = c + 1,
            _ => out.push(c..c + 1),
        }
    }
    out
}

/// Runs every chunk of `spec` not yet committed in `dir` and returns the merged results (the
/// study's claim begins first: `--force` sets the old study aside there). When
/// `spec.stop` is set (a signal, or the caller), the engine's batch in flight is abandoned, the
/// chunks already handed to the writer are committed, the manifest says `interrupted`, and the
/// error is [`Interrupted`].
pub fn stream(
    engine: &mut dyn Engine,
    spec: &Spec,
    dir: &StudyDir,
    resume: bool,
) -> anyhow::Result<Streamed> {
    let mut acc = Streamed::new(spec);
    if let Some(claim) = spec.claim {
        claim.begin()?;
    }
    dir.create()?;
    let done_chunks = if resume {
        load_committed(spec, dir, &mut acc)?
    } else {
        BTreeSet::new()
    };
    let manifest = spec.manifest_path(dir);
    let running = manifest_with(spec, Status::Running, &done_chunks);
    files::write_json(&manifest, &running.to_value())?;
    let progress = progress_for(spec, acc.arm_steps);
    let todo: Vec<u64> = (spec.own_chunks())
        .filter(|c| !done_chunks.contains(c))
        .collect();
    let committed = Mutex::new(done_chunks);
    let stopped = || spec.stop.load(Ordering::Relaxed);
    let result = std::thread::scope(|s| {
        let (tx, rx) = sync_channel::<ChunkResult>(0);
        let w = s.spawn(|| writer(spec, dir, rx, &committed, acc));
        let mut run_err = None;
        'run: for cs in batches(&todo, (spec.batch_arms / spec.work.chunk_size()).max(1)) {
            if stopped() {
                break;
            }
            match spec.work.run_chunks(engine, cs, &progress) {
                // A batch the stop cut short is discarded.
                Ok(_) | Err(_) if progress.cancelled() => break,
                Ok(rs) => {
                    for r in rs {
                        if stopped() || tx.send(r).is_err() {
                            break 'run;
                        }
                    }
                }
                Err(e) => {
                    run_err = Some(e);
                    break;
                }
            }
        }
        drop(tx);
        let out = w
            .join()
            .unwrap_or_else(|_| Err(anyhow::anyhow!("the writer thread panicked")));
        match run_err {
            Some(e) => Err(e),
            None => out,
        }
    });
    progress.finish();
    let committed = committed.into_inner().unwrap_or_else(|e| e.into_inner());
    if stopped() {
        let m = manifest_with(spec, Status::Interrupted, &committed);
        files::write_json(&manifest, &m.to_value())?;
        return Err(Interrupted::Chunks {
            committed: committed.len() as u64,
            total: spec.work.chunks(),
            dir: dir.root.display().to_string(),
            hint: spec.resume_hint(dir),
        }
        .into());
    }
    result
}

/// The progress bar of a study: arm-steps over every chunk (the resumed ones done), arms when
/// every arm costs the same; it carries the stop flag to the engines.
fn progress_for(spec: &Spec, done: u64) -> Progress {
    let total: u64 = (0..spec.work.chunks())
        .map(|c| spec.work.chunk_steps(c))
        .sum();
    let mut progress = Progress::new(total, !spec.quiet, spec.label).with_stop(spec.stop.clone());
    let sizes: Vec<u64> = (0..spec.points)
        .map(|p| spec.work.plan(p).trials as u64 * spec.work.plan(p).sim.steps as u64)
        .collect();
    if sizes.iter().all(|s| *s == sizes[0]) {
        progress = progress.with_arm_size(sizes[0]);
    }
    progress.add(done);
    progress.with_watch(spec.watch.clone(), spec.label)
}

/// What [`run_streamed`] gives: a whole study's streamed results, or a shard's part,
/// committed for `merge`.
pub enum Ran {
    Whole(Streamed),
    Shard(ShardDone),
}

/// The part a run and a sweep share once the engine is open: streams `spec` (only the chunks
/// of `shard`, if given, in batches the engine fits) on `engine` into `dir`, and finishes a
/// shard's part.
pub fn run_streamed(
    engine: &mut dyn Engine,
    spec: &mut Spec,
    shard: Option<Shard>,
    dir: &StudyDir,
    resume: bool,
) -> anyhow::Result<Ran> {
    spec.shard = shard.map(|s| (s, spec.work.shard_chunks(s.index, s.count)));
    spec.batch_arms = crate::runtime::checks::batch_arms(engine);
    let res = stream(engine, spec, dir, resume)?;
    if spec.shard.is_some() {
        return Ok(Ran::Shard(finish_shard(spec, dir, &res, engine)?));
    }
    Ok(Ran::Whole(res))
}

/// After the last chunk, between the outputs: when the stop is set, records the interruption
/// (every chunk is committed; resume writes the outputs again) and returns [`Interrupted`].
pub fn check_stop(spec: &Spec, dir: &StudyDir) -> anyhow::Result<()> {
    if !spec.stop.load(Ordering::Relaxed) {
        return Ok(());
    }
    let m = manifest_with(spec, Status::Interrupted, &spec.own_chunks().collect());
    files::write_json(&spec.manifest_path(dir), &m.to_value())?;
    Err(Interrupted::Outputs {
        hint: spec.resume_hint(dir),
    }
    .into())
}

/// The manifest of a finished study or shard (status `complete`; a shard's also lists the
/// chunk ranges it holds, `coverage`); the caller adds its own keys and writes it.
pub fn finish_manifest(spec: &Spec) -> Manifest {
    let range = spec.own_chunks();
    let mut m = manifest_with(spec, Status::Complete, &range.clone().collect());
    if spec.shard.is_some() {
        m.coverage = Some(vec![[range.start, range.end]]);
    }
    m
}

/// A finished shard: its place and where its chunks are.
#[derive(Clone, Debug)]
pub struct ShardDone {
    pub shard: Shard,
    pub chunks: Range<u64>,
    pub total: u64,
    pub dir: std::path::PathBuf,
}

impl std::fmt::Display for ShardDone {
    fn fmt(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
        write!(
            f,
            "shard {}/{}: chunks {}..{} of {} committed in {}; `ilcsweep merge` the shards' directories",
            self.shard.index,
            self.shard.count,
            self.chunks.start,
            self.chunks.end,
            self.total,
            self.dir.display()
        )
    }
}

/// Finishes a shard: its manifest (complete, with its coverage and the engine's description);
/// its chunks' rows and states stay for `ilcsweep merge`.
pub fn finish_shard(
    spec: &Spec,
    dir: &StudyDir,
    res: &Streamed,
    engine: &dyn Engine,
) -> anyhow::Result<ShardDone> {
    let mut m = finish_manifest(spec);
    m.backend = Some(engine.backend());
    m.engine = Some(engine.describe());
    m.adapter = Some(engine.adapter_info());
    m.timings = Some(Timings {
        engine_s: Some(res.engine_seconds),
        arm_steps: Some(res.arm_steps),
        ..Timings::default()
    });
    files::write_json(&spec.manifest_path(dir), &m.to_value())?;
    let (sh, r) = spec.shard.as_ref().expect("a shard");
    Ok(ShardDone {
        shard: *sh,
        chunks: r.clone(),
        total: spec.work.chunks(),
        dir: dir.root.clone(),
    })
}
