//! Comparing a GPU run (f32) with the f64 CPU reference on the same arms: the tolerances, in one
//! place, and the deviation report used by `run` (the verify sample), `check` and the tests.
//! Where the tolerances come from is in `docs/gpu.md`.

use serde_json::json;

use crate::physics::metric::{metric_values, METRIC_NAMES, T_TRACK};
use crate::physics::rollout::TrialOutcome;

/// Absolute tolerance on the error metrics (sup, RMS, tail, end; rad). Measured on lavapipe over
/// stable configurations: at most 3e-6 rad (`docs/gpu.md`); ~15× margin.
pub const ERR_ABS_TOL: f64 = 5e-5;
/// Relative tolerance on the error metrics (of the CPU value). Measured: at most 1e-4 where the
/// value is not itself at rounding level; 10× margin.
pub const ERR_REL_TOL: f64 = 1e-3;
/// Tolerance on the tracking time t*, in control periods: t* is the time of the last crossing
/// of the threshold, so a rounding-size change of e moves it by whole steps. Measured: 1 step.
pub const T_TRACK_TOL_STEPS: f64 = 5.0;

/// Whether a GPU metric value is within tolerance of the CPU's (`dt`: the control period, s).
pub fn within(metric: usize, gpu: f64, cpu: f64, dt: f64) -> bool {
    let d = (gpu - cpu).abs();
    if metric == T_TRACK {
        d <= T_TRACK_TOL_STEPS * dt * (1.0 + 1e-9)
    } else {
        d <= ERR_ABS_TOL + ERR_REL_TOL * cpu.abs()
    }
}

/// The largest deviations between two runs of the same arms.
#[derive(Clone, Debug, Default)]
pub struct Deviation {
    /// The control period, s (the unit of the t* tolerance).
    pub dt: f64,
    /// Arms compared.
    pub arms: u64,
    /// Trials that finished on both engines (the metrics compared).
    pub trials_compared: u64,
    /// Per metric (order of [`METRIC_NAMES`]): the largest |gpu − cpu|.
    pub max_abs: [f64; 9],
    /// Per metric: the largest |gpu − cpu| / |cpu| (over |cpu| > 1e-12).
    pub max_rel: [f64; 9],
    /// Per metric: (arm, trial) of the largest absolute deviation.
    pub worst: [Option<(u64, u32)>; 9],
    /// Metric values beyond tolerance.
    pub beyond: u64,
    /// (arm, trial) where one engine diverged and the other did not.
    pub flag_mismatch: Vec<(u64, u32)>,
}

impl Deviation {
    /// An empty report for a run with control period `dt`.
    pub fn new(dt: f64) -> Self {
        Deviation {
            dt,
            ..Default::default()
        }
    }

    /// Adds one arm: its outcomes on the GPU and on the CPU reference.
    pub fn add(&mut self, arm: u64, gpu: &[TrialOutcome], cpu: &[TrialOutcome]) {
        self.arms += 1;
        for (j, (g, c)) in gpu.iter().zip(cpu).enumerate() {
            match (g.metrics(), c.metrics()) {
                (Some(g), Some(c)) => {
                    self.trials_compared += 1;
                    let (gv, cv) = (metric_values(g), metric_values(c));
                    for k in 0..9 {
                        let d = (gv[k] - cv[k]).abs();
                        if d > self.max_abs[k] || self.worst[k].is_none() {
                            self.max_abs[k] = self.max_abs[k].max(d);
                            if d >= self.max_abs[k] {
                                self.worst[k] = Some((arm, j as u32));
                            }
                        }
                        if cv[k].abs() > 1e-12 {
                            self.max_rel[k] = self.max_rel[k].max(d / cv[k].abs());
                        }
                        if !within(k, gv[k], cv[k], self.dt) {
                            self.beyond += 1;
                        }
                    }
                }
                (None, None) => {}
                _ => self.flag_mismatch.push((arm, j as u32)),
            }
        }
        if gpu.len() != cpu.len() {
            self.flag_mismatch
                .push((arm, gpu.len().min(cpu.len()) as u32));
        }
    }

    /// Whether every metric is within tolerance and the divergence flags agree.
    pub fn ok(&self) -> bool {
        self.beyond == 0 && self.flag_mismatch.is_empty()
    }

    /// The report as JSON (manifest.json's `verify`).
    pub fn to_json(&self) -> serde_json::Value {
        let per = |v: &[f64; 9]| {
            METRIC_NAMES
                .iter()
                .zip(v)
                .map(|(k, x)| ((*k).to_string(), json!(x)))
                .collect::<serde_json::Map<_, _>>()
        };
        json!({
            "arms": self.arms,
            "trials_compared": self.trials_compared,
            "max_abs": per(&self.max_abs),
            "max_rel": per(&self.max_rel),
            "values_beyond_tolerance": self.beyond,
            "divergence_flags_disagree": self.flag_mismatch.len(),
            "within_tolerance": self.ok(),
            "tolerance": tolerance_json(self.dt),
        })
    }

    /// One line per metric: max abs, max rel, and where (trials numbered from 1).
    pub fn table(&self) -> String {
        self.table_with(None)
    }

    /// The table, with the f32-CPU-vs-f64-CPU deviation beside it when given (if the GPU's
    /// deviation is of the same size, it is f32 rounding, not a GPU bug).
    pub fn table_with(&self, f32_cpu: Option<&Deviation>) -> String {
        let mut s = String::from("metric    max |gpu-cpu|   max rel      worst (arm, trial)");
        if f32_cpu.is_some() {
            s.push_str("   | f32 CPU: max |f32-f64|   max rel");
        }
        s.push('\n');
        for k in 0..9 {
            let w = self.worst[k].map_or("-".to_string(), |(a, j)| format!("({a}, {})", j + 1));
            s.push_str(&format!(
                "{:<8}  {:>13.3e}   {:>9.3e}   {:<18}",
                METRIC_NAMES[k], self.max_abs[k], self.max_rel[k], w
            ));
            if let Some(f) = f32_cpu {
                s.push_str(&format!(
                    "   |          {:>11.3e}   {:>9.3e}",
                    f.max_abs[k], f.max_rel[k]
                ));
            }
            s.push('\n');
        }
        s.push_str(&format!(
            "divergence flags: {} (arm, trial) disagree{}\n",
            self.flag_mismatch.len(),
            if self.flag_mismatch.is_empty() {
                String::new()
            } else {
                let shown: Vec<(u64, u32)> = self.flag_mismatch[..self.flag_mismatch.len().min(5)]
                    .iter()
                    .map(|&(a, j)| (a, j + 1))
                    .collect();
                format!(", e.g. {shown:?}")
            }
        ));
        s
    }
}

/// The tolerances, as JSON.
pub fn tolerance_json(dt: f64) -> serde_json::Value {
    json!({
        "err_abs_rad": ERR_ABS_TOL,
        "err_rel": ERR_REL_TOL,
        "t_track_steps": T_TRACK_TOL_STEPS,
        "t_track_s": T_TRACK_TOL_STEPS * dt,
        "rule": "|gpu - cpu| <= err_abs + err_rel * |cpu| for sup/rms/tail/end; |gpu - cpu| <= t_track_s for t_track; divergence flags equal",
    })
}
