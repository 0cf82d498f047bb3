//! Verify that tells chaos from error (study::chaos): the sensitivity run classifies cases,
//! the comparison by distribution agrees with itself and catches a different law, and a GPU
//! run is compared the way its case calls for.

use ilcsweep::engine::gpu::GpuEngine;
use ilcsweep::engine::lanes::LaneEngine;
use ilcsweep::engine::progress::Progress;
use ilcsweep::engine::DEFAULT_BATCH_ARMS;
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;
use ilcsweep::study::chaos;
use ilcsweep::study::runner::{self, RunResult};
use ilcsweep::study::verify;

use crate::common::bin;

fn plan(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).unwrap();
    Plan::new(cfg).unwrap()
}

fn run_cpu(p: &Plan) -> RunResult {
    let mut e = LaneEngine::default();
    runner::run_plan(&mut e, p, DEFAULT_BATCH_ARMS, &Progress::hidden()).unwrap()
}

/// Unstable direct torque (Γ = 200, sampled feedback gain 3.6): rounding grows without bound.
const CHAOTIC: [&str; 5] = [
    "sim.t_end=1",
    "sim.trials=3",
    "controller.kind=direct",
    "sim.substeps=4",
    "law.rectify=none",
];

#[test]
fn sensitivity_tells_a_stable_case_from_an_amplifying_one() {
    let stable = plan(&["sim.arms=8", "sim.t_end=1", "sim.trials=3"]);
    let arms = verify::sample_arms(8, 8);
    let out = chaos::run_f64(&stable, &arms, 0.0).unwrap();
    let (chaotic, dev, _) = chaos::sensitivity(&stable, &arms, &out).unwrap();
    assert!(!chaotic, "{}", dev.table());
    let mut sets = vec!["sim.arms=8"];
    sets.extend(CHAOTIC);
    let wild = plan(&sets);
    let out = chaos::run_f64(&wild, &arms, 0.0).unwrap();
    let (chaotic, dev, _) = chaos::sensitivity(&wild, &arms, &out).unwrap();
    assert!(chaotic, "{}", dev.table());
}

#[test]
fn distribution_comparison_agrees_with_itself_and_catches_another_law() {
    let sets = [
        "sim.arms=300",
        "sim.t_end=2",
        "sim.trials=3",
        "plant.mismatch=0.2",
    ];
    let p = plan(&sets);
    let same = run_cpu(&p);
    let (v, agree) = chaos::by_distribution(&p, &same.records).unwrap();
    assert!(agree, "{v}");
    assert_eq!(v["arms"], 256, "{v}");
    // The same arms under the comparison law (no rectifying term): t* is seconds later.
    let other: Vec<&str> = sets.iter().copied().chain(["law.rectify=none"]).collect();
    let r = run_cpu(&plan(&other));
    let (v, agree) = chaos::by_distribution(&p, &r.records).unwrap();
    assert!(!agree, "{v}");
    assert_eq!(v["per_trial"][1]["agree"], false, "{v}");
}

#[test]
fn gpu_verify_says_which_comparison_it_made() {
    let g = match GpuEngine::new(None, false) {
        Ok(g) => g,
        Err(e) if std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref() == Ok("1") => {
            panic!("ILCSWEEP_REQUIRE_GPU=1 but the GPU engine cannot start: {e}")
        }
        Err(_) => return,
    };
    let mut g = g;
    let stable = plan(&["sim.arms=16", "sim.t_end=1", "sim.trials=3"]);
    let r = runner::run_plan(&mut g, &stable, DEFAULT_BATCH_ARMS, &Progress::hidden()).unwrap();
    let (v, ok, _) = verify::verify_quiet(&g, &stable, &r.records, 4).unwrap();
    assert_eq!(v["comparison"], "arm-by-arm", "{v}");
    assert!(ok, "{v}");
    let mut sets = vec!["sim.arms=256"];
    sets.extend(CHAOTIC);
    let wild = plan(&sets);
    let r = runner::run_plan(&mut g, &wild, DEFAULT_BATCH_ARMS, &Progress::hidden()).unwrap();
    let (v, ok, _) = verify::verify_quiet(&g, &wild, &r.records, 8).unwrap();
    assert_eq!(v["comparison"], "distribution", "{v}");
    assert_eq!(v["distribution"]["arms"], 256, "{v}");
    assert!(ok, "{v}");
}

#[test]
fn a_gpu_sweep_verifies_each_sampled_point_the_way_it_calls_for() {
    // Point 0 (U-model, the paper's law) is well-conditioned; point 1 (direct torque without
    // the rectifying term) amplifies rounding: arm by arm, and by distribution over 256 arms.
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("s");
    let o = bin()
        .args(["sweep", "--grid", "controller.kind=u-model,direct"])
        .args(["--set", "sim.t_end=1", "--set", "sim.trials=3"])
        .args(["--set", "sim.substeps=4", "--set", "law.rectify=none"])
        .args([
            "--arms-per-point",
            "300",
            "--verify",
            "8",
            "--backend",
            "gpu",
        ])
        .args(["-q", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    if !o.status.success() {
        let unavailable = err.contains("no gpu") || err.contains("adapter");
        if unavailable && std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref() != Ok("1") {
            return;
        }
        panic!("{err}");
    }
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    let v = &m["verify"];
    let p = v["points"].as_array().unwrap();
    assert_eq!(p.len(), 2, "{v}");
    assert_eq!(p[0]["comparison"], "arm-by-arm", "{v}");
    assert_eq!(p[1]["comparison"], "distribution", "{v}");
    assert_eq!(p[1]["distribution"]["arms"], 256, "{v}");
    assert_eq!(v["agrees"], true, "{v}");
    assert_eq!(v["arms"], 8, "{v}");
    // No verify warning (the configuration's own warning about point 1 stays).
    assert!(!err.contains("CPU reference"), "{err}");
}

/// `check`'s comparison (`verify::check_all`) on every arm: records that are f64's own agree,
/// and records of another configuration on the same arms are a real disagreement, caught arm
/// by arm in a well-conditioned case and by distribution in a chaotic one.
#[test]
fn check_compares_as_verify_does_and_fails_on_a_real_disagreement() {
    let base = ["sim.arms=16", "sim.t_end=1", "sim.trials=3"];
    let stable = plan(&base);
    let r = verify::check_all(&stable, &run_cpu(&stable).records).unwrap();
    assert!(r.distribution.is_none(), "{}", r.dev.table());
    assert!(r.agrees && r.dev.ok(), "{}", r.dev.table());
    // The same arms with another gain: beyond tolerance, arm by arm.
    let other: Vec<&str> = base.iter().copied().chain(["law.a=1.5"]).collect();
    let r = verify::check_all(&stable, &run_cpu(&plan(&other)).records).unwrap();
    assert!(r.distribution.is_none());
    assert!(!r.agrees && r.dev.beyond > 0, "{}", r.dev.table());

    let mut sets = vec!["sim.arms=64"];
    sets.extend(CHAOTIC);
    let wild = plan(&sets);
    let r = verify::check_all(&wild, &run_cpu(&wild).records).unwrap();
    let d = r.distribution.as_ref().expect("a chaotic case");
    assert!(r.agrees, "{d}");
    assert_eq!(d["arms"], 64, "{d}");
    // The same arms under the stable U-model controller: a different diverged share.
    let tame: Vec<&str> = sets
        .iter()
        .copied()
        .chain(["controller.kind=u-model"])
        .collect();
    let r = verify::check_all(&wild, &run_cpu(&plan(&tame)).records).unwrap();
    let d = r
        .distribution
        .as_ref()
        .expect("judged as the reference's case");
    assert!(!r.agrees, "{d}");
}

/// The README's example: `ilcsweep check --arms 64` on the default preset passes, comparing
/// the way the case calls for (with a GPU adapter; skipped without one).
#[test]
fn check_passes_on_the_default_preset() {
    if GpuEngine::new(None, false).is_err() {
        assert_ne!(
            std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref(),
            Ok("1"),
            "ILCSWEEP_REQUIRE_GPU=1 but the GPU engine cannot start"
        );
        return;
    }
    let o = bin().args(["check", "--arms", "64"]).output().unwrap();
    let s = String::from_utf8_lossy(&o.stdout);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(o.status.success(), "{s}{err}");
    assert!(s.lines().last().unwrap_or("").starts_with("ok: "), "{s}");
}
