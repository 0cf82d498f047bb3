//! The arm, the controller, the learning law and the integrator against independent
//! derivations and known properties (MODEL.md §1–3).

use approx::assert_relative_eq;
use nalgebra::{Matrix2, Vector2, Vector4};
use proptest::prelude::*;

use ilcsweep::physics::control::u_model_torque;
use ilcsweep::physics::law::{
    control_step, rectify_phi, rectify_window, rectifying_vector, Rectify, Reference,
};
use ilcsweep::physics::model::*;
use ilcsweep::physics::real::fast_sincos;
use ilcsweep::physics::rollout::rk4_step;
use ilcsweep::physics::trajectory::{desired, Disturbance, Trajectory};

const P: ArmParams<f64> = ArmParams::PAPER;

fn no_dist() -> Disturbance<f64> {
    Disturbance {
        constant: Vector2::zeros(),
        amplitude: Vector2::zeros(),
        omega: 1.0,
        phase: 0.0,
    }
}

/// M from the link Jacobians: Σ m Jvᵀ Jv + I Jωᵀ Jω (independent of eq. 32's closed form).
fn mass_from_jacobians(p: &ArmParams<f64>, q: Vector2<f64>) -> Matrix2<f64> {
    let (s1, c1) = q[0].sin_cos();
    let (s12, c12) = (q[0] + q[1]).sin_cos();
    let jv1 = Matrix2::new(-p.lc1 * s1, 0.0, p.lc1 * c1, 0.0);
    let jv2 = Matrix2::new(
        -p.l1 * s1 - p.lc2 * s12,
        -p.lc2 * s12,
        p.l1 * c1 + p.lc2 * c12,
        p.lc2 * c12,
    );
    let jw1 = Matrix2::new(1.0, 0.0, 0.0, 0.0);
    let jw2 = Matrix2::new(1.0, 1.0, 0.0, 0.0);
    jv1.transpose() * jv1 * p.m1
        + jv2.transpose() * jv2 * p.m2
        + jw1.transpose() * jw1 * p.i1
        + jw2.transpose() * jw2 * p.i2
}

fn mass(q: Vector2<f64>) -> Matrix2<f64> {
    mass_matrix(&P, &trig(q))
}

#[test]
fn mass_matrix_hand_values_at_zero() {
    // m11 = 0.0625 + (0.25 + 0.0625 + 2·0.5·0.25) + 0.2, m12 = 0.0625 + 0.125 + 0.1, m22 = 0.1625
    let m = mass(Vector2::new(0.0, 0.0));
    assert_relative_eq!(m[(0, 0)], 0.825, epsilon = 1e-15);
    assert_relative_eq!(m[(0, 1)], 0.2875, epsilon = 1e-15);
    assert_relative_eq!(m[(1, 0)], 0.2875, epsilon = 1e-15);
    assert_relative_eq!(m[(1, 1)], 0.1625, epsilon = 1e-15);
    // q2 = π/2: the cos q2 terms vanish.
    let m = mass(Vector2::new(0.3, std::f64::consts::FRAC_PI_2));
    assert_relative_eq!(m[(0, 0)], 0.575, epsilon = 1e-15);
    assert_relative_eq!(m[(0, 1)], 0.1625, epsilon = 1e-15);
}

#[test]
fn gravity_and_coriolis_hand_values() {
    // q = (0, 0): G1 = (0.25 + 0.5)·9.81 + 0.25·9.81, G2 = 0.25·9.81.
    let tr = trig(Vector2::new(0.0, 0.0));
    let g = gravity(&P, &tr);
    assert_relative_eq!(g[0], 9.81, epsilon = 1e-14);
    assert_relative_eq!(g[1], 2.4525, epsilon = 1e-14);
    // q2 = π/2, q̇ = (1, 2): h = −m2 l1 lc2 = −0.125; C = [[hq̇2, h(q̇1+q̇2)], [−hq̇1, 0]].
    let tr = trig(Vector2::new(0.0, std::f64::consts::FRAC_PI_2));
    let c = coriolis(&P, &tr, Vector2::new(1.0, 2.0));
    assert_relative_eq!(c[(0, 0)], -0.25, epsilon = 1e-15);
    assert_relative_eq!(c[(0, 1)], -0.375, epsilon = 1e-15);
    assert_relative_eq!(c[(1, 0)], 0.125, epsilon = 1e-15);
    assert_eq!(c[(1, 1)], 0.0);
}

#[test]
fn as_printed_mass_matrix_is_indefinite() {
    let m = mass_matrix_as_printed(&P, 0.0);
    assert_relative_eq!(m[(0, 0)], 1.075, epsilon = 1e-12);
    assert_relative_eq!(m[(0, 1)], 0.6875, epsilon = 1e-12);
    assert_relative_eq!(m.determinant(), -0.297_968_75, epsilon = 1e-12);
}

/// ∂M/∂q_i by central differences.
fn dm_dq(q: Vector2<f64>, i: usize) -> Matrix2<f64> {
    let eps = 1e-6;
    let mut qp = q;
    let mut qm = q;
    qp[i] += eps;
    qm[i] -= eps;
    (mass(qp) - mass(qm)) / (2.0 * eps)
}

proptest! {
    #[test]
    fn mass_matches_jacobian_form(q1 in -7.0..7.0f64, q2 in -7.0..7.0f64) {
        let q = Vector2::new(q1, q2);
        let a = mass(q);
        let b = mass_from_jacobians(&P, q);
        prop_assert!((a - b).abs().max() < 1e-14, "{a} vs {b}");
    }

    #[test]
    fn mass_is_symmetric_positive_definite(q1 in -7.0..7.0f64, q2 in -7.0..7.0f64) {
        let m = mass(Vector2::new(q1, q2));
        prop_assert_eq!(m[(0, 1)], m[(1, 0)]);
        prop_assert!(m[(0, 0)] > 0.0 && m.determinant() > 0.0);
    }

    #[test]
    fn coriolis_is_christoffel_and_mdot_minus_2c_is_skew(
        q1 in -4.0..4.0f64, q2 in -4.0..4.0f64, v1 in -5.0..5.0f64, v2 in -5.0..5.0f64,
    ) {
        let q = Vector2::new(q1, q2);
        let qd = Vector2::new(v1, v2);
        let c = coriolis(&P, &trig(q), qd);
        let dm = [dm_dq(q, 0), dm_dq(q, 1)];
        // Christoffel symbols of the first kind: c_kj = Σ_i ½(∂m_kj/∂q_i + ∂m_ki/∂q_j − ∂m_ij/∂q_k) q̇_i.
        for k in 0..2 {
            for j in 0..2 {
                let mut ckj = 0.0;
                for i in 0..2 {
                    ckj += 0.5 * (dm[i][(k, j)] + dm[j][(k, i)] - dm[k][(i, j)]) * qd[i];
                }
                prop_assert!((c[(k, j)] - ckj).abs() < 1e-7, "c[{k},{j}] = {} vs {ckj}", c[(k, j)]);
            }
        }
        let mdot = dm[0] * qd[0] + dm[1] * qd[1];
        let n = mdot - c * 2.0;
        prop_assert!((n + n.transpose()).abs().max() < 1e-7);
    }

    #[test]
    fn u_model_with_exact_model_gives_commanded_acceleration(
        q1 in -4.0..4.0f64, q2 in -4.0..4.0f64, v1 in -5.0..5.0f64, v2 in -5.0..5.0f64,
        a1 in -100.0..100.0f64, a2 in -100.0..100.0f64,
    ) {
        let q = Vector2::new(q1, q2);
        let qd = Vector2::new(v1, v2);
        let v = Vector2::new(a1, a2);
        let tr = trig(q);
        let u = u_model_torque(&P, &tr, qd, v, Vector2::zeros());
        let qdd = arm_accel(&P, &tr, qd, u);
        prop_assert!((qdd - v).abs().max() < 1e-10 * (1.0 + v.abs().max()));
    }

    #[test]
    fn fast_sincos_is_within_two_ulp_of_libm(x in -1.0e5..1.0e5f64) {
        let (s, c) = fast_sincos(x);
        prop_assert!((s - x.sin()).abs() <= 4.5e-16, "sin {x}: {s} vs {}", x.sin());
        prop_assert!((c - x.cos()).abs() <= 4.5e-16, "cos {x}: {c} vs {}", x.cos());
    }
}

fn energy(x: &Vector4<f64>) -> f64 {
    kinetic_energy(&P, x) + potential_energy(&P, x)
}

fn integrate_free(x0: Vector4<f64>, t_end: f64, h: f64) -> Vector4<f64> {
    let steps = (t_end / h).round() as usize;
    let d = no_dist();
    let mut x = x0;
    for n in 0..steps {
        x = rk4_step(
            &P,
            &d,
            &x,
            &state_trig(&x),
            Vector2::zeros(),
            n as f64 * h,
            h,
        );
    }
    x
}

#[test]
fn energy_is_conserved_without_input() {
    let x0 = Vector4::new(0.4, 0.9, 0.5, 0.3);
    let e0 = energy(&x0);
    let d = no_dist();
    let mut x = x0;
    let mut worst: f64 = 0.0;
    for n in 0..10_000 {
        x = rk4_step(
            &P,
            &d,
            &x,
            &state_trig(&x),
            Vector2::zeros(),
            n as f64 * 1e-3,
            1e-3,
        );
        worst = worst.max(((energy(&x) - e0) / e0).abs());
    }
    assert!(worst <= 1e-8, "relative energy drift {worst:e} over 10 s");
    assert!(x[2].abs() > 0.1, "the arm must actually move under gravity");
}

#[test]
fn rk4_is_fourth_order() {
    let x0 = Vector4::new(0.4, 0.9, 0.5, 0.3);
    let reference = integrate_free(x0, 1.0, 1e-4 / 4.0);
    let err = |h: f64| (integrate_free(x0, 1.0, h) - reference).norm();
    let (e1, e2, e3) = (err(0.01), err(0.005), err(0.0025));
    let o1 = (e1 / e2).log2();
    let o2 = (e2 / e3).log2();
    assert!(
        (3.6..4.4).contains(&o1) && (3.6..4.4).contains(&o2),
        "observed orders {o1:.2}, {o2:.2}"
    );
}

#[test]
fn rectifying_pulse_has_unit_area_and_vanishes_after_window() {
    for trial in 0..6 {
        let w = rectify_window(Rectify::Shrinking, 2.0, 0.1, trial);
        assert_relative_eq!(w, 0.1 / 2f64.powi(trial as i32), epsilon = 1e-15);
        // Midpoint rule on a fine grid over [0, 2w].
        let n = 200_000;
        let dt = 2.0 * w / n as f64;
        let area: f64 = (0..n)
            .map(|i| rectify_phi((i as f64 + 0.5) * dt, w) * dt)
            .sum();
        assert_relative_eq!(area, 1.0, epsilon = 1e-6);
        assert_eq!(rectify_phi(w, w), 0.0);
        assert_eq!(rectify_phi(1.5 * w, w), 0.0);
        assert!(rectify_phi(0.0, w) > 0.0);
    }
    assert_eq!(rectify_window(Rectify::Fixed, 2.0, 0.1, 5), 0.1);
    assert_eq!(rectify_window(Rectify::None, 2.0, 0.1, 5), 0.0);
}

#[test]
fn rectifying_vector_readings() {
    use ilcsweep::physics::control::ControllerKind::{Direct, UModel};
    let traj = Trajectory {
        amplitude: Vector2::new(1.0, 1.0),
        omega: Vector2::new(3.0, 3.0),
        phase: Vector2::new(0.0, std::f64::consts::FRAC_PI_2),
        offset: Vector2::zeros(),
    };
    let (y, yd) = desired(&traj, 0.0);
    let xd0 = Vector4::new(y[0], y[1], yd[0], yd[1]);
    assert_relative_eq!(xd0, Vector4::new(0.0, 1.0, 3.0, 0.0), epsilon = 1e-15);
    let xs = [
        Vector4::new(0.1, 0.2, 0.3, 0.4),
        Vector4::new(0.5, 0.6, 0.7, 0.9),
    ];
    let g = Vector2::new(200.0, 100.0);
    // next, U-model: Γp e_0(0) + (q̇_0(0) − q̇_1(0)).
    let r = rectifying_vector(Reference::Next, UModel, &P, g, &xd0, &xs, 0);
    assert_relative_eq!(
        r,
        Vector2::new(200.0 * -0.1 - 0.4, 100.0 * 0.8 - 0.5),
        epsilon = 1e-12
    );
    // previous: nothing in trial 0; in trial 1, Γp e_0(0) + (q̇_0(0) − q̇_1(0)).
    assert_eq!(
        rectifying_vector(Reference::Previous, UModel, &P, g, &xd0, &xs, 0),
        Vector2::zeros()
    );
    let r = rectifying_vector(Reference::Previous, UModel, &P, g, &xd0, &xs, 1);
    assert_relative_eq!(r, Vector2::new(-20.0 - 0.4, 80.0 - 0.5), epsilon = 1e-12);
    // desired: Γp e_0(0) + (q̇_d(0) − q̇_0(0)).
    let r = rectifying_vector(Reference::Desired, UModel, &P, g, &xd0, &xs, 0);
    assert_relative_eq!(r, Vector2::new(-20.0 + 2.7, 80.0 - 0.4), epsilon = 1e-12);
    // direct torque: the velocity part is multiplied by M̂(q_j(0)).
    let r = rectifying_vector(Reference::Desired, Direct, &P, g, &xd0, &xs, 0);
    let mv = mass(Vector2::new(0.1, 0.2)) * Vector2::new(2.7, -0.4);
    assert_relative_eq!(r, Vector2::new(-20.0, 80.0) + mv, epsilon = 1e-12);
}

#[test]
fn learning_law_step_semantics() {
    use ilcsweep::physics::law::LawKind::{Current, Previous};
    let prev = Vector2::new(1.0, 2.0);
    let learn = Vector2::new(10.0, 20.0);
    let rect = Vector2::new(100.0, 200.0);
    // current: applied = prev + learn + rect; stored keeps rect or not.
    assert_eq!(
        control_step(Current, true, prev, learn, rect),
        (prev + learn + rect, prev + learn + rect)
    );
    assert_eq!(
        control_step(Current, false, prev, learn, rect),
        (prev + learn + rect, prev + learn)
    );
    // previous: applied = prev + rect (no feedback); stored adds this trial's error for the next.
    assert_eq!(
        control_step(Previous, true, prev, learn, rect),
        (prev + rect, prev + rect + learn)
    );
    assert_eq!(
        control_step(Previous, false, prev, learn, rect),
        (prev + rect, prev + learn)
    );
}

#[test]
fn desired_trajectory_is_the_papers() {
    let traj = Trajectory {
        amplitude: Vector2::new(1.0, 1.0),
        omega: Vector2::new(3.0, 3.0),
        phase: Vector2::new(0.0, std::f64::consts::FRAC_PI_2),
        offset: Vector2::zeros(),
    };
    for t in [0.0, 0.7, 3.3, 9.999, 10.0] {
        let (y, yd) = desired(&traj, t);
        assert_relative_eq!(y[0], (3.0 * t).sin(), epsilon = 1e-14);
        assert_relative_eq!(y[1], (3.0 * t).cos(), epsilon = 1e-14);
        assert_relative_eq!(yd[0], 3.0 * (3.0 * t).cos(), epsilon = 1e-13);
        assert_relative_eq!(yd[1], -3.0 * (3.0 * t).sin(), epsilon = 1e-13);
    }
}
