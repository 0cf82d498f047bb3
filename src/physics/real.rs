//! The float type the physics is written over: `f64` for the CPU reference, `f32` to
//! separate rounding from bugs (and to mirror the WGSL, which has no `f64`).

use nalgebra::RealField;

/// A real scalar the model, the controller and the learning law are generic over.
pub trait Real: RealField + SinCos + Copy + Send + Sync + 'static {
    /// The constant `x`, converted from `f64`.
    fn lit(x: f64) -> Self;
    /// Back to `f64` (exact for `f32` and `f64`).
    fn to_f64(self) -> f64;
}

impl Real for f64 {
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self
    }
}

impl Real for f32 {
    #[inline(always)]
    fn lit(x: f64) -> Self {
        x as f32
    }
    #[inline(always)]
    fn to_f64(self) -> f64 {
        self as f64
    }
}

/// `(sin x, cos x)` in the CPU hot path. For `f64` an inlined fdlibm kernel (Cody–Waite
/// reduction by π/2, the minimax polynomials of fdlibm's `__kernel_sin`/`__kernel_cos`),
/// within about 1 ulp of libm for |x| < 1e5 and libm beyond; for `f32`, the shader's own
/// `sin_cos` ([`crate::physics::trig::sin_cos`], unfused), so that the f32 CPU engine computes
/// what a GPU without FMA computes.
pub trait SinCos: Sized {
    fn sincos(self) -> (Self, Self);
    /// Round to nearest (halves away from zero) for |x| < 2^62, by truncation: one
    /// instruction where `round` is a libm call on baseline x86-64.
    fn rint(self) -> Self;
}

impl SinCos for f32 {
    #[inline(always)]
    fn sincos(self) -> (f32, f32) {
        crate::physics::trig::sin_cos::<crate::physics::trig::Unfused>(self)
    }
    #[inline(always)]
    fn rint(self) -> f32 {
        (self + 0.5f32.copysign(self)) as i64 as f32
    }
}

impl SinCos for f64 {
    #[inline(always)]
    fn sincos(self) -> (f64, f64) {
        fast_sincos(self)
    }
    #[inline(always)]
    fn rint(self) -> f64 {
        (self + 0.5f64.copysign(self)) as i64 as f64
    }
}

/// See [`SinCos`]: fdlibm's kernels after reduction to [-π/4, π/4].
#[inline(always)]
#[allow(clippy::excessive_precision, clippy::neg_cmp_op_on_partial_ord)]
pub fn fast_sincos(x: f64) -> (f64, f64) {
    // π/2 split so that k·PIO2_1 is exact for |k| < 2^20 (fdlibm's pio2_1, pio2_1t).
    const PIO2_1: f64 = 1.570_796_326_734_125_614_17e+00;
    const PIO2_1T: f64 = 6.077_100_506_506_192_249_32e-11;
    const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;
    if !(x.abs() < 1.0e5) {
        return x.sin_cos();
    }
    // Round to nearest by truncation (one instruction; f64::round is a libm call on x86-64).
    let ki = (x * INV_PIO2 + 0.5f64.copysign(x)) as i64;
    let k = ki as f64;
    let r = (x - k * PIO2_1) - k * PIO2_1T;
    let z = r * r;
    // __kernel_sin
    const S1: f64 = -1.666_666_666_666_663_243_48e-01;
    const S2: f64 = 8.333_333_333_322_489_461_24e-03;
    const S3: f64 = -1.984_126_982_985_794_931_34e-04;
    const S4: f64 = 2.755_731_370_707_006_767_89e-06;
    const S5: f64 = -2.505_076_025_340_686_341_95e-08;
    const S6: f64 = 1.589_690_995_211_550_102_21e-10;
    // Estrin's scheme: shorter dependency chains than Horner (the loop is latency-bound).
    let z2 = z * z;
    let z4 = z2 * z2;
    let ps = (S1 + z * S2) + z2 * (S3 + z * S4) + z4 * (S5 + z * S6);
    let s = r + z * r * ps;
    // __kernel_cos
    const C1: f64 = 4.166_666_666_666_660_190_37e-02;
    const C2: f64 = -1.388_888_888_887_410_957_49e-03;
    const C3: f64 = 2.480_158_728_947_672_941_78e-05;
    const C4: f64 = -2.755_731_435_139_066_330_35e-07;
    const C5: f64 = 2.087_572_321_298_174_827_90e-09;
    const C6: f64 = -1.135_964_755_778_819_482_65e-11;
    let rr = z * ((C1 + z * C2) + z2 * C3) + z4 * ((C4 + z * C5) + z2 * C6);
    let hz = 0.5 * z;
    let w = 1.0 - hz;
    let c = w + (((1.0 - w) - hz) + z * rr);
    match ki & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}
