//! The ILC researcher's workbench through the engines and the command line: the classical laws
//! (`law.kind = "pd"`, `"gradient"`, `"inverse"`, `"norm-optimal"`) on the lane engine bit for
//! bit as on the scalar reference, norm-optimal ILC's monotone decrease on the nominal plant
//! with identical initial conditions, the `init.redraw` regimes, invariance to chunking, and
//! the refusals of bad `[ilc]` and `init` keys. (Each law's update against its lifted-matrix
//! form is in `physics::ilc`'s unit tests; GPU against CPU in `gpu::classical_laws_agree`.)

use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::lanes::LaneEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::{ArmOutcomes, Engine};
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;
use ilcsweep::study::runner::run_plan;

use crate::common::{bin, refused};

pub const LAWS: [&str; 4] = ["pd", "gradient", "inverse", "norm-optimal"];

pub fn plan(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).unwrap();
    Plan::new(cfg).unwrap()
}

pub fn outcomes(e: &mut dyn Engine, p: &Plan, chunk: u64) -> Vec<ArmOutcomes> {
    run_plan(e, p, chunk, &Progress::hidden())
        .unwrap()
        .records
        .into_iter()
        .map(|r| r.outcomes)
        .collect()
}

/// The RMS error of both joints together in each trial of one arm (diverged: +∞).
fn rms(o: &ArmOutcomes) -> Vec<f64> {
    o.iter()
        .map(|t| {
            t.metrics()
                .map_or(f64::INFINITY, |m| m.rms[0].hypot(m.rms[1]))
        })
        .collect()
}

#[test]
fn every_classical_law_on_the_lane_engine_is_bit_identical_to_the_scalar_one() {
    for law in LAWS {
        for q in ["zero-phase", "first-order"] {
            let kind = format!("law.kind={law}");
            let filter = format!("ilc.q_filter={q}");
            // 11 arms: a partly filled block; mismatch and noise so that arms differ. Initial
            // states near the desired one: from the paper's U[0, 1) states the inverse law
            // diverges (it learns to cancel each trial's initial transient), and the
            // comparison should also cover arms that learn.
            let p = plan(&[
                "sim.arms=11",
                "init.kind=box",
                "init.half_width=0.02",
                "sim.trials=4",
                "sim.t_end=0.5",
                "plant.mismatch=0.2",
                "plant.noise_q=0.0005",
                &kind,
                &filter,
            ]);
            let a = outcomes(&mut CpuEngine::default(), &p, 64);
            for mut lane in [Some(LaneEngine::default()), Some(LaneEngine::portable())]
                .into_iter()
                .flatten()
            {
                let b = outcomes(&mut lane, &p, 64);
                assert_eq!(
                    a,
                    b,
                    "{law}, {q}: lanes differ from scalar ({})",
                    lane.describe()
                );
            }
            // The law learns: its second trial differs from its first.
            let r = rms(&a[0]);
            assert!(
                r[1] != r[0] && r.iter().all(|x| x.is_finite()),
                "{law}, {q}: {r:?}"
            );
        }
    }
}

#[test]
fn norm_optimal_ilc_decreases_the_error_monotonically_on_the_nominal_plant() {
    // Identical initial conditions, no noise, no mismatch (the controller's model is the plant),
    // so that the U-model leaves the nominal double integrator under the trial's PD.
    // The rollout's plant is the arm behind the U-model's inversion with the torque held over
    // each period, not exactly the sampled double integrator the law assumes; with the trial's
    // PD the difference is far below what the law removes. Without feedback (pure feedforward
    // learning) the paper's U[0, 1) initial states make trial 1's motion large enough for that
    // difference to show by trial 3, so that case starts on the desired trajectory.
    for (rho, feedback, width) in [
        ("1e-6", "true", "0.5"),
        ("1e-7", "true", "0.5"),
        ("1e-9", "false", "0"),
    ] {
        let rho = format!("ilc.rho={rho}");
        let fb = format!("ilc.feedback={feedback}");
        let init = if width == "0" {
            "init.kind=box"
        } else {
            "init.kind=unit-uniform"
        };
        let width = format!("init.half_width={width}");
        let p = plan(&[
            "sim.arms=4",
            "sim.trials=8",
            "sim.t_end=2",
            "init.redraw=once",
            "law.kind=norm-optimal",
            init,
            &width,
            &rho,
            &fb,
        ]);
        for (arm, o) in outcomes(&mut LaneEngine::default(), &p, 64)
            .iter()
            .enumerate()
        {
            let r = rms(o);
            for j in 1..r.len() {
                assert!(
                    r[j] < r[j - 1],
                    "{rho} {fb}, arm {arm}: ‖e‖ rose from trial {j} to {}: {r:?}",
                    j + 1
                );
            }
            assert!(
                r[7] < 0.5 * r[0],
                "{rho} {fb}, arm {arm}: barely learned: {r:?}"
            );
        }
    }
}

#[test]
fn redraw_regimes_set_the_initial_states_as_documented() {
    let base = ["sim.arms=5", "sim.trials=4", "sim.t_end=0.2"];
    let with = |extra: &[&str]| {
        let sets: Vec<&str> = base.iter().chain(extra).copied().collect();
        plan(&sets)
    };
    let every = with(&[]);
    let explicit = with(&["init.redraw=every-trial"]);
    let once = with(&["init.redraw=once"]);
    let jitter = with(&["init.redraw=jitter", "init.jitter=[0.01,0.02,0.03,0.04]"]);
    for arm in 0..5 {
        let x = |p: &Plan| -> Vec<nalgebra::Vector4<f64>> {
            p.job(arm).inputs.iter().map(|i| i.x0).collect()
        };
        let (e, o, j) = (x(&every), x(&once), x(&jitter));
        // The default is the paper's: a fresh draw per trial, unchanged by naming it.
        assert_eq!(e, x(&explicit));
        assert!(e.windows(2).all(|w| w[0] != w[1]), "arm {arm}: {e:?}");
        // once: trial 1's draw in every trial.
        assert!(o.iter().all(|s| *s == e[0]), "arm {arm}: {o:?}");
        // jitter: trial 1's draw plus a perturbation within ±jitter, different per trial.
        let half = [0.01, 0.02, 0.03, 0.04];
        for s in &j {
            for k in 0..4 {
                assert!(
                    (s[k] - e[0][k]).abs() <= half[k],
                    "arm {arm}: {s:?} vs {:?}",
                    e[0]
                );
            }
        }
        assert!(j.windows(2).all(|w| w[0] != w[1]), "arm {arm}: {j:?}");
    }
}

#[test]
fn classical_laws_and_regimes_do_not_depend_on_chunking() {
    for law in LAWS {
        let kind = format!("law.kind={law}");
        let p = plan(&[
            "sim.arms=13",
            "sim.trials=3",
            "sim.t_end=0.3",
            "init.redraw=jitter",
            "plant.mismatch=0.1",
            "law.gamma_p=[150,250]",
            &kind,
        ]);
        let mut e = LaneEngine::default();
        let a = outcomes(&mut e, &p, 64);
        assert_eq!(a, outcomes(&mut e, &p, 3), "{law}: chunks of 3");
        assert_eq!(a, outcomes(&mut e, &p, 1), "{law}: chunks of 1");
    }
}

#[test]
fn bad_ilc_and_init_keys_are_refused_with_exit_code_2() {
    let run = |set: &[&str], needle: &str| {
        let mut args = vec!["run", "--arms", "2", "--set", "sim.t_end=0.2"];
        for s in set {
            args.push("--set");
            args.push(s);
        }
        refused(&args, needle);
    };
    run(&["law.kind=inverse", "ilc.q_filter=none"], "ilc.q_filter");
    run(&["law.kind=pd", "ilc.q_cutoff=600"], "ilc.q_cutoff");
    run(&["law.kind=pd", "ilc.q_order=9"], "ilc.q_order");
    run(
        &["law.kind=gradient", "ilc.gradient_step=-1"],
        "ilc.gradient_step",
    );
    run(&["law.kind=norm-optimal", "ilc.rho=0"], "ilc.rho");
    run(&["ilc.forget=1.5"], "ilc.forget");
    run(&["init.redraw=sometimes"], "init.redraw");
    run(&["init.jitter=-0.1"], "init.jitter");
    run(&["law.kind=adaptive"], "law.kind");
}

#[test]
fn validate_reports_each_laws_convergence_condition() {
    for (law, want) in [
        ("pd", "PD-type"),
        ("gradient", "gradient"),
        ("inverse", "inverse"),
        ("norm-optimal", "norm-optimal"),
    ] {
        let o = bin()
            .args(["validate", "--set", &format!("law.kind={law}")])
            .output()
            .unwrap();
        let text = String::from_utf8_lossy(&o.stdout);
        assert!(
            o.status.success(),
            "{law}: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let line = text
            .lines()
            .find(|l| l.contains("monotone convergence"))
            .unwrap_or_else(|| panic!("{law}: no condition in {text}"));
        assert!(
            line.contains(want) && line.contains("holds"),
            "{law}: {line}"
        );
    }
    // A gradient step beyond 2/‖G‖² is reported as not holding, and warned about.
    let o = bin()
        .args([
            "validate",
            "--set",
            "law.kind=gradient",
            "--set",
            "ilc.gradient_step=1e6",
        ])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&o.stdout);
    assert!(text.contains("does not hold"), "{text}");
}
