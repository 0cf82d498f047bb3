//! Shards and merge through the real binary: a study split with --shard (or a Slurm array's or
//! an Indexed Job's variables) and merged is byte for byte the unsharded run; merge refuses
//! pieces that are missing, overlap, unfinished or of another study; partial merges compose.

use std::path::PathBuf;
use std::process::{Command as Proc, Stdio};
use std::time::{Duration, Instant};

use crate::common::{bin, child, merge, ok, same_files};

fn run_args() -> Vec<String> {
    run_args_of("90", "sim.t_end=1")
}

fn run_args_of(arms: &str, t_end: &str) -> Vec<String> {
    [
        "run", "--arms", arms, "--trials", "3", "--set", t_end, "--chunk", "8",
    ]
    .into_iter()
    .chain(["--backend", "cpu", "-q"])
    .map(String::from)
    .collect()
}

fn one_line_2(o: &std::process::Output) -> String {
    let err = String::from_utf8_lossy(&o.stderr).to_string();
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    err
}

const RUN_FILES: [&str; 5] = [
    "trials.csv",
    "summary.csv",
    "summary.json",
    "convergence.svg",
    "hist_t_track.svg",
];

#[test]
fn shards_merge_into_the_unsharded_run_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let args = run_args();
    let single = d.path().join("single");
    ok(&args, &[], &single);
    let shards: Vec<PathBuf> = (1..=3).map(|i| d.path().join(format!("s{i}"))).collect();
    for (i, s) in shards.iter().enumerate() {
        ok(&args, &["--shard", &format!("{}/3", i + 1)], s);
        assert!(
            !s.join("trials.csv").exists(),
            "a shard writes no summaries or final rows"
        );
    }
    let merged = d.path().join("merged");
    let o = merge(&[&shards[2], &shards[0], &shards[1]], &merged, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&single, &merged, &RUN_FILES);
    // Partial merges compose: (1 + 3) then + 2.
    let p13 = d.path().join("p13");
    let o = merge(&[&shards[0], &shards[2]], &p13, &["--partial"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let again = d.path().join("again");
    let o = merge(&[&shards[1], &p13], &again, &[]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&single, &again, &RUN_FILES);
}

#[test]
fn merge_refuses_missing_overlapping_unfinished_and_foreign_pieces() {
    let d = tempfile::tempdir().unwrap();
    let args = run_args();
    let s: Vec<PathBuf> = (1..=4).map(|i| d.path().join(format!("s{i}"))).collect();
    for (i, dir) in s.iter().enumerate() {
        ok(&args, &["--shard", &format!("{}/4", i + 1)], dir);
    }
    let out = d.path().join("m");
    let err = one_line_2(&merge(&[&s[0], &s[2]], &out, &[]));
    assert!(
        err.contains("missing") && err.contains("2/4") && err.contains("4/4"),
        "{err}"
    );
    let err = one_line_2(&merge(&[&s[0], &s[1], &s[1], &s[2], &s[3]], &out, &[]));
    assert!(err.contains("overlap"), "{err}");
    let other = d.path().join("other");
    ok(&args, &["--shard", "2/4", "--seed", "3"], &other);
    let err = one_line_2(&merge(&[&s[0], &other, &s[2], &s[3]], &out, &[]));
    assert!(err.contains("config.sim.seed"), "{err}");
    let whole = d.path().join("whole");
    ok(&args, &[], &whole);
    let err = one_line_2(&merge(&[&whole], &out, &[]));
    assert!(err.contains("not a shard"), "{err}");
    assert!(!out.exists(), "nothing left behind");
    for bad in ["0/4", "5/4", "two", "1/0"] {
        let o = bin()
            .args(&args)
            .args(["--shard", bad, "--out"])
            .arg(d.path().join("bad"))
            .output()
            .unwrap();
        let err = one_line_2(&o);
        assert!(err.contains("--shard"), "{err}");
    }
}

#[test]
fn the_shard_comes_from_slurm_or_an_indexed_job() {
    let d = tempfile::tempdir().unwrap();
    let args = run_args();
    let single = d.path().join("single");
    ok(&args, &[], &single);
    // A Slurm array 7-9: task 8 is shard 2/3.
    let mut dirs = Vec::new();
    for id in 7..=9 {
        let out = d.path().join(format!("slurm{id}"));
        let o = bin()
            .env("SLURM_ARRAY_TASK_ID", id.to_string())
            .env("SLURM_ARRAY_TASK_MIN", "7")
            .env("SLURM_ARRAY_TASK_COUNT", "3")
            .args(&args)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let m: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap())
                .unwrap();
        assert_eq!(m["shard"]["index"], id - 6);
        dirs.push(out);
    }
    let merged = d.path().join("m");
    assert!(merge(&dirs.iter().collect::<Vec<_>>(), &merged, &[])
        .status
        .success());
    same_files(&single, &merged, &RUN_FILES);
    // A Kubernetes Indexed Job: JOB_COMPLETION_INDEX from 0, with --shards N.
    let mut dirs = Vec::new();
    for k in 0..2 {
        let out = d.path().join(format!("k8s{k}"));
        let o = bin()
            .env("JOB_COMPLETION_INDEX", k.to_string())
            .args(&args)
            .args(["--shards", "2", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        dirs.push(out);
    }
    let merged = d.path().join("m2");
    assert!(merge(&dirs.iter().collect::<Vec<_>>(), &merged, &[])
        .status
        .success());
    same_files(&single, &merged, &RUN_FILES);
    let o = bin()
        .args(&args)
        .args(["--shards", "2", "--out"])
        .arg(d.path().join("x"))
        .output()
        .unwrap();
    assert!(one_line_2(&o).contains("JOB_COMPLETION_INDEX"));
}

#[test]
fn an_interrupted_shard_resumes_and_merges_the_same() {
    let d = tempfile::tempdir().unwrap();
    let args = run_args_of("200", "sim.t_end=3");
    let single = d.path().join("single");
    ok(&args, &[], &single);
    let s1 = d.path().join("s1");
    let s2 = d.path().join("s2");
    ok(&args, &["--shard", "1/2"], &s1);
    let mut child = child()
        .args(&args)
        .args(["--shard", "2/2", "--out"])
        .arg(&s2)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let t0 = Instant::now();
    let states = || {
        std::fs::read_dir(s2.join("chunks"))
            .map(|d| d.count())
            .unwrap_or(0)
    };
    while states() < 2 {
        assert!(t0.elapsed() < Duration::from_secs(60));
        std::thread::sleep(Duration::from_millis(5));
    }
    Proc::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    assert_eq!(child.wait().unwrap().code(), Some(130));
    let err = one_line_2(&merge(&[&s1, &s2], &d.path().join("early"), &[]));
    assert!(
        err.contains("not finished") && err.contains("--resume"),
        "{err}"
    );
    let o = bin().args(["run", "--resume"]).arg(&s2).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let merged = d.path().join("m");
    assert!(merge(&[&s1, &s2], &merged, &[]).status.success());
    same_files(&single, &merged, &RUN_FILES);
}
