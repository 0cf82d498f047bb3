//! `ilcsweep tune` through the real binary: on the paper's preset over a grid whose exhaustive
//! sweep's best is known, the race finds a candidate the sweep's paired test cannot tell from
//! that best, with at most a quarter of the sweep's arm-steps; resume, chunking and shards give
//! the same files; bad input is one line and exit 2 with nothing written.

use std::path::Path;

use crate::common::{bin, read_json};

const GRID: [&str; 6] = [
    "--grid",
    "gamma=25,50,100,200,400",
    "--grid",
    "a=1,1.25,1.5",
    "--grid",
    "h=0.02,0.05,0.1",
];
const SHORT: [&str; 6] = ["--set", "sim.t_end=2", "--backend", "cpu", "-q", "--out"];

const SMALL: [&str; 9] = crate::common::SMALL_TUNE;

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
    let grid_steps = read_json(&sw.join("manifest.json"))["timings"]["arm_steps"]
        .as_u64()
        .unwrap();
    let same: Vec<u64> = read_json(&sw.join("best.json"))["indistinguishable_from_best"]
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
    let man = read_json(&tu.join("manifest.json"));
    let spent = man["arm_steps"].as_u64().unwrap();
    assert!(spent * 4 <= grid_steps, "{spent} of {grid_steps}");
    // The candidates are the grid's points in the same order: the numbers match.
    let best = read_json(&tu.join("best.json"));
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
    let t = SMALL;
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
    let mut m = read_json(&b.join("manifest.json"));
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
        (
            vec!["--space", "a=1:2", "--shard", "1/2", "--force"],
            "--force with --shard",
        ),
        (vec!["--space", "a=1:2", "--shard", "3/2"], "--shard 3/2"),
        (
            // Every arm's values, exact, over 12 rounds of 4,096 × 10⁶ units: far past memory.
            vec![
                "--space",
                "a=1:2",
                "--candidates",
                "4096",
                "--first-arms",
                "1000000",
            ],
            "--first-arms",
        ),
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

/// The last line a command printed on stdout.
fn last_line(o: &std::process::Output) -> String {
    let s = String::from_utf8_lossy(&o.stdout);
    s.lines().last().unwrap_or_default().to_string()
}

/// Every file under `dir` (relative path, bytes), to see that a command wrote nothing.
fn tree(dir: &Path) -> Vec<(String, Vec<u8>)> {
    let mut out = Vec::new();
    let mut todo = vec![dir.to_path_buf()];
    while let Some(d) = todo.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                todo.push(p);
            } else {
                let rel = p.strip_prefix(dir).unwrap().display().to_string();
                out.push((rel, std::fs::read(&p).unwrap()));
            }
        }
    }
    out.sort();
    out
}

#[test]
fn shards_of_a_tune_share_its_directory_and_give_the_same_files() {
    let d = tempfile::tempdir().unwrap();
    let (whole, sh) = (d.path().join("whole"), d.path().join("sharded"));
    let mut t = SMALL.to_vec();
    t.extend(["--chunk", "5"]);
    run(&t, &whole);
    let shard = |i: u32| {
        let o = bin()
            .args(&t)
            .args(["--shard", &format!("{i}/3")])
            .args(SHORT)
            .arg(&sh)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        last_line(&o)
    };
    let dry = || {
        let o = bin()
            .args(["tune", "--dry-run", "--resume"])
            .arg(&sh)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        last_line(&o)
    };
    // Round 1 in three shards, shard 2 interrupted after its first chunk (its others removed)
    // and run again: it resumes its part.
    for i in 1..=3 {
        shard(i);
    }
    let chunks = sh.join("rounds/01/chunks");
    let n = std::fs::read_dir(&chunks).unwrap().count();
    assert_eq!(n, 10, "round 1: 12 candidates × 4 arms in chunks of 5");
    let own2: Vec<_> = (5..7)
        .map(|c| chunks.join(format!("{c:06}.state")))
        .collect();
    for p in &own2 {
        std::fs::remove_file(p).unwrap();
    }
    assert!(dry().starts_with("next: round 1"), "{}", dry());
    assert!(shard(2).contains("which completed it"));
    // A dry run reads and writes nothing.
    let before = tree(&sh);
    assert!(dry().starts_with("next: round 2"), "{}", dry());
    assert_eq!(before, tree(&sh));
    // The later rounds: the shards again, until the race is over.
    let mut arrays = 1;
    while !dry().starts_with("next: none") {
        for i in 1..=3 {
            shard(i);
        }
        arrays += 1;
        assert!(arrays <= 8, "the race never ended: {}", dry());
    }
    // Another tune in the same directory is refused, naming what differs.
    let o = bin()
        .args(&t)
        .args(["--set", "sim.seed=9", "--shard", "1/3"])
        .args(SHORT)
        .arg(&sh)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert!(err.contains("sim.seed"), "{err}");
    // The finish: no arm runs, and every file is the whole tune's.
    let o = bin()
        .args(["tune", "-q", "--resume"])
        .arg(&sh)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let rounds = read_json(&whole.join("manifest.json"))["rounds"]
        .as_u64()
        .unwrap();
    assert_eq!(arrays, rounds, "one pass of the shards per round");
    for f in [
        "candidates.csv",
        "rounds.csv",
        "best.json",
        "report.md",
        "race.svg",
        "convergence.svg",
    ] {
        let read = |dir: &Path| std::fs::read(dir.join(f)).unwrap();
        assert_eq!(read(&whole), read(&sh), "{f}");
    }
}
