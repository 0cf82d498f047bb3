//! `sweep`: a grid over numeric configuration keys, every point a Monte Carlo run of
//! `arms_per_point` arms. Arm `i` of every point uses sample index `i`, so its initial states,
//! perturbed plant and noise are the same at every point (common random numbers): differences
//! between points are the parameters', not the draws'.
//!
//! The data path: `--grid` / `[sweep.grid]` → `Axis`es → one validated
//! [`Plan`] per [`Point`] (all checked before anything runs) → one engine batch per group of
//! points that share their [`SimParams`] → records split back by point. Statistics over them
//! (`stats::convergence`, `stats::objective`) and the files (`output::sweep`) live above.

use crate::engine::progress::Progress;
use crate::engine::Engine;
use crate::physics::rollout::SimParams;
use crate::setup::config::{Config, ConfigError};
use crate::setup::plan::Plan;
use crate::setup::table;
use crate::study::grid::{grid_points, point_label, Axis, SweepError};
use crate::study::runner::{self, ArmRecord};

/// One grid point: its axis values and its validated plan.
#[derive(Clone, Debug)]
pub struct Point {
    pub index: usize,
    pub values: Vec<f64>,
    pub plan: Plan,
}

/// Validates every grid point of `base` (with `sim.arms = arms_per_point`) before anything runs.
pub fn build_points(
    base: &Config,
    axes: &[Axis],
    arms_per_point: u64,
) -> Result<Vec<Point>, SweepError> {
    let points = points_at(base, axes, grid_points(axes), arms_per_point)?;
    check_axes_matter(axes, &points)?;
    Ok(points)
}

/// Validates the points of `base` at the given axis values (one vector per point, in the axes'
/// order; a tune's candidates), with `sim.arms = arms_per_point`.
pub fn points_at(
    base: &Config,
    axes: &[Axis],
    pts: Vec<Vec<f64>>,
    arms_per_point: u64,
) -> Result<Vec<Point>, SweepError> {
    let total = pts.len() as u128 * arms_per_point as u128;
    if arms_per_point == 0 || total > u32::MAX as u128 {
        return Err(SweepError::BadArms(arms_per_point, total));
    }
    let mut table = base.to_table();
    table::set_path(
        &mut table,
        "sim.arms",
        toml::Value::Integer(arms_per_point as i64),
    )
    .expect("sim.arms is a key");
    let points = pts
        .into_iter()
        .enumerate()
        .map(|(index, values)| {
            let bad = |err: ConfigError| SweepError::BadPoint {
                index,
                params: point_label(axes, &values),
                err,
            };
            let mut t = table.clone();
            for (a, v) in axes.iter().zip(&values) {
                a.apply(&mut t, *v).map_err(bad)?;
            }
            let cfg = table::from_table(&t).map_err(bad)?;
            let plan = Plan::new(cfg).map_err(bad)?;
            Ok(Point {
                index,
                values,
                plan,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    Ok(points)
}

/// What a point simulates and measures: its shared parameters, trial count, metric settings and
/// the jobs of its first and last arm (initial states, perturbed plant, gains, windows).
fn fingerprint(p: &Point) -> impl PartialEq + '_ {
    let m = &p.plan.config.metrics;
    (
        p.plan.sim,
        p.plan.trials,
        [m.tol, m.tail, m.epsilon],
        p.plan.job(0),
        p.plan.job(p.plan.arms - 1),
    )
}

/// Refuses an axis along which every point simulates and measures the same thing, whatever the
/// other axes' values (`a` with `law.rectify = "fixed"`, say): it would only multiply the work
/// and make ties look like findings.
pub fn check_axes_matter(axes: &[Axis], points: &[Point]) -> Result<(), SweepError> {
    // Points are in row-major order, the last axis fastest: axis k has stride Π n_{k+1..}.
    let sizes: Vec<usize> = axes.iter().map(|a| a.values.len()).collect();
    for (k, axis) in axes.iter().enumerate() {
        if sizes[k] < 2 {
            continue;
        }
        let stride: usize = sizes[k + 1..].iter().product();
        let inert = points
            .iter()
            .filter(|p| (p.index / stride).is_multiple_of(sizes[k]))
            .all(|p0| {
                let f0 = fingerprint(p0);
                (1..sizes[k]).all(|v| fingerprint(&points[p0.index + v * stride]) == f0)
            });
        if inert {
            return Err(SweepError::InertAxis {
                axis: axis.name.clone(),
                reason: inert_reason(axis, &points[0].plan.config),
            });
        }
    }
    Ok(())
}

/// Why an axis changes nothing, in the terms of the configuration where a rule is known.
fn inert_reason(axis: &Axis, c: &Config) -> String {
    use crate::physics::law::Rectify;
    use crate::setup::config::InitKind;
    let sets = |key: &str| axis.targets.iter().any(|t| t.path == key);
    if sets("law.a") && c.law.rectify == Rectify::Fixed {
        return "law.rectify = \"fixed\" holds the window at h in every trial, so law.a changes nothing".into();
    }
    if (sets("law.a") || sets("law.h")) && c.law.rectify == Rectify::None {
        return "law.rectify = \"none\" has no rectifying term, so its window (law.a, law.h) changes nothing".into();
    }
    if sets("init.half_width") && c.init.kind != InitKind::Box {
        return "init.half_width is read only with init.kind = \"box\"".into();
    }
    if sets("init.sigma") && c.init.kind != InitKind::Gaussian {
        return "init.sigma is read only with init.kind = \"gaussian\"".into();
    }
    "every value gives the same simulated arms and metrics under this configuration".into()
}

/// The records of every point (arm = sample index within the point) and the engine's totals.
pub struct SweepRun {
    pub records: Vec<Vec<ArmRecord>>,
    pub engine_seconds: f64,
    pub arm_steps: u64,
    /// Engine batches run (one per group of points sharing their `SimParams` and trial count).
    pub batches: usize,
}

/// Groups of point indices that can share one engine batch.
pub fn batch_groups(points: &[Point]) -> Vec<Vec<usize>> {
    let mut groups: Vec<(SimParams, u32, Vec<usize>)> = Vec::new();
    for p in points {
        match groups
            .iter_mut()
            .find(|(s, k, _)| *s == p.plan.sim && *k == p.plan.trials)
        {
            Some(g) => g.2.push(p.index),
            None => groups.push((p.plan.sim, p.plan.trials, vec![p.index])),
        }
    }
    groups.into_iter().map(|g| g.2).collect()
}

/// Runs every point's arms, all points of a group in one batch.
pub fn run_points(
    engine: &mut dyn Engine,
    points: &[Point],
    arms: u64,
    chunk: u64,
    progress: &Progress,
) -> anyhow::Result<SweepRun> {
    let groups = batch_groups(points);
    let mut records: Vec<Vec<ArmRecord>> = vec![Vec::new(); points.len()];
    let mut engine_seconds = 0.0;
    for g in &groups {
        let make = |i: u64| points[g[(i / arms) as usize]].plan.job(i % arms);
        let plan = &points[g[0]].plan;
        let res = runner::run_jobs(engine, plan, g.len() as u64 * arms, chunk, &make, progress)?;
        engine_seconds += res.engine_seconds;
        for mut r in res.records {
            let p = g[(r.arm / arms) as usize];
            r.arm %= arms;
            records[p].push(r);
        }
    }
    Ok(SweepRun {
        records,
        engine_seconds,
        arm_steps: progress.done(),
        batches: groups.len(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::cpu::CpuEngine;
    use crate::setup::config::Config;
    use crate::study::grid::parse_grid_arg;
    use crate::study::verify::verify_on_cpu;

    #[test]
    fn batched_points_match_single_runs_and_verify_is_zero_on_cpu() {
        let mut c = Config::default();
        c.sim.t_end = 0.2;
        c.sim.trials = 2;
        let axes = vec![parse_grid_arg("gamma=100,200").unwrap()];
        let points = build_points(&c, &axes, 3).unwrap();
        let mut eng = CpuEngine::default();
        let run = run_points(&mut eng, &points, 3, 2, &Progress::hidden()).unwrap();
        assert_eq!(run.batches, 1);
        for (p, recs) in points.iter().zip(&run.records) {
            assert_eq!(recs.len(), 3);
            let alone = eng
                .run_batch(&p.plan.sim, &[p.plan.job(2)], &Progress::hidden())
                .unwrap();
            assert_eq!(recs[2].arm, 2);
            assert_eq!(recs[2].outcomes, alone[0]);
        }
        let v = verify_on_cpu(crate::engine::EngineKind::Gpu, &points, &run.records, 4).unwrap();
        assert_eq!(v["arms"], 4);
        assert_eq!(v["max_abs"]["t_track"], 0.0);
        assert_eq!(v["divergence_flags_disagree"], 0);
        assert_eq!(v["within_tolerance"], true);
    }
}
