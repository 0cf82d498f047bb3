//! Histograms: every [`HistSeries`] binned over the same bins, as the percentage of its values
//! per bin, overlaid as translucent bars with an outline; and [`histogram_outcomes`], where
//! every [`OutcomeSeries`] is binned as a share of all its arms, with the arms that never tracked
//! and those that diverged as bars of their own beside the histogram.

use std::path::Path;

use plotters::coord::ranged1d::SegmentedCoord;
use plotters::coord::types::{RangedCoordf64, RangedCoordusize};
use plotters::coord::Shift;
use plotters::prelude::*;

use super::common::{
    colour, draw_legend, finite_range, fmt_num, perr, HistSeries, OutcomeSeries, XyChart, FONT,
};
use crate::output::files::write_atomic;

/// Histogram as SVG text: every series over the same `bins` bins, as the percentage of its
/// values per bin, drawn as a translucent bar outline so that several overlay.
pub fn histogram_svg(
    title: &str,
    x_label: &str,
    series: &[HistSeries],
    bins: usize,
) -> anyhow::Result<String> {
    let bins = Bins::over(series.iter().flat_map(|s| s.values.iter().copied()), bins);
    let counts: Vec<(usize, Vec<f64>)> = series
        .iter()
        .map(|s| bins.shares(&s.values, None))
        .collect();
    let ymax = counts
        .iter()
        .flat_map(|(_, p)| p.iter().copied())
        .fold(0.0, f64::max)
        .max(1.0);
    let (lo, hi) = (bins.lo, bins.hi);
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (720, 460)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, (FONT, 20))
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(64)
            .build_cartesian_2d(
                lo - 0.02 * (hi - lo)..hi + 0.02 * (hi - lo),
                0.0..ymax * 1.12,
            )
            .map_err(perr)?;
        draw_mesh(&mut chart, x_label)?;
        for (i, (ser, (n, pct))) in series.iter().zip(&counts).enumerate() {
            let label = format!("{} (n = {n})", ser.label);
            draw_series(&mut chart, &bins, pct, label, colour(i))?;
        }
        if !series.is_empty() {
            draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`histogram_svg`] to `path`.
pub fn histogram(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[HistSeries],
    bins: usize,
) -> anyhow::Result<()> {
    write_atomic(
        path,
        histogram_svg(title, x_label, series, bins)?.as_bytes(),
    )
}

/// Equal-width bins from `lo` to `hi`.
struct Bins {
    /// How many bins (at least one).
    n: usize,
    lo: f64,
    hi: f64,
    /// The width of each bin.
    w: f64,
}

impl Bins {
    /// `n` bins over the finite `values` (widened by ±0.5 if they are all equal).
    fn over(values: impl Iterator<Item = f64>, n: usize) -> Self {
        let n = n.max(1);
        let (lo, hi) = finite_range(values).unwrap_or((0.0, 1.0));
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, hi + 0.5)
        };
        let w = (hi - lo) / n as f64;
        Self { n, lo, hi, w }
    }

    /// The number of finite `values` and the percentage in each bin of them, or of `total`
    /// when given.
    fn shares(&self, values: &[f64], total: Option<usize>) -> (usize, Vec<f64>) {
        let mut c = vec![0usize; self.n];
        let mut n = 0;
        for v in values.iter().filter(|v| v.is_finite()) {
            let k = (((v - self.lo) / self.w).floor() as usize).min(self.n - 1);
            c[k] += 1;
            n += 1;
        }
        let denom = total.unwrap_or(n).max(1) as f64;
        let pct = c.iter().map(|&k| 100.0 * k as f64 / denom).collect();
        (n, pct)
    }

    /// The left edge of bin `k`.
    fn left(&self, k: usize) -> f64 {
        self.lo + k as f64 * self.w
    }
}

/// Draws the mesh and axes, with the share of arms on the y axis.
fn draw_mesh(chart: &mut XyChart<'_, '_>, x_label: &str) -> anyhow::Result<()> {
    draw_mesh_as(chart, x_label, "share of arms (%)")
}

/// Draws the mesh and axes with the y axis labelled `y_label`.
fn draw_mesh_as(chart: &mut XyChart<'_, '_>, x_label: &str, y_label: &str) -> anyhow::Result<()> {
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
        .x_label_formatter(&|v| fmt_num(*v))
        .y_label_formatter(&|v| fmt_num(*v))
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(perr)?;
    Ok(())
}

/// Draws one series' percentages `pct` in colour `c`: translucent bars, then their outline with
/// the legend entry `label`.
fn draw_series(
    chart: &mut XyChart<'_, '_>,
    bins: &Bins,
    pct: &[f64],
    label: String,
    c: RGBColor,
) -> anyhow::Result<()> {
    let w = bins.w;
    chart
        .draw_series(pct.iter().enumerate().map(|(k, p)| {
            let x0 = bins.left(k);
            Rectangle::new([(x0, 0.0), (x0 + w, *p)], c.mix(0.25).filled())
        }))
        .map_err(perr)?;
    let mut outline = vec![(bins.lo, 0.0)];
    for (k, p) in pct.iter().enumerate() {
        let x0 = bins.left(k);
        outline.push((x0, *p));
        outline.push((x0 + w, *p));
    }
    outline.push((bins.hi, 0.0));
    chart
        .draw_series(LineSeries::new(outline, c.stroke_width(2)))
        .map_err(perr)?
        .label(label)
        .legend(move |(x, y)| Rectangle::new([(x, y - 6), (x + 18, y + 6)], c.mix(0.5).filled()));
    Ok(())
}

/// An [`OutcomeSeries`]' shares of all its arms (`values.len() + never + diverged`, finite
/// values only), in percent: per bin of `n` over `lo..hi`, never tracked, diverged.
pub fn outcome_shares(s: &OutcomeSeries, lo: f64, hi: f64, n: usize) -> (Vec<f64>, f64, f64) {
    let n = n.max(1);
    let bins = Bins {
        n,
        lo,
        hi,
        w: (hi - lo) / n as f64,
    };
    let finite = s.values.iter().filter(|v| v.is_finite()).count();
    let total = (finite + s.never + s.diverged).max(1) as f64;
    let (_, pct) = bins.shares(&s.values, Some(finite + s.never + s.diverged));
    (
        pct,
        100.0 * s.never as f64 / total,
        100.0 * s.diverged as f64 / total,
    )
}

/// The two outcome bars' chart: one segment for "never tracked", one for "diverged".
type OutcomeChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<SegmentedCoord<RangedCoordusize>, RangedCoordf64>>;

/// Histogram of tracking times as SVG text: every series over the same `bins` bins as a share
/// of all its arms, and beside it two bars per series for its arms that never tracked and that
/// diverged (same scale), so that every series' bars add up to 100%.
pub fn histogram_outcomes_svg(
    title: &str,
    x_label: &str,
    series: &[OutcomeSeries],
    bins: usize,
) -> anyhow::Result<String> {
    let b = Bins::over(series.iter().flat_map(|s| s.values.iter().copied()), bins);
    let shares: Vec<(Vec<f64>, f64, f64)> = series
        .iter()
        .map(|s| outcome_shares(s, b.lo, b.hi, b.n))
        .collect();
    let ymax = shares
        .iter()
        .flat_map(|(p, n, d)| p.iter().copied().chain([*n, *d]))
        .fold(0.0, f64::max)
        .max(1.0);
    let (lo, hi) = (b.lo, b.hi);
    let mut s = String::new();
    {
        let root = SVGBackend::with_string(&mut s, (920, 460)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(title, (FONT, 20)).map_err(perr)?;
        let (left, right) = root.split_horizontally(720);
        let mut chart = ChartBuilder::on(&left)
            .margin(14)
            .x_label_area_size(46)
            .y_label_area_size(64)
            .build_cartesian_2d(
                lo - 0.02 * (hi - lo)..hi + 0.02 * (hi - lo),
                0.0..ymax * 1.12,
            )
            .map_err(perr)?;
        draw_mesh_as(&mut chart, x_label, "share of all arms (%)")?;
        for (i, (ser, (pct, _, _))) in series.iter().zip(&shares).enumerate() {
            let tracked = ser.values.iter().filter(|v| v.is_finite()).count();
            let label = format!(
                "{} ({} arms: {tracked} tracked, {} never, {} diverged)",
                ser.label,
                tracked + ser.never + ser.diverged,
                ser.never,
                ser.diverged
            );
            draw_series(&mut chart, &b, pct, label, colour(i))?;
        }
        if !series.is_empty() {
            draw_legend(&mut chart, SeriesLabelPosition::UpperLeft)?;
        }
        draw_outcome_bars(&right, &shares, ymax)?;
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`histogram_outcomes_svg`] to `path`.
pub fn histogram_outcomes(
    path: &Path,
    title: &str,
    x_label: &str,
    series: &[OutcomeSeries],
    bins: usize,
) -> anyhow::Result<()> {
    write_atomic(
        path,
        histogram_outcomes_svg(title, x_label, series, bins)?.as_bytes(),
    )
}

/// Draws the "never tracked" and "diverged" bars of every series on `area` (y up to `ymax`).
fn draw_outcome_bars(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    shares: &[(Vec<f64>, f64, f64)],
    ymax: f64,
) -> anyhow::Result<()> {
    let mut chart: OutcomeChart = ChartBuilder::on(area)
        .margin(14)
        .x_label_area_size(46)
        .y_label_area_size(0)
        .build_cartesian_2d((0..1usize).into_segmented(), 0.0..ymax * 1.12)
        .map_err(perr)?;
    let names = ["never tracked", "diverged"];
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(2)
        .x_label_formatter(&|v| match v {
            SegmentValue::CenterOf(i) => names.get(*i).map_or(String::new(), |s| s.to_string()),
            _ => String::new(),
        })
        .x_desc("no t*")
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(perr)?;
    for (i, (_, never, diverged)) in shares.iter().enumerate() {
        let c = colour(i);
        for (k, v) in [*never, *diverged].into_iter().enumerate() {
            let bar = Rectangle::new(
                [
                    (SegmentValue::Exact(k), 0.0),
                    (SegmentValue::Exact(k + 1), v),
                ],
                c.mix(0.25).filled(),
            );
            let edge = Rectangle::new(
                [
                    (SegmentValue::Exact(k), 0.0),
                    (SegmentValue::Exact(k + 1), v),
                ],
                c.stroke_width(2),
            );
            chart.draw_series([bar, edge]).map_err(perr)?;
        }
    }
    Ok(())
}
