//! The sweep's `report.md`: what was run, the best points and the figures.

use std::fmt::Write as _;

use crate::engine::EngineKind;
use crate::output::figures::Figure;
use crate::output::sweep_files::Inferred;
use crate::output::sweep_robust::RobustRanking;
use crate::output::{plot, study_figures};
use crate::stats::convergence::PointStats;
use crate::stats::objective::{self, Criterion};
use crate::stats::ranking::{Stability, TIES};
use crate::stats::verdict::{Inference, WorseBy};
use crate::study::edge;
use crate::study::grid::Axis;
use crate::study::points::{points_at, Point};

/// What report.md says about the run.
pub struct ReportInfo<'a> {
    pub backend: EngineKind,
    pub engine: &'a str,
    pub seed: u64,
    pub arms_per_point: u64,
    pub trials: u32,
    pub config_toml: &'a str,
    pub argv: &'a [String],
}

/// What report.md ranks and shows.
pub struct ReportData<'a> {
    pub axes: &'a [Axis],
    pub points: &'a [Point],
    pub stats: &'a [PointStats],
    pub criterion: &'a Criterion,
    pub order: &'a [usize],
    pub stability: Option<&'a Stability>,
    pub figs: &'a [Figure],
    /// The top rows' intervals and paired comparisons (their count is the table's length).
    pub inferred: &'a Inferred,
    /// The robust ranking (`--objective-over worst:AXIS` or `mean:AXIS`).
    pub robust: Option<&'a RobustRanking>,
}

/// A 95% interval for the report: "[lo, hi]", or "n/a" when unavailable.
pub fn ci_text(i: Option<&Inference>) -> String {
    match i.and_then(|x| x.interval.as_ref()) {
        Some(iv) => format!("[{}, {}]", f3(Some(iv.lo)), f3(Some(iv.hi))),
        None => "n/a".into(),
    }
}

/// Whether a row is indistinguishable from the best: "≈", "", or "n/a".
pub fn same_text(i: Option<&Inference>) -> &'static str {
    match i.and_then(|x| x.indistinguishable) {
        Some(true) => "≈",
        Some(false) => "",
        None => "n/a",
    }
}

/// Why a row is distinguishably worse than the best, for the report: "" when it is not.
pub fn worse_text(i: Option<&Inference>) -> &'static str {
    match i.and_then(|x| x.worse_by) {
        Some(WorseBy::Infeasible) => "infeasible",
        Some(WorseBy::Infinite) => "+∞ objective",
        Some(WorseBy::Interval) => "interval above",
        Some(WorseBy::Paired) => "paired test",
        None => "",
    }
}

/// A value for the report: "–" undefined, "∞" infinite, else three significant digits.
fn f3(x: Option<f64>) -> String {
    match x {
        Some(v) if v == f64::INFINITY => "∞".into(),
        Some(v) if v.is_finite() => plot::fmt_num(v),
        _ => "–".into(),
    }
}

/// report.md.
// layout: report template
pub fn report_md(info: &ReportInfo, d: &ReportData) -> String {
    let c = d.criterion;
    let mut s = String::new();
    let _ = writeln!(s, "# ilcsweep sweep report\n");
    let _ = writeln!(s, "Command: `{}`\n", info.argv.join(" "));
    let _ = writeln!(
        s,
        "- grid: {} points × {} arms per point × {} trials (numbered from 1); seed {} (arm i of every point draws the same initial states, plant and noise)",
        d.points.len(),
        info.arms_per_point,
        info.trials,
        info.seed
    );
    let _ = writeln!(s, "- backend: {} ({})", info.backend, info.engine);
    let _ = writeln!(
        s,
        "- engine time and throughput: manifest.json `timings` (this report is the same for an uninterrupted, a resumed and a merged sweep)"
    );
    let _ = writeln!(s, "- axes:");
    for a in d.axes {
        let keys: Vec<String> = a.targets.iter().map(|t| t.display()).collect();
        let vals: Vec<String> = a.values.iter().map(|v| axis_text(a, *v)).collect();
        let _ = writeln!(
            s,
            "  - `{}` → {}: {}",
            a.name,
            keys.iter()
                .map(|k| format!("`{k}`"))
                .collect::<Vec<_>>()
                .join(", "),
            vals.join(", ")
        );
    }
    if let Some(r) = d.robust {
        robust_md(&mut s, d, r);
    }
    let feasible = d.stats.iter().filter(|p| c.feasible(p)).count();
    let _ = writeln!(
        s,
        "\n## Best points\n\nObjective `{}` ({}, minimised) {}, {} (column `{}`); ties {}.{}\n",
        c.objective.name(),
        c.objective.unit(),
        c.trials_text(),
        c.basis_text(),
        c.column(),
        TIES,
        match c.max_diverged {
            Some(f) => format!(" {feasible} of {} points are feasible (at most a share {f} of their arms diverged by the last trial).", d.points.len()),
            None => String::new(),
        }
    );
    if let Some(t) = &d.inferred.tie {
        let _ = writeln!(s, "**Note: {t}.**\n");
    }
    let mut head = String::from("| rank | point |");
    let mut rule = String::from("|---:|---:|");
    for a in d.axes {
        let _ = write!(head, " {} |", a.name);
        rule.push_str("---:|");
    }
    head.push_str(" objective | 95% interval | ≈ best | worse by | n | diverged | never | t* p50 (s) | t* p95 (s) | tail p95 (rad) | converged | itc p50 | ratio p50 (from trial 3) | ρ eq. 16 | ρ U-model |");
    rule.push_str("---:|---:|:---:|:---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let _ = writeln!(s, "{head}\n{rule}");
    for (rank, &i) in d.order.iter().take(d.inferred.rows.len()).enumerate() {
        let inf = d.inferred.rows.get(rank);
        let ps = &d.stats[i];
        let ts = ps.trials.get(c.shown_trial(ps.trials.len()));
        let st =
            |stat: &str, m: &str| ts.and_then(|t| objective::metric_stat(t, c.basis(), stat, m));
        let mut row = format!("| {} | {} |", rank + 1, i);
        for (a, v) in d.axes.iter().zip(&d.points[i].values) {
            let _ = write!(row, " {} |", axis_text(a, *v));
        }
        let value = match study_figures::value_mark(c, ps) {
            (v, Some(m)) if m != "∞" => format!("{m} ({})", f3(v)),
            (v, _) => f3(v),
        };
        let _ = write!(
            row,
            " {} | {} | {} | {} | {} | {} | {} | {} | {} | {} | {}/{} | {} | {} | {} | {} |",
            value,
            ci_text(inf),
            same_text(inf),
            worse_text(inf),
            c.arms(ps),
            study_figures::diverged_text(c, ps),
            ts.map_or("–".into(), |t| study_figures::pct(t.never_fraction())),
            f3(st("p50", "t_track")),
            f3(st("p95", "t_track")),
            f3(st("p95", "tail")),
            ps.conv.converged,
            ps.conv.arms,
            f3(ps.conv.itc.p50),
            f3(ps.conv.ratio_gm_from3.p50),
            plot::fmt_num(ps.conv.rho_eq16),
            plot::fmt_num(ps.conv.rho_u_model),
        );
        let _ = writeln!(s, "{row}");
    }
    if let Some(&best) = d.order.first() {
        let p = &d.points[best];
        // Advice only where the configuration accepts the value beyond the edge.
        let accepts = |k: usize, v: f64| {
            let mut values = p.values.clone();
            values[k] = v;
            points_at(&p.plan.config, d.axes, vec![values], p.plan.arms).is_ok()
        };
        let notes = edge::edge_notes(d.axes, &p.values, accepts);
        if !notes.is_empty() {
            let _ = writeln!(
                s,
                "\nThe best point (#{best}) lies on the edge of the grid: {}. The optimum may lie outside it.",
                notes.join("; ")
            );
        }
    }
    let _ = writeln!(
        s,
        "\n`n`: arms the objective is over; `diverged`, `never`: shares of all arms that diverged or never tracked (error above metrics.tol at T), \
         at {} (an infeasible point's `diverged` is the share that made it infeasible, at the trial `(tN)`); t* and tail over the same arms as the objective (∞: a failed arm reaches the statistic). \
         `converged`: arms whose tail error stays below ε = metrics.epsilon from some trial on, of all arms; \
         `itc p50`: median iterations to converge (learning iterations before the first trial from which the tail error stays below ε; never = ∞); \
         `ratio p50`: median over arms of the geometric mean of the per-trial contraction ratios e_j / e_(j−1) of the tail error from trial 3 on (the first drop left out; with it: convergence.csv `ratio_gm_*`). \
         `95% interval`, `≈ best` (≈: {}; n/a: unavailable), `worse by` (the rule that made a point distinguishably worse): {}. \
         Every point: points.csv; per trial: summary.csv; convergence: convergence.csv.\n",
        match c.over {
            objective::Over::Single => "the objective's trial".to_string(),
            _ => "the last trial".to_string(),
        },
        if d.inferred.paired {
            "not distinguishably worse than the best on the same arms"
        } else {
            "not infeasible, +∞ or with an interval wholly above the best's (sketched statistics: no paired test)"
        },
        d.inferred.note
    );
    stability_md(&mut s, d);
    let _ = writeln!(s, "## Plots\n");
    for f in d.figs {
        let _ = writeln!(s, "![{}]({})\n\n{}\n", f.file, f.file, f.caption);
    }
    let _ = writeln!(
        s,
        "## Configuration (before the grid)\n\n```toml\n{}```",
        info.config_toml
    );
    s
}

/// The section on the robust ranking: its rule and its ten best robust points.
// layout: report template
fn robust_md(s: &mut String, d: &ReportData, r: &RobustRanking) {
    let c = d.criterion;
    let axis = r.axis(d.axes);
    let others: Vec<&Axis> = (d.axes.iter().enumerate())
        .filter(|(k, _)| *k != r.spec.axis)
        .map(|(_, a)| a)
        .collect();
    let values: Vec<String> = axis.values.iter().map(|v| axis_text(axis, *v)).collect();
    let feasible = r.points.iter().filter(|p| p.feasible).count();
    let _ = writeln!(
        s,
        "\n## Robust ranking: {} over `{}` (`--objective-over {}`)\n\n{} robust points, one per combination of {}, each over the {} values of `{}` ({}): objective `{}` ({}, minimised) {}, {} (column `{}`), {} over them.{}\n\nRule: {}.\n",
        r.spec.combine(),
        axis.name,
        r.spec.given,
        r.points.len(),
        others.iter().map(|a| format!("`{}`", a.name)).collect::<Vec<_>>().join(", "),
        values.len(),
        axis.name,
        values.join(", "),
        c.objective.name(),
        c.objective.unit(),
        c.trials_text(),
        c.basis_text(),
        c.column(),
        r.spec.combine(),
        match c.max_diverged {
            Some(f) => format!(" {feasible} of {} robust points are feasible ({} share of their members' arms diverged by the last trial at most {f}).", r.points.len(), r.spec.combine()),
            None => String::new(),
        },
        r.note
    );
    if let Some(t) = r.tie_text() {
        let _ = writeln!(s, "**Note: {t}.**\n");
    }
    let mut head = String::from("| rank | robust point |");
    let mut rule = String::from("|---:|---:|");
    for a in &others {
        let _ = write!(head, " {} |", a.name);
        rule.push_str("---:|");
    }
    let at = if r.spec.over == objective::Over::Worst {
        format!(" worst at `{}` (point) |", axis.name)
    } else {
        String::new()
    };
    let _ = writeln!(
        s,
        "{head} {} | {} | ≈ best | worse by |{at} n | diverged | members |\n{rule}---:|---:|:---:|:---:|{}---:|---:|---|",
        r.spec.combine(),
        r.interval_label(),
        if at.is_empty() { "" } else { "---:|" }
    );
    for (pos, &i) in r
        .order
        .iter()
        .take(crate::output::sweep_robust::TOP)
        .enumerate()
    {
        let rp = &r.points[i];
        let inf = r.inference.rows.get(pos);
        let first = &d.points[rp.members[0]].values;
        let mut row = format!("| {} | {} |", pos + 1, i);
        for (a, v) in r.spec.others(d.axes, first) {
            let _ = write!(row, " {} |", axis_text(a, v));
        }
        let value = if rp.feasible {
            f3(Some(rp.value))
        } else {
            format!("infeasible ({})", f3(Some(rp.value)))
        };
        let worst = match rp.worst_at {
            Some(m) => format!(
                " {} (#{}) |",
                axis_text(axis, axis.values[m]),
                rp.members[m]
            ),
            None => String::new(),
        };
        let members: Vec<String> = rp.members.iter().map(|m| format!("#{m}")).collect();
        let _ = writeln!(
            s,
            "{row} {value} | {} | {} | {} |{worst} {} | {} | {} |",
            ci_text(inf),
            same_text(inf),
            worse_text(inf),
            rp.arms,
            study_figures::pct(rp.diverged),
            members.join(" ")
        );
    }
    let _ = writeln!(
        s,
        "\n`n`: the fewest arms a member's value rests on; `diverged`: the {} of the members' shares of arms diverged by the last trial; `members`: the points combined (numbered as in points.csv). \
         ≈: {}. Every robust point: robust.csv; best.json `robust`. The points' ranking below ranks the single grid points at the same trial.",
        r.spec.combine(),
        if r.paired {
            "not distinguishably worse than the best robust point on the same arms"
        } else {
            "not infeasible, +∞ or with an interval wholly above the best's (sketched statistics: no paired test)"
        }
    );
}

/// The section on how stable the ranking is across trials.
// layout: report template
fn stability_md(s: &mut String, d: &ReportData) {
    let _ = writeln!(s, "## Stability of the ranking across trials\n");
    let Some(st) = d.stability else {
        let _ = writeln!(
            s,
            "The objective `{}` is not per trial: nothing to compare.\n",
            d.criterion.objective.name()
        );
        return;
    };
    let best = d.order[0];
    let _ = writeln!(
        s,
        "Each trial ranked alone (the same objective and constraint at that trial only), against the ranking above: \
         the rank there of the best point above (#{best}), the point ranked first there, how many of the top {} above are in its top {}, \
         and Kendall's τ between the two rankings of all {} points (1: the same order).\n",
        st.top,
        st.top,
        d.points.len()
    );
    let _ = writeln!(
        s,
        "| trial | rank of #{best} | first there | top-{} overlap | Kendall τ |",
        st.top
    );
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|");
    for t in &st.trials {
        let _ = writeln!(
            s,
            "| {} | {} | #{} | {}/{} | {} |",
            t.trial + 1,
            t.best_rank,
            t.leader,
            t.overlap,
            st.top.min(d.points.len()),
            t.tau.map_or("–".into(), |x| format!("{x:.3}"))
        );
    }
    let _ = writeln!(s);
}

/// An axis value in the report: a categorical axis's word, else the number, short.
fn axis_text(a: &crate::study::grid::Axis, v: f64) -> String {
    if a.is_categorical() {
        a.value_text(v)
    } else {
        plot::fmt_num(v)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::stats::interval::Interval;

    fn inference(iv: Option<(f64, f64)>, same: Option<bool>, worse: Option<WorseBy>) -> Inference {
        Inference {
            interval: iv.map(|(lo, hi)| Interval {
                lo,
                hi,
                method: "order-statistic",
            }),
            p_value: None,
            indistinguishable: same,
            worse_by: worse,
        }
    }

    #[test]
    fn intervals_and_verdicts_read_as_the_table_writes_them() {
        assert_eq!(ci_text(None), "n/a");
        assert_eq!(ci_text(Some(&inference(None, None, None))), "n/a");
        let i = inference(Some((0.012345, 123_456.0)), Some(true), None);
        assert_eq!(ci_text(Some(&i)), "[0.0123, 1.23e5]");
        let i = inference(Some((1.5, f64::INFINITY)), Some(false), None);
        assert_eq!(ci_text(Some(&i)), "[1.5, ∞]");
        assert_eq!(same_text(Some(&inference(None, Some(true), None))), "≈");
        assert_eq!(same_text(Some(&inference(None, Some(false), None))), "");
        assert_eq!(same_text(None), "n/a");
        for (w, text) in [
            (WorseBy::Infeasible, "infeasible"),
            (WorseBy::Infinite, "+∞ objective"),
            (WorseBy::Interval, "interval above"),
            (WorseBy::Paired, "paired test"),
        ] {
            assert_eq!(
                worse_text(Some(&inference(None, Some(false), Some(w)))),
                text
            );
        }
        assert_eq!(worse_text(None), "");
    }

    #[test]
    fn report_values_have_three_digits_and_mark_what_is_no_number() {
        assert_eq!(f3(Some(4.56789)), "4.57");
        assert_eq!(f3(Some(0.000_123_4)), "1.23e-4");
        assert_eq!(f3(Some(250.0)), "250");
        assert_eq!(f3(Some(f64::INFINITY)), "∞");
        assert_eq!(f3(Some(f64::NEG_INFINITY)), "–");
        assert_eq!(f3(Some(f64::NAN)), "–");
        assert_eq!(f3(None), "–");
    }
}
