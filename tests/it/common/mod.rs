//! Helpers shared by the integration tests that drive the real binary (`crate::common::…` from
//! every module of the one test crate, tests/it/main.rs).

use std::path::Path;
use std::process::Output;

use assert_cmd::Command;

/// The variables from which `ilcsweep` takes its shard (Slurm job arrays, Kubernetes Indexed
/// Jobs): removed from every command, so that the suite gives the same answers when it runs
/// inside a Slurm array task.
const SHARD_VARS: [&str; 4] = [
    "SLURM_ARRAY_TASK_ID",
    "SLURM_ARRAY_TASK_MIN",
    "SLURM_ARRAY_TASK_COUNT",
    "JOB_COMPLETION_INDEX",
];

/// The `ilcsweep` binary this build made, without the shard variables of the environment.
pub fn bin() -> Command {
    let mut c = Command::cargo_bin("ilcsweep").expect("the ilcsweep binary is built");
    for v in SHARD_VARS {
        c.env_remove(v);
    }
    c
}

/// Runs `args`, then `extra`, then `--out out`, and asserts that it succeeded.
pub fn ok(args: &[String], extra: &[&str], out: &Path) -> Output {
    let o = bin()
        .args(args)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap();
    assert!(
        o.status.success(),
        "{extra:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    o
}

/// Asserts that each of `names` has the same bytes in directories `a` and `b`.
pub fn same_files(a: &Path, b: &Path, names: &[&str]) {
    for n in names {
        let (x, y) = (
            std::fs::read(a.join(n)).unwrap(),
            std::fs::read(b.join(n)).unwrap(),
        );
        assert!(
            x == y,
            "{n} differs between {} and {}",
            a.display(),
            b.display()
        );
    }
}

/// The JSON document at `p`.
pub fn read_json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// The manifest.json of the study in `dir`.
pub fn manifest(dir: &Path) -> serde_json::Value {
    read_json(&dir.join("manifest.json"))
}

/// The same binary as a plain [`std::process::Command`], for a test that signals the running
/// child; the shard variables are removed as in [`bin`].
pub fn child() -> std::process::Command {
    let mut c = std::process::Command::new(assert_cmd::cargo::cargo_bin("ilcsweep"));
    for v in SHARD_VARS {
        c.env_remove(v);
    }
    c
}

/// Runs `args` with `--out` a fresh directory's child and asserts a refusal of bad input: exit
/// code 2, one line on stderr containing `needle` (the flag or key and the bad value), no
/// panic, and no `--out` left behind. Returns stderr.
pub fn refused(args: &[&str], needle: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = bin().args(args).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr).into_owned();
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {err}"
    );
    assert!(
        err.contains(needle),
        "{args:?}: stderr {err:?} lacks {needle:?}"
    );
    assert!(!err.contains("panicked"), "{args:?}: {err}");
    assert!(!out.exists(), "{args:?}: wrote {}", out.display());
    err
}

/// The text of every `<text>` element of the SVG file at `path`, trimmed.
pub fn svg_texts(path: &Path) -> Vec<String> {
    let svg = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    svg.split("<text")
        .skip(1)
        .filter_map(|t| t.split_once('>'))
        .map(|(_, rest)| {
            rest.split("</text>")
                .next()
                .unwrap_or("")
                .trim()
                .to_string()
        })
        .collect()
}
