//! Redrawing from finished outputs, without rerunning: a run's or a sweep's `summary.csv` (and a
//! sweep's `points.csv`) read back by column name, turned into bands over trials (runs and sweep
//! points overlaid), a heatmap over two axes and profiles along each axis, for any metric and
//! statistic, a slice at fixed axis values and log axes. `ilcsweep plot` drives it. A
//! categorical axis (`law.rectify = fixed, shrinking`) has its words in points.csv: its values
//! here are the words' indices in the manifest's order, and its figures are labelled with the
//! words.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context};

use crate::output::plot::{Band, Heatmap, Line, LinePanel};
use crate::setup::config::ConfigError;
use crate::study::manifest::{AxisRecord, Manifest};

/// A CSV file read back: its header and its rows as text.
pub struct Table {
    pub header: Vec<String>,
    pub rows: Vec<Vec<String>>,
}

impl Table {
    /// Reads `path` (refused with the path named if it is missing or not CSV).
    pub fn read(path: &Path) -> anyhow::Result<Table> {
        let mut r = csv::Reader::from_path(path)
            .with_context(|| format!("{}: cannot read", path.display()))?;
        let header = r.headers()?.iter().map(str::to_string).collect();
        let rows = r
            .records()
            .map(|rec| Ok(rec?.iter().map(str::to_string).collect()))
            .collect::<anyhow::Result<Vec<Vec<String>>>>()
            .with_context(|| format!("{}: not a CSV table", path.display()))?;
        Ok(Table { header, rows })
    }

    /// The index of column `name`.
    pub fn col(&self, name: &str) -> Option<usize> {
        self.header.iter().position(|h| h == name)
    }

    /// Column `name` of row `r` as a number: empty is NaN, `inf` is +∞.
    pub fn num(&self, r: usize, c: usize) -> f64 {
        parse_num(&self.rows[r][c])
    }
}

/// A cell as a number: empty (undefined) is NaN; `inf` (a statistic of failed arms) is +∞.
pub fn parse_num(s: &str) -> f64 {
    match s.trim() {
        "" => f64::NAN,
        "inf" | "+inf" | "Infinity" => f64::INFINITY,
        t => t.parse().unwrap_or(f64::NAN),
    }
}

/// One output directory: a run, or a sweep with its axes and points.
pub struct Source {
    pub dir: PathBuf,
    pub label: String,
    pub summary: Table,
    /// A sweep's points.csv (`None` for a run).
    pub points: Option<Table>,
    /// A sweep's axis names, in points.csv's order.
    pub axes: Vec<String>,
    /// Per axis, a categorical axis's words in the sweep's order (its values are their
    /// indices); empty for a numeric axis.
    pub words: Vec<Vec<String>>,
}

impl Source {
    /// Opens `dir` (a finished `run` or `sweep`), labelled `label` or by its directory name.
    pub fn open(dir: &Path, label: Option<&str>) -> anyhow::Result<Source> {
        let flag = format!("plot {}", dir.display());
        let man = Manifest::read(dir, &flag, "not a run or sweep output")?;
        let command = man.command.as_str();
        if command != "run" && command != "sweep" {
            return Err(anyhow!(
                "{flag}: the output of `{command}`, not of a run or sweep"
            ));
        }
        let summary = Table::read(&dir.join("summary.csv"))?;
        summary
            .col("trial")
            .ok_or_else(|| anyhow!("{flag}: summary.csv has no column `trial`"))?;
        let (points, axes, words) = if command == "sweep" {
            let p = Table::read(&dir.join("points.csv"))?;
            let list = man.axes.clone().unwrap_or_default();
            let axes: Vec<String> = list.iter().map(|x| x.name.clone()).collect();
            let words = list.iter().map(|x| axis_words(&p, x)).collect();
            (Some(p), axes, words)
        } else {
            (None, Vec::new(), Vec::new())
        };
        let label = label.map(str::to_string).unwrap_or_else(|| {
            dir.file_name()
                .map_or_else(|| dir.display().to_string(), |n| n.to_string_lossy().into())
        });
        Ok(Source {
            dir: dir.to_path_buf(),
            label,
            summary,
            points,
            axes,
            words,
        })
    }

    /// The words of axis `axis` if it is categorical (empty if it is numeric or unknown).
    pub fn words_of(&self, axis: &str) -> &[String] {
        self.axes
            .iter()
            .position(|a| a == axis)
            .and_then(|i| self.words.get(i))
            .map_or(&[], |w| w.as_slice())
    }

    /// Checks a slice `--at AXIS=VALUE` against this sweep: the axis exists, and the value is
    /// one of a categorical axis's words or a number.
    pub fn check_at(&self, (k, v): &(String, String)) -> anyhow::Result<()> {
        if !self.axes.contains(k) {
            crate::usage!(
                "--at {k}={v}: {} has no axis `{k}` (axes: {})",
                self.dir.display(),
                self.axes.join(", ")
            );
        }
        let words = self.words_of(k);
        if !words.is_empty() && !words.contains(v) {
            crate::usage!(
                "--at {k}={v}: `{k}` of {} is one of {}",
                self.dir.display(),
                words.join(", ")
            );
        }
        if words.is_empty() && v.parse::<f64>().is_err() {
            crate::usage!("--at {k}={v}: expected AXIS=VALUE with a number, e.g. h=0.05");
        }
        Ok(())
    }

    /// A sweep point's axis values, as points.csv writes them.
    pub fn point_values(&self, point: usize) -> Vec<(String, String)> {
        let Some(p) = &self.points else {
            return Vec::new();
        };
        let pc = p.col("point").unwrap_or(0);
        let row = p.rows.iter().find(|r| r[pc] == point.to_string());
        self.axes
            .iter()
            .filter_map(|a| {
                let c = p.col(a)?;
                Some((a.clone(), row?[c].clone()))
            })
            .collect()
    }

    /// The sweep's point numbers whose values match every `at` (key, value) pair: a word as
    /// written, a number within a billionth.
    pub fn matching_points(&self, at: &[(String, String)]) -> Vec<usize> {
        let Some(p) = &self.points else {
            return Vec::new();
        };
        let pc = p.col("point").unwrap_or(0);
        (0..p.rows.len())
            .filter(|&r| {
                at.iter().all(|(k, v)| {
                    p.col(k).is_some_and(|c| {
                        p.rows[r][c] == *v || v.parse::<f64>().is_ok_and(|x| close(p.num(r, c), x))
                    })
                })
            })
            .filter_map(|r| p.rows[r][pc].parse().ok())
            .collect()
    }
}

/// A categorical axis's words from its manifest entry (`labels`), else, for a column of
/// points.csv that holds words, in their order of appearance; empty for a numeric axis.
fn axis_words(points: &Table, axis: &AxisRecord) -> Vec<String> {
    if let Some(w) = axis.labels.as_ref().filter(|w| !w.is_empty()) {
        return w.clone();
    }
    let Some(c) = points.col(&axis.name) else {
        return Vec::new();
    };
    let mut w: Vec<String> = Vec::new();
    for r in &points.rows {
        let cell = r[c].trim();
        if cell.parse::<f64>().is_err() && !w.iter().any(|x| x == cell) {
            w.push(cell.to_string());
        }
    }
    w
}

fn close(a: f64, b: f64) -> bool {
    (a - b).abs() <= 1e-9 * a.abs().max(b.abs()).max(1e-300)
}

/// The band over trials of column `{metric}_{lo|mid|hi}` for the summary rows of `point` (all
/// rows of a run when `None`).
pub fn trial_band(
    src: &Source,
    point: Option<usize>,
    metric: &str,
    stats: [&str; 3],
    label: String,
) -> anyhow::Result<Band> {
    let t = &src.summary;
    let col = |s: &str| {
        let name = format!("{metric}_{s}");
        t.col(&name).ok_or_else(|| {
            ConfigError::Usage(format!(
                "--metric {metric}: {} has no column `{name}` in summary.csv",
                src.dir.display()
            ))
        })
    };
    let (lo, mid, hi) = (col(stats[0])?, col(stats[1])?, col(stats[2])?);
    let tc = t.col("trial").expect("checked at open");
    let pc = t.col("point");
    let mut b = Band {
        label,
        x: Vec::new(),
        lo: Vec::new(),
        mid: Vec::new(),
        hi: Vec::new(),
    };
    for r in 0..t.rows.len() {
        if let (Some(p), Some(pc)) = (point, pc) {
            if t.rows[r][pc] != p.to_string() {
                continue;
            }
        }
        // +∞ (failed arms reach the statistic) is kept: the plot marks it.
        b.x.push(t.num(r, tc));
        b.lo.push(t.num(r, lo));
        b.mid.push(t.num(r, mid));
        b.hi.push(t.num(r, hi));
    }
    Ok(b)
}

/// The value of column `column` at `trial` (the last when `None`) for every point of a sweep,
/// as (point, value).
pub fn point_values_at(
    src: &Source,
    column: &str,
    trial: Option<f64>,
) -> anyhow::Result<Vec<(usize, f64)>> {
    let t = &src.summary;
    let c = t.col(column).ok_or_else(|| {
        ConfigError::Usage(format!(
            "--metric/--stat: {} has no column `{column}` in summary.csv",
            src.dir.display()
        ))
    })?;
    let tc = t.col("trial").expect("checked at open");
    let pc = t
        .col("point")
        .ok_or_else(|| anyhow!("{}: not a sweep", src.dir.display()))?;
    let last = (0..t.rows.len())
        .map(|r| t.num(r, tc))
        .fold(f64::NEG_INFINITY, f64::max);
    let want = trial.unwrap_or(last);
    Ok((0..t.rows.len())
        .filter(|&r| t.num(r, tc) == want)
        .filter_map(|r| Some((t.rows[r][pc].parse().ok()?, t.num(r, c))))
        .collect())
}

/// A summary.csv metric stem or column with its unit, for axis labels: `t_track (s)`,
/// `tail1_p95 (rad)`.
pub fn metric_label(metric: &str) -> String {
    let unit = match metric {
        m if m == "t_track" || m.starts_with("t_track_") => "s",
        m if ["tail", "sup", "rms", "end"]
            .iter()
            .any(|p| m.starts_with(p)) =>
        {
            "rad"
        }
        _ => "",
    };
    if unit.is_empty() {
        metric.to_string()
    } else {
        format!("{metric} ({unit})")
    }
}

/// Whether grid values are log-spaced (three or more positive values in a constant ratio ≠ 1).
pub fn log_spaced(values: &[f64]) -> bool {
    if values.len() < 3 || values.iter().any(|v| *v <= 0.0) {
        return false;
    }
    let r = values[1] / values[0];
    (r - 1.0).abs() > 1e-6
        && values
            .windows(2)
            .all(|w| ((w[1] / w[0]) / r - 1.0).abs() < 1e-6)
}

/// A sweep's distinct values of axis `axis` in points.csv, sorted (a categorical axis's: the
/// indices of its words, 0, 1, …).
pub fn axis_values(src: &Source, axis: &str) -> Vec<f64> {
    let Some(p) = &src.points else {
        return Vec::new();
    };
    let Some(c) = p.col(axis) else {
        return Vec::new();
    };
    let words = src.words_of(axis);
    let mut v: Vec<f64> = (0..p.rows.len())
        .filter_map(|r| cell_value(&p.rows[r][c], words))
        .collect();
    v.sort_by(f64::total_cmp);
    v.dedup();
    v
}

/// A points.csv cell as an axis value: a categorical axis's word as its index in `words`, else
/// the number (`None` if it is neither).
fn cell_value(cell: &str, words: &[String]) -> Option<f64> {
    if words.is_empty() {
        Some(parse_num(cell)).filter(|v| !v.is_nan())
    } else {
        words
            .iter()
            .position(|w| w == cell.trim())
            .map(|i| i as f64)
    }
}

/// The axis value of a point.
fn value_of(src: &Source, point: usize, axis: &str) -> Option<f64> {
    let p = src.points.as_ref()?;
    let (pc, c) = (p.col("point")?, p.col(axis)?);
    let r = p.rows.iter().position(|r| r[pc] == point.to_string())?;
    cell_value(&p.rows[r][c], src.words_of(axis))
}

/// A heatmap of `values` (point, value) over axes `x`, `y`: each cell the lowest value over the
/// points in it (the other axes, unless fixed by the slice); a cell that is +∞ everywhere is
/// marked "∞", an undefined one grey.
pub fn heatmap_of(
    src: &Source,
    values: &[(usize, f64)],
    (x, y): (&str, &str),
    title: String,
    note: String,
) -> Heatmap {
    let xs = axis_values(src, x);
    let ys = axis_values(src, y);
    let mut z = vec![vec![None::<f64>; xs.len()]; ys.len()];
    let mut inf = vec![vec![false; xs.len()]; ys.len()];
    for &(p, v) in values {
        let (Some(vx), Some(vy)) = (value_of(src, p, x), value_of(src, p, y)) else {
            continue;
        };
        let ix = xs.iter().position(|a| *a == vx);
        let iy = ys.iter().position(|a| *a == vy);
        if let (Some(ix), Some(iy)) = (ix, iy) {
            if v.is_finite() {
                let c = &mut z[iy][ix];
                *c = Some(c.map_or(v, |o: f64| o.min(v)));
            } else if v == f64::INFINITY {
                inf[iy][ix] = true;
            }
        }
    }
    // A cell whose every value is +∞ (failed arms reach the statistic) is marked, not coloured.
    let marks = z
        .iter()
        .zip(&inf)
        .map(|(zr, ir)| {
            zr.iter()
                .zip(ir)
                .map(|(c, i)| (c.is_none() && *i).then(|| "∞".to_string()))
                .collect()
        })
        .collect();
    Heatmap {
        title: title.clone(),
        note,
        x_label: x.to_string(),
        y_label: y.to_string(),
        z_label: title,
        x_values: xs,
        y_values: ys,
        x_ticks: src.words_of(x).to_vec(),
        y_ticks: src.words_of(y).to_vec(),
        z,
        marks,
        notes: Vec::new(),
    }
}

/// One profile panel per axis of `axes`: at each of its values, the lowest value over the other
/// axes (in the slice); a log-spaced axis (or one named in `log`) is drawn against log10 of its
/// values.
pub fn profile_panels(
    src: &Source,
    axes: &[&String],
    values: &[(usize, f64)],
    y_label: &str,
    log: &[String],
) -> Vec<LinePanel> {
    axes.iter()
        .map(|&a| {
            let xs = axis_values(src, a);
            let ys: Vec<f64> = xs
                .iter()
                .map(|xv| {
                    values
                        .iter()
                        .filter(|(p, _)| value_of(src, *p, a) == Some(*xv))
                        .map(|(_, v)| *v)
                        .filter(|v| v.is_finite())
                        .fold(f64::NAN, f64::min)
                })
                .collect();
            let words = src.words_of(a).to_vec();
            let as_log = words.is_empty() && (log.iter().any(|l| l == a) || log_spaced(&xs));
            let (x, x_label) = if as_log {
                (xs.iter().map(|v| v.log10()).collect(), format!("log10 {a}"))
            } else {
                (xs.clone(), a.clone())
            };
            LinePanel {
                title: format!("along {a}"),
                x_label,
                y_label: y_label.to_string(),
                x_ticks: words,
                lines: vec![Line {
                    label: src.label.clone(),
                    x,
                    y: ys,
                    dashed: false,
                    colour: 1,
                }],
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cells_read_back_as_numbers_with_gaps_and_infinities() {
        assert!(parse_num("").is_nan());
        assert!(parse_num("  ").is_nan());
        assert!(parse_num("n/a").is_nan());
        assert_eq!(parse_num("inf"), f64::INFINITY);
        assert_eq!(parse_num(" 0.25 "), 0.25);
        assert_eq!(parse_num("-1e-3"), -0.001);
        assert_eq!(metric_label("t_track"), "t_track (s)");
        assert_eq!(metric_label("t_track_p95"), "t_track_p95 (s)");
        assert_eq!(metric_label("tail1_p95"), "tail1_p95 (rad)");
        assert_eq!(metric_label("diverged_fraction"), "diverged_fraction");
    }

    #[test]
    fn log_spacing_needs_three_positive_values_in_one_ratio() {
        assert!(log_spaced(&[0.1, 1.0, 10.0, 100.0]));
        assert!(log_spaced(&[8.0, 4.0, 2.0]));
        assert!(!log_spaced(&[1.0, 10.0]), "two values");
        assert!(!log_spaced(&[1.0, 2.0, 3.0]), "linear");
        assert!(!log_spaced(&[0.0, 1.0, 10.0]), "not positive");
        assert!(!log_spaced(&[5.0, 5.0, 5.0]), "ratio 1");
    }
}
