//! Verify that tells chaos from error. A GPU run (f32) and the f64 reference can agree arm by
//! arm only where the dynamics do not amplify rounding. So before comparing arm by arm, verify
//! measures the case's sensitivity: it re-runs the sampled arms on the f64 engine with every
//! initial state x_j(0) moved by [`PERTURBATION`] and compares f64 with itself under the same
//! tolerances (`engine::compare`), the departure scaled up to the size of f32's rounding
//! ([`F32_SCALE`]: a 1e-9 shift is 60 times smaller than what the GPU's rounding does).
//! It also runs the same arms on the f32 CPU engine (the same code in f32): a case where f32
//! departs from f64 beyond tolerance amplifies f32 rounding, whatever the GPU does.
//! - Within tolerance: the case is well-conditioned, and the GPU is compared arm by arm.
//! - Beyond: the case is chaotic (f64 departs from itself as far as the tolerance allows the
//!   GPU to depart), and the GPU is compared by distribution over at least [`DIST_ARMS`] arms,
//!   per trial: the t* of the arms not diverged by a two-sample Kolmogorov–Smirnov test, and
//!   the diverged share by Newcombe's interval (hybrid Wilson score) on the difference of the
//!   two shares, each at level [`ALPHA`] split over the trials (Bonferroni).
//!
//! The f64 side runs on the lane engine, bit-identical to the scalar reference.

use serde_json::json;

use crate::engine::compare::{self, Deviation};
use crate::engine::cpu::{CpuEngine, Precision};
use crate::engine::lanes::LaneEngine;
use crate::engine::progress::Progress;
use crate::engine::ArmRecord;
use crate::engine::{ArmOutcomes, Engine};
use crate::physics::metric::metric_values;
use crate::physics::rollout::TrialOutcome;
use crate::setup::plan::Plan;

/// The shift of every component of every x_j(0) for the sensitivity run (rad, rad/s).
pub const PERTURBATION: f64 = 1e-9;
/// The fewest arms a comparison by distribution uses (all, if the run has fewer).
pub const DIST_ARMS: u64 = 256;
/// Family-wise level of the distribution tests of one case.
pub const ALPHA: f64 = 0.01;

/// The f64 outcomes of `arms`, their initial states moved by `shift`.
pub fn run_f64(plan: &Plan, arms: &[u64], shift: f64) -> anyhow::Result<Vec<ArmOutcomes>> {
    let jobs: Vec<_> = arms
        .iter()
        .map(|&a| {
            if shift == 0.0 {
                return plan.job(a);
            }
            let states: Vec<_> = (0..plan.states_per_arm() as u32)
                .map(|j| plan.initial_state(a, j).add_scalar(shift))
                .collect();
            plan.job_with_states(a, &states)
        })
        .collect();
    LaneEngine::default().run_batch(&plan.sim, &jobs, &Progress::hidden())
}

/// The factor from [`PERTURBATION`] to the size of f32's rounding (2⁻²⁴, the GPU's unit
/// roundoff): how far f64 departs from itself is scaled by it before it is held against the
/// tolerance, so that "chaotic" means "a perturbation the size of the GPU's rounding would move
/// f64 beyond tolerance" (linear amplification; t* is compared unscaled, in whole steps).
pub const F32_SCALE: f64 = 5.960_464_477_539_063e-8 / PERTURBATION;

/// Whether the case amplifies rounding beyond tolerance on `arms` (whose unshifted f64
/// outcomes are `f64_out`): f64 with x(0) moved by [`PERTURBATION`], its departure scaled by
/// [`F32_SCALE`], beyond the tolerance of `engine::compare` in some value, or a divergence flag
/// changed; or the f32 CPU engine (the same code in f32) beyond tolerance of f64. With the
/// (unscaled) deviation reports of moved f64 and of f32, against f64.
pub fn sensitivity(
    plan: &Plan,
    arms: &[u64],
    f64_out: &[ArmOutcomes],
) -> anyhow::Result<(bool, Deviation, Deviation)> {
    let moved = run_f64(plan, arms, PERTURBATION)?;
    let mut dev = Deviation::new(plan.sim.dt);
    let mut amplified = false;
    for ((&a, m), c) in arms.iter().zip(&moved).zip(f64_out) {
        dev.add(a, m, c);
        for (mo, co) in m.iter().zip(c) {
            let (Some(mo), Some(co)) = (mo.metrics(), co.metrics()) else {
                continue;
            };
            let (mv, cv) = (metric_values(mo), metric_values(co));
            for k in 0..9 {
                let scale = if k == 8 { 1.0 } else { F32_SCALE };
                let d = (mv[k] - cv[k]).abs() * scale;
                amplified |= !compare::within(k, cv[k] + d, cv[k], plan.sim.dt);
            }
        }
    }
    // The same code in f32 on the CPU: if it departs from f64 beyond tolerance, the case
    // amplifies f32 rounding whatever the GPU does.
    let mut f32_engine = CpuEngine {
        precision: Precision::F32,
    };
    let jobs: Vec<_> = arms.iter().map(|&a| plan.job(a)).collect();
    let f32_out = f32_engine.run_batch(&plan.sim, &jobs, &Progress::hidden())?;
    let mut f32_dev = Deviation::new(plan.sim.dt);
    for ((&a, f), c) in arms.iter().zip(&f32_out).zip(f64_out) {
        f32_dev.add(a, f, c);
    }
    let chaotic = amplified || !dev.flag_mismatch.is_empty() || !f32_dev.ok();
    Ok((chaotic, dev, f32_dev))
}

/// The arms a verify sample of `n` re-runs: `n` (at most all) evenly spaced over `0..arms`.
pub fn sample_arms(arms: u64, n: u64) -> Vec<u64> {
    let m = n.min(arms);
    match m {
        0 => Vec::new(),
        1 => vec![0],
        _ => (0..m).map(|k| k * (arms - 1) / (m - 1)).collect(),
    }
}

/// Compares the GPU's records with f64 by distribution (see the module doc): the JSON report
/// and whether they agree. Uses the arms of [`sample_arms`]`(plan.arms, DIST_ARMS)` found in
/// `records` (a run that kept fewer arms is compared over those, and the report says so).
pub fn by_distribution(
    plan: &Plan,
    records: &[ArmRecord],
) -> anyhow::Result<(serde_json::Value, bool)> {
    let want = sample_arms(plan.arms, DIST_ARMS);
    let mut gpu: Vec<&ArmRecord> = want
        .iter()
        .filter_map(|&a| records.iter().find(|r| r.arm == a))
        .collect();
    if gpu.len() < want.len() {
        gpu = records.iter().collect();
    }
    let arms: Vec<u64> = gpu.iter().map(|r| r.arm).collect();
    let cpu = run_f64(plan, &arms, 0.0)?;
    let trials = plan.trials as usize;
    let level = ALPHA / (2 * trials) as f64;
    let z = normal_quantile(1.0 - level / 2.0);
    let mut agree = true;
    let mut per_trial = Vec::new();
    for j in 0..trials {
        let g: Vec<Option<f64>> = gpu.iter().map(|r| t_track(&r.outcomes, j)).collect();
        let c: Vec<Option<f64>> = cpu.iter().map(|o| t_track(o, j)).collect();
        let (gt, ct): (Vec<f64>, Vec<f64>) = (
            g.iter().flatten().copied().collect(),
            c.iter().flatten().copied().collect(),
        );
        let (gd, cd) = (g.len() - gt.len(), c.len() - ct.len());
        let (d, p) = ks_two_sample(&gt, &ct);
        let (lo, hi) = newcombe_diff(gd as u64, g.len() as u64, cd as u64, c.len() as u64, z);
        let ok = p >= level && lo <= 0.0 && hi >= 0.0;
        agree &= ok;
        per_trial.push(json!({
            "trial": j + 1,
            "t_track_ks_d": d,
            "t_track_ks_p": p,
            "finished": [gt.len(), ct.len()],
            "diverged": [gd, cd],
            "diverged_share_diff_interval": [lo, hi],
            "agree": ok,
        }));
    }
    let v = json!({
        "arms": arms.len(),
        "per_trial": per_trial,
        "level_per_test": level,
        "family_level": ALPHA,
        "rule": "per trial: KS two-sample p >= level on t* of the arms not diverged, and Newcombe's interval on diverged share (gpu - f64) contains 0; pairs are [gpu, f64]",
        "agree": agree,
    });
    Ok((v, agree))
}

/// t* of trial `j`, or `None` if the arm diverged by then.
fn t_track(o: &[TrialOutcome], j: usize) -> Option<f64> {
    o.get(j).and_then(|t| t.metrics()).map(|m| m.t_track)
}

/// The two-sample Kolmogorov–Smirnov statistic `D` and its asymptotic p-value (with the
/// Stephens correction, Numerical Recipes' `kstwo`); `(0, 1)` if a sample is empty.
pub fn ks_two_sample(a: &[f64], b: &[f64]) -> (f64, f64) {
    if a.is_empty() || b.is_empty() {
        return (0.0, 1.0);
    }
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_by(f64::total_cmp);
    b.sort_by(f64::total_cmp);
    let (n, m) = (a.len() as f64, b.len() as f64);
    let (mut i, mut k, mut d) = (0, 0, 0.0f64);
    while i < a.len() && k < b.len() {
        let x = a[i].min(b[k]);
        while i < a.len() && a[i] <= x {
            i += 1;
        }
        while k < b.len() && b[k] <= x {
            k += 1;
        }
        d = d.max((i as f64 / n - k as f64 / m).abs());
    }
    let en = (n * m / (n + m)).sqrt();
    (d, kolmogorov_q((en + 0.12 + 0.11 / en) * d))
}

/// `Q(λ) = 2 Σ_{k≥1} (−1)^{k−1} exp(−2 k² λ²)`, the Kolmogorov survival function.
fn kolmogorov_q(lambda: f64) -> f64 {
    if lambda < 1e-3 {
        return 1.0;
    }
    let mut sum = 0.0;
    for k in 1..=100 {
        let kf = k as f64;
        let term = (-2.0 * kf * kf * lambda * lambda).exp();
        sum += if k % 2 == 1 { term } else { -term };
        if term < 1e-12 {
            break;
        }
    }
    (2.0 * sum).clamp(0.0, 1.0)
}

/// Wilson's score interval for `x` successes in `n` trials at normal quantile `z`.
pub fn wilson(x: u64, n: u64, z: f64) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let (n, p) = (n as f64, x as f64 / n as f64);
    let z2 = z * z;
    let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
    let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
    ((centre - half).max(0.0), (centre + half).min(1.0))
}

/// Newcombe's hybrid score interval (his method 10) for `x1/n1 − x2/n2`.
pub fn newcombe_diff(x1: u64, n1: u64, x2: u64, n2: u64, z: f64) -> (f64, f64) {
    let (l1, u1) = wilson(x1, n1, z);
    let (l2, u2) = wilson(x2, n2, z);
    let p1 = if n1 == 0 { 0.0 } else { x1 as f64 / n1 as f64 };
    let p2 = if n2 == 0 { 0.0 } else { x2 as f64 / n2 as f64 };
    let d = p1 - p2;
    let lo = d - ((p1 - l1).powi(2) + (u2 - p2).powi(2)).sqrt();
    let hi = d + ((u1 - p1).powi(2) + (p2 - l2).powi(2)).sqrt();
    (lo, hi)
}

#[allow(clippy::excessive_precision)]
/// The standard normal quantile (Acklam's rational approximation, relative error < 1.2e-9).
pub fn normal_quantile(p: f64) -> f64 {
    const A: [f64; 6] = [
        -3.969683028665376e1,
        2.209460984245205e2,
        -2.759285104469687e2,
        1.383577518672690e2,
        -3.066479806614716e1,
        2.506628277459239,
    ];
    const B: [f64; 5] = [
        -5.447609879822406e1,
        1.615858368580409e2,
        -1.556989798598866e2,
        6.680131188771972e1,
        -1.328068155288572e1,
    ];
    const C: [f64; 6] = [
        -7.784894002430293e-3,
        -3.223964580411365e-1,
        -2.400758277161838,
        -2.549732539343734,
        4.374664141464968,
        2.938163982698783,
    ];
    const D: [f64; 4] = [
        7.784695709041462e-3,
        3.224671290700398e-1,
        2.445134137142996,
        3.754408661907416,
    ];
    let tail = |q: f64| {
        (((((C[0] * q + C[1]) * q + C[2]) * q + C[3]) * q + C[4]) * q + C[5])
            / ((((D[0] * q + D[1]) * q + D[2]) * q + D[3]) * q + 1.0)
    };
    if p < 0.02425 {
        tail((-2.0 * p.ln()).sqrt())
    } else if p > 1.0 - 0.02425 {
        -tail((-2.0 * (1.0 - p).ln()).sqrt())
    } else {
        let q = p - 0.5;
        let r = q * q;
        (((((A[0] * r + A[1]) * r + A[2]) * r + A[3]) * r + A[4]) * r + A[5]) * q
            / (((((B[0] * r + B[1]) * r + B[2]) * r + B[3]) * r + B[4]) * r + 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normal_quantile_matches_known_values() {
        assert!((normal_quantile(0.975) - 1.959_963_984_540_054).abs() < 1e-8);
        assert!((normal_quantile(0.995) - 2.575_829_303_548_901).abs() < 1e-8);
        assert!((normal_quantile(0.001) + 3.090_232_306_167_814).abs() < 1e-8);
    }

    #[test]
    fn ks_tells_shifted_samples_from_equal_ones() {
        let a: Vec<f64> = (0..300).map(|i| (i as f64 * 0.618_034).fract()).collect();
        let b: Vec<f64> = (0..300).map(|i| (i as f64 * 0.414_214).fract()).collect();
        let (d, p) = ks_two_sample(&a, &b);
        assert!(d < 0.05 && p > 0.5, "same uniform: D {d}, p {p}");
        let c: Vec<f64> = b.iter().map(|x| x + 0.2).collect();
        let (d, p) = ks_two_sample(&a, &c);
        assert!((d - 0.2).abs() < 0.02 && p < 1e-4, "shifted: D {d}, p {p}");
        assert_eq!(ks_two_sample(&a, &a), (0.0, 1.0));
    }

    #[test]
    fn newcombe_contains_zero_only_for_close_shares() {
        let z = normal_quantile(0.995);
        let (lo, hi) = newcombe_diff(30, 256, 28, 256, z);
        assert!(lo < 0.0 && hi > 0.0);
        let (lo, _) = newcombe_diff(80, 256, 20, 256, z);
        assert!(lo > 0.0);
        // Newcombe (1998), table II, example (a): 56/70 − 48/80, 95%: [0.0524, 0.3339].
        let (lo, hi) = newcombe_diff(56, 70, 48, 80, normal_quantile(0.975));
        assert!(
            (lo - 0.0524).abs() < 1e-4 && (hi - 0.3339).abs() < 1e-4,
            "{lo} {hi}"
        );
    }
}
