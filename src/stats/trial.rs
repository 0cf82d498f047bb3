//! Per-trial statistics over arms.

use crate::physics::rollout::{metric_values, METRIC_NAMES};
use crate::stats::summary::Summary;
use crate::study::runner::ArmRecord;

/// The per-trial statistics of a set of arms.
#[derive(Clone, Debug)]
pub struct TrialStats {
    pub trial: usize,
    pub arms: usize,
    pub diverged: usize,
    /// One summary per metric of [`METRIC_NAMES`], over the non-diverged arms.
    pub metrics: Vec<Summary>,
}

/// Statistics per trial over `records`.
pub fn trial_stats<'a>(
    records: impl IntoIterator<Item = &'a ArmRecord> + Clone,
    trials: usize,
) -> Vec<TrialStats> {
    (0..trials)
        .map(|j| {
            let mut cols: Vec<Vec<f64>> = vec![Vec::new(); METRIC_NAMES.len()];
            let mut arms = 0;
            let mut diverged = 0;
            for r in records.clone() {
                arms += 1;
                match r.outcomes[j].metrics() {
                    Some(m) => {
                        for (c, v) in cols.iter_mut().zip(metric_values(m)) {
                            c.push(v);
                        }
                    }
                    None => diverged += 1,
                }
            }
            TrialStats {
                trial: j,
                arms,
                diverged,
                metrics: cols.iter().map(|c| Summary::of(c)).collect(),
            }
        })
        .collect()
}

/// The tracking times (s) of the non-diverged arms at trial `trial`.
pub fn t_track_values(records: &[ArmRecord], trial: usize) -> Vec<f64> {
    records
        .iter()
        .filter_map(|r| r.outcomes.get(trial).and_then(|o| o.metrics()))
        .map(|m| m.t_track)
        .collect()
}
