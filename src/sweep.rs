//! `sweep`: a grid over numeric configuration keys, every point a Monte Carlo run of
//! `arms_per_point` arms. Arm `i` of every point uses sample index `i`, so its initial states,
//! perturbed plant and noise are the same at every point (common random numbers): differences
//! between points are the parameters', not the draws'.
//!
//! The data path: `--grid` / `[sweep.grid]` → [`Axis`]es (aliases resolved, values parsed) →
//! one validated [`Plan`] per [`Point`] (all checked before anything runs) → one engine batch per
//! group of points that share their [`SimParams`] → records split back by point →
//! [`PointStats`] (per-trial summaries, contraction ratios, iterations to converge) →
//! the [`Objective`]'s ranking. The grid syntax and every output column are in `docs/sweep.md`.

use std::collections::BTreeMap;

use crate::config::{self, Config, ConfigError};
use crate::engine::Engine;
use crate::output::{self, TrialStats, METRIC_NAMES};
use crate::plan::Plan;
use crate::progress::Progress;
use crate::rollout::SimParams;
use crate::runner::{self, ArmRecord};
use crate::stats::{wilson95, Summary};

/// Most grid points a sweep may have.
pub const MAX_POINTS: usize = 100_000;

/// A problem with the grid or the sweep's options, naming the flag or key and the bad value.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{origin} {key}={raw}: {msg}")]
    BadAxis {
        /// `--grid` or `[sweep.grid]`.
        origin: String,
        key: String,
        raw: String,
        msg: String,
    },
    #[error("--grid {0}: expected KEY=VALUES (e.g. gamma=50,100,200 or a=1:4:7)")]
    BadGridArg(String),
    #[error("no grid: give --grid KEY=VALUES or a [sweep.grid] table")]
    NoGrid,
    #[error("grid axes `{0}` and `{1}` both set `{2}`")]
    Overlap(String, String, String),
    #[error("the grid has {0} points (most allowed: {MAX_POINTS})")]
    TooBig(usize),
    #[error("--arms-per-point {0}: must be 1 to 4294967295 in all (points × arms = {1})")]
    BadArms(u64, u128),
    /// `err` is not marked as the source, so that `{:#}` prints it once.
    #[error("grid point {index} ({params}): {err}")]
    BadPoint {
        index: usize,
        params: String,
        err: ConfigError,
    },
    #[error("--objective {0}: {1}")]
    BadObjective(String, String),
}

/// Where an axis writes its value: a key path, and for an array key one element (0-based) or
/// every element.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Target {
    pub path: String,
    /// `Some(i)`: element `i` of an array key; `None`: the scalar, or every element of an array.
    pub index: Option<usize>,
    /// The key holds whole numbers (e.g. `sim.substeps`).
    pub integer: bool,
}

impl Target {
    /// The key as the docs write it: `law.gamma_p.1` for element 0 (elements numbered from 1).
    pub fn display(&self) -> String {
        match self.index {
            Some(i) => format!("{}.{}", self.path, i + 1),
            None => self.path.clone(),
        }
    }
}

/// One axis of the grid: its name as given, the keys it sets and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub name: String,
    pub targets: Vec<Target>,
    pub values: Vec<f64>,
}

/// The short names of `--grid` (see `docs/sweep.md`): name → key paths (a trailing `.N` is
/// element N, numbered from 1, of an array key; an array key without it sets every element).
pub const ALIASES: [(&str, &[&str]); 13] = [
    ("gamma", &["law.gamma_p", "law.gamma_d"]),
    ("gamma_p", &["law.gamma_p"]),
    ("gamma_d", &["law.gamma_d"]),
    ("gamma1", &["law.gamma_p.1", "law.gamma_d.1"]),
    ("gamma2", &["law.gamma_p.2", "law.gamma_d.2"]),
    ("gamma_p1", &["law.gamma_p.1"]),
    ("gamma_p2", &["law.gamma_p.2"]),
    ("gamma_d1", &["law.gamma_d.1"]),
    ("gamma_d2", &["law.gamma_d.2"]),
    ("a", &["law.a"]),
    ("h", &["law.h"]),
    ("mismatch", &["plant.mismatch"]),
    ("dt", &["sim.dt"]),
];

fn is_number(v: &toml::Value) -> bool {
    matches!(v, toml::Value::Integer(_) | toml::Value::Float(_))
}

/// Resolves one key path (no alias) to a target, or says why not.
fn resolve_path(schema: &toml::Table, key: &str) -> Result<Target, String> {
    if key.starts_with("sweep.") || key == "sweep" {
        return Err(format!("`{key}` cannot be a grid axis"));
    }
    if key == "sim.arms" {
        return Err("`sim.arms` cannot be a grid axis (use --arms-per-point)".into());
    }
    if let Some(v) = config::get_path(schema, key) {
        return match v {
            toml::Value::Integer(_) => Ok(Target {
                path: key.into(),
                index: None,
                integer: true,
            }),
            toml::Value::Float(_) => Ok(Target {
                path: key.into(),
                index: None,
                integer: false,
            }),
            toml::Value::Array(a) if a.iter().all(is_number) => Ok(Target {
                path: key.into(),
                index: None,
                integer: false,
            }),
            toml::Value::Table(_) => Err(format!("`{key}` is a table, not a numeric key")),
            _ => Err(format!("`{key}` is not a numeric key")),
        };
    }
    if let Some((parent, last)) = key.rsplit_once('.') {
        if let (Ok(n), Some(toml::Value::Array(a))) =
            (last.parse::<usize>(), config::get_path(schema, parent))
        {
            if !a.iter().all(is_number) {
                return Err(format!("`{parent}` is not a numeric key"));
            }
            if n == 0 || n > a.len() {
                return Err(format!(
                    "`{parent}` has elements .1 to .{} (numbered from 1), not .{n}",
                    a.len()
                ));
            }
            return Ok(Target {
                path: parent.into(),
                index: Some(n - 1),
                integer: false,
            });
        }
    }
    Err(format!("unknown config key `{key}`"))
}

/// The targets of an axis name: an alias, or a key path.
pub fn resolve_key(key: &str) -> Result<Vec<Target>, String> {
    let schema = config::schema();
    match ALIASES.iter().find(|(a, _)| *a == key) {
        Some((_, paths)) => paths.iter().map(|p| resolve_path(&schema, p)).collect(),
        None => Ok(vec![resolve_path(&schema, key)?]),
    }
}

fn parse_number(s: &str) -> Result<f64, String> {
    let t = s.trim();
    if t.is_empty() {
        return Err("empty value".into());
    }
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!("`{t}` is not a finite number")),
        Err(_) => Err(format!("`{t}` is not a number")),
    }
}

/// Parses `v1,v2,...` or `start:stop:count` (`count` values evenly spaced, both ends included).
pub fn parse_values(raw: &str) -> Result<Vec<f64>, String> {
    let raw = raw.trim();
    if raw.is_empty() {
        return Err("no values (give v1,v2,... or start:stop:count)".into());
    }
    if raw.contains(':') {
        let parts: Vec<&str> = raw.split(':').collect();
        if parts.len() != 3 {
            return Err("a range is start:stop:count".into());
        }
        let start = parse_number(parts[0])?;
        let stop = parse_number(parts[1])?;
        let count: u64 = parts[2]
            .trim()
            .parse()
            .map_err(|_| format!("count `{}` is not a whole number", parts[2].trim()))?;
        if count == 0 {
            return Err("count 0: a range needs at least one value".into());
        }
        if count > MAX_POINTS as u64 {
            return Err(format!("count {count} is too large"));
        }
        if count == 1 {
            return Ok(vec![start]);
        }
        let n = (count - 1) as f64;
        return Ok((0..count)
            .map(|i| {
                if i == count - 1 {
                    stop
                } else {
                    start + (stop - start) * i as f64 / n
                }
            })
            .collect());
    }
    raw.split(',').map(parse_number).collect()
}

/// Parses the values of a `[sweep.grid]` entry: an array of numbers, a number, or a string in
/// the `--grid` syntax.
fn values_of_toml(v: &toml::Value) -> Result<Vec<f64>, String> {
    match v {
        toml::Value::Array(a) => {
            if a.is_empty() {
                return Err("no values (empty array)".into());
            }
            a.iter()
                .map(|x| match x {
                    toml::Value::Integer(i) => Ok(*i as f64),
                    toml::Value::Float(f) if f.is_finite() => Ok(*f),
                    other => Err(format!("`{other}` is not a finite number")),
                })
                .collect()
        }
        toml::Value::Integer(i) => Ok(vec![*i as f64]),
        toml::Value::Float(f) if f.is_finite() => Ok(vec![*f]),
        toml::Value::String(s) => parse_values(s),
        other => Err(format!(
            "`{other}` is not a number, an array or a range string"
        )),
    }
}

fn check_integer(axis: &Axis) -> Result<(), String> {
    if axis.targets.iter().any(|t| t.integer) {
        for v in &axis.values {
            if v.fract() != 0.0 || *v < 0.0 || *v > u32::MAX as f64 {
                return Err(format!("`{v}`: this key takes whole numbers ≥ 0"));
            }
        }
    }
    Ok(())
}

/// One axis from `KEY=VALUES` (`--grid`).
pub fn parse_grid_arg(arg: &str) -> Result<Axis, SweepError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| SweepError::BadGridArg(arg.to_string()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(SweepError::BadGridArg(arg.to_string()));
    }
    let bad = |msg: String| SweepError::BadAxis {
        origin: "--grid".into(),
        key: key.into(),
        raw: raw.into(),
        msg,
    };
    let targets = resolve_key(key).map_err(bad)?;
    let values = parse_values(raw).map_err(bad)?;
    let axis = Axis {
        name: key.into(),
        targets,
        values,
    };
    check_integer(&axis).map_err(bad)?;
    Ok(axis)
}

/// The axes of `[sweep.grid]`, in key order.
pub fn axes_from_config(grid: &BTreeMap<String, toml::Value>) -> Result<Vec<Axis>, SweepError> {
    grid.iter()
        .map(|(key, v)| {
            let bad = |msg: String| SweepError::BadAxis {
                origin: "[sweep.grid]".into(),
                key: key.clone(),
                raw: v.to_string(),
                msg,
            };
            let targets = resolve_key(key).map_err(bad)?;
            let values = values_of_toml(v).map_err(bad)?;
            let axis = Axis {
                name: key.clone(),
                targets,
                values,
            };
            check_integer(&axis).map_err(bad)?;
            Ok(axis)
        })
        .collect()
}

/// The grid: the file's axes, each replaced by a `--grid` axis of the same name, then the
/// other `--grid` axes in order. Checks that no two axes set the same key.
pub fn combine_axes(file: Vec<Axis>, cli: Vec<Axis>) -> Result<Vec<Axis>, SweepError> {
    let mut axes = file;
    for a in cli {
        match axes.iter_mut().find(|x| x.name == a.name) {
            Some(x) => *x = a,
            None => axes.push(a),
        }
    }
    if axes.is_empty() {
        return Err(SweepError::NoGrid);
    }
    for (i, a) in axes.iter().enumerate() {
        for b in &axes[i + 1..] {
            for ta in &a.targets {
                for tb in &b.targets {
                    let clash = ta.path == tb.path
                        && (ta.index.is_none() || tb.index.is_none() || ta.index == tb.index);
                    if clash {
                        let key = if ta.index.is_some() { ta } else { tb };
                        return Err(SweepError::Overlap(
                            a.name.clone(),
                            b.name.clone(),
                            key.display(),
                        ));
                    }
                }
            }
        }
    }
    let n = axes
        .iter()
        .try_fold(1usize, |acc, a| acc.checked_mul(a.values.len()))
        .unwrap_or(usize::MAX);
    if n > MAX_POINTS {
        return Err(SweepError::TooBig(n));
    }
    Ok(axes)
}

/// Every grid point's values, one per axis; the last axis varies fastest.
pub fn grid_points(axes: &[Axis]) -> Vec<Vec<f64>> {
    let mut pts: Vec<Vec<f64>> = vec![Vec::new()];
    for a in axes {
        pts = pts
            .into_iter()
            .flat_map(|p| {
                a.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(*v);
                    q
                })
            })
            .collect();
    }
    pts
}

fn get_path_mut<'a>(table: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Value> {
    let mut parts = path.split('.');
    let mut cur = table.get_mut(parts.next()?)?;
    for p in parts {
        cur = cur.as_table_mut()?.get_mut(p)?;
    }
    Some(cur)
}

/// Writes `v` at `target` in a config table.
pub fn apply(table: &mut toml::Table, target: &Target, v: f64) -> Result<(), ConfigError> {
    let value = if target.integer {
        toml::Value::Integer(v as i64)
    } else {
        toml::Value::Float(v)
    };
    match get_path_mut(table, &target.path) {
        Some(toml::Value::Array(a)) => match target.index {
            Some(i) if i < a.len() => a[i] = value,
            Some(_) => return Err(ConfigError::UnknownKey(target.display())),
            None => a.iter_mut().for_each(|x| *x = value.clone()),
        },
        Some(slot) => *slot = value,
        None => config::set_path(table, &target.path, value)?,
    }
    Ok(())
}

/// `name=value, ...` of a point, for messages and tables.
pub fn point_label(axes: &[Axis], values: &[f64]) -> String {
    axes.iter()
        .zip(values)
        .map(|(a, v)| format!("{}={}", a.name, v))
        .collect::<Vec<_>>()
        .join(", ")
}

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
    let pts = grid_points(axes);
    let total = pts.len() as u128 * arms_per_point as u128;
    if arms_per_point == 0 || total > u32::MAX as u128 {
        return Err(SweepError::BadArms(arms_per_point, total));
    }
    let mut table = base.to_table();
    config::set_path(
        &mut table,
        "sim.arms",
        toml::Value::Integer(arms_per_point as i64),
    )
    .expect("sim.arms is a key");
    pts.into_iter()
        .enumerate()
        .map(|(index, values)| {
            let bad = |err: ConfigError| SweepError::BadPoint {
                index,
                params: point_label(axes, &values),
                err,
            };
            let mut t = table.clone();
            for (a, v) in axes.iter().zip(&values) {
                for target in &a.targets {
                    apply(&mut t, target, *v).map_err(bad)?;
                }
            }
            let cfg = config::from_table(&t).map_err(bad)?;
            let plan = Plan::new(cfg).map_err(bad)?;
            Ok(Point {
                index,
                values,
                plan,
            })
        })
        .collect()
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

/// The tail error of a trial: the larger joint's tail sup |e|, rad (`None` if diverged).
pub fn tail_error(r: &ArmRecord, trial: usize) -> Option<f64> {
    r.outcomes[trial]
        .metrics()
        .map(|m| m.tail[0].max(m.tail[1]))
}

/// The trial (0-based) from which the tail error stays below `eps` in every later trial;
/// `None` ("never") when the last trial is not below it or the arm diverged.
pub fn iterations_to_converge(r: &ArmRecord, eps: f64) -> Option<usize> {
    let k = r.outcomes.len();
    let mut first = None;
    for j in (0..k).rev() {
        match tail_error(r, j) {
            Some(e) if e < eps => first = Some(j),
            _ => break,
        }
    }
    first
}

/// The per-trial contraction ratio of an arm's tail error, `e_j / e_{j−1}` (`None` where either
/// trial diverged or `e_{j−1}` = 0).
pub fn contraction_ratio(r: &ArmRecord, trial: usize) -> Option<f64> {
    if trial == 0 {
        return None;
    }
    match (tail_error(r, trial - 1), tail_error(r, trial)) {
        (Some(a), Some(b)) if a > 0.0 => Some(b / a),
        _ => None,
    }
}

/// Convergence statistics of a point.
#[derive(Clone, Debug)]
pub struct Convergence {
    pub arms: usize,
    /// Arms that converged (tail error below ε from some trial on).
    pub converged: usize,
    /// Iterations to converge of the converged arms (trial index, 0-based).
    pub itc: Summary,
    /// The same over every arm with "never" counted as K (worse than any converged arm).
    pub itc_all: Summary,
    /// Per arm, the geometric mean of its contraction ratios over trials 1..K−1.
    pub ratio_gm: Summary,
    /// ρ of eq. 16 as printed and with the U-model's B.
    pub rho_eq16: f64,
    pub rho_u_model: f64,
}

/// Everything computed for one point.
#[derive(Clone, Debug)]
pub struct PointStats {
    pub trials: Vec<TrialStats>,
    /// Per trial, the contraction ratios over arms (empty at trial 0).
    pub ratio: Vec<Summary>,
    pub conv: Convergence,
}

/// The statistics of one point from its records.
pub fn point_stats(plan: &Plan, records: &[ArmRecord]) -> PointStats {
    let k = plan.trials as usize;
    let eps = plan.config.metrics.epsilon;
    let trials = output::trial_stats(records, k);
    let ratio = (0..k)
        .map(|j| {
            let v: Vec<f64> = records
                .iter()
                .filter_map(|r| contraction_ratio(r, j))
                .collect();
            Summary::of(&v)
        })
        .collect();
    let itc_opt: Vec<Option<usize>> = records
        .iter()
        .map(|r| iterations_to_converge(r, eps))
        .collect();
    let conv_v: Vec<f64> = itc_opt.iter().flatten().map(|&j| j as f64).collect();
    let all_v: Vec<f64> = itc_opt
        .iter()
        .map(|o| o.map_or(k as f64, |j| j as f64))
        .collect();
    let gm: Vec<f64> = records
        .iter()
        .filter_map(|r| {
            let logs: Vec<f64> = (1..k)
                .filter_map(|j| contraction_ratio(r, j))
                .filter(|x| *x > 0.0)
                .map(f64::ln)
                .collect();
            (!logs.is_empty()).then(|| (logs.iter().sum::<f64>() / logs.len() as f64).exp())
        })
        .collect();
    PointStats {
        trials,
        ratio,
        conv: Convergence {
            arms: records.len(),
            converged: conv_v.len(),
            itc: Summary::of(&conv_v),
            itc_all: Summary::of(&all_v),
            ratio_gm: Summary::of(&gm),
            rho_eq16: plan.rho.eq16,
            rho_u_model: plan.rho.u_model,
        },
    }
}

/// The statistics named in summary.csv columns and objectives.
pub const STAT_NAMES: [&str; 7] = ["mean", "std", "p5", "p50", "p95", "p99", "max"];

/// A statistic of a [`Summary`] by name.
pub fn stat_of(s: &Summary, name: &str) -> Option<f64> {
    match name {
        "mean" => s.mean,
        "std" => s.std,
        "min" => s.min,
        "p5" => s.p5,
        "p50" | "median" => s.p50,
        "p95" => s.p95,
        "p99" => s.p99,
        "max" => s.max,
        _ => None,
    }
}

/// What a sweep minimises to choose its best point (`--objective`, `docs/sweep.md`).
#[derive(Clone, Debug, PartialEq)]
pub enum Objective {
    /// A statistic of a metric at the last trial; a joint-less metric (`tail`, `sup`, `rms`,
    /// `end`) is the larger of the two joints' statistics.
    Metric { stat: String, metric: String },
    /// The fraction of arms diverged by the last trial.
    Diverged,
    /// A statistic of iterations to converge over every arm ("never" counted as K).
    Iterations { stat: String },
}

impl Objective {
    /// Parses `STAT-METRIC` (e.g. `p95-t-track`, `p50-tail2`), `diverged` or `itc-STAT`.
    pub fn parse(s: &str) -> Result<Objective, SweepError> {
        let bad = |m: &str| SweepError::BadObjective(s.to_string(), m.to_string());
        let known = "expected STAT-METRIC with STAT one of mean, std, p5, p50, p95, p99, max and METRIC one of \
                     t-track, tail, sup, rms, end (the worse joint) or tail1, tail2, sup1, ...; or diverged; or itc-STAT";
        if s == "diverged" {
            return Ok(Objective::Diverged);
        }
        let (stat, metric) = s.split_once('-').ok_or_else(|| bad(known))?;
        if stat == "itc" || stat == "iterations" {
            if !STAT_NAMES.contains(&metric) {
                return Err(bad(known));
            }
            return Ok(Objective::Iterations {
                stat: metric.into(),
            });
        }
        let metric = metric.replace('-', "_");
        let ok_metric = METRIC_NAMES.contains(&metric.as_str())
            || ["tail", "sup", "rms", "end"].contains(&metric.as_str());
        if !STAT_NAMES.contains(&stat) || !ok_metric {
            return Err(bad(known));
        }
        Ok(Objective::Metric {
            stat: stat.into(),
            metric,
        })
    }

    /// The objective's name as `--objective` spells it.
    pub fn name(&self) -> String {
        match self {
            Objective::Metric { stat, metric } => format!("{stat}-{}", metric.replace('_', "-")),
            Objective::Diverged => "diverged".into(),
            Objective::Iterations { stat } => format!("itc-{stat}"),
        }
    }

    /// The objective's unit, for labels.
    pub fn unit(&self) -> &'static str {
        match self {
            Objective::Metric { metric, .. } if metric == "t_track" => "s",
            Objective::Metric { .. } => "rad",
            Objective::Diverged => "fraction",
            Objective::Iterations { .. } => "trials",
        }
    }

    /// The objective's value at a point (smaller is better; `None` when undefined, e.g. every
    /// arm diverged).
    pub fn value(&self, ps: &PointStats) -> Option<f64> {
        let last = ps.trials.last()?;
        match self {
            Objective::Metric { stat, metric } => metric_stat(last, stat, metric),
            Objective::Diverged => Some(last.diverged as f64 / last.arms.max(1) as f64),
            Objective::Iterations { stat } => stat_of(&ps.conv.itc_all, stat),
        }
    }
}

/// A statistic of a metric in one trial's stats (`tail` etc.: the larger joint's).
pub fn metric_stat(ts: &TrialStats, stat: &str, metric: &str) -> Option<f64> {
    let col = |name: &str| {
        METRIC_NAMES
            .iter()
            .position(|m| *m == name)
            .and_then(|i| stat_of(&ts.metrics[i], stat))
    };
    if METRIC_NAMES.contains(&metric) {
        return col(metric);
    }
    match (col(&format!("{metric}1")), col(&format!("{metric}2"))) {
        (Some(a), Some(b)) => Some(a.max(b)),
        _ => None,
    }
}

fn key_order(x: Option<f64>) -> f64 {
    match x {
        Some(v) if v.is_finite() => v,
        _ => f64::INFINITY,
    }
}

/// Point indices from best to worst: the objective, then the p95 tail error at the last trial,
/// then the diverged fraction, then the index.
pub fn rank(objective: &Objective, stats: &[PointStats]) -> Vec<usize> {
    let tie = Objective::Metric {
        stat: "p95".into(),
        metric: "tail".into(),
    };
    let keys: Vec<[f64; 3]> = stats
        .iter()
        .map(|s| {
            [
                key_order(objective.value(s)),
                key_order(tie.value(s)),
                key_order(Objective::Diverged.value(s)),
            ]
        })
        .collect();
    let mut idx: Vec<usize> = (0..stats.len()).collect();
    idx.sort_by(|&a, &b| {
        keys[a]
            .iter()
            .zip(&keys[b])
            .map(|(x, y)| x.total_cmp(y))
            .find(|o| o.is_ne())
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    idx
}

/// The diverged fraction and its Wilson 95% interval of one trial.
pub fn diverged_fraction(ts: &TrialStats) -> (f64, f64, f64) {
    let (lo, hi) = wilson95(ts.diverged, ts.arms);
    (ts.diverged as f64 / ts.arms.max(1) as f64, lo, hi)
}

fn opt(x: Option<f64>) -> String {
    x.map_or(String::new(), output::fmt_f)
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
        row.extend(p.values.iter().map(|v| output::fmt_f(*v)));
        row.push(output::fmt_f(p.plan.rho.eq16));
        row.push(output::fmt_f(p.plan.rho.u_model));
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
            row.extend(p.values.iter().map(|v| output::fmt_f(*v)));
            let (f, lo, hi) = diverged_fraction(ts);
            row.push(ts.trial.to_string());
            row.push(ts.arms.to_string());
            row.push((ts.arms - ts.diverged).to_string());
            row.push(ts.diverged.to_string());
            row.extend([f, lo, hi].map(output::fmt_f));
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
        row.extend(p.values.iter().map(|v| output::fmt_f(*v)));
        row.push(c.arms.to_string());
        row.push(c.converged.to_string());
        row.push((c.arms - c.converged).to_string());
        row.push(output::fmt_f(c.converged as f64 / c.arms.max(1) as f64));
        row.extend([c.itc.mean, c.itc.p5, c.itc.p50, c.itc.p95, c.itc.max].map(opt));
        row.extend([c.ratio_gm.p5, c.ratio_gm.p50, c.ratio_gm.p95].map(opt));
        row.push(output::fmt_f(c.rho_eq16));
        row.push(output::fmt_f(c.rho_u_model));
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

/// Re-runs up to `n` arms of a sweep (spread over the points) on the f64 CPU engine and reports
/// the largest deviation of every metric from what `backend` produced (JSON for manifest.json).
/// Nothing to do when the sweep ran on the CPU.
pub fn verify_on_cpu(
    backend: &str,
    points: &[Point],
    records: &[Vec<ArmRecord>],
    n: u64,
) -> anyhow::Result<serde_json::Value> {
    use serde_json::json;
    if backend == "cpu" || n == 0 || points.is_empty() {
        return Ok(json!({"arms": 0, "note": "not needed: the sweep ran on the CPU reference"}));
    }
    let mut cpu = crate::engine::cpu::CpuEngine::default();
    let mut max_dev = [0.0f64; METRIC_NAMES.len()];
    let mut diverged_mismatch = 0usize;
    let mut checked = Vec::new();
    for k in 0..n as usize {
        let p = k * points.len() / n as usize;
        let recs = &records[p];
        if recs.is_empty() {
            continue;
        }
        let r = &recs[k % recs.len()];
        let plan = &points[p].plan;
        let out = cpu.run_batch(&plan.sim, &[plan.job(r.arm)], &Progress::hidden())?;
        for (a, b) in r.outcomes.iter().zip(&out[0]) {
            match (a.metrics(), b.metrics()) {
                (Some(a), Some(b)) => {
                    let (va, vb) = (output::metric_values(a), output::metric_values(b));
                    for i in 0..max_dev.len() {
                        max_dev[i] = max_dev[i].max((va[i] - vb[i]).abs());
                    }
                }
                (None, None) => {}
                _ => diverged_mismatch += 1,
            }
        }
        checked.push(json!([p, r.arm]));
    }
    let dev: serde_json::Map<String, serde_json::Value> = METRIC_NAMES
        .iter()
        .zip(max_dev)
        .map(|(m, d)| (m.to_string(), json!(d)))
        .collect();
    Ok(json!({
        "arms": checked.len(),
        "checked": checked,
        "max_abs_deviation": dev,
        "diverged_mismatches": diverged_mismatch,
        "note": "[point, arm] pairs re-run on the f64 CPU engine; deviations in the units of trials.csv",
    }))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rollout::{TrialMetrics, TrialOutcome};
    use nalgebra::Vector4;

    #[test]
    fn ranges_and_lists() {
        assert_eq!(
            parse_values("1:4:7").unwrap(),
            [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
        );
        assert_eq!(parse_values("5:9:1").unwrap(), [5.0]);
        assert_eq!(parse_values(" 50, 100,200 ").unwrap(), [50.0, 100.0, 200.0]);
        assert!(parse_values("1:4:0").unwrap_err().contains("count 0"));
        assert!(parse_values("1,inf").is_err());
        assert!(parse_values("").is_err());
    }

    #[test]
    fn aliases_and_elements() {
        let t = resolve_key("gamma").unwrap();
        assert_eq!(t.len(), 2);
        assert!(t.iter().all(|t| t.index.is_none()));
        let t = resolve_key("gamma_d2").unwrap();
        assert_eq!(t[0].path, "law.gamma_d");
        assert_eq!(t[0].index, Some(1));
        assert!(resolve_key("sim.substeps").unwrap()[0].integer);
        assert!(resolve_key("nominal.m2").is_ok());
        assert!(resolve_key("init.sigma.5").is_err());
        assert!(resolve_key("law.rectify").is_err());
    }

    #[test]
    fn apply_sets_one_element_or_all() {
        let mut t = Config::default().to_table();
        let g = resolve_key("gamma_p2").unwrap();
        apply(&mut t, &g[0], 7.0).unwrap();
        let c = config::from_table(&t).unwrap();
        assert_eq!(c.law.gamma_p, [200.0, 7.0]);
        for tg in resolve_key("gamma").unwrap() {
            apply(&mut t, &tg, 3.0).unwrap();
        }
        let c = config::from_table(&t).unwrap();
        assert_eq!((c.law.gamma_p, c.law.gamma_d), ([3.0; 2], [3.0; 2]));
        apply(&mut t, &resolve_key("nominal.m1").unwrap()[0], 1.5).unwrap();
        assert_eq!(config::from_table(&t).unwrap().nominal.m1, Some(1.5));
    }

    #[test]
    fn points_last_axis_fastest() {
        let ax = |n: &str, v: &[f64]| Axis {
            name: n.into(),
            targets: vec![],
            values: v.to_vec(),
        };
        let p = grid_points(&[ax("x", &[1.0, 2.0]), ax("y", &[10.0, 20.0, 30.0])]);
        assert_eq!(p.len(), 6);
        assert_eq!(p[1], [1.0, 20.0]);
        assert_eq!(p[3], [2.0, 10.0]);
    }

    fn rec(tails: &[Option<f64>]) -> ArmRecord {
        ArmRecord {
            arm: 0,
            x0: vec![Vector4::zeros(); tails.len()],
            outcomes: tails
                .iter()
                .map(|t| match t {
                    Some(e) => TrialOutcome::Done(TrialMetrics {
                        tail: [*e, e / 2.0],
                        ..Default::default()
                    }),
                    None => TrialOutcome::Diverged,
                })
                .collect(),
        }
    }

    #[test]
    fn convergence_definitions() {
        let r = rec(&[Some(1.0), Some(0.005), Some(0.02), Some(0.004), Some(0.001)]);
        assert_eq!(iterations_to_converge(&r, 0.01), Some(3));
        assert_eq!(contraction_ratio(&r, 1), Some(0.005));
        assert_eq!(contraction_ratio(&r, 0), None);
        assert_eq!(
            iterations_to_converge(&rec(&[Some(0.001), Some(0.5)]), 0.01),
            None
        );
        assert_eq!(
            iterations_to_converge(&rec(&[Some(0.001), None]), 0.01),
            None
        );
        assert_eq!(
            iterations_to_converge(&rec(&[Some(0.001), Some(0.002)]), 0.01),
            Some(0)
        );
    }

    #[test]
    fn objectives_parse() {
        assert_eq!(
            Objective::parse("p95-t-track").unwrap().name(),
            "p95-t-track"
        );
        assert_eq!(Objective::parse("p50-tail2").unwrap().name(), "p50-tail2");
        assert_eq!(Objective::parse("diverged").unwrap(), Objective::Diverged);
        assert!(Objective::parse("itc-p50").is_ok());
        assert!(Objective::parse("p97-t-track").is_err());
        assert!(Objective::parse("p95-speed").is_err());
    }

    #[test]
    fn batched_points_match_single_runs_and_verify_is_zero_on_cpu() {
        let mut c = Config::default();
        c.sim.t_end = 0.2;
        c.sim.trials = 2;
        let axes = vec![parse_grid_arg("gamma=100,200").unwrap()];
        let points = build_points(&c, &axes, 3).unwrap();
        let mut eng = crate::engine::cpu::CpuEngine::default();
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
        let v = verify_on_cpu("gpu", &points, &run.records, 4).unwrap();
        assert_eq!(v["arms"], 4);
        assert_eq!(v["max_abs_deviation"]["t_track"], 0.0);
        assert_eq!(v["diverged_mismatches"], 0);
    }
}
