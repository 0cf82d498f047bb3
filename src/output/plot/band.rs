//! Band plots: per case, a median line with its p5–p95 band over trials; one panel per
//! [`BandPanel`], side by side, optionally on a logarithmic y axis. Each case has its own
//! colour and dash pattern, the legend sits under its panel (never over the data), and where a
//! statistic is +∞ (failed arms reach it) a triangle in the case's colour marks the trial along
//! the top: filled where the line is +∞, hollow where only the band's upper edge is.

use std::path::Path;

use plotters::coord::Shift;
use plotters::prelude::*;

use super::common::{
    colour, dash, decade, draw_legend_outside, finite_range, legend_height, padded, perr, tick,
    triangle, Band, BandPanel, Key, XyChart, FONT,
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
        let rows = panels.iter().map(|p| legend(p).len()).max().unwrap_or(0);
        let legend_h = legend_height(rows);
        let root =
            SVGBackend::with_string(&mut s, (560 * n as u32, 440 + legend_h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(title, (FONT, 22)).map_err(perr)?;
        let areas = root.split_evenly((1, n));
        for (area, panel) in areas.iter().zip(panels) {
            let h = area.dim_in_pixel().1;
            let (chart, below) = area.split_vertically(h.saturating_sub(legend_h));
            draw_panel(&chart, x_label, log_y, panel)?;
            draw_legend_outside(&below, &legend(panel))?;
        }
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// The legend of a panel: each labelled case with its colour and dash, then the +∞ marker's
/// meaning if any of its statistics is +∞.
fn legend(panel: &BandPanel) -> Vec<(String, Key)> {
    let mut rows: Vec<(String, Key)> = panel
        .bands
        .iter()
        .enumerate()
        .filter(|(_, b)| !b.label.is_empty())
        .map(|(i, b)| (b.label.clone(), Key::Line(colour(i), dash(i))))
        .collect();
    if panel.bands.iter().any(has_infinite) {
        rows.push((
            "at the top: the line is +∞ (hollow: the band's upper edge)".into(),
            Key::Infinite,
        ));
    }
    rows
}

/// Whether any of a band's statistics is +∞.
fn has_infinite(b: &Band) -> bool {
    b.lo.iter()
        .chain(&b.mid)
        .chain(&b.hi)
        .any(|v| *v == f64::INFINITY)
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
    /// The y axis, in decades with `log_y`, with headroom for the +∞ markers above the data
    /// when there are any.
    y: (f64, f64),
    /// Where the +∞ markers are drawn (near the top of the y axis).
    y_inf: f64,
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
    // Headroom for the +∞ markers above the data.
    let inf = panel.bands.iter().any(has_infinite);
    let top = if inf { y1 + (y1 - y0) * 0.12 } else { y1 };
    Axes {
        xs,
        x: (xs.0 - 0.3, xs.1 + 0.3),
        y: (y0, top),
        y_inf: y1 + (y1 - y0) * 0.06,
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
        draw_band(&mut chart, b, i, log_y)?;
        // Side by side where several cases are +∞ in the same trial.
        let dx = (2 * i as i32 - panel.bands.len() as i32 + 1) * 4;
        draw_infinite(&mut chart, b, colour(i), (ax.y_inf, dx))?;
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
            tick(*v, y1 - y0)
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

/// Draws case `i` in its colour: its band, then its median line in its dash pattern and a dot
/// at each of its points.
fn draw_band(chart: &mut XyChart<'_, '_>, b: &Band, i: usize, log_y: bool) -> anyhow::Result<()> {
    let c = colour(i);
    draw_band_fill(chart, b, c, log_y)?;
    let pts: Vec<(f64, f64)> =
        b.x.iter()
            .zip(&b.mid)
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (!log_y || **y > 0.0))
            .map(|(x, y)| (*x, y_coord(*y, log_y)))
            .collect();
    match dash(i) {
        None => chart
            .draw_series(LineSeries::new(pts.clone(), c.stroke_width(2)))
            .map(|_| ()),
        Some((on, off)) => chart
            .draw_series(DashedLineSeries::new(
                pts.clone(),
                on,
                off,
                c.stroke_width(2),
            ))
            .map(|_| ()),
    }
    .map_err(perr)?;
    chart
        .draw_series(pts.iter().map(|p| Circle::new(*p, 3, c.filled())))
        .map_err(perr)?;
    Ok(())
}

/// Marks, at height `y` and `dx` pixels beside the trial, each trial where the case's line is
/// +∞ (a filled triangle) or only the band's upper edge is (a hollow one).
fn draw_infinite(
    chart: &mut XyChart<'_, '_>,
    b: &Band,
    c: RGBColor,
    (y, dx): (f64, i32),
) -> anyhow::Result<()> {
    for (k, &x) in b.x.iter().enumerate() {
        let mid = b.mid.get(k).is_some_and(|v| *v == f64::INFINITY);
        let hi = b.hi.get(k).is_some_and(|v| *v == f64::INFINITY);
        if !x.is_finite() || !(mid || hi) {
            continue;
        }
        if mid {
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((x, y)) + Polygon::new(triangle(dx, 0), c.filled()),
                ))
                .map_err(perr)?;
        } else {
            chart
                .draw_series(std::iter::once(
                    EmptyElement::at((x, y)) + PathElement::new(triangle(dx, 0), c.stroke_width(2)),
                ))
                .map_err(perr)?;
        }
    }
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
