//! The float type the physics is written over: `f64` for the CPU reference, `f32` to
//! separate rounding from bugs (and to mirror the WGSL, which has no `f64`), and
//! [`F64s`](crate::physics::lanes::F64s), several f64 arms side by side in SIMD lanes, for the
//! lane engine.
//!
//! The physics is written once over [`Real`]. What differs per arm inside a lane type (a
//! comparison, a branch on it) goes through masks: [`Real::Mask`] is `bool` for a scalar, so
//! the scalar code reads as plain branches, and one bit per lane for [`F64s`]. Every operation
//! is IEEE-exact per lane and in the same order as the scalar code, so a lane computes exactly
//! what the scalar engine computes for the same arm (tests/it/lanes.rs checks it bit for bit).
//!
//! [`F64s`]: crate::physics::lanes::F64s

use std::fmt::Debug;
use std::ops::SubAssign;
use std::ops::{Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Not, Sub};

use num_traits::{One, Zero};

/// Per-lane truth values: `bool` for a scalar, one bit per lane for a lane type.
pub trait Mask:
    Copy + Debug + BitAnd<Output = Self> + BitOr<Output = Self> + Not<Output = Self>
{
    /// The same value in every lane.
    fn splat(b: bool) -> Self;
    /// Whether any lane is set.
    fn any(self) -> bool;
    /// Whether every lane is set.
    fn all(self) -> bool;
    /// Lane `i`.
    fn lane(self, i: usize) -> bool;
}

impl Mask for bool {
    #[inline(always)]
    fn splat(b: bool) -> Self {
        b
    }
    #[inline(always)]
    fn any(self) -> bool {
        self
    }
    #[inline(always)]
    fn all(self) -> bool {
        self
    }
    #[inline(always)]
    fn lane(self, _: usize) -> bool {
        self
    }
}

/// A real number, or one per SIMD lane, that the model, the controller and the learning law
/// are generic over. Arithmetic is per lane; comparisons give a [`Mask`].
pub trait Real:
    Copy
    + PartialEq
    + Debug
    + Send
    + Sync
    + 'static
    + Add<Output = Self>
    + Sub<Output = Self>
    + Mul<Output = Self>
    + Div<Output = Self>
    + Neg<Output = Self>
    + AddAssign
    + SubAssign
    + MulAssign
    + DivAssign
    + Zero
    + One
{
    /// Per-lane truth values.
    type Mask: Mask;
    /// The float of one lane (`Self` for a scalar).
    type Scalar: RealScalar;
    /// Per-lane step indices (a trial's last sample beyond tolerance).
    type Index: Copy + Debug;
    /// How many arms one value holds.
    const LANES: usize;

    /// The constant `x` in every lane, converted from `f64`.
    fn lit(x: f64) -> Self;
    /// Lane `i` is `f(i)`.
    fn from_lanes(f: impl FnMut(usize) -> Self::Scalar) -> Self;
    /// Lane `i`.
    fn lane(self, i: usize) -> Self::Scalar;
    /// `(sin x, cos x)` in the hot path (see [`fast_sincos`]).
    fn sincos(self) -> (Self, Self);
    /// libm's `sin` (per lane).
    fn sin(self) -> Self;
    /// libm's `cos` (per lane).
    fn cos(self) -> Self;
    /// libm's `ln` (per lane).
    fn ln(self) -> Self;
    /// IEEE square root.
    fn sqrt(self) -> Self;
    /// |x|.
    fn abs(self) -> Self;
    /// The larger of the two (for non-NaN values; the metrics never see a NaN).
    fn max(self, o: Self) -> Self;
    /// Round to nearest (halves away from zero) for |x| < 2^62, by truncation: one
    /// instruction where `round` is a libm call on baseline x86-64.
    fn rint(self) -> Self;
    /// `self > o` per lane.
    fn greater(self, o: Self) -> Self::Mask;
    /// `self < o` per lane.
    fn less(self, o: Self) -> Self::Mask;
    /// `self >= o` per lane.
    fn greater_eq(self, o: Self) -> Self::Mask;
    /// `self <= o` per lane.
    fn less_eq(self, o: Self) -> Self::Mask;
    /// `self != o` per lane.
    fn not_eq(self, o: Self) -> Self::Mask;
    /// `a` where `m` is set, else `b`.
    fn select(m: Self::Mask, a: Self, b: Self) -> Self;
    /// `then()` where `m` is set, else `otherwise()`: a branch for a scalar; for lanes, only the
    /// side some lane needs is computed.
    #[inline(always)]
    fn when(m: Self::Mask, then: impl FnOnce() -> Self, otherwise: impl FnOnce() -> Self) -> Self {
        if m.all() {
            then()
        } else if !m.any() {
            otherwise()
        } else {
            Self::select(m, then(), otherwise())
        }
    }
    /// No index yet (-1 in every lane).
    fn index_none() -> Self::Index;
    /// Sets the index to `n` in the lanes of `m`.
    fn index_mark(idx: &mut Self::Index, m: Self::Mask, n: i64);
    /// Lane `i` of an index.
    fn index_lane(idx: Self::Index, i: usize) -> i64;
    /// π.
    #[inline(always)]
    fn pi() -> Self {
        Self::lit(std::f64::consts::PI)
    }
    /// 2π.
    #[inline(always)]
    fn two_pi() -> Self {
        Self::lit(std::f64::consts::TAU)
    }
}

/// A real scalar: one arm (`f64`, `f32`).
pub trait RealScalar: Real<Scalar = Self, Mask = bool, Index = i64> + PartialOrd {
    /// Back to `f64` (exact for `f32` and `f64`).
    fn to_f64(self) -> f64;
}

macro_rules! scalar_real {
    ($t:ty, $sincos:expr) => {
        impl Real for $t {
            type Mask = bool;
            type Scalar = $t;
            type Index = i64;
            const LANES: usize = 1;
            #[inline(always)]
            fn lit(x: f64) -> Self {
                x as $t
            }
            #[inline(always)]
            fn from_lanes(mut f: impl FnMut(usize) -> $t) -> Self {
                f(0)
            }
            #[inline(always)]
            fn lane(self, _: usize) -> $t {
                self
            }
            #[inline(always)]
            fn sincos(self) -> (Self, Self) {
                $sincos(self)
            }
            #[inline(always)]
            fn sin(self) -> Self {
                <$t>::sin(self)
            }
            #[inline(always)]
            fn cos(self) -> Self {
                <$t>::cos(self)
            }
            #[inline(always)]
            fn ln(self) -> Self {
                <$t>::ln(self)
            }
            #[inline(always)]
            fn sqrt(self) -> Self {
                <$t>::sqrt(self)
            }
            #[inline(always)]
            fn abs(self) -> Self {
                <$t>::abs(self)
            }
            #[inline(always)]
            fn max(self, o: Self) -> Self {
                <$t>::max(self, o)
            }
            #[inline(always)]
            fn rint(self) -> Self {
                (self + (0.5 as $t).copysign(self)) as i64 as $t
            }
            #[inline(always)]
            fn greater(self, o: Self) -> bool {
                self > o
            }
            #[inline(always)]
            fn less(self, o: Self) -> bool {
                self < o
            }
            #[inline(always)]
            fn greater_eq(self, o: Self) -> bool {
                self >= o
            }
            #[inline(always)]
            fn less_eq(self, o: Self) -> bool {
                self <= o
            }
            #[inline(always)]
            fn not_eq(self, o: Self) -> bool {
                self != o
            }
            #[inline(always)]
            fn select(m: bool, a: Self, b: Self) -> Self {
                if m {
                    a
                } else {
                    b
                }
            }
            #[inline(always)]
            fn index_none() -> i64 {
                -1
            }
            #[inline(always)]
            fn index_mark(idx: &mut i64, m: bool, n: i64) {
                if m {
                    *idx = n;
                }
            }
            #[inline(always)]
            fn index_lane(idx: i64, _: usize) -> i64 {
                idx
            }
        }

        impl RealScalar for $t {
            #[inline(always)]
            fn to_f64(self) -> f64 {
                self as f64
            }
        }
    };
}

scalar_real!(f64, fast_sincos);
// f32: the shader's own `sin_cos` (crate::physics::trig, unfused), so that the f32 CPU engine
// computes what a GPU without FMA computes.
scalar_real!(
    f32,
    crate::physics::trig::sin_cos::<crate::physics::trig::Unfused>
);

/// `(sin x, cos x)` for `f64`: an inlined fdlibm kernel (Cody–Waite reduction by π/2, the
/// minimax polynomials of fdlibm's `__kernel_sin`/`__kernel_cos`), within about 1 ulp of libm
/// for |x| < 1e5 (tests/it/physics.rs checks 2 ulp) and libm beyond; for `f32`, libm.
/// [`F64s`](crate::physics::lanes::F64s) runs the same operations per lane.
#[inline(always)]
#[allow(clippy::excessive_precision, clippy::neg_cmp_op_on_partial_ord)]
pub fn fast_sincos(x: f64) -> (f64, f64) {
    if !(x.abs() < SINCOS_RANGE) {
        return x.sin_cos();
    }
    // Round to nearest by truncation (one instruction; f64::round is a libm call on x86-64).
    let ki = (x * INV_PIO2 + 0.5f64.copysign(x)) as i64;
    let k = ki as f64;
    let (s, c) = sincos_kernel(x, k);
    match ki & 3 {
        0 => (s, c),
        1 => (c, -s),
        2 => (-s, -c),
        _ => (-c, s),
    }
}

/// |x| below which [`fast_sincos`] uses its own kernel (libm beyond).
pub const SINCOS_RANGE: f64 = 1.0e5;
/// 2/π.
pub const INV_PIO2: f64 = std::f64::consts::FRAC_2_PI;

/// fdlibm's `__kernel_sin` and `__kernel_cos` of `r = x − k·π/2`, for `k` the nearest integer
/// to `x·2/π`: `(sin r, cos r)`. Generic so that the lane type runs exactly these operations.
#[inline(always)]
#[allow(clippy::excessive_precision)]
pub fn sincos_kernel<T: Real>(x: T, k: T) -> (T, T) {
    // π/2 split so that k·PIO2_1 is exact for |k| < 2^20 (fdlibm's pio2_1, pio2_1t).
    let pio2_1 = T::lit(1.570_796_326_734_125_614_17e+00);
    let pio2_1t = T::lit(6.077_100_506_506_192_249_32e-11);
    let r = (x - k * pio2_1) - k * pio2_1t;
    let z = r * r;
    let l = T::lit;
    // __kernel_sin
    let (s1, s2, s3) = (
        l(-1.666_666_666_666_663_243_48e-01),
        l(8.333_333_333_322_489_461_24e-03),
        l(-1.984_126_982_985_794_931_34e-04),
    );
    let (s4, s5, s6) = (
        l(2.755_731_370_707_006_767_89e-06),
        l(-2.505_076_025_340_686_341_95e-08),
        l(1.589_690_995_211_550_102_21e-10),
    );
    // Estrin's scheme: shorter dependency chains than Horner (the loop is latency-bound).
    let z2 = z * z;
    let z4 = z2 * z2;
    let ps = (s1 + z * s2) + z2 * (s3 + z * s4) + z4 * (s5 + z * s6);
    let s = r + z * r * ps;
    // __kernel_cos
    let (c1, c2, c3) = (
        l(4.166_666_666_666_660_190_37e-02),
        l(-1.388_888_888_887_410_957_49e-03),
        l(2.480_158_728_947_672_941_78e-05),
    );
    let (c4, c5, c6) = (
        l(-2.755_731_435_139_066_330_35e-07),
        l(2.087_572_321_298_174_827_90e-09),
        l(-1.135_964_755_778_819_482_65e-11),
    );
    let rr = z * ((c1 + z * c2) + z2 * c3) + z4 * ((c4 + z * c5) + z2 * c6);
    let hz = l(0.5) * z;
    let w = T::one() - hz;
    let c = w + (((T::one() - w) - hz) + z * rr);
    (s, c)
}
