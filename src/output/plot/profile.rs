//! Profiles: per [`ProfilePanel`], a value at each grid value of one axis (the values evenly
//! spaced, as the grid lists them), joined by a line, each point with a small note; a point that
//! is not a number to draw (+∞, infeasible) is a grey hollow marker along the top of the panel
//! with its label, and the line breaks there.

use std::path::Path;

use plotters::coord::ranged1d::SegmentedCoord;
use plotters::coord::types::{RangedCoordf64, RangedCoordusize};
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::common::{
    colour, finite_range, fmt_num, padded, perr, tick, ProfilePanel, ProfilePoint, FONT,
};
use crate::output::files::write_atomic;

/// A profile panel's chart: one segment per grid value, the value on a linear y axis.
type ProfileChart<'a, 'b> =
    ChartContext<'a, SVGBackend<'b>, Cartesian2d<SegmentedCoord<RangedCoordusize>, RangedCoordf64>>;

/// Profiles as SVG text: panels stacked vertically.
pub fn profile_svg(title: &str, panels: &[ProfilePanel]) -> anyhow::Result<String> {
    let mut s = String::new();
    {
        let n = panels.len().max(1);
        let root = SVGBackend::with_string(&mut s, (900, 60 + 320 * n as u32)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(title, (FONT, 22)).map_err(perr)?;
        let areas = root.split_evenly((n, 1));
        for (area, panel) in areas.iter().zip(panels) {
            draw_panel(area, panel)?;
        }
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`profile_svg`] to `path`.
pub fn profile(path: &Path, title: &str, panels: &[ProfilePanel]) -> anyhow::Result<()> {
    write_atomic(path, profile_svg(title, panels)?.as_bytes())
}

/// The value drawn at a point: finite and unmarked.
fn drawn(p: &ProfilePoint) -> Option<f64> {
    p.y.filter(|y| y.is_finite() && p.mark.is_none())
}

/// Draws one panel: drawn values joined by a line with their notes, marked points along the top.
fn draw_panel(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    panel: &ProfilePanel,
) -> anyhow::Result<()> {
    let n = panel.points.len().max(1);
    let ys = finite_range(panel.points.iter().filter_map(drawn)).unwrap_or((0.0, 1.0));
    let (y0, y1) = padded(ys.0, ys.1);
    // Headroom above the values for the marked points and the legend.
    let top = y1 + 0.45 * (y1 - y0);
    let mut chart: ProfileChart = ChartBuilder::on(area)
        .caption(&panel.title, (FONT, 17))
        .margin(12)
        .x_label_area_size(42)
        .y_label_area_size(64)
        .build_cartesian_2d((0..n - 1).into_segmented(), y0..top)
        .map_err(perr)?;
    // A categorical axis's words, else the values.
    let xs: Vec<String> = if panel.x_ticks.len() == panel.points.len() {
        panel.x_ticks.clone()
    } else {
        panel.points.iter().map(|p| fmt_num(p.x)).collect()
    };
    let xf = move |v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) => xs.get(*i).cloned().unwrap_or_default(),
        _ => String::new(),
    };
    let yf = |v: &f64| tick(*v, top - y0);
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_labels(n)
        .x_desc(&panel.x_label)
        .y_desc(&panel.y_label)
        .x_label_formatter(&xf)
        .y_label_formatter(&yf)
        .label_style((FONT, 13))
        .axis_desc_style((FONT, 15))
        .light_line_style(RGBColor(235, 235, 235))
        .draw()
        .map_err(perr)?;
    draw_values(&mut chart, panel)?;
    draw_marks(&mut chart, panel, y1 + 0.15 * (y1 - y0))?;
    Ok(())
}

/// Draws the small lines of `note` below (`below`) or above a point, in pixels from it.
fn draw_note(
    chart: &mut ProfileChart<'_, '_>,
    at: (SegmentValue<usize>, f64),
    note: &str,
    below: bool,
) -> anyhow::Result<()> {
    let lines: Vec<&str> = note.lines().collect();
    let style = TextStyle::from((FONT, 10).into_font())
        .color(&RGBColor(80, 80, 80))
        .pos(Pos::new(
            HPos::Center,
            if below { VPos::Top } else { VPos::Bottom },
        ));
    for (k, line) in lines.iter().enumerate() {
        let dy = if below {
            8 + 12 * k as i32
        } else {
            -8 - 12 * (lines.len() - 1 - k) as i32
        };
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(at.clone()) + Text::new(line.to_string(), (0, dy), style.clone()),
            ))
            .map_err(perr)?;
    }
    Ok(())
}

/// The drawn values: dots joined by a line (broken at marked points), each with its note.
fn draw_values(chart: &mut ProfileChart<'_, '_>, panel: &ProfilePanel) -> anyhow::Result<()> {
    let c = colour(0);
    let mut runs: Vec<Vec<(SegmentValue<usize>, f64)>> = vec![Vec::new()];
    for (i, p) in panel.points.iter().enumerate() {
        match drawn(p) {
            Some(y) => runs
                .last_mut()
                .expect("a run")
                .push((SegmentValue::CenterOf(i), y)),
            None => runs.push(Vec::new()),
        }
    }
    let pts: Vec<(SegmentValue<usize>, f64)> = runs.iter().flatten().cloned().collect();
    chart
        .draw_series(pts.iter().map(|p| Circle::new(p.clone(), 4, c.filled())))
        .map_err(perr)?;
    for run in runs.into_iter().filter(|r| r.len() > 1) {
        chart
            .draw_series(LineSeries::new(run, c.stroke_width(2)))
            .map_err(perr)?;
    }
    for (i, p) in panel.points.iter().enumerate() {
        if let Some(y) = drawn(p) {
            draw_note(chart, (SegmentValue::CenterOf(i), y), &p.note, false)?;
        }
    }
    Ok(())
}

/// The marked points: grey hollow squares at height `y` with their label above and note below.
fn draw_marks(
    chart: &mut ProfileChart<'_, '_>,
    panel: &ProfilePanel,
    y: f64,
) -> anyhow::Result<()> {
    let grey = RGBColor(130, 130, 130);
    let label = TextStyle::from((FONT, 13).into_font())
        .color(&BLACK)
        .pos(Pos::new(HPos::Center, VPos::Bottom));
    for (i, p) in panel.points.iter().enumerate() {
        if drawn(p).is_some() {
            continue;
        }
        let at = (SegmentValue::CenterOf(i), y);
        let text = p.mark.clone().unwrap_or_else(|| "n/a".into());
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(at.clone())
                    + Rectangle::new([(-5, -5), (5, 5)], grey.stroke_width(2))
                    + Text::new(text, (0, -8), label.clone()),
            ))
            .map_err(perr)?;
        draw_note(chart, at, &p.note, true)?;
    }
    Ok(())
}
