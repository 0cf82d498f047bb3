//! Per-arm values kept for paired comparisons and intervals: for every arm of a point, its
//! sample index and, per trial, whether it had diverged and its metrics as the statistics count
//! them (+∞ for a diverged arm, and for the t* of an arm that never tracked), then its
//! iterations to converge (+∞ for never).
//!
//! Kept only while a study is exact ([`crate::stats::state::StatsMode::Exact`], the budget
//! `metrics.exact_values`); merged by concatenation and sorted by arm when read, so chunks,
//! resumes and shards give the same rows in any order.

use serde::{Deserialize, Serialize};

use crate::engine::ArmRecord;
use crate::physics::metric::{metric_values, METRIC_NAMES, T_TRACK};
use crate::stats::convergence::{itc_value, iterations_to_converge};
use crate::stats::trial::never_tracked;

/// Values per trial in a row: the diverged flag (0 or 1), then every metric of [`METRIC_NAMES`].
pub const PER_TRIAL: usize = METRIC_NAMES.len() + 1;

/// One arm's values (see the module's documentation for the layout).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ArmRow {
    pub arm: u64,
    pub values: Vec<f64>,
}

impl ArmRow {
    /// Whether the arm had diverged by trial `j` (0-based).
    pub fn diverged(&self, j: usize) -> bool {
        self.values[j * PER_TRIAL] != 0.0
    }

    /// Metric `m` of [`METRIC_NAMES`] at trial `j` (0-based) as the statistics count it.
    pub fn metric(&self, j: usize, m: usize) -> f64 {
        self.values[j * PER_TRIAL + 1 + m]
    }

    /// Iterations to converge, "never" as +∞.
    pub fn itc(&self) -> f64 {
        *self.values.last().expect("an itc value")
    }

    /// Trials in the row.
    pub fn trials(&self) -> usize {
        (self.values.len() - 1) / PER_TRIAL
    }
}

/// The rows of a point's arms, in the order they were added.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct ArmRows {
    pub rows: Vec<ArmRow>,
}

impl ArmRows {
    /// Adds an arm; `tol` is `metrics.tol`, `eps` `metrics.epsilon` (rad).
    pub fn add(&mut self, r: &ArmRecord, tol: f64, eps: f64) {
        let mut values = Vec::with_capacity(r.outcomes.len() * PER_TRIAL + 1);
        for o in &r.outcomes {
            match o.metrics() {
                None => {
                    values.push(1.0);
                    values.extend(std::iter::repeat_n(f64::INFINITY, METRIC_NAMES.len()));
                }
                Some(m) => {
                    values.push(0.0);
                    let never = never_tracked(m, tol);
                    for (i, v) in metric_values(m).into_iter().enumerate() {
                        values.push(if i == T_TRACK && never {
                            f64::INFINITY
                        } else {
                            v
                        });
                    }
                }
            }
        }
        values.push(itc_value(iterations_to_converge(r, eps)));
        self.rows.push(ArmRow { arm: r.arm, values });
    }

    pub fn merge(&mut self, o: &ArmRows) {
        self.rows.extend_from_slice(&o.rows);
    }

    /// The rows sorted by arm.
    pub fn sorted(&self) -> Vec<ArmRow> {
        let mut v = self.rows.clone();
        v.sort_by_key(|r| r.arm);
        v
    }
}
