//! Statistics turned into plot data: convergence bands (the sweep's and the run's with trials
//! numbered from 1), the points a sweep's plots show, axis labels with units, and the trace's
//! panels. The run's and the sweep's figures are drawn in `study_figures`.

use std::path::Path;

use std::fmt::Write as _;

use crate::output::plot::{self, Band, BandPanel};
use crate::physics::metric::{METRIC_NAMES, T_TRACK};
use crate::stats::summary::Summary;
use crate::stats::trial::TrialStats;
use crate::study::grid::Axis;

/// The median and p5–p95 band over trials of the summary `of` picks from each trial's,
/// labelled `label`.
fn band(label: &str, trials: &[TrialStats], of: impl Fn(&TrialStats) -> Option<&Summary>) -> Band {
    let get = |f: fn(&Summary) -> Option<f64>| -> Vec<f64> {
        (trials.iter())
            .map(|t| of(t).and_then(f).unwrap_or(f64::NAN))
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

/// The median and p5–p95 band of metric column `metric` (an index into [`METRIC_NAMES`]) over
/// trials, labelled `label`.
pub fn metric_band(label: &str, trials: &[TrialStats], metric: usize) -> Band {
    band(label, trials, |t| t.metrics.get(metric))
}

/// The median and p5–p95 band of the tracking time t* (s) over trials over every arm, an arm
/// that never tracked or diverged counted as t* = +∞ (so the band's edge, then its line, turn
/// +∞ as failures reach them, and the plot marks them), labelled `label`.
pub fn t_track_band(label: &str, trials: &[TrialStats]) -> Band {
    band(label, trials, |t| t.all.get(T_TRACK))
}

/// The legend's note for a band over the finished arms only (those not diverged): it says so
/// and gives the share that diverged by the last trial, e.g. " (finished arms only; 9.4%
/// diverged by trial 10)".
pub fn finished_tag(trials: &[TrialStats]) -> String {
    match trials.last() {
        Some(t) if t.arms > 0 && t.diverged == t.arms => {
            format!(
                " (finished arms only: none, all diverged by trial {})",
                t.trial + 1
            )
        }
        Some(t) => format!(
            " (finished arms only; {}% diverged by trial {})",
            plot::fmt_num(100.0 * t.diverged_fraction()),
            t.trial + 1
        ),
        None => String::new(),
    }
}

/// Per joint, a panel of the tail sup |e| (rad) over trials (numbered from 1) with one band per
/// case (label, per-trial stats) over its non-diverged arms: the convergence plot of any number
/// of overlaid cases.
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
                bands: cases
                    .iter()
                    .map(|(l, t)| {
                        let mut b = metric_band(l, t, col);
                        b.x.iter_mut().for_each(|x| *x += 1.0);
                        b
                    })
                    .collect(),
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

/// The trials a trace plot shows: all when there are at most four, else the first two, the
/// middle one and the last.
pub fn traced_trials(k: u32) -> Vec<u32> {
    if k <= 4 {
        (0..k).collect()
    } else {
        vec![0, 1, k / 2, k - 1]
    }
}

/// One trial's samples of a trace as (t, value) series.
fn trial_series(
    tr: &crate::study::trace::Trace,
    trial: u32,
    value: impl Fn(&crate::study::trace::TraceSample) -> f64,
) -> (Vec<f64>, Vec<f64>) {
    tr.samples
        .iter()
        .filter(|s| s.trial == trial)
        .map(|s| (s.row.t, value(s)))
        .unzip()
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
                    let (x, y) = trial_series(tr, k, |s| s.row.x[j]);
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
            let first = trials.first().copied().unwrap_or(0);
            let (x, y) = trial_series(tr, first, |s| s.row.yd[j]);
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
                x_ticks: Vec::new(),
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
            x_ticks: Vec::new(),
            lines: trials
                .iter()
                .enumerate()
                .map(|(c, &k)| {
                    let (x, y) = trial_series(tr, k, |s| s.row.e[j].abs());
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

#[cfg(test)]
mod tests {
    use super::*;

    fn summary(p5: f64, p50: f64, p95: f64) -> Summary {
        Summary {
            count: 1,
            p5: Some(p5),
            p50: Some(p50),
            p95: Some(p95),
            ..Summary::default()
        }
    }

    /// Trial `trial` of 8 arms, `diverged` of them diverged; metric `k` of the finished arms
    /// has percentiles (k, 10k, 100k) · (trial + 1), and t* over every arm is +∞ at p95.
    fn trial(trial: usize, diverged: usize) -> TrialStats {
        let s = (trial + 1) as f64;
        let metrics: Vec<Summary> = (0..METRIC_NAMES.len())
            .map(|k| summary(k as f64 * s, 10.0 * k as f64 * s, 100.0 * k as f64 * s))
            .collect();
        let mut all = vec![Summary::default(); METRIC_NAMES.len()];
        all[T_TRACK] = summary(0.5, 1.0, f64::INFINITY);
        TrialStats {
            trial,
            arms: 8,
            diverged,
            never: 0,
            metrics,
            all: all.clone(),
            finished: all,
        }
    }

    #[test]
    fn a_metric_band_is_its_p5_p50_p95_per_trial_and_nan_where_missing() {
        let mut short = trial(1, 0);
        short.metrics.truncate(4);
        let b = metric_band("case", &[trial(0, 0), short], 4);
        assert_eq!(b.label, "case");
        assert_eq!(b.x, [0.0, 1.0]);
        assert_eq!((b.lo[0], b.mid[0], b.hi[0]), (4.0, 40.0, 400.0));
        assert!(b.lo[1].is_nan() && b.mid[1].is_nan() && b.hi[1].is_nan());
    }

    #[test]
    fn the_t_track_band_is_over_every_arm_with_failures_infinite() {
        let b = t_track_band("t*", &[trial(0, 0), trial(1, 2)]);
        assert_eq!(
            b.mid,
            [1.0, 1.0],
            "from `all`, not the finished arms' metrics (80, 160)"
        );
        assert_eq!(b.hi, [f64::INFINITY; 2]);
    }

    #[test]
    fn tail_panels_show_each_joint_s_tail_error_with_trials_from_one() {
        let a = [trial(0, 0), trial(1, 0)];
        let b = [trial(0, 0)];
        let panels = tail_panels(&[("A".to_string(), &a[..]), ("B".to_string(), &b[..])]);
        assert_eq!(panels.len(), 2);
        assert_eq!(panels[1].title, "joint 2");
        assert_eq!(panels[0].y_label, "tail sup |e1| (rad)");
        let labels: Vec<&str> = panels[0].bands.iter().map(|b| b.label.as_str()).collect();
        assert_eq!(labels, ["A", "B"]);
        assert_eq!(panels[0].bands[0].x, [1.0, 2.0]);
        // tail1 and tail2 are metrics 4 and 5.
        assert_eq!(panels[0].bands[0].mid, [40.0, 80.0]);
        assert_eq!(panels[1].bands[1].mid, [50.0]);
    }

    #[test]
    fn the_finished_arms_note_gives_the_share_diverged_by_the_last_trial() {
        assert_eq!(finished_tag(&[]), "");
        assert_eq!(
            finished_tag(&[trial(0, 0), trial(9, 1)]),
            " (finished arms only; 12.5% diverged by trial 10)"
        );
        assert_eq!(
            finished_tag(&[trial(2, 8)]),
            " (finished arms only: none, all diverged by trial 3)"
        );
    }

    #[test]
    fn shown_points_traced_trials_and_units() {
        assert!(shown_points(&[]).is_empty());
        assert_eq!(shown_points(&[4]), [(4, "best")]);
        assert_eq!(shown_points(&[4, 2]), [(4, "best"), (2, "worst")]);
        assert_eq!(
            shown_points(&[9, 8, 7, 6, 5, 4]),
            [(9, "best"), (6, "median-ranked"), (4, "worst")]
        );
        assert_eq!(traced_trials(0), Vec::<u32>::new());
        assert_eq!(traced_trials(4), [0, 1, 2, 3]);
        assert_eq!(traced_trials(10), [0, 1, 5, 9]);
        assert_eq!(key_unit("law.gamma_p"), "1/s²");
        assert_eq!(key_unit("arm.m2"), "kg");
        assert_eq!(key_unit("nominal.i1"), "kg·m²");
        assert_eq!(key_unit("plant.noise_qd"), "rad/s");
        assert_eq!(key_unit("law.a"), "");
    }
}
