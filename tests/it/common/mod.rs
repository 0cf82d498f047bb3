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

/// Runs `args`, then `extra`, then `--out out`.
pub fn run_out(args: &[String], extra: &[&str], out: &Path) -> Output {
    bin()
        .args(args)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

/// (exit code, stderr) of `o`.
pub fn code_err(o: &Output) -> (Option<i32>, String) {
    (
        o.status.code(),
        String::from_utf8_lossy(&o.stderr).into_owned(),
    )
}

/// Runs `args`, then `extra`, then `--out out`, and asserts that it succeeded.
pub fn ok(args: &[String], extra: &[&str], out: &Path) -> Output {
    let o = run_out(args, extra, out);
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

/// `ilcsweep COMMAND --resume DIR` (a bare resume).
pub fn resume(command: &str, dir: &Path) -> Output {
    bin().args([command, "--resume"]).arg(dir).output().unwrap()
}

/// `ilcsweep merge DIRS… EXTRA… --out OUT -q`.
pub fn merge<P: AsRef<std::ffi::OsStr>>(dirs: &[P], out: &Path, extra: &[&str]) -> Output {
    bin()
        .arg("merge")
        .args(dirs)
        .args(extra)
        .arg("--out")
        .arg(out)
        .arg("-q")
        .output()
        .unwrap()
}

/// A small tune: 12 candidates of a Latin hypercube over two gains, 4 trials.
pub const SMALL_TUNE: [&str; 9] = [
    "tune",
    "--space",
    "gamma=20:400:log",
    "--space",
    "a=1:2",
    "--candidates",
    "12",
    "--set",
    "sim.trials=4",
];

/// Every file of `dir` (recursively, by path relative to `dir`) with its bytes, but the lock
/// file (which holds the PID of the last writer and is no part of the study).
pub fn snapshot(dir: &Path) -> std::collections::BTreeMap<String, Vec<u8>> {
    let mut out = std::collections::BTreeMap::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap().flatten() {
            let p = e.path();
            if p.is_dir() {
                todo.push(p);
            } else if p.file_name().unwrap() != ".ilcsweep.lock" {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.insert(rel, std::fs::read(&p).unwrap());
            }
        }
    }
    out
}

/// The committed chunk states in `dir/chunks`.
pub fn states(dir: &Path) -> usize {
    std::fs::read_dir(dir.join("chunks")).map_or(0, |d| {
        d.flatten()
            .filter(|e| e.file_name().to_string_lossy().ends_with(".state"))
            .count()
    })
}

/// Starts `args` into `out`, sends `signal` (`-INT`, `-TERM`) once `chunks` chunks are
/// committed, and returns the exit code and the seconds from the signal to the exit.
pub fn interrupt(args: &[String], out: &Path, chunks: usize, signal: &str) -> (Option<i32>, f64) {
    use std::time::{Duration, Instant};
    let mut c = child()
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    while states(out) < chunks {
        assert!(t0.elapsed() < Duration::from_secs(120), "no progress");
        if let Some(s) = c.try_wait().unwrap() {
            panic!("finished before the signal: {s}");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    std::process::Command::new("kill")
        .args([signal, &c.id().to_string()])
        .status()
        .unwrap();
    let t1 = Instant::now();
    let status = c.wait().unwrap();
    (status.code(), t1.elapsed().as_secs_f64())
}
