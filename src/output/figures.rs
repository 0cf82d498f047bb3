//! Statistics turned into plot data, and the sweep's figures: convergence bands of the chosen
//! points, histograms of their tracking times, a heatmap of a summary over two axes, profiles;
//! and the trace's panels.

use std::fmt::Write as _;
use std::path::Path;

use crate::output::plot::{self, Band, BandPanel, Heatmap, HistSeries};
use crate::physics::rollout::METRIC_NAMES;
use crate::stats::convergence::PointStats;
use crate::stats::objective::Objective;
use crate::stats::summary::Summary;
use crate::stats::trial::{t_track_values, TrialStats};
use crate::study::grid::{self, Axis};
use crate::study::runner::ArmRecord;
use crate::study::sweep::Point;

/// The median and p5–p95 band of metric column `metric` (an index into [`METRIC_NAMES`]) over
/// trials, labelled `label`.
pub fn metric_band(label: &str, trials: &[TrialStats], metric: usize) -> Band {
    let get = |f: fn(&Summary) -> Option<f64>| -> Vec<f64> {
        trials
            .iter()
            .map(|t| f(&t.metrics[metric]).unwrap_or(f64::NAN))
            .collect()
    };
    Band {
        label: label.to_string(),
        x: trials.iter().map(|t| t.trial as f64).collect(),
        lo: get(|s| s.p5),
        mid: get(|s| s.p50),
        hi: get(|s| s.p95),
    }
}

/// Per joint, a panel of the tail sup |e| (rad) over trials with one band per case (label,
/// per-trial stats): the convergence plot of any number of overlaid cases.
pub fn tail_panels(cases: &[(String, &[TrialStats])]) -> Vec<BandPanel> {
    (1..=2)
        .map(|j| {
            let col = METRIC_NAMES
                .iter()
                .position(|m| *m == format!("tail{j}"))
                .expect("tail metric");
            BandPanel {
                title: format!("joint {j}"),
                y_label: format!("tail sup |e{j}| (rad)"),
                bands: cases.iter().map(|(l, t)| metric_band(l, t, col)).collect(),
            }
        })
        .collect()
}

/// Which points the convergence plot and the histogram show: the best, the median-ranked and
/// the worst (all of them when there are three or fewer).
pub fn shown_points(order: &[usize]) -> Vec<(usize, &'static str)> {
    match order.len() {
        0 => vec![],
        1 => vec![(order[0], "best")],
        2 => vec![(order[0], "best"), (order[1], "worst")],
        n => vec![
            (order[0], "best"),
            (order[n / 2], "median-ranked"),
            (order[n - 1], "worst"),
        ],
    }
}

/// Options of the heatmap: the summary drawn and the two axes (indices into the axes).
#[derive(Clone, Debug)]
pub struct HeatmapSpec {
    pub value: Objective,
    pub x_axis: usize,
    pub y_axis: usize,
}

/// The heatmap's grid: for each (x, y) the best (lowest) value over the other axes.
pub fn heatmap_grid(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    spec: &HeatmapSpec,
) -> Heatmap {
    let xs = &axes[spec.x_axis].values;
    let ys = &axes[spec.y_axis].values;
    let mut z = vec![vec![None::<f64>; xs.len()]; ys.len()];
    for (p, ps) in points.iter().zip(stats) {
        let ix = xs.iter().position(|v| *v == p.values[spec.x_axis]);
        let iy = ys.iter().position(|v| *v == p.values[spec.y_axis]);
        if let (Some(ix), Some(iy), Some(v)) = (ix, iy, spec.value.value(ps)) {
            if v.is_finite() {
                let c = &mut z[iy][ix];
                *c = Some(c.map_or(v, |old: f64| old.min(v)));
            }
        }
    }
    let others: Vec<&str> = axes
        .iter()
        .enumerate()
        .filter(|(i, _)| *i != spec.x_axis && *i != spec.y_axis)
        .map(|(_, a)| a.name.as_str())
        .collect();
    let note = if others.is_empty() {
        "at the last trial; lower is better".to_string()
    } else {
        format!(
            "at the last trial; each cell: the best (lowest) value over {}; lower is better",
            others.join(", ")
        )
    };
    let note = if z.iter().flatten().any(|c| c.is_none()) {
        format!("{note}; grey n/a: undefined (every arm diverged)")
    } else {
        note
    };
    Heatmap {
        title: format!("{} ({})", spec.value.name(), spec.value.unit()),
        note,
        x_label: axis_label(&axes[spec.x_axis]),
        y_label: axis_label(&axes[spec.y_axis]),
        z_label: format!("{} ({})", spec.value.name(), spec.value.unit()),
        x_values: xs.clone(),
        y_values: ys.clone(),
        z,
    }
}

/// The unit of a config key, for axis labels.
pub fn key_unit(path: &str) -> &'static str {
    match path {
        "law.gamma_p" => "1/s²",
        "law.gamma_d" => "1/s",
        "law.h" | "sim.t_end" | "sim.dt" => "s",
        "metrics.tol" | "metrics.epsilon" | "plant.noise_q" => "rad",
        "plant.noise_qd" => "rad/s",
        p if p.starts_with("arm.m") || p.starts_with("nominal.m") => "kg",
        p if p.starts_with("arm.i") || p.starts_with("nominal.i") => "kg·m²",
        p if p.starts_with("arm.l") || p.starts_with("nominal.l") => "m",
        "arm.g" | "nominal.g" => "m/s²",
        "trajectory.amplitude" | "trajectory.phase" | "trajectory.offset" => "rad",
        "trajectory.omega" | "plant.disturbance.omega" => "rad/s",
        "plant.disturbance.constant" | "plant.disturbance.amplitude" | "controller.ua_hat" => "N·m",
        _ => "",
    }
}

/// An axis's label: its name, the keys it sets and their unit.
pub fn axis_label(a: &Axis) -> String {
    let keys: Vec<String> = a.targets.iter().map(|t| t.display()).collect();
    let units: Vec<&str> = a
        .targets
        .iter()
        .map(|t| key_unit(&t.path))
        .filter(|u| !u.is_empty())
        .collect();
    let mut s = if keys.len() == 1 && keys[0] == a.name {
        a.name.clone()
    } else {
        format!("{} ({})", a.name, keys.join(", "))
    };
    if let Some(u) = units.first() {
        if units.iter().all(|x| x == u) {
            let _ = write!(s, " [{u}]");
        } else {
            let _ = write!(s, " [{}]", units.join(", "));
        }
    }
    s
}

/// A file written by [`write_plots`], for the report.
#[derive(Clone, Debug)]
pub struct Figure {
    pub file: String,
    pub caption: String,
}

/// Writes the sweep's SVGs into `dir` and returns them in report order.
pub fn write_plots(
    dir: &Path,
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    records: &[Vec<ArmRecord>],
    order: &[usize],
    objective: &Objective,
    heat: Option<&HeatmapSpec>,
) -> anyhow::Result<Vec<Figure>> {
    let shown: Vec<(usize, String)> = shown_points(order)
        .into_iter()
        .map(|(i, tag)| (i, shown_label(axes, points, stats, i, tag)))
        .collect();
    let mut figs = vec![
        convergence_figure(dir, stats, &shown)?,
        histogram_figure(dir, stats, records, &shown)?,
        profile_figure(dir, axes, points, stats, objective)?,
    ];
    if let Some(spec) = heat {
        let hm = heatmap_grid(axes, points, stats, spec);
        plot::heatmap(&dir.join("heatmap.svg"), &hm)?;
        figs.push(Figure {
            file: "heatmap.svg".into(),
            caption: format!(
                "{} over {} × {}; {}",
                spec.value.name(),
                axes[spec.x_axis].name,
                axes[spec.y_axis].name,
                hm.note
            ),
        });
    }
    Ok(figs)
}

/// The legend label of a shown point: its role, index and parameters.
fn shown_label(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    i: usize,
    tag: &str,
) -> String {
    let all_diverged = stats[i].trials.last().is_some_and(|t| t.diverged == t.arms);
    format!(
        "{tag}: #{i} {}{}",
        grid::point_label(axes, &points[i].values),
        if all_diverged { " (all diverged)" } else { "" }
    )
}

/// convergence.svg: the tail error's band over trials of the shown points.
fn convergence_figure(
    dir: &Path,
    stats: &[PointStats],
    shown: &[(usize, String)],
) -> anyhow::Result<Figure> {
    let cases: Vec<(String, &[TrialStats])> = shown
        .iter()
        .map(|(i, label)| (label.clone(), stats[*i].trials.as_slice()))
        .collect();
    let panels = tail_panels(&cases);
    plot::band_plot(
        &dir.join("convergence.svg"),
        "Tail error over trials: median and p5–p95 over arms",
        "trial j",
        true,
        &panels,
    )?;
    Ok(Figure {
        file: "convergence.svg".into(),
        caption: "Convergence: the sup |e| over the tail window per joint, median and p5–p95 band \
                  over each point's non-diverged arms (best, median-ranked and worst points)"
            .into(),
    })
}

/// hist_t_track.svg: the shown points' tracking times at the last trial.
fn histogram_figure(
    dir: &Path,
    stats: &[PointStats],
    records: &[Vec<ArmRecord>],
    shown: &[(usize, String)],
) -> anyhow::Result<Figure> {
    let hist: Vec<HistSeries> = shown
        .iter()
        .map(|(i, label)| HistSeries {
            label: label.clone(),
            values: t_track_values(&records[*i], stats[*i].trials.len().saturating_sub(1)),
        })
        .collect();
    plot::histogram(
        &dir.join("hist_t_track.svg"),
        "Tracking time at the last trial",
        "tracking time t* (s)",
        &hist,
        30,
    )?;
    Ok(Figure {
        file: "hist_t_track.svg".into(),
        caption: "Histogram of the tracking time t* at the last trial (non-diverged arms)".into(),
    })
}

/// profile.svg: the objective along each axis, best over the other axes.
fn profile_figure(
    dir: &Path,
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    objective: &Objective,
) -> anyhow::Result<Figure> {
    plot::lines(
        &dir.join("profile.svg"),
        &format!(
            "{} ({}) along each axis, best over the other axes",
            objective.name(),
            objective.unit()
        ),
        &profile_panels(axes, points, stats, objective),
    )?;
    Ok(Figure {
        file: "profile.svg".into(),
        caption: format!(
            "The objective {} at the last trial along each axis: at each value, the best (lowest) over the other axes",
            objective.name()
        ),
    })
}

/// The trials a trace plot shows: all when there are at most four, else the first two, the
/// middle one and the last.
pub fn traced_trials(k: u32) -> Vec<u32> {
    if k <= 4 {
        (0..k).collect()
    } else {
        vec![0, 1, k / 2, k - 1]
    }
}

/// trace.svg's panels: per joint, q over time in the chosen trials and q_d dashed (the form of
/// the paper's Figs. 5–8).
pub fn trace_panels(tr: &crate::study::trace::Trace, trials: &[u32]) -> Vec<plot::LinePanel> {
    (0..2)
        .map(|j| {
            let mut lines: Vec<plot::Line> = trials
                .iter()
                .enumerate()
                .map(|(c, &k)| {
                    let (x, y): (Vec<f64>, Vec<f64>) = tr
                        .samples
                        .iter()
                        .filter(|s| s.trial == k)
                        .map(|s| (s.row.t, s.row.x[j]))
                        .unzip();
                    let diverged = tr
                        .outcomes
                        .get(k as usize)
                        .is_some_and(|o| o.metrics().is_none());
                    plot::Line {
                        label: format!(
                            "q{} trial {}{}",
                            j + 1,
                            k + 1,
                            if diverged { " (diverged)" } else { "" }
                        ),
                        x,
                        y,
                        dashed: false,
                        colour: c,
                    }
                })
                .collect();
            let (x, y): (Vec<f64>, Vec<f64>) = tr
                .samples
                .iter()
                .filter(|s| s.trial == trials.first().copied().unwrap_or(0))
                .map(|s| (s.row.t, s.row.yd[j]))
                .unzip();
            lines.push(plot::Line {
                label: format!("q{}d (desired)", j + 1),
                x,
                y,
                dashed: true,
                colour: 7,
            });
            plot::LinePanel {
                title: format!("joint {}", j + 1),
                x_label: "time t (s)".into(),
                y_label: format!("q{} (rad)", j + 1),
                lines,
            }
        })
        .collect()
}

/// trace.svg's error panels, drawn on a log scale: per joint, the true |e| = |y_d − q| over time
/// in the chosen trials (0-based indices; labelled from 1).
pub fn trace_error_panels(tr: &crate::study::trace::Trace, trials: &[u32]) -> Vec<plot::LinePanel> {
    (0..2)
        .map(|j| plot::LinePanel {
            title: format!("joint {}: tracking error, log scale", j + 1),
            x_label: "time t (s)".into(),
            y_label: format!("|e{}| (rad)", j + 1),
            lines: trials
                .iter()
                .enumerate()
                .map(|(c, &k)| {
                    let (x, y): (Vec<f64>, Vec<f64>) = tr
                        .samples
                        .iter()
                        .filter(|s| s.trial == k)
                        .map(|s| (s.row.t, s.row.e[j].abs()))
                        .unzip();
                    plot::Line {
                        label: format!("|e{}| trial {}", j + 1, k + 1),
                        x,
                        y,
                        dashed: false,
                        colour: c,
                    }
                })
                .collect(),
        })
        .collect()
}

/// Writes trace.svg: per joint q beside q_d ([`trace_panels`]), then per joint |e| on a log
/// scale ([`trace_error_panels`]), in the trials [`traced_trials`] picks.
pub fn write_trace_svg(path: &Path, tr: &crate::study::trace::Trace, k: u32) -> anyhow::Result<()> {
    let shown = traced_trials(k);
    let mut panels = trace_panels(tr, &shown);
    panels.extend(trace_error_panels(tr, &shown));
    plot::lines_log(
        path,
        "Joint angles q and desired q_d, and the tracking error |e|, over time",
        &panels,
        &[false, false, true, true],
    )
}

/// profile.svg's panels: per axis, the objective at each of its values, the best (lowest) over
/// the other axes.
pub fn profile_panels(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    objective: &Objective,
) -> Vec<plot::LinePanel> {
    axes.iter()
        .enumerate()
        .map(|(k, a)| {
            let y: Vec<f64> = a
                .values
                .iter()
                .map(|v| {
                    points
                        .iter()
                        .zip(stats)
                        .filter(|(p, _)| p.values[k] == *v)
                        .filter_map(|(_, s)| objective.value(s))
                        .filter(|x| x.is_finite())
                        .fold(f64::NAN, f64::min)
                })
                .collect();
            plot::LinePanel {
                title: axis_label(a),
                x_label: axis_label(a),
                y_label: format!("{} ({})", objective.name(), objective.unit()),
                lines: vec![plot::Line {
                    label: "best over the other axes".into(),
                    x: a.values.clone(),
                    y,
                    dashed: false,
                    colour: 0,
                }],
            }
        })
        .collect()
}
