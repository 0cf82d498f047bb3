//! Verification of GPU results against the f64 CPU reference: a sample of a run's or a sweep's
//! arms re-run on the CPU engine, with the deviations and a verdict for manifest.json.

use crate::engine::compare;
use crate::study::chaos;

use crate::engine::{ArmRecord, Engine, EngineKind};
use crate::setup::plan::Plan;
use crate::study::points::Point;

/// Re-runs up to `n` arms of a sweep (spread over the points: [`sweep_points`]) on the f64 CPU
/// engine and compares them with what `backend` produced, point by point as `run`'s verify
/// does: a well-conditioned point arm by arm within the tolerances of `engine::compare`, a
/// chaotic one (its sensitivity measured first: [`chaos::sensitivity`]) by distribution over
/// the arms [`arms_to_keep`] keeps ([`chaos::by_distribution`]). JSON for manifest.json; a
/// warning on stderr only for a real disagreement. Nothing to do when the sweep ran on the CPU.
pub fn verify_on_cpu(
    backend: EngineKind,
    points: &[Point],
    records: &[Vec<ArmRecord>],
    n: u64,
) -> anyhow::Result<serde_json::Value> {
    use serde_json::json;
    if backend == EngineKind::Cpu || n == 0 || points.is_empty() {
        let note = if n == 0 {
            "skipped (--verify 0)"
        } else {
            "not needed: the sweep ran on the CPU reference"
        };
        return Ok(json!({"arms": 0, "note": note}));
    }
    // The well-conditioned points' arms, compared arm by arm; t* is checked against each
    // point's own control period, and the JSON states the smallest.
    let mut dev: Option<compare::Deviation> = None;
    let mut dt_min = f64::INFINITY;
    let (mut checked, mut per_point) = (Vec::new(), Vec::new());
    let (mut far, mut dist_disagree) = (Vec::new(), Vec::new());
    for (p, np) in sweep_points(points.len(), n) {
        let plan = &points[p].plan;
        let (entry, pairs) = verify_point(plan, p, &records[p], np, &mut dev)?;
        if entry["chaotic"] == false {
            dt_min = dt_min.min(plan.sim.dt);
        }
        match (entry["agrees"] == true, entry["chaotic"] == true) {
            (false, true) => dist_disagree.push(p),
            (false, false) => far.push(p),
            _ => {}
        }
        checked.extend(pairs.into_iter().map(|a| json!([p, a])));
        per_point.push(entry);
    }
    let mut v = match dev {
        Some(mut d) => {
            d.dt = dt_min;
            d.to_json()
        }
        None => json!({"arms": 0, "within_tolerance": true}),
    };
    v["arms_by_arm"] = v["arms"].clone();
    v["arms"] = json!(checked.len());
    v["checked"] = json!(checked);
    v["points"] = json!(per_point);
    v["agrees"] = json!(far.is_empty() && dist_disagree.is_empty());
    v["note"] = json!(
        "[point, arm] pairs re-run on the f64 CPU engine; deviations (of the well-conditioned points, compared arm by arm) in the units of trials.csv; a chaotic point (f64 with x(0) moved by 1e-9, or the f32 CPU engine, departs beyond the tolerance) is compared by distribution (`points`)"
    );
    if !far.is_empty() {
        crate::engine::notes::note(&format!(
            "warning: at {} well-conditioned sampled point(s) ({}) the sweep's GPU results differ from the f64 CPU reference beyond tolerance, arm by arm; see manifest.json verify (docs/gpu.md)",
            far.len(),
            list(&far)
        ));
    }
    if !dist_disagree.is_empty() {
        crate::engine::notes::note(&format!(
            "warning: at {} chaotic sampled point(s) ({}) the sweep's GPU t* or diverged share differ in distribution from the f64 CPU reference; see manifest.json verify",
            dist_disagree.len(),
            list(&dist_disagree)
        ));
    }
    Ok(v)
}

/// Point `p`'s part of a sweep's verify: its `np` sampled arms re-run on f64, its sensitivity,
/// and the comparison it calls for (a well-conditioned point's arms go into `dev`). Returns
/// the point's JSON and the arms sampled.
fn verify_point(
    plan: &Plan,
    p: usize,
    records: &[ArmRecord],
    np: u64,
    dev: &mut Option<compare::Deviation>,
) -> anyhow::Result<(serde_json::Value, Vec<u64>)> {
    use serde_json::json;
    let case = Case::check(plan, records, np, &|a| {
        format!("verify: arm {a} of point {p} missing from the sweep's records")
    })?;
    let chaotic = case.distribution.is_some();
    let mut entry = json!({"point": p, "arms": case.arms.len(), "chaotic": chaotic});
    match case.distribution {
        Some((d, agree)) => {
            entry["comparison"] = json!("distribution");
            entry["agrees"] = json!(agree);
            entry["distribution"] = d;
        }
        None => {
            let all = dev.get_or_insert_with(|| compare::Deviation::new(plan.sim.dt));
            all.dt = plan.sim.dt;
            for ((&a, r), c) in case.arms.iter().zip(&case.recs).zip(&case.outs) {
                all.add(a, &r.outcomes, c);
            }
            entry["comparison"] = json!("arm-by-arm");
            entry["agrees"] = json!(case.dev.ok());
        }
    }
    Ok((entry, case.arms))
}

/// One case's comparison, shared by a run's verify and each sampled point of a sweep's: the
/// sampled arms re-run on f64, their records, the deviations arm by arm, the sensitivity
/// ([`chaos::sensitivity`]) and, in a chaotic case, the comparison by distribution.
struct Case<'r> {
    arms: Vec<u64>,
    recs: Vec<&'r ArmRecord>,
    outs: Vec<crate::engine::ArmOutcomes>,
    /// The records against f64, arm by arm.
    dev: compare::Deviation,
    /// f64 with x(0) moved against f64, and the f32 CPU engine against f64.
    moved: compare::Deviation,
    f32_dev: compare::Deviation,
    /// A chaotic case's comparison by distribution ([`chaos::by_distribution`]): its JSON and
    /// whether they agree; `None` for a well-conditioned case.
    distribution: Option<(serde_json::Value, bool)>,
}

impl<'r> Case<'r> {
    /// The comparison of `n` sampled arms of `plan` whose results are `records`; `missing`
    /// words the error for a sampled arm the records lack.
    fn check(
        plan: &Plan,
        records: &'r [ArmRecord],
        n: u64,
        missing: &dyn Fn(u64) -> String,
    ) -> anyhow::Result<Case<'r>> {
        let arms = sample_arms(plan.arms, n);
        let outs = chaos::run_f64(plan, &arms, 0.0)?;
        let mut dev = compare::Deviation::new(plan.sim.dt);
        let mut recs = Vec::with_capacity(arms.len());
        for (&a, c) in arms.iter().zip(&outs) {
            let rec =
                (records.iter().find(|r| r.arm == a)).ok_or_else(|| anyhow::anyhow!(missing(a)))?;
            dev.add(a, &rec.outcomes, c);
            recs.push(rec);
        }
        let (chaotic, moved, f32_dev) = chaos::sensitivity(plan, &arms, &outs)?;
        let distribution = if chaotic {
            Some(chaos::by_distribution(plan, records)?)
        } else {
            None
        };
        Ok(Case {
            arms,
            recs,
            outs,
            dev,
            moved,
            f32_dev,
            distribution,
        })
    }
}

/// `ilcsweep check`'s verdict on a GPU run of every arm of a plan: the comparison a run's verify
/// makes ([`verify_quiet`]), over every arm. A well-conditioned case is compared arm by arm; a
/// chaotic one (where f64 itself departs as far as the tolerance allows: [`chaos::sensitivity`])
/// by distribution ([`chaos::by_distribution`]), its arm-by-arm deviations shown but not judged.
pub struct CheckReport {
    /// The records against f64, arm by arm, and the f32 CPU engine against f64.
    pub dev: compare::Deviation,
    pub f32_dev: compare::Deviation,
    /// A chaotic case's comparison by distribution (its JSON); `None` if well-conditioned.
    pub distribution: Option<serde_json::Value>,
    /// Whether the records agree with f64 the way the case calls for.
    pub agrees: bool,
}

/// [`CheckReport`] of `records`, which hold every arm of `plan`.
pub fn check_all(plan: &Plan, records: &[ArmRecord]) -> anyhow::Result<CheckReport> {
    let case = Case::check(plan, records, plan.arms, &|a| {
        format!("check: arm {a} missing from the GPU's records")
    })?;
    let agrees = match &case.distribution {
        Some((_, agree)) => *agree,
        None => case.dev.ok(),
    };
    Ok(CheckReport {
        dev: case.dev,
        f32_dev: case.f32_dev,
        distribution: case.distribution.map(|(d, _)| d),
        agrees,
    })
}

/// Points as "point 3, point 7".
fn list(points: &[usize]) -> String {
    let v: Vec<String> = points.iter().map(|p| format!("point {p}")).collect();
    v.join(", ")
}

pub use crate::study::chaos::sample_arms;

/// The points a sweep of `points` points verifies with a sample of `n`, and how many arms each:
/// sample `k` of `n` is at point `k·points/n`.
pub fn sweep_points(points: usize, n: u64) -> Vec<(usize, u64)> {
    let mut out: Vec<(usize, u64)> = Vec::new();
    if points == 0 {
        return out;
    }
    for k in 0..n {
        let p = (k as usize * points) / n as usize;
        match out.last_mut() {
            Some((q, c)) if *q == p => *c += 1,
            _ => out.push((p, 1)),
        }
    }
    out
}

/// The (point, arm) pairs whose records [`verify_on_cpu`] may read for a sweep of `points`
/// points of `arms` arms: per sampled point, its sample and the arms of a comparison by
/// distribution ([`arms_to_keep`]).
pub fn sweep_sample(points: usize, arms: u64, n: u64) -> Vec<(usize, u64)> {
    sweep_points(points, n)
        .into_iter()
        .flat_map(|(p, np)| arms_to_keep(arms, np).into_iter().map(move |a| (p, a)))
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
        crate::engine::notes::note(&format!(
            "warning: the GPU run's t* or diverged share differ in distribution from the f64 CPU reference over {} arms (a chaotic case, compared by distribution); see manifest.json verify",
            v["distribution"]["arms"]
        ));
    } else if !ok {
        crate::engine::notes::note(&format!(
            "warning: on {arms} sampled arms the GPU run differs from the f64 CPU reference beyond tolerance in {} of {} metric values and {} divergence flags, in a well-conditioned case (f64 with x(0) moved by 1e-9 stays within tolerance); see manifest.json verify (docs/gpu.md)",
            v["values_beyond_tolerance"],
            v["trials_compared"].as_u64().unwrap_or(0) * 9,
            v["divergence_flags_disagree"]
        ));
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
    if engine.backend() == EngineKind::Cpu || n == 0 {
        let note = if n == 0 {
            "skipped (--verify 0)"
        } else {
            "not needed: the run is on the CPU reference"
        };
        return Ok((json!({"arms": 0, "note": note}), true, 0));
    }
    let case = Case::check(plan, records, n, &|a| {
        format!("verify: arm {a} missing from the run's records")
    })?;
    let (chaotic, moved, f32_dev) = (case.distribution.is_some(), &case.moved, &case.f32_dev);
    let mut v = case.dev.to_json();
    v["sampled_arms"] = json!(case.arms);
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
    let ok = match case.distribution {
        Some((d, agree)) => {
            v["comparison"] = json!("distribution");
            v["distribution"] = d;
            agree
        }
        None => {
            v["comparison"] = json!("arm-by-arm");
            case.dev.ok()
        }
    };
    v["agrees"] = json!(ok);
    Ok((v, ok, case.arms.len()))
}
