//! The lane engine (`--backend cpu`) against the scalar reference (`--backend cpu-scalar`):
//! bit-identical outcomes (every metric, every divergence flag) on configurations that reach
//! every branch of the rollout, whatever the block fill, on the detected instruction set and
//! on the portable path; and the lane sin/cos against the scalar kernel.

use ilcsweep::engine::cpu::CpuEngine;
use ilcsweep::engine::lanes::LaneEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::{ArmOutcomes, Engine, EngineKind};
use ilcsweep::physics::lanes::F64s;
use ilcsweep::physics::real::{fast_sincos, Real};
use ilcsweep::setup::plan::{ArmJob, Plan};
use ilcsweep::setup::table;

fn plan(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).unwrap();
    Plan::new(cfg).unwrap()
}

fn jobs(p: &Plan, n: u64) -> Vec<ArmJob> {
    (0..n).map(|i| p.job(i)).collect()
}

fn run(e: &mut dyn Engine, p: &Plan, jobs: &[ArmJob]) -> Vec<ArmOutcomes> {
    e.run_batch(&p.sim, jobs, &Progress::hidden()).unwrap()
}

/// Runs the scalar engine and the lane engine on every instruction set the CPU has, and
/// asserts equal outcomes; returns (trials done, trials diverged).
fn same_as_scalar(p: &Plan, jobs: &[ArmJob]) -> (usize, usize) {
    let a = run(&mut CpuEngine::default(), p, jobs);
    let lanes = [
        Some(LaneEngine::default()),
        LaneEngine::avx2(),
        Some(LaneEngine::portable()),
    ];
    for mut lane in lanes.into_iter().flatten() {
        let b = run(&mut lane, p, jobs);
        assert_eq!(a.len(), b.len());
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert_eq!(x, y, "arm {k} differs on {}", lane.describe());
        }
    }
    let all = a.iter().flatten();
    let div = all.clone().filter(|o| o.metrics().is_none()).count();
    (all.count() - div, div)
}

#[test]
fn arms_that_diverge_in_different_trials_are_bit_identical() {
    // The paper preset: the stored pulses pile up while the window shrinks and about one arm
    // in ten diverges by trial 10, so blocks hold live and diverged lanes.
    let p = plan(&["sim.arms=64", "sim.t_end=10"]);
    let (done, div) = same_as_scalar(&p, &jobs(&p, 64));
    assert!(
        done > 0 && div > 0,
        "want both outcomes: {done} done, {div} diverged"
    );
}

#[test]
fn direct_torque_previous_law_and_mismatch_are_bit_identical() {
    let p = plan(&[
        "sim.arms=11",
        "sim.t_end=2",
        "sim.trials=4",
        "sim.substeps=4",
        "controller.kind=\"direct\"",
        "plant.mismatch=0.3",
    ]);
    let (_, div) = same_as_scalar(&p, &jobs(&p, 11));
    assert!(div > 0, "direct torque with Γ = 200 diverges");
    let p = plan(&[
        "sim.arms=9",
        "sim.t_end=2",
        "sim.trials=3",
        "law.kind=\"previous\"",
    ]);
    same_as_scalar(&p, &jobs(&p, 9));
}

#[test]
fn noise_disturbance_and_averaged_pulse_are_bit_identical() {
    let p = plan(&[
        "sim.arms=13",
        "sim.t_end=2",
        "sim.trials=3",
        "law.rectify=\"fixed\"",
        "law.pulse=\"averaged\"",
        "law.reference=\"desired\"",
        "plant.noise_q=0.001",
        "plant.noise_qd=0.01",
        "plant.disturbance.amplitude=[0.5, 0.2]",
        "plant.disturbance.omega=2.0",
        "plant.disturbance.constant=[0.1, -0.1]",
        "controller.ua_hat=[0.05, 0.0]",
    ]);
    let (done, _) = same_as_scalar(&p, &jobs(&p, 13));
    assert!(done > 0);
}

#[test]
fn lanes_that_differ_in_noise_and_disturbance_share_a_block() {
    // Jobs of two plans with the same SimParams, interleaved, so that one block holds lanes
    // with and without noise and the disturbance's sine (the masked branches).
    let quiet = plan(&["sim.arms=6", "sim.t_end=1", "sim.trials=3"]);
    let loud = plan(&[
        "sim.arms=6",
        "sim.t_end=1",
        "sim.trials=3",
        "plant.noise_qd=0.02",
        "plant.disturbance.amplitude=[0.3, 0.0]",
        "plant.disturbance.omega=5.0",
    ]);
    assert_eq!(quiet.sim, loud.sim);
    let mut mixed = Vec::new();
    for i in 0..6 {
        mixed.push(if i % 2 == 0 {
            quiet.job(i)
        } else {
            loud.job(i)
        });
        mixed.push(if i % 3 == 0 {
            loud.job(i + 6)
        } else {
            quiet.job(i + 6)
        });
    }
    same_as_scalar(&quiet, &mixed);
}

#[test]
fn lanes_that_differ_in_trajectory_share_a_block() {
    // A batch whose arms follow different trajectories (as in a sweep over them): the lane
    // engine computes each block's desired table in lanes instead of broadcasting one shared
    // table; both must give the scalar engine's bits. Then a batch of one trajectory (shared).
    let a = plan(&["sim.arms=20", "sim.t_end=1", "sim.trials=2"]);
    let b = plan(&[
        "sim.arms=20",
        "sim.t_end=1",
        "sim.trials=2",
        "trajectory.omega=[2.0, 3.5]",
        "trajectory.phase=[0.3, 1.0]",
        "trajectory.amplitude=[0.8, 1.1]",
    ]);
    assert_eq!(a.sim, b.sim);
    let mixed: Vec<ArmJob> = (0..20)
        .map(|i| if i % 3 == 1 { b.job(i) } else { a.job(i) })
        .collect();
    same_as_scalar(&a, &mixed);
    same_as_scalar(&b, &jobs(&b, 20));
}

#[test]
fn results_do_not_depend_on_block_fill() {
    let p = plan(&[
        "sim.arms=17",
        "sim.t_end=2",
        "sim.trials=4",
        "plant.noise_q=0.001",
    ]);
    let all = jobs(&p, 17);
    let full = run(&mut LaneEngine::default(), &p, &all);
    for n in [1, 3, 5, 17] {
        let part = run(&mut LaneEngine::default(), &p, &all[..n]);
        assert_eq!(part, full[..n], "{n} arms");
        // Starting at another arm moves every arm to another lane.
        let shifted = run(&mut LaneEngine::default(), &p, &all[17 - n..]);
        assert_eq!(shifted, full[17 - n..], "last {n} arms");
    }
}

#[test]
fn both_cpu_engines_say_cpu_and_tell_themselves_apart() {
    let (a, b) = (CpuEngine::default(), LaneEngine::default());
    assert_eq!(a.backend(), EngineKind::Cpu);
    assert_eq!(b.backend(), EngineKind::Cpu);
    assert_ne!(a.describe(), b.describe());
    assert!(b.describe().contains("lane"), "{}", b.describe());
}

fn sincos_lanes_match(xs: [f64; 8]) {
    let (s, c) = F64s(xs).sincos();
    for i in 0..8 {
        let (es, ec) = fast_sincos(xs[i]);
        assert_eq!(s.0[i].to_bits(), es.to_bits(), "sin {:e}", xs[i]);
        assert_eq!(c.0[i].to_bits(), ec.to_bits(), "cos {:e}", xs[i]);
    }
}

#[test]
fn lane_sincos_is_the_scalar_kernel_bit_for_bit() {
    // Every quadrant, both signs, zeros, the reduction boundary, and vectors with a lane out
    // of range (libm fallback).
    let mut seed = 0x9e37_79b9_7f4a_7c15u64;
    let mut next = || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for scale in [1.0, 10.0, 1.0e3, 9.9e4] {
        for _ in 0..2000 {
            sincos_lanes_match(std::array::from_fn(|_| (2.0 * next() - 1.0) * scale));
        }
    }
    let q = std::f64::consts::FRAC_PI_4;
    sincos_lanes_match([0.0, -0.0, q, -q, 3.0 * q, -3.0 * q, 5.0 * q, 7.0 * q]);
    sincos_lanes_match([1.0, 2.0, 1.0e5, -3.0, 4.0, 5.0, 6.0, 7.0]);
    sincos_lanes_match([1.0, 2.0, 3.0, 2.0e6, 4.0, 5.0, 6.0, -7.0]);
}
