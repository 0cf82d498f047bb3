//! Measurement noise from a counter-based generator, Philox4x32-10 (Salmon et al., "Parallel
//! random numbers: as easy as 1, 2, 3", SC 2011; the generator of Random123, cuRAND, JAX and
//! NumPy), in u32 arithmetic, so that the CPU reference and the WGSL shader draw the same numbers
//! for the same (seed, arm, trial, step, component) whatever the thread count, chunking or
//! backend.
//!
//! The 64-bit key is (the run's 32-bit noise key, the arm's global index) and the 128-bit counter
//! (control step, trial, 0, 0); one call gives the four words of the four components
//! (q1, q2, q̇1, q̇2). Philox is a bijection of the counter for every key, so two (arm, trial, step)
//! never share a block, and unrelated keys give unrelated streams: no stream repeats or is a
//! shifted copy of another (tests/it/noise.rs checks 10^6 arm-trials).
//!
//! Twins in `shaders/common.wgsl`: `mulhilo`, `philox4x32_10`, `noise_words`, `gauss_pair`,
//! `noise_sample`. Keep in sync.

use crate::physics::real::Real;

/// Philox4x32's multipliers and Weyl key increments (Random123's `PHILOX_M4x32_0/1`,
/// `PHILOX_W32_0/1`). Keep in sync with `shaders/common.wgsl`.
pub const PHILOX_M0: u32 = 0xD251_1F53;
pub const PHILOX_M1: u32 = 0xCD9E_8D57;
pub const PHILOX_W0: u32 = 0x9E37_79B9;
pub const PHILOX_W1: u32 = 0xBB67_AE85;

/// The high and low words of the 64-bit product `a·b` (WGSL builds it from 16-bit halves).
#[inline(always)]
pub fn mulhilo(a: u32, b: u32) -> (u32, u32) {
    let p = a as u64 * b as u64;
    ((p >> 32) as u32, p as u32)
}

/// One Philox4x32 round.
#[inline(always)]
fn philox_round(c: [u32; 4], k: [u32; 2]) -> [u32; 4] {
    let (hi0, lo0) = mulhilo(PHILOX_M0, c[0]);
    let (hi1, lo1) = mulhilo(PHILOX_M1, c[2]);
    [hi1 ^ c[1] ^ k[0], lo1, hi0 ^ c[3] ^ k[1], lo0]
}

/// Philox4x32 with 10 rounds of counter `ctr` under key `key` (Random123's `philox4x32_R(10, …)`).
#[inline(always)]
pub fn philox4x32_10(ctr: [u32; 4], key: [u32; 2]) -> [u32; 4] {
    let mut c = philox_round(ctr, key);
    let mut k = key;
    for _ in 1..10 {
        k = [k[0].wrapping_add(PHILOX_W0), k[1].wrapping_add(PHILOX_W1)];
        c = philox_round(c, k);
    }
    c
}

/// The four random words of control step `step` of trial `trial` of global arm `arm`, under
/// the run's noise key: key (noise_key, arm), counter (step, trial, 0, 0).
#[inline(always)]
pub fn noise_words(key: u32, arm: u32, trial: u32, step: u32) -> [u32; 4] {
    philox4x32_10([step, trial, 0, 0], [key, arm])
}

/// Two independent standard normal samples from two words by Box–Muller (both branches), with
/// 24-bit uniforms `u1 = (a >> 8 + 1)·2^-24` in (0, 1] and `u2 = (b >> 8)·2^-24` in [0, 1). The
/// radicand `−2 ln u1` is clamped at 0: WGSL allows `log` an absolute error of 2^-21 near 1, so
/// a GPU may return a small positive log for `u1` just below 1 (and `sqrt` of a negative is NaN).
/// `sin_cos` of `2π u2 − π` in [−π, π) gives `(−sin 2πu2, −cos 2πu2)`.
#[inline(always)]
pub fn gauss_pair<T: Real>(a: u32, b: u32) -> (T, T) {
    let scale = T::lit(1.0 / 16_777_216.0);
    let u1 = T::lit(((a >> 8) + 1) as f64) * scale;
    let u2 = T::lit((b >> 8) as f64) * scale;
    let r = (T::lit(-2.0) * u1.ln()).max(T::zero()).sqrt();
    let (s, c) = (T::two_pi() * u2 - T::pi()).sincos();
    (-r * c, -r * s)
}

/// The noise of one control step, four standard normals (q1, q2, q̇1, q̇2).
#[inline(always)]
pub fn noise_sample<T: Real>(key: u32, arm: u32, trial: u32, step: u32) -> [T; 4] {
    let w = noise_words(key, arm, trial, step);
    let (g0, g1) = gauss_pair::<T>(w[0], w[1]);
    let (g2, g3) = gauss_pair::<T>(w[2], w[3]);
    [g0, g1, g2, g3]
}

/// PCG-RXS-M-XS 32-bit output permutation (Jarzynski & Olano, "Hash Functions for GPU
/// Rendering", JCGT 2020); only to fold the 64-bit run seed into the 32-bit noise key.
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28).wrapping_add(4))) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The 32-bit noise key of a 64-bit run seed (the first word of the Philox key).
pub fn noise_key(seed: u64) -> u32 {
    pcg_hash((seed as u32) ^ pcg_hash((seed >> 32) as u32 ^ 0x9e37_79b9))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Random123's tests/kat_vectors, the three `philox4x32 10` lines (counter, key, result).
    #[test]
    fn philox_known_answers() {
        let kat: [([u32; 4], [u32; 2], [u32; 4]); 3] = [
            (
                [0, 0, 0, 0],
                [0, 0],
                [0x6627e8d5, 0xe169c58d, 0xbc57ac4c, 0x9b00dbd8],
            ),
            (
                [u32::MAX; 4],
                [u32::MAX; 2],
                [0x408f276d, 0x41c83b0e, 0xa20bc7c6, 0x6d5451fd],
            ),
            (
                [0x243f6a88, 0x85a308d3, 0x13198a2e, 0x03707344],
                [0xa4093822, 0x299f31d0],
                [0xd16cfe09, 0x94fdcceb, 0x5001e420, 0x24126ea1],
            ),
        ];
        for (c, k, want) in kat {
            assert_eq!(philox4x32_10(c, k), want, "counter {c:08x?} key {k:08x?}");
        }
    }

    #[test]
    fn gauss_is_finite_at_the_ends() {
        for a in [0u32, 255, u32::MAX - 255, u32::MAX] {
            for b in [0u32, u32::MAX] {
                let (x, y) = gauss_pair::<f32>(a, b);
                assert!(x.is_finite() && y.is_finite(), "{a:x} {b:x}: {x} {y}");
            }
        }
        // u1 = 1 exactly: radius 0.
        assert_eq!(gauss_pair::<f64>(u32::MAX, 12345), (0.0, 0.0));
    }
}
