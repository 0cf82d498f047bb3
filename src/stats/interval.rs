//! Uncertainty on a ranking: each point's objective with a 95% interval, and a paired test of
//! each point against the best on the same arms (docs/sweep.md, "Intervals").
//!
//! - A **quantile** objective (`p5`, `p50`, `p95`, `p99`, `max`, and `itc-p…`): the
//!   distribution-free order-statistic interval `[x_(l), x_(u)]` with binomial ranks (coverage
//!   ≥ 95% for any continuous distribution). When no order statistic is low enough, the lower
//!   end is 0 (every metric is ≥ 0); when none is high enough (a p95 over 64 arms, `max`), the
//!   upper end is +∞. An arm that failed counts as +∞ here as in the summaries, so an interval
//!   reaches +∞ when its rank reaches a failed arm.
//! - A **mean** or **std**: a percentile bootstrap of the objective over arms (fixed seeds).
//! - A **share** (`diverged`): Wilson's score interval.
//! - An objective over several components (the worse joint of `tail`, `--objective-over worst`
//!   or `mean`) combines the components' intervals the same way as their values (max or mean of
//!   the ends): each end bounds the combined value when every component's interval holds.
//! - **Indistinguishable from the best**: a paired permutation test on the same arms (common
//!   random numbers; [`Paired`]): a point is distinguishably worse when the one-sided p-value of
//!   its objective's excess over the best's is at most 2.5%/(points − 1) (Bonferroni: the best
//!   is chosen after the fact), else indistinguishable.
//!
//! Everything here is computed from [`ArmRow`]s sorted by arm, with seeds fixed, so the results
//! are the same however the arms were split into chunks, resumes and shards.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::physics::rollout::METRIC_NAMES;
use crate::stats::objective::{stat_of, Basis, Criterion, Objective, Over};
use crate::stats::paired::ArmRow;
use crate::stats::sketch::Dist;
use crate::stats::state::{PointState, TrialState};
use crate::stats::summary::{wilson95, Summary};
use crate::stats::trial::T_TRACK;

/// Bootstrap resamples for `n` arms: 1,000, or 250 beyond 2,000 arms (the cost is B × n log n).
pub fn resamples_for(n: usize) -> usize {
    if n <= 2000 {
        1000
    } else {
        250
    }
}

/// The seed of the resamples (any fixed number: results must not depend on the run).
const BOOT_SEED: u64 = 0x0001_c5ee_b007;

/// A 95% interval of an objective and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
    /// `order-statistic`, `bootstrap` or `wilson`.
    pub method: &'static str,
}

/// The percentile a quantile statistic stands for (0..=100), `None` for mean and std.
fn quantile_of(stat: &str) -> Option<f64> {
    match stat {
        "min" => Some(0.0),
        "p5" => Some(5.0),
        "p50" | "median" => Some(50.0),
        "p95" => Some(95.0),
        "p99" => Some(99.0),
        "max" => Some(100.0),
        _ => None,
    }
}

/// The metric columns ([`METRIC_NAMES`]) a metric name reads: itself, or both joints'.
fn metric_cols(metric: &str) -> Vec<usize> {
    match METRIC_NAMES.iter().position(|m| *m == metric) {
        Some(i) => vec![i],
        None => [1, 2]
            .iter()
            .filter_map(|j| {
                METRIC_NAMES
                    .iter()
                    .position(|m| *m == format!("{metric}{j}"))
            })
            .collect(),
    }
}

/// The values of metric column `m` at trial `j` over the criterion's arms.
fn column(c: &Criterion, rows: &[&ArmRow], j: usize, m: usize) -> Vec<f64> {
    rows.iter()
        .filter(|r| c.basis() == Basis::All || !r.diverged(j))
        .map(|r| r.metric(j, m))
        .collect()
}

/// Iterations to converge over the criterion's arms (the finished: not diverged at the last).
fn itc_column(c: &Criterion, rows: &[&ArmRow], k: usize) -> Vec<f64> {
    rows.iter()
        .filter(|r| c.basis() == Basis::All || !r.diverged(k - 1))
        .map(|r| r.itc())
        .collect()
}

/// The objective at trial `j` from rows: what [`Criterion::value_at`] gives from summaries.
fn value_at(c: &Criterion, rows: &[&ArmRow], j: usize, k: usize) -> Option<f64> {
    match &c.objective {
        Objective::Metric { stat, metric } => metric_cols(metric)
            .into_iter()
            .map(|m| stat_of(&Summary::of(&column(c, rows, j, m)), stat))
            .collect::<Option<Vec<f64>>>()
            .and_then(|v| v.into_iter().reduce(f64::max)),
        Objective::Diverged => {
            let d = rows.iter().filter(|r| r.diverged(j)).count();
            Some(d as f64 / rows.len().max(1) as f64)
        }
        Objective::Iterations { stat } => stat_of(&Summary::of(&itc_column(c, rows, k)), stat),
    }
}

/// Combines per-trial values as the criterion does (`single`, `worst`, `mean`).
fn combine(over: Over, v: &[f64]) -> Option<f64> {
    match over {
        Over::Single => v.first().copied(),
        Over::Worst => v.iter().copied().reduce(f64::max),
        Over::Mean => (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64),
    }
}

/// The objective of a point from its arms' rows (`k` trials): the same value as
/// [`Criterion::value`] gives from the point's summaries in the exact mode.
pub fn objective_of(c: &Criterion, rows: &[&ArmRow], k: usize) -> Option<f64> {
    if !c.objective.per_trial() {
        return value_at(c, rows, 0, k);
    }
    let v: Option<Vec<f64>> = c.trials(k).map(|j| value_at(c, rows, j, k)).collect();
    combine(c.over, &v?)
}

/// The ends of an interval over the trials the criterion reads at a point of `k` trials (one,
/// 0, for an objective over every trial): each trial's ends from `f`, combined as the criterion
/// combines its values (the ends bound the combined value when every trial's interval holds).
fn combined_ends(
    c: &Criterion,
    k: usize,
    f: &dyn Fn(usize) -> Option<(f64, f64)>,
) -> Option<(f64, f64)> {
    let trials: Vec<usize> = if c.objective.per_trial() {
        c.trials(k).collect()
    } else {
        vec![0]
    };
    let v: Vec<(f64, f64)> = trials.iter().map(|&j| f(j)).collect::<Option<_>>()?;
    let lo: Vec<f64> = v.iter().map(|e| e.0).collect();
    let hi: Vec<f64> = v.iter().map(|e| e.1).collect();
    Some((combine(c.over, &lo)?, combine(c.over, &hi)?))
}

/// P(B ≤ i) for B ~ Binomial(n, p), i = 0..=n (terms in logs: no underflow of the sum).
fn binomial_cdf(n: usize, p: f64) -> Vec<f64> {
    let (lp, lq) = (p.ln(), (1.0 - p).ln());
    let mut ln_c = 0.0f64;
    let mut cdf = Vec::with_capacity(n + 1);
    let mut acc = 0.0;
    for i in 0..=n {
        if i > 0 {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        acc += (ln_c + i as f64 * lp + (n - i) as f64 * lq).exp();
        cdf.push(acc.min(1.0));
    }
    cdf
}

/// The order-statistic ranks (1-based) of a 95% interval for the `q`-th percentile of `n`
/// values: `(l, u)` with P(l ≤ B ≤ u − 1) ≥ 95%; `l = 0`: no lower order statistic, `u = n + 1`:
/// no upper one.
pub fn order_ranks(n: usize, q: f64) -> (usize, usize) {
    let p = q / 100.0;
    if n == 0 {
        return (0, 1);
    }
    if p <= 0.0 {
        return (0, 1);
    }
    if p >= 1.0 {
        return (n, n + 1);
    }
    let cdf = binomial_cdf(n, p);
    // P(B ≤ l − 1) ≤ 2.5%: the largest such l.
    let l = (1..=n).rev().find(|&l| cdf[l - 1] <= 0.025).unwrap_or(0);
    // P(B ≤ u − 1) ≥ 97.5%: the smallest such u.
    let u = (1..=n).find(|&u| cdf[u - 1] >= 0.975).unwrap_or(n + 1);
    (l, u)
}

/// The order-statistic interval of the `q`-th percentile of `values` (any order; +∞ allowed).
pub fn quantile_interval(values: &[f64], q: f64) -> (f64, f64) {
    let mut v = values.to_vec();
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let (l, u) = order_ranks(n, q);
    let lo = if l == 0 { 0.0 } else { v[l - 1] };
    let hi = if u > n { f64::INFINITY } else { v[u - 1] };
    (lo, hi)
}

/// One resample of `n` arm positions (with replacement), the `b`-th of the fixed sequence.
fn resample(n: usize, b: usize) -> Vec<usize> {
    let mut r = ChaCha8Rng::seed_from_u64(BOOT_SEED ^ ((b as u64) << 20) ^ n as u64);
    (0..n)
        .map(|_| r.random_range(0..n as u64) as usize)
        .collect()
}

/// A value as compared: undefined ranks with +∞.
fn key(x: Option<f64>) -> f64 {
    x.filter(|v| !v.is_nan()).unwrap_or(f64::INFINITY)
}

/// The objective of every resample of `rows`.
fn boot_values(c: &Criterion, rows: &[ArmRow], k: usize) -> Vec<f64> {
    let n = rows.len();
    (0..resamples_for(n))
        .map(|b| {
            let pick: Vec<&ArmRow> = resample(n, b).into_iter().map(|i| &rows[i]).collect();
            key(objective_of(c, &pick, k))
        })
        .collect()
}

/// The 95% interval of a point's objective: from its per-trial counts (Wilson) or from its
/// arms' rows sorted by arm (`None` when they were not kept, or no arm counts).
pub fn interval(
    c: &Criterion,
    counts: &[(usize, usize)],
    rows: Option<&[ArmRow]>,
    k: usize,
) -> Option<Interval> {
    let ends = |f: &dyn Fn(usize) -> Option<(f64, f64)>| combined_ends(c, k, f);
    let (method, (lo, hi)) = match &c.objective {
        Objective::Diverged => (
            "wilson",
            ends(&|j| counts.get(j).map(|&(d, n)| wilson95(d, n)))?,
        ),
        Objective::Metric { stat, metric } => {
            let rows: Vec<&ArmRow> = rows?.iter().collect();
            match quantile_of(stat) {
                Some(q) => (
                    "order-statistic",
                    ends(&|j| {
                        let per: Vec<(f64, f64)> = metric_cols(metric)
                            .into_iter()
                            .map(|m| column(c, &rows, j, m))
                            .filter(|v| !v.is_empty())
                            .map(|v| quantile_interval(&v, q))
                            .collect();
                        let lo = per.iter().map(|e| e.0).reduce(f64::max)?;
                        let hi = per.iter().map(|e| e.1).reduce(f64::max)?;
                        Some((lo, hi))
                    })?,
                ),
                None => return bootstrap(c, rows.into_iter().cloned().collect(), k),
            }
        }
        Objective::Iterations { stat } => {
            let all = rows?;
            let refs: Vec<&ArmRow> = all.iter().collect();
            match quantile_of(stat) {
                Some(q) => {
                    let v = itc_column(c, &refs, k);
                    if v.is_empty() {
                        return None;
                    }
                    ("order-statistic", quantile_interval(&v, q))
                }
                None => return bootstrap(c, all.to_vec(), k),
            }
        }
    };
    Some(Interval { lo, hi, method })
}

/// The percentile bootstrap interval (2.5%, 97.5%) of the objective over arms.
fn bootstrap(c: &Criterion, rows: Vec<ArmRow>, k: usize) -> Option<Interval> {
    if rows.is_empty() {
        return None;
    }
    let mut v = boot_values(c, &rows, k);
    v.sort_by(f64::total_cmp);
    let at = |q: f64| crate::stats::summary::percentile_sorted(&v, q).unwrap_or(f64::INFINITY);
    Some(Interval {
        lo: at(2.5),
        hi: at(97.5),
        method: "bootstrap",
    })
}

/// The paired comparison of points against the best on the same arms: a permutation test.
///
/// Under the null hypothesis the two points' values on each arm are exchangeable (the same
/// point twice), so swapping them on any set of arms leaves the distribution unchanged. The
/// statistic is the objective's difference (point − best; +∞ when only the point's is +∞, 0 when
/// both are); its p-value is the share of swaps (all 2^n for n ≤ 10 arms, else 1,000 random ones
/// and the identity, fixed seeds) whose statistic is at least the observed one. Exact for any
/// objective, +∞ included; with n arms the smallest p-value is 2^−n, so at most 5 arms never
/// tell points apart.
///
/// The best is chosen after the fact from `m` points, so each comparison is made at the
/// Bonferroni level [`ALPHA`]`/(m − 1)`, with enough random swaps to reach it (at most 20,000).
pub struct Paired {
    best: Vec<ArmRow>,
    k: usize,
    /// The level of each comparison.
    pub level: f64,
    swaps: usize,
}

/// The one-sided level of the paired test: worse when p ≤ 2.5%.
pub const ALPHA: f64 = 0.025;

/// Arms up to which the permutation test enumerates every swap.
const EXACT_SWAPS: usize = 10;

/// The objective difference `a − b` on the extended reals (undefined counts as +∞).
fn difference(a: Option<f64>, b: Option<f64>) -> f64 {
    let (a, b) = (key(a), key(b));
    if a == b {
        0.0
    } else {
        a - b
    }
}

impl Paired {
    /// Prepares the comparison with the best point's rows (sorted by arm), its trials and the
    /// number of points the best was chosen from.
    pub fn new(_c: &Criterion, best: Vec<ArmRow>, k: usize, points: usize) -> Paired {
        let level = ALPHA / points.saturating_sub(1).max(1) as f64;
        let swaps = ((20.0 / level).ceil() as usize).clamp(1000, 20_000);
        Paired {
            best,
            k,
            level,
            swaps,
        }
    }

    /// The p-value of "`rows` (sorted by arm) are worse than the best"; `None` when the two points
    /// do not hold the same arms.
    pub fn p_value(&self, c: &Criterion, rows: &[ArmRow]) -> Option<f64> {
        let n = rows.len();
        let same = n == self.best.len() && rows.iter().zip(&self.best).all(|(a, b)| a.arm == b.arm);
        if !same || n == 0 {
            return None;
        }
        let stat = |swap: &dyn Fn(usize) -> bool| {
            let (mut x, mut y): (Vec<&ArmRow>, Vec<&ArmRow>) = (Vec::new(), Vec::new());
            for i in 0..n {
                let (p, b) = if swap(i) {
                    (&self.best[i], &rows[i])
                } else {
                    (&rows[i], &self.best[i])
                };
                x.push(p);
                y.push(b);
            }
            difference(objective_of(c, &x, self.k), objective_of(c, &y, self.k))
        };
        let observed = stat(&|_| false);
        let (mut at_least, mut total) = (0usize, 0usize);
        if n <= EXACT_SWAPS {
            for m in 0..(1u32 << n) {
                total += 1;
                if stat(&|i| m >> i & 1 == 1) >= observed {
                    at_least += 1;
                }
            }
        } else {
            at_least += 1;
            total += 1;
            for b in 0..self.swaps {
                let mut r = ChaCha8Rng::seed_from_u64(BOOT_SEED ^ ((b as u64) << 24) ^ n as u64);
                let flips: Vec<bool> = (0..n).map(|_| r.random_bool(0.5)).collect();
                total += 1;
                if stat(&|i| flips[i]) >= observed {
                    at_least += 1;
                }
            }
        }
        Some(at_least as f64 / total as f64)
    }

    /// Whether `rows` are distinguishably worse than the best (p ≤ the level; `None`: not the
    /// same arms).
    pub fn worse(&self, c: &Criterion, rows: &[ArmRow]) -> Option<bool> {
        self.p_value(c, rows).map(|p| p <= self.level)
    }

    /// Whether `rows` are indistinguishable from the best (`None`: not the same arms).
    pub fn indistinguishable(&self, c: &Criterion, rows: &[ArmRow]) -> Option<bool> {
        self.worse(c, rows).map(|w| !w)
    }
}

/// Metric column `m` at trial `j` over the criterion's arms, from a point's state: its
/// distribution and how many more arms count as +∞ there (as the summaries count them).
fn state_column<'t>(c: &Criterion, t: &'t TrialState, m: usize) -> (&'t Dist, u64) {
    let all = c.basis() == Basis::All;
    match m {
        T_TRACK => (&t.tracked, t.never + if all { t.diverged } else { 0 }),
        _ => (&t.raw[m], if all { t.diverged } else { 0 }),
    }
}

/// The order-statistic interval of the `q`-th percentile of `d` and `extra` values of +∞ (for
/// a sketch, widened to its bucket edges).
fn dist_quantile_interval(d: &Dist, extra: u64, q: f64) -> (f64, f64) {
    let n = d.count() + extra;
    let (l, u) = order_ranks(n as usize, q);
    let lo = if l == 0 {
        0.0
    } else {
        d.rank_bounds(l as u64 - 1).0
    };
    let hi = if u as u64 > n {
        f64::INFINITY
    } else {
        d.rank_bounds(u as u64 - 1).1
    };
    (lo, hi)
}

/// The 95% interval of a point's objective from its mergeable state, for a study that did not
/// keep its arms' values (the sketched mode): Wilson for a share; for a quantile, the same
/// order-statistic ranks read off the distributions, exact for t* and iterations to converge
/// (histograms) and widened to the sketch's bucket edges (at most 2⁻⁸ relative) for the other
/// metrics, so the coverage stays ≥ 95%. `None` for a mean or std: their bootstrap needs the
/// arms' values.
pub fn interval_of_state(c: &Criterion, s: &PointState) -> Option<Interval> {
    let k = s.trials.len();
    let counts: Vec<(usize, usize)> = (s.trials.iter())
        .map(|t| (t.diverged as usize, t.arms as usize))
        .collect();
    let ends = |f: &dyn Fn(usize) -> Option<(f64, f64)>| combined_ends(c, k, f);
    let (lo, hi, method) = match &c.objective {
        Objective::Diverged => return interval(c, &counts, None, k),
        Objective::Metric { stat, metric } => {
            let q = quantile_of(stat)?;
            let cols = metric_cols(metric);
            let exact =
                (s.trials.iter()).all(|t| cols.iter().all(|&m| state_column(c, t, m).0.is_exact()));
            let (lo, hi) = ends(&|j| {
                let per: Vec<(f64, f64)> = (cols.iter())
                    .map(|&m| state_column(c, &s.trials[j], m))
                    .filter(|(d, extra)| d.count() + extra > 0)
                    .map(|(d, extra)| dist_quantile_interval(d, extra, q))
                    .collect();
                let lo = per.iter().map(|e| e.0).reduce(f64::max)?;
                let hi = per.iter().map(|e| e.1).reduce(f64::max)?;
                Some((lo, hi))
            })?;
            let m = if exact {
                "order-statistic"
            } else {
                "order-statistic-sketch"
            };
            (lo, hi, m)
        }
        Objective::Iterations { stat } => {
            let q = quantile_of(stat)?;
            let d = match c.basis() {
                Basis::All => &s.itc,
                Basis::Finished => &s.itc_finished,
            };
            if d.count() == 0 {
                return None;
            }
            let (lo, hi) = dist_quantile_interval(d, 0, q);
            (lo, hi, "order-statistic")
        }
    };
    Some(Interval { lo, hi, method })
}

/// What a ranking row says about its uncertainty.
#[derive(Clone, Debug, PartialEq)]
pub struct Inference {
    /// The objective's 95% interval (`None`: unavailable, the arms' values were not kept).
    pub interval: Option<Interval>,
    /// The paired test's p-value of "worse than the best" (`None`: unavailable; the best: 1).
    pub p_value: Option<f64>,
    /// Not distinguishably worse than the best on the same arms (the best itself: true; an
    /// infeasible point: false; `None`: unavailable).
    pub indistinguishable: Option<bool>,
}

/// The inference of the first `top` points of `order` (best first): each point's interval and
/// its paired comparison with the best. `rows[i]` are point `i`'s arms sorted by arm, when kept;
/// else its interval comes from its state (`states[i]`; [`interval_of_state`]) and, with no
/// paired test possible, a point counts as indistinguishable from the best when their
/// intervals overlap (unpaired, so it calls fewer points worse than the paired test would).
pub fn ranking_inference(
    c: &Criterion,
    stats: &[crate::stats::convergence::PointStats],
    rows: &[Option<Vec<ArmRow>>],
    states: &[PointState],
    order: &[usize],
    top: usize,
) -> Vec<Inference> {
    let k = |i: usize| stats[i].trials.len();
    let best = order.first().copied();
    let paired = best.and_then(|b| {
        rows[b]
            .clone()
            .map(|r| Paired::new(c, r, k(b), stats.len()))
    });
    let interval_of = |i: usize| match &rows[i] {
        Some(r) => {
            let counts: Vec<(usize, usize)> = stats[i]
                .trials
                .iter()
                .map(|t| (t.diverged, t.arms))
                .collect();
            interval(c, &counts, Some(r), k(i))
        }
        None => states.get(i).and_then(|s| interval_of_state(c, s)),
    };
    let best_interval = best.and_then(interval_of);
    order
        .iter()
        .take(top)
        .map(|&i| {
            let interval = interval_of(i);
            let p_value = match (&paired, &rows[i]) {
                (Some(p), Some(r)) => p.p_value(c, r),
                _ => None,
            };
            let worse = match (&paired, p_value) {
                (Some(t), Some(p)) => Some(p <= t.level),
                // No paired test: worse only when the intervals do not overlap.
                _ => (interval.as_ref().zip(best_interval.as_ref())).map(|(a, b)| a.lo > b.hi),
            };
            let indistinguishable = if !c.feasible(&stats[i]) {
                Some(false)
            } else if Some(i) == best {
                Some(true)
            } else {
                worse.map(|w| !w)
            };
            Inference {
                interval,
                p_value,
                indistinguishable,
            }
        })
        .collect()
}

/// How the interval and the paired test were made, in words (best.json, report.md).
pub fn method_text(c: &Criterion) -> String {
    let interval = match &c.objective {
        Objective::Diverged => "Wilson score interval of the share".to_string(),
        Objective::Metric { stat, .. } | Objective::Iterations { stat } => match quantile_of(stat)
        {
            Some(_) => "distribution-free order-statistic interval (binomial ranks, equal tails of at most 2.5%; lower end 0 when no order statistic is low enough, upper end +inf when none is high enough; failed arms count as +inf)".to_string(),
            None => "percentile bootstrap over arms (1,000 resamples, 250 beyond 2,000 arms; fixed seeds)".to_string(),
        },
    };
    format!(
        "95% interval: {interval}; over several joints or trials the ends combine as the values do. \
         Indistinguishable from the best: a paired permutation test on the same arms (the two points' values swapped arm by arm: every swap up to 10 arms, else 1,000 random ones; fixed seeds) \
         of the objective's excess over the best's; distinguishably worse when its one-sided p-value is at most {ALPHA}/(points − 1) (Bonferroni: the best is chosen from all points; up to 20,000 random swaps to reach that level; at most 5 arms never tell points apart)"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use crate::stats::state::{PointState, StatsMode};
    use crate::study::runner::ArmRecord;
    use nalgebra::Vector4;

    /// Random arms: 3 trials, some diverged from trial 2 on, some never tracked.
    fn records(n: u64, seed: u64, shift: f64) -> Vec<ArmRecord> {
        let mut r = ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|arm| {
                let diverge_at = if r.random_range(0.0..1.0) < 0.1 { 1 } else { 9 };
                let outcomes = (0..3)
                    .map(|j| {
                        if j >= diverge_at {
                            return TrialOutcome::Diverged;
                        }
                        let e = r.random_range(0.0..1.0f64) + shift;
                        TrialOutcome::Done(TrialMetrics {
                            sup: [e, 2.0 * e],
                            rms: [e / 2.0, e / 3.0],
                            tail: [e / 10.0, r.random_range(0.0..0.2)],
                            end: [if e > 0.95 { 1.0 } else { 0.0 }, 0.0],
                            t_track: 1.0 + e,
                        })
                    })
                    .collect();
                ArmRecord {
                    arm,
                    x0: vec![Vector4::zeros(); 3],
                    outcomes,
                }
            })
            .collect()
    }

    fn state(recs: &[ArmRecord]) -> PointState {
        let mut s = PointState::new(3, StatsMode::Exact);
        for r in recs {
            s.add(r, 0.5, 0.05);
        }
        s
    }

    fn crit(obj: &str, over: Over, trial: Option<usize>, max_div: Option<f64>) -> Criterion {
        Criterion {
            objective: Objective::parse(obj).unwrap(),
            trial,
            over,
            max_diverged: max_div,
        }
    }

    #[test]
    fn objective_from_rows_is_the_summaries_objective() {
        let recs = records(97, 3, 0.0);
        let s = state(&recs);
        let ps = s.finish((0.0, 0.0));
        let rows = s.arm_rows().unwrap();
        let refs: Vec<&ArmRow> = rows.iter().collect();
        for obj in [
            "p95-t-track",
            "p50-tail",
            "mean-sup1",
            "std-rms",
            "diverged",
            "itc-p50",
        ] {
            for over in [Over::Single, Over::Worst, Over::Mean] {
                for md in [None, Some(0.5)] {
                    let c = crit(obj, over, None, md);
                    if !c.objective.per_trial() && over != Over::Single {
                        continue;
                    }
                    let (a, b) = (objective_of(&c, &refs, 3), c.value(&ps));
                    assert_eq!(
                        a.map(f64::to_bits),
                        b.map(f64::to_bits),
                        "{obj} {over:?} {md:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn a_sketched_state_gives_the_exact_interval_where_values_are_on_a_grid_and_a_wider_one_elsewhere(
    ) {
        let recs = records(500, 9, 0.001);
        let ex = state(&recs);
        let mut sk = PointState::new(3, StatsMode::Sketched);
        for r in &recs {
            sk.add(r, 0.5, 0.05);
        }
        let ps = ex.finish((0.0, 0.0));
        let rows = ex.arm_rows().unwrap();
        let counts: Vec<(usize, usize)> = ps.trials.iter().map(|t| (t.diverged, t.arms)).collect();
        for (obj, on_grid) in [
            ("p50-t-track", true),
            ("p95-t-track", true),
            ("diverged", true),
            ("p50-tail", false),
            ("p5-rms", false),
            ("max-sup1", false),
        ] {
            for over in [Over::Single, Over::Worst] {
                for md in [None, Some(0.5)] {
                    let c = crit(obj, over, None, md);
                    let e = interval(&c, &counts, Some(&rows), 3).unwrap();
                    let s = interval_of_state(&c, &sk).unwrap();
                    let at = format!("{obj} {over:?} {md:?}: exact {e:?}, sketched {s:?}");
                    if on_grid {
                        assert_eq!((e.lo, e.hi, e.method), (s.lo, s.hi, s.method), "{at}");
                        continue;
                    }
                    assert_eq!(s.method, "order-statistic-sketch", "{at}");
                    // Wider (the coverage holds), by at most a bucket: 2^-7 relative.
                    assert!(s.lo <= e.lo && s.hi >= e.hi, "{at}");
                    assert!(s.lo >= e.lo * (1.0 - 1.0 / 128.0), "{at}");
                    assert!(s.hi <= e.hi * (1.0 + 1.0 / 128.0), "{at}");
                }
            }
        }
        // A mean's bootstrap needs the arms' values.
        assert!(interval_of_state(&crit("mean-tail", Over::Single, None, None), &sk).is_none());
    }

    #[test]
    fn rows_merge_in_any_order() {
        let recs = records(40, 5, 0.0);
        let whole = state(&recs);
        let mut a = state(&recs[25..]);
        a.merge(&state(&recs[..25]));
        assert_eq!(a.arm_rows(), whole.arm_rows());
        assert!(PointState::new(3, StatsMode::Sketched).arm_rows().is_none());
    }

    #[test]
    fn order_statistic_ranks() {
        // The median of 64 values, equal tails of at most 2.5% each: P(B ≤ 23) = 1.64%,
        // P(B ≤ 24) = 3.00%, P(B ≤ 40) = 98.4%, P(B ≤ 39) = 97.0% (exact binomial sums):
        // ranks 24 and 41, coverage 96.7%.
        assert_eq!(order_ranks(64, 50.0), (24, 41));
        // A p95 over 64 arms has no upper order statistic: the interval reaches +∞.
        assert_eq!(order_ranks(64, 95.0).1, 65);
        // Five values: P(B ≤ 0) = 1/32 > 2.5%, no lower order statistic (the end is 0).
        assert_eq!(order_ranks(5, 50.0).0, 0);
        assert_eq!(quantile_interval(&[2.0, 1.0, 3.0, 5.0, 4.0], 50.0).0, 0.0);
        // Six: P(B ≤ 0) = 1/64, P(B ≤ 5) = 63/64: ranks 1 and 6, the largest a failed arm.
        let (lo, hi) = quantile_interval(&[3.0, 1.0, f64::INFINITY, 2.0, 5.0, 4.0], 50.0);
        assert_eq!((lo, hi), (1.0, f64::INFINITY));
    }

    #[test]
    fn order_statistic_interval_covers() {
        // Over 2,000 samples of 50 exponentials, the p95 interval covers the true quantile in at
        // least 95% of them (it is conservative: a little more).
        let truth = -(0.05f64).ln();
        let mut r = ChaCha8Rng::seed_from_u64(11);
        let mut hit = 0;
        for _ in 0..2000 {
            let v: Vec<f64> = (0..200)
                .map(|_| -(1.0 - r.random_range(0.0..1.0f64)).ln())
                .collect();
            let (lo, hi) = quantile_interval(&v, 95.0);
            if lo <= truth && truth <= hi {
                hit += 1;
            }
        }
        assert!((1900..2000).contains(&hit), "{hit}");
    }

    #[test]
    fn paired_test_tells_worse_from_same() {
        let c = crit("p50-t-track", Over::Single, None, None);
        let best = state(&records(64, 1, 0.0)).arm_rows().unwrap();
        let p = Paired::new(&c, best.clone(), 3, 2);
        assert_eq!(p.indistinguishable(&c, &best), Some(true));
        let worse = state(&records(64, 1, 0.3)).arm_rows().unwrap();
        assert_eq!(p.indistinguishable(&c, &worse), Some(false));
        assert!(p.p_value(&c, &worse).unwrap() <= 0.001);
        // Five arms never tell points apart: 2 of the 32 swaps give the observed difference or
        // more (itself and one that swaps no arm that matters), p ≥ 1/32 > 2.5%.
        let five = state(&records(5, 1, 0.0)).arm_rows().unwrap();
        let p5 = Paired::new(&c, five, 3, 2);
        let far = state(&records(5, 1, 5.0)).arm_rows().unwrap();
        assert_eq!(p5.worse(&c, &far), Some(false));
        assert!(p5.p_value(&c, &far).unwrap() >= 1.0 / 32.0);
        // Other draws of the same distribution are not told apart.
        let again = state(&records(64, 7, 0.0)).arm_rows().unwrap();
        assert_eq!(p.indistinguishable(&c, &again), Some(true));
        let other_arms = state(&records(63, 1, 0.0)).arm_rows().unwrap();
        assert_eq!(p.indistinguishable(&c, &other_arms), None);
    }

    #[test]
    fn intervals_by_kind() {
        let s = state(&records(200, 2, 0.0));
        let ps = s.finish((0.0, 0.0));
        let rows = s.arm_rows().unwrap();
        let counts: Vec<(usize, usize)> = ps.trials.iter().map(|t| (t.diverged, t.arms)).collect();
        for (obj, method) in [
            ("p50-t-track", "order-statistic"),
            ("mean-sup", "bootstrap"),
            ("diverged", "wilson"),
            ("itc-p50", "order-statistic"),
        ] {
            let c = crit(obj, Over::Single, Some(0), None);
            let i = interval(&c, &counts, Some(&rows), 3).unwrap();
            let v = c.value(&ps).unwrap();
            assert_eq!(i.method, method);
            assert!(
                i.lo <= v && v <= i.hi,
                "{obj}: {v} not in [{}, {}]",
                i.lo,
                i.hi
            );
            assert!(i.lo < i.hi || v.is_infinite(), "{obj}");
        }
        // A mean over arms of which one diverged is +∞, and so is its interval.
        let c = crit("mean-sup", Over::Single, None, None);
        let i = interval(&c, &counts, Some(&rows), 3).unwrap();
        assert!(i.hi.is_infinite());
        assert!(interval(
            &crit("p50-tail", Over::Single, None, None),
            &counts,
            None,
            3
        )
        .is_none());
    }
}
