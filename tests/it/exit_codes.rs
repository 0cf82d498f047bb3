//! Exit codes by kind: every bad flag value or flag combination of `sweep`, `tune` and `run` is
//! refused before any work with exit code 2 and one line naming the flag and the value, and
//! leaves no `--out` behind (`cli::exit_code`: a `ConfigError` or `SweepError` is bad input).

use ilcsweep::study::grid::{combine_axes, parse_grid_arg, SweepError};

use crate::common::{bin, refused};

/// A small sweep of two axes on the CPU (refused before it runs).
const SWEEP: [&str; 14] = [
    "sweep",
    "--grid",
    "gamma=100,200",
    "--grid",
    "h=0.05,0.1",
    "--set",
    "sim.t_end=1",
    "--trials",
    "3",
    "--arms-per-point",
    "4",
    "--backend",
    "cpu",
    "-q",
];

/// The same grid raced by `tune`.
const TUNE: [&str; 14] = [
    "tune",
    "--grid",
    "gamma=100,200",
    "--grid",
    "h=0.05,0.1",
    "--set",
    "sim.t_end=1",
    "--trials",
    "3",
    "--first-arms",
    "2",
    "--backend",
    "cpu",
    "-q",
];

fn with(base: &[&'static str], extra: &[&'static str]) -> Vec<&'static str> {
    base.iter().chain(extra).copied().collect()
}

/// The objective's flags and a repeated axis, in `sweep` and in `tune` alike.
#[test]
fn bad_objective_flags_and_repeated_axes_exit_2_in_sweep_and_tune() {
    let cases: [(&[&str], &str); 9] = [
        (
            &["--objective-trial", "0"],
            "--objective-trial 0: trials are numbered 1 to 3",
        ),
        (
            &["--objective-trial", "99"],
            "--objective-trial 99: trials are numbered 1 to 3",
        ),
        (
            &["--objective-over", "median"],
            "--objective-over median: expected single, worst or mean",
        ),
        (&["--max-diverged", "1.5"], "--max-diverged 1.5: expected"),
        (&["--max-diverged", "nan"], "--max-diverged NaN: expected"),
        (&["--max-diverged=-0.1"], "--max-diverged -0.1: expected"),
        (
            &["--objective", "itc-p50", "--objective-trial", "2"],
            "--objective itc-p50: iterations to converge are over all trials",
        ),
        (
            &["--grid", "gamma=300"],
            "--grid gamma: the same axis as --grid gamma; give each axis once",
        ),
        (
            &["--grid", "law.h=0.2"],
            "--grid law.h: the same axis as --grid h; give each axis once",
        ),
    ];
    for base in [&SWEEP, &TUNE] {
        for (extra, want) in cases {
            let args: Vec<&str> = base.iter().chain(extra).copied().collect();
            refused(&args, want);
        }
    }
}

#[test]
fn bad_heatmap_flags_exit_2() {
    refused(
        &with(&SWEEP, &["--heatmap-axes", "a,h"]),
        "--heatmap-axes a,h: both must be grid axes (have: gamma, h)",
    );
    refused(
        &with(&SWEEP, &["--heatmap-axes", "gamma"]),
        "--heatmap-axes gamma: expected two different axis names X,Y",
    );
    refused(
        &with(&SWEEP, &["--heatmap-axes", "h,h"]),
        "--heatmap-axes h,h: expected two different axis names X,Y",
    );
    refused(
        &with(&SWEEP, &["--heatmap", "p95-x"]),
        "--heatmap p95-x: expected STAT-METRIC",
    );
}

#[test]
fn bad_tune_flags_exit_2() {
    refused(
        &with(&TUNE, &["--max-rounds", "0"]),
        "--max-rounds 0: need at least one round",
    );
    let space = [
        "tune",
        "--space",
        "gamma=20:400:log",
        "--space",
        "gamma_p=50:100",
        "--space",
        "law.gamma_p=60:90",
        "--backend",
        "cpu",
        "-q",
    ];
    refused(
        &space,
        "--space law.gamma_p: the same axis as --space gamma_p; give each axis once",
    );
}

/// More than 2^24 control steps (T = 20,000 s at dt = 1 ms): `--backend gpu` refuses before it
/// opens an adapter (so with or without one), in every command that runs arms.
#[test]
fn a_horizon_beyond_the_gpus_steps_exits_2_when_the_gpu_is_asked_for() {
    let long = ["--set", "sim.t_end=20000", "--backend", "gpu"];
    let want = "--backend gpu: sim.t_end / sim.dt: S = 20000000 control steps; the GPU engine counts time as f32(n)·dt, exact only up to 2^24 = 16777216 steps";
    let run: Vec<&str> = ["run", "--arms", "2", "-q"]
        .iter()
        .chain(&long)
        .copied()
        .collect();
    refused(&run, want);
    for base in [&SWEEP, &TUNE] {
        // The base's `--backend cpu -q` dropped: `--backend` once.
        let args: Vec<&str> = base[..base.len() - 3]
            .iter()
            .chain(&long)
            .copied()
            .collect();
        refused(&args, want);
    }
    // `check` always runs the GPU engine.
    let o = bin()
        .args(["check", "--arms", "2", "--set", "sim.t_end=20000"])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("check runs the GPU engine: sim.t_end / sim.dt: S = 20000000"),
        "{err}"
    );
}

/// The grid's rule (`study::grid::combine_axes`): an axis given twice on the command line, by one
/// name or by an alias and its key path, is refused; a file's axis is replaced by the command
/// line's of the same name or keys; axes that share only some keys overlap.
#[test]
fn an_axis_given_twice_is_refused_and_replaces_the_files() {
    let g = |s: &str| parse_grid_arg(s).unwrap();
    for (a, b) in [
        ("gamma=1,2", "gamma=3,4"),
        ("gamma_p=1,2", "law.gamma_p=3"),
        ("h=0.1", "law.h=0.2"),
    ] {
        let e = combine_axes(Vec::new(), vec![g(a), g(b)]).unwrap_err();
        assert!(matches!(e, SweepError::Repeated { .. }), "{a} {b}: {e}");
        let name = |s: &str| s.split('=').next().unwrap().to_string();
        assert_eq!(
            e.to_string(),
            format!(
                "--grid {}: the same axis as --grid {}; give each axis once",
                name(b),
                name(a)
            )
        );
    }
    let axes = combine_axes(vec![g("gamma_p=1,2"), g("a=1")], vec![g("law.gamma_p=3")]).unwrap();
    assert_eq!(axes.len(), 2);
    assert_eq!(axes[0].name, "law.gamma_p");
    assert_eq!(axes[0].values, [3.0]);
    let e = combine_axes(Vec::new(), vec![g("gamma=1"), g("gamma_p=2")]).unwrap_err();
    assert!(matches!(e, SweepError::Overlap(..)), "{e}");
}
