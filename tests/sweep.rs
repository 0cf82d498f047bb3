//! The `sweep` command through the real binary: its statistics recomputed from trials.csv,
//! its refusals of bad grids, grids from TOML, common random numbers across points, the plots,
//! and the GPU against the CPU.

use std::collections::BTreeMap;
use std::path::Path;

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("ilcsweep").expect("binary built")
}

/// Short horizon, few arms and trials: every test stays well under a second of simulation.
const FAST: [&str; 6] = [
    "--set",
    "sim.t_end=1",
    "--trials",
    "3",
    "--arms-per-point",
    "10",
];

type Rows = Vec<BTreeMap<String, String>>;

fn read_csv(path: &Path) -> Rows {
    let mut r = csv::Reader::from_path(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let h: Vec<String> = r.headers().unwrap().iter().map(String::from).collect();
    r.records()
        .map(|rec| {
            let rec = rec.unwrap();
            h.iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, k: &str) -> Option<f64> {
    let v = row.get(k).unwrap_or_else(|| panic!("no column {k}"));
    if v.is_empty() {
        None
    } else {
        Some(
            v.parse()
                .unwrap_or_else(|_| panic!("{k} = {v} is not a number")),
        )
    }
}

/// Percentile by linear interpolation between order statistics, written independently of
/// `stats::percentile_sorted`.
fn pct(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p / 100.0;
    let i = h as usize;
    if i + 1 >= sorted.len() {
        sorted[sorted.len() - 1]
    } else {
        sorted[i] * (1.0 - (h - i as f64)) + sorted[i + 1] * (h - i as f64)
    }
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

const METRICS: [&str; 9] = [
    "sup1", "sup2", "rms1", "rms2", "tail1", "tail2", "end1", "end2", "t_track",
];

#[test]
fn summary_agrees_with_trials_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    bin()
        .args(["sweep", "--grid", "gamma=100,200", "--grid", "a=1,2"])
        .args(FAST)
        .args(["--backend", "cpu", "--quiet", "--out"])
        .arg(&out)
        .assert()
        .success();
    for f in [
        "points.csv",
        "trials.csv",
        "summary.csv",
        "convergence.csv",
        "best.json",
        "manifest.json",
        "report.md",
        "convergence.svg",
        "hist_t_track.svg",
        "heatmap.svg",
    ] {
        assert!(out.join(f).is_file(), "{f} missing");
    }
    let points = read_csv(&out.join("points.csv"));
    assert_eq!(points.len(), 4);
    let trials = read_csv(&out.join("trials.csv"));
    assert_eq!(trials.len(), 4 * 10 * 3);
    let summary = read_csv(&out.join("summary.csv"));
    assert_eq!(summary.len(), 4 * 3);

    // Group trials.csv by (point, trial).
    let mut groups: BTreeMap<(u64, u64), Vec<&BTreeMap<String, String>>> = BTreeMap::new();
    for r in &trials {
        let p = r["point"].parse().unwrap();
        let j = r["trial"].parse().unwrap();
        groups.entry((p, j)).or_default().push(r);
    }
    for s in &summary {
        let key = (s["point"].parse().unwrap(), s["trial"].parse().unwrap());
        let rows = &groups[&key];
        let div = rows.iter().filter(|r| r["diverged"] == "1").count();
        assert_eq!(num(s, "arms"), Some(rows.len() as f64));
        assert_eq!(num(s, "diverged"), Some(div as f64));
        assert_eq!(num(s, "count"), Some((rows.len() - div) as f64));
        let (lo, hi) = (
            num(s, "diverged_lo95").unwrap(),
            num(s, "diverged_hi95").unwrap(),
        );
        assert!(lo <= div as f64 / rows.len() as f64 && hi >= div as f64 / rows.len() as f64);
        for m in METRICS {
            let mut v: Vec<f64> = rows.iter().filter_map(|r| num(r, m)).collect();
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                assert_eq!(num(s, &format!("{m}_p50")), None);
                continue;
            }
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let std = if v.len() > 1 {
                (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt()
            } else {
                0.0
            };
            let want = [
                ("mean", mean),
                ("std", std),
                ("p5", pct(&v, 5.0)),
                ("p50", pct(&v, 50.0)),
                ("p95", pct(&v, 95.0)),
                ("p99", pct(&v, 99.0)),
                ("max", v[v.len() - 1]),
            ];
            for (stat, w) in want {
                let got = num(s, &format!("{m}_{stat}")).unwrap();
                assert!(
                    close(got, w),
                    "point {:?} {m}_{stat}: summary {got} vs recomputed {w}",
                    key
                );
            }
        }
    }

    // Common random numbers: arm i starts from the same states at every point.
    for r in &trials {
        let twin = trials
            .iter()
            .find(|t| t["point"] == "0" && t["arm"] == r["arm"] && t["trial"] == r["trial"])
            .unwrap();
        for k in ["q1_0", "q2_0", "qd1_0", "qd2_0"] {
            assert_eq!(r[k], twin[k], "arm {} trial {} {k}", r["arm"], r["trial"]);
        }
    }

    // best.json: the smallest p95 tracking time at the last trial, ties by the p95 tail error.
    let last: Vec<&BTreeMap<String, String>> =
        summary.iter().filter(|s| s["trial"] == "2").collect();
    let key = |s: &BTreeMap<String, String>| {
        let t = num(s, "t_track_p95").unwrap_or(f64::INFINITY);
        let e = num(s, "tail1_p95")
            .unwrap_or(f64::INFINITY)
            .max(num(s, "tail2_p95").unwrap_or(f64::INFINITY));
        (t, e)
    };
    let best_row = last
        .iter()
        .min_by(|a, b| key(a).partial_cmp(&key(b)).unwrap())
        .unwrap();
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap();
    assert_eq!(best["objective"], "p95-t-track");
    assert_eq!(
        best["best"]["point"].as_u64().unwrap().to_string(),
        best_row["point"]
    );

    // convergence.csv: arms whose tail error stays below ε = 0.01 from some trial on.
    let conv = read_csv(&out.join("convergence.csv"));
    for c in &conv {
        let p = &c["point"];
        let mut converged = 0;
        for arm in 0..10 {
            let e: Vec<Option<f64>> = (0..3)
                .map(|j| {
                    let r = trials
                        .iter()
                        .find(|t| {
                            &t["point"] == p
                                && t["arm"] == arm.to_string()
                                && t["trial"] == j.to_string()
                        })
                        .unwrap();
                    Some(num(r, "tail1")?.max(num(r, "tail2")?))
                })
                .collect();
            if e[2].is_some_and(|x| x < 0.01) {
                converged += 1;
            }
        }
        assert_eq!(num(c, "converged"), Some(converged as f64), "point {p}");
        assert!(num(c, "rho_eq16").unwrap() > 0.0);
    }

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("![convergence.svg](convergence.svg)"));
    assert!(report.contains("| rank | point | gamma | a |"));
    let svg = std::fs::read_to_string(out.join("heatmap.svg")).unwrap();
    assert!(svg.contains("<text") && svg.contains("gamma"));
}

fn refuse(args: &[&str], want: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let a = bin()
        .arg("sweep")
        .args(args)
        .args(FAST)
        .args(["--backend", "cpu", "--quiet", "--out"])
        .arg(&out)
        .assert()
        .failure();
    let err = String::from_utf8_lossy(&a.get_output().stderr).to_string();
    assert!(
        err.contains(want),
        "{args:?}: stderr {err:?} lacks {want:?}"
    );
    assert_eq!(
        err.trim_end().lines().count(),
        1,
        "{args:?}: not one line: {err:?}"
    );
    assert!(!out.exists(), "{args:?}: wrote {}", out.display());
}

#[test]
fn bad_grids_are_one_line_errors_without_output() {
    refuse(&["--grid", "gamma="], "--grid gamma=: no values");
    refuse(&["--grid", "foo=1,2"], "unknown config key `foo`");
    refuse(&["--grid", "gamma=1,x"], "`x` is not a number");
    refuse(&["--grid", "gamma=1,,2"], "empty value");
    refuse(&["--grid", "a=1:4:0"], "count 0");
    refuse(&["--grid", "a=1:4"], "start:stop:count");
    refuse(
        &["--grid", "law.kind=1,2"],
        "unknown variant `1`, expected `current` or `previous`",
    );
    refuse(&["--grid", "law.gamma_p.3=1"], "not .3");
    refuse(&["--grid", "sim.arms=1,2"], "--arms-per-point");
    refuse(&["--grid", "sim.substeps=1.5"], "whole numbers");
    refuse(&["--grid", "gamma"], "expected KEY=VALUES");
    refuse(
        &["--grid", "gamma=1", "--grid", "gamma_p1=2"],
        "both set `law.gamma_p.1`",
    );
    refuse(
        &["--grid", "a=2,0.5"],
        "grid point 1 (a=0.5): invalid `law.a` = 0.5",
    );
    refuse(&["--grid", "h=0.1,5"], "invalid `law.h` = 5");
    refuse(
        &["--grid", "a=2", "--objective", "best"],
        "--objective best",
    );
    refuse(&[], "no grid");
    refuse(
        &["--grid", "a=1,2", "--heatmap-axes", "a,h"],
        "--heatmap-axes a,h: both must be grid axes",
    );
    refuse(
        &["--grid", "a=1,2", "--heatmap", "p95-x"],
        "--heatmap p95-x",
    );
}

#[test]
fn bad_toml_grid_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(&cfg, "[sweep.grid]\na = []\n").unwrap();
    refuse(&[cfg.to_str().unwrap()], "[sweep.grid] a=[]: no values");
    std::fs::write(&cfg, "[sweep.grid]\nbogus = [1, 2]\n").unwrap();
    refuse(&[cfg.to_str().unwrap()], "unknown config key `bogus`");
}

#[test]
fn toml_grid_with_per_joint_keys() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[sweep.grid]\ngamma_p1 = [100, 200]\nh = \"0.05:0.1:2\"\n\"law.gamma_d.2\" = 150\n",
    )
    .unwrap();
    let out = dir.path().join("s");
    bin()
        .arg("sweep")
        .arg(&cfg)
        .args(["--grid", "a=1,2", "--objective", "p50-tail"])
        .args(FAST)
        .args(["--backend", "cpu", "--quiet", "--out"])
        .arg(&out)
        .assert()
        .success();
    let points = read_csv(&out.join("points.csv"));
    assert_eq!(points.len(), 2 * 2 * 2);
    let man: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let keys: Vec<String> = man["axes"]
        .as_array()
        .unwrap()
        .iter()
        .flat_map(|a| a["keys"].as_array().unwrap().clone())
        .map(|k| k.as_str().unwrap().to_string())
        .collect();
    assert_eq!(keys, ["law.gamma_p.1", "law.h", "law.gamma_d.2", "law.a"]);
    assert_eq!(points[0]["h"], "0.05");
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap();
    assert_eq!(best["objective"], "p50-tail");
}

#[test]
fn trace_writes_an_svg_with_text() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    bin()
        .args([
            "trace",
            "--x0",
            "0.5,0.5,0,0",
            "--trials",
            "2",
            "--set",
            "sim.t_end=1",
            "--out",
        ])
        .arg(&out)
        .assert()
        .success();
    let svg = std::fs::read_to_string(out.join("trace.svg")).unwrap();
    assert!(svg.starts_with("<svg") && svg.contains("<text") && svg.contains("time t (s)"));
}

/// Same sweep on the GPU and the CPU: the summary medians agree. Skips (saying so) when the
/// binary has no GPU engine or adapter, unless `ILCSWEEP_REQUIRE_GPU=1`.
#[test]
fn gpu_and_cpu_sweeps_agree() {
    let dir = tempfile::tempdir().unwrap();
    let run = |backend: &str| {
        let out = dir.path().join(backend);
        let o = bin()
            .args(["sweep", "--grid", "gamma=100,200", "--grid", "h=0.05,0.1"])
            .args(FAST)
            .args(["--backend", backend, "--quiet", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        (o, out)
    };
    let (g, gout) = run("gpu");
    if !g.status.success() {
        let err = String::from_utf8_lossy(&g.stderr).to_lowercase();
        let unavailable = err.contains("no gpu") || err.contains("adapter");
        if unavailable && std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref() != Ok("1") {
            eprintln!("skipped gpu_and_cpu_sweeps_agree: {}", err.trim());
            return;
        }
        panic!("--backend gpu failed: {err}");
    }
    let (c, cout) = run("cpu");
    assert!(c.status.success());
    let gs = read_csv(&gout.join("summary.csv"));
    let cs = read_csv(&cout.join("summary.csv"));
    assert_eq!(gs.len(), cs.len());
    // The engine's documented tolerances (src/engine/compare.rs, docs/gpu.md) hold per arm, so
    // they hold for medians over arms too (a median moves no more than its inputs).
    let dt = 0.001;
    for (g, c) in gs.iter().zip(&cs) {
        assert_eq!(
            g["diverged"], c["diverged"],
            "point {} trial {}",
            c["point"], c["trial"]
        );
        for (i, m) in ilcsweep::physics::rollout::METRIC_NAMES.iter().enumerate() {
            let col = format!("{m}_p50");
            if let (Some(a), Some(b)) = (num(g, &col), num(c, &col)) {
                assert!(
                    ilcsweep::engine::compare::within(i, a, b, dt),
                    "{col}: gpu {a} cpu {b}, point {} trial {}",
                    c["point"],
                    c["trial"]
                );
            }
        }
    }
}
