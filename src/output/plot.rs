//! SVG plots from plain data (plotters' SVG backend; text is written as SVG `<text>`, so no
//! font files are needed): convergence bands over trials, histograms, heatmaps over two grid
//! axes and time series. Each function takes the data and its labels and writes one SVG file
//! atomically; each has a `_svg` twin returning the SVG text. Several cases can be overlaid in
//! one convergence plot (several [`Band`]s per panel) and in one histogram (several
//! [`HistSeries`]). Missing values are `NaN` and are left out of the drawing.

use std::path::Path;

use plotters::coord::ranged1d::SegmentValue;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use crate::output::files::write_atomic;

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

/// Band plot as SVG text: one panel per [`BandPanel`] side by side; with `log_y` the y axis is
/// logarithmic (values ≤ 0 are left out).
pub fn band_plot_svg(
    title: &str,
    x_label: &str,
    log_y: bool,
    panels: &[BandPanel],
) -> anyhow::Result<String> {
    let mut s = String::new();
    {
        let n = panels.len().max(1);
        let root = SVGBackend::with_string(&mut s, (560 * n as u32, 440)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(title, (FONT, 22)).map_err(perr)?;
        let areas = root.split_evenly((1, n));
        let tr = |v: f64| if log_y { v.log10() } else { v };
        for (area, panel) in areas.iter().zip(panels) {
            let xs = finite_range(panel.bands.iter().flat_map(|b| b.x.iter().copied()))
                .unwrap_or((0.0, 1.0));
            let ys = finite_range(
                panel
                    .bands
                    .iter()
                    .flat_map(|b| b.lo.iter().chain(&b.mid).chain(&b.hi).copied())
                    .filter(|v| !log_y || *v > 0.0)
                    .map(tr),
            )
            .unwrap_or((0.0, 1.0));
            let (y0, y1) = if log_y {
                let (a, b) = (ys.0.floor(), ys.1.ceil());
                (a, if b > a { b } else { a + 1.0 })
            } else {
                padded(ys.0, ys.1)
            };
            // Headroom for the legend above the data.
            let y1 = y1 + (y1 - y0) * 0.09 * panel.bands.len() as f64;
            let (x0, x1) = (xs.0 - 0.3, xs.1 + 0.3);
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, (FONT, 18))
                .margin(12)
                .x_label_area_size(44)
                .y_label_area_size(70)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(perr)?;
            let ylab = |v: &f64| {
                if log_y {
                    if (v - v.round()).abs() < 1e-6 {
                        decade(v.round() as i32)
                    } else {
                        String::new()
                    }
                } else {
                    fmt_num(*v)
                }
            };
            let xlab = |v: &f64| {
                if (v - v.round()).abs() < 1e-9 {
                    format!("{}", v.round())
                } else {
                    String::new()
                }
            };
            let span = (xs.1 - xs.0).round() as usize + 1;
            chart
                .configure_mesh()
                .x_desc(x_label)
                .y_desc(&panel.y_label)
                .x_labels(span.clamp(2, 12))
                .y_labels(if log_y {
                    ((y1 - y0).ceil() as usize + 1).clamp(2, 12)
                } else {
                    8
                })
                .x_label_formatter(&xlab)
                .y_label_formatter(&ylab)
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 15))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(perr)?;
            for (i, b) in panel.bands.iter().enumerate() {
                let c = colour(i);
                let ok = |k: usize| {
                    let good = |v: f64| v.is_finite() && (!log_y || v > 0.0);
                    good(b.lo[k]) && good(b.hi[k]) && good(b.x[k])
                };
                // The band, one polygon per run of defined trials.
                let mut k = 0;
                let n = b.x.len().min(b.lo.len()).min(b.hi.len());
                while k < n {
                    if !ok(k) {
                        k += 1;
                        continue;
                    }
                    let start = k;
                    while k < n && ok(k) {
                        k += 1;
                    }
                    let mut poly: Vec<(f64, f64)> =
                        (start..k).map(|j| (b.x[j], tr(b.hi[j]))).collect();
                    poly.extend((start..k).rev().map(|j| (b.x[j], tr(b.lo[j]))));
                    chart
                        .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
                        .map_err(perr)?;
                }
                let pts: Vec<(f64, f64)> =
                    b.x.iter()
                        .zip(&b.mid)
                        .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || **y > 0.0))
                        .map(|(x, y)| (*x, tr(*y)))
                        .collect();
                chart
                    .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
                    .map_err(perr)?
                    .label(b.label.clone())
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(3))
                    });
                chart
                    .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
                    .map_err(perr)?;
            }
            if !panel.bands.is_empty() {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(160, 160, 160))
                    .label_font((FONT, 13))
                    .draw()
                    .map_err(perr)?;
            }
        }
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`band_plot_svg`] to `path`.
pub fn band_plot(
    path: &Path,
    title: &str,
    x_label: &str,
    log_y: bool,
    panels: &[BandPanel],
) -> anyhow::Result<()> {
    write_atomic(
        path,
        band_plot_svg(title, x_label, log_y, panels)?.as_bytes(),
    )
}

/// Histogram as SVG text: every series over the same `bins` bins, as the percentage of its
/// values per bin, drawn as a translucent bar outline so that several overlay.
pub fn histogram_svg(
    title: &str,
    x_label: &str,
    series: &[HistSeries],
    bins: usize,
) -> anyhow::Result<String> {
    let bins = bins.max(1);
    let (lo, hi) =
        finite_range(series.iter().flat_map(|s| s.values.iter().copied())).unwrap_or((0.0, 1.0));
    let (lo, hi) = if hi > lo {
        (lo, hi)
    } else {
        (lo - 0.5, hi + 0.5)
    };
    let w = (hi - lo) / bins as f64;
    let counts: Vec<(usize, Vec<f64>)> = series
        .iter()
        .map(|s| {
            let mut c = vec![0usize; bins];
            let mut n = 0;
            for v in s.values.iter().filter(|v| v.is_finite()) {
                let k = (((v - lo) / w).floor() as usize).min(bins - 1);
                c[k] += 1;
                n += 1;
            }
            let pct = c
                .iter()
                .map(|&k| 100.0 * k as f64 / n.max(1) as f64)
                .collect();
            (n, pct)
        })
        .collect();
    let ymax = counts
        .iter()
        .flat_map(|(_, p)| p.iter().copied())
        .fold(0.0, f64::max)
        .max(1.0);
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
        for (i, (ser, (n, pct))) in series.iter().zip(&counts).enumerate() {
            let c = colour(i);
            chart
                .draw_series(pct.iter().enumerate().map(|(k, p)| {
                    let x0 = lo + k as f64 * w;
                    Rectangle::new([(x0, 0.0), (x0 + w, *p)], c.mix(0.25).filled())
                }))
                .map_err(perr)?;
            let mut outline = vec![(lo, 0.0)];
            for (k, p) in pct.iter().enumerate() {
                let x0 = lo + k as f64 * w;
                outline.push((x0, *p));
                outline.push((x0 + w, *p));
            }
            outline.push((hi, 0.0));
            chart
                .draw_series(LineSeries::new(outline, c.stroke_width(2)))
                .map_err(perr)?
                .label(format!("{} (n = {n})", ser.label))
                .legend(move |(x, y)| {
                    Rectangle::new([(x, y - 6), (x + 18, y + 6)], c.mix(0.5).filled())
                });
        }
        if !series.is_empty() {
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(RGBColor(160, 160, 160))
                .label_font((FONT, 13))
                .draw()
                .map_err(perr)?;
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

/// Viridis, by linear interpolation between five of its colours; `t` in [0, 1].
pub fn viridis(t: f64) -> RGBColor {
    const K: [(f64, f64, f64); 5] = [
        (68.0, 1.0, 84.0),
        (59.0, 82.0, 139.0),
        (33.0, 145.0, 140.0),
        (94.0, 201.0, 98.0),
        (253.0, 231.0, 37.0),
    ];
    let t = if t.is_finite() {
        t.clamp(0.0, 1.0)
    } else {
        0.0
    };
    let x = t * 4.0;
    let i = (x.floor() as usize).min(3);
    let f = x - i as f64;
    let (a, b) = (K[i], K[i + 1]);
    let m = |p: f64, q: f64| (p + (q - p) * f).round() as u8;
    RGBColor(m(a.0, b.0), m(a.1, b.1), m(a.2, b.2))
}

/// Heatmap as SVG text: one cell per (x, y) value with its number written in it, and a colour
/// scale (viridis, low = dark).
pub fn heatmap_svg(hm: &Heatmap) -> anyhow::Result<String> {
    let nx = hm.x_values.len().max(1);
    let ny = hm.y_values.len().max(1);
    let cell = |ix: usize, iy: usize| {
        hm.z.get(iy)
            .and_then(|r| r.get(ix))
            .copied()
            .flatten()
            .filter(|v| v.is_finite())
    };
    let (zlo, zhi) =
        finite_range((0..ny).flat_map(|iy| (0..nx).filter_map(move |ix| cell(ix, iy))))
            .unwrap_or((0.0, 1.0));
    let (zlo, zhi) = if zhi > zlo {
        (zlo, zhi)
    } else {
        let d = if zlo == 0.0 { 1.0 } else { 0.1 * zlo.abs() };
        (zlo - d, zhi + d)
    };
    let norm = |v: f64| (v - zlo) / (zhi - zlo);
    let mut s = String::new();
    {
        let w = (140 + 90 * nx as u32).clamp(560, 1400);
        let h = (160 + 60 * ny as u32).clamp(420, 1000);
        let root = SVGBackend::with_string(&mut s, (w + 120, h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(&hm.title, (FONT, 20)).map_err(perr)?;
        let root = if hm.note.is_empty() {
            root
        } else {
            root.titled(&hm.note, (FONT, 14)).map_err(perr)?
        };
        let (left, right) = root.split_horizontally(w);
        let mut chart = ChartBuilder::on(&left)
            .margin(12)
            .x_label_area_size(48)
            .y_label_area_size(80)
            .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
            .map_err(perr)?;
        let xv = hm.x_values.clone();
        let yv = hm.y_values.clone();
        let xf = move |v: &SegmentValue<usize>| match v {
            SegmentValue::CenterOf(i) => xv.get(*i).map_or(String::new(), |x| fmt_num(*x)),
            _ => String::new(),
        };
        let yf = move |v: &SegmentValue<usize>| match v {
            SegmentValue::CenterOf(i) => yv.get(*i).map_or(String::new(), |y| fmt_num(*y)),
            _ => String::new(),
        };
        chart
            .configure_mesh()
            .disable_mesh()
            .x_desc(&hm.x_label)
            .y_desc(&hm.y_label)
            .x_labels(nx)
            .y_labels(ny)
            .x_label_formatter(&xf)
            .y_label_formatter(&yf)
            .label_style((FONT, 13))
            .axis_desc_style((FONT, 15))
            .draw()
            .map_err(perr)?;
        for iy in 0..ny {
            for ix in 0..nx {
                let v = cell(ix, iy);
                let fill = v.map_or(RGBColor(200, 200, 200), |v| viridis(norm(v)));
                chart
                    .draw_series(std::iter::once(Rectangle::new(
                        [
                            (SegmentValue::Exact(ix), SegmentValue::Exact(iy)),
                            (SegmentValue::Exact(ix + 1), SegmentValue::Exact(iy + 1)),
                        ],
                        fill.filled(),
                    )))
                    .map_err(perr)?;
                let text = v.map_or("n/a".to_string(), fmt_num);
                let dark = v.is_some_and(|v| norm(v) < 0.6);
                let colour = if dark { WHITE } else { BLACK };
                let style = TextStyle::from((FONT, 13).into_font()).color(&colour).pos(
                    plotters::style::text_anchor::Pos::new(
                        plotters::style::text_anchor::HPos::Center,
                        plotters::style::text_anchor::VPos::Center,
                    ),
                );
                chart
                    .draw_series(std::iter::once(Text::new(
                        text,
                        (SegmentValue::CenterOf(ix), SegmentValue::CenterOf(iy)),
                        style,
                    )))
                    .map_err(perr)?;
            }
        }
        // Colour scale.
        let mut bar = ChartBuilder::on(&right)
            .margin_top(12)
            .margin_bottom(60)
            .margin_right(60)
            .y_label_area_size(0)
            .right_y_label_area_size(50)
            .build_cartesian_2d(0.0..1.0, zlo..zhi)
            .map_err(perr)?;
        let steps = 64;
        let top = zhi;
        bar.draw_series((0..steps).map(|k| {
            let a = zlo + (top - zlo) * k as f64 / steps as f64;
            let b = zlo + (top - zlo) * (k + 1) as f64 / steps as f64;
            Rectangle::new(
                [(0.0, a), (1.0, b)],
                viridis(k as f64 / (steps - 1) as f64).filled(),
            )
        }))
        .map_err(perr)?;
        bar.configure_mesh()
            .disable_mesh()
            .disable_x_axis()
            .y_desc(&hm.z_label)
            .y_labels(6)
            .y_label_formatter(&|v| fmt_num(*v))
            .label_style((FONT, 12))
            .axis_desc_style((FONT, 13))
            .draw()
            .map_err(perr)?;
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`heatmap_svg`] to `path`.
pub fn heatmap(path: &Path, hm: &Heatmap) -> anyhow::Result<()> {
    write_atomic(path, heatmap_svg(hm)?.as_bytes())
}

/// Time series as SVG text: panels stacked vertically, each with its lines and a legend.
pub fn lines_svg(title: &str, panels: &[LinePanel]) -> anyhow::Result<String> {
    let mut s = String::new();
    {
        let n = panels.len().max(1);
        let root = SVGBackend::with_string(&mut s, (900, 60 + 320 * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(title, (FONT, 22)).map_err(perr)?;
        let areas = root.split_evenly((n, 1));
        for (area, panel) in areas.iter().zip(panels) {
            let xs = finite_range(panel.lines.iter().flat_map(|l| l.x.iter().copied()))
                .unwrap_or((0.0, 1.0));
            let ys = finite_range(panel.lines.iter().flat_map(|l| l.y.iter().copied()))
                .unwrap_or((0.0, 1.0));
            let (y0, y1) = padded(ys.0, ys.1);
            let (x0, x1) = if xs.1 > xs.0 { xs } else { padded(xs.0, xs.1) };
            let mut chart = ChartBuilder::on(area)
                .caption(&panel.title, (FONT, 17))
                .margin(12)
                .x_label_area_size(42)
                .y_label_area_size(64)
                .build_cartesian_2d(x0..x1, y0..y1)
                .map_err(perr)?;
            let tiny = 1e-9 * (y1 - y0);
            let yfmt = |v: &f64| fmt_num(if v.abs() < tiny { 0.0 } else { *v });
            let tiny_x = 1e-9 * (x1 - x0);
            let xfmt = |v: &f64| fmt_num(if v.abs() < tiny_x { 0.0 } else { *v });
            chart
                .configure_mesh()
                .x_desc(&panel.x_label)
                .y_desc(&panel.y_label)
                .x_label_formatter(&xfmt)
                .y_label_formatter(&yfmt)
                .label_style((FONT, 13))
                .axis_desc_style((FONT, 15))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(perr)?;
            for l in &panel.lines {
                let c = colour(l.colour);
                let pts: Vec<(f64, f64)> =
                    l.x.iter()
                        .zip(&l.y)
                        .filter(|(x, y)| x.is_finite() && y.is_finite())
                        .map(|(x, y)| (*x, *y))
                        .collect();
                if pts.len() <= MARKER_MAX {
                    chart
                        .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
                        .map_err(perr)?;
                }
                if l.dashed {
                    chart
                        .draw_series(DashedLineSeries::new(pts, 8, 5, c.stroke_width(2)))
                        .map_err(perr)?
                        .label(l.label.clone())
                        .legend(move |(x, y)| {
                            DashedPathElement::new(
                                vec![(x, y), (x + 24, y)],
                                6,
                                3,
                                c.stroke_width(2),
                            )
                        });
                } else {
                    chart
                        .draw_series(LineSeries::new(pts, c.stroke_width(2)))
                        .map_err(perr)?
                        .label(l.label.clone())
                        .legend(move |(x, y)| {
                            PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2))
                        });
                }
            }
            if !panel.lines.is_empty() {
                chart
                    .configure_series_labels()
                    .position(SeriesLabelPosition::UpperRight)
                    .background_style(WHITE.mix(0.85))
                    .border_style(RGBColor(160, 160, 160))
                    .label_font((FONT, 13))
                    .draw()
                    .map_err(perr)?;
            }
        }
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`lines_svg`] to `path`.
pub fn lines(path: &Path, title: &str, panels: &[LinePanel]) -> anyhow::Result<()> {
    write_atomic(path, lines_svg(title, panels)?.as_bytes())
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
