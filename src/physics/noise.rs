//! Measurement noise drawn from a counter-based hash, in u32 arithmetic, so that the CPU
//! reference and the WGSL shader draw the same numbers for the same (seed, arm, trial, step,
//! component) whatever the thread count, chunking or backend.
//!
//! Twins in `shaders/common.wgsl`: `pcg_hash`, `noise_hash`, `gauss_from_hash`.

use crate::physics::real::Real;

/// PCG-RXS-M-XS 32-bit output permutation (Jarzynski & Olano, "Hash Functions for GPU
/// Rendering", JCGT 2020).
#[inline(always)]
pub fn pcg_hash(v: u32) -> u32 {
    let state = v.wrapping_mul(747_796_405).wrapping_add(2_891_336_453);
    let word = ((state >> ((state >> 28).wrapping_add(4))) ^ state).wrapping_mul(277_803_737);
    (word >> 22) ^ word
}

/// The hash of one noise sample: component `comp` (0..4: q1, q2, q̇1, q̇2) at control step
/// `step` of trial `trial` of global arm `arm`, under the 32-bit noise key.
#[inline(always)]
pub fn noise_hash(key: u32, arm: u32, trial: u32, step: u32, comp: u32) -> u32 {
    let h = pcg_hash(key ^ pcg_hash(arm));
    let h = pcg_hash(h ^ trial);
    pcg_hash(h ^ (step.wrapping_mul(4).wrapping_add(comp)))
}

/// A standard normal sample from a hash by Box–Muller (cos branch), with the two uniforms
/// taken from `h` and `pcg_hash(h)`; 24-bit uniforms, `u1` in (0, 1].
#[inline(always)]
pub fn gauss_from_hash<T: Real>(h: u32) -> T {
    let scale = T::lit(1.0 / 16_777_216.0);
    let u1 = T::lit(((h >> 8) + 1) as f64) * scale;
    let u2 = T::lit((pcg_hash(h) >> 8) as f64) * scale;
    // cos(2π u2) = -cos(2π u2 - π), with the argument in [-π, π).
    let r = (T::lit(-2.0) * u1.ln()).sqrt();
    -r * (T::two_pi() * u2 - T::pi()).cos()
}

/// The 32-bit noise key of a 64-bit run seed.
pub fn noise_key(seed: u64) -> u32 {
    pcg_hash((seed as u32) ^ pcg_hash((seed >> 32) as u32 ^ 0x9e37_79b9))
}
