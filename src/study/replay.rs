//! Replay (`trace --from DIR --arm I [--point P]`): the [`Plan`] of a finished `run` or `sweep`
//! rebuilt from its output directory, so that `plan.job(arm)` is the [`ArmJob`] the run had
//! (initial states of every trial and the one after the last, perturbed plant, noise, for a
//! sweep the point's parameters); and that arm's rows of DIR/trials.csv, to check the replay.
//!
//! What is read: manifest.json (`tool`, `version`, `command`, the resolved `config`; for a sweep
//! also `axes` and `arms_per_point`), points.csv for a sweep (the point's axis values, checked
//! against the axes) and trials.csv or, for a study written with `--rows parquet`,
//! trials.parquet (the arm's initial states, checked bit for bit against the redrawn ones, and
//! its metrics; the Parquet row groups whose statistics rule the arm out are skipped).

use std::path::{Path, PathBuf};

use crate::study::manifest::Manifest;
use anyhow::anyhow;
use nalgebra::Vector4;
use parquet::file::metadata::RowGroupMetaData;
use parquet::file::reader::{FileReader, SerializedFileReader};
use parquet::file::statistics::Statistics;
use parquet::record::{Field, Row};

use crate::engine::EngineKind;
use crate::physics::metric::{metric_values, METRIC_COUNT, METRIC_NAMES};
use crate::physics::rollout::TrialOutcome;
use crate::setup::config::Config;
use crate::setup::plan::{ArmJob, Plan};
use crate::study::grid::{grid_points, point_label, resolve_key, Axis};
use crate::study::points::build_points;

/// One arm of a finished run or sweep, ready to be traced.
#[derive(Clone, Debug)]
pub struct Replay {
    pub dir: PathBuf,
    /// `run` or `sweep`: the command that wrote `dir`.
    pub command: String,
    /// The ilcsweep version that wrote `dir`.
    pub version: String,
    /// Where the run's arms ran (`cpu`, `gpu`, `gpu+cpu`); `None` if its manifest does not say.
    pub backend: Option<EngineKind>,
    /// The run's plan (a sweep's: the point's).
    pub plan: Plan,
    /// The arm: trials.csv's `arm` column (from 0).
    pub arm: u64,
    /// A sweep's point: points.csv's `point` (from 0) and its `name=value, ...`.
    pub point: Option<(u64, String)>,
}

/// One row of DIR/trials.csv: the trial's initial state and metrics (`None`: diverged).
#[derive(Clone, Debug, PartialEq)]
pub struct RecordedTrial {
    pub x0: Vector4<f64>,
    pub metrics: Option<[f64; METRIC_COUNT]>,
}

pub use crate::study::manifest::Agreement;

impl Replay {
    /// The run's backend as its manifest names it (`?` if it does not).
    pub fn backend_name(&self) -> &'static str {
        self.backend.map_or("?", EngineKind::name)
    }

    /// The file the arm's recorded rows are read from: trials.csv, else trials.parquet.
    pub fn rows_file(&self) -> &'static str {
        if self.dir.join("trials.csv").exists() || !self.dir.join("trials.parquet").exists() {
            "trials.csv"
        } else {
            "trials.parquet"
        }
    }
}

fn from_flag(dir: &Path) -> String {
    format!("--from {}", dir.display())
}

/// Rebuilds arm `arm` (and for a sweep point `point`) of the run or sweep in `dir`.
pub fn open(dir: &Path, arm: u64, point: Option<u64>) -> anyhow::Result<Replay> {
    let from = from_flag(dir);
    let man = read_manifest(dir)?;
    let command = man.command.clone();
    let (plan, point) = match command.as_str() {
        "run" => {
            if let Some(p) = point {
                crate::usage!("--point {p}: {} is a run, which has no grid points", dir.display());
            }
            let plan = Plan::new(config_of(&from, &man)?)
                .map_err(|e| anyhow!("{from}: its configuration does not validate here: {e}"))?;
            (plan, None)
        }
        "sweep" => {
            let (plan, p) = sweep_point(dir, &man, point)?;
            (plan, Some(p))
        }
        other => crate::usage!(
            "{from}: manifest.json is of `{other}`; only the arms of a run or a sweep can be replayed"
        ),
    };
    if arm >= plan.arms {
        crate::usage!(
            "--arm {arm}: {} has arms 0 to {}{}",
            dir.display(),
            plan.arms - 1,
            if point.is_some() {
                " at each point"
            } else {
                ""
            }
        );
    }
    Ok(Replay {
        dir: dir.to_path_buf(),
        command,
        version: man.version.clone().unwrap_or_else(|| "?".into()),
        backend: man.backend,
        plan,
        arm,
        point,
    })
}

/// DIR/manifest.json, refused unless ilcsweep wrote it.
fn read_manifest(dir: &Path) -> anyhow::Result<Manifest> {
    let from = from_flag(dir);
    if !dir.is_dir() {
        crate::usage!("{from}: no such directory");
    }
    Ok(Manifest::read(
        dir,
        &from,
        "not the output of an ilcsweep run or sweep",
    )?)
}

/// The manifest's resolved configuration (a sweep's: before the grid was applied).
fn config_of(from: &str, man: &Manifest) -> anyhow::Result<Config> {
    man.config
        .clone()
        .ok_or_else(|| anyhow!("{from}: manifest.json has no `config`"))
}

/// The sweep's axes from its manifest, each resolved again and checked against the keys the
/// manifest says it set.
fn axes_of(from: &str, man: &Manifest) -> anyhow::Result<Vec<Axis>> {
    let bad = || anyhow!("{from}: manifest.json has no valid `axes`");
    let list = man.axes.as_ref().ok_or_else(bad)?;
    let mut axes = Vec::new();
    for a in list {
        let name = &a.name;
        let targets =
            resolve_key(name).map_err(|e| anyhow!("{from}: manifest.json axis {name}: {e}"))?;
        let ours: Vec<String> = targets.iter().map(|t| t.display()).collect();
        if ours != a.keys {
            crate::usage!(
                "{from}: axis `{name}` set {} in that sweep but sets {} in this version",
                a.keys.join(", "),
                ours.join(", ")
            );
        }
        axes.push(Axis {
            name: name.clone(),
            targets,
            values: a.values.clone(),
            labels: a.labels.clone().unwrap_or_default(),
        });
    }
    if axes.is_empty() || axes.iter().any(|a| a.values.is_empty()) {
        return Err(bad());
    }
    Ok(axes)
}

/// The plan of grid point `point` of the sweep in `dir`, built as the sweep built it
/// ([`build_points`] on the manifest's base configuration, the point's axis values).
fn sweep_point(
    dir: &Path,
    man: &Manifest,
    point: Option<u64>,
) -> anyhow::Result<(Plan, (u64, String))> {
    let from = from_flag(dir);
    let axes = axes_of(&from, man)?;
    let all = grid_points(&axes);
    let n = all.len() as u64;
    let p = match point {
        None => crate::usage!(
            "--point: {} is a sweep of {n} grid points; give --point P (0 to {})",
            dir.display(),
            n - 1
        ),
        Some(p) if p >= n => crate::usage!(
            "--point {p}: {} has grid points 0 to {}",
            dir.display(),
            n - 1
        ),
        Some(p) => p,
    };
    let values = &all[p as usize];
    check_points_csv(dir, &axes, p, values)?;
    let arms = man
        .arms_per_point
        .ok_or_else(|| anyhow!("{from}: manifest.json has no `arms_per_point`"))?;
    let one: Vec<Axis> = axes
        .iter()
        .zip(values)
        .map(|(a, v)| Axis {
            values: vec![*v],
            ..a.clone()
        })
        .collect();
    let base = config_of(&from, man)?;
    let plan = build_points(&base, &one, arms)
        .map_err(|e| anyhow!("{from}: {e}"))?
        .swap_remove(0)
        .plan;
    Ok((plan, (p, point_label(&axes, values))))
}

/// Checks that points.csv's row `p` has `values` in the axis columns.
fn check_points_csv(dir: &Path, axes: &[Axis], p: u64, values: &[f64]) -> anyhow::Result<()> {
    let from = from_flag(dir);
    let mut rd = csv::Reader::from_path(dir.join("points.csv"))
        .map_err(|_| anyhow!("{from}: no points.csv"))?;
    let head = rd.headers()?.clone();
    let cols = axes
        .iter()
        .map(|a| {
            column(&head, &a.name)
                .ok_or_else(|| anyhow!("{from}: points.csv has no column {}", a.name))
        })
        .collect::<anyhow::Result<Vec<usize>>>()?;
    let pc =
        column(&head, "point").ok_or_else(|| anyhow!("{from}: points.csv has no column point"))?;
    for rec in rd.records() {
        let rec = rec.map_err(|e| anyhow!("{from}: points.csv: {e}"))?;
        if rec.get(pc) != Some(p.to_string().as_str()) {
            continue;
        }
        // As points.csv writes them: a categorical axis's word, a number's shortest form.
        let differs = cols
            .iter()
            .zip(axes.iter().zip(values))
            .any(|(&c, (a, v))| match rec.get(c) {
                Some(s) if a.is_categorical() => s != a.value_text(*v),
                Some(s) => s.parse::<f64>().ok() != Some(*v),
                None => true,
            });
        if differs {
            crate::usage!(
                "{from}: points.csv has other values for point {p} than manifest.json's axes ({})",
                point_label(axes, values)
            );
        }
        return Ok(());
    }
    crate::usage!("{from}: points.csv has no point {p}")
}

fn column(head: &csv::StringRecord, name: &str) -> Option<usize> {
    head.iter().position(|h| h == name)
}

/// The columns of trials.csv a replay reads.
struct TrialColumns {
    arm: usize,
    point: Option<usize>,
    x0: Vec<usize>,
    metrics: Vec<usize>,
    diverged: usize,
}

impl TrialColumns {
    fn find(from: &str, head: &csv::StringRecord, sweep: bool) -> anyhow::Result<Self> {
        let col = |name: &str| {
            column(head, name).ok_or_else(|| anyhow!("{from}: trials.csv has no column {name}"))
        };
        let many = |names: &[&str]| names.iter().map(|n| col(n)).collect::<anyhow::Result<_>>();
        Ok(TrialColumns {
            arm: col("arm")?,
            point: if sweep { Some(col("point")?) } else { None },
            x0: many(&["q1_0", "q2_0", "qd1_0", "qd2_0"])?,
            metrics: many(&METRIC_NAMES)?,
            diverged: col("diverged")?,
        })
    }

    /// The initial state and metrics of one row.
    fn parse(&self, from: &str, rec: &csv::StringRecord) -> anyhow::Result<RecordedTrial> {
        let num = |c: usize| -> anyhow::Result<f64> {
            let s = rec.get(c).unwrap_or("");
            s.parse()
                .map_err(|_| anyhow!("{from}: trials.csv: `{s}` is not a number"))
        };
        let x: Vec<f64> = self
            .x0
            .iter()
            .map(|&c| num(c))
            .collect::<anyhow::Result<_>>()?;
        let metrics = if rec.get(self.diverged) == Some("1") {
            None
        } else {
            let mut m = [0.0; METRIC_COUNT];
            for (v, &c) in m.iter_mut().zip(&self.metrics) {
                *v = num(c)?;
            }
            Some(m)
        };
        Ok(RecordedTrial {
            x0: Vector4::from_column_slice(&x),
            metrics,
        })
    }
}

/// The replayed arm's rows of DIR/trials.csv or DIR/trials.parquet, one per trial.
pub fn recorded_trials(r: &Replay) -> anyhow::Result<Vec<RecordedTrial>> {
    let from = from_flag(&r.dir);
    let out = if r.dir.join("trials.csv").exists() {
        recorded_csv(r)?
    } else if r.dir.join("trials.parquet").exists() {
        recorded_parquet(r)?
    } else {
        crate::usage!("{from}: no trials.csv or trials.parquet (a run or sweep with --rows none records no arm's rows; replaying needs --rows csv or parquet)")
    };
    if out.len() != r.plan.trials as usize {
        crate::usage!(
            "{from}: its rows hold {} trials of arm {}{}, not {} (one per trial)",
            out.len(),
            r.arm,
            r.point
                .as_ref()
                .map_or(String::new(), |p| format!(" at point {}", p.0)),
            r.plan.trials
        );
    }
    Ok(out)
}

/// The replayed arm's rows of DIR/trials.csv (read until they end).
fn recorded_csv(r: &Replay) -> anyhow::Result<Vec<RecordedTrial>> {
    let from = from_flag(&r.dir);
    let mut rd = csv::Reader::from_path(r.dir.join("trials.csv"))
        .map_err(|e| anyhow!("{from}: trials.csv: {e}"))?;
    let cols = TrialColumns::find(&from, &rd.headers()?.clone(), r.point.is_some())?;
    let arm = r.arm.to_string();
    let point = r.point.as_ref().map(|p| p.0.to_string());
    let mut out = Vec::new();
    for rec in rd.records() {
        let rec = rec.map_err(|e| anyhow!("{from}: trials.csv: {e}"))?;
        let here = rec.get(cols.arm) == Some(arm.as_str())
            && cols.point.is_none_or(|c| rec.get(c) == point.as_deref());
        if here {
            out.push(cols.parse(&from, &rec)?);
        } else if !out.is_empty() {
            break;
        }
    }
    Ok(out)
}

/// Whether a row group may hold value `v` of column `col`, by its statistics (true when it
/// has none).
fn may_hold(rg: &RowGroupMetaData, col: Option<usize>, v: i64) -> bool {
    let Some(c) = col else {
        return true;
    };
    match rg.column(c).statistics() {
        Some(Statistics::Int64(s)) => {
            s.min_opt().is_none_or(|m| *m <= v) && s.max_opt().is_none_or(|m| *m >= v)
        }
        _ => true,
    }
}

/// The replayed arm's rows of DIR/trials.parquet (the columns of trials.csv, a diverged arm's
/// metrics null), in trial order; row groups whose `point` or `arm` statistics exclude the arm
/// are not read.
fn recorded_parquet(r: &Replay) -> anyhow::Result<Vec<RecordedTrial>> {
    let from = from_flag(&r.dir);
    let bad = |e: parquet::errors::ParquetError| anyhow!("{from}: trials.parquet: {e}");
    let file = std::fs::File::open(r.dir.join("trials.parquet"))
        .map_err(|e| anyhow!("{from}: trials.parquet: {e}"))?;
    let reader = SerializedFileReader::new(file).map_err(bad)?;
    let schema = reader.metadata().file_metadata().schema_descr();
    let col = |name: &str| schema.columns().iter().position(|c| c.name() == name);
    let (arm_col, point_col) = (col("arm"), col("point"));
    if arm_col.is_none() || (r.point.is_some() && point_col.is_none()) {
        crate::usage!("{from}: trials.parquet has no column arm (or point)");
    }
    let arm = r.arm as i64;
    let point = r.point.as_ref().map(|p| p.0 as i64);
    let mut out: Vec<(i32, RecordedTrial)> = Vec::new();
    for g in 0..reader.num_row_groups() {
        let rg = reader.metadata().row_group(g);
        if !may_hold(rg, arm_col, arm) || point.is_some_and(|p| !may_hold(rg, point_col, p)) {
            continue;
        }
        for row in reader
            .get_row_group(g)
            .map_err(bad)?
            .get_row_iter(None)
            .map_err(bad)?
        {
            let row = row.map_err(bad)?;
            if let Some(t) = parquet_trial(&row, arm, point) {
                out.push(t);
            }
        }
    }
    out.sort_by_key(|(trial, _)| *trial);
    Ok(out.into_iter().map(|(_, t)| t).collect())
}

/// One Parquet row as (trial, recorded trial) if it is of `arm` (and `point`).
fn parquet_trial(row: &Row, arm: i64, point: Option<i64>) -> Option<(i32, RecordedTrial)> {
    const X0: [&str; 4] = ["q1_0", "q2_0", "qd1_0", "qd2_0"];
    let (mut a, mut p, mut trial, mut diverged) = (None, None, 0, false);
    let mut x = [0.0; 4];
    let mut m = [0.0; METRIC_COUNT];
    for (name, field) in row.get_column_iter() {
        match (name.as_str(), field) {
            ("arm", Field::Long(v)) => a = Some(*v),
            ("point", Field::Long(v)) => p = Some(*v),
            ("trial", Field::Int(v)) => trial = *v,
            ("diverged", Field::Bool(v)) => diverged = *v,
            (n, Field::Double(v)) => {
                if let Some(i) = X0.iter().position(|c| *c == n) {
                    x[i] = *v;
                } else if let Some(i) = METRIC_NAMES.iter().position(|c| *c == n) {
                    m[i] = *v;
                }
            }
            _ => {}
        }
    }
    if a != Some(arm) || point.is_some_and(|want| p != Some(want)) {
        return None;
    }
    Some((
        trial,
        RecordedTrial {
            x0: Vector4::from_column_slice(&x),
            metrics: (!diverged).then_some(m),
        },
    ))
}

fn fmt_state(x: &Vector4<f64>) -> String {
    format!("{},{},{},{}", x[0], x[1], x[2], x[3])
}

/// Refuses the replay unless `job` starts every trial from the state trials.csv recorded (bit
/// for bit: trials.csv writes the shortest representation that reads back exactly).
pub fn check_states(r: &Replay, job: &ArmJob, rows: &[RecordedTrial]) -> anyhow::Result<()> {
    for (j, (inp, row)) in job.inputs.iter().zip(rows).enumerate() {
        // Bits, not values: under alignment the later trials' starts are NaN on both sides.
        let bits = |x: &Vector4<f64>| x.map(f64::to_bits);
        if bits(&inp.x0) != bits(&row.x0) {
            crate::usage!(
                "{}: arm {}'s trial {} starts from {} in trials.csv but from {} drawn again from manifest.json (seed {}); was it written by another version of ilcsweep ({})?",
                from_flag(&r.dir),
                r.arm,
                j + 1,
                fmt_state(&row.x0),
                fmt_state(&inp.x0),
                r.plan.seed,
                r.version
            );
        }
    }
    Ok(())
}

/// Compares the replay's outcomes with the recorded rows, trial by trial.
pub fn agreement(rows: &[RecordedTrial], outcomes: &[TrialOutcome]) -> Agreement {
    let mut a = Agreement {
        values: 0,
        max_abs_deviation: 0.0,
        diverged_mismatch: 0,
    };
    for (row, o) in rows.iter().zip(outcomes) {
        match (&row.metrics, o.metrics()) {
            (Some(rec), Some(m)) => {
                for (x, y) in rec.iter().zip(metric_values(m)) {
                    a.max_abs_deviation = a.max_abs_deviation.max((x - y).abs());
                    a.values += 1;
                }
            }
            (None, None) => {}
            _ => a.diverged_mismatch += 1,
        }
    }
    a
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::physics::metric::T_TRACK;
    use crate::physics::rollout::TrialMetrics;

    #[test]
    fn agreement_counts_values_and_divergence_mismatches() {
        let m = TrialMetrics {
            sup: [1.0, 2.0],
            t_track: 3.0,
            ..Default::default()
        };
        let mut rec = metric_values(&m);
        rec[T_TRACK] = 3.5;
        let rows = vec![
            RecordedTrial {
                x0: Vector4::zeros(),
                metrics: Some(rec),
            },
            RecordedTrial {
                x0: Vector4::zeros(),
                metrics: None,
            },
        ];
        let a = agreement(&rows, &[TrialOutcome::Done(m), TrialOutcome::Done(m)]);
        assert_eq!(a.values, 9);
        assert_eq!(a.max_abs_deviation, 0.5);
        assert_eq!(a.diverged_mismatch, 1);
    }
}
