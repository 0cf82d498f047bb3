//! The configuration as written in TOML: one struct per table, with the paper's values as
//! defaults (the `paper` preset), and [`ConfigError`], which names the key and the bad value.
//! Reading a file, `--set` and key checks are in [`table`](super::table); validation into a
//! `Plan` in `plan` and `validate`.
//!
//! Every key is documented in `docs/config.md`; units are SI (rad, s, kg, m, N·m).

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::physics::control::ControllerKind;
use crate::physics::law::{LawKind, Pulse, Rectify, Reference};
use crate::physics::model::{mass_matrix_as_printed, ArmParams};
use crate::setup::ilc_config::{is_default_jitter, DEFAULT_JITTER};
pub use crate::setup::ilc_config::{IlcConfig, Redraw};
pub use crate::setup::mismatch::{Mismatch, MismatchTable};

/// The whole configuration, as written in TOML. Defaults are the paper's setup (`--preset paper`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Config {
    pub arm: ArmConfig,
    pub nominal: NominalConfig,
    pub trajectory: TrajectoryConfig,
    pub plant: PlantConfig,
    pub controller: ControllerConfig,
    pub law: LawConfig,
    pub sim: SimConfig,
    pub init: InitConfig,
    pub metrics: MetricsConfig,
    pub sweep: SweepConfig,
    pub output: OutputConfig,
    pub engine: EngineConfig,
    /// The classical ILC laws' settings; left out of a resolved config while all default.
    #[serde(skip_serializing_if = "IlcConfig::is_default")]
    pub ilc: IlcConfig,
}

/// Which form of eq. 32 the arm uses.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ArmModel {
    /// The standard two-link form (Spong), correcting the paper's two typos.
    Corrected,
    /// Eq. 32 exactly as printed: selectable only to be refused (its M(q) is not positive definite).
    AsPrinted,
}

/// `[arm]`: the simulated plant (eq. 33 by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ArmConfig {
    /// Which form of eq. 32.
    pub model: ArmModel,
    /// Link masses, kg.
    pub m1: f64,
    pub m2: f64,
    /// Link lengths, m.
    pub l1: f64,
    pub l2: f64,
    /// Joint-to-centre-of-mass distances, m (0 < lc ≤ l).
    pub lc1: f64,
    pub lc2: f64,
    /// Link inertias about their centres of mass, kg·m².
    pub i1: f64,
    pub i2: f64,
    /// Gravity, m/s².
    pub g: f64,
}

impl Default for ArmConfig {
    fn default() -> Self {
        let p = ArmParams::PAPER;
        ArmConfig {
            model: ArmModel::Corrected,
            m1: p.m1,
            m2: p.m2,
            l1: p.l1,
            l2: p.l2,
            lc1: p.lc1,
            lc2: p.lc2,
            i1: p.i1,
            i2: p.i2,
            g: p.g,
        }
    }
}

impl ArmConfig {
    pub fn params(&self) -> ArmParams<f64> {
        ArmParams {
            m1: self.m1,
            m2: self.m2,
            l1: self.l1,
            l2: self.l2,
            lc1: self.lc1,
            lc2: self.lc2,
            i1: self.i1,
            i2: self.i2,
            g: self.g,
        }
    }
}

/// `[nominal]`: the controller's model `M̂, Ĉ, Ĝ`; each key defaults to the `[arm]` value.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct NominalConfig {
    pub m1: Option<f64>,
    pub m2: Option<f64>,
    pub l1: Option<f64>,
    pub l2: Option<f64>,
    pub lc1: Option<f64>,
    pub lc2: Option<f64>,
    pub i1: Option<f64>,
    pub i2: Option<f64>,
    pub g: Option<f64>,
}

impl NominalConfig {
    /// The nominal parameters: each set key, else the arm's.
    pub fn params(&self, arm: &ArmParams<f64>) -> ArmParams<f64> {
        ArmParams {
            m1: self.m1.unwrap_or(arm.m1),
            m2: self.m2.unwrap_or(arm.m2),
            l1: self.l1.unwrap_or(arm.l1),
            l2: self.l2.unwrap_or(arm.l2),
            lc1: self.lc1.unwrap_or(arm.lc1),
            lc2: self.lc2.unwrap_or(arm.lc2),
            i1: self.i1.unwrap_or(arm.i1),
            i2: self.i2.unwrap_or(arm.i2),
            g: self.g.unwrap_or(arm.g),
        }
    }
}

/// `[trajectory]`: per joint `y_d = offset + amplitude · sin(omega · t + phase)`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrajectoryConfig {
    /// rad
    pub amplitude: [f64; 2],
    /// rad/s
    pub omega: [f64; 2],
    /// rad
    pub phase: [f64; 2],
    /// rad
    pub offset: [f64; 2],
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        TrajectoryConfig {
            amplitude: [1.0, 1.0],
            omega: [3.0, 3.0],
            phase: [0.0, std::f64::consts::FRAC_PI_2],
            offset: [0.0, 0.0],
        }
    }
}

/// `[plant]`: how the simulated plant differs from the nominal model.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PlantConfig {
    /// Per-arm relative perturbation of the plant's parameters, uniform in ±p (0 ≤ p < 1):
    /// a number for every parameter but g, or a table per parameter ([`Mismatch`]).
    pub mismatch: Mismatch,
    /// Standard deviation of the noise on the measured q, rad.
    pub noise_q: f64,
    /// Standard deviation of the noise on the measured q̇, rad/s.
    pub noise_qd: f64,
    pub disturbance: DisturbanceConfig,
}

/// `[plant.disturbance]`: `u_a(t) = constant + amplitude · sin(omega · t + phase)`, N·m.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DisturbanceConfig {
    /// N·m per joint
    pub constant: [f64; 2],
    /// N·m per joint
    pub amplitude: [f64; 2],
    /// rad/s
    pub omega: f64,
    /// rad
    pub phase: f64,
    /// Standard deviation of the amplitude's trial-to-trial variation, N·m per joint: trial
    /// j's amplitude is `amplitude + amplitude_sd · z_j` with `z_j` a unit-variance AR(1)
    /// sequence over the trials (`rho`), one per joint (docs/model.md §2b). Left out of a
    /// config's printout when 0.
    #[serde(skip_serializing_if = "is_zero2")]
    pub amplitude_sd: [f64; 2],
    /// Standard deviation of the phase's trial-to-trial variation, rad (as `amplitude_sd`).
    #[serde(skip_serializing_if = "is_zero")]
    pub phase_sd: f64,
    /// Correlation of the variation between consecutive trials, in [0, 1): the AR(1)
    /// `z_j = rho·z_{j−1} + √(1 − rho²)·w_j`, `w_j` standard normal (0: independent trials).
    #[serde(skip_serializing_if = "is_zero")]
    pub rho: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

fn is_zero2(v: &[f64; 2]) -> bool {
    v.iter().all(|x| *x == 0.0)
}

impl DisturbanceConfig {
    /// Whether the disturbance changes from trial to trial (`amplitude_sd` or `phase_sd`).
    pub fn varies(&self) -> bool {
        !is_zero2(&self.amplitude_sd) || self.phase_sd != 0.0
    }
}

impl Default for DisturbanceConfig {
    fn default() -> Self {
        DisturbanceConfig {
            constant: [0.0, 0.0],
            amplitude: [0.0, 0.0],
            omega: 1.0,
            phase: 0.0,
            amplitude_sd: [0.0, 0.0],
            phase_sd: 0.0,
            rho: 0.0,
        }
    }
}

/// `[controller]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerConfig {
    /// `"u-model"` (eq. 8) or `"direct"` (u = v).
    pub kind: ControllerKind,
    /// The controller's estimate û_a of the disturbance, N·m.
    pub ua_hat: [f64; 2],
}

impl Default for ControllerConfig {
    fn default() -> Self {
        ControllerConfig {
            kind: ControllerKind::UModel,
            ua_hat: [0.0, 0.0],
        }
    }
}

/// `[law]`: the learning law of eq. 13–15 and its readings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LawConfig {
    /// `"current"` (eq. 13) or `"previous"` (eq. 18).
    pub kind: LawKind,
    /// Diagonal of Γ on e (1/s² under the U-model).
    pub gamma_p: [f64; 2],
    /// Diagonal of Γ on ė (1/s under the U-model).
    pub gamma_d: [f64; 2],
    /// `"shrinking"` (window h/a^j), `"fixed"` (h) or `"none"`.
    pub rectify: Rectify,
    /// `"next"`, `"previous"` or `"desired"`: the states X_j of eq. 15 compares.
    pub reference: Reference,
    /// Whether the rectifying term stays in the stored command (eq. 13 literally: true).
    pub keep_rectify: bool,
    /// Window shrink factor a (eq. 14, a > 1; 1 gives the fixed window).
    pub a: f64,
    /// Initial window h, s (0 < h < T).
    pub h: f64,
    /// `"sampled"` (φ(t_n) held over each control period) or `"averaged"` (its mean over the
    /// period: unit area at any dt). Left out of a default config's serialisation, so that the
    /// resolved config of a `sampled` run reads as it did before the key existed; manifests
    /// name the reading beside the applied areas (`rectifying_pulse`).
    #[serde(skip_serializing_if = "Pulse::is_sampled")]
    pub pulse: Pulse,
}

impl Default for LawConfig {
    fn default() -> Self {
        LawConfig {
            kind: LawKind::Current,
            gamma_p: [200.0, 200.0],
            gamma_d: [200.0, 200.0],
            rectify: Rectify::Shrinking,
            reference: Reference::Next,
            keep_rectify: true,
            a: 2.0,
            h: 0.1,
            pulse: Pulse::Sampled,
        }
    }
}

/// `[sim]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Horizon T, s.
    pub t_end: f64,
    /// Control period, s.
    pub dt: f64,
    /// RK4 plant steps per control period.
    pub substeps: u32,
    /// Trials (iterations) K per arm.
    pub trials: u32,
    /// Monte Carlo arms.
    pub arms: u64,
    /// Seed of every random draw.
    pub seed: u64,
    /// A state component beyond this magnitude marks divergence (rad, rad/s).
    pub divergence_bound: f64,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            t_end: 10.0,
            dt: 0.001,
            substeps: 1,
            trials: 10,
            arms: 1024,
            seed: 1,
            divergence_bound: 1e6,
        }
    }
}

/// How initial states are drawn.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum InitKind {
    /// Each component uniform on [0, 1) (MATLAB `rand`, the paper's reading).
    UnitUniform,
    /// `x_d(0)` + uniform on ±half_width per component.
    Box,
    /// `x_d(0)` + Gaussian with standard deviation sigma per component.
    Gaussian,
}

/// `[init]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct InitConfig {
    pub kind: InitKind,
    /// For `box`: half widths for q1, q2 (rad), q̇1, q̇2 (rad/s).
    pub half_width: [f64; 4],
    /// For `gaussian`: standard deviations for q1, q2 (rad), q̇1, q̇2 (rad/s).
    pub sigma: [f64; 4],
    /// How the initial state changes between trials: `"every-trial"` (a fresh draw, the
    /// paper's), `"once"` (trial 1's draw in every trial), `"jitter"` (trial 1's draw plus
    /// U(±jitter) per trial), `"alignment"` (each trial from where the last ended). Left out
    /// of a resolved config while `"every-trial"`.
    #[serde(skip_serializing_if = "Redraw::is_every_trial")]
    pub redraw: Redraw,
    /// For `jitter`: half widths of the per-trial perturbation for q1, q2 (rad), q̇1, q̇2
    /// (rad/s). Left out while default.
    #[serde(skip_serializing_if = "is_default_jitter")]
    pub jitter: [f64; 4],
}

impl Default for InitConfig {
    fn default() -> Self {
        InitConfig {
            kind: InitKind::UnitUniform,
            half_width: [0.5; 4],
            sigma: [0.1; 4],
            redraw: Redraw::EveryTrial,
            jitter: DEFAULT_JITTER,
        }
    }
}

/// `[metrics]`
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Tracking tolerance, rad.
    pub tol: f64,
    /// Tail window as a fraction of the horizon (0 < tail ≤ 1).
    pub tail: f64,
    /// Convergence threshold ε on the tail sup error for iterations-to-converge, rad.
    pub epsilon: f64,
    /// Values a study's statistics keep exactly (all points' arms × values per arm); beyond it
    /// the continuous metrics' percentiles come from a sketch within 2⁻⁸ relative (t* and
    /// iterations to converge stay exact). docs/streaming.md.
    pub exact_values: u64,
}

/// Values a study may keep exactly by default (`metrics.exact_values`): 2²⁰, 8 MiB.
pub const DEFAULT_EXACT_VALUES: u64 = 1 << 20;

impl Default for MetricsConfig {
    fn default() -> Self {
        MetricsConfig {
            tol: 0.01,
            tail: 0.5,
            epsilon: 0.01,
            exact_values: DEFAULT_EXACT_VALUES,
        }
    }
}

/// `[sweep]`: grid axes (key → list of numbers or "start:stop:count") and the sweep's options.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SweepConfig {
    pub grid: BTreeMap<String, toml::Value>,
    /// Monte Carlo arms per grid point.
    pub arms_per_point: u64,
    /// Objective for best.json (see `docs/config.md`).
    pub objective: String,
}

impl Default for SweepConfig {
    fn default() -> Self {
        SweepConfig {
            grid: BTreeMap::new(),
            arms_per_point: 64,
            objective: "p95-t-track".into(),
        }
    }
}

/// The per-arm rows a study writes (`--rows`, `output.rows`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Rows {
    /// trials.csv, one row per arm and trial.
    Csv,
    /// trials.parquet (zstd), the same columns.
    Parquet,
    /// No per-arm rows: summaries only.
    None,
}

impl Rows {
    pub fn name(self) -> &'static str {
        match self {
            Rows::Csv => "csv",
            Rows::Parquet => "parquet",
            Rows::None => "none",
        }
    }
}

/// `[output]`: what a run or sweep writes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// Per-arm rows: "csv" (trials.csv), "parquet" (trials.parquet) or "none".
    pub rows: Rows,
}

impl Default for OutputConfig {
    fn default() -> Self {
        OutputConfig { rows: Rows::Csv }
    }
}

/// `[engine]`: how the engines run, never what they compute (no result depends on these keys,
/// so resume and merge do not compare them).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EngineConfig {
    /// Device memory the GPU engine's buffers may take, MiB (`--gpu-memory` wins; unset: the
    /// ILCSWEEP_GPU_MEMORY variable, else the device's default).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gpu_memory_mib: Option<u64>,
}

/// A configuration problem, naming the key and the bad value.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("cannot read config file {path}: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("config file {path}: {msg}")]
    Parse { path: String, msg: String },
    /// `hint` is empty or ` (did you mean `…`?)` (see `table::unknown_key`).
    #[error("unknown config key `{key}`{hint}")]
    UnknownKey { key: String, hint: String },
    #[error("`{key}`: {msg}")]
    BadType { key: String, msg: String },
    #[error("--set {0}: expected key.path=value")]
    BadSet(String),
    /// A bad flag or flag value (`--arms 0`, `--x0` given the wrong number of times), worded by
    /// the command that found it. Like every `ConfigError`, it exits with code 2.
    #[error("{0}")]
    Usage(String),
    #[error("unknown preset `{0}` (known: paper)")]
    UnknownPreset(String),
    #[error("invalid `{key}` = {value}: {reason}")]
    Invalid {
        key: String,
        value: String,
        reason: String,
    },
    #[error(
        "arm.model = \"as-printed\": eq. 32 as printed gives M(q2=0) = [[{m11:.4}, {m12:.4}], [{m12:.4}, {m22:.4}]] \
         with det = {det:.3} < 0, so M is not positive definite and this is not a physical arm \
         (the printed m11 has 2·l1·l2·cos q2 for 2·l1·lc2·cos q2 and m12 adds l2 for I2); use arm.model = \"corrected\""
    )]
    AsPrinted {
        m11: f64,
        m12: f64,
        m22: f64,
        det: f64,
    },
}

impl ConfigError {
    pub fn invalid(key: &str, value: impl std::fmt::Display, reason: impl Into<String>) -> Self {
        ConfigError::Invalid {
            key: key.to_string(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// The `as-printed` refusal, with the numbers of the printed M(0).
pub fn as_printed_error(arm: &ArmParams<f64>) -> ConfigError {
    let m = mass_matrix_as_printed(arm, 0.0);
    ConfigError::AsPrinted {
        m11: m[(0, 0)],
        m12: m[(0, 1)],
        m22: m[(1, 1)],
        det: m.determinant(),
    }
}

/// The base table of a preset.
pub fn preset(name: &str) -> Result<Config, ConfigError> {
    match name {
        "paper" => Ok(Config::default()),
        other => Err(ConfigError::UnknownPreset(other.to_string())),
    }
}

impl Config {
    /// This config as a TOML table (with unset `nominal` keys left out).
    pub fn to_table(&self) -> toml::Table {
        toml::Table::try_from(self).expect("config serialises")
    }
}
