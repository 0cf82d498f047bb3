//! Advice on a best point on the edge of a sweep's grid: which axis to extend, which way, and a
//! value to try that the configuration accepts (report.md, docs/sweep.md).

use crate::study::grid::Axis;

/// Where a point sits on the edge of the grid: for each axis of two or more values on which
/// `values` is the lowest or highest, a sentence naming the axis and the way to extend it, with
/// a value to try. A best point on the edge says the optimum may lie outside the grid. Only
/// directions the configuration accepts are advised: `accepts(k, v)` says whether the point
/// with axis `k` at `v` validates (so `a` at 1, `mismatch` at 0 get no advice to go lower).
pub fn edge_notes(
    axes: &[Axis],
    values: &[f64],
    accepts: impl Fn(usize, f64) -> bool,
) -> Vec<String> {
    let mut notes = Vec::new();
    for (k, (a, &v)) in axes.iter().zip(values).enumerate() {
        if a.values.len() < 2 || a.is_categorical() {
            continue;
        }
        let mut vs = a.values.clone();
        vs.sort_by(f64::total_cmp);
        let (lo, hi) = (vs[0], vs[vs.len() - 1]);
        let (side, way) = if v == lo {
            ("lowest", "below")
        } else if v == hi {
            ("highest", "above")
        } else {
            continue;
        };
        let integer = a.targets.iter().any(|t| t.integer);
        if let Some(c) = beyond(&vs, v == hi, integer)
            .into_iter()
            .find(|c| accepts(k, *c))
        {
            notes.push(format!(
                "`{}` is at its {side} value ({v}): extend the axis {way} it (e.g. {c})",
                a.name
            ));
        }
    }
    notes
}

/// Values to try beyond the end of the sorted grid values `vs` (above with `up`), farthest first:
/// one grid step, half and a tenth of one (a ratio and its square root for a log-spaced axis);
/// whole numbers for an integer key.
fn beyond(vs: &[f64], up: bool, integer: bool) -> Vec<f64> {
    let n = vs.len();
    let (edge, next) = if up {
        (vs[n - 1], vs[n - 2])
    } else {
        (vs[0], vs[1])
    };
    let ratios: Vec<f64> = vs.windows(2).map(|w| w[1] / w[0]).collect();
    let log = vs[0] > 0.0
        && n >= 3
        && ratios
            .iter()
            .all(|r| (r / ratios[0] - 1.0).abs() < 1e-6 && *r > 1.0 + 1e-6);
    let mut c: Vec<f64> = if log {
        let r = edge / next;
        vec![edge * r, edge * r.sqrt()]
    } else {
        let d = edge - next;
        vec![edge + d, edge + d / 2.0, edge + d / 10.0]
    };
    if integer {
        c = c.iter().map(|x| x.round()).collect();
    }
    c.retain(|x| x.is_finite() && *x != edge);
    c.dedup();
    c
}
