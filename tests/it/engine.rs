//! The CPU engine as a library: chunking does not change results; f32 follows f64.

use ilcsweep::engine::cpu::{CpuEngine, Precision};
use ilcsweep::engine::progress::Progress;
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;
use ilcsweep::study::runner::run_plan;

fn plan(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).unwrap();
    Plan::new(cfg).unwrap()
}

#[test]
fn chunking_does_not_change_results() {
    let p = plan(&[
        "sim.arms=11",
        "sim.trials=3",
        "sim.t_end=1",
        "plant.mismatch=0.2",
        "plant.noise_qd=0.01",
    ]);
    let mut e = CpuEngine::default();
    let a = run_plan(&mut e, &p, 3, &Progress::hidden()).unwrap();
    let b = run_plan(&mut e, &p, 100, &Progress::hidden()).unwrap();
    assert_eq!(a.records.len(), 11);
    for (x, y) in a.records.iter().zip(&b.records) {
        assert_eq!(x.arm, y.arm);
        assert_eq!(x.outcomes, y.outcomes);
        assert_eq!(x.x0, y.x0);
    }
}

#[test]
fn f32_follows_f64_on_the_paper_preset() {
    // Same code in f32: differences are rounding, amplified over 2,000 steps and 3 trials.
    let p = plan(&[
        "sim.arms=8",
        "sim.trials=3",
        "sim.t_end=2",
        "law.rectify=fixed",
    ]);
    let mut e64 = CpuEngine::default();
    let mut e32 = CpuEngine {
        precision: Precision::F32,
    };
    let a = run_plan(&mut e64, &p, 64, &Progress::hidden()).unwrap();
    let b = run_plan(&mut e32, &p, 64, &Progress::hidden()).unwrap();
    let mut worst: f64 = 0.0;
    for (x, y) in a.records.iter().zip(&b.records) {
        for (o, q) in x.outcomes.iter().zip(&y.outcomes) {
            let (m, n) = (o.metrics().unwrap(), q.metrics().unwrap());
            for j in 0..2 {
                worst = worst
                    .max((m.sup[j] - n.sup[j]).abs())
                    .max((m.rms[j] - n.rms[j]).abs());
            }
        }
    }
    assert!(worst < 1e-4, "f32 vs f64 sup/rms deviation {worst:e} rad");
    assert!(worst > 0.0, "f32 and f64 cannot agree bit for bit");
}

#[test]
fn mismatch_perturbs_each_arm_differently_and_reproducibly() {
    let p = plan(&["plant.mismatch=0.1"]);
    let (a, b) = (p.plant_of(0), p.plant_of(1));
    assert_ne!(a, b);
    assert_eq!(a, p.plant_of(0));
    let base = p.base.plant;
    for (x, y) in [(a.m1, base.m1), (a.lc2, base.lc2), (a.i2, base.i2)] {
        assert!((x / y - 1.0).abs() <= 0.1);
    }
    assert_eq!(plan(&[]).plant_of(3), plan(&[]).base.plant);
}
