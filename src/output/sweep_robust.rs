//! The robust ranking of a sweep (`--objective-over worst:AXIS` or `mean:AXIS`, docs/sweep.md,
//! "Robust selection"): robust.csv (every robust point, best first) and best.json `robust`; its
//! section of report.md is `sweep_report`'s. The per-point files are the same as without it.

use serde_json::{json, Value};

use crate::output::summary::{num_json, opt_csv};
use crate::stats::convergence::PointStats;
use crate::stats::objective::Criterion;
use crate::stats::paired::ArmRow;
use crate::stats::robust::{self, RobustInference, RobustPoint};
use crate::stats::state::PointState;
use crate::stats::verdict::{Inference, Tie, WorseBy};
use crate::study::grid::Axis;
use crate::study::points::Point;
use crate::study::robust::RobustSpec;

/// Robust points whose paired p-value is kept even when a rule decided first (best.json's top).
pub const TOP: usize = 10;

/// A robust ranking: the robust points, their order and inference, and how they were made.
pub struct RobustRanking {
    pub spec: RobustSpec,
    /// The robust points, in the grid's order of the other axes' values.
    pub points: Vec<RobustPoint>,
    /// Robust point indices, best first.
    pub order: Vec<usize>,
    /// One row per robust point of `order`.
    pub inference: RobustInference,
    /// The paired test was made (every point kept its arms' values).
    pub paired: bool,
    /// The rule and the methods, in words.
    pub note: String,
    /// The coverage its intervals are guaranteed at least ([`robust::coverage_bound`]).
    pub coverage: f64,
}

impl RobustRanking {
    /// Ranks the robust points of `spec` under the members' criterion `c`, with the points'
    /// statistics, their arms' rows sorted by arm (when kept) and their states.
    pub fn new(
        spec: RobustSpec,
        axes: &[Axis],
        c: &Criterion,
        stats: &[PointStats],
        rows: &[Option<Vec<ArmRow>>],
        states: &[PointState],
    ) -> RobustRanking {
        let groups = spec.groups(axes);
        let points = robust::robust_points(c, spec.over, stats, &groups);
        let order = robust::rank(&points);
        let inference =
            robust::inference(c, spec.over, stats, rows, states, (&points, &order), TOP);
        let axis = &axes[spec.axis];
        let mut note = robust::method_text(spec.over, &axis.name, axis.values.len());
        let paired = rows.iter().all(Option::is_some);
        if !paired {
            note.push_str(". The statistics are sketched (no arm's values kept): no paired test, so a robust point is ≈ the best unless it is infeasible, +inf or its interval lies wholly above the best's");
        }
        RobustRanking {
            coverage: robust::coverage_bound(spec.over, axis.values.len()),
            spec,
            points,
            order,
            inference,
            paired,
            note,
        }
    }

    /// The axis combined over.
    pub fn axis<'a>(&self, axes: &'a [Axis]) -> &'a Axis {
        &axes[self.spec.axis]
    }

    /// The intervals' heading: "≥90% interval" (the coverage guaranteed, not 95%), or
    /// "interval (no coverage bound)" when the bound guarantees nothing.
    pub fn interval_label(&self) -> String {
        match self.coverage_pct() {
            Some(p) => format!("≥{p}% interval"),
            None => "interval (no coverage bound)".into(),
        }
    }

    /// The guaranteed coverage in percent, rounded down to a tenth (`None`: none).
    pub fn coverage_pct(&self) -> Option<String> {
        let tenths = (self.coverage * 1000.0 + 1e-6).floor() / 10.0;
        (tenths > 0.0).then(|| crate::output::plot::fmt_num(tenths))
    }

    /// The tie at the top, in words (`None`: the objective decided).
    pub fn tie_text(&self) -> Option<String> {
        self.inference.tie.map(|t| {
            let other = match t {
                Tie::With(i) => i.to_string(),
                Tie::AllInfinite => String::new(),
            };
            t.text("robust point", &other)
        })
    }

    /// The value of the axis where a robust point's worst is attained, as the files write it
    /// (`None` with `mean`).
    pub fn worst_at(&self, axes: &[Axis], rp: &RobustPoint) -> Option<(usize, String)> {
        let m = rp.worst_at?;
        let axis = self.axis(axes);
        Some((rp.members[m], axis.value_text(axis.values[m])))
    }
}

/// A verdict as a CSV cell: `true`, `false` or empty.
fn bool_cell(b: Option<bool>) -> String {
    b.map_or(String::new(), |b| b.to_string())
}

/// robust.csv: one row per robust point, best first: `rank` (from 1), `robust_point` (from 0,
/// in the grid's order of the other axes), the other axes' values, `axis`, `combine`, `members`,
/// `member_points`, `objective`, `ci_lo`, `ci_hi`, `ci_method`, `ci_coverage_at_least` (the
/// intervals' guaranteed coverage, [`robust::coverage_bound`]), `indistinguishable_from_best`,
/// `worse_by`, `paired_p_value`, `feasible`, `diverged_fraction` (by the last trial, combined),
/// `worst_at` (the axis's value where the worst is; empty with `mean`), `worst_point`,
/// `objective_arms` (the fewest arms a member's value rests on).
pub fn robust_csv(axes: &[Axis], points: &[Point], r: &RobustRanking) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let axis = r.axis(axes);
    let mut head = vec!["rank".to_string(), "robust_point".to_string()];
    head.extend(
        (axes.iter().enumerate())
            .filter(|(k, _)| *k != r.spec.axis)
            .map(|(_, a)| a.name.clone()),
    );
    head.extend(
        [
            "axis",
            "combine",
            "members",
            "member_points",
            "objective",
            "ci_lo",
            "ci_hi",
            "ci_method",
            "ci_coverage_at_least",
            "indistinguishable_from_best",
            "worse_by",
            "paired_p_value",
            "feasible",
            "diverged_fraction",
            "worst_at",
            "worst_point",
            "objective_arms",
        ]
        .map(String::from),
    );
    w.write_record(&head)?;
    for (pos, &i) in r.order.iter().enumerate() {
        let rp = &r.points[i];
        let inf = r.inference.rows.get(pos);
        let iv = inf.and_then(|x| x.interval.as_ref());
        let mut row = vec![(pos + 1).to_string(), i.to_string()];
        let first = &points[rp.members[0]].values;
        row.extend((r.spec.others(axes, first).into_iter()).map(|(a, v)| a.value_text(v)));
        let worst = r.worst_at(axes, rp);
        let members: Vec<String> = rp.members.iter().map(|m| m.to_string()).collect();
        row.extend([
            axis.name.clone(),
            r.spec.combine().to_string(),
            rp.members.len().to_string(),
            members.join(";"),
            opt_csv(Some(rp.value)),
            opt_csv(iv.map(|i| i.lo)),
            opt_csv(iv.map(|i| i.hi)),
            iv.map_or(String::new(), |i| i.method.to_string()),
            opt_csv(iv.map(|_| r.coverage)),
            bool_cell(inf.and_then(|x| x.indistinguishable)),
            inf.and_then(|x| x.worse_by)
                .map_or(String::new(), |w| w.name().to_string()),
            opt_csv(inf.and_then(|x| x.p_value)),
            rp.feasible.to_string(),
            opt_csv(Some(rp.diverged)),
            worst.as_ref().map_or(String::new(), |w| w.1.clone()),
            worst.as_ref().map_or(String::new(), |w| w.0.to_string()),
            rp.arms.to_string(),
        ]);
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// One robust point's entry in best.json.
fn entry(
    axes: &[Axis],
    points: &[Point],
    r: &RobustRanking,
    i: usize,
    inf: Option<&Inference>,
) -> Value {
    let rp = &r.points[i];
    let first = &points[rp.members[0]].values;
    let params: serde_json::Map<String, Value> = (r.spec.others(axes, first).into_iter())
        .map(|(a, v)| (a.name.clone(), a.value_json(v)))
        .collect();
    let axis = r.axis(axes);
    let iv = inf.and_then(|x| x.interval.as_ref());
    let worst = rp
        .worst_at
        .map(|m| (rp.members[m], axis.value_json(axis.values[m])));
    json!({
        "robust_point": i,
        "params": params,
        "members": rp.members.len(),
        "member_points": rp.members,
        "member_values": rp.member_values.iter().map(|v| num_json(Some(*v))).collect::<Vec<_>>(),
        "objective_value": num_json(Some(rp.value)),
        "objective_ci95": iv.map(|i| json!([num_json(Some(i.lo)), num_json(Some(i.hi))])),
        "objective_ci_method": iv.map(|i| i.method),
        "indistinguishable_from_best": inf.and_then(|x| x.indistinguishable),
        "worse_by": inf.and_then(|x| x.worse_by).map(WorseBy::name),
        "paired_p_value": inf.and_then(|x| x.p_value),
        "feasible": rp.feasible,
        "diverged_fraction": rp.diverged,
        "worst_at": worst.as_ref().map(|w| w.1.clone()),
        "worst_point": worst.map(|w| w.0),
        "objective_arms": rp.arms,
    })
}

/// best.json `robust`: the axis and its combination, the rule, the best robust point, the top
/// robust points and every one ≈ the best.
pub fn robust_json(axes: &[Axis], points: &[Point], r: &RobustRanking) -> Value {
    let axis = r.axis(axes);
    let ranking: Vec<Value> = (r.order.iter().take(TOP).enumerate())
        .map(|(pos, &i)| entry(axes, points, r, i, r.inference.rows.get(pos)))
        .collect();
    json!({
        "objective_over": r.spec.given,
        "axis": axis.name,
        "combine": r.spec.combine(),
        "axis_values": axis.values.iter().map(|v| axis.value_json(*v)).collect::<Vec<_>>(),
        "robust_points": r.points.len(),
        "feasible_robust_points": r.points.iter().filter(|p| p.feasible).count(),
        "rule": r.note,
        "ci_coverage_at_least": r.coverage,
        "points_ranking": "`best` and `ranking` at the top level rank the single grid points at the members' trial (as --objective-over single); this ranks their combinations over the axis (every one: robust.csv)",
        "best": r.order.first().map(|&i| entry(axes, points, r, i, r.inference.rows.first())),
        "ranking": ranking,
        "indistinguishable_from_best": r.inference.same_as_best,
        "tie_note": r.tie_text(),
    })
}
