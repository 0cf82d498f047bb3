//! Heatmaps: a summary over two grid axes, one coloured cell per (x, y) value with its number
//! written in it, and a viridis colour scale beside. A marked cell (+∞, infeasible) is hatched
//! grey with its label instead of a colour; a cell may carry a second, smaller line.

use std::path::Path;

use plotters::coord::ranged1d::SegmentedCoord;
use plotters::coord::types::RangedCoordusize;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};

use super::common::{finite_range, fmt_num, perr, tick, Heatmap, FONT};
use crate::output::files::write_atomic;

/// The cell grid's chart: one segment per x value and per y value.
type CellChart<'a, 'b> = ChartContext<
    'a,
    SVGBackend<'b>,
    Cartesian2d<SegmentedCoord<RangedCoordusize>, SegmentedCoord<RangedCoordusize>>,
>;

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
    let z = z_range(hm, nx, ny);
    let mut s = String::new();
    {
        let notes = hm.notes.iter().flatten().any(|n| !n.is_empty());
        let (cw, ch) = if notes { (125, 78) } else { (90, 60) };
        let w = (140 + cw * nx as u32).clamp(560, 1600);
        let h = (160 + ch * ny as u32).clamp(420, 1100);
        let root = SVGBackend::with_string(&mut s, (w + 120, h)).into_drawing_area();
        root.fill(&WHITE).map_err(perr)?;
        let root = root.titled(&hm.title, (FONT, 20)).map_err(perr)?;
        let root = if hm.note.is_empty() {
            root
        } else {
            root.titled(&hm.note, (FONT, 14)).map_err(perr)?
        };
        let (left, right) = root.split_horizontally(w);
        draw_cells(&left, hm, nx, ny, z)?;
        draw_colour_scale(&right, &hm.z_label, z)?;
        root.present().map_err(perr)?;
    }
    Ok(s)
}

/// Writes [`heatmap_svg`] to `path`.
pub fn heatmap(path: &Path, hm: &Heatmap) -> anyhow::Result<()> {
    write_atomic(path, heatmap_svg(hm)?.as_bytes())
}

/// The value at `(ix, iy)`, if it is there, finite and not marked.
fn cell(hm: &Heatmap, ix: usize, iy: usize) -> Option<f64> {
    if mark(hm, ix, iy).is_some() {
        return None;
    }
    hm.z.get(iy)
        .and_then(|r| r.get(ix))
        .copied()
        .flatten()
        .filter(|v| v.is_finite())
}

/// The mark of `(ix, iy)`, if any.
fn mark(hm: &Heatmap, ix: usize, iy: usize) -> Option<&str> {
    hm.marks
        .get(iy)
        .and_then(|r| r.get(ix))
        .and_then(|m| m.as_deref())
}

/// The second line of `(ix, iy)` (empty if none).
fn note(hm: &Heatmap, ix: usize, iy: usize) -> &str {
    hm.notes
        .get(iy)
        .and_then(|r| r.get(ix))
        .map_or("", |s| s.as_str())
}

/// The colour scale's range: that of the defined cells, widened if they are all equal.
fn z_range(hm: &Heatmap, nx: usize, ny: usize) -> (f64, f64) {
    let (zlo, zhi) =
        finite_range((0..ny).flat_map(|iy| (0..nx).filter_map(move |ix| cell(hm, ix, iy))))
            .unwrap_or((0.0, 1.0));
    if zhi > zlo {
        (zlo, zhi)
    } else {
        let d = if zlo == 0.0 { 1.0 } else { 0.1 * zlo.abs() };
        (zlo - d, zhi + d)
    }
}

/// Where `v` lies on the colour scale `z`: 0 at its low end, 1 at its high end.
fn norm(v: f64, (zlo, zhi): (f64, f64)) -> f64 {
    (v - zlo) / (zhi - zlo)
}

/// Draws the `nx` × `ny` cell grid on `area`: its axes, then every cell with its number.
fn draw_cells(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    hm: &Heatmap,
    nx: usize,
    ny: usize,
    z: (f64, f64),
) -> anyhow::Result<()> {
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .x_label_area_size(48)
        .y_label_area_size(80)
        .build_cartesian_2d((0..nx - 1).into_segmented(), (0..ny - 1).into_segmented())
        .map_err(perr)?;
    draw_cell_axes(&mut chart, hm, nx, ny)?;
    for iy in 0..ny {
        for ix in 0..nx {
            let text = match mark(hm, ix, iy) {
                Some(m) => CellText::Mark(m),
                None => CellText::Value(cell(hm, ix, iy)),
            };
            draw_cell(&mut chart, ix, iy, text, note(hm, ix, iy), z)?;
        }
    }
    Ok(())
}

/// Draws the grid's axes, labelled with the x and y values at the cells' centres.
fn draw_cell_axes(
    chart: &mut CellChart<'_, '_>,
    hm: &Heatmap,
    nx: usize,
    ny: usize,
) -> anyhow::Result<()> {
    let ticks = |values: &[f64], words: &[String]| -> Vec<String> {
        if words.len() == values.len() {
            words.to_vec()
        } else {
            values.iter().map(|v| fmt_num(*v)).collect()
        }
    };
    let xt = ticks(&hm.x_values, &hm.x_ticks);
    let yt = ticks(&hm.y_values, &hm.y_ticks);
    let xf = move |v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) => xt.get(*i).cloned().unwrap_or_default(),
        _ => String::new(),
    };
    let yf = move |v: &SegmentValue<usize>| match v {
        SegmentValue::CenterOf(i) => yt.get(*i).cloned().unwrap_or_default(),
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
    Ok(())
}

/// What a cell shows: a value (`None`: undefined, grey "n/a") or a mark (hatched grey).
#[derive(Clone, Copy)]
enum CellText<'a> {
    Value(Option<f64>),
    Mark(&'a str),
}

/// Draws cell `(ix, iy)`: its fill (the colour of its value on the scale `z`; grey for "n/a";
/// hatched grey for a mark), its text white on the dark part of the scale and black elsewhere,
/// and its `note` under it in smaller type.
fn draw_cell(
    chart: &mut CellChart<'_, '_>,
    ix: usize,
    iy: usize,
    text: CellText<'_>,
    note: &str,
    z: (f64, f64),
) -> anyhow::Result<()> {
    let (fill, label, dark, size) = match text {
        CellText::Value(Some(v)) => (viridis(norm(v, z)), fmt_num(v), norm(v, z) < 0.6, 13),
        CellText::Value(None) => (RGBColor(200, 200, 200), "n/a".to_string(), false, 13),
        CellText::Mark(m) => (RGBColor(222, 222, 222), m.to_string(), false, 15),
    };
    let corner =
        |dx: usize, dy: usize| (SegmentValue::Exact(ix + dx), SegmentValue::Exact(iy + dy));
    chart
        .draw_series(std::iter::once(Rectangle::new(
            [corner(0, 0), corner(1, 1)],
            fill.filled(),
        )))
        .map_err(perr)?;
    if matches!(text, CellText::Mark(_)) {
        draw_hatch(chart, ix, iy)?;
    }
    let colour = if dark { WHITE } else { BLACK };
    let centre = (SegmentValue::CenterOf(ix), SegmentValue::CenterOf(iy));
    let style = TextStyle::from((FONT, size).into_font())
        .color(&colour)
        .pos(Pos::new(HPos::Center, VPos::Bottom));
    let style = if note.is_empty() {
        style.pos(Pos::new(HPos::Center, VPos::Center))
    } else {
        style
    };
    chart
        .draw_series(std::iter::once(Text::new(label, centre.clone(), style)))
        .map_err(perr)?;
    // The note's lines, under the centre (one per `\n`).
    for (k, line) in note.lines().enumerate() {
        let small = TextStyle::from((FONT, 10).into_font())
            .color(&colour)
            .pos(Pos::new(HPos::Center, VPos::Top));
        chart
            .draw_series(std::iter::once(
                EmptyElement::at(centre.clone())
                    + Text::new(line.to_string(), (0, 2 + 12 * k as i32), small),
            ))
            .map_err(perr)?;
    }
    Ok(())
}

/// Hatches cell `(ix, iy)` with grey diagonal lines: the cell holds no number to colour.
fn draw_hatch(chart: &mut CellChart<'_, '_>, ix: usize, iy: usize) -> anyhow::Result<()> {
    let area = chart.plotting_area();
    let base = area.get_base_pixel();
    let px = |x: usize, y: usize| {
        let (a, b) = area.map_coordinate(&(SegmentValue::Exact(x), SegmentValue::Exact(y)));
        (a - base.0, b - base.1)
    };
    let (x0, y1) = px(ix, iy);
    let (x1, y0) = px(ix + 1, iy + 1);
    let (w, h) = ((x1 - x0).max(1), (y1 - y0).max(1));
    let step = 10;
    let mut lines = Vec::new();
    // Lines x − y = c across the cell, clipped to it (pixel coordinates).
    let mut c = -h;
    while c < w {
        let (ax, ay) = (c.max(0), (c.max(0) - c));
        let (bx, by) = ((c + h).min(w), (c + h).min(w) - c);
        lines.push(PathElement::new(
            vec![(x0 + ax, y0 + ay), (x0 + bx, y0 + by)],
            RGBColor(170, 170, 170).stroke_width(1),
        ));
        c += step;
    }
    let root = area.strip_coord_spec();
    for l in lines {
        root.draw(&l).map_err(perr)?;
    }
    Ok(())
}

/// Draws the colour scale over `(zlo, zhi)` on `area`, with its axis labelled `z_label`.
fn draw_colour_scale(
    area: &DrawingArea<SVGBackend<'_>, Shift>,
    z_label: &str,
    (zlo, zhi): (f64, f64),
) -> anyhow::Result<()> {
    let mut bar = ChartBuilder::on(area)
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
        .y_desc(z_label)
        .y_labels(6)
        .y_label_formatter(&|v| tick(*v, zhi - zlo))
        .label_style((FONT, 12))
        .axis_desc_style((FONT, 13))
        .draw()
        .map_err(perr)?;
    Ok(())
}
