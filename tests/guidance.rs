//! Guidance for the user before any work runs: did-you-mean suggestions for unknown keys,
//! `--set` broadcasting a scalar to an array key, refusal of grid axes that change nothing, and
//! the edge-of-grid note.

use assert_cmd::Command;
use ilcsweep::study::grid::{edge_notes, parse_grid_arg};

fn bin() -> Command {
    Command::cargo_bin("ilcsweep").unwrap()
}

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
        ("gamma_p=1", "did you mean `law.gamma_p`?"),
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
    let notes = edge_notes(&axes, &[200.0, 0.1, 2.0]);
    assert_eq!(notes.len(), 1, "{notes:?}");
    assert!(notes[0].contains("`gamma`") && notes[0].contains("above"));
    let notes = edge_notes(&axes, &[50.0, 0.05, 2.0]);
    assert_eq!(notes.len(), 2, "{notes:?}");
    assert!(notes.iter().all(|n| n.contains("below")));
    assert!(edge_notes(&axes, &[100.0, 0.1, 2.0]).is_empty());
}
