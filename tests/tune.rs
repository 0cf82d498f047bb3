//! `ilcsweep tune` through the real binary: on the paper's preset over a grid whose exhaustive
//! sweep's best is known, the race finds a candidate the sweep's paired test cannot tell from
//! that best, with at most a quarter of the sweep's arm-steps; resume and chunking give the same
//! files; bad input is one line and exit 2 with nothing written.

use std::path::Path;

use assert_cmd::Command;

fn bin() -> Command {
    Command::cargo_bin("ilcsweep").unwrap()
}

const GRID: [&str; 6] = [
    "--grid",
    "gamma=25,50,100,200,400",
    "--grid",
    "a=1,1.25,1.5",
    "--grid",
    "h=0.02,0.05,0.1",
];
const SHORT: [&str; 6] = ["--set", "sim.t_end=2", "--backend", "cpu", "-q", "--out"];

fn json(p: &Path) -> serde_json::Value {
    serde_json::from_str(&std::fs::read_to_string(p).unwrap()).unwrap()
}

fn run(args: &[&str], out: &Path) {
    let o = bin().args(args).args(SHORT).arg(out).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
}

#[test]
fn tune_finds_the_grids_best_with_a_quarter_of_its_arm_steps() {
    let d = tempfile::tempdir().unwrap();
    let (sw, tu) = (d.path().join("sweep"), d.path().join("tune"));
    let mut s = vec!["sweep", "--arms-per-point", "64"];
    s.extend(GRID);
    run(&s, &sw);
    let grid_steps = json(&sw.join("manifest.json"))["timings"]["arm_steps"]
        .as_u64()
        .unwrap();
    let same: Vec<u64> = json(&sw.join("best.json"))["indistinguishable_from_best"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_u64().unwrap())
        .collect();
    assert!(!same.is_empty());
    let budget = (grid_steps / 4).to_string();
    let mut t = vec!["tune", "--budget", &budget];
    t.extend(GRID);
    run(&t, &tu);
    let man = json(&tu.join("manifest.json"));
    let spent = man["arm_steps"].as_u64().unwrap();
    assert!(spent * 4 <= grid_steps, "{spent} of {grid_steps}");
    // The candidates are the grid's points in the same order: the numbers match.
    let best = json(&tu.join("best.json"));
    let b = best["best"]["candidate"].as_u64().unwrap();
    assert!(
        same.contains(&b),
        "tune's best {b}, the sweep's ≈ best {same:?}"
    );
    assert!(best["best"]["objective_ci95"].is_array());
    assert!(["budget", "one-left"].contains(&man["stop"].as_str().unwrap()));
    for f in [
        "candidates.csv",
        "rounds.csv",
        "report.md",
        "race.svg",
        "convergence.svg",
    ] {
        assert!(tu.join(f).exists(), "{f}");
    }
    let cands = std::fs::read_to_string(tu.join("candidates.csv")).unwrap();
    assert_eq!(cands.lines().count(), 46);
    assert!(std::fs::read_to_string(tu.join("report.md"))
        .unwrap()
        .contains("stopped: "));
}

#[test]
fn tune_resumes_and_does_not_depend_on_chunks() {
    let d = tempfile::tempdir().unwrap();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    let t = [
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
    run(&t, &a);
    let mut chunked = t.to_vec();
    chunked.extend(["--chunk", "5"]);
    run(&chunked, &b);
    let files = ["candidates.csv", "rounds.csv", "best.json", "race.svg"];
    let read = |dir: &Path, f: &str| std::fs::read(dir.join(f)).unwrap();
    // An interrupted tune in b: the last round's last chunks and every final file gone, the
    // manifest back to running.
    let rounds = b.join("rounds");
    let last = std::fs::read_dir(&rounds).unwrap().count();
    let last_dir = rounds.join(format!("{last:02}")).join("chunks");
    let mut states: Vec<_> = std::fs::read_dir(&last_dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .collect();
    states.sort();
    assert!(states.len() >= 2);
    std::fs::remove_file(states.last().unwrap()).unwrap();
    for f in files {
        std::fs::remove_file(b.join(f)).unwrap();
    }
    let mut m = json(&b.join("manifest.json"));
    m["status"] = "running".into();
    std::fs::write(b.join("manifest.json"), m.to_string()).unwrap();
    let o = bin().args(["tune", "--resume"]).arg(&b).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for f in files {
        assert_eq!(read(&a, f), read(&b, f), "{f}");
    }
}

#[test]
fn bad_input_is_one_line_and_writes_nothing() {
    let d = tempfile::tempdir().unwrap();
    for (args, want) in [
        (vec!["--space", "gamma=400:20"], "--space gamma=400:20"),
        (vec!["--space", "gama=1:2"], "gama"),
        (vec!["--space", "a=1:2", "--budget", "10"], "--budget 10"),
        (
            vec!["--space", "a=1:2", "--candidates", "1"],
            "--candidates 1",
        ),
        (vec![], "--space"),
        (vec!["--space", "a=1:2", "--shard", "1/2"], "--shard 1/2"),
        (vec!["--space", "a=1:2", "--rows", "csv"], "--rows csv"),
    ] {
        let out = d.path().join("x");
        let o = bin()
            .arg("tune")
            .args(&args)
            .args(["--backend", "cpu", "--out"])
            .arg(&out)
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
        assert_eq!(err.trim().lines().count(), 1, "{err}");
        assert!(err.contains(want), "{args:?}: {err}");
        assert!(!out.exists(), "{args:?}");
    }
}
