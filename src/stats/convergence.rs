//! Convergence over trials: the tail error, iterations to converge, contraction ratios, and
//! [`PointStats`], everything computed for one sweep point.

use crate::engine::ArmRecord;
use crate::stats::summary::Summary;
use crate::stats::trial::TrialStats;

/// The tail error of a trial: the larger joint's tail sup |e|, rad (`None` if diverged).
pub fn tail_error(r: &ArmRecord, trial: usize) -> Option<f64> {
    r.outcomes[trial]
        .metrics()
        .map(|m| m.tail[0].max(m.tail[1]))
}

/// **Iterations to converge** of an arm, the one definition every output uses: the number of
/// learning iterations before the first trial from which the tail error stays below `eps` in
/// every later trial (0: trial 1 already is, and stays); `None` ("never") when the last trial
/// is not below it or the arm diverged. Statistics count "never" as +∞ ([`itc_value`]).
pub fn iterations_to_converge(r: &ArmRecord, eps: f64) -> Option<usize> {
    let k = r.outcomes.len();
    let mut first = None;
    for j in (0..k).rev() {
        match tail_error(r, j) {
            Some(e) if e < eps => first = Some(j),
            _ => break,
        }
    }
    first
}

/// Iterations to converge as the statistics count them: "never" is +∞.
pub fn itc_value(itc: Option<usize>) -> f64 {
    itc.map_or(f64::INFINITY, |j| j as f64)
}

/// The per-trial contraction ratio of an arm's tail error, `e_j / e_{j−1}` (`None` where either
/// trial diverged or `e_{j−1}` = 0).
pub fn contraction_ratio(r: &ArmRecord, trial: usize) -> Option<f64> {
    if trial == 0 {
        return None;
    }
    match (tail_error(r, trial - 1), tail_error(r, trial)) {
        (Some(a), Some(b)) if a > 0.0 => Some(b / a),
        _ => None,
    }
}

/// The geometric mean of an arm's contraction ratios over the 0-based trials `from..k` (the
/// ratios of trial j + 1 to trial j in 1-based numbers); `None` without a positive ratio.
pub fn ratio_geomean(r: &ArmRecord, from: usize, k: usize) -> Option<f64> {
    let logs: Vec<f64> = (from.max(1)..k)
        .filter_map(|j| contraction_ratio(r, j))
        .filter(|x| *x > 0.0)
        .map(f64::ln)
        .collect();
    (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
}

/// Convergence statistics of a point.
#[derive(Clone, Debug)]
pub struct Convergence {
    pub arms: usize,
    /// Arms diverged by the last trial.
    pub diverged: usize,
    /// Arms that converged (tail error below ε from some trial on).
    pub converged: usize,
    /// Iterations to converge over every arm, "never" counted as +∞.
    pub itc: Summary,
    /// The same over the arms that did not diverge (`--max-diverged`).
    pub itc_finished: Summary,
    /// Per arm, the geometric mean of its contraction ratios from trial 2 on (r_2 … r_K).
    pub ratio_gm: Summary,
    /// The same without the first ratio (r_3 … r_K): the first drop, from the feedback-only
    /// first trial, does not dominate it.
    pub ratio_gm_from3: Summary,
    /// ρ of eq. 16 as printed and with the U-model's B.
    pub rho_eq16: f64,
    pub rho_u_model: f64,
}

/// Everything computed for one point (or one run).
#[derive(Clone, Debug)]
pub struct PointStats {
    pub trials: Vec<TrialStats>,
    /// Per trial, the contraction ratios over arms (empty at the first trial).
    pub ratio: Vec<Summary>,
    pub conv: Convergence,
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use nalgebra::Vector4;

    fn rec(tails: &[Option<f64>]) -> ArmRecord {
        ArmRecord {
            arm: 0,
            x0: vec![Vector4::zeros(); tails.len()],
            outcomes: tails
                .iter()
                .map(|t| match t {
                    Some(e) => TrialOutcome::Done(TrialMetrics {
                        tail: [*e, e / 2.0],
                        ..Default::default()
                    }),
                    None => TrialOutcome::Diverged,
                })
                .collect(),
        }
    }

    #[test]
    fn convergence_definitions() {
        let r = rec(&[Some(1.0), Some(0.005), Some(0.02), Some(0.004), Some(0.001)]);
        assert_eq!(iterations_to_converge(&r, 0.01), Some(3));
        assert_eq!(contraction_ratio(&r, 1), Some(0.005));
        assert_eq!(contraction_ratio(&r, 0), None);
        assert_eq!(
            iterations_to_converge(&rec(&[Some(0.001), Some(0.5)]), 0.01),
            None
        );
        assert_eq!(
            iterations_to_converge(&rec(&[Some(0.001), None]), 0.01),
            None
        );
        assert_eq!(
            iterations_to_converge(&rec(&[Some(0.001), Some(0.002)]), 0.01),
            Some(0)
        );
        assert_eq!(itc_value(None), f64::INFINITY);
        // Ratios 0.005, 4, 0.2, 0.25: from trial 2 on, and without the first drop.
        let gm = |xs: &[f64]| (xs.iter().map(|x| x.ln()).sum::<f64>() / xs.len() as f64).exp();
        let all = ratio_geomean(&r, 1, 5).unwrap();
        let from3 = ratio_geomean(&r, 2, 5).unwrap();
        assert!((all - gm(&[0.005, 4.0, 0.2, 0.25])).abs() < 1e-12);
        assert!((from3 - gm(&[4.0, 0.2, 0.25])).abs() < 1e-12);
        assert!(from3 > all, "the first drop pulls the mean down");
    }
}
