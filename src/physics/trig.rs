//! The project's own `sin_cos` in f32: the twin of `sin_cos` in `shaders/common.wgsl`, one
//! algorithm for the plant, the desired trajectory, the disturbance and the noise on every GPU,
//! and for the f32 CPU engine.
//!
//! One Cody–Waite reduction `r = x − k·π/2` (k = round(2x/π)) straight to |r| ≤ π/4, with π/2 in
//! three f32 parts `P1 + P2 + P3` whose high parts have trailing zero bits (P1 8 significant
//! bits, P2 11), so that `k·P1` and `k·P2` are exact for |k| ≤ 2^13 (|x| ≤ 12,868 rad) and the
//! reduction is the same whether the shader compiler fuses `fma` or not (HLSL's `mad` and some
//! SPIR-V drivers do not; lavapipe does). Then the minimax polynomials of Cephes' `sinf`
//! (degree 7) and `cosf` (degree 8), and the quadrant `k mod 4` choosing and signing the results.
//!
//! [`Fma`] says how `fma` is evaluated: [`Fused`] (one rounding, as lavapipe and most GPUs do) or
//! [`Unfused`] (a product then a sum, as HLSL's `mad` may). The f32 CPU engine uses [`Unfused`]
//! (no libm `fmaf` call in its hot loop); `tests/it/trig.rs` checks the documented error bounds
//! ([`SIN_COS_ERR`], [`SIN_COS_ERR_WIDE`]) under both.
//!
//! Keep in sync with `sin_cos` in `shaders/common.wgsl`.

// The literals are written digit for digit as in the WGSL (and as Cephes prints them), so that
// the twins can be compared by eye; f32 rounds them the same way on both sides.
#![allow(clippy::excessive_precision)]

/// Largest absolute error of [`sin_cos`] against the exact values for |x| ≤ 40 rad (3t at
/// T = 10 s is 30), fused or not: one f32 ulp at 1. Measured (tests/it/trig.rs, 2·10^5 angles):
/// 8.8e-8 fused, 9.0e-8 unfused (the two-part π/2 it replaces: 1.7e-6 unfused).
pub const SIN_COS_ERR: f32 = 1.2e-7;
/// Largest absolute error for |x| ≤ [`SIN_COS_EXACT_RANGE`], fused or not. Measured: 9.0e-8
/// fused, 9.2e-8 unfused.
pub const SIN_COS_ERR_WIDE: f32 = 1.2e-7;
/// |x| up to which the reduction is exact without FMA: |k| ≤ 2^13, k·P1 and k·P2 exact. Beyond
/// it an unfused reduction loses about |x|·2^-25 (a fused one stays exact to |k| ≤ 2^16).
pub const SIN_COS_EXACT_RANGE: f32 = 12_868.0;

/// 2/π, f32 (0x3f22f983).
pub const TWO_OVER_PI: f32 = 0.636_619_746_685_028_076_171_875;
/// π/2 = P1 + P2 + P3 + O(2^-49): P1 = 0x3fc90000 (8 significant bits), P2 = 0x39fda000 (11
/// bits), P3 = 0x33a22169.
pub const PIO2_1: f32 = 1.570_312_5;
pub const PIO2_2: f32 = 4.837_512_969_970_703_125e-4;
pub const PIO2_3: f32 = 7.549_790_126_404_332_113_452_255_725_860_595_703_125e-8;

/// How `fma(a, b, c)` is evaluated.
pub trait Fma {
    fn fma(a: f32, b: f32, c: f32) -> f32;
}

/// `a·b + c` rounded once (IEEE fused multiply-add).
pub struct Fused;
/// `a·b` rounded, then `+ c` rounded (Rust never contracts `a * b + c`).
pub struct Unfused;

impl Fma for Fused {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        a.mul_add(b, c)
    }
}

impl Fma for Unfused {
    #[inline(always)]
    fn fma(a: f32, b: f32, c: f32) -> f32 {
        a * b + c
    }
}

/// `(sin x, cos x)`, f32, as `shaders/common.wgsl` computes it (there on two angles at once).
#[inline(always)]
pub fn sin_cos<F: Fma>(x: f32) -> (f32, f32) {
    // WGSL's round() rounds halves to even.
    let k = (x * TWO_OVER_PI).round_ties_even();
    let r = F::fma(-k, PIO2_1, x);
    let r = F::fma(-k, PIO2_2, r);
    let r = F::fma(-k, PIO2_3, r);
    let r2 = r * r;
    let sp = F::fma(r2, -1.951_529_589_1e-4, 8.332_160_873_6e-3);
    let sp = F::fma(r2, sp, -1.666_665_461_1e-1);
    let sr = F::fma(r * r2, sp, r);
    let cp = F::fma(r2, 2.443_315_711_809_948e-5, -1.388_731_625_493_765e-3);
    let cp = F::fma(r2, cp, 4.166_664_568_298_827e-2);
    let cr = F::fma(r2 * r2, cp, F::fma(r2, -0.5, 1.0));
    // sin(r + k π/2) = (sin r, cos r, −sin r, −cos r)[k mod 4], cos(r + k π/2) =
    // (cos r, −sin r, −cos r, sin r)[k mod 4]: swap on odd k, sign from bit 1 of k (of k + 1
    // for cos), in two's complement as the WGSL does.
    let q = k as i32 as u32;
    let odd = q & 1 != 0;
    let (sa, ca) = if odd { (cr, sr) } else { (sr, cr) };
    let s_sign = (q & 2) << 30;
    let c_sign = (q.wrapping_add(1) & 2) << 30;
    (
        f32::from_bits(sa.to_bits() ^ s_sign),
        f32::from_bits(ca.to_bits() ^ c_sign),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn parts_are_what_their_bits_say() {
        assert_eq!(PIO2_1.to_bits(), 0x3fc9_0000);
        assert_eq!(PIO2_2.to_bits(), 0x39fd_a000);
        assert_eq!(PIO2_3.to_bits(), 0x33a2_2169);
        assert_eq!(TWO_OVER_PI.to_bits(), 0x3f22_f983);
        // Trailing zero bits: 24 − 8 = 16 and 24 − 11 = 13 free bits for k.
        assert!(PIO2_1.to_bits().trailing_zeros() >= 16);
        assert!(PIO2_2.to_bits().trailing_zeros() >= 13);
        let sum = PIO2_1 as f64 + PIO2_2 as f64 + PIO2_3 as f64;
        assert!((sum - std::f64::consts::FRAC_PI_2).abs() < 1e-14);
    }
}
