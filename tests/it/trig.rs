//! The project's `sin_cos` (src/physics/trig.rs, twin of the WGSL's) holds its documented error
//! bounds whether the shader compiler fuses `fma` or not: both are emulated exactly in f32 here
//! (lavapipe fuses, so a GPU test alone would only ever see one of them). And the bound is tight
//! enough to matter: the two-part π/2 reduction the shader used before, unfused, breaks it.

use ilcsweep::physics::trig::{
    sin_cos, Fma, Fused, Unfused, SIN_COS_ERR, SIN_COS_ERR_WIDE, SIN_COS_EXACT_RANGE,
};

/// `n` angles spread over [-r, r] (a fixed low-discrepancy sequence, plus the multiples of π/4
/// and their neighbours, where the quadrant changes).
fn angles(r: f64, n: usize) -> Vec<f32> {
    let golden = 0.618_033_988_749_894_8;
    let mut v: Vec<f32> = (0..n)
        .map(|i| ((i as f64 * golden).fract() * 2.0 - 1.0) * r)
        .map(|x| x as f32)
        .collect();
    let quarter = std::f64::consts::FRAC_PI_4;
    let mut k = -(r / quarter).floor();
    while k * quarter <= r {
        let x = (k * quarter) as f32;
        v.extend([
            x,
            f32::from_bits(x.to_bits() + 1),
            f32::from_bits(x.to_bits().max(1) - 1),
        ]);
        k += 1.0;
    }
    v
}

/// Largest |error| of `f` against f64 sin/cos of the same f32 angle.
fn max_err(xs: &[f32], f: impl Fn(f32) -> (f32, f32)) -> (f64, f32) {
    let mut worst = (0.0f64, 0.0f32);
    for &x in xs {
        let (s, c) = f(x);
        let (es, ec) = (x as f64).sin_cos();
        let e = (s as f64 - es).abs().max((c as f64 - ec).abs());
        // NaN counts as worst.
        if e > worst.0 || e.is_nan() {
            worst = (e, x);
        }
    }
    worst
}

/// The shader's sin_cos before this change: π/2 in two f32 parts, exact only with FMA.
fn two_part<F: Fma>(x: f32) -> (f32, f32) {
    let k = (x * std::f32::consts::FRAC_2_PI).round_ties_even();
    let r = F::fma(k, 4.371_139e-8, F::fma(k, -1.570_796_4, x));
    // Reuse the polynomials of the new one on r (only the reduction differs).
    let (s, c) = sin_cos::<F>(r);
    let q = k as i32 & 3;
    match q {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

#[test]
fn sin_cos_bounds_hold_with_and_without_fma() {
    let near = angles(40.0, 200_000);
    let wide = angles(SIN_COS_EXACT_RANGE as f64, 200_000);
    let (fused, xf) = max_err(&near, sin_cos::<Fused>);
    let (unfused, xu) = max_err(&near, sin_cos::<Unfused>);
    println!("|x| <= 40: fused {fused:.3e} (at {xf}), unfused {unfused:.3e} (at {xu})");
    assert!(fused <= SIN_COS_ERR as f64, "fused {fused:e} at {xf}");
    assert!(unfused <= SIN_COS_ERR as f64, "unfused {unfused:e} at {xu}");
    let (fused, xf) = max_err(&wide, sin_cos::<Fused>);
    let (unfused, xu) = max_err(&wide, sin_cos::<Unfused>);
    println!(
        "|x| <= {SIN_COS_EXACT_RANGE}: fused {fused:.3e} (at {xf}), unfused {unfused:.3e} (at {xu})"
    );
    assert!(fused <= SIN_COS_ERR_WIDE as f64, "fused {fused:e} at {xf}");
    assert!(
        unfused <= SIN_COS_ERR_WIDE as f64,
        "unfused {unfused:e} at {xu}"
    );
}

#[test]
fn the_reduction_is_the_same_fused_or_not() {
    // k·P1 and k·P2 exact: the reduced argument, hence the result, differs only through the
    // polynomial's own roundings (a few ulps of r's powers), never through the reduction.
    for x in angles(SIN_COS_EXACT_RANGE as f64, 50_000) {
        let (sf, cf) = sin_cos::<Fused>(x);
        let (su, cu) = sin_cos::<Unfused>(x);
        assert!(
            (sf - su).abs() <= 1.2e-7 && (cf - cu).abs() <= 1.2e-7,
            "x = {x}: fused ({sf}, {cf}), unfused ({su}, {cu})"
        );
    }
}

#[test]
fn the_old_two_part_reduction_fails_the_bound_without_fma() {
    // The test can fail: the two-part π/2 (exact only when fused) is within the bound fused,
    // and beyond it unfused, by an order of magnitude at |x| = 40.
    let near = angles(40.0, 200_000);
    let (fused, _) = max_err(&near, two_part::<Fused>);
    let (unfused, x) = max_err(&near, two_part::<Unfused>);
    println!("two-part: fused {fused:.3e}, unfused {unfused:.3e} (at {x})");
    assert!(fused <= SIN_COS_ERR as f64);
    assert!(unfused > 4.0 * SIN_COS_ERR as f64, "unfused {unfused:e}");
}
