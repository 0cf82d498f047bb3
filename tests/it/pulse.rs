//! The rectifying pulse as the law applies it (`law.pulse`, docs/model.md §3): the area of
//! every trial, against sums computed here independently of the crate's own (closed forms of
//! `Σ_n φ(n·dt)·dt` for `sampled`, unit area for `averaged`), at several (h, a, dt), windows
//! shorter than the control period among them; and the same areas as `validate`, the
//! manifests of `run` and `trace` report them (trials numbered from 1).

use approx::assert_relative_eq;
use ilcsweep::physics::law::{pulse_area, rectify_mean, rectify_phi, rectify_pulse, Pulse};
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;

use crate::common::bin;

/// `(h, a, dt, trials)`: the paper's values at three control periods, a = 3 (window under the
/// period from trial 5), an h of two periods (under it from trial 3), a window that is no whole
/// number of periods.
const CASES: [(f64, f64, f64, u32); 6] = [
    (0.1, 2.0, 1e-3, 10),
    (0.1, 2.0, 2.5e-4, 10),
    (0.1, 2.0, 1e-4, 10),
    (0.05, 3.0, 1e-3, 6),
    (0.002, 2.0, 1e-3, 4),
    (0.1, 1.5, 7e-4, 8),
];

/// The trial horizon of the cases, s (whole in every dt above).
const T_END: f64 = 0.7;

fn plan(sets: &[String]) -> Plan {
    let (cfg, _) = table::load(None, "paper", sets).expect("config");
    Plan::new(cfg).expect("plan")
}

fn sets(h: f64, a: f64, dt: f64, trials: u32, pulse: &str) -> Vec<String> {
    vec![
        format!("law.h={h}"),
        format!("law.a={a}"),
        format!("sim.dt={dt}"),
        format!("sim.t_end={T_END}"),
        format!("sim.trials={trials}"),
        format!("law.pulse={pulse}"),
    ]
}

/// `Σ_{n ≥ 0, n·dt < w} (2/w)(1 − n·dt/w)·dt` in closed form: with `N` terms (a term at
/// `n·dt = w` would be 0, so the rounding of `w/dt` does not matter),
/// `(2N·dt/w)(1 − (N − 1)·dt/(2w))`; at most `steps` terms.
fn sampled_sum(w: f64, dt: f64, steps: u32) -> f64 {
    if w <= 0.0 {
        return 0.0;
    }
    let n = ((w / dt).ceil() as u64).min(steps as u64) as f64;
    2.0 * n * dt / w * (1.0 - (n - 1.0) * dt / (2.0 * w))
}

/// Eq. 14's window of trial `j` (0-based), as the paper writes it.
fn window(h: f64, a: f64, j: u32) -> f64 {
    h / a.powi(j as i32)
}

#[test]
fn sampled_area_is_the_sum_of_the_samples() {
    for (h, a, dt, k) in CASES {
        let p = plan(&sets(h, a, dt, k, "sampled"));
        let areas = p.pulse_areas();
        assert_eq!(areas.len(), k as usize);
        for (j, &(trial, w, area)) in areas.iter().enumerate() {
            assert_eq!(trial, j as u32 + 1, "trials are numbered from 1");
            assert_relative_eq!(w, window(h, a, j as u32), max_relative = 1e-15);
            let want = sampled_sum(w, dt, p.sim.steps);
            assert_relative_eq!(area, want, max_relative = 1e-9);
        }
    }
    // The paper's setup (h = 0.1 s, a = 2, dt = 1 ms), trials 1-10: the excess grows from 1 % to
    // 10.24× (2·dt/w once the window is under one period, from trial 8).
    let p = plan(&sets(0.1, 2.0, 1e-3, 10, "sampled"));
    let want = [
        1.01, 1.02, 1.04, 1.0816, 1.1648, 1.3312, 1.7408, 2.56, 5.12, 10.24,
    ];
    for ((_, _, area), w) in p.pulse_areas().iter().zip(want) {
        assert_relative_eq!(*area, w, max_relative = 1e-9);
    }
}

#[test]
fn averaged_area_is_one_in_every_trial() {
    for (h, a, dt, k) in CASES {
        let p = plan(&sets(h, a, dt, k, "averaged"));
        for (trial, w, area) in p.pulse_areas() {
            assert!(w > 0.0);
            assert!(
                (area - 1.0).abs() <= 1e-12,
                "h {h}, a {a}, dt {dt}, trial {trial} (w = {w:e}): area {area}"
            );
        }
    }
    // No window, no area; a fixed window keeps its area in every trial.
    let mut s = sets(0.1, 2.0, 1e-3, 3, "averaged");
    s.push("law.rectify=none".into());
    assert!(plan(&s).pulse_areas().iter().all(|a| a.2 == 0.0));
    s.pop();
    s.push("law.rectify=fixed".into());
    for (_, w, area) in plan(&s).pulse_areas() {
        assert_eq!(w, 0.1);
        assert!((area - 1.0).abs() <= 1e-12, "{area}");
    }
}

/// The GPU evaluates the same functions in f32 (t = f32(n)·dt, as the shader): the area of its
/// samples stays within 5e-7 of 1 for `averaged` (relative 5e-7 of the f64 sum for `sampled`),
/// windows shorter than a period included (measured: 7.8e-8 and 7.5e-8).
#[test]
fn f32_pulse_keeps_its_area() {
    for (h, a, dt, k) in CASES {
        let steps = (T_END / dt).round() as u32;
        for j in 0..k {
            let w = window(h, a, j);
            let (w32, dt32) = (w as f32, dt as f32);
            let sum32 = |pulse: Pulse| -> f64 {
                (0..steps)
                    .map(|n| rectify_pulse(pulse, n as f32 * dt32, dt32, w32) as f64 * dt)
                    .sum()
            };
            let avg = sum32(Pulse::Averaged);
            assert!(
                (avg - 1.0).abs() <= 5e-7,
                "h {h}, a {a}, dt {dt}, trial {}: f32 averaged area {avg}",
                j + 1
            );
            let smp = sum32(Pulse::Sampled);
            let want = pulse_area(Pulse::Sampled, w, dt, steps);
            assert!(
                (smp - want).abs() <= 5e-7 * want,
                "h {h}, a {a}, dt {dt}, trial {}: f32 sampled area {smp}, f64 {want}",
                j + 1
            );
        }
    }
}

/// `rectify_mean` is the mean of eq. 14's φ over [t, t + dt), by a fine midpoint rule: periods
/// inside the window, across its end, after it, and a window shorter than the period.
#[test]
fn averaged_pulse_is_the_mean_over_the_period() {
    let mean = |t: f64, dt: f64, w: f64| -> f64 {
        let m = 200_000;
        let s = dt / m as f64;
        (0..m)
            .map(|i| rectify_phi(t + (i as f64 + 0.5) * s, w))
            .sum::<f64>()
            / m as f64
    };
    let dt = 1e-3;
    for w in [0.1, 0.0125, 0.0031, 1.5e-3, 7.8125e-4, 1.953125e-4] {
        for t in [
            0.0,
            0.5 * w,
            w - 1.3 * dt,
            w - 0.3 * dt,
            w - dt,
            w + 0.2 * dt,
        ] {
            if t < 0.0 {
                continue;
            }
            let got = rectify_mean(t, dt, w);
            let want = mean(t, dt, w);
            assert!(
                (got - want).abs() <= 1e-6 * (2.0 / w) + 1e-12,
                "w {w}, t {t}: {got} vs {want}"
            );
        }
    }
    assert_eq!(rectify_mean(0.2, dt, 0.1), 0.0);
    assert_eq!(rectify_mean(0.0, dt, 0.0), 0.0);
    // The window inside one period: all of its unit area in the first period.
    assert_relative_eq!(rectify_mean(0.0, dt, 2e-4) * dt, 1.0, max_relative = 1e-15);
}

fn manifest_areas(path: &std::path::Path) -> (String, Vec<(u64, f64)>) {
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(path).unwrap()).unwrap();
    let p = &m["rectifying_pulse"];
    let v = p["trials"]
        .as_array()
        .unwrap()
        .iter()
        .map(|t| (t["trial"].as_u64().unwrap(), t["area"].as_f64().unwrap()))
        .collect();
    (p["pulse"].as_str().unwrap().to_string(), v)
}

/// What the user sees: `validate` prints each trial's area, `run`'s and `trace`'s manifest.json
/// hold it; for `sampled` the independent sum, for `averaged` 1.
#[test]
fn validate_run_and_trace_report_the_applied_area() {
    for (h, a, dt, k) in [CASES[0], CASES[3], CASES[4]] {
        for pulse in ["sampled", "averaged"] {
            let want: Vec<f64> = (0..k)
                .map(|j| match pulse {
                    "sampled" => sampled_sum(window(h, a, j), dt, (T_END / dt).round() as u32),
                    _ => 1.0,
                })
                .collect();
            let args: Vec<String> = sets(h, a, dt, k, pulse)
                .into_iter()
                .flat_map(|s| ["--set".to_string(), s])
                .collect();
            let o = bin().arg("validate").args(&args).output().unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let text = String::from_utf8_lossy(&o.stdout).to_string();
            let line = text
                .lines()
                .find(|l| l.starts_with("rectifying pulse"))
                .unwrap_or_else(|| panic!("validate prints no area line:\n{text}"));
            assert!(line.contains(&format!("law.pulse = {pulse}")), "{line}");
            if pulse == "sampled" {
                for (j, w) in want.iter().enumerate() {
                    let s = format!("{}: {w:.4}", j + 1);
                    assert!(line.contains(&s), "{line} lacks {s}");
                }
            } else {
                assert!(line.contains(&format!("1-{k}: 1.0000")), "{line}");
            }
            let dir = tempfile::tempdir().unwrap();
            let (run, trace) = (dir.path().join("run"), dir.path().join("trace"));
            let o = bin()
                .args(["run", "--arms", "1", "--backend", "cpu", "-q"])
                .args(&args)
                .arg("--out")
                .arg(&run)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let o = bin()
                .args(["trace", "--x0", "0.3,0.8,0.5,0.2"])
                .args(&args)
                .arg("--out")
                .arg(&trace)
                .output()
                .unwrap();
            assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
            let printed = String::from_utf8_lossy(&o.stdout).to_string();
            assert!(printed.contains(line), "trace prints {printed}");
            for dir in [run, trace] {
                let (reading, got) = manifest_areas(&dir.join("manifest.json"));
                assert_eq!(reading, pulse);
                assert_eq!(got.len(), k as usize);
                for (j, ((trial, area), w)) in got.iter().zip(&want).enumerate() {
                    assert_eq!(*trial, j as u64 + 1);
                    let tol = if pulse == "sampled" { 1e-9 * w } else { 1e-12 };
                    assert!(
                        (area - w).abs() <= tol,
                        "{}: h {h}, a {a}, dt {dt}, trial {trial}: {area} vs {w}",
                        dir.display()
                    );
                }
            }
        }
    }
}

/// The reading changes what runs: `averaged` is not `sampled` under another name (trial 8 of
/// the paper's setup applies 2.56 against 1), and with no rectifying term it changes nothing.
#[test]
fn averaged_pulse_changes_the_run_only_where_there_is_a_pulse() {
    use ilcsweep::engine::cpu::CpuEngine;
    use ilcsweep::engine::progress::Progress;
    use ilcsweep::study::runner;
    let outcomes = |extra: &[&str]| {
        let mut s: Vec<String> = ["sim.arms=2", "sim.trials=9", "sim.t_end=1"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        s.extend(extra.iter().map(|s| s.to_string()));
        let p = plan(&s);
        let r = runner::run_plan(
            &mut CpuEngine::default(),
            &p,
            ilcsweep::engine::DEFAULT_BATCH_ARMS,
            &Progress::hidden(),
        )
        .unwrap();
        r.records
            .iter()
            .map(|a| a.outcomes.clone())
            .collect::<Vec<_>>()
    };
    let s = outcomes(&["law.pulse=sampled"]);
    assert_eq!(s, outcomes(&[]), "sampled is the default");
    let a = outcomes(&["law.pulse=averaged"]);
    assert_ne!(s[0][7], a[0][7], "trial 8 is the same under both readings");
    assert_eq!(
        outcomes(&["law.rectify=none"]),
        outcomes(&["law.rectify=none", "law.pulse=averaged"])
    );
}
