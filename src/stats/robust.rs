//! Robust selection over one grid axis (`--objective-over worst:AXIS` or `mean:AXIS`;
//! docs/sweep.md, "Robust selection"): the points that share the other axes' values (its
//! **members**, one per value of the axis) make one **robust point**, whose objective is the
//! worst (largest) or the mean of the members' objectives, each read as with `single` (at
//! `--objective-trial`, default the last). Robust points are then ranked, given intervals and
//! compared with the best by the rules points are ([`crate::stats::ranking::order_by_keys`],
//! [`crate::stats::verdict`]), so that a failing robust point is never called as good as the best:
//!
//! - a member whose objective is +∞ or undefined (no arm to take it over) makes the worst and
//!   the mean +∞;
//! - the diverged share (by the last trial, as `--max-diverged` reads it) is the worst or the
//!   mean of the members'; under `--max-diverged F` a robust point is infeasible when that share
//!   exceeds `F` (with `worst`: when any member is infeasible);
//! - the tie-breaks (p95 tail error, diverged share at the objective's trial) combine as the
//!   objective does, then the robust point's number;
//! - the 95% interval combines the members' ends as the value combines the values: `[max lo,
//!   max hi]` (worst) or `[mean lo, mean hi]` (mean). Each end bounds the combined value whenever
//!   every member's interval holds, so by Bonferroni over the members' tails (each at most 2.5%)
//!   the coverage is at least `1 − (m + 1) · 2.5%` for the worst of `m` members (its lower end
//!   fails when a member's lower end does, its upper end only when the upper end of the member
//!   where the true worst lies does) and `1 − m · 5%` for the mean; conservative, not 95%;
//! - the paired test swaps each arm at every member at once, and an arm fails at a robust point
//!   when it fails at a member ([`Paired::of_members`]).
//!
//! Which points are members of which robust point is the study's (`study::robust`): here a robust
//! point is a list of point indices.

use crate::stats::convergence::PointStats;
use crate::stats::interval::{combine, key, Interval};
use crate::stats::objective::{Criterion, Over};
use crate::stats::paired::ArmRow;
use crate::stats::ranking::{order_by_keys, tie_breaks};
use crate::stats::state::PointState;
use crate::stats::verdict::{self, Inference, Judge, Paired, Standing, Tie};

/// One robust point: its members and their objectives combined.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustPoint {
    /// The members: point indices, in the order of the axis's values.
    pub members: Vec<usize>,
    /// Each member's objective (+∞ when undefined).
    pub member_values: Vec<f64>,
    /// The worst or the mean of `member_values`.
    pub value: f64,
    /// With `worst`: the member (an index of `members`) where the worst is attained, the first
    /// in the axis's order on a tie; `None` with `mean`.
    pub worst_at: Option<usize>,
    /// The worst or the mean of the members' shares of arms diverged by the last trial.
    pub diverged: f64,
    /// Whether `diverged` is within `--max-diverged` (always, without it).
    pub feasible: bool,
    /// The fewest arms any member's value rests on.
    pub arms: usize,
    /// The tie-breaks combined as the value: the p95 tail error and the diverged share.
    pub ties: [f64; 2],
}

impl RobustPoint {
    /// What the ranking rules compare of it.
    pub fn standing(&self) -> Standing {
        Standing {
            value: Some(self.value),
            feasible: self.feasible,
        }
    }
}

/// Combines members' values by `over` (`Worst`: the largest; `Mean`: the mean); +∞ when one is.
fn combined(over: Over, v: &[f64]) -> f64 {
    key(combine(over, v))
}

/// The robust points of `groups` (each a list of point indices, in the axis's order) under the
/// members' criterion `c`, combined by `over` (`Worst` or `Mean`).
pub fn robust_points(
    c: &Criterion,
    over: Over,
    stats: &[PointStats],
    groups: &[Vec<usize>],
) -> Vec<RobustPoint> {
    let [tail, div] = tie_breaks(c);
    groups
        .iter()
        .map(|members| {
            let of = |f: &dyn Fn(&PointStats) -> f64| -> Vec<f64> {
                members.iter().map(|&i| f(&stats[i])).collect()
            };
            let member_values = of(&|ps| key(c.value(ps)));
            let value = combined(over, &member_values);
            let last = of(&|ps| ps.trials.last().map_or(0.0, |t| t.diverged_fraction()));
            let diverged = combined(over, &last);
            let worst_at = (over == Over::Worst)
                .then(|| member_values.iter().position(|&v| v == value))
                .flatten();
            RobustPoint {
                members: members.clone(),
                value,
                worst_at,
                diverged,
                feasible: c.max_diverged.is_none_or(|f| diverged <= f),
                arms: members
                    .iter()
                    .map(|&i| c.arms(&stats[i]))
                    .min()
                    .unwrap_or(0),
                ties: [
                    combined(over, &of(&|ps| key(tail.value(ps)))),
                    combined(over, &of(&|ps| key(div.value(ps)))),
                ],
                member_values,
            }
        })
        .collect()
}

/// Robust point indices from best to worst, by the rules points are ranked by: feasible first,
/// then the objective, the tie-breaks and the robust point's number.
pub fn rank(points: &[RobustPoint]) -> Vec<usize> {
    let keys: Vec<[f64; 4]> = (points.iter())
        .map(|p| {
            let infeasible = if p.feasible { 0.0 } else { 1.0 };
            [infeasible, p.value, p.ties[0], p.ties[1]]
        })
        .collect();
    order_by_keys(&keys)
}

/// The interval of a robust point from its members' (`None` when one is unavailable): the ends
/// combined as the values are (the module's rule), with the members' method (a sketched one if
/// any member's is).
pub fn combined_interval(over: Over, members: &[Option<Interval>]) -> Option<Interval> {
    let m: Vec<&Interval> = members.iter().map(Option::as_ref).collect::<Option<_>>()?;
    let lo: Vec<f64> = m.iter().map(|i| i.lo).collect();
    let hi: Vec<f64> = m.iter().map(|i| i.hi).collect();
    let method = (m.iter().map(|i| i.method))
        .find(|x| x.ends_with("sketch"))
        .or(m.first().map(|i| i.method))?;
    Some(Interval {
        lo: combine(over, &lo)?,
        hi: combine(over, &hi)?,
        method,
    })
}

/// The inference of a robust ranking: every robust point's row, in ranking order.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustInference {
    /// One row per robust point of the order (the paired p-value of a point that a rule
    /// decided only for the first `top`).
    pub rows: Vec<Inference>,
    /// Every robust point ≈ the best (the best included), in ranking order.
    pub same_as_best: Vec<usize>,
    /// What the best rests on when the objective cannot tell it from the next robust point.
    pub tie: Option<Tie>,
}

/// The inference of the robust points of `order` (best first), from their members' rows when
/// kept (`rows[i]`: point `i`'s, sorted by arm), else from the members' states: the rules of
/// [`verdict`] applied to the robust points' standings, intervals and paired tests.
pub fn inference(
    c: &Criterion,
    over: Over,
    stats: &[PointStats],
    rows: &[Option<Vec<ArmRow>>],
    states: &[PointState],
    (points, order): (&[RobustPoint], &[usize]),
    top: usize,
) -> RobustInference {
    let interval_of = |r: usize| {
        let m: Vec<Option<Interval>> = (points[r].members.iter())
            .map(|&i| verdict::point_interval(c, &stats[i], rows[i].as_deref(), states.get(i)))
            .collect();
        combined_interval(over, &m)
    };
    let members = |r: usize| -> Option<Vec<&[ArmRow]>> {
        points[r]
            .members
            .iter()
            .map(|&i| rows[i].as_deref())
            .collect()
    };
    let standings: Vec<Standing> = points.iter().map(RobustPoint::standing).collect();
    let tie = verdict::tie_of(&standings, order);
    let Some(&best) = order.first() else {
        return RobustInference {
            rows: Vec::new(),
            same_as_best: Vec::new(),
            tie,
        };
    };
    let paired = members(best).map(|m| {
        let k = |i: usize| stats[i].trials.len();
        let best_rows = (m.iter().zip(&points[best].members))
            .map(|(r, &i)| (r.to_vec(), k(i)))
            .collect();
        Paired::of_members(best_rows, over, points.len())
    });
    let judge = Judge::of(c, standings[best], paired, interval_of(best));
    let (mut out, mut same) = (vec![judge.best()], vec![best]);
    for (pos, &r) in order.iter().enumerate().skip(1) {
        let m = members(r);
        let inf = judge.judge_item(standings[r], m.as_deref(), &|| interval_of(r), pos < top);
        if inf.indistinguishable == Some(true) {
            same.push(r);
        }
        out.push(inf);
    }
    RobustInference {
        rows: out,
        same_as_best: same,
        tie,
    }
}

/// The coverage the combined interval of `members` members is guaranteed at least (the module's
/// Bonferroni bound): `1 − (m + 1) · 2.5%` for `Worst`, `1 − m · 5%` for `Mean`; 0 when the
/// bound guarantees nothing (many members).
pub fn coverage_bound(over: Over, members: usize) -> f64 {
    let fail = match over {
        Over::Mean => members as f64 * 0.05,
        _ => (members + 1) as f64 * 0.025,
    };
    (1.0 - fail).max(0.0)
}

/// How a robust point's value, interval and comparison are made, in words (best.json,
/// report.md), for `over` (`Worst` or `Mean`) over `axis` with `members` values.
pub fn method_text(over: Over, axis: &str, members: usize) -> String {
    let (what, rule, coverage) = match over {
        Over::Mean => (
            "the mean",
            "[mean of the members' lower ends, mean of their upper ends]",
            format!("1 − {members} · 5% (Bonferroni over both tails of every member)"),
        ),
        _ => (
            "the worst (largest)",
            "[largest of the members' lower ends, largest of their upper ends]",
            format!(
                "1 − {} · 2.5% (Bonferroni: the lower end fails when a member's lower end does, the upper end only when the upper end of the member where the true worst lies does)",
                members + 1
            ),
        ),
    };
    format!(
        "a robust point is the {members} grid points that share the other axes' values, one per value of `{axis}`; its objective is {what} of their objectives, each read as with --objective-over single, \
         +inf when one of them is +inf or undefined; its diverged share (by the last trial) is {what} of theirs, and with --max-diverged it is infeasible when that share exceeds the limit. \
         Its interval is {rule}: each end bounds the combined value whenever every member's 95% interval holds, so its coverage is at least {coverage}, not 95%. \
         Robust points are ranked and compared with the best by the rules of the points' ranking (infeasible after feasible; ties by the combined p95 tail error and diverged share, then the robust point's number; \
         worse when infeasible, +inf, its interval wholly above the best's, or by the paired test, which swaps each arm at every member at once and counts an arm as failing when it fails at any member)"
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ArmRecord;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use crate::stats::objective::Objective;
    use crate::stats::state::StatsMode;
    use crate::stats::verdict::WorseBy;
    use nalgebra::Vector4;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// A point of `n` arms and one trial: arm `a` diverges when `fail(a)`, else tracks after
    /// `t(a)` seconds with tail error `t(a) / 1000`.
    fn point(n: u64, fail: impl Fn(u64) -> bool, t: impl Fn(u64) -> f64) -> PointState {
        let mut s = PointState::new(1, StatsMode::Exact);
        for arm in 0..n {
            let o = if fail(arm) {
                TrialOutcome::Diverged
            } else {
                TrialOutcome::Done(TrialMetrics {
                    t_track: t(arm),
                    tail: [t(arm) / 1000.0; 2],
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

    /// An arm's common noise (the same at every point: common random numbers).
    fn noise(arm: u64) -> f64 {
        ChaCha8Rng::seed_from_u64(arm).random_range(0.0..1.0)
    }

    fn crit(obj: &str, max_diverged: Option<f64>) -> Criterion {
        Criterion {
            max_diverged,
            ..Criterion::plain(Objective::parse(obj).unwrap())
        }
    }

    fn stats_of(states: &[PointState]) -> Vec<PointStats> {
        states.iter().map(|s| s.finish((0.0, 0.0))).collect()
    }

    #[test]
    fn the_worst_and_the_mean_of_the_members_with_where_the_worst_is() {
        // Two robust points of three members each: t* = base + arm noise.
        let states: Vec<PointState> = [1.0, 3.0, 2.0, 1.5, 1.2, 1.5]
            .iter()
            .map(|&b| point(64, |_| false, move |a| b + noise(a)))
            .collect();
        let stats = stats_of(&states);
        let c = crit("p50-t-track", None);
        let groups = vec![vec![0, 1, 2], vec![3, 4, 5]];
        let v: Vec<f64> = stats.iter().map(|s| c.value(s).unwrap()).collect();
        let worst = robust_points(&c, Over::Worst, &stats, &groups);
        assert_eq!(worst[0].value, v[1]);
        assert_eq!(worst[0].worst_at, Some(1));
        assert_eq!(worst[0].member_values, v[..3]);
        // A tie: the first member in the axis's order.
        assert_eq!((worst[1].value, worst[1].worst_at), (v[3], Some(0)));
        let mean = robust_points(&c, Over::Mean, &stats, &groups);
        assert_eq!(mean[0].value, (v[0] + v[1] + v[2]) / 3.0);
        assert_eq!(mean[0].worst_at, None);
        // By the worst the second robust point is better, by the mean too.
        assert_eq!(rank(&worst), vec![1, 0]);
        assert_eq!(rank(&mean), vec![1, 0]);
        assert_eq!(
            (worst[0].arms, worst[0].diverged, worst[0].feasible),
            (64, 0.0, true)
        );
    }

    #[test]
    fn the_diverged_share_is_the_members_worst_or_mean_and_decides_feasibility() {
        // Members with 0%, 20% and 0% of their arms diverged; another robust point with 5% at
        // each member.
        let states = vec![
            point(100, |_| false, |a| 1.0 + noise(a)),
            point(100, |a| a < 20, |a| 1.0 + noise(a)),
            point(100, |_| false, |a| 1.0 + noise(a)),
            point(100, |a| a < 5, |a| 2.0 + noise(a)),
            point(100, |a| a < 5, |a| 2.0 + noise(a)),
            point(100, |a| a < 5, |a| 2.0 + noise(a)),
        ];
        let stats = stats_of(&states);
        let groups = vec![vec![0, 1, 2], vec![3, 4, 5]];
        let c = crit("p50-t-track", Some(0.1));
        let worst = robust_points(&c, Over::Worst, &stats, &groups);
        assert_eq!(worst[0].diverged, 0.2);
        assert!(!worst[0].feasible && worst[1].feasible);
        // Infeasible after feasible, though its objective (over the survivors) is lower.
        assert!(worst[0].value < worst[1].value);
        assert_eq!(rank(&worst), vec![1, 0]);
        let mean = robust_points(&c, Over::Mean, &stats, &groups);
        assert!((mean[0].diverged - 0.2 / 3.0).abs() < 1e-15);
        assert!(mean[0].feasible && mean[1].feasible);
        assert_eq!(rank(&mean), vec![0, 1]);
        let strict = crit("p50-t-track", Some(0.06));
        let mean = robust_points(&strict, Over::Mean, &stats, &groups);
        assert!(!mean[0].feasible && mean[1].feasible);
        // The judge calls the infeasible robust point worse, never ≈.
        let worst = robust_points(&c, Over::Worst, &stats, &groups);
        let rows: Vec<_> = states.iter().map(|s| s.arm_rows()).collect();
        let order = rank(&worst);
        let inf = inference(
            &c,
            Over::Worst,
            &stats,
            &rows,
            &states,
            (&worst, &order),
            10,
        );
        assert_eq!(inf.rows[1].worse_by, Some(WorseBy::Infeasible));
        assert_eq!(inf.same_as_best, vec![1]);
    }

    #[test]
    fn a_member_at_infinity_or_undefined_makes_the_worst_and_the_mean_infinite() {
        let states = vec![
            point(64, |_| false, |a| 1.0 + noise(a)),
            // 40 of 64 arms diverged: a p50 over every arm is +∞.
            point(64, |a| a < 40, |a| 1.0 + noise(a)),
            point(64, |_| false, |a| 2.0 + noise(a)),
            point(64, |_| false, |a| 2.0 + noise(a)),
        ];
        let stats = stats_of(&states);
        let groups = vec![vec![0, 1], vec![2, 3]];
        let c = crit("p50-t-track", None);
        for over in [Over::Worst, Over::Mean] {
            let rp = robust_points(&c, over, &stats, &groups);
            assert_eq!(rp[0].value, f64::INFINITY, "{over:?}");
            assert!(rp[1].value.is_finite());
            let order = rank(&rp);
            assert_eq!(order, vec![1, 0]);
            let rows: Vec<_> = states.iter().map(|s| s.arm_rows()).collect();
            let inf = inference(&c, over, &stats, &rows, &states, (&rp, &order), 10);
            assert_eq!(inf.rows[1].worse_by, Some(WorseBy::Infinite), "{over:?}");
            assert_eq!(inf.same_as_best, vec![1]);
        }
        assert_eq!(
            robust_points(&c, Over::Worst, &stats, &groups)[0].worst_at,
            Some(1)
        );
        // Every arm of a member diverged: over the survivors its value is undefined, and the
        // robust point's +∞ (and infeasible).
        let gone = vec![point(8, |_| false, |_| 1.0), point(8, |_| true, |_| 1.0)];
        let c = crit("p50-t-track", Some(1.0));
        let gs = stats_of(&gone);
        assert_eq!(c.value(&gs[1]), None);
        for over in [Over::Worst, Over::Mean] {
            let rp = robust_points(&c, over, &gs, &[vec![0, 1]]);
            assert_eq!(rp[0].value, f64::INFINITY);
        }
    }

    #[test]
    fn the_coverage_bound_is_bonferronis_and_never_negative() {
        let b = |o, m| (coverage_bound(o, m) * 1000.0).round() / 1000.0;
        assert_eq!((b(Over::Worst, 3), b(Over::Mean, 3)), (0.9, 0.85));
        assert_eq!((b(Over::Worst, 1), b(Over::Mean, 1)), (0.95, 0.95));
        assert_eq!((b(Over::Worst, 40), b(Over::Mean, 20)), (0.0, 0.0));
    }

    #[test]
    fn intervals_combine_their_ends_as_the_values() {
        let iv = |lo: f64, hi: f64| {
            Some(Interval {
                lo,
                hi,
                method: "order-statistic",
            })
        };
        let m = [iv(1.0, 2.0), iv(0.5, 4.0), iv(1.5, 1.8)];
        let w = combined_interval(Over::Worst, &m).unwrap();
        assert_eq!((w.lo, w.hi, w.method), (1.5, 4.0, "order-statistic"));
        let a = combined_interval(Over::Mean, &m).unwrap();
        assert!((a.lo - 1.0).abs() < 1e-15 && (a.hi - 7.8 / 3.0).abs() < 1e-15);
        let inf = [iv(1.0, 2.0), iv(3.0, f64::INFINITY)];
        assert_eq!(
            combined_interval(Over::Mean, &inf).unwrap().hi,
            f64::INFINITY
        );
        assert_eq!(combined_interval(Over::Worst, &[iv(1.0, 2.0), None]), None);
        let sk = [
            iv(1.0, 2.0),
            Some(Interval {
                lo: 1.0,
                hi: 2.0,
                method: "order-statistic-sketch",
            }),
        ];
        assert_eq!(
            combined_interval(Over::Worst, &sk).unwrap().method,
            "order-statistic-sketch"
        );
    }

    /// The coverage the module claims: the worst of 3 members' p50 intervals covers the worst of
    /// their true medians in at least 1 − 4 · 2.5% = 90% of 400 samples (in fact far more), and
    /// the mean's interval their mean in at least 85%.
    #[test]
    fn the_combined_intervals_cover_at_least_what_the_docs_say() {
        let scales = [1.0, 1.3, 1.25];
        let truth: Vec<f64> = scales.iter().map(|s| s * 2f64.ln()).collect();
        let worst_truth = truth.iter().copied().fold(0.0, f64::max);
        let mean_truth = truth.iter().sum::<f64>() / 3.0;
        let mut r = ChaCha8Rng::seed_from_u64(5);
        let (mut worst_hits, mut mean_hits) = (0, 0);
        for _ in 0..400 {
            let m: Vec<Option<Interval>> = (scales.iter())
                .map(|s| {
                    let v: Vec<f64> = (0..60)
                        .map(|_| -s * (1.0 - r.random_range(0.0..1.0f64)).ln())
                        .collect();
                    let (lo, hi) = crate::stats::interval::quantile_interval(&v, 50.0);
                    Some(Interval {
                        lo,
                        hi,
                        method: "order-statistic",
                    })
                })
                .collect();
            let w = combined_interval(Over::Worst, &m).unwrap();
            let a = combined_interval(Over::Mean, &m).unwrap();
            worst_hits += (w.lo <= worst_truth && worst_truth <= w.hi) as usize;
            mean_hits += (a.lo <= mean_truth && mean_truth <= a.hi) as usize;
        }
        assert!(worst_hits >= 360, "{worst_hits} of 400");
        assert!(mean_hits >= 340, "{mean_hits} of 400");
    }

    #[test]
    fn the_paired_test_tells_a_worse_robust_point_and_not_an_equal_one() {
        // Robust point 0 and 2: the same members' values (arms permuted in pairs, the same
        // objective); robust point 1: its worst member 0.3 s slower on every arm.
        let base = [1.0, 1.4];
        let mk = |shift: [f64; 2], perm: bool| -> Vec<PointState> {
            (0..2)
                .map(|m| {
                    let b = base[m] + shift[m];
                    point(
                        128,
                        |_| false,
                        move |a| b + noise(if perm { a ^ 1 } else { a }),
                    )
                })
                .collect()
        };
        let mut states = mk([0.0, 0.0], false);
        states.extend(mk([0.0, 0.3], false));
        states.extend(mk([0.0, 0.0], true));
        let stats = stats_of(&states);
        let groups = vec![vec![0, 1], vec![2, 3], vec![4, 5]];
        let c = crit("p50-t-track", None);
        let rp = robust_points(&c, Over::Worst, &stats, &groups);
        let order = rank(&rp);
        assert_eq!(order[2], 1);
        let rows: Vec<_> = states.iter().map(|s| s.arm_rows()).collect();
        let inf = inference(&c, Over::Worst, &stats, &rows, &states, (&rp, &order), 10);
        assert_eq!(inf.rows.len(), 3);
        assert_eq!(inf.rows[0].indistinguishable, Some(true));
        assert_eq!(inf.rows[1].indistinguishable, Some(true));
        assert!(inf.rows[2].worse_by.is_some(), "{:?}", inf.rows[2]);
        assert_eq!(inf.same_as_best.len(), 2);
        assert!(matches!(inf.tie, Some(Tie::With(_))));
        // Without the arms' values (a sketched study) the rules 1–3 decide alone.
        let none: Vec<Option<Vec<ArmRow>>> = vec![None; 6];
        let inf = inference(&c, Over::Worst, &stats, &none, &states, (&rp, &order), 10);
        assert!(inf.rows.iter().all(|i| i.p_value.is_none()));
        assert!(inf.rows[2].interval.is_some());
    }
}
