//! `run --point DIR[#RANK|@POINT]` (issue 23, item 5): a sweep's point or a tune's candidate
//! re-run at full precision, equal to the same values given with `--set`, with `--set` on top.

use std::path::Path;

use crate::common::{bin, manifest, ok, read_json, same_files};

/// A small, quick configuration on the CPU engine.
fn quick() -> Vec<String> {
    [
        "--backend",
        "cpu",
        "-q",
        "--trials",
        "2",
        "--set",
        "sim.t_end=0.5",
    ]
    .map(String::from)
    .to_vec()
}

fn run(extra: &[&str], out: &Path) {
    let mut args = vec!["run".to_string()];
    args.extend(quick());
    ok(&args, extra, out);
}

/// `run` with `args` is refused: exit 2, one line naming `needle`, nothing written.
fn refused(args: &[&str], needle: &str) {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("never");
    let o = bin()
        .arg("run")
        .args(quick())
        .args(args)
        .arg("--out")
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
    assert!(!out.exists());
}

fn bits(v: &serde_json::Value) -> u64 {
    v.as_f64().unwrap().to_bits()
}

#[test]
fn a_tuned_candidate_reruns_bit_for_bit() {
    let dir = tempfile::tempdir().unwrap();
    let tune = dir.path().join("tune");
    let mut args = vec!["tune".to_string()];
    args.extend(quick());
    let space = [
        "--space",
        "gamma=50:400:log",
        "--space",
        "h=0.02:0.2",
        "--candidates",
        "4",
        "--first-arms",
        "4",
        "--max-rounds",
        "1",
    ];
    ok(&args, &space, &tune);
    let best = read_json(&tune.join("best.json"));
    let c = best["best"]["candidate"].as_u64().unwrap() as usize;
    let cands = &manifest(&tune)["identity"]["study"]["candidates"];
    let (gamma, h) = (&cands[0]["values"][c], &cands[1]["values"][c]);
    // A design value has every digit: copying it by hand to 6 digits would not be it.
    let g = gamma.as_f64().unwrap();
    assert_ne!(
        format!("{g:.6}").parse::<f64>().unwrap().to_bits(),
        g.to_bits()
    );

    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(
        &["--point", &format!("{}#1", tune.display()), "--arms", "6"],
        &a,
    );
    let set_g = format!("gamma={g}");
    let set_h = format!("h={}", h.as_f64().unwrap());
    run(&["--set", &set_g, "--set", &set_h, "--arms", "6"], &b);
    same_files(&a, &b, &["summary.csv", "trials.csv"]);
    let cfg = &manifest(&a)["config"];
    for k in ["gamma_p", "gamma_d"] {
        assert_eq!(bits(&cfg["law"][k][0]), bits(gamma));
        assert_eq!(bits(&cfg["law"][k][1]), bits(gamma));
    }
    assert_eq!(bits(&cfg["law"]["h"]), bits(h));
    assert_eq!(
        manifest(&a)["from_point"]["candidate"],
        serde_json::json!(c)
    );
    // @N names the candidate as candidates.csv numbers it.
    let n = dir.path().join("n");
    run(
        &["--point", &format!("{}@{c}", tune.display()), "--arms", "6"],
        &n,
    );
    same_files(&a, &n, &["summary.csv"]);
}

#[test]
fn a_sweep_point_reruns_as_it_ran_with_set_on_top() {
    let dir = tempfile::tempdir().unwrap();
    let sw = dir.path().join("sw");
    let mut args = vec!["sweep".to_string()];
    args.extend(quick());
    let grid = [
        "--grid",
        "gamma=100,400",
        "--grid",
        "law.rectify=shrinking,fixed",
        "--arms-per-point",
        "6",
    ];
    ok(&args, &grid, &sw);
    // Point 3 is gamma=400, law.rectify=fixed (the last axis varies fastest).
    let (a, b) = (dir.path().join("a"), dir.path().join("b"));
    run(&["--point", &format!("{}@3", sw.display())], &a);
    run(
        &[
            "--set",
            "gamma=400",
            "--set",
            "law.rectify=fixed",
            "--arms",
            "6",
        ],
        &b,
    );
    same_files(&a, &b, &["summary.csv", "trials.csv"]);
    assert_eq!(manifest(&a)["config"]["sim"]["arms"], serde_json::json!(6));
    // The run is the point as it ran: its summary.csv is the sweep's rows of point 3 without
    // the `point` and axis columns.
    let lines = |p: &Path| -> Vec<String> {
        let t = std::fs::read_to_string(p).unwrap();
        t.lines().map(String::from).collect()
    };
    let strip = |l: &str| l.splitn(4, ',').nth(3).unwrap().to_string();
    let sweep = lines(&sw.join("summary.csv"));
    let mut want = vec![strip(&sweep[0])];
    want.extend(
        sweep[1..]
            .iter()
            .filter(|l| l.starts_with("3,"))
            .map(|l| strip(l)),
    );
    assert_eq!(lines(&a.join("summary.csv")), want);
    // Rank 1 is best.json's best point.
    let best = read_json(&sw.join("best.json"))["best"]["point"]
        .as_u64()
        .unwrap();
    let (r, p) = (dir.path().join("r"), dir.path().join("p"));
    run(&["--point", &format!("{}#1", sw.display())], &r);
    run(&["--point", &format!("{}@{best}", sw.display())], &p);
    same_files(&r, &p, &["summary.csv"]);
    // --set applies after the point.
    let s = dir.path().join("s");
    run(
        &[
            "--point",
            &format!("{}@3", sw.display()),
            "--set",
            "law.a=3",
        ],
        &s,
    );
    let cfg = &manifest(&s)["config"];
    assert_eq!(cfg["law"]["a"], serde_json::json!(3.0));
    assert_eq!(cfg["law"]["rectify"], serde_json::json!("fixed"));
    assert_eq!(cfg["law"]["gamma_p"], serde_json::json!([400.0, 400.0]));

    let at = |s: &str| format!("{}{s}", sw.display());
    refused(&["--point", &at("@4")], "points 0 to 3");
    refused(&["--point", &at("#0")], "ranks are numbered from 1");
    refused(&["--point", &at("#99")], "best.json `ranking` ranks");
    refused(&["--point", &at("@x")], "expected DIR, DIR@POINT");
    refused(
        &["--point", "/nonexistent/sw@1"],
        "--point /nonexistent/sw@1",
    );
    refused(
        &["--point", &at("@1"), "--preset", "nope"],
        "--point with --preset",
    );
    let r = r.display().to_string();
    refused(&["--point", &r], "holds a `run`, not a sweep or a tune");
}
