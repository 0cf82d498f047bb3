//! The ranking of a sweep's points under a [`Criterion`], and how stable it is across trials:
//! the best point's rank at every trial, the overlap of the top points and Kendall's τ.

use crate::stats::convergence::PointStats;
use crate::stats::objective::{Criterion, Objective};

/// A value as a sort key: undefined (`None`, NaN) ranks with +∞.
fn key_order(x: Option<f64>) -> f64 {
    match x {
        Some(v) if !v.is_nan() => v,
        _ => f64::INFINITY,
    }
}

/// The tie-breaks of every ranking: the p95 tail error (worse joint), then the diverged share,
/// read over the same trials and arms as the objective.
pub const TIES: &str =
    "broken by the p95 tail error (worse joint), then the diverged share (both over the same trials and arms as the objective), then the point number";

/// The criteria of the tie-breaks ([`TIES`]): the p95 tail error (worse joint) and the diverged
/// share, over the same trials and arms as `c`.
pub fn tie_breaks(c: &Criterion) -> [Criterion; 2] {
    let tail = c.with(Objective::Metric {
        stat: "p95".into(),
        metric: "tail".into(),
    });
    [tail, c.with(Objective::Diverged)]
}

/// Point indices from best to worst: feasible points first, then by the objective, the p95
/// tail error, the diverged share and the point number.
pub fn rank(c: &Criterion, stats: &[PointStats]) -> Vec<usize> {
    let [tie, div] = tie_breaks(c);
    let keys: Vec<[f64; 4]> = stats
        .iter()
        .map(|s| {
            [
                if c.feasible(s) { 0.0 } else { 1.0 },
                key_order(c.value(s)),
                key_order(tie.value(s)),
                key_order(div.value(s)),
            ]
        })
        .collect();
    order_by_keys(&keys)
}

/// Item indices sorted by their keys (compared in order; `total_cmp`), then by the index: the
/// order of every ranking, of points ([`rank`]) and of robust points
/// ([`crate::stats::robust::rank`]) alike.
pub fn order_by_keys(keys: &[[f64; 4]]) -> Vec<usize> {
    let mut idx: Vec<usize> = (0..keys.len()).collect();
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

/// Kendall's τ between two rankings of the same items (each a permutation of `0..n`, best
/// first): 1 for the same order, −1 for the reverse; `None` for fewer than two items. Counts
/// discordant pairs by merge sort, O(n log n).
pub fn kendall_tau(a: &[usize], b: &[usize]) -> Option<f64> {
    let n = a.len();
    if n < 2 || b.len() != n {
        return None;
    }
    let mut pos_b = vec![0usize; n];
    for (r, &i) in b.iter().enumerate() {
        pos_b[i] = r;
    }
    let mut seq: Vec<usize> = a.iter().map(|&i| pos_b[i]).collect();
    let discordant = inversions(&mut seq);
    let pairs = (n * (n - 1) / 2) as f64;
    Some(1.0 - 2.0 * discordant as f64 / pairs)
}

/// Sorts `v` and returns its number of inversions.
fn inversions(v: &mut [usize]) -> u64 {
    let n = v.len();
    if n < 2 {
        return 0;
    }
    let (l, r) = v.split_at_mut(n / 2);
    let mut inv = inversions(l) + inversions(r);
    let mut merged = Vec::with_capacity(n);
    let (mut i, mut j) = (0, 0);
    while i < l.len() && j < r.len() {
        if l[i] <= r[j] {
            merged.push(l[i]);
            i += 1;
        } else {
            merged.push(r[j]);
            inv += (l.len() - i) as u64;
            j += 1;
        }
    }
    merged.extend_from_slice(&l[i..]);
    merged.extend_from_slice(&r[j..]);
    v.copy_from_slice(&merged);
    inv
}

/// How many of the first `k` of `a` are among the first `k` of `b`.
pub fn top_overlap(a: &[usize], b: &[usize], k: usize) -> usize {
    let tb = &b[..k.min(b.len())];
    a.iter().take(k).filter(|i| tb.contains(i)).count()
}

/// The ranking at one trial compared with the chosen one.
#[derive(Clone, Debug, PartialEq)]
pub struct TrialRanking {
    /// The trial, 0-based.
    pub trial: usize,
    /// The chosen best point's rank (1 = best) when ranked at this trial alone.
    pub best_rank: usize,
    /// The point ranked best at this trial.
    pub leader: usize,
    /// How many of the chosen top `top` are in this trial's top `top`.
    pub overlap: usize,
    /// Kendall's τ between this trial's ranking and the chosen one.
    pub tau: Option<f64>,
}

/// The stability of a ranking across trials.
#[derive(Clone, Debug, PartialEq)]
pub struct Stability {
    /// How many top points the overlap counts.
    pub top: usize,
    /// One entry per trial that every point has, first to last.
    pub trials: Vec<TrialRanking>,
}

/// Ranks the points at every trial alone (same objective and constraint) and compares each
/// ranking with `order`, the chosen one; `None` when the objective is not per trial or there
/// are no points.
pub fn stability(
    c: &Criterion,
    stats: &[PointStats],
    order: &[usize],
    top: usize,
) -> Option<Stability> {
    if !c.objective.per_trial() || order.is_empty() {
        return None;
    }
    let k = stats.iter().map(|s| s.trials.len()).min()?;
    let best = order[0];
    let trials = (0..k)
        .map(|j| {
            let o = rank(&c.at_trial(j), stats);
            TrialRanking {
                trial: j,
                best_rank: o.iter().position(|&i| i == best).map_or(0, |r| r + 1),
                leader: o[0],
                overlap: top_overlap(order, &o, top),
                tau: kendall_tau(order, &o),
            }
        })
        .collect();
    Some(Stability { top, trials })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ArmRecord;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use crate::stats::convergence::Convergence;
    use crate::stats::objective::Over;
    use crate::stats::state::trial_stats;
    use crate::stats::summary::Summary;
    use nalgebra::Vector4;

    /// A point of `arms` arms over two trials: the first `diverged` diverge in trial 2, the rest
    /// track from `t` (s) on in both trials.
    fn point(arms: usize, diverged: usize, t: [f64; 2]) -> PointStats {
        let done = |t: f64| {
            TrialOutcome::Done(TrialMetrics {
                t_track: t,
                tail: [1e-3; 2],
                ..Default::default()
            })
        };
        let recs: Vec<ArmRecord> = (0..arms)
            .map(|i| ArmRecord {
                arm: i as u64,
                x0: vec![Vector4::zeros(); 2],
                outcomes: vec![
                    done(t[0]),
                    if i < diverged {
                        TrialOutcome::Diverged
                    } else {
                        done(t[1])
                    },
                ],
            })
            .collect();
        PointStats {
            trials: trial_stats(&recs, 2, 0.01),
            ratio: vec![Summary::default(); 2],
            conv: Convergence {
                arms,
                diverged,
                converged: 0,
                itc: Summary::default(),
                itc_finished: Summary::default(),
                ratio_gm: Summary::default(),
                ratio_gm_from3: Summary::default(),
                rho_eq16: 0.0,
                rho_u_model: 0.0,
            },
        }
    }

    #[test]
    fn a_point_whose_arms_diverged_ranks_behind_every_point_that_tracks() {
        // Point 0: 49 of 50 arms diverge, the survivor tracks at once. Points 1, 2: none
        // diverges; they track in 0.4 s and 0.3 s.
        let stats = vec![
            point(50, 49, [0.9, 0.01]),
            point(50, 0, [0.2, 0.4]),
            point(50, 0, [0.8, 0.3]),
        ];
        let obj = Objective::parse("p95-t-track").unwrap();
        let c = Criterion::plain(obj.clone());
        assert_eq!(c.value(&stats[0]), Some(f64::INFINITY));
        assert_eq!(rank(&c, &stats), vec![2, 1, 0]);
        // Over the survivors the diverged point would look best: under the constraint it is
        // infeasible and still last.
        let mut cons = c.clone();
        cons.max_diverged = Some(0.1);
        assert_eq!(cons.value(&stats[0]), Some(0.01));
        assert!(!cons.feasible(&stats[0]) && cons.feasible(&stats[1]));
        assert_eq!(rank(&cons, &stats), vec![2, 1, 0]);
        cons.max_diverged = Some(1.0);
        assert_eq!(rank(&cons, &stats), vec![0, 2, 1]);
        // The objective's trial: at trial 1 the order of points 1 and 2 turns round.
        let first = c.at_trial(0);
        assert_eq!(rank(&first, &stats), vec![1, 2, 0]);
        let worst = Criterion {
            over: Over::Worst,
            ..c.clone()
        };
        assert_eq!(worst.value(&stats[1]), Some(0.4));
        assert_eq!(worst.value(&stats[2]), Some(0.8));
        let mean = Criterion {
            over: Over::Mean,
            ..c.clone()
        };
        assert!((mean.value(&stats[2]).unwrap() - 0.55).abs() < 1e-12);
        let st = stability(&c, &stats, &rank(&c, &stats), 2).unwrap();
        assert_eq!(st.trials.len(), 2);
        assert_eq!((st.trials[0].best_rank, st.trials[1].best_rank), (2, 1));
        assert_eq!(st.trials[1].tau, Some(1.0));
        assert_eq!(c.column(), "t_track_p95");
        assert_eq!(cons.column(), "finished_t_track_p95");
    }

    #[test]
    fn kendall_tau_by_merge_sort_matches_the_pair_count() {
        let brute = |a: &[usize], b: &[usize]| {
            let n = a.len();
            let pa: Vec<usize> = (0..n)
                .map(|i| a.iter().position(|&x| x == i).unwrap())
                .collect();
            let pb: Vec<usize> = (0..n)
                .map(|i| b.iter().position(|&x| x == i).unwrap())
                .collect();
            let mut s = 0i64;
            for i in 0..n {
                for j in i + 1..n {
                    let x = (pa[i] as i64 - pa[j] as i64).signum();
                    let y = (pb[i] as i64 - pb[j] as i64).signum();
                    s += x * y;
                }
            }
            s as f64 / (n * (n - 1) / 2) as f64
        };
        let a = [3, 0, 4, 1, 2, 6, 5];
        let b = [0, 1, 2, 3, 4, 5, 6];
        let c = [6, 5, 4, 3, 2, 1, 0];
        assert_eq!(kendall_tau(&b, &b), Some(1.0));
        assert_eq!(kendall_tau(&b, &c), Some(-1.0));
        assert!((kendall_tau(&a, &b).unwrap() - brute(&a, &b)).abs() < 1e-12);
        assert!((kendall_tau(&a, &c).unwrap() - brute(&a, &c)).abs() < 1e-12);
        assert_eq!(kendall_tau(&[0], &[0]), None);
        assert_eq!(top_overlap(&a, &b, 3), 1);
    }
}
