//! The sweep's files: points.csv, summary.csv, convergence.csv and best.json.

use crate::output::{files, run};
use crate::physics::rollout::METRIC_NAMES;
use crate::stats::convergence::PointStats;
use crate::stats::objective::{diverged_fraction, metric_stat, stat_of, Objective, STAT_NAMES};
use crate::study::grid::Axis;
use crate::study::runner::ArmRecord;
use crate::study::sweep::Point;

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), files::fmt_f)
}

/// points.csv: `point`, one column per axis (its name), the keys each axis sets are in
/// manifest.json; then ρ of eq. 16 (`rho_eq16`, `rho_u_model`).
pub fn points_csv(axes: &[Axis], points: &[Point]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut h = vec!["point".to_string()];
    h.extend(axes.iter().map(|a| a.name.clone()));
    h.extend(["rho_eq16".into(), "rho_u_model".into()]);
    w.write_record(&h)?;
    for p in points {
        let mut row = vec![p.index.to_string()];
        row.extend(p.values.iter().map(|v| files::fmt_f(*v)));
        row.push(files::fmt_f(p.plan.rho.eq16));
        row.push(files::fmt_f(p.plan.rho.u_model));
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// The header of summary.csv.
pub fn summary_header(axes: &[Axis]) -> Vec<String> {
    let mut h = vec!["point".to_string()];
    h.extend(axes.iter().map(|a| a.name.clone()));
    for s in [
        "trial",
        "arms",
        "count",
        "diverged",
        "diverged_fraction",
        "diverged_lo95",
        "diverged_hi95",
    ] {
        h.push(s.into());
    }
    for m in METRIC_NAMES {
        for s in STAT_NAMES {
            h.push(format!("{m}_{s}"));
        }
    }
    for s in ["ratio_count", "ratio_p5", "ratio_p50", "ratio_p95"] {
        h.push(s.into());
    }
    h
}

/// summary.csv: one row per point and trial.
pub fn summary_csv(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(summary_header(axes))?;
    for (p, ps) in points.iter().zip(stats) {
        for (ts, ratio) in ps.trials.iter().zip(&ps.ratio) {
            let mut row = vec![p.index.to_string()];
            row.extend(p.values.iter().map(|v| files::fmt_f(*v)));
            let (f, lo, hi) = diverged_fraction(ts);
            row.push(ts.trial.to_string());
            row.push(ts.arms.to_string());
            row.push((ts.arms - ts.diverged).to_string());
            row.push(ts.diverged.to_string());
            row.extend([f, lo, hi].map(files::fmt_f));
            for m in &ts.metrics {
                for s in STAT_NAMES {
                    row.push(opt(stat_of(m, s)));
                }
            }
            row.push(ratio.count.to_string());
            row.extend([ratio.p5, ratio.p50, ratio.p95].map(opt));
            w.write_record(&row)?;
        }
    }
    Ok(w.into_inner()?)
}

/// convergence.csv: one row per point.
pub fn convergence_csv(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut h = vec!["point".to_string()];
    h.extend(axes.iter().map(|a| a.name.clone()));
    for s in [
        "arms",
        "converged",
        "never",
        "converged_fraction",
        "itc_mean",
        "itc_p5",
        "itc_p50",
        "itc_p95",
        "itc_max",
        "ratio_gm_p5",
        "ratio_gm_p50",
        "ratio_gm_p95",
        "rho_eq16",
        "rho_u_model",
    ] {
        h.push(s.into());
    }
    w.write_record(&h)?;
    for (p, ps) in points.iter().zip(stats) {
        let c = &ps.conv;
        let mut row = vec![p.index.to_string()];
        row.extend(p.values.iter().map(|v| files::fmt_f(*v)));
        row.push(c.arms.to_string());
        row.push(c.converged.to_string());
        row.push((c.arms - c.converged).to_string());
        row.push(files::fmt_f(c.converged as f64 / c.arms.max(1) as f64));
        row.extend([c.itc.mean, c.itc.p5, c.itc.p50, c.itc.p95, c.itc.max].map(opt));
        row.extend([c.ratio_gm.p5, c.ratio_gm.p50, c.ratio_gm.p95].map(opt));
        row.push(files::fmt_f(c.rho_eq16));
        row.push(files::fmt_f(c.rho_u_model));
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// One point's entry in best.json.
pub fn point_json(
    axes: &[Axis],
    p: &Point,
    ps: &PointStats,
    objective: &Objective,
) -> serde_json::Value {
    use serde_json::json;
    let params: serde_json::Map<String, serde_json::Value> = axes
        .iter()
        .zip(&p.values)
        .map(|(a, v)| (a.name.clone(), json!(v)))
        .collect();
    let last = ps.trials.last();
    let (f, lo, hi) = last.map(diverged_fraction).unwrap_or((0.0, 0.0, 1.0));
    let st = |stat: &str, m: &str| last.and_then(|t| metric_stat(t, stat, m));
    json!({
        "point": p.index,
        "params": params,
        "objective_value": objective.value(ps),
        "last_trial": last.map(|t| t.trial),
        "t_track_s": {"p50": st("p50", "t_track"), "p95": st("p95", "t_track"), "max": st("max", "t_track")},
        "tail_rad": {"p50": st("p50", "tail"), "p95": st("p95", "tail"), "max": st("max", "tail")},
        "diverged_fraction": f,
        "diverged_wilson95": [lo, hi],
        "converged_fraction": ps.conv.converged as f64 / ps.conv.arms.max(1) as f64,
        "itc_p50": ps.conv.itc_all.p50,
        "ratio_gm_p50": ps.conv.ratio_gm.p50,
        "rho_eq16": ps.conv.rho_eq16,
        "rho_u_model": ps.conv.rho_u_model,
    })
}

/// best.json: the objective, the best point and the ranking's top `top` points.
pub fn best_json(
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    objective: &Objective,
    order: &[usize],
    top: usize,
) -> serde_json::Value {
    use serde_json::json;
    let best = order
        .first()
        .map(|&i| point_json(axes, &points[i], &stats[i], objective));
    let ranking: Vec<serde_json::Value> = order
        .iter()
        .take(top)
        .map(|&i| point_json(axes, &points[i], &stats[i], objective))
        .collect();
    json!({
        "objective": objective.name(),
        "objective_unit": objective.unit(),
        "minimised": true,
        "ties": "broken by the p95 tail error (worse joint), then the diverged fraction, then the point index",
        "best": best,
        "ranking": ranking,
    })
}

/// trials.csv of a sweep: a leading `point` column, then the run's columns.
pub fn trials_csv(records: &[Vec<ArmRecord>]) -> anyhow::Result<Vec<u8>> {
    trials_csv_plant(records, None)
}

/// trials.csv of a sweep, with each arm's plant at its point (`Plan::plant_of`) when `points`
/// is given (`--rows-plant`).
pub fn trials_csv_plant(
    records: &[Vec<ArmRecord>],
    points: Option<&[Point]>,
) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(run::trials_header_plant(true, points.is_some()))?;
    for (p, recs) in records.iter().enumerate() {
        for r in recs {
            let plant = points.map(|pts| pts[p].plan.plant_of(r.arm));
            run::write_arm_rows_plant(&mut w, Some(p as u64), r.arm, r, plant.as_ref())?;
        }
    }
    Ok(w.into_inner()?)
}
