//! Merging ([`merge`]): joins the shards of one study (or partial merges of them) into the
//! outputs of the unsharded run, byte for byte. The shards' chunk files (rows and statistics
//! states) are linked or copied into the output directory, never decoded; the summaries come
//! from the merged states: [`finish`] runs the recorded spec as a resume there, with the
//! shards' engine recorded and no arm run.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use crate::output::claim::Claim;
use crate::output::files;
use crate::output::store::{check_out, StudyDir};
use crate::runtime::run_study::{self, RunOutcome};
use crate::runtime::sweep_study::{self, SweepOutcome};
use crate::runtime::{guard, Invocation};
use crate::setup::config::ConfigError;
use crate::study::manifest::{Manifest, ShardRecord, Status};
use crate::study::spec::StudySpec;

/// One input: its manifest and the chunk ranges it holds.
struct Piece {
    dir: PathBuf,
    manifest: Manifest,
    coverage: Vec<(u64, u64)>,
}

/// What a merge did.
pub enum MergeOutcome {
    /// Some shards are missing: a partial merge that a later merge completes.
    Partial {
        pieces: usize,
        held: usize,
        total: u64,
    },
    /// Every chunk was gathered, and [`finish`] wrote the outputs.
    Whole(Finished),
}

/// The finished study of a whole merge.
pub enum Finished {
    Run(RunOutcome),
    Sweep(SweepOutcome),
}

fn usage(msg: String) -> anyhow::Error {
    ConfigError::Usage(msg).into()
}

fn read_piece(dir: &Path) -> anyhow::Result<Piece> {
    let manifest = Manifest::read(dir, &format!("merge: {}", dir.display()), "not a shard")?;
    let num = |f: fn(&ShardRecord) -> Option<u64>| {
        (manifest.shard.as_ref().and_then(f)).map_or("?".into(), |i| i.to_string())
    };
    let name = format!(
        "{} (shard {}/{})",
        dir.display(),
        num(|s| s.index),
        num(|s| s.count)
    );
    if manifest.status != Some(Status::Complete) {
        let cmd = if manifest.command.is_empty() {
            "run"
        } else {
            &manifest.command
        };
        let status = manifest
            .status
            .map_or("null".into(), |s| format!("\"{}\"", s.name()));
        return Err(usage(format!(
            "merge: {name} is not finished (status {status}); `ilcsweep {cmd} --resume {}` finishes it",
            dir.display()
        )));
    }
    let coverage: Vec<(u64, u64)> = (manifest.coverage.as_ref())
        .ok_or_else(|| {
            usage(format!(
                "merge: {} is a whole study, not a shard: nothing to merge",
                dir.display()
            ))
        })?
        .iter()
        .map(|r| (r[0], r[1]))
        .collect();
    Ok(Piece {
        dir: dir.to_path_buf(),
        manifest,
        coverage,
    })
}

/// Ranges of `0..total` that no piece holds.
fn missing(mut held: Vec<(u64, u64)>, total: u64) -> Vec<(u64, u64)> {
    held.sort();
    let mut out = Vec::new();
    let mut at = 0;
    for (a, b) in held {
        if a > at {
            out.push((at, a));
        }
        at = at.max(b);
    }
    if at < total {
        out.push((at, total));
    }
    out
}

/// Refuses pieces of different studies, or that overlap; returns every chunk held.
fn check_pieces(pieces: &[Piece]) -> anyhow::Result<BTreeSet<u64>> {
    let first = &pieces[0];
    for p in &pieces[1..] {
        let (a, b) = (
            first.manifest.identity(&first.dir.display().to_string())?,
            p.manifest.identity(&p.dir.display().to_string())?,
        );
        if let Some((key, x, y)) = a.first_difference(b) {
            return Err(usage(format!(
                "merge: {} is not a shard of the study in {}: `{key}` is {y} there and {x} in {}",
                p.dir.display(),
                first.dir.display(),
                first.dir.display()
            )));
        }
    }
    let mut held = BTreeSet::new();
    for p in pieces {
        for &(a, b) in &p.coverage {
            for c in a..b {
                if !held.insert(c) {
                    let other = pieces.iter().find(|q| {
                        q.dir != p.dir && q.coverage.iter().any(|r| (r.0..r.1).contains(&c))
                    });
                    return Err(usage(format!(
                        "merge: {} and {} both hold chunk {c}: the shards overlap",
                        p.dir.display(),
                        other.map_or(p.dir.display().to_string(), |o| o.dir.display().to_string())
                    )));
                }
            }
        }
    }
    Ok(held)
}

/// Verifies every chunk the pieces hold as a chunk of the study of hash `study`, before
/// anything is written: a damaged or foreign one is refused, naming its file.
fn verify_pieces(pieces: &[Piece], study: u64) -> anyhow::Result<()> {
    for p in pieces {
        let from = StudyDir::new(&p.dir);
        for &(x, y) in &p.coverage {
            for c in x..y {
                from.verify(c, study)
                    .map_err(|f| usage(format!("merge: {f}")))?;
            }
        }
    }
    Ok(())
}

/// Links (or copies) chunk `c`'s files from `from` into `to`.
fn bring(from: &StudyDir, to: &StudyDir, c: u64, rows_ext: Option<&str>) -> anyhow::Result<()> {
    let name = |d: &StudyDir, ext: &str| d.chunks_dir().join(format!("{c:06}.{ext}"));
    let mut names = vec!["state".to_string()];
    names.extend(rows_ext.map(|e| format!("rows.{e}")));
    for n in names {
        let (src, dst) = (name(from, &n), name(to, &n));
        if std::fs::hard_link(&src, &dst).is_err() {
            std::fs::copy(&src, &dst)
                .map_err(|e| anyhow::anyhow!("merge: cannot copy {} ({e})", src.display()))?;
        }
    }
    Ok(())
}

/// Checks the pieces `dirs` and `inv.out` (apart from every piece), gathers their chunks into
/// `inv.out` and, for a whole merge, finishes the study there ([`finish`]). The directory is
/// claimed around it all ([`guard`]): a merge that fails leaves no `--out` (and puts back what
/// `--force` set aside).
pub fn merge(dirs: &[PathBuf], inv: &Invocation, partial: bool) -> anyhow::Result<MergeOutcome> {
    check_apart(dirs, &inv.out)?;
    let claim = guard::open(inv, guard::Study::Merge)?;
    let r = merge_claimed(dirs, inv, partial, &claim);
    guard::close(claim, r)
}

fn merge_claimed(
    dirs: &[PathBuf],
    inv: &Invocation,
    partial: bool,
    claim: &Claim,
) -> anyhow::Result<MergeOutcome> {
    let out = inv.out.as_path();
    let pieces = (dirs.iter())
        .map(|d| read_piece(d))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let held = check_pieces(&pieces)?;
    let first = &pieces[0].manifest;
    let total = first.chunks.map_or(0, |c| c.total);
    let gaps = missing(
        pieces.iter().flat_map(|p| p.coverage.clone()).collect(),
        total,
    );
    if !gaps.is_empty() && !partial {
        return Err(missing_shards(&pieces, &gaps, total));
    }
    verify_pieces(&pieces, first.identity("merge")?.hash())?;
    check_out(out, inv.force)?;
    guard::begin(claim, inv)?;
    let to = StudyDir::new(out);
    to.create()?;
    let ext =
        crate::runtime::stream::rows_ext(first.rows.unwrap_or(crate::setup::config::Rows::None));
    for p in &pieces {
        let from = StudyDir::new(&p.dir);
        for &(x, y) in &p.coverage {
            for c in x..y {
                bring(&from, &to, c, ext)?;
            }
        }
    }
    let mut m = first.clone();
    m.coverage = Some(runs(&held).into_iter().map(|(x, y)| [x, y]).collect());
    let shards = shards_held(&pieces);
    m.shard = Some(ShardRecord {
        count: shards.as_ref().map(|s| s.0),
        shards: shards.map(|s| s.1.into_iter().collect()),
        merged: Some(dirs.iter().map(|d| d.display().to_string()).collect()),
        ..ShardRecord::default()
    });
    if let Some(c) = &mut m.chunks {
        c.committed = held.len() as u64;
    }
    if partial && !gaps.is_empty() {
        m.status = Some(Status::Complete);
        files::write_json(&out.join("manifest.json"), &m.to_value())?;
        return Ok(MergeOutcome::Partial {
            pieces: pieces.len(),
            held: held.len(),
            total,
        });
    }
    // The whole study: finished as a resume of the recorded spec, in `out`.
    m.status = Some(Status::Merging);
    m.shard = None;
    m.coverage = None;
    files::write_json(&out.join("manifest.json"), &m.to_value())?;
    Ok(MergeOutcome::Whole(finish(&m, inv)?))
}

/// The shard count the pieces share and the shards they hold (a shard its own, a partial merge
/// those it records); `None` when a piece does not say or their counts differ.
fn shards_held(pieces: &[Piece]) -> Option<(u64, BTreeSet<u64>)> {
    let mut count = None;
    let mut held = BTreeSet::new();
    for p in pieces {
        let s = p.manifest.shard.as_ref()?;
        let n = s.count?;
        if count.is_some_and(|c| c != n) {
            return None;
        }
        count = Some(n);
        match (s.index, &s.shards) {
            (Some(i), _) => {
                held.insert(i);
            }
            (None, Some(list)) => held.extend(list),
            (None, None) => return None,
        }
    }
    Some((count?, held))
}

/// The refusal of a merge whose pieces leave the chunks `gaps` of `total` missing: the ranges,
/// and the shards not given when the pieces say which they hold.
fn missing_shards(pieces: &[Piece], gaps: &[(u64, u64)], total: u64) -> anyhow::Error {
    let list: Vec<String> = gaps.iter().map(|(x, y)| format!("{x}..{y}")).collect();
    let absent: Vec<String> = shards_held(pieces).map_or_else(Vec::new, |(n, held)| {
        (1..=n)
            .filter(|i| !held.contains(i))
            .map(|i| format!("{i}/{n}"))
            .collect()
    });
    let which = match absent.is_empty() {
        false => format!("shards {} not given", absent.join(", ")),
        true => "add the missing shards' directories".into(),
    };
    usage(format!(
        "merge: chunks {} of {total} are missing ({which}; or --partial for a partial merge)",
        list.join(", ")
    ))
}

/// `p` made absolute with its symbolic links resolved, as far as it exists.
fn absolute(p: &Path) -> PathBuf {
    let mut head = std::env::current_dir().unwrap_or_default().join(p);
    let mut tail = Vec::new();
    loop {
        if let Ok(mut c) = head.canonicalize() {
            c.extend(tail.iter().rev());
            return c;
        }
        match (head.parent(), head.file_name()) {
            (Some(parent), Some(name)) => {
                tail.push(name.to_owned());
                head = parent.to_path_buf();
            }
            _ => return p.to_path_buf(),
        }
    }
}

/// Refuses an `--out` that is one of the pieces, inside one, or holds one (before anything is
/// touched).
fn check_apart(dirs: &[PathBuf], out: &Path) -> anyhow::Result<()> {
    let o = absolute(out);
    for d in dirs {
        let i = absolute(d);
        let how = if o == i {
            "is"
        } else if o.starts_with(&i) {
            "is inside"
        } else if i.starts_with(&o) {
            "holds"
        } else {
            continue;
        };
        return Err(usage(format!(
            "merge --out {}: it {how} the input {}; give an --out apart from the pieces",
            out.display(),
            d.display()
        )));
    }
    Ok(())
}

/// Finishes a whole merge: the recorded spec of `m`, resumed in `inv.out` with the engine the
/// shards recorded (every chunk is committed: no arm runs).
pub fn finish(m: &Manifest, inv: &Invocation) -> anyhow::Result<Finished> {
    let inv = Invocation {
        resume: true,
        shard: None,
        recorded_engine: Some((
            m.backend.unwrap_or(crate::engine::EngineKind::Cpu),
            m.engine.clone().unwrap_or_default(),
        )),
        ..inv.clone()
    };
    match &m.spec {
        Some(StudySpec::Run(s)) => Ok(Finished::Run(run_study::run(s, &inv)?)),
        Some(StudySpec::Sweep(s)) => Ok(Finished::Sweep(sweep_study::sweep(s, &inv)?)),
        _ => Err(usage(format!(
            "merge: the shards' manifest records no run or sweep spec (command `{}`)",
            m.command
        ))),
    }
}

/// Maximal runs of consecutive chunks, as ranges.
fn runs(held: &BTreeSet<u64>) -> Vec<(u64, u64)> {
    let mut out: Vec<(u64, u64)> = Vec::new();
    for &c in held {
        match out.last_mut() {
            Some(r) if r.1 == c => r.1 = c + 1,
            _ => out.push((c, c + 1)),
        }
    }
    out
}
