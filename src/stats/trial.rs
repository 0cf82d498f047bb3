//! Per-trial statistics over arms, and what "never tracked" means.
//!
//! A trial of an arm ends one of three ways ([`Tracking`]): it **diverged** (the state left the
//! bound), it **never tracked** (it ran to T but the error at T is still above
//! `metrics.tol` on a joint: the last sample beyond the tolerance is the last sample, so no
//! t* ≤ T exists; the engines then report t* = T), or it **tracked** from t* on (t* = T
//! included: within the tolerance at the last sample only). "Never tracked" is read from the
//! metrics the engines already return: `max(end1, end2) > metrics.tol` (docs/sweep.md).

use crate::engine::ArmRecord;
use crate::physics::rollout::{TrialMetrics, TrialOutcome};
use crate::stats::summary::Summary;

/// Whether a finished trial never tracked: its error at T is above `tol` on a joint.
pub fn never_tracked(m: &TrialMetrics, tol: f64) -> bool {
    m.end[0] > tol || m.end[1] > tol
}

/// How a trial ended, as far as tracking goes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Tracking {
    /// Within the tolerance from t* (s) on.
    Tracked(f64),
    /// Ran to T without ending within the tolerance.
    Never,
    /// The state left the bound.
    Diverged,
}

/// How `o` ended, with tracking tolerance `tol` (rad).
pub fn tracking(o: &TrialOutcome, tol: f64) -> Tracking {
    match o.metrics() {
        None => Tracking::Diverged,
        Some(m) if never_tracked(m, tol) => Tracking::Never,
        Some(m) => Tracking::Tracked(m.t_track),
    }
}

/// The per-trial statistics of a set of arms.
#[derive(Clone, Debug)]
pub struct TrialStats {
    /// The trial's index, 0-based (people read `trial + 1`).
    pub trial: usize,
    pub arms: usize,
    /// Arms diverged by this trial.
    pub diverged: usize,
    /// Arms that ran to T without tracking.
    pub never: usize,
    /// One summary per metric of [`METRIC_NAMES`](crate::physics::metric::METRIC_NAMES) over the non-diverged arms, as the engines
    /// report them (t* = T when never tracked): the convergence bands and the paper's figures.
    pub metrics: Vec<Summary>,
    /// Over every arm, a diverged arm's metrics and a never-tracked t* counted as +∞: summary
    /// columns `M_STAT` and the objectives by default.
    pub all: Vec<Summary>,
    /// Over the non-diverged arms, a never-tracked t* counted as +∞: columns `finished_M_STAT`
    /// and the objectives under `--max-diverged`.
    pub finished: Vec<Summary>,
}

impl TrialStats {
    /// Arms with a finite t* (tracked).
    pub fn tracked(&self) -> usize {
        self.arms - self.diverged - self.never
    }

    /// The share of arms diverged.
    pub fn diverged_fraction(&self) -> f64 {
        self.diverged as f64 / self.arms.max(1) as f64
    }

    /// The share of arms that never tracked.
    pub fn never_fraction(&self) -> f64 {
        self.never as f64 / self.arms.max(1) as f64
    }
}

/// The tracking times (s) of the non-diverged arms at trial `trial` (as the engines report
/// them: t* = T when never tracked).
pub fn t_track_values(records: &[ArmRecord], trial: usize) -> Vec<f64> {
    records
        .iter()
        .filter_map(|r| r.outcomes.get(trial).and_then(|o| o.metrics()))
        .map(|m| m.t_track)
        .collect()
}

/// At trial `trial`: the tracking times (s) of the arms that tracked, and how many never
/// tracked and how many diverged.
pub fn t_track_outcomes(records: &[ArmRecord], trial: usize, tol: f64) -> (Vec<f64>, usize, usize) {
    let (mut t, mut never, mut diverged) = (Vec::new(), 0, 0);
    for r in records {
        match r.outcomes.get(trial).map(|o| tracking(o, tol)) {
            Some(Tracking::Tracked(x)) => t.push(x),
            Some(Tracking::Never) => never += 1,
            Some(Tracking::Diverged) => diverged += 1,
            None => {}
        }
    }
    (t, never, diverged)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::metric::{TAIL1, T_TRACK};
    use crate::stats::state::trial_stats;
    use nalgebra::Vector4;

    fn done(end: f64, t: f64) -> TrialOutcome {
        TrialOutcome::Done(TrialMetrics {
            end: [end, 0.0],
            tail: [end, end],
            t_track: t,
            ..Default::default()
        })
    }

    #[test]
    fn never_tracked_is_told_from_tracked_at_the_end() {
        let tol = 0.01;
        // t* = T in both, but only the first is still beyond the tolerance at T.
        assert_eq!(tracking(&done(0.5, 1.0), tol), Tracking::Never);
        assert_eq!(tracking(&done(0.001, 1.0), tol), Tracking::Tracked(1.0));
        assert_eq!(tracking(&TrialOutcome::Diverged, tol), Tracking::Diverged);
        let recs: Vec<ArmRecord> = [done(0.5, 1.0), done(0.001, 0.2), TrialOutcome::Diverged]
            .into_iter()
            .enumerate()
            .map(|(i, o)| ArmRecord {
                arm: i as u64,
                x0: vec![Vector4::zeros()],
                outcomes: vec![o],
            })
            .collect();
        let s = &trial_stats(&recs, 1, tol)[0];
        assert_eq!((s.arms, s.diverged, s.never, s.tracked()), (3, 1, 1, 1));
        // Every arm counts: the never-tracked and the diverged arm are +∞.
        assert_eq!(s.all[T_TRACK].count, 3);
        assert_eq!(s.all[T_TRACK].p50, Some(f64::INFINITY));
        assert_eq!(s.all[T_TRACK].min, Some(0.2));
        assert_eq!(s.finished[T_TRACK].count, 2);
        assert_eq!(s.finished[T_TRACK].max, Some(f64::INFINITY));
        // The engines' view (the paper's figures) is unchanged: t* = T.
        assert_eq!(s.metrics[T_TRACK].max, Some(1.0));
        assert_eq!(s.all[TAIL1].max, Some(f64::INFINITY));
        assert_eq!(s.finished[TAIL1].max, Some(0.5));
        assert_eq!(t_track_outcomes(&recs, 0, tol), (vec![0.2], 1, 1));
    }
}
