//! Convergence over trials: the tail error, iterations to converge, contraction ratios, and
//! [`PointStats`], everything computed for one sweep point.

use crate::setup::plan::Plan;
use crate::stats::summary::Summary;
use crate::stats::trial::{self, TrialStats};
use crate::study::runner::ArmRecord;

/// The tail error of a trial: the larger joint's tail sup |e|, rad (`None` if diverged).
pub fn tail_error(r: &ArmRecord, trial: usize) -> Option<f64> {
    r.outcomes[trial]
        .metrics()
        .map(|m| m.tail[0].max(m.tail[1]))
}

/// The trial (0-based) from which the tail error stays below `eps` in every later trial;
/// `None` ("never") when the last trial is not below it or the arm diverged.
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

/// Convergence statistics of a point.
#[derive(Clone, Debug)]
pub struct Convergence {
    pub arms: usize,
    /// Arms that converged (tail error below ε from some trial on).
    pub converged: usize,
    /// Iterations to converge of the converged arms (trial index, 0-based).
    pub itc: Summary,
    /// The same over every arm with "never" counted as K (worse than any converged arm).
    pub itc_all: Summary,
    /// Per arm, the geometric mean of its contraction ratios over trials 1..K−1.
    pub ratio_gm: Summary,
    /// ρ of eq. 16 as printed and with the U-model's B.
    pub rho_eq16: f64,
    pub rho_u_model: f64,
}

/// Everything computed for one point.
#[derive(Clone, Debug)]
pub struct PointStats {
    pub trials: Vec<TrialStats>,
    /// Per trial, the contraction ratios over arms (empty at trial 0).
    pub ratio: Vec<Summary>,
    pub conv: Convergence,
}

/// The statistics of one point from its records.
pub fn point_stats(plan: &Plan, records: &[ArmRecord]) -> PointStats {
    let k = plan.trials as usize;
    let eps = plan.config.metrics.epsilon;
    let trials = trial::trial_stats(records, k);
    let ratio = (0..k)
        .map(|j| {
            let v: Vec<f64> = records
                .iter()
                .filter_map(|r| contraction_ratio(r, j))
                .collect();
            Summary::of(&v)
        })
        .collect();
    let itc_opt: Vec<Option<usize>> = records
        .iter()
        .map(|r| iterations_to_converge(r, eps))
        .collect();
    let conv_v: Vec<f64> = itc_opt.iter().flatten().map(|&j| j as f64).collect();
    let all_v: Vec<f64> = itc_opt
        .iter()
        .map(|o| o.map_or(k as f64, |j| j as f64))
        .collect();
    let gm: Vec<f64> = records
        .iter()
        .filter_map(|r| {
            let logs: Vec<f64> = (1..k)
                .filter_map(|j| contraction_ratio(r, j))
                .filter(|x| *x > 0.0)
                .map(f64::ln)
                .collect();
            (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
        })
        .collect();
    PointStats {
        trials,
        ratio,
        conv: Convergence {
            arms: records.len(),
            converged: conv_v.len(),
            itc: Summary::of(&conv_v),
            itc_all: Summary::of(&all_v),
            ratio_gm: Summary::of(&gm),
            rho_eq16: plan.rho.eq16,
            rho_u_model: plan.rho.u_model,
        },
    }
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
    }
}
