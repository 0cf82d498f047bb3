//! Streaming a study to its directory: the engine runs chunk after chunk on this thread while a
//! writer thread encodes each finished chunk's rows and statistics state and commits them
//! (`output::store`); a watcher thread turns SIGINT or SIGTERM into a manifest that says
//! `"status": "interrupted"` and exit code 130. Resume skips the committed chunks.

use std::collections::{BTreeMap, BTreeSet};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex};
use std::time::Duration;

use serde_json::{json, Value};

use crate::cli::study::Shard;
use crate::engine::progress::Progress;
use crate::engine::ArmRecord;
use crate::engine::Engine;
use crate::output::files;
use crate::output::rows::{self, RowsLayout};
use crate::output::store::{ChunkState, StoredRecord, StudyDir};
use crate::setup::config::Rows;
use crate::stats::state::{PointState, StatsMode};
use crate::study::chunks::{ChunkResult, WorkList};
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
    pub manifest: serde_json::Map<String, Value>,
    pub quiet: bool,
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
    fn resume_hint(&self, dir: &StudyDir) -> String {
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
fn manifest_with(spec: &Spec, status: &str, committed: &BTreeSet<u64>) -> Value {
    let mut m = spec.manifest.clone();
    m.insert("status".into(), json!(status));
    if let Some((sh, r)) = &spec.shard {
        m.insert(
            "shard".into(),
            json!({"index": sh.index, "count": sh.count, "chunks": [r.start, r.end]}),
        );
    }
    m.insert(
        "chunks".into(),
        json!({
            "total": spec.work.chunks(),
            "committed": committed.len(),
            "chunk_units": spec.work.chunk_size(),
            "units": spec.work.units(),
        }),
    );
    Value::Object(m)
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
    let state = ChunkState {
        index: r.index,
        units: (r.units.start, r.units.end),
        points: points.into_iter().map(|(p, s)| (p as u64, s)).collect(),
        sampled,
        engine_seconds: r.engine_seconds,
        arm_steps: r.arm_steps,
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
        acc.absorb(&state);
    }
    Ok(acc)
}

/// The flag SIGINT and SIGTERM set (registered once per process).
fn stop_flag() -> anyhow::Result<Arc<AtomicBool>> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    static FLAG: std::sync::OnceLock<Arc<AtomicBool>> = std::sync::OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let flag = Arc::new(AtomicBool::new(false));
    for sig in [SIGINT, SIGTERM] {
        // A second signal while the first is handled ends the process at once.
        signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone())?;
        signal_hook::flag::register(sig, flag.clone())?;
    }
    Ok(FLAG.get_or_init(|| flag).clone())
}

/// The watcher: on a signal, waits for the commit in progress, records the interruption and
/// exits with code 130 (the chunk in flight on the engine is abandoned).
fn watch(
    spec: &Spec,
    dir: &StudyDir,
    stop: &AtomicBool,
    done: &AtomicBool,
    committed: &Mutex<BTreeSet<u64>>,
    progress: &Progress,
) {
    while !done.load(Ordering::Relaxed) {
        if stop.load(Ordering::Relaxed) {
            let c = committed.lock().unwrap_or_else(|e| e.into_inner());
            progress.finish();
            let m = manifest_with(spec, "interrupted", &c);
            let _ = files::write_json(&spec.manifest_path(dir), &m);
            eprintln!(
                "interrupted: {} of {} chunks are committed in {}; `{}` finishes the work",
                c.len(),
                spec.work.chunks(),
                dir.root.display(),
                spec.resume_hint(dir)
            );
            std::process::exit(130);
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Loads the chunks committed in `dir` (resume), checking that they are this study's. In a
/// shared directory only this shard's chunks are loaded (and cleaned); the others' are theirs.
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
    for &c in &committed {
        let st = dir.load(c)?;
        check_chunk(spec, dir, c, &st)?;
        if !own.contains(&c) {
            anyhow::bail!(
                "--resume {}: chunk {c} is not this shard's",
                dir.root.display()
            );
        }
        acc.absorb(&st);
    }
    acc.resumed = committed.len() as u64;
    Ok(committed)
}

/// Refuses a committed chunk that is not this study's chunk `c`.
fn check_chunk(spec: &Spec, dir: &StudyDir, c: u64, st: &ChunkState) -> anyhow::Result<()> {
    let want = spec.work.chunk_units(c);
    if c >= spec.work.chunks() || st.units != (want.start, want.end) {
        anyhow::bail!(
            "--resume {}: chunk {c} holds units {}..{}, not this study's",
            dir.root.display(),
            st.units.0,
            st.units.1
        );
    }
    Ok(())
}

/// Every chunk's results when every chunk of `spec` is committed in `dir` (by any shard), read
/// in chunk order without writing anything; `None` while some are missing.
pub fn load_complete(spec: &Spec, dir: &StudyDir) -> anyhow::Result<Option<Streamed>> {
    let committed = dir.committed()?;
    if (0..spec.work.chunks()).any(|c| !committed.contains(&c)) {
        return Ok(None);
    }
    let mut acc = Streamed::new(spec);
    for c in 0..spec.work.chunks() {
        let st = dir.load(c)?;
        check_chunk(spec, dir, c, &st)?;
        acc.absorb(&st);
    }
    acc.resumed = acc.chunks;
    Ok(Some(acc))
}

/// Sets the flag when dropped.
struct SetOnDrop<'a>(&'a AtomicBool);

impl Drop for SetOnDrop<'_> {
    fn drop(&mut self) {
        self.0.store(true, Ordering::Relaxed);
    }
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

/// Runs every chunk of `spec` not yet committed in `dir` and returns the merged results.
pub fn stream(
    engine: &mut dyn Engine,
    spec: &Spec,
    dir: &StudyDir,
    resume: bool,
) -> anyhow::Result<Streamed> {
    let mut acc = Streamed::new(spec);
    dir.create()?;
    let done_chunks = if resume {
        load_committed(spec, dir, &mut acc)?
    } else {
        BTreeSet::new()
    };
    let manifest = spec.manifest_path(dir);
    files::write_json(&manifest, &manifest_with(spec, "running", &done_chunks))?;
    let total: u64 = (0..spec.work.chunks())
        .map(|c| spec.work.chunk_steps(c))
        .sum();
    let mut progress = Progress::new(total, !spec.quiet, spec.label);
    // Arms done on the bar when every arm costs the same.
    let sizes: Vec<u64> = (0..spec.points)
        .map(|p| spec.work.plan(p).trials as u64 * spec.work.plan(p).sim.steps as u64)
        .collect();
    if sizes.iter().all(|s| *s == sizes[0]) {
        progress = progress.with_arm_size(sizes[0]);
    }
    progress.add(acc.arm_steps);
    let todo: Vec<u64> = (spec.own_chunks())
        .filter(|c| !done_chunks.contains(c))
        .collect();
    let committed = Mutex::new(done_chunks);
    let stop = stop_flag()?;
    let done = AtomicBool::new(false);
    let result = std::thread::scope(|s| {
        // Stops the watcher however this closure ends (a panic included: the scope waits for
        // its threads, and a watcher left running would hang the process).
        let _stop_watcher = SetOnDrop(&done);
        let (tx, rx) = sync_channel::<ChunkResult>(0);
        let w = s.spawn(|| writer(spec, dir, rx, &committed, acc));
        s.spawn(|| watch(spec, dir, &stop, &done, &committed, &progress));
        let mut run_err = None;
        'run: for cs in batches(&todo, (spec.batch_arms / spec.work.chunk_size()).max(1)) {
            match spec.work.run_chunks(engine, cs, &progress) {
                Ok(rs) => {
                    for r in rs {
                        if tx.send(r).is_err() {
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
        // Keep watching for a signal until every chunk is committed; then stop the watcher.
        done.store(true, Ordering::Relaxed);
        match run_err {
            Some(e) => Err(e),
            None => out,
        }
    });
    progress.finish();
    if result.is_ok() {
        watch_outputs(spec, dir, &committed.into_inner().unwrap_or_default(), stop);
    }
    result
}

static OUTPUTS_DONE: AtomicBool = AtomicBool::new(false);

/// After the last chunk: a signal while the outputs are written (or verified) still stops the
/// command within moments, with exit code 130 and a manifest that resume accepts (every chunk
/// is committed; resume writes the outputs again).
fn watch_outputs(spec: &Spec, dir: &StudyDir, committed: &BTreeSet<u64>, stop: Arc<AtomicBool>) {
    let m = manifest_with(spec, "interrupted", committed);
    let path = spec.manifest_path(dir);
    let hint = format!(
        "interrupted while writing the outputs; `{}` writes them",
        spec.resume_hint(dir)
    );
    OUTPUTS_DONE.store(false, Ordering::SeqCst);
    std::thread::spawn(move || loop {
        if OUTPUTS_DONE.load(Ordering::SeqCst) {
            return;
        }
        if stop.load(Ordering::Relaxed) {
            let _ = files::write_json(&path, &m);
            eprintln!("{hint}");
            std::process::exit(130);
        }
        std::thread::sleep(Duration::from_millis(20));
    });
}

/// The manifest of a finished study or shard (status `complete`; a shard's also lists the
/// chunk ranges it holds, `coverage`).
pub fn finish_manifest(spec: &Spec, extra: serde_json::Map<String, Value>) -> Value {
    // From here on a signal no longer rewrites the manifest (the outputs are written).
    OUTPUTS_DONE.store(true, Ordering::SeqCst);
    let range = spec.own_chunks();
    let mut m = manifest_with(spec, "complete", &range.clone().collect());
    if let Value::Object(o) = &mut m {
        if spec.shard.is_some() {
            o.insert("coverage".into(), json!([[range.start, range.end]]));
        }
        o.extend(extra);
    }
    m
}

/// Finishes a shard: its manifest (complete, with its coverage and the engine's description);
/// its chunks' rows and states stay for `ilcsweep merge`.
pub fn finish_shard(
    spec: &Spec,
    dir: &StudyDir,
    res: &Streamed,
    engine: &dyn Engine,
) -> anyhow::Result<()> {
    let mut extra = serde_json::Map::new();
    extra.insert("backend".into(), json!(engine.backend()));
    extra.insert("engine".into(), json!(engine.describe()));
    extra.insert("adapter".into(), json!(engine.adapter_info()));
    extra.insert(
        "timings".into(),
        json!({"engine_s": res.engine_seconds, "arm_steps": res.arm_steps}),
    );
    files::write_json(&spec.manifest_path(dir), &finish_manifest(spec, extra))?;
    let (sh, r) = spec.shard.as_ref().expect("a shard");
    println!(
        "shard {}/{}: chunks {}..{} of {} committed in {}; `ilcsweep merge` the shards' directories",
        sh.index,
        sh.count,
        r.start,
        r.end,
        spec.work.chunks(),
        dir.root.display()
    );
    Ok(())
}
