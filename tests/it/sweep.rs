//! The `sweep` command through the real binary: its statistics recomputed from trials.csv,
//! its refusals of bad grids, grids from TOML, common random numbers across points, the plots,
//! and the GPU against the CPU.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::{bin, manifest, read_json, svg_texts};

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
/// `stats::percentile_sorted`; a rank that reaches +∞ (a failed arm) gives +∞.
fn pct(sorted: &[f64], p: f64) -> f64 {
    let h = (sorted.len() - 1) as f64 * p / 100.0;
    let i = h as usize;
    let f = h - i as f64;
    if i + 1 >= sorted.len() || f == 0.0 {
        sorted[i.min(sorted.len() - 1)]
    } else if sorted[i + 1].is_infinite() {
        f64::INFINITY
    } else {
        sorted[i] * (1.0 - f) + sorted[i + 1] * f
    }
}

fn close(a: f64, b: f64) -> bool {
    a == b || (a - b).abs() <= 1e-9 * (1.0 + a.abs().max(b.abs()))
}

/// The value of metric `m` in a trials.csv row as the summaries count it: +∞ for a diverged
/// arm (`None` with `drop_diverged`), and for t* of an arm that never tracked (error above
/// `tol` at T).
fn counted(r: &BTreeMap<String, String>, m: &str, tol: f64, drop_diverged: bool) -> Option<f64> {
    if r["diverged"] == "1" {
        return (!drop_diverged).then_some(f64::INFINITY);
    }
    let never = num(r, "end1").unwrap().max(num(r, "end2").unwrap()) > tol;
    if m == "t_track" && never {
        return Some(f64::INFINITY);
    }
    num(r, m)
}

/// A JSON number, or +∞ for the string "inf".
fn jnum(v: &serde_json::Value) -> f64 {
    match v.as_str() {
        Some("inf") => f64::INFINITY,
        _ => v.as_f64().unwrap_or_else(|| panic!("{v} is not a number")),
    }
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
    // Trials are numbered from 1 in both files.
    assert_eq!(groups.keys().map(|k| k.1).min(), Some(1));
    assert_eq!(groups.keys().map(|k| k.1).max(), Some(3));
    for s in &summary {
        let key = (s["point"].parse().unwrap(), s["trial"].parse().unwrap());
        let rows = &groups[&key];
        let div = rows.iter().filter(|r| r["diverged"] == "1").count();
        let never = rows
            .iter()
            .filter(|r| r["diverged"] == "0")
            .filter(|r| num(r, "end1").unwrap().max(num(r, "end2").unwrap()) > 0.01)
            .count();
        assert_eq!(num(s, "arms"), Some(rows.len() as f64));
        assert_eq!(num(s, "diverged"), Some(div as f64));
        assert_eq!(num(s, "count"), Some((rows.len() - div) as f64));
        assert_eq!(num(s, "never"), Some(never as f64));
        assert_eq!(num(s, "tracked"), Some((rows.len() - div - never) as f64));
        let (lo, hi) = (
            num(s, "diverged_lo95").unwrap(),
            num(s, "diverged_hi95").unwrap(),
        );
        assert!(lo <= div as f64 / rows.len() as f64 && hi >= div as f64 / rows.len() as f64);
        for (prefix, m) in ["", "finished_"]
            .iter()
            .flat_map(|p| METRICS.iter().map(move |m| (*p, *m)))
        {
            let mut v: Vec<f64> = rows
                .iter()
                .filter_map(|r| counted(r, m, 0.01, !prefix.is_empty()))
                .collect();
            v.sort_by(f64::total_cmp);
            if v.is_empty() {
                assert_eq!(num(s, &format!("{prefix}{m}_p50")), None);
                continue;
            }
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let std = if v.iter().any(|x| x.is_infinite()) {
                f64::NAN
            } else if v.len() > 1 {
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
                let col = format!("{prefix}{m}_{stat}");
                if w.is_nan() {
                    assert_eq!(
                        num(s, &col),
                        None,
                        "{col}: undefined with an infinite value"
                    );
                    continue;
                }
                let got = num(s, &col).unwrap();
                assert!(
                    close(got, w),
                    "point {:?} {col}: summary {got} vs recomputed {w}",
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
        summary.iter().filter(|s| s["trial"] == "3").collect();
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
    let best = read_json(&out.join("best.json"));
    assert_eq!(best["objective"], "p95-t-track");
    assert_eq!(best["objective_column"], "t_track_p95");
    assert_eq!(
        best["best"]["point"].as_u64().unwrap().to_string(),
        best_row["point"]
    );
    assert_eq!(
        jnum(&best["best"]["objective_value"]),
        num(best_row, "t_track_p95").unwrap_or(f64::INFINITY)
    );

    // convergence.csv: arms whose tail error stays below ε = 0.01 from some trial on, and
    // iterations to converge with "never" as +∞, the same in convergence.csv and best.json.
    let conv = read_csv(&out.join("convergence.csv"));
    for c in &conv {
        let p = &c["point"];
        let mut converged = 0;
        let mut itc: Vec<f64> = Vec::new();
        let mut late_ratio: Vec<f64> = Vec::new();
        for arm in 0..10 {
            let e: Vec<Option<f64>> = (1..=3)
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
            let below = |j: usize| e[j].is_some_and(|x| x < 0.01);
            let first = (0..3).rev().take_while(|&j| below(j)).last();
            itc.push(first.map_or(f64::INFINITY, |j| j as f64));
            // The ratio of trial 3 to trial 2: with K = 3, the only one after the first drop.
            if let (Some(a), Some(b)) = (e[1], e[2]) {
                if a > 0.0 && b > 0.0 {
                    late_ratio.push(b / a);
                }
            }
        }
        assert_eq!(num(c, "converged"), Some(converged as f64), "point {p}");
        assert_eq!(num(c, "never_converged"), Some((10 - converged) as f64));
        itc.sort_by(f64::total_cmp);
        let itc_p50 = num(c, "itc_p50").unwrap();
        assert_eq!(itc_p50, pct(&itc, 50.0), "point {p} itc_p50");
        late_ratio.sort_by(f64::total_cmp);
        if !late_ratio.is_empty() {
            assert!(close(
                num(c, "ratio_gm_from3_p50").unwrap(),
                pct(&late_ratio, 50.0)
            ));
        }
        if let Some(e) = best["ranking"]
            .as_array()
            .unwrap()
            .iter()
            .find(|e| e["point"].as_u64().unwrap().to_string() == *p)
        {
            assert_eq!(
                jnum(&e["itc_p50"]),
                itc_p50,
                "best.json itc_p50 of point {p}"
            );
            assert_eq!(e["converged"].as_u64(), Some(converged));
        }
        assert!(num(c, "rho_eq16").unwrap() > 0.0);
    }

    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("![convergence.svg](convergence.svg)"));
    assert!(report.contains(
        "| rank | point | gamma | a | objective | 95% interval | ≈ best | worse by | n | diverged | never |"
    ));
    let svg = std::fs::read_to_string(out.join("heatmap.svg")).unwrap();
    assert!(svg.contains("<text") && svg.contains("gamma"));
}

/// A sweep refused as bad input (exit 2, one line containing `want`, no --out): `args` with the
/// fast configuration on the CPU.
fn refuse(args: &[&str], want: &str) {
    let mut all = vec!["sweep"];
    all.extend_from_slice(args);
    all.extend_from_slice(&FAST);
    all.extend_from_slice(&["--backend", "cpu", "--quiet"]);
    crate::common::refused(&all, want);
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
        "unknown variant `1`, expected one of `current`, `previous`, `pd`, `gradient`, `inverse`, `norm-optimal`",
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
    // The GPU sweep's verify sample has a verdict with its tolerances, as run's has.
    let man = read_json(&gout.join("manifest.json"));
    let v = &man["verify"];
    assert_eq!(v["arms"], 8, "{v}");
    assert_eq!(v["within_tolerance"], true, "{v}");
    assert!(v["tolerance"]["t_track_s"].as_f64().unwrap() > 0.0, "{v}");
    assert_eq!(v["checked"].as_array().unwrap().len(), 8);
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
        for (i, m) in ilcsweep::physics::metric::METRIC_NAMES.iter().enumerate() {
            let col = format!("{m}_p50");
            if let (Some(a), Some(b)) = (num(g, &col), num(c, &col)) {
                assert!(
                    a == b || ilcsweep::engine::compare::within(i, a, b, dt),
                    "{col}: gpu {a} cpu {b}, point {} trial {}",
                    c["point"],
                    c["trial"]
                );
            }
        }
    }
}

/// A grid where Γ = 2500 diverges on 31 of 32 arms from the first trial (its one survivor
/// tracks sooner than the Γ = 100 points' arms), and Γ = 100 and 1000 diverge on none.
const DIV: [&str; 16] = [
    "--grid",
    "gamma=100,1000,2500",
    "--grid",
    "a=1,2",
    "--set",
    "sim.substeps=4",
    "--set",
    "plant.mismatch=0.3",
    "--set",
    "sim.t_end=1",
    "--set",
    "metrics.tol=0.1",
    "--trials",
    "3",
    "--arms-per-point",
    "32",
];

/// Runs the DIV sweep with `extra` flags: (stdout, out dir, best.json).
fn div_sweep(
    dir: &Path,
    name: &str,
    extra: &[&str],
) -> (String, std::path::PathBuf, serde_json::Value) {
    let out = dir.join(name);
    let o = bin()
        .arg("sweep")
        .args(DIV)
        .args(extra)
        .args(["--backend", "cpu", "--quiet", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let best = read_json(&out.join("best.json"));
    (String::from_utf8_lossy(&o.stdout).to_string(), out, best)
}

/// The ranking of best.json: (point, diverged share, feasible, objective value).
fn ranking(best: &serde_json::Value) -> Vec<(u64, f64, bool, f64)> {
    best["ranking"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| {
            (
                e["point"].as_u64().unwrap(),
                e["diverged_fraction"].as_f64().unwrap(),
                e["feasible"].as_bool().unwrap(),
                jnum(&e["objective_value"]),
            )
        })
        .collect()
}

#[test]
fn a_mostly_diverged_point_ranks_behind_every_point_that_tracks() {
    let dir = tempfile::tempdir().unwrap();
    // At trial 1 the Γ = 2500 points' one surviving arm tracks at 0.062 s, sooner than any arm
    // of the Γ = 100 points: over survivors (what --max-diverged 1 counts) they rank ahead.
    let (_, _, best) = div_sweep(
        dir.path(),
        "survivors",
        &["--objective-trial", "1", "--max-diverged", "1"],
    );
    let r = ranking(&best);
    let pos = |p: u64| r.iter().position(|x| x.0 == p).unwrap();
    assert!(
        pos(4) < pos(0),
        "over survivors the diverged point looks good: {r:?}"
    );

    // By default a diverged arm counts as t* = +∞: the point's p95 is +∞ and it ranks behind
    // every point with no arm diverged, at trial 1 and at the last trial alike.
    for (name, extra) in [("t1", vec!["--objective-trial", "1"]), ("last", vec![])] {
        let (stdout, out, best) = div_sweep(dir.path(), name, &extra);
        let r = ranking(&best);
        assert_eq!(r.len(), 6);
        let last_clean = r.iter().rposition(|x| x.1 == 0.0).unwrap();
        let first_diverged = r.iter().position(|x| x.1 > 0.9).unwrap();
        assert!(last_clean < first_diverged, "{name}: {r:?}");
        for x in r.iter().filter(|x| x.1 > 0.9) {
            assert_eq!(x.3, f64::INFINITY, "{name}: {x:?}");
            assert!(x.2, "feasible without a constraint");
        }
        let e = &best["ranking"][5];
        assert_eq!(e["arms"], 32);
        assert_eq!(e["objective_arms"], 32);
        assert_eq!(e["diverged"], 31);
        assert!(e["never_fraction"].is_number());
        // report.md, the printed top 5 and the heatmap show it as ∞ with its shares.
        let report = std::fs::read_to_string(out.join("report.md")).unwrap();
        let row = report
            .lines()
            .find(|l| l.starts_with("| 6 |"))
            .unwrap_or_else(|| panic!("no 6th row in {report}"));
        // A value of +∞ has the interval [∞, ∞] and is not the best's equal: it is worse by
        // rule 2 (+∞ against a finite best).
        assert!(
            row.contains("| ∞ | [∞, ∞] |  | +∞ objective | 32 | 96.9% |"),
            "{row}"
        );
        assert!(stdout.lines().nth(5).unwrap().contains("inf"), "{stdout}");
        assert!(stdout.contains("96.9%"), "{stdout}");
        let heat = svg_texts(&out.join("heatmap.svg"));
        assert!(heat.iter().any(|t| t == "∞"), "{heat:?}");
        assert!(
            heat.iter()
                .any(|t| t == "div 96.9% · never 0%" || t.starts_with("div 96.9%")),
            "{heat:?}"
        );
        let prof = svg_texts(&out.join("profile.svg"));
        assert!(prof.iter().any(|t| t == "∞"), "{prof:?}");
    }
}

#[test]
fn max_diverged_marks_points_infeasible() {
    let dir = tempfile::tempdir().unwrap();
    let (stdout, out, best) = div_sweep(
        dir.path(),
        "c",
        &["--objective-trial", "1", "--max-diverged", "0.5"],
    );
    let r = ranking(&best);
    assert_eq!(best["max_diverged"], 0.5);
    assert_eq!(best["objective_column"], "finished_t_track_p95");
    assert_eq!(best["feasible_points"], 4);
    // The infeasible points come last, with the objective over their one surviving arm.
    for (k, x) in r.iter().enumerate() {
        assert_eq!(x.2, k < 4, "{r:?}");
    }
    let summary = read_csv(&out.join("summary.csv"));
    for x in r.iter().filter(|x| !x.2) {
        assert_eq!(x.1, 31.0 / 32.0);
        let row = summary
            .iter()
            .find(|s| s["point"] == x.0.to_string() && s["trial"] == "1")
            .unwrap();
        assert_eq!(Some(x.3), num(row, "finished_t_track_p95"));
        assert!(x.3.is_finite());
    }
    assert_eq!(best["ranking"][5]["objective_arms"], 1);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("4 of 6 points are feasible"), "{report}");
    let row = report.lines().find(|l| l.starts_with("| 6 |")).unwrap();
    assert!(row.contains("infeasible ("), "{row}");
    assert!(
        stdout.lines().nth(5).unwrap().contains("infeasible"),
        "{stdout}"
    );
    let heat = svg_texts(&out.join("heatmap.svg"));
    assert!(heat.iter().any(|t| t == "infeasible"), "{heat:?}");
    let prof = svg_texts(&out.join("profile.svg"));
    assert!(prof.iter().any(|t| t == "infeasible"), "{prof:?}");
}

#[test]
fn objective_trial_and_over_choose_the_trials_ranked() {
    let dir = tempfile::tempdir().unwrap();
    let (_, out, last) = div_sweep(dir.path(), "last", &[]);
    let (_, _, first) = div_sweep(dir.path(), "first", &["--objective-trial", "1"]);
    let summary = read_csv(&out.join("summary.csv"));
    let col = |p: u64, j: u32| {
        let row = summary
            .iter()
            .find(|s| s["point"] == p.to_string() && s["trial"] == j.to_string())
            .unwrap();
        num(row, "t_track_p95").unwrap()
    };
    assert_eq!(last["objective_trial"], "last");
    assert_eq!(first["objective_trial"], 1);
    for (best, j) in [(&last, 3), (&first, 1)] {
        for x in ranking(best) {
            assert_eq!(x.3, col(x.0, j), "point {} trial {j}", x.0);
        }
    }
    // Trial 1 and trial 3 rank the points differently (a = 2 learns faster after trial 1).
    let order = |b: &serde_json::Value| ranking(b).iter().map(|x| x.0).collect::<Vec<_>>();
    assert_ne!(order(&last), order(&first));
    assert_eq!(order(&last)[0], 3);
    assert_eq!(order(&first)[0], 2);
    // worst / mean over trials 2 and 3.
    for (over, f) in [
        ("worst", (|a: f64, b: f64| a.max(b)) as fn(f64, f64) -> f64),
        ("mean", |a: f64, b: f64| (a + b) / 2.0),
    ] {
        let (_, _, b) = div_sweep(
            dir.path(),
            over,
            &["--objective-over", over, "--objective-trial", "2"],
        );
        assert_eq!(b["objective_over"], over);
        for x in ranking(&b) {
            let want = f(col(x.0, 2), col(x.0, 3));
            assert!(close(x.3, want), "{over} point {}: {} vs {want}", x.0, x.3);
        }
    }
}

#[test]
fn report_says_how_stable_the_ranking_is_across_trials() {
    let dir = tempfile::tempdir().unwrap();
    let (_, out, best) = div_sweep(dir.path(), "s", &[]);
    let st = best["stability"]["trials"].as_array().unwrap();
    assert_eq!(st.len(), 3);
    let first = &best["best"]["point"];
    for (k, t) in st.iter().enumerate() {
        assert_eq!(t["trial"], k as u64 + 1);
    }
    // At the objective's own trial the ranking is the chosen one.
    assert_eq!(st[2]["best_rank"], 1);
    assert_eq!(&st[2]["leader"], first);
    assert_eq!(st[2]["kendall_tau"], 1.0);
    assert_eq!(st[2]["top_overlap"], 5);
    // At trial 1 another point leads (see objective_trial_and_over_choose_the_trials_ranked).
    assert_ne!(&st[0]["leader"], first);
    assert!(st[0]["kendall_tau"].as_f64().unwrap() < 1.0);
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("## Stability of the ranking across trials"));
    assert!(
        report.contains(&format!("| trial | rank of #{first} | first there |")),
        "{report}"
    );
    assert!(report.contains("| 3 | 1 |"), "{report}");
}

#[test]
fn histogram_has_bars_for_arms_that_never_tracked_or_diverged() {
    let dir = tempfile::tempdir().unwrap();
    let (_, out, _) = div_sweep(dir.path(), "h", &[]);
    let t = svg_texts(&out.join("hist_t_track.svg"));
    assert!(t.iter().any(|s| s == "never tracked"), "{t:?}");
    assert!(t.iter().any(|s| s == "diverged"), "{t:?}");
    assert!(t.iter().any(|s| s == "share of all arms (%)"), "{t:?}");
    // The worst point's legend counts its arms as summary.csv does at the last trial.
    let summary = read_csv(&out.join("summary.csv"));
    let row = summary
        .iter()
        .find(|s| s["point"] == "5" && s["trial"] == "3")
        .unwrap();
    let want = format!(
        "(32 arms: {} tracked, {} never, {} diverged)",
        row["tracked"], row["never"], row["diverged"]
    );
    assert!(
        t.iter()
            .any(|s| s.starts_with("worst: #5") && s.ends_with(&want)),
        "{want} in {t:?}"
    );
}

#[test]
fn bad_objective_flags_are_one_line_errors() {
    refuse(
        &["--grid", "a=1,2", "--objective-trial", "0"],
        "--objective-trial 0: trials are numbered 1 to 3",
    );
    refuse(
        &["--grid", "a=1,2", "--objective-trial", "4"],
        "--objective-trial 4",
    );
    refuse(
        &["--grid", "a=1,2", "--objective-over", "best"],
        "--objective-over best",
    );
    refuse(
        &["--grid", "a=1,2", "--max-diverged", "1.5"],
        "--max-diverged 1.5",
    );
    refuse(
        &[
            "--grid",
            "a=1,2",
            "--objective",
            "itc-p50",
            "--objective-trial",
            "2",
        ],
        "--objective itc-p50",
    );
}

#[test]
fn rankings_carry_intervals_and_say_when_they_are_unavailable() {
    let d = tempfile::tempdir().unwrap();
    let best_of = |obj: &str, extra: &[&str], name: &str| -> serde_json::Value {
        let out = d.path().join(name);
        let o = bin()
            .args(["sweep", "--grid", "gamma=50,200", "--arms-per-point", "24"])
            .args([
                "--set",
                "sim.t_end=2",
                "--set",
                "law.a=1",
                "--objective",
                obj,
            ])
            .args(extra)
            .args(["--backend", "cpu", "-q", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap()
    };
    let best = |extra: &[&str], name: &str| best_of("p50-t-track", extra, name);
    let b = best(&[], "exact");
    let top = &b["best"];
    assert_eq!(top["objective_ci_method"], "order-statistic");
    let ci = top["objective_ci95"].as_array().unwrap();
    let v = top["objective_value"].as_f64().unwrap();
    let (lo, hi) = (
        ci[0].as_f64().unwrap(),
        ci[1].as_f64().unwrap_or(f64::INFINITY),
    );
    assert!(lo <= v && v <= hi, "{v} not in [{lo}, {hi}]");
    assert_eq!(top["indistinguishable_from_best"], true);
    assert!(b["ranking"][1]["paired_p_value"].is_number());
    // Sketched statistics keep no per-arm values: t* lies on the dt grid, so its interval is
    // read exactly off the histograms (the same as the exact study's); no paired test, and
    // best.json says so.
    let s = best(&["--set", "metrics.exact_values=10"], "sketched");
    assert_eq!(s["best"]["objective_ci95"], top["objective_ci95"]);
    assert!(s["ranking"][1]["paired_p_value"].is_null());
    assert!(s["intervals"].as_str().unwrap().contains("exact_values"));
    // A mean's bootstrap needs the arms' values: unavailable, and null.
    let m = best_of(
        "mean-tail",
        &["--set", "metrics.exact_values=10"],
        "sketched-mean",
    );
    assert!(m["best"]["objective_ci95"].is_null());
    assert!(m["intervals"].as_str().unwrap().contains("unavailable"));
}

/// The case: on the paper's preset, points whose failed arms make their p95 +∞ are
/// never ≈ a finite best, each says which rule made it worse, and best.json lists every ≈
/// point (a superset check against the ranking's own marks).
#[test]
fn points_with_failed_arms_are_never_as_good_as_a_finite_best() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("s");
    let o = bin()
        .args(["sweep", "--preset", "paper", "--grid", "gamma=100,200,400"])
        .args(["--grid", "h=0.05,0.1,0.2", "--arms-per-point", "128"])
        .args(["--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = read_json(&out.join("best.json"));
    let best = b["best"]["objective_value"].as_f64().unwrap();
    assert!(best.is_finite(), "the best's p95 is finite here: {best}");
    let ranking = b["ranking"].as_array().unwrap();
    let mut infinite = 0;
    for r in ranking.iter().skip(1) {
        let same = r["indistinguishable_from_best"].as_bool().unwrap();
        // +∞ is written as the string "inf".
        if r["objective_value"] == "inf" {
            infinite += 1;
            assert!(!same, "{r}");
            assert_eq!(r["worse_by"], "objective-infinite", "{r}");
        }
        assert_eq!(same, r["worse_by"].is_null(), "{r}");
    }
    assert!(
        infinite >= 1,
        "the grid has points with failed arms in their p95"
    );
    let listed: Vec<u64> = (b["indistinguishable_from_best"].as_array().unwrap().iter())
        .map(|v| v.as_u64().unwrap())
        .collect();
    let marked: Vec<u64> = (ranking.iter())
        .filter(|r| r["indistinguishable_from_best"] == true)
        .map(|r| r["point"].as_u64().unwrap())
        .collect();
    assert_eq!(listed, marked);
    let stdout = String::from_utf8_lossy(&o.stdout);
    assert!(
        stdout.contains(&format!("{} of 9 points ≈", listed.len())),
        "{stdout}"
    );
}

/// With too few arms for a p95's upper order statistic, `sweep` warns before work and says how
/// many it needs; `--dry-run` prints the count and writes nothing.
#[test]
fn too_few_arms_for_a_finite_interval_are_announced() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("dry");
    let o = bin()
        .args(["sweep", "--grid", "gamma=50,200", "--dry-run", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let s = String::from_utf8_lossy(&o.stdout);
    assert!(
        s.contains("needs at least 72 arms per point (here 64: too few)"),
        "{s}"
    );
    assert!(!out.exists(), "a dry run writes nothing");
    let out = d.path().join("warned");
    let o = bin()
        .args(["sweep", "--grid", "gamma=50,200", "--arms-per-point", "8"])
        .args(["--set", "sim.t_end=0.5", "--set", "sim.trials=2"])
        .args(["--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("it needs at least 72 arms"), "{e}");
    let w = manifest(&out)["warnings"].to_string();
    assert!(w.contains("--arms-per-point 72"), "{w}");
    let o = bin()
        .args([
            "sweep",
            "--grid",
            "gamma=50,200",
            "--arms-per-point",
            "72",
            "--dry-run",
        ])
        .output()
        .unwrap();
    assert!(String::from_utf8_lossy(&o.stdout).contains("(here 72: enough)"));
}

/// A small two-axis grid for robust selection: 3 gains × 3 plant mismatches, 8 arms, 3 trials
/// of 0.3 s (the p50 tail error is finite and differs between points).
const ROBUST: [&str; 14] = [
    "sweep",
    "--grid",
    "gamma=50,100,200",
    "--grid",
    "mismatch=0,0.1,0.2",
    "--set",
    "sim.t_end=0.3",
    "--arms-per-point",
    "8",
    "--trials",
    "3",
    "--backend",
    "cpu",
    "--quiet",
];

/// Runs the ROBUST sweep with `extra` into `out` (objective p50-tail unless `extra` names
/// one): its stdout.
fn robust_sweep(out: &Path, extra: &[&str]) -> String {
    let objective = if extra.contains(&"--objective") {
        &[][..]
    } else {
        &["--objective", "p50-tail"][..]
    };
    let o = bin()
        .args(ROBUST)
        .args(objective)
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
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// Per point of a sweep in `out`: (gamma, mismatch, the p50 tail error of the worse joint at
/// the last trial, the share diverged there), from points.csv and summary.csv.
fn point_objectives(out: &Path) -> Vec<(String, String, f64, f64)> {
    let pts = read_csv(&out.join("points.csv"));
    let summ = read_csv(&out.join("summary.csv"));
    pts.iter()
        .map(|p| {
            let last = (summ.iter())
                .filter(|r| r["point"] == p["point"])
                .max_by_key(|r| num(r, "trial").unwrap() as u64)
                .unwrap();
            let v = num(last, "tail1_p50")
                .unwrap()
                .max(num(last, "tail2_p50").unwrap());
            let d = num(last, "diverged_fraction").unwrap();
            (p["gamma"].clone(), p["mismatch"].clone(), v, d)
        })
        .collect()
}

#[test]
fn worst_over_an_axis_ranks_the_other_axes_by_their_worst_point() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("worst");
    let stdout = robust_sweep(&out, &["--objective-over", "worst:mismatch"]);
    let per = point_objectives(&out);
    let rows = read_csv(&out.join("robust.csv"));
    assert_eq!(rows.len(), 3, "one robust point per gamma");
    let head: Vec<&str> = rows[0].keys().map(String::as_str).collect();
    for col in [
        "rank",
        "robust_point",
        "gamma",
        "axis",
        "combine",
        "members",
        "objective",
        "ci_lo",
        "ci_hi",
        "ci_coverage_at_least",
        "worst_at",
        "worst_point",
        "diverged_fraction",
        "feasible",
        "indistinguishable_from_best",
    ] {
        assert!(head.contains(&col), "robust.csv lacks {col}: {head:?}");
    }
    assert!(
        !head.contains(&"mismatch"),
        "the combined axis is no column of its own"
    );
    let mut last = f64::NEG_INFINITY;
    for (r, row) in rows.iter().enumerate() {
        assert_eq!(num(row, "rank"), Some((r + 1) as f64));
        assert_eq!(
            (row["axis"].as_str(), row["combine"].as_str()),
            ("mismatch", "worst")
        );
        assert_eq!(num(row, "members"), Some(3.0));
        // The members are the points of this gamma; the value their worst objective.
        let members: Vec<&(String, String, f64, f64)> =
            per.iter().filter(|p| p.0 == row["gamma"]).collect();
        assert_eq!(members.len(), 3);
        let worst = members
            .iter()
            .map(|m| m.2)
            .fold(f64::NEG_INFINITY, f64::max);
        let at = members.iter().position(|m| m.2 == worst).unwrap();
        assert_eq!(num(row, "objective"), Some(worst), "{row:?}");
        assert_eq!(row["worst_at"], members[at].1, "{row:?}");
        let div = members.iter().map(|m| m.3).fold(0.0, f64::max);
        assert_eq!(num(row, "diverged_fraction"), Some(div));
        let point = per
            .iter()
            .position(|p| std::ptr::eq(p, members[at]))
            .unwrap();
        assert_eq!(num(row, "worst_point"), Some(point as f64));
        let (lo, hi) = (num(row, "ci_lo").unwrap(), num(row, "ci_hi").unwrap());
        assert!(lo <= worst && worst <= hi, "{row:?}");
        // The worst of 3 members' 95% intervals: at least 1 − 4 · 2.5%, not 95%.
        assert!(
            close(num(row, "ci_coverage_at_least").unwrap(), 0.9),
            "{row:?}"
        );
        assert!(worst >= last, "ranked by the worst: {rows:?}");
        last = worst;
    }
    assert_eq!(rows[0]["indistinguishable_from_best"], "true");
    let best = read_json(&out.join("best.json"));
    assert_eq!(best["objective_over"], "worst:mismatch");
    let rb = &best["robust"];
    assert_eq!(
        (rb["axis"].as_str(), rb["combine"].as_str()),
        (Some("mismatch"), Some("worst"))
    );
    assert_eq!(
        rb["best"]["robust_point"].as_u64(),
        num(&rows[0], "robust_point").map(|x| x as u64)
    );
    assert_eq!(
        jnum(&rb["best"]["objective_value"]),
        num(&rows[0], "objective").unwrap()
    );
    assert!(rb["rule"]
        .as_str()
        .unwrap()
        .contains("coverage is at least 1 − 4 · 2.5%"));
    let m = manifest(&out);
    assert_eq!(m["objective_over"], "worst:mismatch");
    assert!(m["files"]
        .as_array()
        .unwrap()
        .iter()
        .any(|f| f == "robust.csv"));
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(
        report.contains("## Robust ranking: worst over `mismatch`"),
        "{report}"
    );
    assert!(
        stdout.contains("worst over mismatch of p50-tail"),
        "{stdout}"
    );
    assert!(stdout.contains("≥90% interval"), "{stdout}");
    assert!(
        stdout.contains("coverage at least 90%, not 95%"),
        "{stdout}"
    );
    assert!(report.contains("| ≥90% interval |"), "{report}");
    assert!(close(jnum(&rb["ci_coverage_at_least"]), 0.9));

    // The per-point outputs are those of the same sweep without robust selection.
    let single = dir.path().join("single");
    robust_sweep(&single, &[]);
    crate::common::same_files(
        &out,
        &single,
        &[
            "points.csv",
            "summary.csv",
            "convergence.csv",
            "trials.csv",
            "heatmap.svg",
            "profile.svg",
            "convergence.svg",
            "hist_t_track.svg",
        ],
    );
    assert!(!single.join("robust.csv").exists());
    let plain = read_json(&single.join("best.json"));
    assert_eq!(plain["ranking"], best["ranking"]);
    assert!(plain.get("robust").is_none());

    // The mean over the axis: the members' mean, no worst_at.
    let mean = dir.path().join("mean");
    robust_sweep(&mean, &["--objective-over", "mean:plant.mismatch"]);
    for row in read_csv(&mean.join("robust.csv")) {
        let v: Vec<f64> = per
            .iter()
            .filter(|p| p.0 == row["gamma"])
            .map(|p| p.2)
            .collect();
        let want = v.iter().sum::<f64>() / v.len() as f64;
        assert!(
            close(num(&row, "objective").unwrap(), want),
            "{row:?} against {v:?}"
        );
        assert_eq!(
            (row["combine"].as_str(), row["worst_at"].as_str()),
            ("mean", "")
        );
        assert!(
            close(num(&row, "ci_coverage_at_least").unwrap(), 0.85),
            "{row:?}"
        );
    }
    // Iterations to converge are per point, not per trial: their worst over an axis is
    // meaningful, and allowed.
    let itc = dir.path().join("itc");
    robust_sweep(
        &itc,
        &[
            "--objective",
            "itc-p50",
            "--objective-over",
            "worst:mismatch",
        ],
    );
    assert_eq!(read_csv(&itc.join("robust.csv")).len(), 3);
}

#[test]
fn a_robust_point_with_a_failing_member_is_never_as_good_as_the_best() {
    // DIV: Γ = 2500 diverges on 31 of 32 arms. Over the window factor `a`, each Γ is one
    // robust point; under --max-diverged 0.1 the Γ = 2500 one is infeasible, ranks last and
    // is not ≈, though over its survivors its worst objective is the lowest.
    let dir = tempfile::tempdir().unwrap();
    let (_, out, _) = div_sweep(
        dir.path(),
        "robust",
        &[
            "--objective-trial",
            "1",
            "--max-diverged",
            "0.1",
            "--objective-over",
            "worst:a",
        ],
    );
    let rows = read_csv(&out.join("robust.csv"));
    assert_eq!(rows.len(), 3);
    let last = &rows[2];
    assert_eq!(last["gamma"], "2500");
    assert_eq!(
        (last["feasible"].as_str(), last["worse_by"].as_str()),
        ("false", "infeasible")
    );
    assert_eq!(last["indistinguishable_from_best"], "false");
    assert!(num(last, "diverged_fraction").unwrap() > 0.9);
    assert!(rows[..2].iter().all(|r| r["feasible"] == "true"));
    assert!(num(last, "objective").unwrap() < num(&rows[0], "objective").unwrap());
    // Without the constraint the failed arms count as +∞: the worst is +∞, worse than a finite best.
    let (_, out, _) = div_sweep(dir.path(), "plain", &["--objective-over", "worst:a"]);
    let rows = read_csv(&out.join("robust.csv"));
    assert_eq!(
        (rows[2]["gamma"].as_str(), rows[2]["objective"].as_str()),
        ("2500", "inf")
    );
    assert_eq!(rows[2]["worse_by"], "objective-infinite");
}

#[test]
fn bad_robust_selections_are_one_line_errors() {
    let two = ["--grid", "gamma=50,100", "--grid", "mismatch=0,0.1"];
    let with = |over: &'static str| -> Vec<&'static str> {
        let mut v = two.to_vec();
        v.extend(["--objective-over", over]);
        v
    };
    refuse(
        &with("worst:h"),
        "--objective-over worst:h: `h` is not an axis of the grid (axes: gamma, mismatch)",
    );
    refuse(
        &with("worst:"),
        "--objective-over worst:: no axis after the colon",
    );
    refuse(
        &with("best:gamma"),
        "--objective-over best:gamma: `best` is no combination",
    );
    refuse(&with("single:gamma"), "`single` is no combination");
    refuse(
        &[
            "--grid",
            "mismatch=0,0.1",
            "--objective-over",
            "worst:mismatch",
        ],
        "the grid has no axis besides `mismatch`: nothing to choose between",
    );
    refuse(
        &[
            "--grid",
            "gamma=50",
            "--grid",
            "mismatch=0,0.1",
            "--objective-over",
            "mean:mismatch",
        ],
        "1 combination of values",
    );
    let mut tune = crate::common::SMALL_TUNE.to_vec();
    tune.extend([
        "--objective-over",
        "worst:gamma",
        "--backend",
        "cpu",
        "--quiet",
    ]);
    crate::common::refused(
        &tune,
        "--objective-over worst:gamma: tune takes single, worst or mean",
    );
}
