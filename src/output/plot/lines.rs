//! Time series: one panel per [`LinePanel`], stacked vertically, each with its solid or dashed
//! [`Line`]s and a legend.

use std::path::Path;

use plotters::coord::Shift;
use plotters::element::DashedPathElement;
use plotters::prelude::*;

use super::common::{
    colour, decade, draw_legend, finite_range, padded, perr, tick, Line, LinePanel, XyChart, FONT,
    MARKER_MAX,
};
use crate::output::files::write_atomic;

/// Time series as SVG text: panels stacked vertically, each with its lines and a legend.
pub fn lines_svg(title: &str, panels: &[LinePanel]) -> anyhow::Result<String> {
    lines_log_svg(title, panels, &[])
}

/// [`lines_svg`] where panel `i` has a logarithmic y axis if `log_y[i]` (false past the end of
/// `log_y`): decade ticks, values ≤ 0 left out, at most [`LOG_DECADES`] decades below the top.
pub fn lines_log_svg(title: &str, panels: &[LinePanel], log_y: &[bool]) -> anyhow::Result<String> {
    let mut s = String::new();
    {
        let n = panels.len().max(1);
        let root = SVGBackend::with_string(&mut s, (900, 60 + 320 * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(title, (FONT, 22)).map_err(perr)?;
        let areas = root.split_evenly((n, 1));
        for (i, (area, panel)) in areas.iter().zip(panels).enumerate() {
            draw_panel(area, panel, log_y.get(i).copied().unwrap_or(false))?;
        }
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`lines_svg`] to `path`.
pub fn lines(path: &Path, title: &str, panels: &[LinePanel]) -> anyhow::Result<()> {
    write_atomic(path, lines_svg(title, panels)?.as_bytes())
}

/// Writes [`lines_log_svg`] to `path`.
pub fn lines_log(
    path: &Path,
    title: &str,
    panels: &[LinePanel],
    log_y: &[bool],
) -> anyhow::Result<()> {
    write_atomic(path, lines_log_svg(title, panels, log_y)?.as_bytes())
}

/// Most decades a logarithmic y axis spans (values further below its top are drawn at its
/// bottom).
pub const LOG_DECADES: f64 = 12.0;

/// The x and y axis ranges of `panel`: y padded (whole decades, in log10 units, with `log_y`),
/// x the data's range (padded only if it is a single value).
fn axes(panel: &LinePanel, log_y: bool) -> ((f64, f64), (f64, f64)) {
    let xs =
        finite_range(panel.lines.iter().flat_map(|l| l.x.iter().copied())).unwrap_or((0.0, 1.0));
    let y = if log_y {
        let ys = finite_range(
            panel
                .lines
                .iter()
                .flat_map(|l| l.y.iter().copied())
                .filter(|v| *v > 0.0)
                .map(f64::log10),
        )
        .unwrap_or((0.0, 1.0));
        let top = ys.1.ceil();
        let bottom = ys.0.floor().max(top - LOG_DECADES);
        (bottom, if top > bottom { top } else { bottom + 1.0 })
    } else {
        let ys = finite_range(panel.lines.iter().flat_map(|l| l.y.iter().copied()))
            .unwrap_or((0.0, 1.0));
        padded(ys.0, ys.1)
    };
    let x = if !panel.x_ticks.is_empty() {
        // A categorical axis: room either side of its first and last word.
        (xs.0 - 0.3, xs.1 + 0.3)
    } else if xs.1 > xs.0 {
        xs
    } else {
        padded(xs.0, xs.1)
    };
    (x, y)
}

/// Draws one panel on `area`: its chart, mesh, every line and the legend.
fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    panel: &LinePanel,
    log_y: bool,
) -> anyhow::Result<()> {
    let ((x0, x1), (y0, y1)) = axes(panel, log_y);
    let mut chart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 17))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d(x0..x1, y0..y1)
        .map_err(perr)?;
    draw_mesh(&mut chart, panel, (x0, x1), (y0, y1), log_y)?;
    let floor = log_y.then_some(y0);
    for l in &panel.lines {
        draw_line(&mut chart, l, floor)?;
    }
    if !panel.lines.is_empty() {
        draw_legend(&mut chart, SeriesLabelPosition::UpperRight)?;
    }
    Ok(())
}

/// Draws the mesh and axes over `(x0, x1)` × `(y0, y1)`; ticks within a billionth of the span
/// from zero read "0"; with `log_y` the y ticks are decades.
fn draw_mesh(
    chart: &mut XyChart<'_, '_>,
    panel: &LinePanel,
    (x0, x1): (f64, f64),
    (y0, y1): (f64, f64),
    log_y: bool,
) -> anyhow::Result<()> {
    let yfmt = |v: &f64| {
        if !log_y {
            tick(*v, y1 - y0)
        } else if (v - v.round()).abs() < 1e-6 {
            decade(v.round() as i32)
        } else {
            String::new()
        }
    };
    // A categorical axis: its words at the whole numbers 0, 1, …, nothing between them.
    let words = &panel.x_ticks;
    let xfmt = |v: &f64| {
        if words.is_empty() {
            tick(*v, x1 - x0)
        } else if (v - v.round()).abs() < 1e-6 && v.round() >= 0.0 {
            words.get(v.round() as usize).cloned().unwrap_or_default()
        } else {
            String::new()
        }
    };
    let mut mesh = chart.configure_mesh();
    mesh.x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&xfmt)
        .y_label_formatter(&yfmt)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235));
    if log_y {
        mesh.y_labels(((y1 - y0).round() as usize + 1).clamp(2, 13));
    }
    if !words.is_empty() {
        mesh.x_labels(words.len().max(2)).disable_x_mesh();
    }
    mesh.draw().map_err(perr)?;
    Ok(())
}

/// Draws one line at its finite points: dots first if it has at most [`MARKER_MAX`] points,
/// then the solid or dashed line with its legend entry. With `log_floor` (a log axis's bottom,
/// in decades) the values are drawn as log10, those ≤ 0 left out and those below it at it.
fn draw_line(chart: &mut XyChart<'_, '_>, l: &Line, log_floor: Option<f64>) -> anyhow::Result<()> {
    let c = colour(l.colour);
    let pts: Vec<(f64, f64)> =
        l.x.iter()
            .zip(&l.y)
            .filter(|(x, y)| x.is_finite() && y.is_finite() && (log_floor.is_none() || **y > 0.0))
            .map(|(x, y)| match log_floor {
                Some(f) => (*x, y.log10().max(f)),
                None => (*x, *y),
            })
            .collect();
    if pts.len() <= MARKER_MAX {
        chart
            .draw_series(pts.iter().map(|p| Circle::new(*p, 4, c.filled())))
            .map_err(perr)?;
    }
    // A line without a label has no legend entry (e.g. the eliminated candidates of a race).
    if l.label.is_empty() {
        if l.dashed {
            chart
                .draw_series(DashedLineSeries::new(pts, 8, 5, c.stroke_width(1)))
                .map_err(perr)?;
        } else {
            chart
                .draw_series(LineSeries::new(pts, c.stroke_width(1)))
                .map_err(perr)?;
        }
    } else if l.dashed {
        chart
            .draw_series(DashedLineSeries::new(pts, 8, 5, c.stroke_width(2)))
            .map_err(perr)?
            .label(l.label.clone())
            .legend(move |(x, y)| {
                DashedPathElement::new(vec![(x, y), (x + 24, y)], 6, 3, c.stroke_width(2))
            });
    } else {
        chart
            .draw_series(LineSeries::new(pts, c.stroke_width(2)))
            .map_err(perr)?
            .label(l.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 24, y)], c.stroke_width(2)));
    }
    Ok(())
}
