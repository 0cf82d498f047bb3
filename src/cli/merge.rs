//! `ilcsweep merge DIR... --out DIR`: joins the shards of one study (or partial merges of them)
//! into the outputs of the unsharded run, byte for byte. The shards' chunk files (rows and
//! statistics states) are linked or copied into `--out`, never decoded; the summaries come
//! from the merged states; the command is finished as a resume of the recorded one, with the
//! shards' engine recorded and no arm run.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};

use clap::Args;
use serde_json::{json, Value};

use crate::cli::study::first_difference;
use crate::output::files;
use crate::output::store::{check_out, StudyDir};
use crate::setup::config::ConfigError;

/// Options of `merge`.
#[derive(Args, Debug)]
pub struct MergeArgs {
    /// The shards' directories (or partial merges of them), in any order.
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Output directory.
    #[arg(long)]
    pub out: PathBuf,
    /// Writes a partial merge (some shards missing) that a later merge completes.
    #[arg(long)]
    pub partial: bool,
    /// Replaces what an earlier run wrote in --out.
    #[arg(long)]
    pub force: bool,
    /// No progress bar.
    #[arg(long, short)]
    pub quiet: bool,
}

/// One input: its manifest and the chunk ranges it holds.
struct Piece {
    dir: PathBuf,
    manifest: Value,
    coverage: Vec<(u64, u64)>,
}

fn usage(msg: String) -> anyhow::Error {
    ConfigError::Usage(msg).into()
}

fn read_piece(dir: &Path) -> anyhow::Result<Piece> {
    let text = std::fs::read_to_string(dir.join("manifest.json")).map_err(|_| {
        usage(format!(
            "merge: {}: no manifest.json (not a shard)",
            dir.display()
        ))
    })?;
    let manifest: Value = serde_json::from_str(&text).map_err(|e| {
        usage(format!(
            "merge: {}: manifest.json is damaged ({e})",
            dir.display()
        ))
    })?;
    let shard = &manifest["shard"];
    let name = format!(
        "{} (shard {}/{})",
        dir.display(),
        shard["index"]
            .as_u64()
            .map_or("?".into(), |i| i.to_string()),
        shard["count"]
            .as_u64()
            .map_or("?".into(), |i| i.to_string())
    );
    if manifest["status"] != "complete" {
        let cmd = manifest["command"].as_str().unwrap_or("run");
        return Err(usage(format!(
            "merge: {name} is not finished (status {}); `ilcsweep {cmd} --resume {}` finishes it",
            manifest["status"],
            dir.display()
        )));
    }
    let coverage: Vec<(u64, u64)> = manifest["coverage"]
        .as_array()
        .ok_or_else(|| {
            usage(format!(
                "merge: {} is a whole study, not a shard: nothing to merge",
                dir.display()
            ))
        })?
        .iter()
        .filter_map(|r| Some((r[0].as_u64()?, r[1].as_u64()?)))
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
        let (a, b) = (&first.manifest["identity"], &p.manifest["identity"]);
        if let Some((key, x, y)) = first_difference(a, b, "") {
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

/// `ilcsweep merge`: checks, gathers the chunks into `--out`, then finishes the study there.
/// Returns the command to finish it with (the recorded one, resuming `--out`), or `None` for a
/// partial merge.
pub fn cmd_merge(a: &MergeArgs) -> anyhow::Result<Option<(Value, PathBuf)>> {
    let pieces = a
        .dirs
        .iter()
        .map(|d| read_piece(d))
        .collect::<anyhow::Result<Vec<_>>>()?;
    let held = check_pieces(&pieces)?;
    let first = &pieces[0].manifest;
    let total = first["chunks"]["total"].as_u64().unwrap_or(0);
    let count = first["shard"]["count"].as_u64().unwrap_or(1);
    let gaps = missing(
        pieces.iter().flat_map(|p| p.coverage.clone()).collect(),
        total,
    );
    if !gaps.is_empty() && !a.partial {
        let list: Vec<String> = gaps.iter().map(|(x, y)| format!("{x}..{y}")).collect();
        let given: BTreeSet<u64> = pieces
            .iter()
            .filter_map(|p| p.manifest["shard"]["index"].as_u64())
            .collect();
        let absent: Vec<String> = (1..=count)
            .filter(|i| !given.contains(i))
            .map(|i| format!("{i}/{count}"))
            .collect();
        let which = if given.len() == pieces.len() {
            format!("shards {} not given", absent.join(", "))
        } else {
            "add the missing shards' directories".into()
        };
        return Err(usage(format!(
            "merge: chunks {} of {total} are missing ({which}; or --partial for a partial merge)",
            list.join(", ")
        )));
    }
    check_out(&a.out, a.force)?;
    let out = StudyDir::new(&a.out);
    out.create()?;
    let ext = match first["rows"].as_str() {
        Some("csv") => Some("csv"),
        Some("parquet") => Some("parquet"),
        _ => None,
    };
    for p in &pieces {
        let from = StudyDir::new(&p.dir);
        for &(x, y) in &p.coverage {
            for c in x..y {
                bring(&from, &out, c, ext)?;
            }
        }
    }
    let mut m = first.clone();
    let coverage: Vec<Value> = runs(&held)
        .into_iter()
        .map(|(x, y)| json!([x, y]))
        .collect();
    m["coverage"] = json!(coverage);
    m["shard"] =
        json!({"merged": a.dirs.iter().map(|d| d.display().to_string()).collect::<Vec<_>>()});
    m["chunks"]["committed"] = json!(held.len());
    if a.partial && !gaps.is_empty() {
        m["status"] = json!("complete");
        files::write_json(&a.out.join("manifest.json"), &m)?;
        println!(
            "partial merge of {} pieces: {} of {total} chunks in {}; merge it with the rest later",
            pieces.len(),
            held.len(),
            a.out.display()
        );
        return Ok(None);
    }
    // The whole study: finished as a resume of the recorded command, in --out.
    m["status"] = json!("merging");
    m.as_object_mut().map(|o| o.remove("shard"));
    m.as_object_mut().map(|o| o.remove("coverage"));
    files::write_json(&a.out.join("manifest.json"), &m)?;
    Ok(Some((m, a.out.clone())))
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
