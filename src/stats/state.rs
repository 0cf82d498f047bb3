//! The mergeable statistics state of a point (or a run): counts and [`Dist`]s from which every
//! summary of [`PointStats`] follows. A chunk of arms makes a state; states merge exactly and in
//! any order; [`PointState::finish`] gives the same `PointStats` however the arms were split
//! (chunks, threads, engine batches, shards, resumes).
//!
//! Whether the distributions are exact or sketched is the study's [`StatsMode`], chosen once
//! from its size ([`StatsMode::for_study`]), never from how it runs.

use serde::{Deserialize, Serialize};

use crate::engine::ArmRecord;
use crate::physics::metric::{metric_values, METRIC_NAMES, T_TRACK};
use crate::physics::rollout::TrialOutcome;
use crate::stats::convergence::{
    contraction_ratio, itc_value, iterations_to_converge, ratio_geomean, Convergence, PointStats,
};
use crate::stats::paired::{ArmRow, ArmRows};
use crate::stats::sketch::{Dist, DistKind};
use crate::stats::summary::Summary;
use crate::stats::trial::{never_tracked, TrialStats};

/// Exact distributions, or histograms and sketches.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum StatsMode {
    /// Every value kept: summaries as of a run held in memory.
    Exact,
    /// t* and iterations to converge in exact histograms, the continuous metrics in sketches.
    Sketched,
}

impl StatsMode {
    /// Values kept per arm with `trials` trials: per trial 9 metrics, t* of the arms that
    /// tracked and a contraction ratio; per arm iterations to converge (twice) and two mean
    /// ratios.
    pub fn values_per_arm(trials: u32) -> u64 {
        trials as u64 * (METRIC_NAMES.len() as u64 + 2) + 4
    }

    /// The mode of a study of `arms` arms in all (every point's) with `trials` trials: exact
    /// while its values fit `exact_values`.
    pub fn for_study(arms: u64, trials: u32, exact_values: u64) -> StatsMode {
        if arms.saturating_mul(Self::values_per_arm(trials)) <= exact_values {
            StatsMode::Exact
        } else {
            StatsMode::Sketched
        }
    }

    /// Exact, or a histogram for values on a grid and a sketch for the others.
    fn kind(self, on_grid: bool) -> DistKind {
        match (self, on_grid) {
            (StatsMode::Exact, _) => DistKind::Exact,
            (StatsMode::Sketched, true) => DistKind::Histogram,
            (StatsMode::Sketched, false) => DistKind::Sketch,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            StatsMode::Exact => "exact",
            StatsMode::Sketched => "sketched",
        }
    }
}

/// One trial's state.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrialState {
    pub arms: u64,
    pub diverged: u64,
    pub never: u64,
    /// Per metric of [`METRIC_NAMES`], the values of the arms that did not diverge, as the
    /// engines report them (t* = T when never tracked).
    pub raw: Vec<Dist>,
    /// t* of the arms that tracked.
    pub tracked: Dist,
    /// Contraction ratios of the tail error to the trial before (none at the first trial).
    pub ratio: Dist,
}

impl TrialState {
    pub fn new(mode: StatsMode) -> TrialState {
        TrialState {
            arms: 0,
            diverged: 0,
            never: 0,
            raw: (0..METRIC_NAMES.len())
                .map(|m| Dist::new(mode.kind(m == T_TRACK)))
                .collect(),
            tracked: Dist::new(mode.kind(true)),
            ratio: Dist::new(mode.kind(false)),
        }
    }

    /// Counts one arm's outcome; `tol` is the tracking tolerance (rad).
    pub fn add(&mut self, o: &TrialOutcome, tol: f64) {
        self.arms += 1;
        match o.metrics() {
            None => self.diverged += 1,
            Some(m) => {
                for (d, v) in self.raw.iter_mut().zip(metric_values(m)) {
                    d.push(v);
                }
                if never_tracked(m, tol) {
                    self.never += 1;
                } else {
                    self.tracked.push(m.t_track);
                }
            }
        }
    }

    pub fn merge(&mut self, o: &TrialState) {
        self.arms += o.arms;
        self.diverged += o.diverged;
        self.never += o.never;
        for (a, b) in self.raw.iter_mut().zip(&o.raw) {
            a.merge(b);
        }
        self.tracked.merge(&o.tracked);
        self.ratio.merge(&o.ratio);
    }

    /// The trial's statistics (`trial` 0-based): the summaries of [`TrialStats`].
    pub fn finish(&self, trial: usize) -> TrialStats {
        let n = METRIC_NAMES.len();
        let metrics: Vec<Summary> = self.raw.iter().map(Dist::summary).collect();
        let finished = (0..n)
            .map(|m| match m {
                T_TRACK => self.tracked.summary_with_inf(self.never),
                _ => metrics[m].clone(),
            })
            .collect();
        let all = (0..n)
            .map(|m| match m {
                T_TRACK => self.tracked.summary_with_inf(self.never + self.diverged),
                _ => self.raw[m].summary_with_inf(self.diverged),
            })
            .collect();
        TrialStats {
            trial,
            arms: self.arms as usize,
            diverged: self.diverged as usize,
            never: self.never as usize,
            metrics,
            all,
            finished,
        }
    }
}

/// A point's state: per trial, and its convergence over trials.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PointState {
    pub mode: StatsMode,
    pub trials: Vec<TrialState>,
    pub arms: u64,
    /// Arms diverged by the last trial.
    pub diverged: u64,
    pub converged: u64,
    /// Iterations to converge, "never" as +∞, over every arm and over the arms that ended.
    pub itc: Dist,
    pub itc_finished: Dist,
    /// Per arm, the geometric mean of its contraction ratios from trial 2 and from trial 3.
    pub ratio_gm: Dist,
    pub ratio_gm_from3: Dist,
    /// Every arm's values for paired comparisons and intervals ([`ArmRows`]); only in the exact
    /// mode.
    pub rows: Option<ArmRows>,
}

impl PointState {
    pub fn new(trials: u32, mode: StatsMode) -> PointState {
        PointState {
            mode,
            trials: (0..trials).map(|_| TrialState::new(mode)).collect(),
            arms: 0,
            diverged: 0,
            converged: 0,
            itc: Dist::new(mode.kind(true)),
            itc_finished: Dist::new(mode.kind(true)),
            ratio_gm: Dist::new(mode.kind(false)),
            ratio_gm_from3: Dist::new(mode.kind(false)),
            rows: (mode == StatsMode::Exact).then(ArmRows::default),
        }
    }

    /// Counts one arm; `tol` is `metrics.tol` and `eps` `metrics.epsilon` (rad).
    pub fn add(&mut self, r: &ArmRecord, tol: f64, eps: f64) {
        let k = self.trials.len();
        for (j, t) in self.trials.iter_mut().enumerate() {
            t.add(&r.outcomes[j], tol);
            if let Some(x) = contraction_ratio(r, j) {
                t.ratio.push(x);
            }
        }
        self.arms += 1;
        let ended = r.outcomes.last().is_some_and(|o| o.metrics().is_some());
        let itc = iterations_to_converge(r, eps);
        self.itc.push(itc_value(itc));
        if ended {
            self.itc_finished.push(itc_value(itc));
        } else {
            self.diverged += 1;
        }
        if itc.is_some() {
            self.converged += 1;
        }
        if let Some(g) = ratio_geomean(r, 1, k) {
            self.ratio_gm.push(g);
        }
        if let Some(g) = ratio_geomean(r, 2, k) {
            self.ratio_gm_from3.push(g);
        }
        if let Some(rows) = &mut self.rows {
            rows.add(r, tol, eps);
        }
    }

    pub fn merge(&mut self, o: &PointState) {
        for (a, b) in self.trials.iter_mut().zip(&o.trials) {
            a.merge(b);
        }
        self.arms += o.arms;
        self.diverged += o.diverged;
        self.converged += o.converged;
        self.itc.merge(&o.itc);
        self.itc_finished.merge(&o.itc_finished);
        self.ratio_gm.merge(&o.ratio_gm);
        self.ratio_gm_from3.merge(&o.ratio_gm_from3);
        if let (Some(a), Some(b)) = (&mut self.rows, &o.rows) {
            a.merge(b);
        }
    }

    /// Every arm's values sorted by arm (`None` in the sketched mode).
    pub fn arm_rows(&self) -> Option<Vec<ArmRow>> {
        self.rows.as_ref().map(ArmRows::sorted)
    }

    /// The point's statistics; `rho` is (ρ of eq. 16 as printed, with the U-model's B).
    pub fn finish(&self, rho: (f64, f64)) -> PointStats {
        PointStats {
            trials: self
                .trials
                .iter()
                .enumerate()
                .map(|(j, t)| t.finish(j))
                .collect(),
            ratio: self.trials.iter().map(|t| t.ratio.summary()).collect(),
            conv: Convergence {
                arms: self.arms as usize,
                diverged: self.diverged as usize,
                converged: self.converged as usize,
                itc: self.itc.summary(),
                itc_finished: self.itc_finished.summary(),
                ratio_gm: self.ratio_gm.summary(),
                ratio_gm_from3: self.ratio_gm_from3.summary(),
                rho_eq16: rho.0,
                rho_u_model: rho.1,
            },
        }
    }

    /// At `trial` (0-based): the t* of the arms that tracked (exact in either mode: t* lies on
    /// the dt grid), and how many never tracked and how many diverged.
    pub fn outcomes(&self, trial: usize) -> (Vec<f64>, usize, usize) {
        match self.trials.get(trial) {
            Some(t) => (
                t.tracked.values().unwrap_or_default(),
                t.never as usize,
                t.diverged as usize,
            ),
            None => (Vec::new(), 0, 0),
        }
    }
}

/// Statistics per trial over `records` held in memory (exact); `tol` is the tracking tolerance
/// (`metrics.tol`, rad).
pub fn trial_stats<'a>(
    records: impl IntoIterator<Item = &'a ArmRecord>,
    trials: usize,
    tol: f64,
) -> Vec<TrialStats> {
    let mut t: Vec<TrialState> = (0..trials)
        .map(|_| TrialState::new(StatsMode::Exact))
        .collect();
    for r in records {
        for (j, s) in t.iter_mut().enumerate() {
            s.add(&r.outcomes[j], tol);
        }
    }
    t.iter().enumerate().map(|(j, s)| s.finish(j)).collect()
}
