//! The iterative learning law (paper eq. 13–15) and the readings of it that the paper leaves
//! open (`docs/model.md` §3, MODEL.md §3 (a)–(e)).
//!
//! Trials are numbered `j = 0..K`. During trial `j` the command is
//! - `current` (eq. 13 literally): `v_j(t) = v_{j−1}(t) + Γp e_j(t) + Γd ė_j(t) + φ_j(t) R_j`,
//!   computed from the error measured at that instant and applied at once;
//! - `previous` (the proof's eq. 18): `v_j(t) = v_{j−1}(t) + Γp e_{j−1}(t) + Γd ė_{j−1}(t) + φ_j(t) R_j`,
//!   learned from the last trial, no feedback within the trial.
//!
//! `R_j = B(0)⁺ X_j` is the rectifying vector of eq. 15 and `φ_j` the triangular pulse of eq. 14.
//! The CPU computes `R_j` before each trial ([`rectifying_vector`]); the shader only evaluates
//! `φ_j` ([`rectify_phi`], twin of `rectify_phi` in `shaders/common.wgsl`).

use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::physics::control::ControllerKind;
use crate::physics::model::{mass_matrix, trig, ArmParams};
use crate::physics::real::Real;

/// Whose error the learning term uses (MODEL.md §3 a).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// The error of the trial being run, as feedback (eq. 13).
    Current,
    /// The error of the previous trial, learned between trials (eq. 18).
    Previous,
}

/// The window of the rectifying pulse `φ_j` (MODEL.md §3 b, e).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Rectify {
    /// `h / a^j`: the proposed law (eq. 14).
    Shrinking,
    /// `h` in every trial: the comparison law read as `a = 1`.
    Fixed,
    /// No rectifying term.
    None,
}

/// Which initial states `X_j` of eq. 15 compares (MODEL.md §3 c).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Reference {
    /// `X_j = B(0) Γp e_j(0) + x_j(0) − x_{j+1}(0)` (eq. 15 literally; not causal on a real arm).
    Next,
    /// `X_j = B(0) Γp e_{j−1}(0) + x_{j−1}(0) − x_j(0)`, and no term in trial 0.
    Previous,
    /// `X_j = B(0) Γp e_j(0) + x_d(0) − x_j(0)`.
    Desired,
}

impl LawKind {
    /// Numeric code shared with WGSL (`LAW_*` in `common.wgsl`).
    pub fn code(self) -> u32 {
        match self {
            LawKind::Current => 0,
            LawKind::Previous => 1,
        }
    }
}

/// The window length of trial `j`'s pulse, s (0 when there is no rectifying term).
pub fn rectify_window(rectify: Rectify, a: f64, h: f64, trial: u32) -> f64 {
    match rectify {
        Rectify::Shrinking => h / a.powi(trial as i32),
        Rectify::Fixed => h,
        Rectify::None => 0.0,
    }
}

/// Eq. 14: `φ(t) = (2/w)(1 − t/w)` on `[0, w]`, 0 after (unit area), with `w = h/a^j` (1/s).
#[inline(always)]
pub fn rectify_phi<T: Real>(t: T, window: T) -> T {
    if window > T::zero() && t < window {
        T::lit(2.0) / window * (T::one() - t / window)
    } else {
        T::zero()
    }
}

/// `B(0)⁺ Δx` for a state difference `Δx`: the velocity part under the U-model (`B = [0; I]`),
/// `M̂(q(0))` times it for direct torque (`B = [0; M̂⁻¹]`).
fn b_pinv(
    kind: ControllerKind,
    nominal: &ArmParams<f64>,
    x0: &Vector4<f64>,
    dx: &Vector4<f64>,
) -> Vector2<f64> {
    let dv = Vector2::new(dx[2], dx[3]);
    match kind {
        ControllerKind::UModel => dv,
        ControllerKind::Direct => mass_matrix(nominal, &trig(Vector2::new(x0[0], x0[1]))) * dv,
    }
}

/// The rectifying vector `R_j = B(0)⁺ X_j` of trial `j` (eq. 15 under the chosen reference),
/// from the initial states `x0s` (`x0s[j]` is trial `j`'s; with `Reference::Next` it must also
/// hold `x0s[j + 1]`) and the desired start `xd0`. `B(0)` is taken at `x_j(0)`.
pub fn rectifying_vector(
    reference: Reference,
    controller: ControllerKind,
    nominal: &ArmParams<f64>,
    gamma_p: Vector2<f64>,
    xd0: &Vector4<f64>,
    x0s: &[Vector4<f64>],
    trial: usize,
) -> Vector2<f64> {
    let pos_err = |x: &Vector4<f64>| Vector2::new(xd0[0] - x[0], xd0[1] - x[1]);
    let xj = &x0s[trial];
    let (e0, dx) = match reference {
        Reference::Next => (pos_err(xj), xj - x0s[trial + 1]),
        Reference::Desired => (pos_err(xj), xd0 - xj),
        Reference::Previous => {
            if trial == 0 {
                return Vector2::zeros();
            }
            let prev = &x0s[trial - 1];
            (pos_err(prev), prev - xj)
        }
    };
    gamma_p.component_mul(&e0) + b_pinv(controller, nominal, xj, &dx)
}
