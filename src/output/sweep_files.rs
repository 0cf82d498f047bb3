//! The sweep's files: points.csv, summary.csv, convergence.csv and best.json.

use crate::output::files;
use crate::output::study_figures;
use crate::output::summary::{self, num_json};
use crate::stats::convergence::PointStats;
use crate::stats::objective::{diverged_fraction, metric_stat, Criterion, Objective, Over};
use crate::stats::paired::ArmRow;
use crate::stats::ranking::{Stability, TIES};
use crate::stats::state::PointState;
use crate::stats::verdict::{self, Inference, WorseBy};
use crate::study::grid::Axis;
use crate::study::points::Point;

/// points.csv: `point`, one column per axis (its name), the keys each axis sets are in
/// manifest.json; then ρ of eq. 16 (`rho_eq16`, `rho_u_model`).
pub fn points_csv(axes: &[Axis], points: &[Point]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut h = vec!["point".to_string()];
    h.extend(axes.iter().map(|a| a.name.clone()));
    h.extend(["rho_eq16".into(), "rho_u_model".into()]);
    w.write_record(&h)?;
    for p in points {
        let mut row = lead(axes, p);
        row.push(files::fmt_f(p.plan.rho.eq16));
        row.push(files::fmt_f(p.plan.rho.u_model));
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// The leading cells of a point's rows: its number and its axis values (a categorical axis's
/// word, a number in its shortest round-trip form).
fn lead(axes: &[Axis], p: &Point) -> Vec<String> {
    let mut row = vec![p.index.to_string()];
    row.extend(axes.iter().zip(&p.values).map(|(a, v)| a.value_text(*v)));
    row
}

/// The leading columns of a point's rows: `point`, then the axes' names.
fn lead_header(axes: &[Axis]) -> Vec<String> {
    let mut h = vec!["point".to_string()];
    h.extend(axes.iter().map(|a| a.name.clone()));
    h
}

/// The header of summary.csv: `point`, the axes, then the per-trial columns `run` writes too.
pub fn summary_header(axes: &[Axis]) -> Vec<String> {
    let mut h = lead_header(axes);
    h.extend(summary::trial_columns());
    h
}

/// summary.csv: one row per point and trial.
pub fn summary_csv(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(summary_header(axes))?;
    for (p, ps) in points.iter().zip(stats) {
        for row in summary::trial_rows(&lead(axes, p), ps) {
            w.write_record(&row)?;
        }
    }
    Ok(w.into_inner()?)
}

/// convergence.csv: one row per point.
pub fn convergence_csv(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut wrote_header = false;
    for (p, ps) in points.iter().zip(stats) {
        let cells = summary::convergence_cells(&ps.conv);
        if !wrote_header {
            let mut h = lead_header(axes);
            h.extend(summary::names(&cells));
            w.write_record(&h)?;
            wrote_header = true;
        }
        let mut row = lead(axes, p);
        row.extend(summary::csv_fields(&cells));
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// One point's entry in best.json: the objective's value, whether the point is feasible, and
/// at the shown trial the shares of arms diverged and never tracked and how many arms the
/// value rests on.
pub fn point_json(
    axes: &[Axis],
    p: &Point,
    ps: &PointStats,
    c: &Criterion,
    inf: Option<&Inference>,
) -> serde_json::Value {
    use serde_json::json;
    let params: serde_json::Map<String, serde_json::Value> = axes
        .iter()
        .zip(&p.values)
        .map(|(a, v)| (a.name.clone(), a.value_json(*v)))
        .collect();
    let shown = ps.trials.get(c.shown_trial(ps.trials.len()));
    let (f, lo, hi) = shown.map(diverged_fraction).unwrap_or((0.0, 0.0, 1.0));
    let b = c.basis();
    let st = |stat: &str, m: &str| num_json(shown.and_then(|t| metric_stat(t, b, stat, m)));
    let conv = &ps.conv;
    json!({
        "point": p.index,
        "params": params,
        "objective_value": num_json(c.value(ps)),
        "objective_ci95": inf.and_then(|x| x.interval.as_ref()).map(|i| json!([num_json(Some(i.lo)), num_json(Some(i.hi))])),
        "objective_ci_method": inf.and_then(|x| x.interval.as_ref()).map(|i| i.method),
        "indistinguishable_from_best": inf.and_then(|x| x.indistinguishable),
        "worse_by": inf.and_then(|x| x.worse_by).map(WorseBy::name),
        "paired_p_value": inf.and_then(|x| x.p_value),
        "feasible": c.feasible(ps),
        "infeasible_at": study_figures::infeasible_at(c, ps).map(|(f, t)| json!({"trial": t, "diverged_fraction": f, "max_diverged": c.max_diverged})),
        "objective_arms": c.arms(ps),
        "trial": shown.map(|t| t.trial + 1),
        "arms": shown.map(|t| t.arms),
        "diverged": shown.map(|t| t.diverged),
        "diverged_fraction": f,
        "diverged_wilson95": [lo, hi],
        "never": shown.map(|t| t.never),
        "never_fraction": shown.map(|t| t.never_fraction()),
        "t_track_s": {"p50": st("p50", "t_track"), "p95": st("p95", "t_track"), "max": st("max", "t_track")},
        "tail_rad": {"p50": st("p50", "tail"), "p95": st("p95", "tail"), "max": st("max", "tail")},
        "converged": conv.converged,
        "converged_fraction": conv.converged as f64 / conv.arms.max(1) as f64,
        "itc_p50": num_json(conv.itc.p50),
        "ratio_gm_p50": num_json(conv.ratio_gm.p50),
        "ratio_gm_from3_p50": num_json(conv.ratio_gm_from3.p50),
        "rho_eq16": conv.rho_eq16,
        "rho_u_model": conv.rho_u_model,
    })
}

/// The stability of the ranking across trials, for best.json.
pub fn stability_json(st: Option<&Stability>) -> serde_json::Value {
    use serde_json::json;
    match st {
        None => json!(null),
        Some(st) => json!({
            "top": st.top,
            "note": "each trial ranked alone (same objective and constraint): the chosen best point's rank there, the point ranked first there, how many of the chosen top points are in its top, Kendall's tau with the chosen ranking",
            "trials": st.trials.iter().map(|t| json!({
                "trial": t.trial + 1,
                "best_rank": t.best_rank,
                "leader": t.leader,
                "top_overlap": t.overlap,
                "kendall_tau": num_json(t.tau),
            })).collect::<Vec<_>>(),
        }),
    }
}

/// The inference of a ranking's top rows and how it was made (or why it is unavailable).
pub struct Inferred {
    /// The first rows of the ranking, best first.
    pub rows: Vec<Inference>,
    /// Every point indistinguishable from the best (the best first), in ranking order.
    pub same_as_best: Vec<usize>,
    /// What the best rests on when the objective cannot tell it from the next point
    /// ([`verdict::tie`]), in words.
    pub tie: Option<String>,
    /// The methods, in words, and what is unavailable.
    pub note: String,
    /// The paired test was made (every point kept its arms' values); else ≈ means overlapping
    /// intervals.
    pub paired: bool,
}

impl Inferred {
    /// The inference of the first `top` points of `order`; `rows[i]` are point `i`'s arms
    /// sorted by arm, when the study kept them (the exact mode), else the intervals come from
    /// the points' states.
    pub fn new(
        c: &Criterion,
        stats: &[PointStats],
        rows: &[Option<Vec<ArmRow>>],
        states: &[PointState],
        order: &[usize],
        top: usize,
    ) -> Inferred {
        let mut note = verdict::method_text(c);
        let paired = rows.iter().all(Option::is_some);
        if !paired {
            let mean = matches!(&c.objective, Objective::Metric { stat, .. } if stat == "mean" || stat == "std");
            note.push_str(&format!(
                ". The study's per-arm values exceed metrics.exact_values, so its statistics are sketched and no arm's values were kept: {}; \
                 with no paired test, a point is indistinguishable from the best unless it is infeasible, +inf or its interval lies wholly above the best's (unpaired: it calls fewer points worse than the paired test would); \
                 raise metrics.exact_values or use fewer arms for the paired test",
                if mean {
                    "the bootstrap interval of a mean or std is unavailable (null)"
                } else if c.objective == Objective::Diverged {
                    "the Wilson interval needs only the counts"
                } else {
                    "the order-statistic interval is read off the distributions at the same ranks: exactly for t* and iterations to converge (histograms), and widened to the sketch's bucket edges (at most 2^-8 relative) for the other metrics (method order-statistic-sketch)"
                }
            ));
        }
        let inf = verdict::ranking_inference(c, stats, rows, states, order, top);
        let tie = verdict::tie(c, stats, order).map(|t| {
            let other = match t {
                verdict::Tie::With(i) => i.to_string(),
                verdict::Tie::AllInfinite => String::new(),
            };
            t.text("point", &other)
        });
        Inferred {
            rows: inf.rows,
            same_as_best: inf.same_as_best,
            tie,
            note,
            paired,
        }
    }
}

/// best.json: the criterion, the best point, the ranking's top `top` points and the ranking's
/// stability across trials.
pub fn best_json(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    c: &Criterion,
    order: &[usize],
    inference: &Inferred,
    stability: Option<&Stability>,
) -> serde_json::Value {
    use serde_json::json;
    let entry =
        |r: usize, i: usize| point_json(axes, &points[i], &stats[i], c, inference.rows.get(r));
    let ranking: Vec<serde_json::Value> = order
        .iter()
        .take(inference.rows.len())
        .enumerate()
        .map(|(r, &i)| entry(r, i))
        .collect();
    let trial = match (c.trial, c.over) {
        (Some(j), _) => json!(j + 1),
        (None, Over::Single) => json!("last"),
        (None, _) => json!(1),
    };
    json!({
        "objective": c.objective.name(),
        "objective_unit": c.objective.unit(),
        "objective_column": c.column(),
        "objective_trial": trial,
        "objective_over": c.over.name(),
        "objective_trials": c.trials_text(),
        "max_diverged": c.max_diverged,
        "arms_counted": c.basis_text(),
        "minimised": true,
        "ties": TIES,
        "feasible_points": stats.iter().filter(|s| c.feasible(s)).count(),
        "best": order.first().map(|&i| entry(0, i)),
        "intervals": inference.note,
        "indistinguishable_from_best": inference.same_as_best,
        "tie_note": inference.tie,
        "ranking": ranking,
        "stability": stability_json(stability),
    })
}
