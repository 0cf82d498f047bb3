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
//! `φ_j` at each control step ([`rectify_pulse`]: [`rectify_phi`] sampled or [`rectify_mean`]
//! averaged over the period, as `law.pulse` says; twins of the functions of the same names in
//! `shaders/common.wgsl`).

use nalgebra::{Vector2, Vector4};
use serde::{Deserialize, Serialize};

use crate::physics::control::ControllerKind;
use crate::physics::model::{mass_matrix, trig, ArmParams};
use crate::physics::real::Real;

/// The learning law: the paper's two readings of whose error it learns from (MODEL.md §3 a),
/// or a classical ILC law learned between trials (`physics::ilc`, ILC_LAWS.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LawKind {
    /// The error of the trial being run, as feedback (eq. 13).
    Current,
    /// The error of the previous trial, learned between trials (eq. 18).
    Previous,
    /// PD-type (Arimoto) ILC with a Q-filter: `f_{j+1} = Q(λ f_j + Lp ε_j + Ld Δε_j/dt)`.
    Pd,
    /// Gradient ILC on the nominal model: `f_{j+1} = f_j + β Gᵀ ε_j`.
    Gradient,
    /// Inverse-model ILC with a Q-filter: `f_{j+1} = Q(f_j + β G⁻¹ ε_j)`.
    Inverse,
    /// Norm-optimal ILC (Amann, Owens and Rogers 1996).
    NormOptimal,
}

/// The classical laws' settings, the same for every arm of a batch (`[ilc]`, docs/config.md):
/// the gains of each law and the Q-filter (`physics::ilc`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Learning {
    /// PD-type gains on the lead error (1/s²) and its difference (1/s), per joint.
    pub lp: [f64; 2],
    pub ld: [f64; 2],
    /// PD-type forgetting factor λ.
    pub forget: f64,
    /// Gradient step β, 1/s⁴.
    pub gradient_step: f64,
    /// Inverse learning gain β.
    pub inverse_gain: f64,
    /// Norm-optimal weights w (error) and ρ (change of feedforward).
    pub w: f64,
    pub rho: f64,
    /// The Q-filter of the PD-type and inverse laws.
    pub q_filter: crate::physics::ilc::QKind,
    pub q_order: u32,
    /// Hz.
    pub q_cutoff: f64,
}

/// Where a trial's measured errors go: nowhere (`()`, the paper's laws: compiled out) or, for
/// a classical law, one entry per sample `n = 0..=S` of a slice (twin of `errs` in
/// `shaders/rollout.wgsl`).
pub trait ErrorSink<T> {
    /// Whether errors are kept (a compile-time constant of the sink type).
    const ON: bool;
    fn put(&mut self, n: usize, e: Vector2<T>);
}

impl<T> ErrorSink<T> for () {
    const ON: bool = false;
    #[inline(always)]
    fn put(&mut self, _: usize, _: Vector2<T>) {}
}

impl<T> ErrorSink<T> for &mut [Vector2<T>] {
    const ON: bool = true;
    #[inline(always)]
    fn put(&mut self, n: usize, e: Vector2<T>) {
        self[n] = e;
    }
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

/// How a sampled controller holds eq. 14's pulse over a control period `[t_n, t_n + dt)`
/// (MODEL.md §3 k, `docs/model.md` §3).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Pulse {
    /// `φ(t_n)`, sampled at the start of the period: the trial applies `Σ_n φ(n·dt)·dt`,
    /// more than eq. 14's unit area when the window spans few periods.
    #[default]
    Sampled,
    /// The mean of `φ` over the period, `(1/dt) ∫_{t_n}^{t_n+dt} φ`: unit area at any `dt`.
    Averaged,
}

impl Pulse {
    /// Numeric code shared with WGSL (`PULSE_*` in `common.wgsl`, the `PULSE` pipeline constant).
    pub fn code(self) -> u32 {
        match self {
            Pulse::Sampled => 0,
            Pulse::Averaged => 1,
        }
    }

    /// The default reading (so that a default config serialises as it did before the key).
    pub fn is_sampled(&self) -> bool {
        *self == Pulse::Sampled
    }
}

impl LawKind {
    /// Numeric code shared with WGSL (`LAW_*` in `common.wgsl`).
    pub fn code(self) -> u32 {
        match self {
            LawKind::Current => 0,
            LawKind::Previous => 1,
            LawKind::Pd => 2,
            LawKind::Gradient => 3,
            LawKind::Inverse => 4,
            LawKind::NormOptimal => 5,
        }
    }

    /// Whether this is a classical ILC law: within a trial `v = f_j + Kp e + Kd ė` (the
    /// current-trial feedback, `law.gamma_p`, `law.gamma_d`) with the feedforward `f_j`
    /// unchanged, and `f_{j+1}` learned between trials from the trial's error (`physics::ilc`).
    /// The paper's rectifying term does not apply to them.
    pub fn is_classical(self) -> bool {
        !matches!(self, LawKind::Current | LawKind::Previous)
    }

    /// Every kind, in `code()` order.
    pub const ALL: [LawKind; 6] = [
        LawKind::Current,
        LawKind::Previous,
        LawKind::Pd,
        LawKind::Gradient,
        LawKind::Inverse,
        LawKind::NormOptimal,
    ];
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
    T::when(
        window.greater(T::zero()) & t.less(window),
        || T::lit(2.0) / window * (T::one() - t / window),
        T::zero,
    )
}

/// The mean of eq. 14's `φ` over the control period `[t, t + dt)`, with `φ = 0` outside
/// `[0, window]` (1/s). `φ` is linear on the window, so over a whole period inside it the mean
/// is `φ` at the period's midpoint, `(2/w)·((r − dt/2)/w)` with `r = w − t` the part of the
/// window left; when the window ends within the period (`r < dt`, also `w < dt` at `t = 0`) it
/// is `(1/dt) ∫_t^w φ = (r/w)²/dt`. Both forms are continuous at `r = dt` and `r = 0`, so a
/// rounding-level difference in `r` never moves the result by more than rounding; they are
/// written on `r` so that nothing cancels (`(2w − 2t − dt)/w²` would), and do not rely on fused
/// multiply-adds. Twin of `rectify_mean` in `shaders/common.wgsl` (keep in sync).
#[inline(always)]
pub fn rectify_mean<T: Real>(t: T, dt: T, window: T) -> T {
    T::when(
        window.greater(T::zero()) & t.less(window),
        || {
            let r = window - t;
            T::when(
                r.greater_eq(dt),
                || T::lit(2.0) / window * ((r - T::lit(0.5) * dt) / window),
                || {
                    let f = r / window;
                    f * f / dt
                },
            )
        },
        T::zero,
    )
}

/// The rectifying pulse the law holds over the control period starting at `t_n = t`: eq. 14
/// sampled ([`rectify_phi`]) or averaged over the period ([`rectify_mean`]). Twin of
/// `rectify_pulse` in `shaders/common.wgsl` (keep in sync), where `pulse` is the `PULSE`
/// pipeline constant.
#[inline(always)]
pub fn rectify_pulse<T: Real>(pulse: Pulse, t: T, dt: T, window: T) -> T {
    match pulse {
        Pulse::Sampled => rectify_phi(t, window),
        Pulse::Averaged => rectify_mean(t, dt, window),
    }
}

/// The area a trial's pulse applies, `Σ_n pulse(t_n)·dt` over the control steps
/// `n = 0..steps` with `t_n = n·dt` as the rollout computes it (eq. 14 has area 1; 0 when there
/// is no rectifying term).
pub fn pulse_area(pulse: Pulse, window: f64, dt: f64, steps: u32) -> f64 {
    let mut area = 0.0;
    for n in 0..steps {
        let t = n as f64 * dt;
        if t >= window {
            break;
        }
        area += rectify_pulse(pulse, t, dt, window) * dt;
    }
    area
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

/// The learning law at one control step: from the stored command `prev` (`v_{j−1}(t)`, or for
/// the previous-trial law `v_{j−1}(t) + Γ e_{j−1}(t)`), the learning term `learn = Γp e + Γd ė`
/// of this instant and the rectifying term `rect = φ_j(t) R_j`, returns the command applied now
/// and the value stored for the next trial.
#[inline(always)]
pub fn control_step<T: Real>(
    law: LawKind,
    keep_rectify: bool,
    prev: Vector2<T>,
    learn: Vector2<T>,
    rect: Vector2<T>,
) -> (Vector2<T>, Vector2<T>) {
    let kept = if keep_rectify { rect } else { Vector2::zeros() };
    match law {
        LawKind::Current => {
            let v = prev + learn + rect;
            (v, prev + learn + kept)
        }
        LawKind::Previous => {
            let v = prev + rect;
            (v, prev + kept + learn)
        }
        // A classical law: the stored feedforward plus the current-trial feedback; the
        // feedforward is learned between trials (`physics::ilc`).
        _ => (prev + learn + rect, prev),
    }
}
