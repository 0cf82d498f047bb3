//! The plant: the two-link planar arm of the paper's eq. 1 and eq. 32, in the standard
//! (Spong) form that corrects the paper's two typos (see `docs/model.md`).
//!
//! State `x = [q1, q2, q̇1, q̇2]` (rad, rad/s); angles from the horizontal, gravity down.
//! `M(q) q̈ + C(q, q̇) q̇ + G(q) + u_a = u`.
//!
//! Every function here has a twin of the same name in `shaders/common.wgsl`; keep them in sync.

use nalgebra::{Matrix2, Vector2, Vector4};

use crate::physics::real::{Real, RealScalar};

/// Physical parameters of the arm (eq. 33 by default). SI units throughout.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmParams<T> {
    /// Mass of link 1, kg (paper: 1).
    pub m1: T,
    /// Mass of link 2, kg (paper: 1).
    pub m2: T,
    /// Length of link 1, m (paper: 0.5).
    pub l1: T,
    /// Length of link 2, m (paper: 0.5; it does not enter the dynamics).
    pub l2: T,
    /// Distance from joint 1 to the centre of mass of link 1, m (paper: 0.25).
    pub lc1: T,
    /// Distance from joint 2 to the centre of mass of link 2, m (paper: 0.25).
    pub lc2: T,
    /// Inertia of link 1 about its centre of mass, kg·m² (paper: 0.1).
    pub i1: T,
    /// Inertia of link 2 about its centre of mass, kg·m² (paper: 0.1).
    pub i2: T,
    /// Gravitational acceleration, m/s² (paper: 9.81).
    pub g: T,
}

impl ArmParams<f64> {
    /// The parameters of the paper's eq. 33.
    pub const PAPER: ArmParams<f64> = ArmParams {
        m1: 1.0,
        m2: 1.0,
        l1: 0.5,
        l2: 0.5,
        lc1: 0.25,
        lc2: 0.25,
        i1: 0.1,
        i2: 0.1,
        g: 9.81,
    };
}

impl<T: RealScalar> ArmParams<T> {
    /// The same parameters in another float type.
    pub fn cast<U: RealScalar>(&self) -> ArmParams<U> {
        let c = |x: T| U::lit(x.to_f64());
        ArmParams {
            m1: c(self.m1),
            m2: c(self.m2),
            l1: c(self.l1),
            l2: c(self.l2),
            lc1: c(self.lc1),
            lc2: c(self.lc2),
            i1: c(self.i1),
            i2: c(self.i2),
            g: c(self.g),
        }
    }
}

/// The trigonometric values of a configuration that `M`, `C` and `G` need, computed once.
#[derive(Clone, Copy, Debug)]
pub struct Trig<T> {
    pub c1: T,
    pub s2: T,
    pub c2: T,
    /// cos(q1 + q2)
    pub c12: T,
}

impl<T: Real> Trig<T> {
    /// `a` in the lanes of `m`, else `b`.
    #[inline(always)]
    pub fn select(m: T::Mask, a: Trig<T>, b: Trig<T>) -> Trig<T> {
        Trig {
            c1: T::select(m, a.c1, b.c1),
            s2: T::select(m, a.s2, b.s2),
            c2: T::select(m, a.c2, b.c2),
            c12: T::select(m, a.c12, b.c12),
        }
    }
}

/// `sin`/`cos` of the joint angles (two `sin_cos` calls; cos(q1+q2) by the sum formula).
#[inline(always)]
pub fn trig<T: Real>(q: Vector2<T>) -> Trig<T> {
    let (s1, c1) = q[0].sincos();
    let (s2, c2) = q[1].sincos();
    Trig {
        c1,
        s2,
        c2,
        c12: c1 * c2 - s1 * s2,
    }
}

/// Inertia matrix `M(q)` of eq. 32, corrected: `m11 = m1 lc1² + m2 (l1² + lc2² + 2 l1 lc2 cos q2)
/// + I1 + I2`, `m12 = m21 = m2 (lc2² + l1 lc2 cos q2) + I2`, `m22 = m2 lc2² + I2` (kg·m²).
#[inline(always)]
pub fn mass_matrix<T: Real>(p: &ArmParams<T>, tr: &Trig<T>) -> Matrix2<T> {
    let two = T::lit(2.0);
    let m22 = p.m2 * p.lc2 * p.lc2 + p.i2;
    let m12 = m22 + p.m2 * p.l1 * p.lc2 * tr.c2;
    let m11 = p.m1 * p.lc1 * p.lc1
        + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2 + two * p.l1 * p.lc2 * tr.c2)
        + p.i1
        + p.i2;
    Matrix2::new(m11, m12, m12, m22)
}

/// Coriolis and centrifugal matrix `C(q, q̇)` of eq. 32 with `h = -m2 l1 lc2 sin q2`:
/// `C = [[h q̇2, h (q̇1 + q̇2)], [-h q̇1, 0]]` (kg·m²/s).
#[inline(always)]
pub fn coriolis<T: Real>(p: &ArmParams<T>, tr: &Trig<T>, qd: Vector2<T>) -> Matrix2<T> {
    let h = -p.m2 * p.l1 * p.lc2 * tr.s2;
    Matrix2::new(h * qd[1], h * (qd[0] + qd[1]), -h * qd[0], T::zero())
}

/// Gravity torque `G(q)` of eq. 32 (N·m).
#[inline(always)]
pub fn gravity<T: Real>(p: &ArmParams<T>, tr: &Trig<T>) -> Vector2<T> {
    let g2 = p.m2 * p.lc2 * p.g * tr.c12;
    Vector2::new((p.m1 * p.lc1 + p.m2 * p.l1) * p.g * tr.c1 + g2, g2)
}

/// Solves the 2×2 system `m x = b` in closed form (`m` symmetric positive definite here).
#[inline(always)]
pub fn solve2<T: Real>(m: &Matrix2<T>, b: Vector2<T>) -> Vector2<T> {
    let inv_det = T::one() / (m[(0, 0)] * m[(1, 1)] - m[(0, 1)] * m[(1, 0)]);
    Vector2::new(
        (m[(1, 1)] * b[0] - m[(0, 1)] * b[1]) * inv_det,
        (m[(0, 0)] * b[1] - m[(1, 0)] * b[0]) * inv_det,
    )
}

/// Joint accelerations of the plant: `q̈ = M⁻¹ (u − u_a − C q̇ − G)` (rad/s²).
#[inline(always)]
pub fn arm_accel<T: Real>(
    p: &ArmParams<T>,
    tr: &Trig<T>,
    qd: Vector2<T>,
    tau: Vector2<T>,
) -> Vector2<T> {
    let m = mass_matrix(p, tr);
    let rhs = tau - coriolis(p, tr, qd) * qd - gravity(p, tr);
    solve2(&m, rhs)
}

/// `ẋ = [q̇, q̈]` for the net torque `tau = u − u_a` (eq. 9 with `W = 0`), with `tr = trig(q)`.
#[inline(always)]
pub fn state_derivative<T: Real>(
    p: &ArmParams<T>,
    x: &Vector4<T>,
    tr: &Trig<T>,
    tau: Vector2<T>,
) -> Vector4<T> {
    let qd = Vector2::new(x[2], x[3]);
    let a = arm_accel(p, tr, qd, tau);
    Vector4::new(qd[0], qd[1], a[0], a[1])
}

/// `trig` of the angles of a state.
#[inline(always)]
pub fn state_trig<T: Real>(x: &Vector4<T>) -> Trig<T> {
    trig(Vector2::new(x[0], x[1]))
}

/// Kinetic energy `½ q̇ᵀ M q̇` (J).
pub fn kinetic_energy<T: Real>(p: &ArmParams<T>, x: &Vector4<T>) -> T {
    let q = Vector2::new(x[0], x[1]);
    let qd = Vector2::new(x[2], x[3]);
    let m = mass_matrix(p, &trig(q));
    T::lit(0.5) * qd.dot(&(m * qd))
}

/// Potential energy `P = (m1 lc1 + m2 l1) g sin q1 + m2 lc2 g sin(q1 + q2)` (J).
pub fn potential_energy<T: Real>(p: &ArmParams<T>, x: &Vector4<T>) -> T {
    (p.m1 * p.lc1 + p.m2 * p.l1) * p.g * x[0].sin() + p.m2 * p.lc2 * p.g * (x[0] + x[1]).sin()
}

/// Inertia matrix exactly as eq. 32 is printed (`2 l1 l2 cos q2` in `m11`, `+ l2` in `m12`).
/// Used only to explain why `arm.model = "as-printed"` is refused.
pub fn mass_matrix_as_printed(p: &ArmParams<f64>, q2: f64) -> Matrix2<f64> {
    let c2 = q2.cos();
    let m11 = p.m1 * p.lc1 * p.lc1
        + p.m2 * (p.l1 * p.l1 + p.lc2 * p.lc2 + 2.0 * p.l1 * p.l2 * c2)
        + p.i1
        + p.i2;
    let m12 = p.m2 * (p.lc2 * p.lc2 + p.l1 * p.lc2 * c2) + p.l2;
    let m22 = p.m2 * p.lc2 * p.lc2 + p.i2;
    Matrix2::new(m11, m12, m12, m22)
}

/// The smallest leading minor and determinant of `M(q2)` over all `q2`, for the corrected model.
/// `det M` is a concave quadratic in `cos q2`, so its minimum is at `cos q2 = ±1`.
pub fn min_det_mass(p: &ArmParams<f64>) -> (f64, f64) {
    let mut min_m11 = f64::INFINITY;
    let mut min_det = f64::INFINITY;
    for q2 in [0.0, std::f64::consts::PI] {
        let tr = trig(Vector2::new(0.0, q2));
        let m = mass_matrix(p, &tr);
        min_m11 = min_m11.min(m[(0, 0)]);
        min_det = min_det.min(m.determinant());
    }
    (min_m11, min_det)
}

/// Largest eigenvalue of `M(q)⁻¹` over `q2` (1/(kg·m²)), from a fine grid of `q2`.
pub fn max_inv_mass_eig(p: &ArmParams<f64>) -> f64 {
    (0..=720)
        .map(|i| {
            let q2 = i as f64 * std::f64::consts::PI / 360.0;
            let m = mass_matrix(p, &trig(Vector2::new(0.0, q2)));
            let tr = m.trace();
            let det = m.determinant();
            let lmin = 0.5 * (tr - (tr * tr - 4.0 * det).max(0.0).sqrt());
            1.0 / lmin
        })
        .fold(0.0, f64::max)
}
