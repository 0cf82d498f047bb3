//! `ilcsweep plot`: redrawing and overlaying finished runs and sweeps from their files.

mod common;
use common::bin;

const FAST: [&str; 8] = [
    "--trials",
    "3",
    "--set",
    "sim.t_end=0.5",
    "--backend",
    "cpu",
    "-q",
    "--seed",
];

fn sweep(dir: &std::path::Path) {
    bin()
        .args([
            "sweep",
            "--grid",
            "gamma=25,50,100,200",
            "--grid",
            "h=0.02,0.05",
        ])
        .args(["--grid", "a=1,2", "--arms-per-point", "6"])
        .args(FAST)
        .arg("3")
        .arg("--out")
        .arg(dir)
        .assert()
        .success();
}

#[test]
fn redraws_a_sweep_sliced_with_a_log_axis_and_overlays_a_run() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s");
    let r = dir.path().join("r");
    sweep(&s);
    bin()
        .args(["run", "--arms", "6"])
        .args(FAST)
        .arg("3")
        .arg("--out")
        .arg(&r)
        .assert()
        .success();
    let out = dir.path().join("p");
    bin()
        .arg("plot")
        .arg(&s)
        .arg(&r)
        .args(["--label", "the sweep", "--label", "the run"])
        .args(["--at", "a=2", "--at", "h=0.05", "--metric", "tail1"])
        .arg("--out")
        .arg(&out)
        .assert()
        .success();
    let overlay = std::fs::read_to_string(out.join("overlay.svg")).unwrap();
    // Four sweep points (gamma = 25, 50, 100, 200 in the slice) and the run.
    for want in ["the sweep #", "gamma=50", "gamma=200", "the run", "tail1"] {
        assert!(overlay.contains(want), "overlay.svg lacks {want}");
    }
    assert!(
        !overlay.contains("h=0.02"),
        "a point outside the slice was drawn"
    );
    let profile = std::fs::read_to_string(out.join("profile.svg")).unwrap();
    // gamma = 25, 50, 100, 200 is log-spaced: drawn against log10 gamma; the fixed axes get no panel.
    assert!(profile.contains("log10 gamma"), "no log axis");
    assert!(!profile.contains("along h"), "a fixed axis got a profile");
    // One free axis: no heatmap.
    assert!(!out.join("heatmap.svg").exists());
    let out2 = dir.path().join("p2");
    bin()
        .arg("plot")
        .arg(&s)
        .args(["--at", "a=1", "--heatmap", "gamma,h", "--metric", "t_track"])
        .args(["--stat", "p95", "--points", "0,1", "--out"])
        .arg(&out2)
        .assert()
        .success();
    let hm = std::fs::read_to_string(out2.join("heatmap.svg")).unwrap();
    assert!(
        hm.contains("t_track_p95") && hm.contains("slice a=1"),
        "heatmap title/note"
    );
}

#[test]
fn bad_plot_requests_are_one_line_with_exit_2() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s");
    sweep(&s);
    let refuse = |extra: &[&str], want: &str| {
        let out = bin()
            .arg("plot")
            .arg(&s)
            .args(extra)
            .arg("--out")
            .arg(dir.path().join("never"))
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&out.stderr);
        assert_eq!(out.status.code(), Some(2), "{extra:?}: {err}");
        assert!(
            err.contains(want) && err.trim().lines().count() == 1,
            "{extra:?}: {err}"
        );
        assert!(!dir.path().join("never").exists());
    };
    refuse(&["--at", "zeta=1"], "no axis `zeta`");
    refuse(&["--at", "h=x"], "--at h=x");
    refuse(
        &["--metric", "speed", "--points", "0"],
        "no column `speed_p5`",
    );
    refuse(&[], "16 points selected");
    refuse(&["--points", "99"], "has no point 99");
    refuse(
        &["--heatmap", "gamma,zeta", "--points", "0"],
        "--heatmap gamma,zeta",
    );
    let out = bin()
        .arg("plot")
        .arg(dir.path().join("nothing-here"))
        .arg("--out")
        .arg(dir.path().join("never"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
}
