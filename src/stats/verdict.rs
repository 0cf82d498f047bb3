//! Which points a ranking can tell from its best (docs/sweep.md, "Intervals"; docs/tune.md).
//!
//! A point is compared with the best on the same arms (common random numbers) and called
//! **distinguishably worse** ([`WorseBy`]), in this order, when
//! 1. it is infeasible (`--max-diverged`) while the best is feasible;
//! 2. its objective is +∞ (failed arms reach the statistic) while the best's is finite;
//! 3. its 95% interval lies wholly above the best's (its lower end above the best's upper end);
//! 4. the paired test below gives a one-sided p-value at most [`ALPHA`]`/(points − 1)`
//!    (Bonferroni: the best is chosen after the fact).
//!
//! Else it is **indistinguishable** from the best (≈). Rules 1–3 are what the ranking means (a
//! finite objective is better than +∞), not tests; rule 4 is a test of the null hypothesis that
//! the two points' values are exchangeable arm by arm (the same point twice), at that level.
//!
//! **The paired test** ([`Paired`]) combines two exact tests, each conditional on the arms:
//! - a permutation test of the objective's excess over the best's (the two points' values
//!   swapped arm by arm; +∞ − +∞ counts as 0), which has power where the values are finite;
//! - an exact McNemar test on the failure indicators: an arm *fails* at a point when its value
//!   counts as +∞ in the objective at a trial read (diverged, or never tracked for t*; over the
//!   finished arms with `--max-diverged`). With `b` arms that fail at the point only and `c` at
//!   the best only, p = P(Bin(b + c, ½) ≥ b). It has power where the points fail on different
//!   arms, where the permutation test has none (+∞ against +∞ in most swaps).
//!
//! The combined p-value is `min(1, 2 min(p_perm, p_fail))` (Bonferroni over the two), except when
//! no McNemar p-value can reach half the level (`½^(b+c) > level/2`, e.g. no arm fails at one
//! point only): then it is `p_perm` alone, at the full level. `b + c` is the same under every swap,
//! so choosing by it keeps the level exactly. For the `diverged` objective read at one trial
//! (or `worst`, the same share), McNemar alone is the exact paired test of the objective.
//!
//! The same rules rank **robust points** (`--objective-over worst:AXIS`, [`crate::stats::robust`]):
//! an item compared is then several points (its members, one per value of the axis), combined as
//! their objectives are ([`Paired::of_members`]), and a point is the item of one member.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::stats::convergence::PointStats;
use crate::stats::interval::{
    self, combine, interval_of_state, key, metric_cols, objective_of, quantile_of, Interval,
    BOOT_SEED,
};
use crate::stats::objective::{Basis, Criterion, Objective, Over};
use crate::stats::paired::ArmRow;
use crate::stats::state::PointState;

/// The one-sided level of the paired test: worse when p ≤ 2.5% (before Bonferroni).
pub const ALPHA: f64 = 0.025;

/// Arms up to which the permutation test enumerates every swap.
const EXACT_SWAPS: usize = 10;

/// Why a point is distinguishably worse than the best (the module's rules, in order).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorseBy {
    Infeasible,
    Infinite,
    Interval,
    Paired,
}

impl WorseBy {
    /// The name in best.json, report.md and tune's files.
    pub fn name(self) -> &'static str {
        match self {
            WorseBy::Infeasible => "infeasible",
            WorseBy::Infinite => "objective-infinite",
            WorseBy::Interval => "interval-above-best",
            WorseBy::Paired => "paired-test",
        }
    }
}

/// The objective difference `a − b` on the extended reals (undefined counts as +∞).
fn difference(a: Option<f64>, b: Option<f64>) -> f64 {
    let (a, b) = (key(a), key(b));
    if a == b {
        0.0
    } else {
        a - b
    }
}

/// Whether arm row `r` counts as +∞ in the objective at a trial the criterion reads (`k`
/// trials): the failure indicator of the McNemar test.
pub fn failed(c: &Criterion, r: &ArmRow, k: usize) -> bool {
    let counted = |j: usize| c.basis() == Basis::All || !r.diverged(j);
    match &c.objective {
        Objective::Diverged => c.trials(k).any(|j| r.diverged(j)),
        Objective::Iterations { .. } => counted(k - 1) && r.itc() == f64::INFINITY,
        Objective::Metric { metric, .. } => {
            let cols = metric_cols(metric);
            c.trials(k)
                .any(|j| counted(j) && cols.iter().any(|&m| r.metric(j, m) == f64::INFINITY))
        }
    }
}

/// P(X ≥ b) for X ~ Binomial(n, ½) (terms in logs: exact to rounding for any n).
pub fn binomial_half_upper(n: usize, b: usize) -> f64 {
    if b == 0 {
        return 1.0;
    }
    let ln_half_n = n as f64 * 0.5f64.ln();
    // ln C(n, i) from i = b upwards.
    let mut ln_c: f64 = (1..=b)
        .map(|i| ((n - i + 1) as f64).ln() - (i as f64).ln())
        .sum();
    let mut p = 0.0;
    for i in b..=n {
        if i > b {
            ln_c += ((n - i + 1) as f64).ln() - (i as f64).ln();
        }
        p += (ln_c + ln_half_n).exp();
    }
    p.min(1.0)
}

/// The paired comparison of points against the best on the same arms (the module's test).
///
/// An item compared has one or more **members** (a point: one; a robust point: one per value of
/// its axis, in the axis's order), each its arms' rows sorted by arm; the item's objective is its
/// members' objectives combined by `over` (`Single`: the one member's). Member `m` of an item is
/// paired with member `m` of the best, each arm swapped at every member at once, and an arm
/// *fails* at an item when it fails at one of its members.
pub struct Paired {
    /// The best's members: the rows and the trials of each.
    best: Vec<(Vec<ArmRow>, usize)>,
    /// How the members' objectives combine.
    over: Over,
    /// The level of each comparison: [`ALPHA`]`/(points − 1)`.
    pub level: f64,
    swaps: usize,
}

impl Paired {
    /// Prepares the comparison with the best point's rows (sorted by arm), its trials and the
    /// number of points the best was chosen from.
    pub fn new(best: Vec<ArmRow>, k: usize, points: usize) -> Paired {
        Paired::of_members(vec![(best, k)], Over::Single, points)
    }

    /// Prepares the comparison with a best of several members (each its rows sorted by arm and
    /// its trials) whose objectives combine by `over`, chosen from `points` items.
    pub fn of_members(best: Vec<(Vec<ArmRow>, usize)>, over: Over, points: usize) -> Paired {
        let level = ALPHA / points.saturating_sub(1).max(1) as f64;
        let swaps = ((20.0 / level).ceil() as usize).clamp(1000, 20_000);
        Paired {
            best,
            over,
            level,
            swaps,
        }
    }

    /// Whether the members `rows` hold the same arms as the best's.
    fn same_arms(&self, rows: &[&[ArmRow]]) -> bool {
        let same = |r: &[ArmRow], b: &[ArmRow]| {
            let n = r.len();
            n > 0 && n == b.len() && r.iter().zip(b).all(|(a, b)| a.arm == b.arm)
        };
        rows.len() == self.best.len() && rows.iter().zip(&self.best).all(|(r, b)| same(r, &b.0))
    }

    /// The exact McNemar p-value of "`rows` fail on more arms than the best" and the number of
    /// discordant arms (`b + c`).
    pub fn failure_p_value(&self, c: &Criterion, rows: &[ArmRow]) -> (f64, usize) {
        self.failure_p_value_of(c, &[rows])
    }

    /// [`failure_p_value`](Self::failure_p_value) of an item's members (an arm fails at the
    /// item when it fails at one of them).
    pub fn failure_p_value_of(&self, c: &Criterion, rows: &[&[ArmRow]]) -> (f64, usize) {
        let (mut b, mut cc) = (0, 0);
        let lens = rows.iter().map(|r| r.len());
        let n = (lens.chain(self.best.iter().map(|m| m.0.len()))).min();
        for i in 0..n.unwrap_or(0) {
            let here = (rows.iter().zip(&self.best)).any(|(r, m)| failed(c, &r[i], m.1));
            let there = self.best.iter().any(|m| failed(c, &m.0[i], m.1));
            match (here, there) {
                (true, false) => b += 1,
                (false, true) => cc += 1,
                _ => {}
            }
        }
        (binomial_half_upper(b + cc, b), b + cc)
    }

    /// The permutation test's p-value of the objective's excess over the best's.
    pub fn permutation_p_value(&self, c: &Criterion, rows: &[ArmRow]) -> f64 {
        self.permutation_p_value_of(c, &[rows])
    }

    /// [`permutation_p_value`](Self::permutation_p_value) of an item's members (each arm
    /// swapped at every member at once).
    pub fn permutation_p_value_of(&self, c: &Criterion, rows: &[&[ArmRow]]) -> f64 {
        let n = rows[0].len();
        let stat = |swap: &dyn Fn(usize) -> bool| {
            let (mut x, mut y) = (Vec::new(), Vec::new());
            for (r, (best, k)) in rows.iter().zip(&self.best) {
                let (mut xm, mut ym): (Vec<&ArmRow>, Vec<&ArmRow>) = (Vec::new(), Vec::new());
                for i in 0..n {
                    let (p, b) = if swap(i) {
                        (&best[i], &r[i])
                    } else {
                        (&r[i], &best[i])
                    };
                    xm.push(p);
                    ym.push(b);
                }
                x.push(key(objective_of(c, &xm, *k)));
                y.push(key(objective_of(c, &ym, *k)));
            }
            difference(combine(self.over, &x), combine(self.over, &y))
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
        at_least as f64 / total as f64
    }

    /// The combined p-value of "`rows` (sorted by arm) are worse than the best" (the module's
    /// test); `None` when the two points do not hold the same arms.
    pub fn p_value(&self, c: &Criterion, rows: &[ArmRow]) -> Option<f64> {
        self.p_value_of(c, &[rows])
    }

    /// [`p_value`](Self::p_value) of an item's members; `None` when they do not hold the same
    /// arms as the best's. McNemar alone decides only for a one-member item's share diverged.
    pub fn p_value_of(&self, c: &Criterion, rows: &[&[ArmRow]]) -> Option<f64> {
        if !self.same_arms(rows) {
            return None;
        }
        let (p_fail, discordant) = self.failure_p_value_of(c, rows);
        let share = matches!(c.over, Over::Single | Over::Worst);
        if c.objective == Objective::Diverged && share && self.best.len() == 1 {
            return Some(p_fail);
        }
        let p_perm = self.permutation_p_value_of(c, rows);
        if 0.5f64.powi(discordant.min(2000) as i32) > self.level / 2.0 {
            return Some(p_perm);
        }
        Some((2.0 * p_perm.min(p_fail)).min(1.0))
    }

    /// Whether `rows` are distinguishably worse than the best by the paired test (p ≤ the level;
    /// `None`: not the same arms).
    pub fn worse(&self, c: &Criterion, rows: &[ArmRow]) -> Option<bool> {
        self.p_value(c, rows).map(|p| p <= self.level)
    }
}

/// What a ranking row says about its uncertainty.
#[derive(Clone, Debug, PartialEq)]
pub struct Inference {
    /// The objective's 95% interval (`None`: unavailable, the arms' values were not kept).
    pub interval: Option<Interval>,
    /// The paired test's p-value of "worse than the best" (`None`: unavailable or not needed,
    /// a rule decided first; the best: 1).
    pub p_value: Option<f64>,
    /// Not distinguishably worse than the best (the best itself: true; `None`: unavailable).
    pub indistinguishable: Option<bool>,
    /// Why the point is distinguishably worse, when it is.
    pub worse_by: Option<WorseBy>,
}

/// What the rules compare of an item (a point, or a robust point): its objective's value
/// (`None`: undefined, ranked as +∞) and whether it meets the constraint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Standing {
    pub value: Option<f64>,
    pub feasible: bool,
}

impl Standing {
    /// A point's standing under `c`.
    pub fn of(c: &Criterion, ps: &PointStats) -> Standing {
        Standing {
            value: c.value(ps),
            feasible: c.feasible(ps),
        }
    }
}

/// The best point as the others are compared with it.
pub struct Judge<'a> {
    c: &'a Criterion,
    paired: Option<Paired>,
    best: Standing,
    interval: Option<Interval>,
}

impl<'a> Judge<'a> {
    /// The judge of `points` points against the best (its statistics, its arms' rows when kept
    /// and its interval).
    pub fn new(
        c: &'a Criterion,
        best: &PointStats,
        rows: Option<Vec<ArmRow>>,
        interval: Option<Interval>,
        points: usize,
    ) -> Judge<'a> {
        let paired = rows.map(|r| Paired::new(r, best.trials.len(), points));
        Judge::of(c, Standing::of(c, best), paired, interval)
    }

    /// The judge of items against a best of this standing, paired test and interval (a robust
    /// point's: [`crate::stats::robust`]).
    pub fn of(
        c: &'a Criterion,
        best: Standing,
        paired: Option<Paired>,
        interval: Option<Interval>,
    ) -> Judge<'a> {
        Judge {
            c,
            paired,
            best,
            interval,
        }
    }

    /// The level of each paired comparison (`None`: no paired test, the arms were not kept).
    pub fn level(&self) -> Option<f64> {
        self.paired.as_ref().map(|p| p.level)
    }

    /// The inference of one point (not the best): its interval from `interval`, and the rules
    /// of the module in order; with `full`, the paired p-value even when a rule decided first.
    pub fn judge(
        &self,
        ps: &PointStats,
        rows: Option<&[ArmRow]>,
        interval: &dyn Fn() -> Option<Interval>,
        full: bool,
    ) -> Inference {
        let one = rows.map(|r| [r]);
        let members = one.as_ref().map(|m| &m[..]);
        self.judge_item(Standing::of(self.c, ps), members, interval, full)
    }

    /// [`judge`](Self::judge) of an item of this standing and these members' rows (each sorted
    /// by arm; `None`: not kept).
    pub fn judge_item(
        &self,
        item: Standing,
        rows: Option<&[&[ArmRow]]>,
        interval: &dyn Fn() -> Option<Interval>,
        full: bool,
    ) -> Inference {
        let c = self.c;
        let iv = interval();
        let p = || match (&self.paired, rows) {
            (Some(t), Some(r)) => t.p_value_of(c, r),
            _ => None,
        };
        let infinite = key(item.value) == f64::INFINITY && key(self.best.value) < f64::INFINITY;
        let above = (iv.as_ref().zip(self.interval.as_ref())).is_some_and(|(a, b)| a.lo > b.hi);
        let rule = if self.best.feasible && !item.feasible {
            Some(WorseBy::Infeasible)
        } else if infinite {
            Some(WorseBy::Infinite)
        } else if above {
            Some(WorseBy::Interval)
        } else {
            None
        };
        let p_value = if rule.is_none() || full { p() } else { None };
        let worse_by = rule.or_else(|| {
            let level = self.level()?;
            p_value
                .is_some_and(|p| p <= level)
                .then_some(WorseBy::Paired)
        });
        // Without a paired test, a point no rule calls worse is ≈ (intervals overlap).
        let decided = worse_by.is_some() || p_value.is_some() || iv.is_some();
        Inference {
            interval: iv,
            p_value,
            indistinguishable: decided.then_some(worse_by.is_none()),
            worse_by,
        }
    }

    /// The best's own row.
    pub fn best(&self) -> Inference {
        Inference {
            interval: self.interval.clone(),
            p_value: self.paired.as_ref().map(|_| 1.0),
            indistinguishable: Some(true),
            worse_by: None,
        }
    }
}

/// The inference of a ranking: the first `top` rows of `order` (best first), with each point's
/// interval and paired p-value, and every point that is indistinguishable from the best.
pub struct RankingInference {
    pub rows: Vec<Inference>,
    /// Every point ≈ the best (the best included), in ranking order.
    pub same_as_best: Vec<usize>,
}

/// The inference of the points of `order` (best first). `rows[i]` are point `i`'s arms sorted
/// by arm, when kept; else its interval comes from its state (`states[i]`;
/// [`interval_of_state`]) and, with no paired test possible, rules 1–3 alone decide.
pub fn ranking_inference(
    c: &Criterion,
    stats: &[PointStats],
    rows: &[Option<Vec<ArmRow>>],
    states: &[PointState],
    order: &[usize],
    top: usize,
) -> RankingInference {
    let interval_of = |i: usize| point_interval(c, &stats[i], rows[i].as_deref(), states.get(i));
    let Some(&best) = order.first() else {
        return RankingInference {
            rows: Vec::new(),
            same_as_best: Vec::new(),
        };
    };
    let judge = Judge::new(
        c,
        &stats[best],
        rows[best].clone(),
        interval_of(best),
        stats.len(),
    );
    let mut out = Vec::new();
    let mut same = vec![best];
    for (r, &i) in order.iter().enumerate() {
        if r == 0 {
            out.push(judge.best());
            continue;
        }
        let inf = judge.judge(&stats[i], rows[i].as_deref(), &|| interval_of(i), r < top);
        if inf.indistinguishable == Some(true) {
            same.push(i);
        }
        if r < top {
            out.push(inf);
        }
    }
    RankingInference {
        rows: out,
        same_as_best: same,
    }
}

/// The 95% interval of a point's objective: from its arms' rows sorted by arm when kept, else
/// from its state ([`interval_of_state`]); `None` when unavailable.
pub fn point_interval(
    c: &Criterion,
    ps: &PointStats,
    rows: Option<&[ArmRow]>,
    state: Option<&PointState>,
) -> Option<Interval> {
    match rows {
        Some(r) => {
            let counts: Vec<(usize, usize)> =
                ps.trials.iter().map(|t| (t.diverged, t.arms)).collect();
            interval::interval(c, &counts, Some(r), ps.trials.len())
        }
        None => state.and_then(|s| interval_of_state(c, s)),
    }
}

/// What a ranking's best rests on when its objective cannot tell it from the next point.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Tie {
    /// Every point's objective is +∞ or undefined.
    AllInfinite,
    /// The best's objective equals that of this point (an index of the ranked items).
    With(usize),
}

impl Tie {
    /// In words, naming items as `noun` (`point`, `candidate`) with `label` for the other one.
    pub fn text(self, noun: &str, label: &str) -> String {
        let ties = crate::stats::ranking::TIES;
        match self {
            Tie::AllInfinite => format!(
                "every {noun}'s objective is +inf (failed arms reach the statistic): the ranking rests on the tie-breaks alone ({ties})"
            ),
            Tie::With(_) => format!(
                "the best {noun}'s objective equals {noun} {label}'s: the best was chosen by a tie-break ({ties})"
            ),
        }
    }
}

/// Whether the ranking `order` (best first) of `stats` rests on a tie-break at the top: every
/// point's objective is +∞ or undefined, or the best's equals the second's (ties broken by
/// [`crate::stats::ranking::TIES`]); `None` when the objective decided.
pub fn tie(c: &Criterion, stats: &[PointStats], order: &[usize]) -> Option<Tie> {
    let items: Vec<Standing> = stats.iter().map(|ps| Standing::of(c, ps)).collect();
    tie_of(&items, order)
}

/// [`tie`] of items of these standings (points or robust points) ranked in `order`.
pub fn tie_of(items: &[Standing], order: &[usize]) -> Option<Tie> {
    let (&best, rest) = order.split_first()?;
    let v = |i: usize| key(items[i].value);
    let feasible = |i: usize| items[i].feasible;
    if order.iter().all(|&i| v(i) == f64::INFINITY) {
        return Some(Tie::AllInfinite);
    }
    let second = *rest.first()?;
    (feasible(best) == feasible(second) && v(best) == v(second)).then_some(Tie::With(second))
}

/// How the interval and the comparison with the best were made, in words (best.json,
/// report.md).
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
         Distinguishably worse than the best (else ≈), in this order: infeasible while the best is feasible; objective +inf while the best's is finite; 95% interval wholly above the best's; \
         or a paired test on the same arms at one-sided level {ALPHA}/(points − 1) (Bonferroni: the best is chosen from all points). \
         The paired test combines a permutation test of the objective's excess over the best's (the two points' values swapped arm by arm: every swap up to 10 arms, else up to 20,000 random ones; fixed seeds; +inf − +inf counts as 0) \
         with an exact McNemar test on the arms that fail (count as +inf in the objective) at one point only: p = min(1, 2 min(p_perm, p_McNemar)), \
         or p_perm alone when no McNemar p-value can reach half the level (too few arms fail at one point only); for the diverged share, McNemar alone. \
         At most 5 arms never tell points apart"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ArmRecord;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use crate::stats::state::StatsMode;
    use nalgebra::Vector4;

    /// A point of `n` arms and one trial: arm `a` diverges when `fail(a)`, else tracks after
    /// `t(a)` seconds. Returns its state.
    fn point(n: u64, fail: impl Fn(u64) -> bool, t: impl Fn(u64) -> f64) -> PointState {
        let mut s = PointState::new(1, StatsMode::Exact);
        for arm in 0..n {
            let o = if fail(arm) {
                TrialOutcome::Diverged
            } else {
                TrialOutcome::Done(TrialMetrics {
                    t_track: t(arm),
                    ..Default::default()
                })
            };
            let rec = ArmRecord {
                arm,
                x0: vec![Vector4::zeros()],
                outcomes: vec![o],
            };
            s.add(&rec, 1.0, 0.1);
        }
        s
    }

    fn crit(obj: &str) -> Criterion {
        Criterion::plain(Objective::parse(obj).unwrap())
    }

    /// An arm's common noise (the same at every point: common random numbers).
    fn noise(arm: u64, seed: u64) -> f64 {
        ChaCha8Rng::seed_from_u64(arm ^ (seed << 32)).random_range(0.0..1.0)
    }

    #[test]
    fn binomial_tails() {
        let close = |a: f64, b: f64| (a - b).abs() <= 1e-12 * b;
        assert!(close(binomial_half_upper(12, 12), 0.5f64.powi(12)));
        assert!((binomial_half_upper(3, 1) - 7.0 / 8.0).abs() < 1e-15);
        assert_eq!(binomial_half_upper(0, 0), 1.0);
        assert!((binomial_half_upper(10, 5) - 638.0 / 1024.0).abs() < 1e-15);
    }

    #[test]
    fn paired_test_tells_worse_from_same() {
        let c = crit("p50-t-track");
        let best = point(64, |_| false, |a| 1.0 + noise(a, 1))
            .arm_rows()
            .unwrap();
        let p = Paired::new(best.clone(), 1, 2);
        assert_eq!(p.worse(&c, &best), Some(false));
        let worse = point(64, |_| false, |a| 1.3 + noise(a, 1))
            .arm_rows()
            .unwrap();
        assert_eq!(p.worse(&c, &worse), Some(true));
        assert!(p.p_value(&c, &worse).unwrap() <= 0.001);
        // Five arms never tell points apart: p ≥ 1/32 > 2.5%.
        let five = point(5, |_| false, |a| 1.0 + noise(a, 1))
            .arm_rows()
            .unwrap();
        let p5 = Paired::new(five, 1, 2);
        let far = point(5, |_| false, |a| 6.0 + noise(a, 1))
            .arm_rows()
            .unwrap();
        assert_eq!(p5.worse(&c, &far), Some(false));
        assert!(p5.p_value(&c, &far).unwrap() >= 1.0 / 32.0);
        let other_arms = point(63, |_| false, |a| 1.0 + noise(a, 1))
            .arm_rows()
            .unwrap();
        assert_eq!(p.worse(&c, &other_arms), None);
    }

    /// The case of the issue: a clean best and a point with 12 of 128 arms diverged, whose p95 is
    /// +∞, among 9 points. The permutation test alone has no power there (its swaps give +∞ on
    /// both sides); McNemar's has: p = 2 · 2⁻¹² ≤ 0.025/8.
    #[test]
    fn failures_are_told_apart_where_the_permutation_test_has_no_power() {
        let c = crit("p95-t-track");
        let best = point(128, |_| false, |a| 5.0 + noise(a, 2))
            .arm_rows()
            .unwrap();
        let failing = point(128, |a| a % 10 == 3 && a < 120, |a| 5.0 + noise(a, 2));
        let rows = failing.arm_rows().unwrap();
        let p = Paired::new(best, 1, 9);
        assert!(
            p.permutation_p_value(&c, &rows) > p.level,
            "the old test's weakness"
        );
        let (p_fail, discordant) = p.failure_p_value(&c, &rows);
        assert_eq!(discordant, 12);
        assert!((p_fail / 0.5f64.powi(12) - 1.0).abs() < 1e-12, "{p_fail}");
        assert_eq!(p.p_value(&c, &rows), Some(2.0 * p_fail));
        assert_eq!(p.worse(&c, &rows), Some(true));
    }

    /// Under the null (the same point twice: values and failures drawn alike, independently
    /// arm by arm), the combined test rejects at most at its level: a test at level 2.5% rejects
    /// about 15 of 600 pairs (sd 3.8); this one rejects 7 (it is conservative), the uncorrected
    /// min(p_perm, p_McNemar) 19, and a test that ignored the pairing far more.
    #[test]
    fn the_paired_test_keeps_its_level_on_identical_points() {
        let c = crit("p50-t-track");
        let mut rejected = 0;
        for rep in 0..600u64 {
            let draw = |s: u64| {
                point(
                    128,
                    move |a| noise(a, s + 7) < 0.08,
                    move |a| 1.0 + noise(a, 1) + 0.5 * noise(a, s),
                )
                .arm_rows()
                .unwrap()
            };
            let (a, b) = (draw(1000 + 2 * rep), draw(1001 + 2 * rep));
            let p = Paired::new(a, 1, 2);
            if p.worse(&c, &b).unwrap() {
                rejected += 1;
            }
        }
        assert!(rejected <= 25, "{rejected} of 600 rejected at level 2.5%");
    }

    #[test]
    fn the_rules_come_first_and_the_best_is_its_own_equal() {
        let c = crit("p95-t-track");
        let best = point(128, |_| false, |a| 5.0 + noise(a, 3));
        let points = [
            best.clone(),
            point(128, |a| a % 10 == 0, |a| 5.0 + noise(a, 3)),
            point(128, |_| false, |a| 9.0 + noise(a, 3)),
            // The best's values, arms swapped in pairs: the same objective, decided by a tie-break.
            point(128, |_| false, |a| 5.0 + noise(a ^ 1, 3)),
        ];
        let stats: Vec<PointStats> = points.iter().map(|s| s.finish((0.0, 0.0))).collect();
        let rows: Vec<_> = points.iter().map(|s| s.arm_rows()).collect();
        let order = crate::stats::ranking::rank(&c, &stats);
        assert_eq!(order, vec![0, 3, 2, 1]);
        let inf = ranking_inference(&c, &stats, &rows, &points, &order, 10);
        let by: Vec<_> = inf.rows.iter().map(|i| i.worse_by).collect();
        assert_eq!(
            by,
            vec![None, None, Some(WorseBy::Interval), Some(WorseBy::Infinite)]
        );
        assert_eq!(inf.same_as_best, vec![0, 3]);
        assert_eq!(inf.rows[0].indistinguishable, Some(true));
        // Beyond the top rows only the ≈ list is kept, and it is the same.
        let short = ranking_inference(&c, &stats, &rows, &points, &order, 1);
        assert_eq!((short.rows.len(), short.same_as_best), (1, vec![0, 3]));
        assert_eq!(tie(&c, &stats, &order), Some(Tie::With(3)));
        assert!(tie(&c, &stats[..3], &[0, 2, 1]).is_none());
        let all_inf: Vec<PointStats> = stats.iter().map(|_| stats[1].clone()).collect();
        assert_eq!(tie(&c, &all_inf, &[0, 1, 2, 3]), Some(Tie::AllInfinite));
    }
}
