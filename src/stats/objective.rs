//! Objectives a sweep minimises (`--objective`, `docs/sweep.md`), statistics by name, and the
//! ranking of points.

use crate::physics::rollout::METRIC_NAMES;
use crate::stats::convergence::PointStats;
use crate::stats::summary::{wilson95, Summary};
use crate::stats::trial::TrialStats;
use crate::study::grid::SweepError;

/// The statistics named in summary.csv columns and objectives.
pub const STAT_NAMES: [&str; 7] = ["mean", "std", "p5", "p50", "p95", "p99", "max"];

/// A statistic of a [`Summary`] by name.
pub fn stat_of(s: &Summary, name: &str) -> Option<f64> {
    match name {
        "mean" => s.mean,
        "std" => s.std,
        "min" => s.min,
        "p5" => s.p5,
        "p50" | "median" => s.p50,
        "p95" => s.p95,
        "p99" => s.p99,
        "max" => s.max,
        _ => None,
    }
}

/// What a sweep minimises to choose its best point (`--objective`, `docs/sweep.md`).
#[derive(Clone, Debug, PartialEq)]
pub enum Objective {
    /// A statistic of a metric at the last trial; a joint-less metric (`tail`, `sup`, `rms`,
    /// `end`) is the larger of the two joints' statistics.
    Metric { stat: String, metric: String },
    /// The fraction of arms diverged by the last trial.
    Diverged,
    /// A statistic of iterations to converge over every arm ("never" counted as K).
    Iterations { stat: String },
}

impl Objective {
    /// Parses `STAT-METRIC` (e.g. `p95-t-track`, `p50-tail2`), `diverged` or `itc-STAT`.
    pub fn parse(s: &str) -> Result<Objective, SweepError> {
        let bad = |m: &str| SweepError::BadObjective(s.to_string(), m.to_string());
        let known = "expected STAT-METRIC with STAT one of mean, std, p5, p50, p95, p99, max and METRIC one of \
                     t-track, tail, sup, rms, end (the worse joint) or tail1, tail2, sup1, ...; or diverged; or itc-STAT";
        if s == "diverged" {
            return Ok(Objective::Diverged);
        }
        let (stat, metric) = s.split_once('-').ok_or_else(|| bad(known))?;
        if stat == "itc" || stat == "iterations" {
            if !STAT_NAMES.contains(&metric) {
                return Err(bad(known));
            }
            return Ok(Objective::Iterations {
                stat: metric.into(),
            });
        }
        let metric = metric.replace('-', "_");
        let ok_metric = METRIC_NAMES.contains(&metric.as_str())
            || ["tail", "sup", "rms", "end"].contains(&metric.as_str());
        if !STAT_NAMES.contains(&stat) || !ok_metric {
            return Err(bad(known));
        }
        Ok(Objective::Metric {
            stat: stat.into(),
            metric,
        })
    }

    /// The objective's name as `--objective` spells it.
    pub fn name(&self) -> String {
        match self {
            Objective::Metric { stat, metric } => format!("{stat}-{}", metric.replace('_', "-")),
            Objective::Diverged => "diverged".into(),
            Objective::Iterations { stat } => format!("itc-{stat}"),
        }
    }

    /// The objective's unit, for labels.
    pub fn unit(&self) -> &'static str {
        match self {
            Objective::Metric { metric, .. } if metric == "t_track" => "s",
            Objective::Metric { .. } => "rad",
            Objective::Diverged => "fraction",
            Objective::Iterations { .. } => "trials",
        }
    }

    /// The objective's value at a point (smaller is better; `None` when undefined, e.g. every
    /// arm diverged).
    pub fn value(&self, ps: &PointStats) -> Option<f64> {
        let last = ps.trials.last()?;
        match self {
            Objective::Metric { stat, metric } => metric_stat(last, stat, metric),
            Objective::Diverged => Some(last.diverged as f64 / last.arms.max(1) as f64),
            Objective::Iterations { stat } => stat_of(&ps.conv.itc_all, stat),
        }
    }
}

/// A statistic of a metric in one trial's stats (`tail` etc.: the larger joint's).
pub fn metric_stat(ts: &TrialStats, stat: &str, metric: &str) -> Option<f64> {
    let col = |name: &str| {
        METRIC_NAMES
            .iter()
            .position(|m| *m == name)
            .and_then(|i| stat_of(&ts.metrics[i], stat))
    };
    if METRIC_NAMES.contains(&metric) {
        return col(metric);
    }
    match (col(&format!("{metric}1")), col(&format!("{metric}2"))) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    }
}

fn key_order(x: Option<f64>) -> f64 {
    match x {
        Some(v) if v.is_finite() => v,
        _ => f64::INFINITY,
    }
}

/// Point indices from best to worst: the objective, then the p95 tail error at the last trial,
/// then the diverged fraction, then the index.
pub fn rank(objective: &Objective, stats: &[PointStats]) -> Vec<usize> {
    let tie = Objective::Metric {
        stat: "p95".into(),
        metric: "tail".into(),
    };
    let keys: Vec<[f64; 3]> = stats
        .iter()
        .map(|s| {
            [
                key_order(objective.value(s)),
                key_order(tie.value(s)),
                key_order(Objective::Diverged.value(s)),
            ]
        })
        .collect();
    let mut idx: Vec<usize> = (0..stats.len()).collect();
    idx.sort_by(|&a, &b| {
        keys[a]
            .iter()
            .zip(&keys[b])
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    idx
}

/// The diverged fraction and its Wilson 95% interval of one trial.
pub fn diverged_fraction(ts: &TrialStats) -> (f64, f64, f64) {
    let (lo, hi) = wilson95(ts.diverged, ts.arms);
    (ts.diverged as f64 / ts.arms.max(1) as f64, lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn objectives_parse() {
        assert_eq!(
            Objective::parse("p95-t-track").unwrap().name(),
            "p95-t-track"
        );
        assert_eq!(Objective::parse("p50-tail2").unwrap().name(), "p50-tail2");
        assert_eq!(Objective::parse("diverged").unwrap(), Objective::Diverged);
        assert!(Objective::parse("itc-p50").is_ok());
        assert!(Objective::parse("p97-t-track").is_err());
        assert!(Objective::parse("p95-speed").is_err());
    }
}
