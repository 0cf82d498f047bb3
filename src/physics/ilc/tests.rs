//! The laws against their lifted forms (ILC_LAWS.md §2), built here independently with
//! `DMatrix` from Markov parameters by powers of `Ā`; the Q-filter against the analytic
//! Butterworth response and scipy's `sosfiltfilt`; the convergence conditions against the
//! lifted model.

use super::*;
use nalgebra::{DMatrix, DVector, Matrix2, RowVector2};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

type V = Vector2<f64>;

const S: usize = 200;
/// `(dt, kp per joint, kd per joint)`.
const CASES: [(f64, [f64; 2], [f64; 2]); 4] = [
    (1e-3, [200.0, 50.0], [200.0, 20.0]),
    (0.01, [200.0, 50.0], [200.0, 20.0]),
    (1e-3, [0.0, 50.0], [0.0, 20.0]),
    (0.01, [0.0, 0.0], [0.0, 0.0]),
];

/// The lifted `G` of one joint: `G[n, m] = g[n − m + 1]`, `g[k] = C Ā^(k−1) B`.
fn lifted(kp: f64, kd: f64, dt: f64, s: usize) -> DMatrix<f64> {
    let b = nalgebra::Vector2::new(dt * dt / 2.0, dt);
    let abar = Matrix2::new(1.0, dt, 0.0, 1.0) - b * RowVector2::new(kp, kd);
    let mut g = Vec::with_capacity(s);
    let mut power = Matrix2::identity();
    for _ in 0..s {
        g.push((power * b)[0]);
        power = abar * power;
    }
    DMatrix::from_fn(s, s, |n, m| if m <= n { g[n - m] } else { 0.0 })
}

/// Both joints' lifted `G` of a case.
fn lifted_pair(dt: f64, kp: [f64; 2], kd: [f64; 2]) -> [DMatrix<f64>; 2] {
    [lifted(kp[0], kd[0], dt, S), lifted(kp[1], kd[1], dt, S)]
}

/// Random `f` (length `s`, scaled by `f_scale`) and `e` (length `s + 1`).
fn signals(seed: u64, s: usize, f_scale: f64) -> (Vec<V>, Vec<V>) {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut draw = |len: usize, k: f64| -> Vec<V> {
        (0..len)
            .map(|_| V::new(rng.random_range(-1.0..1.0), rng.random_range(-1.0..1.0)) * k)
            .collect()
    };
    let f = draw(s, f_scale);
    (f, draw(s + 1, 1.0))
}

fn joint(x: &[V], j: usize) -> DVector<f64> {
    DVector::from_iterator(x.len(), x.iter().map(|v| v[j]))
}

/// `ε` of joint `j`: `e[1..=S]`.
fn eps(e: &[V], j: usize) -> DVector<f64> {
    joint(&e[1..], j)
}

/// The change of joint `j`'s feedforward.
fn delta(after: &[V], before: &[V], j: usize) -> DVector<f64> {
    joint(after, j) - joint(before, j)
}

fn rel(got: &DVector<f64>, want: &DVector<f64>) -> f64 {
    (got - want).norm() / want.norm()
}

fn sigma_max(g: &DMatrix<f64>) -> f64 {
    g.singular_values().max()
}

/// `e` with `e[0] = 0` and `ε` of both joints.
fn from_eps(eps: [&DVector<f64>; 2]) -> Vec<V> {
    let mut e = vec![V::zeros()];
    e.extend((0..eps[0].len()).map(|n| V::new(eps[0][n], eps[1][n])));
    e
}

fn none() -> QDesign {
    design_q(QKind::None, 0, 0.0, 0.0, 0).unwrap()
}

#[test]
fn gradient_is_beta_g_transpose_eps() {
    for (c, &(dt, kp, kd)) in CASES.iter().enumerate() {
        let gs = lifted_pair(dt, kp, kd);
        let beta = 1.0 / sigma_max(&gs[0]).powi(2);
        let (f0, e) = signals(c as u64, S, 0.01);
        let mut f = f0.clone();
        gradient_update(&mut f, &e, beta, V::from(kp), V::from(kd), dt);
        for j in 0..2 {
            let want = gs[j].transpose() * eps(&e, j) * beta;
            let r = rel(&delta(&f, &f0, j), &want);
            assert!(r < 1e-10, "case {c} joint {j}: {r:e}");
        }
    }
}

#[test]
fn norm_optimal_solves_the_lifted_problem() {
    for (c, &(dt, kp, kd)) in CASES.iter().enumerate() {
        let gs = lifted_pair(dt, kp, kd);
        let (f0, e) = signals(10 + c as u64, S, 0.01);
        for &(w, ratio) in &[(1.0, 1e-2), (50.0, 1.0)] {
            let rho = [0, 1].map(|j| ratio * w * sigma_max(&gs[j]).powi(2));
            let tables = [0, 1].map(|j| norm_optimal_table(kp[j], kd[j], dt, w, rho[j], S as u32));
            let (mut f, mut scratch) = (f0.clone(), e.clone());
            norm_optimal_update(&mut f, &mut scratch, [&tables[0], &tables[1]]);
            assert_eq!(scratch[0], e[0], "e[0] is left as it was");
            for j in 0..2 {
                let g = &gs[j];
                let a = g.transpose() * g * w + DMatrix::identity(S, S) * rho[j];
                let want = a.lu().solve(&(g.transpose() * eps(&e, j) * w)).unwrap();
                let r = rel(&delta(&f, &f0, j), &want);
                assert!(r < 1e-10, "case {c} w {w} joint {j}: {r:e}");
            }
        }
    }
}

/// `G` is ill-conditioned (its symbol vanishes at the sampling zero z = −1, and the entries
/// span dt² to S·dt), so a reference `G⁻¹ε` from a dense solve would carry its own error of
/// about cond(G)·1e-16; the residual `G Δf − β ε` is what forward substitution must get right.
#[test]
fn inverse_solves_g_delta_eq_beta_eps() {
    let beta = 0.6;
    for (c, &(dt, kp, kd)) in CASES.iter().enumerate() {
        let gs = lifted_pair(dt, kp, kd);
        let (f0, e) = signals(20 + c as u64, S, 0.01);
        let mut f = f0.clone();
        inverse_update(&mut f, &e, beta, V::from(kp), V::from(kd), dt, &none());
        for j in 0..2 {
            let r = rel(&(&gs[j] * delta(&f, &f0, j)), &(eps(&e, j) * beta));
            assert!(r < 1e-10, "case {c} joint {j}: {r:e}");
        }
    }
}

#[test]
fn pd_is_its_formula_and_filters_it() {
    let (lp, ld, forget) = (V::new(3.0, 5.0), V::new(0.2, 0.1), 0.98);
    for (c, &(dt, _, _)) in CASES.iter().enumerate() {
        let (f0, e) = signals(30 + c as u64, S, 1.0);
        let mut f = f0.clone();
        pd_update(&mut f, &e, lp, ld, forget, dt, &none());
        for j in 0..2 {
            let want = DVector::from_fn(S, |n, _| {
                forget * f0[n][j] + lp[j] * e[n + 1][j] + ld[j] * (e[n + 1][j] - e[n][j]) / dt
            });
            let r = rel(&joint(&f, j), &want);
            assert!(r < 1e-10, "case {c} joint {j}: {r:e}");
        }
        let q = design_q(QKind::ZeroPhase, 4, 0.1 / dt, dt, S as u32).unwrap();
        let mut filtered = f0.clone();
        pd_update(&mut filtered, &e, lp, ld, forget, dt, &q);
        q_filter(&q, &mut f);
        assert_eq!(filtered, f, "case {c}: Q of the unfiltered update");
        assert_ne!(filtered, f0);
    }
}

/// `|H|² = 1/(1 + (tan(π f dt)/tan(π f_c dt))^(2m))`.
fn butterworth_sq(m: u32, f: f64, fc: f64, dt: f64) -> f64 {
    1.0 / (1.0 + ((PI * f * dt).tan() / (PI * fc * dt).tan()).powi(2 * m as i32))
}

/// `|(1 − α)/(1 − α e^{−iω})|`.
fn first_order_gain(alpha: f64, f: f64, dt: f64) -> f64 {
    let z = Complex::from_polar(1.0, -TAU * f * dt);
    ((1.0 - alpha) / (1.0 - alpha * z)).norm()
}

#[test]
fn q_gain_is_the_butterworth_response() {
    let (dt, fc) = (1e-3, 50.0);
    for m in 1..=8 {
        let q = design_q(QKind::ZeroPhase, m, fc, dt, S as u32).unwrap();
        assert_eq!(q.sections.len(), m.div_ceil(2) as usize);
        assert_eq!(q.pad, 3 * (m as usize + 1));
        for f in [0.0, 5.0, 30.0, 45.0, 50.0, 55.0, 70.0, 100.0, 200.0, 450.0] {
            let (got, want) = (q_gain(&q, f, dt), butterworth_sq(m, f, fc, dt));
            assert!(
                (got - want).abs() < 1e-9,
                "order {m} at {f} Hz: {got} vs {want}"
            );
        }
        assert!(
            (q_gain(&q, fc, dt) - 0.5).abs() < 1e-12,
            "|H|² = 1/2 at the cutoff"
        );
    }
    let q = design_q(QKind::FirstOrder, 0, 20.0, dt, S as u32).unwrap();
    assert!((q.alpha - (-TAU * 20.0 * dt).exp()).abs() < 1e-15);
    for f in [0.0, 10.0, 20.0, 80.0, 499.0] {
        let (got, want) = (q_gain(&q, f, dt), first_order_gain(q.alpha, f, dt));
        assert!((got - want).abs() < 1e-12, "first order at {f} Hz");
    }
    assert_eq!(q_gain(&none(), 123.0, dt), 1.0);
}

/// Least-squares amplitude and cosine part of `y[n] ≈ a sin(ωn) + b cos(ωn)` over the middle
/// half of the signal.
fn amplitude(y: &[f64], omega: f64) -> (f64, f64) {
    let (lo, hi) = (y.len() / 4, 3 * y.len() / 4);
    let (mut ss, mut sc, mut cc, mut ys, mut yc) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for n in lo..hi {
        let (s, c) = (omega * n as f64).sin_cos();
        (ss, sc, cc, ys, yc) = (
            ss + s * s,
            sc + s * c,
            cc + c * c,
            ys + y[n] * s,
            yc + y[n] * c,
        );
    }
    let det = ss * cc - sc * sc;
    let (a, b) = ((ys * cc - yc * sc) / det, (yc * ss - ys * sc) / det);
    ((a * a + b * b).sqrt(), b)
}

#[test]
fn sinusoid_amplitude_matches_q_gain() {
    let (dt, n) = (1e-3, 20_000);
    let zero_phase = design_q(QKind::ZeroPhase, 4, 50.0, dt, n as u32).unwrap();
    let first = design_q(QKind::FirstOrder, 0, 20.0, dt, n as u32).unwrap();
    for f in [2.0, 20.0, 45.0, 50.0, 60.0, 90.0, 150.0] {
        let omega = TAU * f * dt;
        let x: Vec<V> = (0..n)
            .map(|k| {
                let t = omega * k as f64;
                V::new(t.sin(), -0.5 * (t + 0.3).sin())
            })
            .collect();
        for (q, want) in [
            (&zero_phase, butterworth_sq(4, f, 50.0, dt)),
            (&first, first_order_gain(first.alpha, f, dt)),
        ] {
            let mut y = x.clone();
            q_filter(q, &mut y);
            assert!((q_gain(q, f, dt) - want).abs() < 1e-9);
            let (a1, b1) = amplitude(joint(&y, 0).as_slice(), omega);
            let (a2, _) = amplitude(joint(&y, 1).as_slice(), omega);
            let kind = q.kind;
            assert!(
                (a1 - want).abs() < 1e-3,
                "{kind:?} at {f} Hz: {a1} vs {want}"
            );
            assert!(
                (a2 - 0.5 * want).abs() < 1e-3,
                "{kind:?} joint 2 at {f} Hz: {a2}"
            );
            if kind == QKind::ZeroPhase {
                assert!(b1.abs() < 1e-3, "zero phase at {f} Hz: cosine part {b1}");
            }
        }
    }
}

#[test]
fn dc_passes_unchanged() {
    let (dt, c) = (1e-3, V::new(0.7, -1.3));
    let mut designs: Vec<QDesign> = (1..=8)
        .map(|m| design_q(QKind::ZeroPhase, m, 50.0, dt, S as u32).unwrap())
        .collect();
    designs.push(design_q(QKind::FirstOrder, 0, 20.0, dt, S as u32).unwrap());
    for q in &designs {
        let mut x = vec![c; S];
        q_filter(q, &mut x);
        let worst = x.iter().map(|v| (v - c).amax()).fold(0.0, f64::max);
        assert!(
            worst < 1e-12,
            "{:?} with {} sections: {worst:e}",
            q.kind,
            q.sections.len()
        );
    }
}

/// scipy 1.17.1: `sosfiltfilt(butter(m, 80, fs=1000, output='sos'), x, padtype='odd',
/// padlen=3*(m+1))` for `x[n] = sin(0.05n) + 0.3cos(0.31n) + 0.01n + 0.5·[n mod 7 = 3]`,
/// `n = 0..60`, at the indices below.
#[test]
fn zero_phase_matches_scipy_sosfiltfilt() {
    let idx = [0, 1, 2, 5, 13, 30, 46, 57, 58, 59];
    let want: [(u32, [f64; 10]); 2] = [
        (
            3,
            [
                0.30609268309612636,
                0.34709564142381943,
                0.3780655197261384,
                0.37141001915676125,
                0.6227579887369578,
                1.0877859357056272,
                1.2566318410839195,
                1.156389862356668,
                1.3397049036857107,
                1.5405418685543955,
            ],
        ),
        (
            4,
            [
                0.301115525193186,
                0.3411772579031711,
                0.37342876773492173,
                0.380192219062905,
                0.6142475156600048,
                1.0773048358511828,
                1.2612146241271553,
                1.162726109430332,
                1.3480114832709054,
                1.5479548431417962,
            ],
        ),
    ];
    let x = |n: usize| {
        let t = n as f64;
        (0.05 * t).sin() + 0.3 * (0.31 * t).cos() + 0.01 * t + if n % 7 == 3 { 0.5 } else { 0.0 }
    };
    for (m, values) in want {
        let q = design_q(QKind::ZeroPhase, m, 80.0, 1e-3, 60).unwrap();
        let mut y: Vec<V> = (0..60).map(|n| V::new(x(n), 2.0 * x(n) - 1.0)).collect();
        q_filter(&q, &mut y);
        for (i, &n) in idx.iter().enumerate() {
            assert!(
                (y[n].x - values[i]).abs() < 1e-12,
                "order {m} at {n}: {}",
                y[n].x
            );
            assert!(
                (y[n].y - (2.0 * values[i] - 1.0)).abs() < 1e-12,
                "order {m} joint 2 at {n}"
            );
        }
    }
}

#[test]
fn norm_optimal_decreases_the_error_every_trial() {
    for (c, &(dt, kp, kd)) in CASES.iter().enumerate() {
        let gs = lifted_pair(dt, kp, kd);
        let rho = [0, 1].map(|j| 0.1 * sigma_max(&gs[j]).powi(2));
        let tables = [0, 1].map(|j| norm_optimal_table(kp[j], kd[j], dt, 1.0, rho[j], S as u32));
        let (_, e) = signals(40 + c as u64, S, 0.0);
        let mut err = [eps(&e, 0), eps(&e, 1)];
        for trial in 0..10 {
            let mut f = vec![V::zeros(); S];
            norm_optimal_update(
                &mut f,
                &mut from_eps([&err[0], &err[1]]),
                [&tables[0], &tables[1]],
            );
            for j in 0..2 {
                let next = &err[j] - &gs[j] * joint(&f, j);
                assert!(
                    next.norm() < err[j].norm(),
                    "case {c} joint {j} trial {trial}"
                );
                err[j] = next;
            }
        }
    }
}

#[test]
fn lifted_norm_g_is_the_largest_singular_value() {
    for &(dt, kp, kd) in &CASES {
        for j in 0..2 {
            let want = sigma_max(&lifted(kp[j], kd[j], dt, S));
            let got = lifted_norm_g(kp[j], kd[j], dt, S as u32);
            assert!(
                (got - want).abs() < 1e-6 * want,
                "dt {dt} kp {} kd {}: {got} vs {want}",
                kp[j],
                kd[j]
            );
        }
    }
}

/// `ε` after `trials` gradient updates with `β = factor/‖G‖²`, on the lifted model.
fn gradient_trials(dt: f64, kp: f64, kd: f64, factor: f64, trials: usize) -> Vec<f64> {
    let g = lifted(kp, kd, dt, S);
    let beta = factor / lifted_norm_g(kp, kd, dt, S as u32).powi(2);
    let (_, e) = signals(50, S, 0.0);
    let mut err = eps(&e, 0);
    let mut norms = vec![err.norm()];
    for _ in 0..trials {
        let mut f = vec![V::zeros(); S];
        gradient_update(
            &mut f,
            &from_eps([&err, &err]),
            beta,
            V::repeat(kp),
            V::repeat(kd),
            dt,
        );
        err = &err - &g * joint(&f, 0);
        norms.push(err.norm());
    }
    norms
}

#[test]
fn gradient_step_bound_is_two_over_norm_squared() {
    for &(dt, kp, kd) in &CASES {
        for j in 0..2 {
            let below = gradient_trials(dt, kp[j], kd[j], 1.99, 20);
            assert!(
                below.windows(2).all(|w| w[1] < w[0]),
                "dt {dt} joint {j}: {below:?}"
            );
            let above = gradient_trials(dt, kp[j], kd[j], 2.1, 300);
            assert!(
                above[300] > above[0],
                "dt {dt} joint {j}: β above the bound diverges"
            );
        }
    }
}

/// The lifted `λI − L G` of one joint with `L = lp I + ld D`, `D` the backward difference / dt
/// (`e[0]` belongs to `r`).
fn lifted_pd(lp: f64, ld: f64, forget: f64, g: &DMatrix<f64>, dt: f64) -> DMatrix<f64> {
    let n = g.nrows();
    let d = DMatrix::from_fn(n, n, |r, c| {
        if r == c {
            1.0 / dt
        } else if c + 1 == r {
            -1.0 / dt
        } else {
            0.0
        }
    });
    DMatrix::identity(n, n) * forget - (DMatrix::identity(n, n) * lp + d * ld) * g
}

#[test]
fn pd_contraction_is_the_frequency_domain_condition() {
    let dt = 1e-3;
    let q = design_q(QKind::ZeroPhase, 4, 50.0, dt, S as u32).unwrap();
    // (kp, kd, lp, ld): the learning gains half the feedback's.
    for (kp, kd, lp, ld) in [(200.0, 200.0, 100.0, 100.0), (50.0, 20.0, 25.0, 10.0)] {
        let forgetting = pd_contraction(lp, ld, 0.95, kp, kd, dt, &none());
        assert!(forgetting < 1.0, "kp {kp}: {forgetting}");
        let filtered = pd_contraction(lp, ld, 1.0, kp, kd, dt, &q);
        assert!(filtered < 1.0, "kp {kp}: {filtered}");
        // Unfiltered with λ = 1: G̃ vanishes at the sampling zero, so the sup is at least 1.
        let bare = pd_contraction(lp, ld, 1.0, kp, kd, dt, &none());
        assert!(bare >= 1.0 - 1e-12, "kp {kp}: {bare}");
        // The symbol's sup bounds the finite section's 2-norm, which approaches it as S grows.
        let g = lifted(kp, kd, dt, S);
        let lifted_norm = sigma_max(&lifted_pd(lp, ld, 0.95, &g, dt));
        assert!(
            lifted_norm <= forgetting + 1e-12,
            "kp {kp}: {lifted_norm} vs {forgetting}"
        );
        assert!(
            lifted_norm > 0.5 * forgetting,
            "kp {kp}: {lifted_norm} vs {forgetting}"
        );
    }
    assert_eq!(
        pd_contraction(1.0, 1.0, 1.0, 0.0, 0.0, dt, &q),
        f64::INFINITY
    );
    assert_eq!(
        pd_contraction(1.0, 1.0, 1.0, 200.0, 200.0, 0.01, &q),
        f64::INFINITY
    );
}

#[test]
fn inverse_contraction_is_one_minus_beta() {
    let dt = 1e-3;
    for q in [
        none(),
        design_q(QKind::ZeroPhase, 6, 50.0, dt, S as u32).unwrap(),
        design_q(QKind::FirstOrder, 0, 20.0, dt, S as u32).unwrap(),
    ] {
        for beta in [0.3, 1.0, 1.5] {
            let got = inverse_contraction(beta, &q);
            assert!(
                (got - (1.0 - beta).abs()).abs() < 1e-12,
                "{:?} β {beta}: {got}",
                q.kind
            );
        }
    }
}

#[test]
fn design_q_refuses_bad_parameters() {
    let (dt, s) = (1e-3, S as u32);
    for kind in [QKind::ZeroPhase, QKind::FirstOrder] {
        for fc in [500.0, 600.0, 0.0, -1.0, f64::NAN, f64::INFINITY] {
            let err = design_q(kind, 4, fc, dt, s).unwrap_err();
            assert!(err.contains(&format!("{fc}")), "{err}");
        }
        assert!(design_q(kind, 4, 499.0, dt, s).is_ok());
    }
    for order in [0, 9] {
        let err = design_q(QKind::ZeroPhase, order, 50.0, dt, s).unwrap_err();
        assert!(err.contains(&format!("order {order}")), "{err}");
    }
    assert!(design_q(QKind::ZeroPhase, 4, 50.0, dt, 15)
        .unwrap_err()
        .contains("15"));
    assert_eq!(design_q(QKind::ZeroPhase, 4, 50.0, dt, 16).unwrap().pad, 15);
    assert!(design_q(QKind::ZeroPhase, 4, 50.0, 0.0, s).is_err());
    assert_eq!(
        design_q(QKind::None, 0, f64::NAN, dt, s).unwrap().kind,
        QKind::None
    );
}

#[test]
fn f32_follows_f64() {
    let (dt, kp, kd) = (1e-3, V::new(200.0, 50.0), V::new(200.0, 20.0));
    let (_, e) = signals(60, S, 0.0);
    let e32: Vec<Vector2<f32>> = e.iter().map(|v| v.cast()).collect();
    let close = |a: &[V], b: &[Vector2<f32>], tol: f64, what: &str| {
        for j in 0..2 {
            let b64: Vec<V> = b.iter().map(|v| v.cast()).collect();
            let r = rel(&joint(&b64, j), &joint(a, j));
            assert!(r < tol, "{what} joint {j}: {r:e}");
        }
    };
    let (mut f, mut f32s) = (vec![V::zeros(); S], vec![Vector2::<f32>::zeros(); S]);
    gradient_update(&mut f, &e, 1e4, kp, kd, dt);
    gradient_update(&mut f32s, &e32, 1e4, kp.cast(), kd.cast(), dt as f32);
    close(&f, &f32s, 1e-5, "gradient");
    let q = design_q(QKind::ZeroPhase, 4, 50.0, dt, S as u32).unwrap();
    let (mut x, mut x32) = (e[1..].to_vec(), e32[1..].to_vec());
    q_filter(&q, &mut x);
    q_filter(&q, &mut x32);
    close(&x, &x32, 1e-5, "zero-phase");
    let tables = [0, 1].map(|j| norm_optimal_table(kp[j], kd[j], dt, 1.0, 1e-6, S as u32));
    let t32 = tables
        .clone()
        .map(|t| t.iter().map(|g| g.cast::<f32>()).collect::<Vec<_>>());
    let (mut f, mut f32s) = (vec![V::zeros(); S], vec![Vector2::<f32>::zeros(); S]);
    norm_optimal_update(&mut f, &mut e.clone(), [&tables[0], &tables[1]]);
    norm_optimal_update(&mut f32s, &mut e32.clone(), [&t32[0], &t32[1]]);
    close(&f, &f32s, 1e-4, "norm-optimal");
}
