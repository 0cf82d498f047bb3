//! `[ilc]`: the settings of the classical ILC laws (`law.kind = "pd"`, `"gradient"`,
//! `"inverse"`, `"norm-optimal"`; `physics::ilc`, docs/model.md §6) and `init.redraw` (how the
//! initial state changes between trials). Their checks are in `setup::ilc_check`.

use serde::{Deserialize, Serialize};

use crate::physics::ilc::QKind;
use crate::physics::law::Learning;

/// `[ilc]`: the classical laws' gains and Q-filter (ignored by the paper's laws).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IlcConfig {
    /// Whether the classical laws keep the current-trial feedback `Kp e + Kd ė` with
    /// `Kp = law.gamma_p`, `Kd = law.gamma_d` (the paper's PD); false: `Kp = Kd = 0`.
    pub feedback: bool,
    /// PD-type: learning gain on the lead error `e_j[n+1]`, 1/s² (per joint).
    pub lp: [f64; 2],
    /// PD-type: learning gain on the lead error difference `(e_j[n+1] − e_j[n])/dt`, 1/s.
    pub ld: [f64; 2],
    /// PD-type: forgetting factor λ on `f_j` (1: none).
    pub forget: f64,
    /// Gradient: step β of `f + β Gᵀ ε`, 1/s⁴ (G maps rad/s² to rad: its unit is s²).
    pub gradient_step: f64,
    /// Inverse: learning gain β of `f + β G⁻¹ ε` (dimensionless; 1 inverts in one trial).
    pub inverse_gain: f64,
    /// Norm-optimal: weight w of the error, `‖ε‖²_W` with `W = w I` (1/rad²).
    pub w: f64,
    /// Norm-optimal: weight ρ of the change of feedforward, `‖Δf‖²_R` with `R = ρ I`
    /// (s⁴/rad²); only ρ/w matters.
    pub rho: f64,
    /// The Q-filter of the PD-type and inverse laws: `"zero-phase"` (Butterworth, forward and
    /// backward over the trial), `"first-order"` (causal) or `"none"`.
    pub q_filter: QKind,
    /// Order of the zero-phase Butterworth (1 to 8).
    pub q_order: u32,
    /// Cutoff of the Q-filter, Hz (below the Nyquist frequency 1/(2 sim.dt)).
    pub q_cutoff: f64,
}

impl Default for IlcConfig {
    fn default() -> Self {
        IlcConfig {
            feedback: true,
            lp: [100.0, 100.0],
            ld: [100.0, 100.0],
            forget: 1.0,
            gradient_step: 4.0e4,
            inverse_gain: 0.5,
            w: 1.0,
            rho: 1.0e-6,
            q_filter: QKind::ZeroPhase,
            q_order: 2,
            q_cutoff: 50.0,
        }
    }
}

impl IlcConfig {
    /// Whether every key has its default (then a resolved config leaves `[ilc]` out, so that
    /// the study identity of a configuration without it is what it was before the table).
    pub fn is_default(&self) -> bool {
        *self == IlcConfig::default()
    }

    /// The batch-wide settings the engines read.
    pub fn learning(&self) -> Learning {
        Learning {
            lp: self.lp,
            ld: self.ld,
            forget: self.forget,
            gradient_step: self.gradient_step,
            inverse_gain: self.inverse_gain,
            w: self.w,
            rho: self.rho,
            q_filter: self.q_filter,
            q_order: self.q_order,
            q_cutoff: self.q_cutoff,
        }
    }
}

/// `init.redraw`: how a trial's initial state relates to the trial before (ILC_LAWS.md §4).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Redraw {
    /// A fresh draw for every (arm, trial): the paper's setting.
    #[default]
    EveryTrial,
    /// The arm's draw for trial 1 in every trial (identical initial conditions).
    Once,
    /// The arm's draw for trial 1 plus, in every trial, a perturbation uniform on
    /// `±init.jitter` per component, from its own stream.
    Jitter,
    /// Trial 1 from the arm's draw, every later trial from where the trial before ended:
    /// `x_j(0) = x_{j−1}(T)` (the alignment condition).
    Alignment,
}

impl Redraw {
    pub fn is_every_trial(&self) -> bool {
        *self == Redraw::EveryTrial
    }
}

/// The default `init.jitter`: 0.01 rad, 0.01 rad, 0.01 rad/s, 0.01 rad/s.
pub const DEFAULT_JITTER: [f64; 4] = [0.01; 4];

pub fn is_default_jitter(j: &[f64; 4]) -> bool {
    *j == DEFAULT_JITTER
}
