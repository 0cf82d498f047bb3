//! Guidance for the user before any work runs: did-you-mean suggestions for unknown keys,
//! `--set` broadcasting a scalar to an array key, refusal of grid axes that change nothing, and
//! the edge-of-grid note.

use ilcsweep::study::edge::edge_notes;
use ilcsweep::study::grid::parse_grid_arg;

use crate::common::bin;

fn stderr_of(args: &[&str]) -> (bool, String) {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .args(args)
        .arg("--out")
        .arg(dir.path().join("o"))
        .output()
        .unwrap();
    let created = dir.path().join("o").exists();
    assert!(
        !created || out.status.success(),
        "a refused run left output"
    );
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

#[test]
fn unknown_keys_get_a_suggestion() {
    for (given, want) in [
        ("law.gama_p=1", "did you mean `law.gamma_p`?"),
        ("sim.dtt=0.001", "did you mean `sim.dt`?"),
        // A grid alias is a `--set` key too (issue 23, item 5); a misspelt one is suggested.
        ("gama_p=1", "did you mean `gamma_p`?"),
    ] {
        let (ok, err) = stderr_of(&["run", "--arms", "2", "--backend", "cpu", "--set", given]);
        assert!(!ok);
        assert!(
            err.contains(want) && err.trim().lines().count() == 1,
            "{given}: {err}"
        );
    }
    let (ok, err) = stderr_of(&["run", "--arms", "2", "--set", "zzzz=1"]);
    assert!(!ok && !err.contains("did you mean"), "{err}");
    let (ok, err) = stderr_of(&["sweep", "--grid", "gama=1,2", "--backend", "cpu"]);
    assert!(!ok && err.contains("did you mean `gamma`?"), "{err}");
}

#[test]
fn set_broadcasts_a_scalar_to_an_array_key() {
    let out = bin()
        .args(["validate", "--set", "law.gamma_p=300"])
        .output()
        .unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("gamma_p = [300.0, 300.0]"), "{s}");
    // An array stays as given.
    let out = bin()
        .args(["validate", "--set", "law.gamma_p=[300, 100]"])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.contains("gamma_p = [300.0, 100.0]"), "{s}");
}

#[test]
fn an_axis_that_changes_nothing_is_refused_with_the_reason() {
    let common = [
        "sweep",
        "--arms-per-point",
        "3",
        "--set",
        "sim.t_end=0.2",
        "--backend",
        "cpu",
        "-q",
    ];
    let run = |extra: &[&str]| {
        let mut a: Vec<&str> = common.to_vec();
        a.extend_from_slice(extra);
        stderr_of(&a)
    };
    let (ok, err) = run(&[
        "--trials",
        "2",
        "--grid",
        "a=1,2",
        "--set",
        "law.rectify=fixed",
    ]);
    assert!(
        !ok && err.contains("grid axis `a`") && err.contains("fixed"),
        "{err}"
    );
    let (ok, err) = run(&[
        "--trials",
        "2",
        "--grid",
        "h=0.05,0.1",
        "--set",
        "law.rectify=none",
    ]);
    assert!(!ok && err.contains("grid axis `h`"), "{err}");
    let (ok, err) = run(&["--trials", "2", "--grid", "init.sigma=0.1,0.2"]);
    assert!(!ok && err.contains("gaussian"), "{err}");
    // One trial: the window factor a only acts from the second trial on.
    let (ok, err) = run(&["--trials", "1", "--grid", "a=1,2"]);
    assert!(!ok && err.contains("same simulated arms"), "{err}");
    // Axes that matter run.
    let (ok, err) = run(&[
        "--trials",
        "2",
        "--grid",
        "a=1,2",
        "--grid",
        "gamma=100,200",
    ]);
    assert!(ok, "{err}");
    let (ok, err) = run(&["--trials", "2", "--grid", "metrics.epsilon=0.01,0.1"]);
    assert!(ok, "{err}");
}

#[test]
fn edge_notes_name_the_axis_and_the_way_to_extend_it() {
    let axes = vec![
        parse_grid_arg("gamma=50,100,200").unwrap(),
        parse_grid_arg("h=0.05,0.1,0.2").unwrap(),
        parse_grid_arg("a=2").unwrap(),
    ];
    let any = |_: usize, _: f64| true;
    let notes = edge_notes(&axes, &[200.0, 0.1, 2.0], any);
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("`gamma`") && notes[0].contains("above"));
    assert!(notes[0].contains("(e.g. 400)"), "log-spaced: one ratio on");
    let notes = edge_notes(&axes, &[50.0, 0.05, 2.0], any);
    assert_eq!(notes.len(), 2, "{notes:?}");
    assert!(notes.iter().all(|n| n.contains("below")));
    assert!(edge_notes(&axes, &[100.0, 0.1, 2.0], any).is_empty());
    // Nothing below is accepted: no advice to go there.
    let none_below = |k: usize, v: f64| k != 0 || v >= 50.0;
    let notes = edge_notes(&axes, &[50.0, 0.2, 2.0], none_below);
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("`h`") && notes[0].contains("above"));
}

/// The advice, judged by the validator itself: `a` < 1 and a negative mismatch are refused, so
/// a best point at `a` = 1 and mismatch = 0 is told only to go up.
#[test]
fn edge_notes_point_only_where_the_validator_accepts() {
    use ilcsweep::setup::config::Config;
    use ilcsweep::study::points::points_at;
    let axes = vec![
        parse_grid_arg("a=1,2,3").unwrap(),
        parse_grid_arg("mismatch=0,0.1,0.2").unwrap(),
        parse_grid_arg("gamma=100,200").unwrap(),
    ];
    let base = Config::default();
    let accepts = |values: &[f64], k: usize, v: f64| {
        let mut x = values.to_vec();
        x[k] = v;
        points_at(&base, &axes, vec![x], 4).is_ok()
    };
    let low = [1.0, 0.0, 100.0];
    let notes = edge_notes(&axes, &low, |k, v| accepts(&low, k, v));
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("`gamma`") && notes[0].contains("below"));
    let high = [3.0, 0.2, 200.0];
    let notes = edge_notes(&axes, &high, |k, v| accepts(&high, k, v));
    assert_eq!(notes.len(), 3, "{notes:?}");
    assert!(notes.iter().all(|n| n.contains("above")), "{notes:?}");
}

#[test]
fn categorical_axes_set_words_and_booleans_and_split_batches() {
    use ilcsweep::physics::law::Rectify;
    use ilcsweep::setup::config::Config;
    use ilcsweep::study::grid::axes_from_config;
    use ilcsweep::study::points::{batch_groups, build_points};
    let mut c = Config::default();
    c.sim.t_end = 0.2;
    c.sim.trials = 2;
    let axes = vec![
        parse_grid_arg("law.rectify=shrinking,fixed,none").unwrap(),
        parse_grid_arg("law.keep_rectify=true,false").unwrap(),
    ];
    assert!(axes.iter().all(|a| a.is_categorical()));
    let points = build_points(&c, &axes, 2).unwrap();
    assert_eq!(points.len(), 6);
    let got: Vec<(Rectify, bool)> = points
        .iter()
        .map(|p| (p.plan.config.law.rectify, p.plan.config.law.keep_rectify))
        .collect();
    assert_eq!(got[0], (Rectify::Shrinking, true));
    assert_eq!(got[3], (Rectify::Fixed, false));
    assert_eq!(got[4], (Rectify::None, true));
    assert_eq!(axes[0].value_text(1.0), "fixed");
    assert_eq!(axes[1].value_json(1.0), serde_json::json!(false));
    // keep_rectify changes the pipeline's parameters: two batches; rectify only the windows.
    assert_eq!(batch_groups(&points).len(), 2);
    // The same axes from a configuration file.
    let t: toml::Table = r#"
        "law.rectify" = ["shrinking", "fixed"]
        "controller.kind" = "u-model,direct"
    "#
    .parse()
    .unwrap();
    let file_axes = axes_from_config(&t.into_iter().collect()).unwrap();
    assert_eq!(file_axes.len(), 2);
    assert_eq!(file_axes[0].labels, ["u-model", "direct"]);
    assert_eq!(file_axes[1].labels, ["shrinking", "fixed"]);
    // A misspelt word is refused at parse time, naming the key and the known words.
    let e = parse_grid_arg("law.rectify=shrinking,fixd")
        .unwrap_err()
        .to_string();
    assert!(e.contains("fixd") && e.contains("shrinking"), "{e}");
    let e = parse_grid_arg("law.rectify=fixed,fixed")
        .unwrap_err()
        .to_string();
    assert!(e.contains("twice"), "{e}");
}

#[test]
fn bad_input_exits_2_and_a_runtime_failure_exits_1() {
    let dir = tempfile::tempdir().unwrap();
    let code = |args: &[&str], env: Option<(&str, &str)>| {
        let mut c = bin();
        if let Some((k, v)) = env {
            c.env(k, v);
        }
        let out = c
            .args(args)
            .arg("--out")
            .arg(dir.path().join("o"))
            .output()
            .unwrap();
        assert!(!dir.path().join("o").exists(), "{args:?} left output");
        let err = String::from_utf8_lossy(&out.stderr).into_owned();
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        out.status.code()
    };
    for args in [
        &["run", "--set", "zz=1"][..],
        &["run", "--set", "sim.dt=-1"],
        &["run", "--arms", "2", "--chunk-arms", "0"],
        &["sweep", "--grid", "gamma=1,x"],
        &["sweep", "--grid", "a=1,2", "--set", "law.rectify=fixed"],
        &["trace", "--x0", "1,2"],
        &["trace", "--from", "/nonexistent-dir", "--arm", "0"],
        &["reproduce", "--arms", "0"],
    ] {
        assert_eq!(code(args, None), Some(2), "{args:?}");
    }
    // No adapter by that name: the environment, not the input, so a runtime failure.
    let no_gpu = ("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere");
    assert_eq!(
        code(&["run", "--arms", "2", "--backend", "gpu"], Some(no_gpu)),
        Some(1)
    );
}

#[test]
fn the_report_says_when_the_best_point_is_on_the_edge_and_shows_words() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("s");
    bin()
        .args([
            "sweep",
            "--grid",
            "law.rectify=shrinking,fixed",
            "--grid",
            "gamma=100,200,400",
        ])
        .args([
            "--arms-per-point",
            "6",
            "--trials",
            "3",
            "--set",
            "sim.t_end=1",
        ])
        .args(["--backend", "cpu", "-q", "--out"])
        .arg(&out)
        .assert()
        .success();
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    let best: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best.json")).unwrap()).unwrap();
    let gamma = best["best"]["params"]["gamma"].as_f64().unwrap();
    assert_eq!(
        report.contains("lies on the edge of the grid"),
        gamma != 200.0,
        "best gamma {gamma}: {report}"
    );
    assert!(best["best"]["params"]["law.rectify"].is_string());
    let points = std::fs::read_to_string(out.join("points.csv")).unwrap();
    assert!(
        points.contains(",shrinking,") && points.contains(",fixed,"),
        "{points}"
    );
}
