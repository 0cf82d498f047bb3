//! Band plots: per case, a median line with its p5–p95 band over trials; one panel per
//! [`BandPanel`], side by side, optionally on a logarithmic y axis.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::common::{
    colour, decade, draw_legend, finite_range, fmt_num, padded, perr, Band, BandPanel, XyChart,
    FONT,
};
use crate::output::files::write_atomic;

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
        for (area, panel) in areas.iter().zip(panels) {
            draw_panel(area, x_label, log_y, panel)?;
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

/// A value on the y axis: its decade exponent with `log_y`, itself otherwise.
fn y_coord(v: f64, log_y: bool) -> f64 {
    if log_y {
        v.log10()
    } else {
        v
    }
}

/// The ranges of one panel.
struct Axes {
    /// The finite range of the abscissae.
    xs: (f64, f64),
    /// The x axis: the abscissae with a margin of 0.3 either side.
    x: (f64, f64),
    /// The y axis, in decades with `log_y`, with headroom for the legend above the data.
    y: (f64, f64),
}

/// Computes the axes of `panel` from its bands' finite values (positive ones with `log_y`).
fn axes(panel: &BandPanel, log_y: bool) -> Axes {
    let xs =
        finite_range(panel.bands.iter().flat_map(|b| b.x.iter().copied())).unwrap_or((0.0, 1.0));
    let ys = finite_range(
        panel
            .bands
            .iter()
            .flat_map(|b| b.lo.iter().chain(&b.mid).chain(&b.hi).copied())
            .filter(|v| !log_y || *v > 0.0)
            .map(|v| y_coord(v, log_y)),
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
    Axes {
        xs,
        x: (xs.0 - 0.3, xs.1 + 0.3),
        y: (y0, y1),
    }
}

/// Draws one panel on `area`: its chart, mesh, every band and the legend.
fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    x_label: &str,
    log_y: bool,
    panel: &BandPanel,
) -> anyhow::Result<()> {
    let ax = axes(panel, log_y);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 18))
        .margin(12)
        .x_label_area_size(44)
        .y_label_area_size(70)
        .build_cartesian_2d(ax.x.0..ax.x.1, ax.y.0..ax.y.1)
        .map_err(perr)?;
    draw_mesh(&mut chart, &ax, x_label, &panel.y_label, log_y)?;
    for (i, b) in panel.bands.iter().enumerate() {
        draw_band(&mut chart, b, colour(i), log_y)?;
    }
    if !panel.bands.is_empty() {
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// Draws the mesh and axes: integer x ticks, decade y ticks with `log_y`.
fn draw_mesh(
    chart: &mut XyChart<'_, '_>,
    ax: &Axes,
    x_label: &str,
    y_label: &str,
    log_y: bool,
) -> anyhow::Result<()> {
    let (y0, y1) = ax.y;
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
    let span = (ax.xs.1 - ax.xs.0).round() as usize + 1;
    chart
        .configure_mesh()
        .x_desc(x_label)
        .y_desc(y_label)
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
    Ok(())
}

/// Draws one case in colour `c`: its band, then its median line (with the legend entry) and a
/// dot at each of its points.
fn draw_band(
    chart: &mut XyChart<'_, '_>,
    b: &Band,
    c: RGBColor,
    log_y: bool,
) -> anyhow::Result<()> {
    draw_band_fill(chart, b, c, log_y)?;
    let pts: Vec<(f64, f64)> =
        b.x.iter()
            .zip(&b.mid)
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || **y > 0.0))
            .map(|(x, y)| (*x, y_coord(*y, log_y)))
            .collect();
    chart
        .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
        .map_err(perr)?
        .label(b.label.clone())
        .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 22, y)], c.stroke_width(3)));
    chart
        .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
        .map_err(perr)?;
    Ok(())
}

/// Draws the band between `b.lo` and `b.hi`, one translucent polygon per run of trials where
/// both edges are defined.
fn draw_band_fill(
    chart: &mut XyChart<'_, '_>,
    b: &Band,
    c: RGBColor,
    log_y: bool,
) -> anyhow::Result<()> {
    let ok = |k: usize| {
        let good = |v: f64| v.is_finite() && (!log_y || v > 0.0);
        good(b.lo[k]) && good(b.hi[k]) && good(b.x[k])
    };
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
        let mut poly: Vec<(f64, f64)> = (start..k)
            .map(|j| (b.x[j], y_coord(b.hi[j], log_y)))
            .collect();
        poly.extend((start..k).rev().map(|j| (b.x[j], y_coord(b.lo[j], log_y))));
        chart
            .draw_series(std::iter::once(Polygon::new(poly, c.mix(0.18).filled())))
            .map_err(perr)?;
    }
    Ok(())
}
