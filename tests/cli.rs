//! The real binary, driven as a user would: outputs, determinism, and one-line errors that
//! leave nothing behind.

use assert_cmd::Command;
use std::path::Path;

fn bin() -> Command {
    Command::cargo_bin("ilcsweep").unwrap()
}

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

#[test]
fn run_writes_trials_summary_and_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = bin()
        .args([
            "run",
            "--arms",
            "5",
            "--trials",
            "3",
            "--backend",
            "cpu",
            "--set",
            "sim.t_end=1",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = read(&out.join("trials.csv"));
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "arm,trial,q1_0,q2_0,qd1_0,qd2_0,sup1,sup2,rms1,rms2,tail1,tail2,end1,end2,t_track,diverged"
    );
    assert_eq!(lines.count(), 15);
    let summary: serde_json::Value =
        serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    let trials = summary["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 3);
    for key in ["mean", "median", "p95", "max"] {
        assert!(trials[1]["metrics"]["t_track"][key].is_number(), "{key}");
    }
    let man: serde_json::Value = serde_json::from_str(&read(&out.join("manifest.json"))).unwrap();
    assert_eq!(man["seed"], 1);
    assert_eq!(man["backend"], "cpu");
    assert_eq!(man["config"]["sim"]["t_end"], 1.0);
    assert!(man["version"].is_string());
    assert!(man["timings"]["arm_steps_per_s"].as_f64().unwrap() > 0.0);
    // Initial states of the default reading are MATLAB-rand-like: every component in [0, 1).
    for row in csv.lines().skip(1) {
        let f: Vec<f64> = row
            .split(',')
            .skip(2)
            .take(4)
            .map(|v| v.parse().unwrap())
            .collect();
        assert!(f.iter().all(|v| (0.0..1.0).contains(v)), "{row}");
    }
}

fn run_csv(threads: &str, seed: &str, arms: &str) -> String {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let o = bin()
        .env("RAYON_NUM_THREADS", threads)
        .args([
            "run",
            "--arms",
            arms,
            "--trials",
            "3",
            "--seed",
            seed,
            "--backend",
            "cpu",
            "-q",
        ])
        .args([
            "--set",
            "sim.t_end=1",
            "--set",
            "plant.mismatch=0.1",
            "--set",
            "plant.noise_q=0.001",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    read(&out.join("trials.csv"))
}

#[test]
fn same_seed_same_results_whatever_the_threads() {
    let a = run_csv("1", "7", "9");
    let b = run_csv("2", "7", "9");
    assert_eq!(a, b);
    let c = run_csv("2", "8", "9");
    assert_ne!(a, c, "another seed must draw other states");
    // An arm's results do not depend on how many arms run beside it.
    let d = run_csv("2", "7", "4");
    let first_rows: Vec<&str> = a.lines().take(1 + 4 * 3).collect();
    assert_eq!(first_rows, d.lines().collect::<Vec<_>>());
}

#[test]
fn trace_writes_every_step_of_every_trial() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let o = bin()
        .args([
            "trace",
            "--x0",
            "0.1,0.9,2.5,0.2",
            "--trials",
            "2",
            "--set",
            "sim.t_end=0.5",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = read(&out.join("trace.csv"));
    let mut lines = csv.lines();
    assert_eq!(
        lines.next().unwrap(),
        "trial,t,q1,q2,qd1,qd2,yd1,yd2,e1,e2,v1,v2,u1,u2,qm1,qm2,qdm1,qdm2,rect1,rect2,window"
    );
    let rows: Vec<&str> = lines.collect();
    assert_eq!(rows.len(), 2 * 501);
    assert!(
        rows[0].starts_with("1,0,0.1,0.9,2.5,0.2,0,1,"),
        "trials numbered from 1: {}",
        rows[0]
    );
    assert!(
        rows[500].ends_with(",,,,,,,,,,0.1"),
        "no command, measurement or rectifying term at t = T: {}",
        rows[500]
    );
    assert!(rows[501].starts_with("2,0,"), "{}", rows[501]);
}

#[test]
fn validate_reports_rho_and_stability() {
    let o = bin().arg("validate").output().unwrap();
    assert!(o.status.success());
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("rho of eq. 16"), "{s}");
    assert!(s.contains("smallest stable sim.substeps = 1"), "{s}");
    assert!(s.contains("[law]"), "{s}");
}

/// Runs a failing command: non-zero exit, one line on stderr containing `needle`, no output.
fn fails_with(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = bin().args(args).arg("--out").arg(&out).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{args:?} should fail");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!err.contains("panicked"), "{err}");
    assert!(!out.exists(), "no output on error");
}

#[test]
fn bad_input_is_one_line_naming_key_and_value() {
    fails_with(&["run", "--set", "arm.m1=-1"], "`arm.m1` = -1");
    fails_with(&["run", "--set", "arm.lc2=0.7"], "arm.lc2");
    fails_with(
        &["run", "--set", "arm.bogus=1"],
        "unknown config key `arm.bogus`",
    );
    fails_with(&["run", "--set", "sim.trials=abc"], "sim.trials");
    fails_with(&["run", "--set", "law.rectify=wide"], "law.rectify");
    fails_with(&["run", "--set", "arm.model=as-printed"], "det = -0.298");
    fails_with(
        &["run", "--set", "controller.kind=direct"],
        "sim.substeps ≥ 2",
    );
    fails_with(&["run", "--set", "sim.dt=0.0007"], "sim.dt");
    fails_with(&["run", "--set", "law.h=20"], "law.h");
    fails_with(&["run", "--set", "nominal.m2=0"], "nominal.m2");
    fails_with(&["run", "--set", "noequals"], "--set noequals");
    fails_with(&["run", "--preset", "nope"], "unknown preset `nope`");
    fails_with(
        &["run", "/nonexistent/config.toml"],
        "/nonexistent/config.toml",
    );
    fails_with(&["trace", "--x0", "1,2,3"], "--x0 1,2,3");
    fails_with(&["trace", "--x0", "1,2,x,4"], "--x0 1,2,x,4");
}

#[test]
fn config_file_and_set_compose() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[law]\nrectify = \"fixed\"\ngamma_p = [100, 150]\n[sim]\nt_end = 2.0\n",
    )
    .unwrap();
    let o = bin()
        .arg("validate")
        .arg(&cfg)
        .args(["--set", "law.a=3"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(s.contains("rectify = \"fixed\""), "{s}");
    assert!(s.contains("gamma_p = [100.0, 150.0]"), "{s}");
    assert!(s.contains("a = 3.0"), "{s}");
    assert!(s.contains("t_end = 2.0"), "{s}");
    std::fs::write(&cfg, "[law]\nrectfy = \"fixed\"\n").unwrap();
    let o = bin().arg("validate").arg(&cfg).output().unwrap();
    assert!(!o.status.success());
    assert!(String::from_utf8_lossy(&o.stderr).contains("law.rectfy"));
}

#[test]
fn diverged_trials_are_flagged_never_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("d");
    // The previous-trial law with Γ = 200 diverges from the second trial (MODEL.md §3).
    let o = bin()
        .args([
            "run",
            "--arms",
            "4",
            "--trials",
            "3",
            "--backend",
            "cpu",
            "-q",
            "--set",
            "law.kind=previous",
        ])
        .args(["--set", "sim.t_end=2", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let csv = read(&out.join("trials.csv"));
    let last: Vec<&str> = csv
        .lines()
        .filter(|l| l.split(',').nth(1) == Some("2"))
        .collect();
    assert_eq!(last.len(), 4);
    for row in last {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f[15], "1", "{row}");
        assert!(f[6..15].iter().all(|v| v.is_empty()), "{row}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["trials"][2]["diverged_fraction"], 1.0);
    assert!(summary["trials"][2]["metrics"]["t_track"]["median"].is_null());
}
