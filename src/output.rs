//! Output files: `trials.csv` (one row per arm and trial), `summary.json` (per-trial
//! statistics over arms), `manifest.json` (what was run, by what, how fast), `trace.csv`.
//! Files are written whole to a temporary name and renamed into place, so an error never
//! leaves a half-written file.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::{json, Value};

use crate::rollout::{TrialMetrics, TrialOutcome};
use crate::runner::ArmRecord;
use crate::stats::Summary;

/// Metric columns of trials.csv, in order.
pub const METRIC_NAMES: [&str; 9] = [
    "sup1", "sup2", "rms1", "rms2", "tail1", "tail2", "end1", "end2", "t_track",
];

/// The metric values in the order of [`METRIC_NAMES`].
pub fn metric_values(m: &TrialMetrics) -> [f64; 9] {
    [
        m.sup[0], m.sup[1], m.rms[0], m.rms[1], m.tail[0], m.tail[1], m.end[0], m.end[1], m.t_track,
    ]
}

/// Writes `bytes` to `path` atomically (temporary file, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp: PathBuf = {
        let mut s = path.as_os_str().to_owned();
        s.push(".partial");
        s.into()
    };
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
    Ok(())
}

/// Creates the output directory (and its parents).
pub fn prepare_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("--out {}: cannot create directory", dir.display()))
}

/// Formats a float for CSV: shortest round-trip representation.
pub fn fmt_f(x: f64) -> String {
    format!("{x}")
}

/// The header of trials.csv (with a leading `point` column for sweeps).
pub fn trials_header(with_point: bool) -> Vec<String> {
    let mut h: Vec<String> = Vec::new();
    if with_point {
        h.push("point".into());
    }
    for s in ["arm", "trial", "q1_0", "q2_0", "qd1_0", "qd2_0"] {
        h.push(s.into());
    }
    h.extend(METRIC_NAMES.iter().map(|s| s.to_string()));
    h.push("diverged".into());
    h
}

/// Appends the rows of one arm to a trials.csv writer. Diverged trials have empty metrics.
pub fn write_arm_rows<W: Write>(
    w: &mut csv::Writer<W>,
    point: Option<u64>,
    arm: u64,
    rec: &ArmRecord,
) -> anyhow::Result<()> {
    for (j, o) in rec.outcomes.iter().enumerate() {
        let mut row: Vec<String> = Vec::with_capacity(17);
        if let Some(p) = point {
            row.push(p.to_string());
        }
        row.push(arm.to_string());
        row.push(j.to_string());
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
        w.write_record(&row)?;
    }
    Ok(())
}

/// trials.csv of a run, as bytes.
pub fn trials_csv(records: &[ArmRecord]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(trials_header(false))?;
    for r in records {
        write_arm_rows(&mut w, None, r.arm, r)?;
    }
    Ok(w.into_inner()?)
}

/// The per-trial statistics of a set of arms.
#[derive(Clone, Debug)]
pub struct TrialStats {
    pub trial: usize,
    pub arms: usize,
    pub diverged: usize,
    /// One summary per metric of [`METRIC_NAMES`], over the non-diverged arms.
    pub metrics: Vec<Summary>,
}

/// Statistics per trial over `records`.
pub fn trial_stats<'a>(
    records: impl IntoIterator<Item = &'a ArmRecord> + Clone,
    trials: usize,
) -> Vec<TrialStats> {
    (0..trials)
        .map(|j| {
            let mut cols: Vec<Vec<f64>> = vec![Vec::new(); METRIC_NAMES.len()];
            let mut arms = 0;
            let mut diverged = 0;
            for r in records.clone() {
                arms += 1;
                match r.outcomes[j].metrics() {
                    Some(m) => {
                        for (c, v) in cols.iter_mut().zip(metric_values(m)) {
                            c.push(v);
                        }
                    }
                    None => diverged += 1,
                }
            }
            TrialStats {
                trial: j,
                arms,
                diverged,
                metrics: cols.iter().map(|c| Summary::of(c)).collect(),
            }
        })
        .collect()
}

/// summary.json of a run.
pub fn summary_json(stats: &[TrialStats]) -> Value {
    let trials: Vec<Value> = stats
        .iter()
        .map(|s| {
            let mut metrics = serde_json::Map::new();
            for (name, m) in METRIC_NAMES.iter().zip(&s.metrics) {
                metrics.insert(
                    name.to_string(),
                    json!({"count": m.count, "mean": m.mean, "median": m.p50, "p5": m.p5, "p95": m.p95, "max": m.max, "std": m.std}),
                );
            }
            json!({
                "trial": s.trial,
                "arms": s.arms,
                "diverged": s.diverged,
                "diverged_fraction": if s.arms > 0 { s.diverged as f64 / s.arms as f64 } else { 0.0 },
                "metrics": metrics,
            })
        })
        .collect();
    json!({
        "units": {"sup": "rad", "rms": "rad", "tail": "rad", "end": "rad", "t_track": "s"},
        "note": "statistics over the arms that had not diverged by that trial; percentiles interpolate linearly between order statistics",
        "trials": trials,
    })
}

/// Writes a JSON value pretty-printed, atomically.
pub fn write_json(path: &Path, v: &Value) -> anyhow::Result<()> {
    let mut s = serde_json::to_string_pretty(v)?;
    s.push('\n');
    write_atomic(path, s.as_bytes())
}

/// The parts of manifest.json every command shares: tool, version, seed, resolved config and
/// the plan's checks.
pub fn manifest_base(plan: &crate::plan::Plan, command: &str) -> serde_json::Map<String, Value> {
    let mut m = serde_json::Map::new();
    m.insert("tool".into(), json!("ilcsweep"));
    m.insert("version".into(), json!(env!("CARGO_PKG_VERSION")));
    m.insert("command".into(), json!(command));
    m.insert("argv".into(), json!(std::env::args().collect::<Vec<_>>()));
    m.insert("seed".into(), json!(plan.seed));
    m.insert("arms".into(), json!(plan.arms));
    m.insert("trials".into(), json!(plan.trials));
    m.insert("steps_per_trial".into(), json!(plan.sim.steps));
    m.insert("tail_start_sample".into(), json!(plan.sim.tail_start));
    m.insert(
        "config".into(),
        serde_json::to_value(&plan.config).unwrap_or(Value::Null),
    );
    m.insert(
        "stability".into(),
        serde_json::to_value(&plan.stability).unwrap_or(Value::Null),
    );
    m.insert(
        "rho_eq16".into(),
        serde_json::to_value(&plan.rho).unwrap_or(Value::Null),
    );
    m.insert("warnings".into(), json!(plan.warnings));
    m
}
