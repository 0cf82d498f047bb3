//! `ilcsweep plot`: redrawing and overlaying finished runs and sweeps from their files.

use crate::common::{bin, svg_texts};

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

/// A tick label meant as 0 written as a tiny number (8.67e-19).
fn tiny(s: &str) -> bool {
    s.parse::<f64>().is_ok_and(|v| v != 0.0 && v.abs() < 1e-9)
}

#[test]
fn categorical_axes_are_drawn_and_sliced_by_their_words() {
    let dir = tempfile::tempdir().unwrap();
    let s = dir.path().join("s");
    bin()
        .args(["sweep", "--grid", "law.rectify=fixed,shrinking"])
        .args(["--grid", "mismatch=0,0.1,0.2", "--arms-per-point", "4"])
        .args(FAST)
        .arg("3")
        .arg("--out")
        .arg(&s)
        .assert()
        .success();
    let read = |p: std::path::PathBuf| svg_texts(&p);
    // The sweep's own profile: the words on the ticks, no tiny number for 0.
    let t = read(s.join("profile.svg"));
    assert!(
        t.iter().any(|x| x == "fixed") && t.iter().any(|x| x == "shrinking"),
        "{t:?}"
    );
    assert!(!t.iter().any(|x| tiny(x)), "{t:?}");
    // A heatmap of the categorical × numeric grid without a slice.
    let out = dir.path().join("p");
    bin()
        .arg("plot")
        .arg(&s)
        .args(["--heatmap", "law.rectify,mismatch", "--out"])
        .arg(&out)
        .assert()
        .success();
    let t = read(out.join("heatmap.svg"));
    for w in ["fixed", "shrinking", "0", "0.1", "0.2"] {
        assert!(
            t.iter().any(|x| x == w),
            "heatmap lacks the tick {w}: {t:?}"
        );
    }
    assert!(!t.iter().any(|x| x.contains("NaN") || x == "n/a"), "{t:?}");
    assert!(!t.iter().any(|x| tiny(x)), "{t:?}");
    let t = read(out.join("profile.svg"));
    assert!(t.iter().any(|x| x == "shrinking") && !t.iter().any(|x| x.contains("NaN")));
    assert!(!t.iter().any(|x| tiny(x)), "{t:?}");
    let t = read(out.join("overlay.svg"));
    assert!(
        t.iter().any(|x| x == "t_track (s)"),
        "the y axis has its unit: {t:?}"
    );
    // A slice by a word.
    let out = dir.path().join("p2");
    bin()
        .arg("plot")
        .arg(&s)
        .args(["--at", "law.rectify=shrinking", "--out"])
        .arg(&out)
        .assert()
        .success();
    let overlay = std::fs::read_to_string(out.join("overlay.svg")).unwrap();
    assert_eq!(
        overlay.matches("law.rectify=shrinking").count(),
        3,
        "one per mismatch"
    );
    assert!(!overlay.contains("law.rectify=fixed"));
    let profile = std::fs::read_to_string(out.join("profile.svg")).unwrap();
    assert!(profile.contains("along mismatch") && !profile.contains("along law.rectify"));
    // A word the axis does not have is bad input.
    let o = bin()
        .arg("plot")
        .arg(&s)
        .args(["--at", "law.rectify=shrinkng", "--out"])
        .arg(dir.path().join("never"))
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("law.rectify=shrinkng") && err.contains("fixed, shrinking"),
        "{err}"
    );
    assert!(!dir.path().join("never").exists());
}
