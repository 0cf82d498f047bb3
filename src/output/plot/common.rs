//! What every chart shares: the palette, the font, the series types, number formatting,
//! ranges and the legend.

use plotters::coord::types::RangedCoordf64;
use plotters::prelude::*;

/// Colours of successive series: Tableau 10, then the lighter twins of Tableau 20, so that
/// twenty series have twenty colours (the first ten are Tableau 10's, as before).
pub const PALETTE: [RGBColor; 20] = [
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
    RGBColor(174, 199, 232),
    RGBColor(255, 187, 120),
    RGBColor(152, 223, 138),
    RGBColor(255, 152, 150),
    RGBColor(197, 176, 213),
    RGBColor(196, 156, 148),
    RGBColor(247, 182, 210),
    RGBColor(199, 199, 199),
    RGBColor(219, 219, 141),
    RGBColor(158, 218, 229),
];

/// The colour of series `i`.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// Dash patterns (pixels drawn, pixels skipped; `None`: solid) that successive series cycle
/// through.
const DASHES: [Option<(u32, u32)>; 4] = [None, Some((9, 5)), Some((3, 3)), Some((16, 4))];

/// The dash pattern of series `i`: neighbours differ in dash as well as colour, and the pair
/// (colour, dash) repeats only after 80 series.
pub fn dash(i: usize) -> Option<(u32, u32)> {
    DASHES[(i + i / PALETTE.len()) % DASHES.len()]
}

pub(super) const FONT: &str = "sans-serif";

pub(super) fn perr<E: std::fmt::Debug>(e: E) -> anyhow::Error {
    anyhow::anyhow!("plot: {e:?}")
}

/// A median with its p5–p95 band, e.g. over the arms of one case, per trial.
#[derive(Clone, Debug, Default)]
pub struct Band {
    /// Legend text of the case.
    pub label: String,
    /// Abscissae (e.g. trial numbers).
    pub x: Vec<f64>,
    /// Lower edge of the band (e.g. p5); NaN where missing, +∞ where failed arms reach it.
    pub lo: Vec<f64>,
    /// The line (e.g. the median); NaN where missing, +∞ (marked at the top) where failed
    /// arms reach it.
    pub mid: Vec<f64>,
    /// Upper edge of the band (e.g. p95); NaN where missing, +∞ (marked) where failed arms
    /// reach it.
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

/// One case's tracking times with the arms that have none: a histogram of `values` beside bars
/// of its own for `never` (never tracked) and `diverged` arms, every bar a share of all arms.
#[derive(Clone, Debug, Default)]
pub struct OutcomeSeries {
    pub label: String,
    /// The values of the arms that tracked; non-finite ones are left out.
    pub values: Vec<f64>,
    /// Arms that never tracked.
    pub never: usize,
    /// Arms that diverged.
    pub diverged: usize,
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
    /// Tick labels for the columns and rows (a categorical axis's words); empty: the values.
    pub x_ticks: Vec<String>,
    pub y_ticks: Vec<String>,
    /// `None` (or NaN) where undefined, drawn grey.
    pub z: Vec<Vec<Option<f64>>>,
    /// Where given (`marks[iy][ix]` is `Some`), the cell is not coloured as a number: it is
    /// hatched grey with this label (e.g. "∞", "infeasible"). May be empty.
    pub marks: Vec<Vec<Option<String>>>,
    /// Smaller lines under each cell's text, separated by `\n` (e.g. "div 5% · never 2%\nn 64").
    /// May be empty.
    pub notes: Vec<Vec<String>>,
}

/// One point of a profile: a value at `x`, or a mark where it is not a number to draw.
#[derive(Clone, Debug, Default)]
pub struct ProfilePoint {
    pub x: f64,
    /// The value, drawn when finite and unmarked.
    pub y: Option<f64>,
    /// Drawn instead of the value, as a grey hollow marker at the top with this label (e.g.
    /// "∞", "infeasible").
    pub mark: Option<String>,
    /// Small lines of text beside the point, separated by `\n` (e.g. "div 5% · never 0%\nn 64").
    pub note: String,
}

/// One panel of a profile plot.
#[derive(Clone, Debug, Default)]
pub struct ProfilePanel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    /// The x tick labels, one per point (a categorical axis's words); empty: the x values.
    pub x_ticks: Vec<String>,
    pub points: Vec<ProfilePoint>,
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
    /// Words for the x ticks at 0, 1, 2, … (a categorical axis, its values the words'
    /// indices); empty: the x values as numbers.
    pub x_ticks: Vec<String>,
    pub lines: Vec<Line>,
}

pub(super) fn finite_range(vals: impl Iterator<Item = f64>) -> Option<(f64, f64)> {
    vals.filter(|v| v.is_finite())
        .fold(None, |acc, v| match acc {
            None => Some((v, v)),
            Some((a, b)) => Some((a.min(v), b.max(v))),
        })
}

pub(super) fn padded(lo: f64, hi: f64) -> (f64, f64) {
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

/// A linear axis's tick label: [`fmt_num`], with a value within a billionth of the axis's
/// `span` of zero written "0" (a tick meant as 0 is often 1e-19 or so in floating point).
pub fn tick(v: f64, span: f64) -> String {
    fmt_num(if v.abs() < 1e-9 * span.abs() { 0.0 } else { v })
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
pub(super) type XyChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// Draws the chart's legend at `pos`: a grey-bordered box on translucent white.
pub(super) fn draw_legend<'a, 'b: 'a>(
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

/// What one row of a legend drawn outside the data shows beside its text.
#[derive(Clone, Copy, Debug)]
pub(super) enum Key {
    /// A line sample in a colour and dash pattern ([`dash`]).
    Line(RGBColor, Option<(u32, u32)>),
    /// A grey triangle: the marker of a statistic that is +∞.
    Infinite,
}

/// Rows of a legend drawn outside the data ([`draw_legend_outside`]): its height in pixels.
pub(super) fn legend_height(rows: usize) -> u32 {
    if rows == 0 {
        0
    } else {
        10 + 19 * rows as u32
    }
}

/// Draws a legend on `area` (below or beside the chart, never over the data): one row per
/// entry, a sample of its line or marker and its text.
pub(super) fn draw_legend_outside(
    area: &DrawingArea<SVGBackend<'_>, plotters::coord::Shift>,
    entries: &[(String, Key)],
) -> anyhow::Result<()> {
    for (k, (label, key)) in entries.iter().enumerate() {
        let y = 12 + 19 * k as i32;
        let (x0, x1) = (76, 106);
        match *key {
            Key::Line(c, None) => area
                .draw(&PathElement::new(vec![(x0, y), (x1, y)], c.stroke_width(2)))
                .map_err(perr)?,
            Key::Line(c, Some((on, off))) => area
                .draw(&plotters::element::DashedPathElement::new(
                    vec![(x0, y), (x1, y)],
                    on,
                    off,
                    c.stroke_width(2),
                ))
                .map_err(perr)?,
            Key::Infinite => area
                .draw(&Polygon::new(
                    triangle(x0 + 15, y),
                    RGBColor(110, 110, 110).filled(),
                ))
                .map_err(perr)?,
        }
        area.draw(&Text::new(
            label.clone(),
            (x1 + 8, y - 7),
            (FONT, 13).into_font(),
        ))
        .map_err(perr)?;
    }
    Ok(())
}

/// The corners of an upward triangle centred on `(x, y)` (pixels), closed: the marker of a
/// statistic that is +∞, drawn at the top of a panel (filled as a polygon, or hollow as a path).
pub(super) fn triangle(x: i32, y: i32) -> Vec<(i32, i32)> {
    vec![(x - 6, y + 5), (x + 6, y + 5), (x, y - 6), (x - 6, y + 5)]
}
