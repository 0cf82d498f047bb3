//! The real binary, driven as a user would: outputs, determinism, and one-line errors that
//! leave nothing behind.

use std::path::Path;

use crate::common::{bin, svg_texts};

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
    for key in ["mean", "p50", "p95", "p99", "max"] {
        let v = &trials[1][format!("finished_sup1_{key}")];
        assert!(v.is_number(), "{key}: {v}");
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

/// Runs a command refused as bad input: exit 2, one line on stderr containing `needle`, no output.
fn fails_with(args: &[&str], needle: &str) {
    crate::common::refused(args, needle);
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
        .filter(|l| l.split(',').nth(1) == Some("3"))
        .collect();
    assert_eq!(last.len(), 4);
    for row in last {
        let f: Vec<&str> = row.split(',').collect();
        assert_eq!(f[15], "1", "{row}");
        assert!(f[6..15].iter().all(|v| v.is_empty()), "{row}");
    }
    let summary: serde_json::Value =
        serde_json::from_str(&read(&out.join("summary.json"))).unwrap();
    assert_eq!(summary["trials"][2]["trial"], 3);
    assert_eq!(summary["trials"][2]["diverged_fraction"], 1.0);
    // Every arm diverged: over every arm t* is +∞; over the survivors there is none.
    assert_eq!(summary["trials"][2]["t_track_p50"], "inf");
    assert!(summary["trials"][2]["finished_t_track_p50"].is_null());
    // The run's histogram shows them as a bar of their own.
    let hist = svg_texts(&out.join("hist_t_track.svg"));
    assert!(hist.iter().any(|t| t == "diverged"), "{hist:?}");
    assert!(
        hist.iter()
            .any(|t| t == "run (4 arms: 0 tracked, 0 never, 4 diverged)"),
        "{hist:?}"
    );
}

fn csv_header(path: &Path) -> Vec<String> {
    read(path)
        .lines()
        .next()
        .unwrap()
        .split(',')
        .map(String::from)
        .collect()
}

/// A small run and a small sweep of the same configuration.
fn run_and_sweep(dir: &Path) -> (std::process::Output, std::path::PathBuf, std::path::PathBuf) {
    let fast = [
        "--set",
        "sim.t_end=0.5",
        "--trials",
        "3",
        "--backend",
        "cpu",
        "-q",
    ];
    let run = dir.join("run");
    let o = bin()
        .args(["run", "--arms", "16"])
        .args(fast)
        .arg("--out")
        .arg(&run)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let sweep = dir.join("sweep");
    let s = bin()
        .args(["sweep", "--grid", "gamma=100,200", "--arms-per-point", "16"])
        .args(fast)
        .arg("--out")
        .arg(&sweep)
        .output()
        .unwrap();
    assert!(s.status.success(), "{}", String::from_utf8_lossy(&s.stderr));
    (o, run, sweep)
}

#[test]
fn run_and_sweep_summaries_have_the_same_columns() {
    let dir = tempfile::tempdir().unwrap();
    let (_, run, sweep) = run_and_sweep(dir.path());
    let r = csv_header(&run.join("summary.csv"));
    let s = csv_header(&sweep.join("summary.csv"));
    assert_eq!(&s[..2], ["point", "gamma"]);
    assert_eq!(
        r,
        s[2..],
        "run's summary.csv = the sweep's without point and axes"
    );
    for c in [
        "t_track_p99",
        "diverged_lo95",
        "diverged_hi95",
        "never",
        "finished_t_track_p95",
    ] {
        assert!(r.iter().any(|x| x == c), "{c}");
    }
    // summary.json has the same names, trial by trial, and convergence.csv's.
    let j: serde_json::Value = serde_json::from_str(&read(&run.join("summary.json"))).unwrap();
    for t in j["trials"].as_array().unwrap() {
        let mut keys: Vec<String> = t.as_object().unwrap().keys().cloned().collect();
        let mut want = r.clone();
        keys.sort();
        want.sort();
        assert_eq!(keys, want);
    }
    let conv = csv_header(&sweep.join("convergence.csv"));
    let mut keys: Vec<String> = j["convergence"]
        .as_object()
        .unwrap()
        .keys()
        .cloned()
        .collect();
    let mut want = conv[2..].to_vec();
    keys.sort();
    want.sort();
    assert_eq!(keys, want);
    // The same arms and configuration (the preset's Γ = 200) give the same numbers in both.
    let run_rows: Vec<String> = read(&run.join("summary.csv"))
        .lines()
        .skip(1)
        .map(String::from)
        .collect();
    let sweep_rows: Vec<String> = read(&sweep.join("summary.csv"))
        .lines()
        .filter(|l| l.starts_with("1,200,"))
        .map(|l| l["1,200,".len()..].to_string())
        .collect();
    assert_eq!(run_rows, sweep_rows);
}

#[test]
fn trials_are_numbered_from_one_and_run_draws_its_plots() {
    let dir = tempfile::tempdir().unwrap();
    let (o, run, sweep) = run_and_sweep(dir.path());
    let stdout = String::from_utf8_lossy(&o.stdout);
    let rows: Vec<&str> = stdout.lines().skip(1).take(3).collect();
    for (k, row) in rows.iter().enumerate() {
        assert_eq!(
            row.split_whitespace().next(),
            Some((k + 1).to_string().as_str()),
            "{stdout}"
        );
    }
    for (file, col) in [
        (run.join("trials.csv"), 1),
        (run.join("summary.csv"), 0),
        (sweep.join("trials.csv"), 2),
        (sweep.join("summary.csv"), 2),
    ] {
        let mut trials: Vec<u32> = read(&file)
            .lines()
            .skip(1)
            .map(|l| l.split(',').nth(col).unwrap().parse().unwrap())
            .collect();
        trials.sort();
        trials.dedup();
        assert_eq!(trials, [1, 2, 3], "{}", file.display());
    }
    // run's plots: written, named on stdout and in the manifest.
    let last = stdout.lines().last().unwrap();
    let man: serde_json::Value = serde_json::from_str(&read(&run.join("manifest.json"))).unwrap();
    for f in ["convergence.svg", "hist_t_track.svg"] {
        assert!(run.join(f).is_file(), "{f}");
        assert!(last.contains(f), "{last}");
        assert!(
            man["files"].as_array().unwrap().iter().any(|x| x == f),
            "{f}"
        );
    }
    let conv = svg_texts(&run.join("convergence.svg"));
    assert!(
        conv.iter().any(|t| t == "trial j (1 = the first)"),
        "{conv:?}"
    );
    let hist = svg_texts(&run.join("hist_t_track.svg"));
    assert!(
        hist.iter().any(|t| t == "Tracking time in trial 3"),
        "{hist:?}"
    );
    assert!(hist.iter().any(|t| t == "never tracked"), "{hist:?}");
    let best: serde_json::Value = serde_json::from_str(&read(&sweep.join("best.json"))).unwrap();
    assert_eq!(best["best"]["trial"], 3);
    assert_eq!(best["stability"]["trials"][0]["trial"], 1);
}

/// Never tracked is +∞ in `trace`'s table as in `run`'s (printed `inf`), while the arm's
/// trials.csv row keeps the engines' t* = T with end1, end2 above the tolerance to tell.
#[test]
fn trace_prints_inf_for_a_trial_that_never_tracked_as_run_does() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = ["--trials", "2", "--set", "sim.t_end=1"];
    let table = |tol: &str, out: &str| {
        let o = bin()
            .args(["trace", "--x0", "0.5,0.5,0,0"])
            .args(cfg)
            .args(["--set", tol, "--out"])
            .arg(dir.path().join(out))
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        let s = String::from_utf8_lossy(&o.stdout).into_owned();
        let t_track: Vec<String> = s
            .lines()
            .skip_while(|l| !l.starts_with("trial"))
            .skip(1)
            .take(2)
            .map(|l| l.split_whitespace().nth(1).unwrap().to_string())
            .collect();
        t_track
    };
    // A tolerance no trial meets by T: never tracked in both trials.
    assert_eq!(table("metrics.tol=1e-9", "never"), ["inf", "inf"]);
    let rows = std::fs::read_to_string(dir.path().join("never/trials.csv")).unwrap();
    let mut r = csv::Reader::from_reader(rows.as_bytes());
    let h = r.headers().unwrap().clone();
    let col = |n: &str| h.iter().position(|c| c == n).unwrap();
    for rec in r.records() {
        let rec = rec.unwrap();
        assert_eq!(&rec[col("t_track")], "1", "{rows}");
        assert!(rec[col("end1")].parse::<f64>().unwrap() > 1e-9, "{rows}");
    }
    // The default tolerance: both trials track, t* in seconds.
    for t in table("metrics.tol=0.01", "tracked") {
        let t: f64 = t.parse().unwrap();
        assert!(t > 0.0 && t < 1.0, "{t}");
    }
    // `run` on the same configuration prints inf for t* too.
    let o = bin()
        .args(["run", "--arms", "4", "--backend", "cpu", "-q"])
        .args(cfg)
        .args(["--set", "metrics.tol=1e-9", "--out"])
        .arg(dir.path().join("run"))
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let row = s
        .lines()
        .find(|l| l.trim_start().starts_with("1 "))
        .unwrap();
    assert!(row.contains("inf [   inf,    inf]"), "{s}");
}
