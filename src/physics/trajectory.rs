//! The desired joint trajectory (eq. 34 by default: `y1d = sin 3t`, `y2d = cos 3t`) and the
//! disturbance torque `u_a(t)`, both sums of a constant and a sinusoid.
//!
//! Twins in `shaders/common.wgsl`: `reduce_angle`, `desired`, `disturbance`.

use nalgebra::Vector2;

use crate::physics::real::{Mask, Real};

/// Per joint `y_d(t) = offset + amplitude · sin(omega · t + phase)`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Trajectory<T> {
    /// Amplitude per joint, rad (paper: 1, 1).
    pub amplitude: Vector2<T>,
    /// Angular frequency per joint, rad/s (paper: 3, 3).
    pub omega: Vector2<T>,
    /// Phase per joint, rad (paper: 0, π/2, so that `y2d = cos 3t`).
    pub phase: Vector2<T>,
    /// Offset per joint, rad (paper: 0, 0).
    pub offset: Vector2<T>,
}

/// A disturbance torque `u_a(t) = constant + amplitude · sin(omega · t + phase)`, N·m per joint.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Disturbance<T> {
    /// Constant part, N·m.
    pub constant: Vector2<T>,
    /// Sinusoid amplitude, N·m.
    pub amplitude: Vector2<T>,
    /// Sinusoid angular frequency, rad/s.
    pub omega: T,
    /// Sinusoid phase, rad.
    pub phase: T,
}

/// `x` reduced to `[-π, π]` (WGSL's `sin`/`cos` are accurate only there; harmless in f64).
#[inline(always)]
pub fn reduce_angle<T: Real>(x: T) -> T {
    let two_pi = T::two_pi();
    x - two_pi * (x * (T::one() / two_pi)).rint()
}

/// Desired position and velocity `(y_d(t), ẏ_d(t))`, rad and rad/s.
#[inline(always)]
pub fn desired<T: Real>(tr: &Trajectory<T>, t: T) -> (Vector2<T>, Vector2<T>) {
    let mut y = Vector2::zeros();
    let mut yd = Vector2::zeros();
    for j in 0..2 {
        let (s, c) = reduce_angle(tr.omega[j] * t + tr.phase[j]).sincos();
        y[j] = tr.offset[j] + tr.amplitude[j] * s;
        yd[j] = tr.amplitude[j] * tr.omega[j] * c;
    }
    (y, yd)
}

/// The plant state `x_d(0) = [y_d(0), ẏ_d(0)]` the trajectory starts from.
pub fn desired_state0<T: Real>(tr: &Trajectory<T>) -> nalgebra::Vector4<T> {
    let (y, yd) = desired(tr, T::zero());
    nalgebra::Vector4::new(y[0], y[1], yd[0], yd[1])
}

/// The disturbance torque `u_a(t)`, N·m.
#[inline(always)]
pub fn disturbance<T: Real>(d: &Disturbance<T>, t: T) -> Vector2<T> {
    // The project's own sin_cos, as the shader (not libm's sin: one set of numerics).
    let s = reduce_angle(d.omega * t + d.phase).sincos().0;
    d.constant + d.amplitude * s
}

impl<T: Real> Disturbance<T> {
    /// Whether the sinusoidal part is switched on (saves three `sin` per RK4 step when off);
    /// for lanes, in any lane.
    #[inline(always)]
    pub fn has_sine(&self) -> bool {
        self.sine_mask().any()
    }

    /// The lanes whose sinusoidal part is switched on.
    #[inline(always)]
    pub fn sine_mask(&self) -> T::Mask {
        self.amplitude[0].not_eq(T::zero()) | self.amplitude[1].not_eq(T::zero())
    }
}

/// Where a rollout reads `(y_d(t_n), ẏ_d(t_n))` at control step `n`: a table of its own values
/// (`desired_table`, one entry per step, per lane for a lane type), or for the lane engine one
/// scalar table shared by every lane when all arms follow the same trajectory
/// ([`Broadcast`](crate::physics::lanes::Broadcast)). Either gives the same bits.
pub trait DesiredAt<T> {
    /// The desired position and velocity at step `n`.
    fn at(&self, n: usize) -> (Vector2<T>, Vector2<T>);
}

impl<T: Copy> DesiredAt<T> for [(Vector2<T>, Vector2<T>)] {
    #[inline(always)]
    fn at(&self, n: usize) -> (Vector2<T>, Vector2<T>) {
        self[n]
    }
}
