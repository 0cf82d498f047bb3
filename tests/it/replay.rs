//! Replay: `trace --from DIR --arm I [--point P]` reproduces one arm of a finished `run` or
//! `sweep` (its initial states, perturbed plant, noise and grid point), checked against DIR's
//! trials.csv; the trace's new columns; `--rows-plant`; and the refusals.
//!
//! Tolerance of the comparisons: none (exact equality of the f64 values). The run uses
//! `--backend cpu`, the f64 CPU engine, and trace runs the same f64 `rollout_trial` on the same
//! `ArmJob` (the same inputs in the same order), and floats in trials.csv are written in their
//! shortest round-trip form, so any difference at all means the replay is not the same arm.

use std::collections::BTreeMap;
use std::path::Path;

use crate::common::bin;

fn read(p: &Path) -> String {
    std::fs::read_to_string(p).unwrap_or_else(|e| panic!("{}: {e}", p.display()))
}

/// A small, noisy, mismatched configuration under the paper's literal law (reference = next).
const SMALL: [&str; 12] = [
    "--trials",
    "3",
    "--set",
    "sim.t_end=1",
    "--set",
    "plant.mismatch=0.2",
    "--set",
    "plant.noise_q=0.001",
    "--set",
    "plant.noise_qd=0.01",
    "--set",
    "law.reference=next",
];

const METRICS: [&str; 9] = [
    "sup1", "sup2", "rms1", "rms2", "tail1", "tail2", "end1", "end2", "t_track",
];
const PLANT: [&str; 9] = [
    "plant_m1",
    "plant_m2",
    "plant_l1",
    "plant_l2",
    "plant_lc1",
    "plant_lc2",
    "plant_i1",
    "plant_i2",
    "plant_g",
];

/// A CSV file as rows of column name → value.
fn table(p: &Path) -> Vec<BTreeMap<String, String>> {
    let text = read(p);
    let mut lines = text.lines();
    let head: Vec<&str> = lines.next().unwrap().split(',').collect();
    lines
        .map(|l| {
            head.iter()
                .zip(l.split(','))
                .map(|(h, v)| (h.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

fn num(row: &BTreeMap<String, String>, col: &str) -> f64 {
    let v = row.get(col).unwrap_or_else(|| panic!("no column {col}"));
    v.parse()
        .unwrap_or_else(|_| panic!("{col} = `{v}` is not a number"))
}

fn ok(args: &[&str], out: &Path) -> String {
    let o = bin().args(args).arg("--out").arg(out).output().unwrap();
    assert!(
        o.status.success(),
        "{args:?}: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

/// The rows of `arm` (and `point`) in a trials.csv, in file order (trial after trial).
fn arm_rows(
    rows: &[BTreeMap<String, String>],
    point: Option<&str>,
    arm: &str,
) -> Vec<BTreeMap<String, String>> {
    rows.iter()
        .filter(|r| r["arm"] == arm && point.is_none_or(|p| r["point"] == p))
        .cloned()
        .collect()
}

/// Replays `arm` (at `point`) of `dir` and checks the trace against DIR/trials.csv: the same
/// initial states, plant and metrics, exactly; and trace.csv against the trace's own metrics.
fn replay_matches(dir: &Path, point: Option<&str>, arm: &str, trials: usize) {
    let out = dir.with_file_name(format!("trace-{}-{arm}", point.unwrap_or("run")));
    let mut args = vec!["trace", "--from", dir.to_str().unwrap(), "--arm", arm];
    if let Some(p) = point {
        args.extend(["--point", p]);
    }
    let stdout = ok(&args, &out);
    assert!(
        stdout.contains("max |difference| = 0e0") && stdout.contains("other: 0 trials"),
        "{stdout}"
    );
    let want = arm_rows(&table(&dir.join("trials.csv")), point, arm);
    let got = table(&out.join("trials.csv"));
    assert_eq!(want.len(), trials);
    assert_eq!(got.len(), trials);
    for (w, g) in want.iter().zip(&got) {
        assert_eq!(
            w["diverged"], "0",
            "pick a configuration that does not diverge"
        );
        assert_eq!(g["diverged"], "0");
        for c in ["q1_0", "q2_0", "qd1_0", "qd2_0"]
            .iter()
            .chain(&METRICS)
            .chain(&PLANT)
        {
            assert_eq!(num(w, c), num(g, c), "arm {arm} trial {} {c}", w["trial"]);
        }
    }
    // trace.csv is the same rollout: trials numbered from 1, each starting from its recorded
    // state, and its true error's sup over the trial is that trial's sup metric, exactly.
    let trace = table(&out.join("trace.csv"));
    for (j, w) in want.iter().enumerate() {
        let k = (j + 1).to_string();
        let rows: Vec<_> = trace.iter().filter(|r| r["trial"] == k).collect();
        assert_eq!(rows.len(), 1001, "trial {k}");
        assert_eq!(num(rows[0], "q1"), num(w, "q1_0"));
        assert_eq!(num(rows[0], "qd2"), num(w, "qd2_0"));
        for e in [1, 2] {
            let sup = rows
                .iter()
                .map(|r| num(r, &format!("e{e}")).abs())
                .fold(0.0, f64::max);
            assert_eq!(sup, num(w, &format!("sup{e}")), "trial {k} sup{e}");
        }
    }
    let man: serde_json::Value = serde_json::from_str(&read(&out.join("manifest.json"))).unwrap();
    assert_eq!(
        man["x0"].as_array().unwrap().len(),
        trials + 1,
        "reference = next: the state after the last trial too"
    );
    assert_eq!(
        man["replay"]["agreement_with_trials_csv"]["values"],
        9 * trials
    );
}

#[test]
fn trace_from_a_run_replays_each_arm_exactly() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let mut args = vec![
        "run",
        "--arms",
        "5",
        "--backend",
        "cpu",
        "-q",
        "--rows-plant",
    ];
    args.extend(SMALL);
    // A value that JSON must read back exactly (serde_json's default float parsing is 1 ulp
    // off for it; the replay reads the configuration from manifest.json).
    args.extend(["--set", "law.h=0.11935154727148345"]);
    ok(&args, &run);
    let rows = table(&run.join("trials.csv"));
    assert_eq!(rows.len(), 15);
    // The plant is per arm: the same in each of its trials, another for another arm.
    assert_eq!(rows[0]["plant_m1"], rows[2]["plant_m1"]);
    assert_ne!(rows[0]["plant_m1"], rows[3]["plant_m1"]);
    for arm in ["0", "3", "4"] {
        replay_matches(&run, None, arm, 3);
    }
}

/// A sweep of 2 × 2 points of 3 arms each, on the CPU, with [`SMALL`]'s horizon.
fn sweep_2x2() -> Vec<&'static str> {
    let mut args = vec![
        "sweep",
        "--grid",
        "gamma=100,200",
        "--grid",
        "h=0.05,0.1",
        "--arms-per-point",
        "3",
        "--backend",
        "cpu",
        "-q",
    ];
    args.extend(SMALL);
    args
}

#[test]
fn trace_from_a_sweep_replays_the_point_and_arm() {
    let dir = tempfile::tempdir().unwrap();
    let sw = dir.path().join("sweep");
    let mut args = sweep_2x2();
    args.push("--rows-plant");
    ok(&args, &sw);
    for (point, arm) in [("0", "2"), ("3", "2"), ("2", "0")] {
        replay_matches(&sw, Some(point), arm, 3);
    }
    // Common random numbers: arm 2 has the same plant at every point, and other metrics.
    let a = table(&dir.path().join("trace-0-2").join("trials.csv"));
    let b = table(&dir.path().join("trace-3-2").join("trials.csv"));
    assert_eq!(a[0]["plant_m2"], b[0]["plant_m2"]);
    assert_eq!(a[0]["q1_0"], b[0]["q1_0"]);
    assert_ne!(a[0]["rms1"], b[0]["rms1"]);
    assert_eq!(a[0]["point"], "0");
}

#[test]
fn trace_from_a_parquet_sweep_replays_the_arm_as_from_csv() {
    let dir = tempfile::tempdir().unwrap();
    let (csv, pq) = (dir.path().join("csv"), dir.path().join("pq"));
    let args = sweep_2x2();
    ok(&args, &csv);
    // Small chunks: several row groups, most of which the arm's statistics rule out.
    ok(
        &[&args[..], &["--rows", "parquet", "--chunk", "4"]].concat(),
        &pq,
    );
    assert!(!pq.join("trials.csv").exists() && pq.join("trials.parquet").exists());
    for (point, arm) in [("0", "2"), ("3", "1"), ("2", "0")] {
        let trace = |from: &Path, tag: &str| {
            let out = dir.path().join(format!("{tag}-{point}-{arm}"));
            let args = [
                "trace",
                "--from",
                from.to_str().unwrap(),
                "--point",
                point,
                "--arm",
                arm,
            ];
            (ok(&args, &out), out)
        };
        let (said, from_pq) = trace(&pq, "pq");
        assert!(
            said.contains("compared with its trials.parquet")
                && said.contains("27 metric values")
                && said.contains("max |difference| = 0e0")
                && said.contains("other: 0 trials"),
            "{said}"
        );
        let (_, from_csv) = trace(&csv, "csv");
        for f in ["trials.csv", "trace.csv"] {
            assert_eq!(read(&from_pq.join(f)), read(&from_csv.join(f)), "{f}");
        }
    }
}

#[test]
fn rows_plant_is_off_by_default_and_records_the_perturbed_plant() {
    let dir = tempfile::tempdir().unwrap();
    let base = ["--arms", "2", "--trials", "1", "--backend", "cpu", "-q"];
    let quick = ["--set", "sim.t_end=0.2", "--set", "plant.mismatch=0.3"];
    let plain = dir.path().join("plain");
    ok(&[&["run"][..], &base, &quick].concat(), &plain);
    let plant = dir.path().join("plant");
    ok(
        &[&["run", "--rows-plant"][..], &base, &quick].concat(),
        &plant,
    );
    let (a, b) = (
        read(&plain.join("trials.csv")),
        read(&plant.join("trials.csv")),
    );
    assert_eq!(
        a.lines().next().unwrap(),
        "arm,trial,q1_0,q2_0,qd1_0,qd2_0,sup1,sup2,rms1,rms2,tail1,tail2,end1,end2,t_track,diverged"
    );
    assert_eq!(
        b.lines().next().unwrap(),
        format!("{},{}", a.lines().next().unwrap(), PLANT.join(","))
    );
    // The default columns are unchanged; the plant is within ±30% of eq. 33's.
    for (la, lb) in a.lines().zip(b.lines()).skip(1) {
        assert!(lb.starts_with(&format!("{la},")), "{lb}");
    }
    for r in table(&plant.join("trials.csv")) {
        let (m1, l2, g) = (num(&r, "plant_m1"), num(&r, "plant_l2"), num(&r, "plant_g"));
        assert!((0.7..=1.3).contains(&m1) && m1 != 1.0, "{m1}");
        assert!((0.35..=0.65).contains(&l2) && l2 != 0.5, "{l2}");
        assert!((6.867..=12.753).contains(&g), "{g}");
    }
}

#[test]
fn trace_csv_has_the_measurement_the_rectifying_term_and_the_window() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("t");
    let args = [
        "trace",
        "--x0",
        "0.1,0.9,2.5,0.2",
        "--trials",
        "3",
        "--set",
        "sim.t_end=0.5",
        "--set",
        "plant.noise_q=0.001",
    ];
    ok(&args, &out);
    let text = read(&out.join("trace.csv"));
    assert_eq!(
        text.lines().next().unwrap(),
        "trial,t,q1,q2,qd1,qd2,yd1,yd2,e1,e2,v1,v2,u1,u2,qm1,qm2,qdm1,qdm2,rect1,rect2,window"
    );
    let rows = table(&out.join("trace.csv"));
    assert_eq!(rows.len(), 3 * 501);
    for (j, w) in [(1, 0.1), (2, 0.05), (3, 0.025)] {
        let trial: Vec<_> = rows
            .iter()
            .filter(|r| r["trial"] == j.to_string())
            .collect();
        assert_eq!(trial.len(), 501, "trial {j}");
        assert!(
            trial.iter().all(|r| num(r, "window") == w),
            "window of trial {j}"
        );
        // Noise on q only: the measured q differs from the true one, q̇ does not.
        let r0 = trial[0];
        assert_ne!(num(r0, "qm1"), num(r0, "q1"));
        assert_eq!(num(r0, "qdm1"), num(r0, "qd1"));
        // The rectifying pulse: nonzero inside its window, zero after it.
        assert_ne!(num(r0, "rect1"), 0.0);
        let after = trial.iter().find(|r| num(r, "t") > w + 1e-9).unwrap();
        assert_eq!((num(after, "rect1"), num(after, "rect2")), (0.0, 0.0));
        // At t = T nothing is measured or commanded.
        let last = trial[500];
        for c in ["v1", "u2", "qm1", "qdm2", "rect1"] {
            assert_eq!(last[c], "", "{c} at t = T");
        }
    }
    let svg = read(&out.join("trace.svg"));
    assert!(
        svg.contains("|e1| (rad)") && svg.contains("|e2| trial 3"),
        "log panels"
    );
    assert!(svg.contains("10⁻"), "decade ticks of the log scale");
    assert!(
        svg.contains("q1 trial 1") && !svg.contains("trial 0"),
        "trials from 1"
    );
}

#[test]
fn one_x0_is_the_same_state_in_every_trial_and_a_wrong_count_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let x = "0.2,0.8,0,0";
    let base = ["trace", "--trials", "2", "--set", "sim.t_end=0.2"];
    let once = dir.path().join("once");
    ok(&[&base[..], &["--x0", x]].concat(), &once);
    // reference = next (the default): two trials need three states.
    let each = dir.path().join("each");
    ok(
        &[&base[..], &["--x0", x, "--x0", x, "--x0", x]].concat(),
        &each,
    );
    assert_eq!(read(&once.join("trace.csv")), read(&each.join("trace.csv")));
    fails_with(
        &[&base[..], &["--x0", x, "--x0", x]].concat(),
        "--x0 given 2 times: give it once (the same state in every trial) or 3 times (one per trial of sim.trials = 2, plus the state after the last trial",
    );
    fails_with(
        &[&base[..], &["--x0", x, "--x0", x, "--x0", x, "--x0", x]].concat(),
        "--x0 given 4 times",
    );
    let desired = [&base[..], &["--set", "law.reference=desired"]].concat();
    ok(
        &[&desired[..], &["--x0", x, "--x0", x]].concat(),
        &dir.path().join("desired"),
    );
    fails_with(
        &[&desired[..], &["--x0", x, "--x0", x, "--x0", x]].concat(),
        "--x0 given 3 times: give it once (the same state in every trial) or 2 times (one per trial of sim.trials = 2)",
    );
}

/// Runs a command refused as bad input: exit 2, one line on stderr containing `needle`, no output.
fn fails_with(args: &[&str], needle: &str) {
    crate::common::refused(args, needle);
}

#[test]
fn bad_replays_are_one_line_naming_the_flag_and_value() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let quick = [
        "--trials",
        "2",
        "--set",
        "sim.t_end=0.2",
        "--backend",
        "cpu",
        "-q",
    ];
    ok(&[&["run", "--arms", "3"][..], &quick].concat(), &run);
    let sw = dir.path().join("sw");
    ok(
        &[
            &["sweep", "--grid", "gamma=100,200", "--arms-per-point", "2"][..],
            &quick,
        ]
        .concat(),
        &sw,
    );
    let (r, s) = (run.to_str().unwrap(), sw.to_str().unwrap());
    fails_with(&["trace", "--from", r, "--arm", "3"], "--arm 3:");
    fails_with(&["trace", "--from", r, "--arm", "1.5"], "--arm 1.5:");
    fails_with(&["trace", "--from", r], "--arm: --from DIR needs");
    fails_with(
        &["trace", "--from", r, "--arm", "0", "--point", "0"],
        "--point 0:",
    );
    fails_with(&["trace", "--from", s, "--arm", "0"], "--point: ");
    fails_with(
        &["trace", "--from", s, "--arm", "0", "--point", "2"],
        "--point 2:",
    );
    fails_with(
        &["trace", "--from", s, "--arm", "2", "--point", "1"],
        "--arm 2:",
    );
    fails_with(
        &["trace", "--from", s, "--arm", "0", "--point", "x"],
        "--point x:",
    );
    let nowhere = dir.path().join("nowhere");
    let nowhere = nowhere.to_str().unwrap();
    fails_with(&["trace", "--from", nowhere, "--arm", "0"], "--from ");
    let empty = dir.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    fails_with(
        &["trace", "--from", empty.to_str().unwrap(), "--arm", "0"],
        "no manifest.json",
    );
    for extra in [
        &["--set", "law.a=3"][..],
        &["--trials", "5"],
        &["--seed", "2"],
        &["--x0", "0,0,0,0"],
    ] {
        fails_with(
            &[&["trace", "--from", r, "--arm", "0"][..], extra].concat(),
            &format!("{}: not with --from DIR", extra.join(" ")),
        );
    }
    fails_with(
        &["trace", "--x0", "0,0,0,0", "--arm", "1"],
        "--arm 1: only with --from",
    );
    fails_with(&["trace"], "--x0: give the initial state");
    // A trace's own output is not a run to replay.
    let t = dir.path().join("t");
    ok(&["trace", "--from", r, "--arm", "1"], &t);
    fails_with(
        &["trace", "--from", t.to_str().unwrap(), "--arm", "0"],
        "manifest.json is of `trace`",
    );
}

#[test]
fn a_replay_that_would_not_be_the_same_arm_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let quick = [
        "--trials",
        "2",
        "--set",
        "sim.t_end=0.2",
        "--backend",
        "cpu",
        "-q",
    ];
    ok(&[&["run", "--arms", "2"][..], &quick].concat(), &run);
    let r = run.to_str().unwrap();
    // Another seed in the manifest draws other initial states than trials.csv holds.
    let man = read(&run.join("manifest.json"));
    let edited = man.replacen("\"seed\": 1", "\"seed\": 2", 2);
    assert_ne!(man, edited);
    std::fs::write(run.join("manifest.json"), &edited).unwrap();
    fails_with(
        &["trace", "--from", r, "--arm", "1"],
        "arm 1's trial 1 starts from",
    );
    std::fs::write(run.join("manifest.json"), &man).unwrap();
    ok(&["trace", "--from", r, "--arm", "1"], &dir.path().join("t"));
    std::fs::remove_file(run.join("trials.csv")).unwrap();
    fails_with(&["trace", "--from", r, "--arm", "1"], "no trials.csv");
}
