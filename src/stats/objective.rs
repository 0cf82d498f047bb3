//! Objectives a sweep minimises (`--objective`, `docs/sweep.md`), statistics by name, and the
//! [`Criterion`] a ranking uses: the objective, the trials it reads (`--objective-trial`,
//! `--objective-over`) and the divergence constraint (`--max-diverged`).

use crate::physics::metric::METRIC_NAMES;
use crate::setup::config::ConfigError;
use crate::stats::convergence::PointStats;
use crate::stats::summary::{wilson95, Summary};
use crate::stats::trial::TrialStats;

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
    /// A statistic of a metric; a joint-less metric (`tail`, `sup`, `rms`, `end`) is the larger
    /// of the two joints' statistics.
    Metric { stat: String, metric: String },
    /// The fraction of arms diverged.
    Diverged,
    /// A statistic of iterations to converge ("never" counted as +∞).
    Iterations { stat: String },
}

impl Objective {
    /// Parses `STAT-METRIC` (e.g. `p95-t-track`, `p50-tail2`), `diverged` or `itc-STAT`.
    pub fn parse(s: &str) -> Result<Objective, ConfigError> {
        let bad = |m: &str| ConfigError::Usage(format!("--objective {s}: {m}"));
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

    /// Whether the objective has a value per trial (`itc-STAT` is over all trials).
    pub fn per_trial(&self) -> bool {
        !matches!(self, Objective::Iterations { .. })
    }
}

/// Which arms a statistic is over.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Basis {
    /// Every arm; a diverged arm's metrics and a never-tracked t* are +∞ (columns `M_STAT`).
    All,
    /// The arms that did not diverge; a never-tracked t* is +∞ (columns `finished_M_STAT`).
    Finished,
}

impl Basis {
    /// The summaries of a trial over these arms, one per metric of [`METRIC_NAMES`].
    pub fn of(self, ts: &TrialStats) -> &[Summary] {
        match self {
            Basis::All => &ts.all,
            Basis::Finished => &ts.finished,
        }
    }

    /// The prefix of this basis's columns (`""` or `"finished_"`).
    pub fn prefix(self) -> &'static str {
        match self {
            Basis::All => "",
            Basis::Finished => "finished_",
        }
    }

    /// How many arms a statistic over this basis rests on in trial `ts`.
    pub fn arms(self, ts: &TrialStats) -> usize {
        match self {
            Basis::All => ts.arms,
            Basis::Finished => ts.arms - ts.diverged,
        }
    }
}

/// A statistic of a metric in one trial's stats over `basis` (`tail` etc.: the larger joint's).
pub fn metric_stat(ts: &TrialStats, basis: Basis, stat: &str, metric: &str) -> Option<f64> {
    let col = |name: &str| {
        METRIC_NAMES
            .iter()
            .position(|m| *m == name)
            .and_then(|i| stat_of(&basis.of(ts)[i], stat))
    };
    if METRIC_NAMES.contains(&metric) {
        return col(metric);
    }
    match (col(&format!("{metric}1")), col(&format!("{metric}2"))) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    }
}

/// How an objective combines trials (`--objective-over`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Over {
    /// The value at one trial.
    Single,
    /// The largest value over the trials from J on.
    Worst,
    /// The mean value over the trials from J on.
    Mean,
}

impl Over {
    /// `single`, `worst` or `mean`.
    pub fn parse(s: &str) -> Option<Over> {
        match s {
            "single" => Some(Over::Single),
            "worst" => Some(Over::Worst),
            "mean" => Some(Over::Mean),
            _ => None,
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Over::Single => "single",
            Over::Worst => "worst",
            Over::Mean => "mean",
        }
    }
}

/// What a sweep ranks its points by: the objective, the trials it reads and how it combines
/// them, and the optional divergence constraint (`docs/sweep.md`).
#[derive(Clone, Debug, PartialEq)]
pub struct Criterion {
    pub objective: Objective,
    /// The first trial read, 0-based (`--objective-trial J` is `J − 1`); `None`: the last trial
    /// with [`Over::Single`], the first with [`Over::Worst`] and [`Over::Mean`].
    pub trial: Option<usize>,
    pub over: Over,
    /// `--max-diverged`: a point with a larger share of arms diverged by the last trial is
    /// infeasible, and the objective is over the arms that did not diverge.
    pub max_diverged: Option<f64>,
}

impl Criterion {
    /// The objective at the last trial over every arm: the default.
    pub fn plain(objective: Objective) -> Criterion {
        Criterion {
            objective,
            trial: None,
            over: Over::Single,
            max_diverged: None,
        }
    }

    /// The same trials and constraint with another objective (the tie-breaks, the heatmap).
    pub fn with(&self, objective: Objective) -> Criterion {
        Criterion {
            objective,
            ..self.clone()
        }
    }

    /// The same objective and constraint at the single trial `j` (0-based).
    pub fn at_trial(&self, j: usize) -> Criterion {
        Criterion {
            trial: Some(j),
            over: Over::Single,
            ..self.clone()
        }
    }

    /// The arms the objective is over.
    pub fn basis(&self) -> Basis {
        if self.max_diverged.is_some() {
            Basis::Finished
        } else {
            Basis::All
        }
    }

    /// The trials (0-based) read at a point with `k` trials.
    pub fn trials(&self, k: usize) -> std::ops::Range<usize> {
        let last = k.saturating_sub(1);
        match self.over {
            Over::Single => {
                let j = self.trial.unwrap_or(last).min(last);
                j..j + 1
            }
            Over::Worst | Over::Mean => self.trial.unwrap_or(0).min(last)..k,
        }
    }

    /// The trial (0-based) whose shares of diverged and never-tracked arms a ranking row shows:
    /// the objective's trial, or the last with `worst` and `mean`.
    pub fn shown_trial(&self, k: usize) -> usize {
        match self.over {
            Over::Single => self.trials(k).start,
            Over::Worst | Over::Mean => k.saturating_sub(1),
        }
    }

    /// The objective's value at trial `j` (0-based) of a point; `None` when undefined (no arm to
    /// take it over).
    pub fn value_at(&self, ps: &PointStats, j: usize) -> Option<f64> {
        let ts = ps.trials.get(j)?;
        match &self.objective {
            Objective::Metric { stat, metric } => metric_stat(ts, self.basis(), stat, metric),
            Objective::Diverged => Some(ts.diverged_fraction()),
            Objective::Iterations { stat } => match self.basis() {
                Basis::All => stat_of(&ps.conv.itc, stat),
                Basis::Finished => stat_of(&ps.conv.itc_finished, stat),
            },
        }
    }

    /// The objective's value at a point (smaller is better; +∞ when a failed arm reaches the
    /// statistic; `None` when undefined at one of the trials read).
    pub fn value(&self, ps: &PointStats) -> Option<f64> {
        if !self.objective.per_trial() {
            return self.value_at(ps, 0);
        }
        let v: Option<Vec<f64>> = self
            .trials(ps.trials.len())
            .map(|j| self.value_at(ps, j))
            .collect();
        let v = v?;
        match self.over {
            Over::Single => v.first().copied(),
            Over::Worst => v.iter().copied().reduce(f64::max),
            Over::Mean => (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
        }
    }

    /// Whether a point meets `--max-diverged` (always, without it).
    pub fn feasible(&self, ps: &PointStats) -> bool {
        match (self.max_diverged, ps.trials.last()) {
            (Some(f), Some(last)) => last.diverged_fraction() <= f,
            _ => true,
        }
    }

    /// How many arms the value rests on at a point: every arm, or those that did not diverge.
    pub fn arms(&self, ps: &PointStats) -> usize {
        let k = ps.trials.len();
        match &self.objective {
            Objective::Iterations { .. } => match self.basis() {
                Basis::All => ps.conv.arms,
                Basis::Finished => ps.conv.arms - ps.conv.diverged,
            },
            _ => ps
                .trials
                .get(self.shown_trial(k))
                .map_or(0, |ts| self.basis().arms(ts)),
        }
    }

    /// The summary column the objective reads (summary.csv; `itc-*`: convergence.csv), e.g.
    /// `t_track_p95`, `finished_t_track_p95`, `max(tail1_p95, tail2_p95)`.
    pub fn column(&self) -> String {
        let p = self.basis().prefix();
        match &self.objective {
            Objective::Metric { stat, metric } if METRIC_NAMES.contains(&metric.as_str()) => {
                format!("{p}{metric}_{stat}")
            }
            Objective::Metric { stat, metric } => {
                format!("max({p}{metric}1_{stat}, {p}{metric}2_{stat})")
            }
            Objective::Diverged => "diverged_fraction".into(),
            Objective::Iterations { stat } => format!("{p}itc_{stat}"),
        }
    }

    /// Where the objective is read, in words: e.g. "at trial 10 (the last)", "worst over trials
    /// 3 to the last".
    pub fn trials_text(&self) -> String {
        if !self.objective.per_trial() {
            return "over all trials".into();
        }
        match (self.over, self.trial) {
            (Over::Single, None) => "at the last trial".into(),
            (Over::Single, Some(j)) => format!("at trial {}", j + 1),
            (o, j) => format!(
                "{} over trials {} to the last",
                o.name(),
                j.unwrap_or(0) + 1
            ),
        }
    }

    /// Which arms the value is over, in words.
    pub fn basis_text(&self) -> String {
        match self.max_diverged {
            None => "over every arm: a diverged arm counts as +∞ (every metric), an arm that never \
                     tracked as t* = +∞"
                .into(),
            Some(f) => format!(
                "over the arms that did not diverge (an arm that never tracked counts as t* = +∞); \
                 a point with a share above {} of its arms diverged by the last trial is infeasible \
                 and ranks after every feasible point",
                f
            ),
        }
    }
}

/// The diverged fraction and its Wilson 95% interval of one trial.
pub fn diverged_fraction(ts: &TrialStats) -> (f64, f64, f64) {
    let (lo, hi) = wilson95(ts.diverged, ts.arms);
    (ts.diverged_fraction(), lo, hi)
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
