//! The figures of a Monte Carlo study, a run's and a sweep's: convergence bands (trials
//! numbered from 1), histograms of tracking times with the arms that never tracked or diverged
//! as bars of their own (shares of all arms), and the sweep's heatmap and profiles, where a cell
//! or point that is +∞ or infeasible is marked, not coloured as a number, and each carries its
//! shares of arms diverged and never tracked and the arms its value rests on.

use std::fmt::Write as _;
use std::path::Path;

use crate::output::figures::{axis_label, finished_tag, shown_points, tail_panels, Figure};
use crate::output::plot::{self, Heatmap, OutcomeSeries};
use crate::stats::convergence::PointStats;
use crate::stats::objective::Criterion;
use crate::stats::ranking::rank;
use crate::stats::state::PointState;
use crate::stats::trial::TrialStats;
use crate::study::grid::{self, Axis};
use crate::study::points::Point;

/// Options of the heatmap: the summary drawn (with the objective's trials and constraint) and
/// the two axes (indices into the axes).
#[derive(Clone, Debug)]
pub struct HeatmapSpec {
    pub value: Criterion,
    pub x_axis: usize,
    pub y_axis: usize,
}

/// The note of a ranked point: its shares of arms diverged and never tracked (at the trial its
/// row shows) and how many arms the value rests on.
pub fn share_note(c: &Criterion, ps: &PointStats) -> String {
    let k = ps.trials.len();
    match ps.trials.get(c.shown_trial(k)) {
        Some(ts) => format!(
            "div {} · never {}\nn {}",
            diverged_text(c, ps),
            pct(ts.never_fraction()),
            c.arms(ps)
        ),
        None => String::new(),
    }
}

/// What made a point infeasible (`--max-diverged`): the share of its arms diverged by the last
/// trial and that trial (from 1); `None` for a feasible point.
pub fn infeasible_at(c: &Criterion, ps: &PointStats) -> Option<(f64, usize)> {
    if c.feasible(ps) {
        return None;
    }
    (ps.trials.last()).map(|t| (t.diverged_fraction(), t.trial + 1))
}

/// A ranking row's share of arms diverged: at the trial the row shows, or for an infeasible
/// point the share that made it infeasible, with its trial ("12.5% (t10)"); "–" when undefined.
pub fn diverged_text(c: &Criterion, ps: &PointStats) -> String {
    if let Some((f, t)) = infeasible_at(c, ps) {
        return format!("{} (t{t})", pct(f));
    }
    (ps.trials.get(c.shown_trial(ps.trials.len())))
        .map_or("–".into(), |t| pct(t.diverged_fraction()))
}

/// A share as a percentage for labels: "0%", "3.1%", "100%".
pub fn pct(f: f64) -> String {
    format!("{}%", plot::fmt_num(100.0 * f))
}

/// What a ranked point's value is drawn as: the number, or a mark ("infeasible", "∞").
pub fn value_mark(c: &Criterion, ps: &PointStats) -> (Option<f64>, Option<String>) {
    let v = c.value(ps);
    if !c.feasible(ps) {
        (v, Some("infeasible".into()))
    } else if v.is_some_and(|x| x == f64::INFINITY) {
        (v, Some("∞".into()))
    } else {
        (v, None)
    }
}

/// For each of `groups` groups of points (`group(i)`: point `i`'s group, if any), the
/// best-ranked point under `c`: feasible first, then the lowest value (ties as the ranking
/// breaks them).
fn best_in_groups(
    c: &Criterion,
    stats: &[PointStats],
    groups: usize,
    group: impl Fn(usize) -> Option<usize>,
) -> Vec<Option<usize>> {
    let mut best = vec![None; groups];
    for i in rank(c, stats) {
        if let Some(g) = group(i) {
            if best[g].is_none() {
                best[g] = Some(i);
            }
        }
    }
    best
}

/// The heatmap's grid: for each (x, y) the best-ranked point over the other axes, its value
/// (marked "infeasible" or "∞" when it is not a number to colour) and its note.
pub fn heatmap_grid(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    spec: &HeatmapSpec,
) -> Heatmap {
    let xs = &axes[spec.x_axis].values;
    let ys = &axes[spec.y_axis].values;
    let cells: Vec<(usize, usize)> = (0..ys.len())
        .flat_map(|iy| (0..xs.len()).map(move |ix| (ix, iy)))
        .collect();
    let at = |i: usize| {
        let ix = xs
            .iter()
            .position(|v| *v == points[i].values[spec.x_axis])?;
        let iy = ys
            .iter()
            .position(|v| *v == points[i].values[spec.y_axis])?;
        Some(iy * xs.len() + ix)
    };
    let best = best_in_groups(&spec.value, stats, cells.len(), at);
    let mut z = vec![vec![None::<f64>; xs.len()]; ys.len()];
    let mut marks = vec![vec![None::<String>; xs.len()]; ys.len()];
    let mut notes = vec![vec![String::new(); xs.len()]; ys.len()];
    for (&(ix, iy), b) in cells.iter().zip(&best) {
        if let Some(i) = *b {
            let (v, m) = value_mark(&spec.value, &stats[i]);
            z[iy][ix] = v;
            marks[iy][ix] = m;
            notes[iy][ix] = share_note(&spec.value, &stats[i]);
        }
    }
    Heatmap {
        title: format!(
            "{} ({})",
            spec.value.objective.name(),
            spec.value.objective.unit()
        ),
        note: heatmap_note(axes, spec, &z, &marks),
        x_label: axis_label(&axes[spec.x_axis]),
        y_label: axis_label(&axes[spec.y_axis]),
        z_label: format!(
            "{} ({})",
            spec.value.objective.name(),
            spec.value.objective.unit()
        ),
        x_values: xs.clone(),
        y_values: ys.clone(),
        x_ticks: axes[spec.x_axis].labels.clone(),
        y_ticks: axes[spec.y_axis].labels.clone(),
        z,
        marks,
        notes,
    }
}

/// The line under the heatmap's title: where the value is read, what each cell is and what
/// its marks mean.
fn heatmap_note(
    axes: &[Axis],
    spec: &HeatmapSpec,
    z: &[Vec<Option<f64>>],
    marks: &[Vec<Option<String>>],
) -> String {
    let others: Vec<&str> = axes
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != spec.x_axis && *i != spec.y_axis)
        .map(|(_, a)| a.name.as_str())
        .collect();
    let mut note = spec.value.trials_text();
    if !others.is_empty() {
        let _ = write!(
            note,
            "; each cell: the best-ranked point over {}",
            others.join(", ")
        );
    }
    note.push_str("; lower is better");
    if marks.iter().flatten().any(|m| m.is_some()) {
        note.push_str("; hatched: ∞ or infeasible");
    }
    if z.iter().flatten().any(|c| c.is_none()) {
        note.push_str("; grey n/a: no arm");
    }
    note
}

/// What the heatmap's cells and marks mean, for the report.
pub const HEATMAP_KEY: &str = "each cell gives its point's shares of arms diverged (div) and never tracked (never, error above metrics.tol at T) and the arms the value is over (n); a hatched cell is not a number to colour: ∞ (failed arms reach the statistic) or infeasible (more arms diverged than --max-diverged allows)";

/// What the sweep's plots are made of.
pub struct SweepPlots<'a> {
    pub axes: &'a [Axis],
    pub points: &'a [Point],
    pub stats: &'a [PointStats],
    /// Every point's statistics state (the t* of its arms for the histograms).
    pub states: &'a [PointState],
    pub order: &'a [usize],
    pub criterion: &'a Criterion,
    pub heat: Option<&'a HeatmapSpec>,
}

/// Writes the sweep's SVGs into `dir` and returns them in report order.
pub fn write_plots(dir: &Path, d: &SweepPlots) -> anyhow::Result<Vec<Figure>> {
    let shown: Vec<(usize, String)> = shown_points(d.order)
        .into_iter()
        .map(|(i, tag)| (i, shown_label(d, i, tag)))
        .collect();
    let cases: Vec<(String, &[TrialStats])> = shown
        .iter()
        .map(|(i, label)| {
            let label = format!("{label}{}", finished_tag(&d.stats[*i].trials));
            (label, d.stats[*i].trials.as_slice())
        })
        .collect();
    let series: Vec<OutcomeSeries> = shown
        .iter()
        .map(|(i, label)| {
            let trial = d.criterion.shown_trial(d.stats[*i].trials.len());
            outcome_series(label, &d.states[*i], trial)
        })
        .collect();
    let trial = d
        .stats
        .first()
        .map_or(0, |s| d.criterion.shown_trial(s.trials.len()));
    let mut figs = vec![
        convergence_figure(dir, &cases, "best, median-ranked and worst points")?,
        histogram_figure(dir, &series, trial)?,
        profile_figure(dir, d)?,
    ];
    if let Some(spec) = d.heat {
        let hm = heatmap_grid(d.axes, d.points, d.stats, spec);
        plot::heatmap(&dir.join("heatmap.svg"), &hm)?;
        figs.push(Figure {
            file: "heatmap.svg".into(),
            caption: format!(
                "{} over {} × {}; {}; {HEATMAP_KEY}",
                spec.value.objective.name(),
                d.axes[spec.x_axis].name,
                d.axes[spec.y_axis].name,
                hm.note
            ),
        });
    }
    Ok(figs)
}

/// Writes the run's SVGs into `dir` (convergence.svg, hist_t_track.svg at the last trial).
pub fn write_run_plots(
    dir: &Path,
    ps: &PointStats,
    state: &PointState,
) -> anyhow::Result<Vec<Figure>> {
    let label = format!("{} arms", ps.conv.arms);
    let cases = vec![(
        format!("{label}{}", finished_tag(&ps.trials)),
        ps.trials.as_slice(),
    )];
    let last = ps.trials.len().saturating_sub(1);
    let series = vec![outcome_series("run", state, last)];
    Ok(vec![
        convergence_figure(dir, &cases, "the run's arms")?,
        histogram_figure(dir, &series, last)?,
    ])
}

/// The histogram series of some arms at `trial` (0-based): the t* of those that tracked and the
/// counts of those that never tracked or diverged.
pub fn outcome_series(label: &str, state: &PointState, trial: usize) -> OutcomeSeries {
    let (values, never, diverged) = state.outcomes(trial);
    OutcomeSeries {
        label: label.to_string(),
        values,
        never,
        diverged,
    }
}

/// The legend label of a shown point: its role, index and parameters.
fn shown_label(d: &SweepPlots, i: usize, tag: &str) -> String {
    format!(
        "{tag}: #{i} {}",
        grid::point_label(d.axes, &d.points[i].values)
    )
}

/// convergence.svg: the tail error's band over trials of `cases` (described by `what`).
fn convergence_figure(
    dir: &Path,
    cases: &[(String, &[TrialStats])],
    what: &str,
) -> anyhow::Result<Figure> {
    let panels = tail_panels(cases);
    plot::band_plot(
        &dir.join("convergence.svg"),
        "Tail error over trials: median and p5–p95 over the finished arms (not diverged)",
        "trial j (1 = the first)",
        true,
        &panels,
    )?;
    Ok(Figure {
        file: "convergence.svg".into(),
        caption: format!(
            "Convergence: the sup |e| over the tail window per joint, median and p5–p95 band over \
             the finished arms, those not diverged by each trial ({what}; the legend gives the \
             share diverged)"
        ),
    })
}

/// hist_t_track.svg: the tracking times at `trial` (0-based) as shares of all arms, with the
/// arms that never tracked and that diverged as bars of their own.
fn histogram_figure(dir: &Path, series: &[OutcomeSeries], trial: usize) -> anyhow::Result<Figure> {
    plot::histogram_outcomes(
        &dir.join("hist_t_track.svg"),
        &format!("Tracking time in trial {}", trial + 1),
        "tracking time t* (s)",
        series,
        30,
    )?;
    Ok(Figure {
        file: "hist_t_track.svg".into(),
        caption: format!(
            "Histogram of the tracking time t* in trial {} as shares of all arms; the arms that \
             never tracked (error above metrics.tol at T) and those that diverged are bars of \
             their own",
            trial + 1
        ),
    })
}

/// profile.svg: the objective along each axis, the best-ranked point over the other axes.
fn profile_figure(dir: &Path, d: &SweepPlots) -> anyhow::Result<Figure> {
    let c = d.criterion;
    plot::profile(
        &dir.join("profile.svg"),
        &format!(
            "{} ({}) along each axis, best-ranked over the other axes",
            c.objective.name(),
            c.objective.unit()
        ),
        &profile_panels(d.axes, d.points, d.stats, c),
    )?;
    Ok(Figure {
        file: "profile.svg".into(),
        caption: format!(
            "The objective {} {} along each axis: at each value, the best-ranked point over the \
             other axes, with its shares of arms diverged and never tracked and the arms counted \
             (n); ∞ and infeasible points are marked along the top",
            c.objective.name(),
            c.trials_text()
        ),
    })
}

/// profile.svg's panels: per axis, at each of its values the best-ranked point over the other
/// axes: its value, or a mark when it is +∞ or infeasible, with its note.
pub fn profile_panels(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    c: &Criterion,
) -> Vec<plot::ProfilePanel> {
    axes.iter()
        .enumerate()
        .map(|(k, a)| {
            let group = |i: usize| a.values.iter().position(|v| *v == points[i].values[k]);
            let best = best_in_groups(c, stats, a.values.len(), group);
            let pts = a
                .values
                .iter()
                .zip(best)
                .map(|(&x, b)| match b {
                    Some(i) => {
                        let (y, mark) = value_mark(c, &stats[i]);
                        plot::ProfilePoint {
                            x,
                            y,
                            mark,
                            note: share_note(c, &stats[i]),
                        }
                    }
                    None => plot::ProfilePoint {
                        x,
                        ..Default::default()
                    },
                })
                .collect();
            plot::ProfilePanel {
                title: axis_label(a),
                x_label: axis_label(a),
                y_label: format!("{} ({})", c.objective.name(), c.objective.unit()),
                x_ticks: a.labels.clone(),
                points: pts,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shares_read_as_short_percentages() {
        assert_eq!(pct(0.0), "0%");
        assert_eq!(pct(0.031), "3.1%");
        assert_eq!(pct(0.5), "50%");
        assert_eq!(pct(1.0), "100%");
        assert_eq!(pct(1.0 / 3.0), "33.3%");
    }
}
