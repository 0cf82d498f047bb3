//! Verification of GPU results against the f64 CPU reference: a sample of a run's or a sweep's
//! arms re-run on the CPU engine, with the deviations and a verdict for manifest.json.

use crate::engine::compare;
use crate::study::chaos;

use crate::engine::progress::Progress;
use crate::engine::Engine;
use crate::setup::plan::Plan;
use crate::study::runner::ArmRecord;
use crate::study::sweep::Point;

/// Re-runs up to `n` arms of a sweep (spread over the points) on the f64 CPU engine and reports
/// the deviations of what `backend` produced with the tolerances and the verdict of
/// `engine::compare` (JSON for manifest.json, as `run`'s verify), warning on stderr beyond
/// tolerance. Nothing to do when the sweep ran on the CPU.
pub fn verify_on_cpu(
    backend: &str,
    points: &[Point],
    records: &[Vec<ArmRecord>],
    n: u64,
) -> anyhow::Result<serde_json::Value> {
    use serde_json::json;
    if backend == "cpu" || n == 0 || points.is_empty() {
        let note = if n == 0 {
            "skipped (--verify 0)"
        } else {
            "not needed: the sweep ran on the CPU reference"
        };
        return Ok(json!({"arms": 0, "note": note}));
    }
    let mut cpu = crate::engine::cpu::CpuEngine::default();
    // t* is checked against each point's own control period; the JSON states the smallest.
    let mut dev: Option<compare::Deviation> = None;
    let mut dt_min = f64::INFINITY;
    let mut checked = Vec::new();
    for (p, a) in sweep_sample(points.len(), points[0].plan.arms, n) {
        let recs = &records[p];
        let Some(r) = recs.iter().find(|r| r.arm == a) else {
            anyhow::bail!("verify: arm {a} of point {p} missing from the sweep's records");
        };
        let plan = &points[p].plan;
        let out = cpu.run_batch(&plan.sim, &[plan.job(r.arm)], &Progress::hidden())?;
        let d = dev.get_or_insert_with(|| compare::Deviation::new(plan.sim.dt));
        d.dt = plan.sim.dt;
        dt_min = dt_min.min(plan.sim.dt);
        d.add(r.arm, &r.outcomes, &out[0]);
        checked.push(json!([p, r.arm]));
    }
    let Some(mut dev) = dev else {
        return Ok(json!({"arms": 0, "note": "no arm to check"}));
    };
    dev.dt = dt_min;
    let mut v = dev.to_json();
    v["checked"] = json!(checked);
    v["note"] = json!(
        "[point, arm] pairs re-run on the f64 CPU engine; deviations in the units of trials.csv"
    );
    if !dev.ok() {
        eprintln!(
            "warning: on {} sampled arms the sweep's GPU results differ from the f64 CPU reference beyond tolerance in {} of {} metric values and {} divergence flags; see manifest.json verify (docs/gpu.md)",
            checked.len(),
            dev.beyond,
            dev.trials_compared * 9,
            dev.flag_mismatch.len()
        );
    }
    Ok(v)
}

pub use crate::study::chaos::sample_arms;

/// The (point, arm) pairs [`verify_on_cpu`] re-runs for a sweep of `points` points of `arms`
/// arms: sample `k` of `n` is at point `k·points/n`, arm `k mod arms`.
pub fn sweep_sample(points: usize, arms: u64, n: u64) -> Vec<(usize, u64)> {
    if points == 0 || arms == 0 {
        return Vec::new();
    }
    (0..n)
        .map(|k| ((k as usize * points) / n as usize, k % arms))
        .collect()
}

/// Re-runs up to `n` arms of a GPU run on the f64 CPU engine and compares them with the GPU's,
/// arm by arm in a well-conditioned case and by distribution in a chaotic one ([`chaos`]):
/// JSON for manifest.json, and a warning on stderr where they disagree. Nothing to do for a CPU
/// run. `records` holds at least the arms of [`sample_arms`]`(plan.arms, n)` (a streamed run
/// keeps only those; see [`arms_to_keep`] for a chaotic case's distribution).
pub fn verify_sample(
    engine: &dyn Engine,
    plan: &Plan,
    records: &[ArmRecord],
    n: u64,
) -> anyhow::Result<serde_json::Value> {
    let (v, ok, arms) = verify_quiet(engine, plan, records, n)?;
    if !ok && v["comparison"] == "distribution" {
        eprintln!(
            "warning: the GPU run's t* or diverged share differ in distribution from the f64 CPU reference over {} arms (a chaotic case, compared by distribution); see manifest.json verify",
            v["distribution"]["arms"]
        );
    } else if !ok {
        eprintln!(
            "warning: on {arms} sampled arms the GPU run differs from the f64 CPU reference beyond tolerance in {} of {} metric values and {} divergence flags, in a well-conditioned case (f64 with x(0) moved by 1e-9 stays within tolerance); see manifest.json verify (docs/gpu.md)",
            v["values_beyond_tolerance"],
            v["trials_compared"].as_u64().unwrap_or(0) * 9,
            v["divergence_flags_disagree"]
        );
    }
    Ok(v)
}

/// The arms whose records verify may read: the sample of `n`, and the arms of a comparison by
/// distribution.
pub fn arms_to_keep(arms: u64, n: u64) -> Vec<u64> {
    let mut v = sample_arms(arms, n);
    if n > 0 {
        v.extend(sample_arms(arms, chaos::DIST_ARMS));
        v.sort_unstable();
        v.dedup();
    }
    v
}

/// [`verify_sample`] without the warning: the JSON report, whether GPU and f64 agree (arm by
/// arm, or by distribution in a chaotic case), and how many arms were compared arm by arm.
pub fn verify_quiet(
    engine: &dyn Engine,
    plan: &Plan,
    records: &[ArmRecord],
    n: u64,
) -> anyhow::Result<(serde_json::Value, bool, usize)> {
    use serde_json::json;
    if engine.backend() == "cpu" || n == 0 {
        let note = if n == 0 {
            "skipped (--verify 0)"
        } else {
            "not needed: the run is on the CPU reference"
        };
        return Ok((json!({"arms": 0, "note": note}), true, 0));
    }
    let arms = sample_arms(plan.arms, n);
    let outs = chaos::run_f64(plan, &arms, 0.0)?;
    let mut dev = compare::Deviation::new(plan.sim.dt);
    for (&a, c) in arms.iter().zip(&outs) {
        let rec = records
            .iter()
            .find(|r| r.arm == a)
            .ok_or_else(|| anyhow::anyhow!("verify: arm {a} missing from the run's records"))?;
        dev.add(a, &rec.outcomes, c);
    }
    let (chaotic, moved, f32_dev) = chaos::sensitivity(plan, &arms, &outs)?;
    let mut v = dev.to_json();
    v["sampled_arms"] = json!(arms);
    v["sensitivity"] = json!({
        "perturbation": chaos::PERTURBATION,
        "chaotic": chaotic,
        "f64_vs_moved_f64": {
            "values_beyond_tolerance": moved.beyond,
            "divergence_flags_disagree": moved.flag_mismatch.len(),
            "max_abs": moved.to_json()["max_abs"],
        },
        "f32_scale": chaos::F32_SCALE,
        "f32_cpu_vs_f64": {
            "values_beyond_tolerance": f32_dev.beyond,
            "divergence_flags_disagree": f32_dev.flag_mismatch.len(),
            "max_abs": f32_dev.to_json()["max_abs"],
        },
        "rule": "chaotic when f64 with every x_j(0) moved by the perturbation departs from f64, times f32_scale (to the size of f32 rounding; t* unscaled), beyond the tolerance, or a divergence flag changes; or the f32 CPU engine beyond the tolerance of f64",
    });
    let ok = if chaotic {
        let (d, agree) = chaos::by_distribution(plan, records)?;
        v["comparison"] = json!("distribution");
        v["distribution"] = d;
        agree
    } else {
        v["comparison"] = json!("arm-by-arm");
        dev.ok()
    };
    v["agrees"] = json!(ok);
    Ok((v, ok, arms.len()))
}
