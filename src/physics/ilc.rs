//! Classical iterative learning laws, learned between trials on the U-model's nominal plant
//! (ILC_LAWS.md): per joint a double integrator under the trial's PD, `v = f + Kp e + Kd ė`,
//! whose ZOH model, state `z = (q, q̇)`, is `z[n+1] = Ā z[n] + B f[n] + …` with
//! `A = [[1, dt], [0, 1]]`, `B = [dt²/2, dt]ᵀ`, `C = [1, 0]`, `Ā = A − B [Kp, Kd]`, and Markov
//! parameters `g[k] = C Ā^(k−1) B`. `f` (length `S`) is the feedforward `f_j[n]`, updated in
//! place; `e` (length `S + 1`) the measured error `e_j[n]`, `n = 0..S`; `ε[n] = e[n+1]`.
//! Lifted, `ε_j = r − G f_j` with `G[n, m] = g[n − m + 1]` for `m ≤ n` (lower triangular
//! Toeplitz). Both joints at once (`Vector2`, component 0 = joint 1), each with its own gains.
//!
//! **The laws** (monotone convergence: nominal plant, lifted 2-norm):
//! - `pd` (Arimoto, Kawamura and Miyazaki 1984; Simulink's Iterative Learning Control block):
//!   `f_{j+1}[n] = Q(λ f_j[n] + Lp e[n+1] + Ld (e[n+1] − e[n])/dt)`, lifted `Q(λ f + L ε)` with
//!   `L = Lp I + Ld D`; monotone if `‖Q(λI − L G)‖ < 1` ([`pd_contraction`]).
//! - `gradient` (Bristow, Tharayil and Alleyne 2006; Simulink's block): `f_{j+1} = f_j + β Gᵀ ε_j`,
//!   so `ε_{j+1} = (I − β G Gᵀ) ε_j`; monotone iff `0 < β < 2/‖G‖²` ([`lifted_norm_g`]).
//! - `inverse` (Bristow et al. 2006; Simulink's block): `f_{j+1} = Q(f_j + β G⁻¹ ε_j)`; monotone
//!   if `|1 − β| sup|Q| < 1` on the filter's passband ([`inverse_contraction`]). An unfiltered
//!   inverse law amplifies the Nyquist band: the ZOH double integrator has a sampling zero at
//!   `z = −1`, so `G⁻¹` has a pole there and learns whatever the error holds near `1/(2 dt)`.
//! - `norm-optimal` (Amann, Owens and Rogers 1996): `f_{j+1} = f_j + (GᵀWG + R)⁻¹GᵀW ε_j`,
//!   `W = w I`, `R = ρ I`, the minimiser of `‖ε_{j+1}‖²_W + ‖f_{j+1} − f_j‖²_R`; always monotone
//!   in `‖ε‖` on the nominal plant. Computed in O(S) as a finite-horizon LQ tracking problem
//!   ([`norm_optimal_table`], [`norm_optimal_update`]).
//!
//! **The Q-filter** ([`design_q`], [`q_filter`]): `zero-phase` is a digital Butterworth low-pass
//! of order `m` (bilinear transform, prewarped to `f_c`; second-order sections, one first-order
//! section when `m` is odd; unit DC gain) run forward then backward (`filtfilt`), so its gain is
//! `|H|² = 1/(1 + (tan(π f dt)/tan(π f_c dt))^(2m))` with no phase. Each end is padded by odd
//! reflection over `pad = 3(m + 1)` samples (`2 x[0] − x[k]` in front, `2 x[S−1] − x[S−1−k]`
//! behind, `k = 1..pad`), and each pass starts in the steady state of its first padded sample
//! (scipy's `sosfiltfilt` with `sosfilt_zi`). `first-order` is causal,
//! `y[n] = α y[n−1] + (1 − α) x[n]`, `α = exp(−2π f_c dt)`, from `y[−1] = x[0]`.
//!
//! The per-arm functions allocate nothing and have WGSL twins (keep in sync with
//! shaders/learn.wgsl); the design and convergence functions are host-side, in `f64`.

use std::f64::consts::{PI, TAU};

use nalgebra::{Complex, Vector2};
use serde::{Deserialize, Serialize};

use crate::physics::real::RealScalar;

/// The highest zero-phase filter order.
pub const MAX_ORDER: u32 = 8;
/// The most second-order sections of a filter.
pub const MAX_SECTIONS: usize = (MAX_ORDER as usize).div_ceil(2);
/// The longest zero-phase padding, `3 (MAX_ORDER + 1)` samples.
pub const MAX_PAD: usize = 3 * (MAX_ORDER as usize + 1);
/// Grid points on `[0, π]` of the frequency-domain conditions (both ends included).
const GRID: usize = 4096;

/// The Q-filter of the `pd` and `inverse` laws.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum QKind {
    /// No filter (the identity).
    #[default]
    None,
    /// A Butterworth low-pass run forward and backward.
    ZeroPhase,
    /// A causal first-order low-pass.
    FirstOrder,
}

/// A designed Q-filter ([`design_q`]).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct QDesign {
    /// Which filter.
    pub kind: QKind,
    /// `(b0, b1, b2, a1, a2)` per section, transposed direct form II, denominator
    /// `1 + a1 z⁻¹ + a2 z⁻²`; a first-order section has `b2 = a2 = 0` (zero-phase only).
    pub sections: Vec<[f64; 5]>,
    /// Per section: its state in steady state for a unit step input, times the DC gain of the
    /// sections before it (scipy's `sosfilt_zi`).
    pub zi: Vec<[f64; 2]>,
    /// Samples of odd reflection at each end (zero-phase; 0 otherwise).
    pub pad: usize,
    /// The pole of the first-order filter (0 otherwise).
    pub alpha: f64,
}

/// Designs the Q-filter of `kind` for a trial of `steps` steps at period `dt`: the Butterworth
/// of `order` (1..=8, zero-phase only) or the first-order low-pass, both with cutoff `cutoff_hz`.
/// Refuses a cutoff that is not finite, ≤ 0 or ≥ the Nyquist frequency `1/(2 dt)`, an order out
/// of range, and a padding that the trial cannot hold (`pad ≥ steps`). `QKind::None` takes no
/// parameters and always succeeds.
pub fn design_q(
    kind: QKind,
    order: u32,
    cutoff_hz: f64,
    dt: f64,
    steps: u32,
) -> Result<QDesign, String> {
    if kind == QKind::None {
        return Ok(QDesign::default());
    }
    let mut d = QDesign {
        kind,
        ..QDesign::default()
    };
    if !(dt.is_finite() && dt > 0.0) {
        return Err(format!("Q-filter: dt = {dt} is not a period"));
    }
    let nyquist = 0.5 / dt;
    if !(cutoff_hz.is_finite() && cutoff_hz > 0.0 && cutoff_hz < nyquist) {
        return Err(format!(
            "Q-filter cutoff {cutoff_hz} Hz: it must be above 0 and below the Nyquist frequency \
             1/(2 dt) = {nyquist} Hz"
        ));
    }
    if kind == QKind::FirstOrder {
        d.alpha = (-TAU * cutoff_hz * dt).exp();
        return Ok(d);
    }
    if !(1..=MAX_ORDER).contains(&order) {
        return Err(format!("Q-filter order {order}: not 1 to {MAX_ORDER}"));
    }
    d.pad = 3 * (order as usize + 1);
    if d.pad >= steps as usize {
        return Err(format!(
            "the zero-phase Q-filter of order {order} pads {} samples at each end: the trial \
             needs more than {} steps, not {steps}",
            d.pad, d.pad
        ));
    }
    d.sections = butterworth(order, cutoff_hz * dt);
    d.zi = sections_zi(&d.sections);
    Ok(d)
}

/// The Butterworth low-pass of `order` with cutoff `fc_dt = f_c dt` (cycles per sample) as
/// sections: the analog prototype `1/(u² + 2ζ_k u + 1)`, `ζ_k = sin(π(2k + 1)/(2m))`, and
/// `1/(u + 1)` for an odd order, with `u = c (1 − z⁻¹)/(1 + z⁻¹)`, `c = 1/tan(π f_c dt)`.
fn butterworth(order: u32, fc_dt: f64) -> Vec<[f64; 5]> {
    let m = order as usize;
    let c = 1.0 / (PI * fc_dt).tan();
    let mut out: Vec<[f64; 5]> = (0..m / 2)
        .map(|k| {
            let zeta = (PI * (2 * k + 1) as f64 / (2 * m) as f64).sin();
            let a0 = c * c + 2.0 * zeta * c + 1.0;
            let a2 = (c * c - 2.0 * zeta * c + 1.0) / a0;
            [1.0 / a0, 2.0 / a0, 1.0 / a0, 2.0 * (1.0 - c * c) / a0, a2]
        })
        .collect();
    if m % 2 == 1 {
        let b = 1.0 / (1.0 + c);
        out.push([b, b, 0.0, (1.0 - c) * b, 0.0]);
    }
    out
}

/// scipy's `sosfilt_zi`: each section's steady state for a unit step into the cascade.
fn sections_zi(sections: &[[f64; 5]]) -> Vec<[f64; 2]> {
    let mut scale = 1.0;
    sections
        .iter()
        .map(|&[b0, b1, b2, a1, a2]| {
            let dc = (b0 + b1 + b2) / (1.0 + a1 + a2);
            let z1 = b2 - a2 * dc;
            let zi = [scale * (b1 - a1 * dc + z1), scale * z1];
            scale *= dc;
            zi
        })
        .collect()
}

/// The magnitude of the applied Q-filter at `f_hz`: `|H(e^{iω})|²` for zero-phase (forward and
/// backward), `|H(e^{iω})|` for first order, 1 for none; `ω = 2π f dt`.
pub fn q_gain(d: &QDesign, f_hz: f64, dt: f64) -> f64 {
    q_gain_at(d, TAU * f_hz * dt)
}

/// [`q_gain`] at `ω` (rad/sample).
fn q_gain_at(d: &QDesign, omega: f64) -> f64 {
    let z = Complex::from_polar(1.0, -omega);
    let h = |s: &[f64; 5]| (s[0] + s[1] * z + s[2] * z * z) / (1.0 + s[3] * z + s[4] * z * z);
    match d.kind {
        QKind::None => 1.0,
        QKind::FirstOrder => ((1.0 - d.alpha) / (1.0 - d.alpha * z)).norm(),
        QKind::ZeroPhase => d.sections.iter().map(|s| h(s).norm_sqr()).product(),
    }
}

/// Applies the Q-filter to `x` in place (both joints): see the module doc for the padding and
/// initial states. Keep in sync with shaders/learn.wgsl.
pub fn q_filter<T: RealScalar>(d: &QDesign, x: &mut [Vector2<T>]) {
    match d.kind {
        QKind::None => {}
        QKind::FirstOrder => {
            let (alpha, beta) = (T::lit(d.alpha), T::lit(1.0 - d.alpha));
            let mut y = x.first().copied().unwrap_or_else(Vector2::zeros);
            for v in x.iter_mut() {
                y = y * alpha + *v * beta;
                *v = y;
            }
        }
        QKind::ZeroPhase => zero_phase(d, x),
    }
}

/// The cascade of second-order sections of a zero-phase Q-filter, both joints at once.
struct Cascade<T> {
    coef: [[T; 5]; MAX_SECTIONS],
    zi: [[T; 2]; MAX_SECTIONS],
    len: usize,
    state: [[Vector2<T>; 2]; MAX_SECTIONS],
}

impl<T: RealScalar> Cascade<T> {
    fn new(d: &QDesign) -> Self {
        let mut c = Cascade {
            coef: [[T::zero(); 5]; MAX_SECTIONS],
            zi: [[T::zero(); 2]; MAX_SECTIONS],
            len: d.sections.len().min(MAX_SECTIONS),
            state: [[Vector2::zeros(); 2]; MAX_SECTIONS],
        };
        for s in 0..c.len {
            c.coef[s] = d.sections[s].map(T::lit);
            c.zi[s] = d.zi[s].map(T::lit);
        }
        c
    }

    /// The steady state for a constant input `x0`.
    fn start(&mut self, x0: Vector2<T>) {
        for s in 0..self.len {
            self.state[s] = [x0 * self.zi[s][0], x0 * self.zi[s][1]];
        }
    }

    /// One sample through every section (transposed direct form II).
    fn push(&mut self, x: Vector2<T>) -> Vector2<T> {
        let mut v = x;
        for s in 0..self.len {
            let [b0, b1, b2, a1, a2] = self.coef[s];
            let z = &mut self.state[s];
            let y = v * b0 + z[0];
            z[0] = v * b1 - y * a1 + z[1];
            z[1] = v * b2 - y * a2;
            v = y;
        }
        v
    }
}

/// The zero-phase pass over `x` in place. The back padding's inputs are saved before the
/// forward pass overwrites `x`, and overwritten by its forward outputs for the backward pass.
fn zero_phase<T: RealScalar>(d: &QDesign, x: &mut [Vector2<T>]) {
    let (s, p) = (x.len(), d.pad);
    assert!(p < s && p <= MAX_PAD, "Q-filter pad {p}, {s} samples");
    let two = T::lit(2.0);
    let mut back = [Vector2::zeros(); MAX_PAD];
    for k in 0..p {
        back[k] = x[s - 1] * two - x[s - 2 - k];
    }
    let mut c = Cascade::new(d);
    // Forward: the front padding (outputs dropped), the trial, the back padding.
    c.start(x[0] * two - x[p]);
    for i in 0..p {
        c.push(x[0] * two - x[p - i]);
    }
    for n in 0..s {
        x[n] = c.push(x[n]);
    }
    for k in 0..p {
        back[k] = c.push(back[k]);
    }
    // Backward, from the steady state of the last forward output.
    c.start(if p > 0 { back[p - 1] } else { x[s - 1] });
    for k in (0..p).rev() {
        c.push(back[k]);
    }
    for n in (0..s).rev() {
        x[n] = c.push(x[n]);
    }
}

/// The nominal closed loop of both joints: `Ā` row-major (one component per joint) and `B`.
#[derive(Clone, Copy, Debug)]
struct Loop<T> {
    a: [Vector2<T>; 4],
    b: [T; 2],
}

impl<T: RealScalar> Loop<T> {
    fn new(kp: Vector2<T>, kd: Vector2<T>, dt: T) -> Self {
        let b = [T::lit(0.5) * dt * dt, dt];
        let one = Vector2::repeat(T::one());
        let a = [
            one - kp * b[0],
            Vector2::repeat(dt) - kd * b[0],
            -(kp * b[1]),
            one - kd * b[1],
        ];
        Loop { a, b }
    }

    /// `Ā z + B u`.
    fn step(&self, z: [Vector2<T>; 2], u: Vector2<T>) -> [Vector2<T>; 2] {
        let a = &self.a;
        [
            a[0].component_mul(&z[0]) + a[1].component_mul(&z[1]) + u * self.b[0],
            a[2].component_mul(&z[0]) + a[3].component_mul(&z[1]) + u * self.b[1],
        ]
    }

    /// `Āᵀ μ + Cᵀ c`.
    fn adjoint(&self, mu: [Vector2<T>; 2], c: Vector2<T>) -> [Vector2<T>; 2] {
        let a = &self.a;
        [
            a[0].component_mul(&mu[0]) + a[2].component_mul(&mu[1]) + c,
            a[1].component_mul(&mu[0]) + a[3].component_mul(&mu[1]),
        ]
    }
}

/// `Ā` (row-major) and `B` of one joint, in `f64`.
fn loop_f64(kp: f64, kd: f64, dt: f64) -> ([f64; 4], [f64; 2]) {
    let l = Loop::new(Vector2::repeat(kp), Vector2::repeat(kd), dt);
    (l.a.map(|v| v.x), l.b)
}

/// The PD-type law: `f[n] ← Q(λ f[n] + Lp e[n+1] + Ld (e[n+1] − e[n])/dt)`, `λ = forget`, per
/// joint. Keep in sync with shaders/learn.wgsl.
pub fn pd_update<T: RealScalar>(
    f: &mut [Vector2<T>],
    e: &[Vector2<T>],
    lp: Vector2<T>,
    ld: Vector2<T>,
    forget: T,
    dt: T,
    q: &QDesign,
) {
    for n in 0..f.len() {
        let de = (e[n + 1] - e[n]) / dt;
        f[n] = f[n] * forget + lp.component_mul(&e[n + 1]) + ld.component_mul(&de);
    }
    q_filter(q, f);
}

/// The gradient law: `f ← f + β Gᵀ ε`, `Gᵀε` by the adjoint backward pass `μ[S] = 0`,
/// `μ[n] = Āᵀ μ[n+1] + Cᵀ ε[n]`, `(Gᵀε)[n] = Bᵀ μ[n]` (from `(Gᵀε)[m] = Σ_{n ≥ m} g[n − m + 1] ε[n]`
/// with `g[k] = C Ā^(k−1) B`). `kp`, `kd`: the current-trial PD per joint. Keep in sync with
/// shaders/learn.wgsl.
pub fn gradient_update<T: RealScalar>(
    f: &mut [Vector2<T>],
    e: &[Vector2<T>],
    beta: T,
    kp: Vector2<T>,
    kd: Vector2<T>,
    dt: T,
) {
    let l = Loop::new(kp, kd, dt);
    let mut mu = [Vector2::zeros(); 2];
    for n in (0..f.len()).rev() {
        mu = l.adjoint(mu, e[n + 1]);
        f[n] += (mu[0] * l.b[0] + mu[1] * l.b[1]) * beta;
    }
}

/// The inverse law: `f ← Q(f + β G⁻¹ ε)`, `G⁻¹ε` by forward substitution through the model:
/// `d[n] = (ε[n] − C Ā z[n]) / (C B)`, `z[n+1] = Ā z[n] + B d[n]`, `z[0] = 0`. Without a
/// Q-filter it amplifies the Nyquist band (module doc). Keep in sync with shaders/learn.wgsl.
pub fn inverse_update<T: RealScalar>(
    f: &mut [Vector2<T>],
    e: &[Vector2<T>],
    beta: T,
    kp: Vector2<T>,
    kd: Vector2<T>,
    dt: T,
    q: &QDesign,
) {
    let l = Loop::new(kp, kd, dt);
    let mut z = [Vector2::zeros(); 2];
    for n in 0..f.len() {
        let free = l.step(z, Vector2::zeros());
        let d = (e[n + 1] - free[0]) / l.b[0];
        z = [free[0] + d * l.b[0], free[1] + d * l.b[1]];
        f[n] += d * beta;
    }
    q_filter(q, f);
}

/// One step `n` of the norm-optimal law's gains for one joint ([`norm_optimal_table`]), with
/// `h_n = ρ + Bᵀ P_{n+1} B` and `P` the Riccati matrix.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NoGain<T> {
    /// `M_n = Ā − B K_n`, row-major.
    pub m: [T; 4],
    /// `K_n = Bᵀ P_{n+1} Ā / h_n`.
    pub k: [T; 2],
    /// `(w / h_n) B`: the feedforward `u_ff[n] = gᵀ σ[n+1]` of the costate.
    pub g: [T; 2],
    /// `B = (dt²/2, dt)`.
    pub b: [T; 2],
}

impl<T: RealScalar> NoGain<T> {
    /// The same gains in another float.
    pub fn cast<U: RealScalar>(&self) -> NoGain<U> {
        let c = |x: T| U::lit(x.to_f64());
        NoGain {
            m: self.m.map(c),
            k: self.k.map(c),
            g: self.g.map(c),
            b: self.b.map(c),
        }
    }
}

/// The gains of both joints at one step, one component per joint.
fn joint_pair<T: RealScalar>(a: &NoGain<T>, b: &NoGain<T>) -> NoGain<Vector2<T>> {
    let v = |x: T, y: T| Vector2::new(x, y);
    NoGain {
        m: std::array::from_fn(|i| v(a.m[i], b.m[i])),
        k: std::array::from_fn(|i| v(a.k[i], b.k[i])),
        g: std::array::from_fn(|i| v(a.g[i], b.g[i])),
        b: std::array::from_fn(|i| v(a.b[i], b.b[i])),
    }
}

/// 2×2 row-major product `x y`.
fn mul2(x: [f64; 4], y: [f64; 4]) -> [f64; 4] {
    [
        x[0] * y[0] + x[1] * y[2],
        x[0] * y[1] + x[1] * y[3],
        x[2] * y[0] + x[3] * y[2],
        x[2] * y[1] + x[3] * y[3],
    ]
}

/// The norm-optimal law's gains for one joint (length `steps`), from the LQ tracking problem
/// `min Σ_{n=1}^{S} w (e[n] − C x[n])² + Σ_{n=0}^{S−1} ρ u[n]²`, `x[n+1] = Ā x[n] + B u[n]`,
/// `x[0] = 0`, whose minimiser `u = Δf` is `(w GᵀG + ρ I)⁻¹ w Gᵀ ε`. Backward Riccati recursion
/// from `P_S = w CᵀC`: `h_n = ρ + Bᵀ P_{n+1} B`, `K_n = Bᵀ P_{n+1} Ā / h_n`, `M_n = Ā − B K_n`,
/// `P_n = M_nᵀ P_{n+1} M_n + ρ K_nᵀ K_n + w CᵀC` (Joseph form). Needs `w > 0`, `ρ > 0`.
pub fn norm_optimal_table(
    kp: f64,
    kd: f64,
    dt: f64,
    w: f64,
    rho: f64,
    steps: u32,
) -> Vec<NoGain<f64>> {
    let (a, b) = loop_f64(kp, kd, dt);
    let mut p = [w, 0.0, 0.0, 0.0];
    let mut out = Vec::with_capacity(steps as usize);
    for _ in 0..steps {
        let pb = [p[0] * b[0] + p[1] * b[1], p[2] * b[0] + p[3] * b[1]];
        let h = rho + b[0] * pb[0] + b[1] * pb[1];
        let k = [
            (pb[0] * a[0] + pb[1] * a[2]) / h,
            (pb[0] * a[1] + pb[1] * a[3]) / h,
        ];
        let m = [
            a[0] - b[0] * k[0],
            a[1] - b[0] * k[1],
            a[2] - b[1] * k[0],
            a[3] - b[1] * k[1],
        ];
        let g = [w / h * b[0], w / h * b[1]];
        out.push(NoGain { m, k, g, b });
        let mpm = mul2([m[0], m[2], m[1], m[3]], mul2(p, m));
        p = [
            mpm[0] + rho * k[0] * k[0] + w,
            mpm[1] + rho * k[0] * k[1],
            mpm[2] + rho * k[1] * k[0],
            mpm[3] + rho * k[1] * k[1],
        ];
    }
    out.reverse();
    out
}

/// The norm-optimal law: `f ← f + (w GᵀG + ρ I)⁻¹ w Gᵀ ε`, joint 1 with `tables[0]`, joint 2
/// with `tables[1]` (each of length `S`, [`norm_optimal_table`]). Backward pass for the costate:
/// `σ[S] = Cᵀ e[S]`, `u_ff[n] = g_nᵀ σ[n+1]`, `σ[n] = Cᵀ e[n] + M_nᵀ σ[n+1]` (`n ≥ 1`); forward
/// pass: `x[0] = 0`, `Δf[n] = u_ff[n] − K_n x[n]`, `x[n+1] = M_n x[n] + B u_ff[n]`. `e` is
/// scratch: on return `e[n+1]` holds `u_ff[n]` (`e[0]` is left as it was). Keep in sync
/// with shaders/learn.wgsl.
pub fn norm_optimal_update<T: RealScalar>(
    f: &mut [Vector2<T>],
    e: &mut [Vector2<T>],
    tables: [&[NoGain<T>]; 2],
) {
    let s = f.len();
    let cm = |a: Vector2<T>, b: Vector2<T>| a.component_mul(&b);
    let mut sg = [e[s], Vector2::zeros()];
    for n in (0..s).rev() {
        let t = joint_pair(&tables[0][n], &tables[1][n]);
        let uff = cm(t.g[0], sg[0]) + cm(t.g[1], sg[1]);
        if n > 0 {
            sg = [
                cm(t.m[0], sg[0]) + cm(t.m[2], sg[1]) + e[n],
                cm(t.m[1], sg[0]) + cm(t.m[3], sg[1]),
            ];
        }
        e[n + 1] = uff;
    }
    let mut x = [Vector2::zeros(); 2];
    for n in 0..s {
        let t = joint_pair(&tables[0][n], &tables[1][n]);
        let uff = e[n + 1];
        f[n] += uff - cm(t.k[0], x[0]) - cm(t.k[1], x[1]);
        x = [
            cm(t.m[0], x[0]) + cm(t.m[1], x[1]) + cm(t.b[0], uff),
            cm(t.m[2], x[0]) + cm(t.m[3], x[1]) + cm(t.b[1], uff),
        ];
    }
}

/// `y[n] = (G f)[n]` of both joints by forward simulation (`z[0] = 0`).
fn g_times<T: RealScalar>(l: &Loop<T>, f: &[Vector2<T>], y: &mut [Vector2<T>]) {
    let mut z = [Vector2::zeros(); 2];
    for n in 0..f.len() {
        z = l.step(z, f[n]);
        y[n] = z[0];
    }
}

/// `‖G‖₂` of one joint for a trial of `steps` steps, by power iteration on `GᵀG` with the O(S)
/// products `G f` (forward simulation) and `Gᵀ ε` (the adjoint of [`gradient_update`]), until
/// the estimate of `‖G‖²` changes by at most 1e-9 relative, or 500 iterations. The gradient law
/// converges monotonically iff `0 < β < 2/‖G‖²`.
pub fn lifted_norm_g(kp: f64, kd: f64, dt: f64, steps: u32) -> f64 {
    let s = steps as usize;
    let (kp, kd) = (Vector2::repeat(kp), Vector2::repeat(kd));
    let l = Loop::new(kp, kd, dt);
    let mut v = vec![Vector2::repeat(1.0); s];
    let mut e = vec![Vector2::zeros(); s + 1];
    let mut last = 0.0;
    for _ in 0..500 {
        let norm = v.iter().map(|x| x.x * x.x).sum::<f64>().sqrt();
        if norm == 0.0 {
            return 0.0;
        }
        v.iter_mut().for_each(|x| *x /= norm);
        g_times(&l, &v, &mut e[1..]);
        let sq: f64 = e.iter().map(|x| x.x * x.x).sum();
        v.fill(Vector2::zeros());
        gradient_update(&mut v, &e, 1.0, kp, kd, dt);
        if (sq - last).abs() <= 1e-9 * sq {
            return sq.sqrt();
        }
        last = sq;
    }
    last.sqrt()
}

/// The frequency-domain (S → ∞) estimate of the pd law's monotone-convergence factor for one
/// joint: `sup_ω |Q(e^{iω})| |λ − L(e^{iω}) G̃(e^{iω})|` over `ω ∈ [0, π]` (4097 points),
/// with `G̃(e^{iω}) = Σ_{k≥0} g[k+1] e^{−iωk} = C (I − e^{−iω} Ā)⁻¹ B` the symbol of the lifted
/// Toeplitz `G` and `L(e^{iω}) = lp + ld (1 − e^{−iω})/dt`, `|Q|` as in [`q_gain`]. Below 1 is
/// the condition `‖Q(λI − LG)‖ < 1`: it bounds the lifted 2-norm of the unfiltered
/// `λI − LG` at every S (a finite section of a Toeplitz operator) and is sufficient as S grows,
/// but it is not the finite-S norm of the filtered law (the padding makes `Q` not Toeplitz).
/// Infinite when `Ā` has an eigenvalue on or outside the unit circle (e.g. `kp = kd = 0`).
pub fn pd_contraction(
    lp: f64,
    ld: f64,
    forget: f64,
    kp: f64,
    kd: f64,
    dt: f64,
    q: &QDesign,
) -> f64 {
    let (a, b) = loop_f64(kp, kd, dt);
    let (tr, det) = (a[0] + a[3], a[0] * a[3] - a[1] * a[2]);
    // Jury: both roots of z² − tr z + det strictly inside the unit circle.
    if !(det < 1.0 && tr.abs() < 1.0 + det) {
        return f64::INFINITY;
    }
    let mut sup = 0.0f64;
    for i in 0..=GRID {
        let omega = PI * i as f64 / GRID as f64;
        let w = Complex::from_polar(1.0, -omega);
        let m = (1.0 - w * a[0]) * (1.0 - w * a[3]) - w * w * a[1] * a[2];
        let g = ((1.0 - w * a[3]) * b[0] + w * a[1] * b[1]) / m;
        let l = lp + ld * (1.0 - w) / dt;
        sup = sup.max(q_gain_at(q, omega) * (forget - l * g).norm());
    }
    sup
}

/// The inverse law's monotone-convergence factor `|1 − β| sup_ω |Q(e^{iω})|` (over the same
/// grid as [`pd_contraction`]; the sup is the passband's, 1 at DC, so this is `|1 − β|` for
/// these filters up to rounding). Below 1 is the condition `‖Q(1 − β)‖ < 1`.
pub fn inverse_contraction(beta: f64, q: &QDesign) -> f64 {
    let sup = (0..=GRID)
        .map(|i| q_gain_at(q, PI * i as f64 / GRID as f64))
        .fold(0.0, f64::max);
    (1.0 - beta).abs() * sup
}

#[cfg(test)]
mod tests;
