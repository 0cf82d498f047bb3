//! Damaged, foreign and missing chunks (issue 24, item 1 and 4): each case gives either the
//! result of the undamaged study, byte for byte, or a one-line refusal that names the file, with
//! nothing lost. The chunk files are damaged the ways a disk, a copy or an editor damages them:
//! truncated, emptied, one digit changed, one bit flipped (in each file kind), deleted, copied in
//! from another study; the manifest edited consistently, or rewritten by a JSON tool.

use std::path::{Path, PathBuf};
use std::process::Output;

use crate::common::{bin, interrupt, manifest, ok, resume, same_files, snapshot};

/// A run of 30 chunks of 8 arms (CPU engine, 3 trials, T = 2 s), with `extra` flags.
fn args(extra: &[&str]) -> Vec<String> {
    args_of("240", extra)
}

/// [`args`] with `arms` arms.
fn args_of(arms: &str, extra: &[&str]) -> Vec<String> {
    [
        "run",
        "--arms",
        arms,
        "--trials",
        "3",
        "--set",
        "sim.t_end=2",
        "--chunk",
        "8",
        "--backend",
        "cpu",
        "-q",
    ]
    .iter()
    .chain(extra)
    .map(|s| s.to_string())
    .collect()
}

const CSV_FILES: [&str; 3] = ["trials.csv", "summary.csv", "summary.json"];
const PARQUET_FILES: [&str; 3] = ["trials.parquet", "summary.csv", "summary.json"];

/// The chunk files of `dir` whose names end with `suffix`, sorted.
fn chunk_files(dir: &Path, suffix: &str) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir.join("chunks"))
        .map(|d| d.flatten().map(|e| e.path()).collect())
        .unwrap_or_default();
    v.retain(|p| p.to_string_lossy().ends_with(suffix));
    v.sort();
    v
}

/// Runs `args` into `out` and stops it with SIGINT once `chunks` chunks are committed; asserts
/// exit 130 and a manifest that says so.
fn interrupted(args: &[String], out: &Path, chunks: usize) {
    let (code, _) = interrupt(args, out, chunks, "-INT");
    assert_eq!(code, Some(130));
    assert_eq!(manifest(out)["status"], "interrupted");
}

fn stderr(o: &Output) -> String {
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Asserts a refusal: exit code `code`, one line on stderr naming `file`.
fn refused(o: &Output, code: i32, file: &Path) -> String {
    let err = stderr(o);
    assert_eq!(o.status.code(), Some(code), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    let name = file.file_name().unwrap().to_string_lossy();
    assert!(err.contains(name.as_ref()), "{err:?} does not name {name}");
    assert!(!err.contains("panicked"), "{err}");
    err
}

fn flip_bit(p: &Path, at: usize) {
    let mut b = std::fs::read(p).unwrap();
    let i = at.min(b.len() - 1);
    b[i] ^= 0x04;
    std::fs::write(p, b).unwrap();
}

/// One digit of the first data line of a CSV rows file changed (5 ↔ 6, or the first digit
/// that is neither raised by one).
fn change_digit(p: &Path) {
    let mut b = std::fs::read(p).unwrap();
    let i = b
        .iter()
        .position(|c| c.is_ascii_digit() && *c != b'9')
        .unwrap();
    b[i] += 1;
    std::fs::write(p, b).unwrap();
}

/// Each way of damaging a CSV chunk of an interrupted run: the resume warns, naming the file,
/// runs the chunk again, and ends byte-identical to the undamaged run.
#[test]
fn a_damaged_csv_chunk_is_named_and_run_again() {
    let d = tempfile::tempdir().unwrap();
    let a = args(&[]);
    let full = d.path().join("full");
    ok(&a, &[], &full);
    type Damage = fn(&Path, &Path);
    let cases: [(&str, Damage); 6] = [
        ("truncated rows", |rows, _| {
            let b = std::fs::read(rows).unwrap();
            std::fs::write(rows, &b[..b.len() * 2 / 3]).unwrap();
        }),
        ("empty rows", |rows, _| std::fs::write(rows, b"").unwrap()),
        ("one digit changed", |rows, _| change_digit(rows)),
        ("rows deleted", |rows, _| {
            std::fs::remove_file(rows).unwrap()
        }),
        ("a bit of the state flipped", |_, state| {
            let n = std::fs::metadata(state).unwrap().len() as usize;
            flip_bit(state, n / 2)
        }),
        ("the state truncated", |_, state| {
            let b = std::fs::read(state).unwrap();
            std::fs::write(state, &b[..b.len() - 3]).unwrap();
        }),
    ];
    for (i, (what, damage)) in cases.into_iter().enumerate() {
        let out = d.path().join(format!("case{i}"));
        interrupted(&a, &out, 4);
        let rows = chunk_files(&out, ".rows.csv")[1].clone();
        let state = chunk_files(&out, ".state")[1].clone();
        damage(&rows, &state);
        let o = resume("run", &out);
        let err = stderr(&o);
        assert!(o.status.success(), "{what}: {err}");
        let named = if what.contains("state") {
            &state
        } else {
            &rows
        };
        let name = named.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            err.contains("warning:") && err.contains(&name) && err.contains("runs again"),
            "{what}: the warning does not name {name}: {err}"
        );
        same_files(&full, &out, &CSV_FILES);
        assert_eq!(manifest(&out)["status"], "complete", "{what}");
    }
}

/// A flipped bit in a Parquet chunk (which the final file copies without re-encoding) is caught
/// and the chunk run again.
#[test]
fn a_flipped_bit_in_a_parquet_chunk_is_caught() {
    let d = tempfile::tempdir().unwrap();
    let a = args(&["--rows", "parquet"]);
    let full = d.path().join("full");
    ok(&a, &[], &full);
    let out = d.path().join("flip");
    interrupted(&a, &out, 4);
    let rows = chunk_files(&out, ".rows.parquet")[0].clone();
    let n = std::fs::metadata(&rows).unwrap().len() as usize;
    flip_bit(&rows, n / 3);
    let o = resume("run", &out);
    let err = stderr(&o);
    assert!(o.status.success(), "{err}");
    assert!(err.contains("000000.rows.parquet"), "{err}");
    same_files(&full, &out, &PARQUET_FILES);
}

/// A chunk copied in from a study with another seed is refused with one line naming it, and the
/// study is left as it was (nothing removed).
#[test]
fn a_foreign_chunk_is_refused_and_nothing_is_lost() {
    let d = tempfile::tempdir().unwrap();
    let a = args(&[]);
    let out = d.path().join("mine");
    interrupted(&a, &out, 4);
    let other = d.path().join("other");
    interrupted(&args(&["--seed", "7"]), &other, 4);
    for suffix in [".state", ".rows.csv"] {
        let from = &chunk_files(&other, suffix)[1];
        std::fs::copy(from, out.join("chunks").join(from.file_name().unwrap())).unwrap();
    }
    let before = snapshot(&out);
    let state = chunk_files(&out, ".state")[1].clone();
    let err = refused(&resume("run", &out), 2, &state);
    assert!(err.contains("another study"), "{err}");
    assert!(
        snapshot(&out) == before,
        "a refused resume changed the study"
    );
}

/// A manifest edited consistently (another seed in its identity and its spec) no longer passes
/// for the study its chunks belong to.
#[test]
fn a_consistently_edited_manifest_is_refused() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("edited");
    interrupted(&args(&[]), &out, 4);
    let path = out.join("manifest.json");
    let mut m = manifest(&out);
    m["identity"]["config"]["sim"]["seed"] = 7.into();
    m["spec"]["config"]["sim"]["seed"] = 7.into();
    m["config"]["sim"]["seed"] = 7.into();
    m["seed"] = 7.into();
    std::fs::write(&path, serde_json::to_string_pretty(&m).unwrap()).unwrap();
    let before = snapshot(&out);
    let o = resume("run", &out);
    let err = refused(&o, 2, &chunk_files(&out, ".state")[0]);
    assert!(err.contains("another study"), "{err}");
    assert!(
        snapshot(&out) == before,
        "a refused resume changed the study"
    );
}

/// A manifest rewritten by a JSON tool (numbers such as 1.0 written 1, keys reordered) resumes
/// as the study it was.
#[test]
fn a_manifest_rewritten_by_a_json_tool_still_resumes() {
    fn integral(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Number(n) => {
                if let Some(f) = n.as_f64().filter(|f| f.fract() == 0.0 && f.abs() < 1e15) {
                    *v = (f as i64).into();
                }
            }
            serde_json::Value::Array(a) => a.iter_mut().for_each(integral),
            serde_json::Value::Object(o) => o.values_mut().for_each(integral),
            _ => {}
        }
    }
    let d = tempfile::tempdir().unwrap();
    let a = args(&[]);
    let full = d.path().join("full");
    ok(&a, &[], &full);
    let out = d.path().join("jq");
    interrupted(&a, &out, 4);
    let path = out.join("manifest.json");
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(
        text.contains(".0,") || text.contains(".0\n"),
        "no number to rewrite"
    );
    let mut m = manifest(&out);
    integral(&mut m);
    std::fs::write(&path, serde_json::to_string(&m).unwrap()).unwrap();
    let o = resume("run", &out);
    assert!(o.status.success(), "{}", stderr(&o));
    same_files(&full, &out, &CSV_FILES);
}

/// A damaged shard given to `merge` is refused before `--out` is made, naming the file.
#[test]
fn merge_refuses_a_damaged_shard_naming_the_file() {
    let d = tempfile::tempdir().unwrap();
    let a = args_of("48", &[]);
    let shards: Vec<PathBuf> = (1..=2).map(|i| d.path().join(format!("s{i}"))).collect();
    for (i, s) in shards.iter().enumerate() {
        ok(&a, &["--shard", &format!("{}/2", i + 1)], s);
    }
    for suffix in [".state", ".rows.csv"] {
        let f = chunk_files(&shards[1], suffix)[0].clone();
        let keep = std::fs::read(&f).unwrap();
        flip_bit(&f, keep.len() / 2);
        let out = d.path().join("merged");
        let o = bin()
            .arg("merge")
            .args(&shards)
            .args(["-q", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = refused(&o, 2, &f);
        assert!(err.contains("damaged"), "{err}");
        assert!(!out.exists(), "a refused merge left {}", out.display());
        std::fs::write(&f, keep).unwrap();
    }
    let out = d.path().join("merged");
    let o = bin()
        .arg("merge")
        .args(&shards)
        .args(["-q", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
}

/// A resume with flags starts from the configuration the study recorded: the config file it was
/// started from is not needed, and a flag whose value differs is named with both values.
#[test]
fn a_resume_with_flags_needs_no_config_file_and_names_a_differing_flag() {
    let d = tempfile::tempdir().unwrap();
    let cfg = d.path().join("study.toml");
    std::fs::write(&cfg, "[law]\na = 3.5\n").unwrap();
    let cfg_s = cfg.to_str().unwrap().to_string();
    let mut a = args(&["--seed", "4"]);
    a.insert(1, cfg_s);
    let full = d.path().join("full");
    ok(&a, &[], &full);
    let out = d.path().join("r");
    interrupted(&a, &out, 4);
    std::fs::remove_file(&cfg).unwrap();
    let before = snapshot(&out);
    let o = bin()
        .args(args(&["--seed", "5"]))
        .arg("--resume")
        .arg(&out)
        .output()
        .unwrap();
    let err = stderr(&o);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("--seed is 5 here and 4 in the study there"),
        "{err}"
    );
    assert!(
        snapshot(&out) == before,
        "a refused resume changed the study"
    );
    let o = bin()
        .args(args(&["--seed", "4"]))
        .arg("--resume")
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", stderr(&o));
    same_files(&full, &out, &CSV_FILES);
}
