//! The files of `run`: `trials.csv` (one row per arm and trial), `summary.csv` and
//! `summary.json` (per-trial statistics over arms, with the sweep's columns and names) and the
//! parts of `manifest.json` every command shares. Trials are numbered from 1.

use std::io::Write;

use serde_json::{json, Value};

use crate::engine::ArmRecord;
use crate::output::files::fmt_f;
use crate::output::summary;
use crate::physics::metric::{metric_values, METRIC_NAMES};
use crate::physics::model::ArmParams;
use crate::physics::rollout::TrialOutcome;
use crate::stats::convergence::PointStats;

/// The columns `--rows-plant` appends to trials.csv: the arm's simulated (perturbed) plant.
pub const PLANT_COLUMNS: [&str; 9] = [
    "plant_m1",
    "plant_m2",
    "plant_l1",
    "plant_l2",
    "plant_lc1",
    "plant_lc2",
    "plant_i1",
    "plant_i2",
    "plant_g",
];

/// The values of [`PLANT_COLUMNS`].
pub fn plant_values(p: &ArmParams<f64>) -> [f64; 9] {
    [p.m1, p.m2, p.l1, p.l2, p.lc1, p.lc2, p.i1, p.i2, p.g]
}

/// The header of trials.csv, with the [`PLANT_COLUMNS`] last when `plant`.
pub fn trials_header_plant(with_point: bool, plant: bool) -> Vec<String> {
    let mut h: Vec<String> = Vec::new();
    if with_point {
        h.push("point".into());
    }
    for s in ["arm", "trial", "q1_0", "q2_0", "qd1_0", "qd2_0"] {
        h.push(s.into());
    }
    h.extend(METRIC_NAMES.iter().map(|s| s.to_string()));
    h.push("diverged".into());
    if plant {
        h.extend(PLANT_COLUMNS.iter().map(|s| s.to_string()));
    }
    h
}

/// Appends the rows of one arm to a trials.csv writer (trials numbered from 1), with the arm's
/// plant in the [`PLANT_COLUMNS`] when given. Diverged trials have empty metrics.
pub fn write_arm_rows_plant<W: Write>(
    w: &mut csv::Writer<W>,
    point: Option<u64>,
    arm: u64,
    rec: &ArmRecord,
    plant: Option<&ArmParams<f64>>,
) -> anyhow::Result<()> {
    for (j, o) in rec.outcomes.iter().enumerate() {
        let mut row: Vec<String> = Vec::with_capacity(17);
        if let Some(p) = point {
            row.push(p.to_string());
        }
        row.push(arm.to_string());
        row.push((j + 1).to_string());
        let x = rec.x0[j];
        row.extend((0..4).map(|k| fmt_f(x[k])));
        match o {
            TrialOutcome::Done(m) => {
                row.extend(metric_values(m).iter().map(|v| fmt_f(*v)));
                row.push("0".into());
            }
            TrialOutcome::Diverged => {
                row.extend(std::iter::repeat_n(String::new(), METRIC_NAMES.len()));
                row.push("1".into());
            }
        }
        if let Some(p) = plant {
            row.extend(plant_values(p).iter().map(|v| fmt_f(*v)));
        }
        w.write_record(&row)?;
    }
    Ok(())
}

/// trials.csv of one arm with its plant (the trace's): the columns of a run's trials.csv with
/// `--rows-plant`, and a leading `point` column when `point` is given.
pub fn arm_trials_csv(
    point: Option<u64>,
    rec: &ArmRecord,
    plant: &ArmParams<f64>,
) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(trials_header_plant(point.is_some(), true))?;
    write_arm_rows_plant(&mut w, point, rec.arm, rec, Some(plant))?;
    Ok(w.into_inner()?)
}

/// summary.csv of a run: the sweep's per-trial columns without the point and axis columns.
pub fn summary_csv(ps: &PointStats) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(summary::trial_columns())?;
    for row in summary::trial_rows(&[], ps) {
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// summary.json of a run: per trial, an object with summary.csv's columns as keys; and the
/// run's convergence with convergence.csv's names.
pub fn summary_json(ps: &PointStats) -> Value {
    let trials: Vec<Value> = ps
        .trials
        .iter()
        .zip(&ps.ratio)
        .map(|(ts, r)| Value::Object(summary::json_object(&summary::trial_cells(ts, r))))
        .collect();
    json!({
        "units": {"sup": "rad", "rms": "rad", "tail": "rad", "end": "rad", "t_track": "s"},
        "note": summary::NOTE,
        "trials": trials,
        "convergence": Value::Object(summary::json_object(&summary::convergence_cells(&ps.conv))),
    })
}
