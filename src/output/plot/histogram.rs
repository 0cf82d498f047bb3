//! Histograms: every [`HistSeries`] binned over the same bins, as the percentage of its values
//! per bin, overlaid as translucent bars with an outline.

use std::path::Path;

use plotters::prelude::*;

use super::common::{colour, draw_legend, finite_range, fmt_num, perr, HistSeries, XyChart, FONT};
use crate::output::files::write_atomic;

/// Histogram as SVG text: every series over the same `bins` bins, as the percentage of its
/// values per bin, drawn as a translucent bar outline so that several overlay.
pub fn histogram_svg(
    title: &str,
    x_label: &str,
    series: &[HistSeries],
    bins: usize,
) -> anyhow::Result<String> {
    let bins = Bins::over(series, bins);
    let counts: Vec<(usize, Vec<f64>)> = series.iter().map(|s| bins.shares(&s.values)).collect();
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
    /// `n` bins over the finite values of every series (widened by ±0.5 if they are all equal).
    fn over(series: &[HistSeries], n: usize) -> Self {
        let n = n.max(1);
        let (lo, hi) = finite_range(series.iter().flat_map(|s| s.values.iter().copied()))
            .unwrap_or((0.0, 1.0));
        let (lo, hi) = if hi > lo {
            (lo, hi)
        } else {
            (lo - 0.5, hi + 0.5)
        };
        let w = (hi - lo) / n as f64;
        Self { n, lo, hi, w }
    }

    /// The number of finite `values` and the percentage of them in each bin.
    fn shares(&self, values: &[f64]) -> (usize, Vec<f64>) {
        let mut c = vec![0usize; self.n];
        let mut n = 0;
        for v in values.iter().filter(|v| v.is_finite()) {
            let k = (((v - self.lo) / self.w).floor() as usize).min(self.n - 1);
            c[k] += 1;
            n += 1;
        }
        let pct = c
            .iter()
            .map(|&k| 100.0 * k as f64 / n.max(1) as f64)
            .collect();
        (n, pct)
    }

    /// The left edge of bin `k`.
    fn left(&self, k: usize) -> f64 {
        self.lo + k as f64 * self.w
    }
}

/// Draws the mesh and axes, with the share of arms on the y axis.
fn draw_mesh(chart: &mut XyChart<'_, '_>, x_label: &str) -> anyhow::Result<()> {
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc("share of arms (%)")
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
