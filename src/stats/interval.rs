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
//!
//! Which points are indistinguishable from the best: [`crate::stats::verdict`].
//!
//! Everything here is computed from [`ArmRow`]s sorted by arm, with seeds fixed, so the results
//! are the same however the arms were split into chunks, resumes and shards.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::physics::metric::{METRIC_NAMES, T_TRACK};
use crate::stats::objective::{stat_of, Basis, Criterion, Objective, Over};
use crate::stats::paired::ArmRow;
use crate::stats::sketch::Dist;
use crate::stats::state::{PointState, TrialState};
use crate::stats::summary::{wilson95, Summary};

/// Bootstrap resamples for `n` arms: 1,000, or 250 beyond 2,000 arms (the cost is B × n log n).
pub fn resamples_for(n: usize) -> usize {
    if n <= 2000 {
        1000
    } else {
        250
    }
}

/// The seed of the resamples (any fixed number: results must not depend on the run).
pub(crate) const BOOT_SEED: u64 = 0x0001_c5ee_b007;

/// A 95% interval of an objective and how it was made.
#[derive(Clone, Debug, PartialEq)]
pub struct Interval {
    pub lo: f64,
    pub hi: f64,
    /// `order-statistic`, `bootstrap` or `wilson`.
    pub method: &'static str,
}

/// The percentile a quantile statistic stands for (0..=100), `None` for mean and std.
pub(crate) fn quantile_of(stat: &str) -> Option<f64> {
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
pub(crate) fn metric_cols(metric: &str) -> Vec<usize> {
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

/// Combines per-trial values as the criterion does (`single`, `worst`, `mean`), and the members
/// of a robust point as `--objective-over worst:AXIS` or `mean:AXIS` does.
pub(crate) fn combine(over: Over, v: &[f64]) -> Option<f64> {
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

/// The fewest values whose `q`-th percentile has a finite 95% interval: the smallest `n` with an
/// upper order statistic ([`order_ranks`]); `None` for the maximum (never) and `q ≤ 0`.
/// For p95: 72 (1 − 0.95^n ≥ 97.5%), p99: 368, p50: 6.
pub fn arms_for_finite_upper(q: f64) -> Option<usize> {
    if !(q > 0.0 && q < 100.0) {
        return None;
    }
    (1..).find(|&n| order_ranks(n, q).1 <= n)
}

/// The smallest number of arms over which `objective`'s 95% interval can have a finite upper
/// end, with the percentile it stands for (`None`: not a quantile, or the maximum).
pub fn arms_needed(objective: &Objective) -> Option<(f64, usize)> {
    let stat = match objective {
        Objective::Metric { stat, .. } | Objective::Iterations { stat } => stat,
        Objective::Diverged => return None,
    };
    let q = quantile_of(stat)?;
    arms_for_finite_upper(q).map(|n| (q, n))
}

/// The warning before work when `arms` arms per point are too few for the objective's
/// quantile to have a finite 95% interval (`None`: enough, or not a quantile).
pub fn sample_size_warning(objective: &Objective, arms: u64) -> Option<String> {
    let (q, n) = arms_needed(objective)?;
    (arms < n as u64).then(|| {
        format!(
            "objective {}: {arms} arms per point are too few for a finite 95% interval of a {q}th percentile (its upper end is +inf at every point, so only the paired test can tell points apart); it needs at least {n} arms (with --max-diverged, {n} that do not diverge): use --arms-per-point {n} or more",
            objective.name()
        )
    })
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
pub(crate) fn key(x: Option<f64>) -> f64 {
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ArmRecord;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use crate::stats::state::{PointState, StatsMode};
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
        // 0.95^71 = 2.62% > 2.5% ≥ 0.95^72 = 2.49%: 72 arms are the fewest with an upper end.
        assert_eq!(arms_for_finite_upper(95.0), Some(72));
        assert_eq!(order_ranks(72, 95.0).1, 72);
        assert_eq!(order_ranks(71, 95.0).1, 72);
        assert_eq!(arms_for_finite_upper(99.0), Some(368));
        assert_eq!(arms_for_finite_upper(100.0), None);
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
