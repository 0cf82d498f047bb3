//! The reproduction's figures (Figs. 3–8 under every reading, the readings compared, the control
//! period's effect). The tracking time t* is over every arm, an arm that never tracked or
//! diverged counted as t* = +∞ (marked along the top where a statistic turns +∞; the histograms
//! give those arms bars of their own); the tail error, which a diverged arm has none of, is over
//! the finished arms, and the legend says so with the share diverged.

use std::path::Path;

use crate::output::figures::{finished_tag, metric_band, t_track_band};
use crate::output::plot::{self, Band, BandPanel, Line, LinePanel, OutcomeSeries};
use crate::physics::law::{LawKind, Pulse};
use crate::physics::metric::{TAIL1, TAIL2};
use crate::setup::cases::{kebab, Reading, Variant, TRIAL_K10, TRIAL_K5};
use crate::stats::claims::{dt_cases, typical_arm, CaseResult};
use crate::stats::trial::t_track_outcomes;
use crate::study::cases::typical_series;

/// A per-trial band (p5, median, p95) of metric `metric` over the finished arms (not
/// diverged), trials counted from 1; the label says so and gives the share diverged.
fn finished_band(r: &CaseResult, metric: usize, label: &str) -> Band {
    let label = format!("{label}{}", finished_tag(&r.stats));
    let mut b = metric_band(&label, &r.stats, metric);
    b.x.iter_mut().for_each(|x| *x += 1.0);
    b
}

/// A per-trial band (p5, median, p95) of the tracking time over every arm (never tracked or
/// diverged: +∞), trials counted from 1.
fn t_band(r: &CaseResult, label: &str) -> Band {
    let mut b = t_track_band(label, &r.stats);
    b.x.iter_mut().for_each(|x| *x += 1.0);
    b
}

/// The median tracking time per trial over every arm, as a band without its p5-p95 range.
fn median_line(r: &CaseResult, label: &str) -> Band {
    let mut b = t_band(r, label);
    b.lo = vec![f64::NAN; b.x.len()];
    b.hi = vec![f64::NAN; b.x.len()];
    b
}

/// The y label of the t* figures: the unit, and what an arm that never tracked or diverged
/// counts as.
const T_LABEL: &str = "tracking time t* (s; failed arm: t* = +∞)";

/// The x-axis label of per-trial plots.
const TRIAL_AXIS: &str = "trial (1 = the first, from v = 0)";

/// A plot written for the report: (title, file name).
type Plot = (String, String);

/// The plots of the literal reading; returns (title, file name) pairs for the report.
pub fn write_plots(out: &Path, results: &[CaseResult]) -> anyhow::Result<Vec<Plot>> {
    let lit = Reading::LITERAL.id();
    let find = |id: String| results.iter().find(|r| r.case.id() == id);
    let mut plots = Vec::new();
    let (Some(p), Some(f), Some(d)) = (
        find(format!("proposed-{lit}")),
        find(format!("fixed-{lit}")),
        find(format!("direct-{lit}")),
    ) else {
        return Ok(plots);
    };
    let n = find("none-current".to_string());
    plots.push(error_per_trial(out, p, d)?);
    plots.push(tracking_time_per_trial(out, p, f, n)?);
    for (trial, tag) in [(TRIAL_K5, "5"), (TRIAL_K10, "10")] {
        plots.push(tracking_time_histogram(out, [p, f], n, trial, tag)?);
        // The typical arm: median tracking time of the proposed law in trial 5.
        if let Some(arm) = typical_arm(p, TRIAL_K5) {
            plots.push(typical_arm_plot(out, [p, f], n, arm, trial, tag)?);
        }
    }
    plots.extend(control_period_plot(out, results)?);
    plots.extend(readings_plot(out, results)?);
    Ok(plots)
}

/// Figs. 3-4: the tail error per trial, with (`p`) and without (`d`) the U-model.
fn error_per_trial(out: &Path, p: &CaseResult, d: &CaseResult) -> anyhow::Result<Plot> {
    let panels: Vec<BandPanel> = [TAIL1, TAIL2]
        .into_iter()
        .enumerate()
        .map(|(j, tail)| BandPanel {
            title: format!("joint {}", j + 1),
            y_label: format!("sup |e{}| over the last 5 s (rad)", j + 1),
            bands: vec![
                finished_band(p, tail, "with U-model"),
                finished_band(d, tail, "without U-model (direct torque)"),
            ],
        })
        .collect();
    let file = "fig3-4_error_per_trial.svg";
    plot::band_plot(
        &out.join(file),
        "Displacement error per trial (Figs. 3-4): median and p5-p95 over the finished arms",
        TRIAL_AXIS,
        true,
        &panels,
    )?;
    Ok((
        "Figs. 3-4: displacement error per trial, with and without the U-model".to_string(),
        file.to_string(),
    ))
}

/// Figs. 5-8: tracking time per trial, proposed (`p`) against the fixed window (`f`) and no
/// rectifying term (`n`).
fn tracking_time_per_trial(
    out: &Path,
    p: &CaseResult,
    f: &CaseResult,
    n: Option<&CaseResult>,
) -> anyhow::Result<Plot> {
    let mut bands = vec![
        t_band(p, "proposed (shrinking window)"),
        t_band(f, "fixed window (a = 1)"),
    ];
    if let Some(n) = n {
        bands.push(t_band(n, "no rectifying term"));
    }
    let file = "fig5-8_tracking_time_per_trial.svg";
    plot::band_plot(
        &out.join(file),
        "Tracking time t* per trial: median and p5-p95 over all arms",
        TRIAL_AXIS,
        false,
        &[BandPanel {
            title: "t*: both joints within 0.01 rad from then on".into(),
            y_label: T_LABEL.into(),
            bands,
        }],
    )?;
    Ok((
        "Figs. 5-8: tracking time per trial, proposed law against the comparison laws".to_string(),
        file.to_string(),
    ))
}

/// The tracking time over arms in one trial: proposed and fixed window (`pf`), and no
/// rectifying term (`n`).
fn tracking_time_histogram(
    out: &Path,
    pf: [&CaseResult; 2],
    n: Option<&CaseResult>,
    trial: usize,
    tag: &str,
) -> anyhow::Result<Plot> {
    let [p, f] = pf;
    let mut cases = vec![
        (p, "proposed (shrinking window)"),
        (f, "fixed window (a = 1)"),
    ];
    if let Some(n) = n {
        cases.push((n, "no rectifying term"));
    }
    // Every arm: those that tracked by their t*, those that never tracked or diverged as bars
    // of their own.
    let series: Vec<OutcomeSeries> = cases
        .iter()
        .map(|(r, label)| {
            let (values, never, diverged) = t_track_outcomes(&r.records, trial, r.plan.sim.tol);
            OutcomeSeries {
                label: label.to_string(),
                values,
                never,
                diverged,
            }
        })
        .collect();
    let file = format!("fig5-8_tracking_time_trial{tag}.svg");
    plot::histogram_outcomes(
        &out.join(&file),
        &format!("Tracking time over all arms in trial {tag}"),
        "tracking time t* (s)",
        &series,
        40,
    )?;
    Ok((format!("Tracking time over arms in trial {tag}"), file))
}

/// One arm's q against the desired trajectory in one trial, under each law (the form of
/// Figs. 5-8).
fn typical_arm_plot(
    out: &Path,
    pf: [&CaseResult; 2],
    n: Option<&CaseResult>,
    arm: u64,
    trial: usize,
    tag: &str,
) -> anyhow::Result<Plot> {
    let mut cases = vec![(pf[0], "proposed"), (pf[1], "fixed window")];
    if let Some(n) = n {
        cases.push((n, "no rectifying term"));
    }
    // The first 5 s, where the laws differ; every 10th sample.
    let series: Vec<_> = cases
        .iter()
        .map(|(c, l)| {
            let mut s = typical_series(&c.case, &c.plan, arm, &[trial], 10);
            s.retain(|r| r.2[0] <= 5.0);
            (*l, s)
        })
        .collect();
    let panels: Vec<LinePanel> = (0..2).map(|j| typical_panel(&series, j)).collect();
    let file = format!("fig5-8_typical_arm_trial{tag}.svg");
    plot::lines(
        &out.join(&file),
        &format!("Typical arm ({arm}) in trial {tag}: actual against desired"),
        &panels,
    )?;
    Ok((
        format!("Typical arm in trial {tag} (the form of Figs. 5-8)"),
        file,
    ))
}

/// One law's samples of the typical arm: its label and the rows of [`typical_series`] (the
/// array holds t, q1, q2, y1d, y2d).
type LawSeries<'a> = (&'a str, Vec<(String, usize, [f64; 5])>);

/// Joint `j`'s panel of the typical arm: the desired trajectory dashed, then each law's q.
fn typical_panel(series: &[LawSeries], j: usize) -> LinePanel {
    let mut lines: Vec<Line> = series
        .iter()
        .enumerate()
        .map(|(i, (l, s))| Line {
            label: format!("q{} {l}", j + 1),
            x: s.iter().map(|r| r.2[0]).collect(),
            y: s.iter().map(|r| r.2[1 + j]).collect(),
            dashed: false,
            colour: i + 1,
        })
        .collect();
    if let Some((_, s)) = series.first() {
        lines.insert(
            0,
            Line {
                label: format!("desired y{}d", j + 1),
                x: s.iter().map(|r| r.2[0]).collect(),
                y: s.iter().map(|r| r.2[3 + j]).collect(),
                dashed: true,
                colour: 0,
            },
        );
    }
    LinePanel {
        title: format!("joint {}", j + 1),
        x_label: "t (s)".into(),
        y_label: format!("q{} (rad)", j + 1),
        x_ticks: Vec::new(),
        lines,
    }
}

/// The control period: median tracking time per trial of the literal cases at each period.
fn control_period_plot(out: &Path, results: &[CaseResult]) -> anyhow::Result<Option<Plot>> {
    let cases = dt_cases(results);
    if !cases.iter().any(|r| r.case.dt.is_some()) {
        return Ok(None);
    }
    // One panel per pulse, each line in the same place (and colour) as its sampled twin; the
    // case without a rectifying term (the same under both) in each.
    let sampled: Vec<&CaseResult> = cases
        .iter()
        .copied()
        .filter(|r| r.case.pulse == Pulse::Sampled)
        .collect();
    let panels: Vec<BandPanel> = [Pulse::Sampled, Pulse::Averaged]
        .into_iter()
        .map(|pulse| {
            let bands: Vec<_> = sampled
                .iter()
                .filter_map(|s| twin(&cases, s, pulse))
                .map(|r| {
                    let label = format!("{} at {} ms", r.case.variant.id(), r.plan.sim.dt * 1e3);
                    median_line(r, &label)
                })
                .collect();
            BandPanel {
                title: format!(
                    "median t* over all arms, literal reading, {} pulse",
                    kebab(&pulse)
                ),
                y_label: T_LABEL.into(),
                bands,
            }
        })
        .filter(|p| p.bands.iter().any(|b| !b.label.starts_with("none")))
        .collect();
    let file = "control_period_tracking_time_per_trial.svg";
    plot::band_plot(
        &out.join(file),
        "Tracking time per trial at each control period",
        TRIAL_AXIS,
        false,
        &panels,
    )?;
    Ok(Some((
        "Tracking time per trial at each control period (the paper gives none)".to_string(),
        file.to_string(),
    )))
}

/// The case of `s`'s variant and period under `pulse` (`s` itself without a rectifying term).
fn twin<'a>(cases: &[&'a CaseResult], s: &'a CaseResult, pulse: Pulse) -> Option<&'a CaseResult> {
    if s.case.variant == Variant::NoRectify {
        return Some(s);
    }
    cases.iter().copied().find(|r| {
        r.case.pulse == pulse && r.case.variant == s.case.variant && r.case.dt == s.case.dt
    })
}

/// The readings: the proposed law's median tracking time per trial under each reading.
fn readings_plot(out: &Path, results: &[CaseResult]) -> anyhow::Result<Option<Plot>> {
    let mut bands = Vec::new();
    for reading in Reading::all()
        .into_iter()
        .filter(|r| r.law == LawKind::Current)
    {
        let id = format!("proposed-{}", reading.id());
        if let Some(r) = results.iter().find(|r| r.case.id() == id) {
            bands.push(median_line(r, &reading.id()));
        }
    }
    if bands.len() <= 1 {
        return Ok(None);
    }
    let file = "readings_tracking_time_per_trial.svg";
    plot::band_plot(
        &out.join(file),
        "Proposed law under each reading: median t* over all arms",
        TRIAL_AXIS,
        false,
        &[BandPanel {
            title: "reading: law - reference of X - rectifying term kept or not".into(),
            y_label: T_LABEL.into(),
            bands,
        }],
    )?;
    Ok(Some((
        "The proposed law's tracking time under each reading of eq. 13-15".to_string(),
        file.to_string(),
    )))
}
