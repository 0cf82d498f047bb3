//! SVG plots from plain data (plotters' SVG backend; text is written as SVG `<text>`, so no
//! font files are needed): convergence bands over trials ([`band_plot`]), histograms
//! ([`histogram()`]), heatmaps over two grid axes ([`heatmap()`]) and time series ([`lines()`]).
//! Each function takes the data and its labels and writes one SVG file atomically; each has a
//! `_svg` twin returning the SVG text. Several cases can be overlaid in one convergence plot
//! (several [`Band`]s per panel) and in one histogram (several [`HistSeries`]). Missing values
//! are `NaN` and are left out of the drawing. This module holds the data types and the helpers
//! the chart kinds share.

mod band;
mod heatmap;
mod histogram;
mod lines;

pub use band::{band_plot, band_plot_svg};
pub use heatmap::{heatmap, heatmap_svg, viridis};
pub use histogram::{histogram, histogram_svg};
pub use lines::{lines, lines_svg};

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Colours of successive series (Tableau 10).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// The colour of series `i`.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

const FONT: &str = "sans-serif";

fn perr<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plot: {e:?}")
}

/// A median with its p5–p95 band, e.g. over the arms of one case, per trial.
#[derive(Clone, Debug, Default)]
pub struct Band {
    /// Legend text of the case.
    pub label: String,
    /// Abscissae (e.g. trial numbers).
    pub x: Vec<f64>,
    /// Lower edge of the band (e.g. p5); NaN where missing.
    pub lo: Vec<f64>,
    /// The line (e.g. the median); NaN where missing.
    pub mid: Vec<f64>,
    /// Upper edge of the band (e.g. p95); NaN where missing.
    pub hi: Vec<f64>,
}

/// One panel of a band plot (e.g. one joint), overlaying any number of cases.
#[derive(Clone, Debug, Default)]
pub struct BandPanel {
    pub title: String,
    /// y-axis label with its unit, e.g. "tail sup |e1| (rad)".
    pub y_label: String,
    pub bands: Vec<Band>,
}

/// One case's values for a histogram.
#[derive(Clone, Debug, Default)]
pub struct HistSeries {
    pub label: String,
    /// The values; non-finite ones are left out.
    pub values: Vec<f64>,
}

/// A summary over two grid axes: `z[iy][ix]` at `(x_values[ix], y_values[iy])`.
#[derive(Clone, Debug, Default)]
pub struct Heatmap {
    pub title: String,
    /// A line under the title (e.g. "best over h; lower is better").
    pub note: String,
    /// Axis labels with units.
    pub x_label: String,
    pub y_label: String,
    /// The colour scale's label with its unit.
    pub z_label: String,
    pub x_values: Vec<f64>,
    pub y_values: Vec<f64>,
    /// `None` (or NaN) where undefined, drawn grey.
    pub z: Vec<Vec<Option<f64>>>,
}

/// One line of a time-series panel.
#[derive(Clone, Debug, Default)]
pub struct Line {
    pub label: String,
    pub x: Vec<f64>,
    pub y: Vec<f64>,
    /// Dashed (e.g. the desired trajectory).
    pub dashed: bool,
    /// Colour index into [`PALETTE`]. A line of at most [`MARKER_MAX`] points also gets a dot
    /// at each point (e.g. grid values).
    pub colour: usize,
}

/// Lines with at most this many points are drawn with a dot at each point.
pub const MARKER_MAX: usize = 40;

/// One panel of a time-series plot.
#[derive(Clone, Debug, Default)]
pub struct LinePanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub lines: Vec<Line>,
}

fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    vals.filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
}

fn padded(lo: f64, hi: f64) -> (f64, f64) {
    if hi > lo {
        let p = 0.05 * (hi - lo);
        (lo - p, hi + p)
    } else {
        let p = if lo == 0.0 { 1.0 } else { 0.1 * lo.abs() };
        (lo - p, hi + p)
    }
}

/// Formats a tick or cell value with at most three significant digits (trailing zeros dropped).
pub fn fmt_num(v: f64) -> String {
    if v == 0.0 {
        return "0".into();
    }
    if !v.is_finite() {
        return format!("{v}");
    }
    let a = v.abs();
    if !(1e-3..1e5).contains(&a) {
        let s = format!("{v:.2e}");
        return match s.split_once('e') {
            Some((m, e)) if m.contains('.') => {
                format!("{}e{e}", m.trim_end_matches('0').trim_end_matches('.'))
            }
            _ => s,
        };
    }
    let decimals = (2 - a.log10().floor() as i32).max(0) as usize;
    let s = format!("{v:.decimals$}");
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// `10^k` with a superscript exponent (a log axis's decade label).
pub fn decade(k: i32) -> String {
    const SUP: [char; 10] = ['⁰', '¹', '²', '³', '⁴', '⁵', '⁶', '⁷', '⁸', '⁹'];
    let mut s = String::from("10");
    if k < 0 {
        s.push('⁻');
    }
    for c in k.unsigned_abs().to_string().chars() {
        s.push(SUP[c.to_digit(10).unwrap_or(0) as usize]);
    }
    s
}

/// A chart with `f64` axes on an SVG backend, as the band, histogram and line plots draw.
type XyChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the chart's legend at `pos`: a grey-bordered box on translucent white.
fn draw_legend<'a, 'b: 'a>(
    chart: &mut XyChart<'a, 'b>,
    pos: SeriesLabelPosition,
) -> anyhow::Result<()> {
    chart
        .configure_series_labels()
        .position(pos)
        .background_style(WHITE.mix(0.85))
        .border_style(RGBColor(160, 160, 160))
        .label_font((FONT, 13))
        .draw()
        .map_err(perr)?;
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn overlays_write_text_and_every_series() {
        let band = |l: &str, k: f64| Band {
            label: l.into(),
            x: vec![0.0, 1.0, 2.0],
            lo: vec![0.1 * k, 0.01 * k, f64::NAN],
            mid: vec![0.2 * k, 0.02 * k, 0.002 * k],
            hi: vec![0.4 * k, 0.04 * k, f64::NAN],
        };
        let svg = band_plot_svg(
            "T",
            "trial j",
            true,
            &[BandPanel {
                title: "joint 1".into(),
                y_label: "e (rad)".into(),
                bands: vec![band("case A", 1.0), band("case B", 3.0)],
            }],
        )
        .unwrap();
        assert!(svg.contains("case A") && svg.contains("case B") && svg.contains("e (rad)"));
        let svg = histogram_svg(
            "H",
            "t* (s)",
            &[
                HistSeries {
                    label: "A".into(),
                    values: vec![1.0, 2.0, 2.5],
                },
                HistSeries {
                    label: "B".into(),
                    values: vec![f64::NAN, 3.0],
                },
            ],
            10,
        )
        .unwrap();
        assert!(svg.contains("A (n = 3)") && svg.contains("B (n = 1)"));
        let svg = heatmap_svg(&Heatmap {
            title: "p95".into(),
            note: "best over h".into(),
            x_label: "gamma".into(),
            y_label: "a".into(),
            z_label: "s".into(),
            x_values: vec![50.0, 100.0],
            y_values: vec![1.0],
            z: vec![vec![Some(1.25), None]],
        })
        .unwrap();
        assert!(svg.contains("best over h") && svg.contains("1.25") && svg.contains("n/a"));
    }

    #[test]
    fn numbers_read_well() {
        assert_eq!(fmt_num(0.2), "0.2");
        assert_eq!(fmt_num(1.2744), "1.27");
        assert_eq!(fmt_num(200.0), "200");
        assert_eq!(fmt_num(1e-4), "1e-4");
        assert_eq!(decade(-3), "10⁻³");
    }
}
