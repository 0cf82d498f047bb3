//! The controllers (paper §2.1, eq. 2–8).
//!
//! The U-model of this plant is linear in `u` (eq. 3: `v = α0 + α1 u + E` with `α1 = M̂⁻¹`,
//! `α0 = −M̂⁻¹(Ĉ q̇ + Ĝ)`, `E = −M̂⁻¹ û_a`), so the root solving of eq. 7 is the closed form
//! of eq. 8: `u = (v − α0 − E)/α1 = M̂ v + Ĉ q̇ + Ĝ + û_a`, a dynamic inversion in which the
//! learning output `v` is the commanded joint acceleration. "Without U-model" (Fig. 4) the
//! learning output is applied as torque: `u = v`.
//!
//! Twins in `shaders/common.wgsl`: `u_model_torque`, `control_torque`.

use nalgebra::Vector2;
use serde::{Deserialize, Serialize};

use crate::physics::model::{coriolis, gravity, mass_matrix, ArmParams, Trig};
use crate::physics::real::Real;

/// Which controller turns the learning output `v` into torque.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ControllerKind {
    /// Eq. 8: `u = M̂ v + Ĉ q̇ + Ĝ + û_a` (`v` in rad/s²).
    UModel,
    /// `u = v` (`v` in N·m), the paper's "without U-model".
    Direct,
}

impl ControllerKind {
    /// The numeric code shared with WGSL (keep in sync with `CONTROLLER_*` in `common.wgsl`).
    pub fn code(self) -> u32 {
        match self {
            ControllerKind::UModel => 0,
            ControllerKind::Direct => 1,
        }
    }
}

/// Eq. 8 for the nominal model `nom`: `u = M̂(q) v + Ĉ(q, q̇) q̇ + Ĝ(q) + û_a` (N·m), with
/// `tr = trig(q)` of the measured angles.
#[inline(always)]
pub fn u_model_torque<T: Real>(
    nom: &ArmParams<T>,
    tr: &Trig<T>,
    qd: Vector2<T>,
    v: Vector2<T>,
    ua_hat: Vector2<T>,
) -> Vector2<T> {
    mass_matrix(nom, tr) * v + coriolis(nom, tr, qd) * qd + gravity(nom, tr) + ua_hat
}

/// The torque the controller applies for learning output `v` at the measured state `(q, q̇)`,
/// `tr = trig(q)`.
#[inline(always)]
pub fn control_torque<T: Real>(
    kind: ControllerKind,
    nom: &ArmParams<T>,
    tr: &Trig<T>,
    qd: Vector2<T>,
    v: Vector2<T>,
    ua_hat: Vector2<T>,
) -> Vector2<T> {
    match kind {
        ControllerKind::UModel => u_model_torque(nom, tr, qd, v, ua_hat),
        ControllerKind::Direct => v,
    }
}
