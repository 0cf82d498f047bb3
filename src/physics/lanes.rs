//! [`F64s<N>`]: `N` arms' f64 values side by side, the [`Real`] of the lane engine
//! (`engine/lanes.rs`). Plain arrays with per-lane loops that the compiler turns into SIMD
//! instructions; the engine compiles the whole rollout inside functions built for AVX-512
//! (`N = 8`) or AVX2 (`N = 4`), chosen at run time, or for baseline x86-64.
//!
//! Every operation is the IEEE operation of each lane, with no fused multiply-add (Rust does
//! not contract `a * b + c`), so lane `i` computes bit for bit what the scalar f64 engine
//! computes for the same arm. The two places that need care:
//! - [`Real::sincos`] runs [`fast_sincos`]'s reduction and kernel ([`sincos_kernel`]) per lane,
//!   with `trunc` in place of `as i64` (equal for |x| < 1e5) and the quadrant chosen by masks;
//!   a vector with a lane outside |x| < 1e5 (or NaN) falls back to libm for that vector. Its
//!   error is therefore [`fast_sincos`]'s: within 2 ulp of libm (tests/it/physics.rs), and
//!   identical to it (tests/it/lanes.rs).
//! - `sin`, `cos` and `ln` (the sinusoidal disturbance, the noise) call libm per lane, as the
//!   scalar engine does.

use std::ops::SubAssign;
use std::ops::{Add, AddAssign, BitAnd, BitOr, Div, DivAssign, Mul, MulAssign, Neg, Not, Sub};

use nalgebra::Vector2;
use num_traits::{One, Zero};

use crate::physics::real::{fast_sincos, sincos_kernel, Mask, Real, INV_PIO2, SINCOS_RANGE};
use crate::physics::trajectory::DesiredAt;

/// `N` f64 values, one per arm.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct F64s<const N: usize>(pub [f64; N]);

/// `N` truth values, one per arm, as all-ones or all-zeros words (what a SIMD compare gives).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Mask64<const N: usize>(pub [u64; N]);

#[inline(always)]
fn map<const N: usize>(a: [f64; N], f: impl Fn(f64) -> f64) -> [f64; N] {
    let mut r = [0.0; N];
    for i in 0..N {
        r[i] = f(a[i]);
    }
    r
}

#[inline(always)]
fn zip<const N: usize>(a: [f64; N], b: [f64; N], f: impl Fn(f64, f64) -> f64) -> [f64; N] {
    let mut r = [0.0; N];
    for i in 0..N {
        r[i] = f(a[i], b[i]);
    }
    r
}

#[inline(always)]
fn cmp<const N: usize>(a: [f64; N], b: [f64; N], f: impl Fn(f64, f64) -> bool) -> Mask64<N> {
    let mut r = [0u64; N];
    for i in 0..N {
        r[i] = if f(a[i], b[i]) { u64::MAX } else { 0 };
    }
    Mask64(r)
}

macro_rules! binop {
    ($tr:ident, $f:ident, $tra:ident, $fa:ident, $op:tt) => {
        impl<const N: usize> $tr for F64s<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                F64s(zip(self.0, o.0, |a, b| a $op b))
            }
        }
        impl<const N: usize> $tra for F64s<N> {
            #[inline(always)]
            fn $fa(&mut self, o: Self) {
                *self = *self $op o;
            }
        }
    };
}

binop!(Add, add, AddAssign, add_assign, +);
binop!(Sub, sub, SubAssign, sub_assign, -);
binop!(Mul, mul, MulAssign, mul_assign, *);
binop!(Div, div, DivAssign, div_assign, /);

impl<const N: usize> Neg for F64s<N> {
    type Output = Self;
    #[inline(always)]
    fn neg(self) -> Self {
        F64s(map(self.0, |a| -a))
    }
}

impl<const N: usize> Zero for F64s<N> {
    #[inline(always)]
    fn zero() -> Self {
        F64s([0.0; N])
    }
    fn is_zero(&self) -> bool {
        self.0.iter().all(|&a| a == 0.0)
    }
}

impl<const N: usize> One for F64s<N> {
    #[inline(always)]
    fn one() -> Self {
        F64s([1.0; N])
    }
}

macro_rules! maskop {
    ($tr:ident, $f:ident, $op:tt) => {
        impl<const N: usize> $tr for Mask64<N> {
            type Output = Self;
            #[inline(always)]
            fn $f(self, o: Self) -> Self {
                let mut r = [0u64; N];
                for i in 0..N {
                    r[i] = self.0[i] $op o.0[i];
                }
                Mask64(r)
            }
        }
    };
}

maskop!(BitAnd, bitand, &);
maskop!(BitOr, bitor, |);

impl<const N: usize> Not for Mask64<N> {
    type Output = Self;
    #[inline(always)]
    fn not(self) -> Self {
        let mut r = [0u64; N];
        for i in 0..N {
            r[i] = !self.0[i];
        }
        Mask64(r)
    }
}

impl<const N: usize> Mask for Mask64<N> {
    #[inline(always)]
    fn splat(b: bool) -> Self {
        Mask64([if b { u64::MAX } else { 0 }; N])
    }
    #[inline(always)]
    fn any(self) -> bool {
        let mut a = 0;
        for i in 0..N {
            a |= self.0[i];
        }
        a != 0
    }
    #[inline(always)]
    fn all(self) -> bool {
        let mut a = u64::MAX;
        for i in 0..N {
            a &= self.0[i];
        }
        a != 0
    }
    #[inline(always)]
    fn lane(self, i: usize) -> bool {
        self.0[i] != 0
    }
}

impl<const N: usize> F64s<N> {
    /// `x` in every lane.
    #[inline(always)]
    pub fn splat(x: f64) -> Self {
        F64s([x; N])
    }
}

impl<const N: usize> Real for F64s<N> {
    type Mask = Mask64<N>;
    type Scalar = f64;
    type Index = [i64; N];
    const LANES: usize = N;

    #[inline(always)]
    fn lit(x: f64) -> Self {
        F64s([x; N])
    }
    #[inline(always)]
    fn from_lanes(mut f: impl FnMut(usize) -> f64) -> Self {
        let mut r = [0.0; N];
        for (i, v) in r.iter_mut().enumerate() {
            *v = f(i);
        }
        F64s(r)
    }
    #[inline(always)]
    fn lane(self, i: usize) -> f64 {
        self.0[i]
    }
    #[inline(always)]
    fn sincos(self) -> (Self, Self) {
        let x = self;
        let in_range = x.abs().less(Self::lit(SINCOS_RANGE));
        if !in_range.all() {
            let (mut s, mut c) = ([0.0; N], [0.0; N]);
            for i in 0..N {
                (s[i], c[i]) = fast_sincos(x.0[i]);
            }
            return (F64s(s), F64s(c));
        }
        // fast_sincos's `(x·2/π + ½·sign x) as i64`, as a float: the same integer here.
        let k = F64s(map(x.0, |a| (a * INV_PIO2 + 0.5f64.copysign(a)).trunc()));
        let (s, c) = sincos_kernel(x, k);
        // The quadrant `k mod 4` (exact: k is an integer below 2^17 in magnitude).
        let quad = k - Self::lit(4.0) * F64s(map((k * Self::lit(0.25)).0, f64::floor));
        let q1 = quad.eq_lit(1.0);
        let q2 = quad.eq_lit(2.0);
        let q3 = quad.eq_lit(3.0);
        // 0: (s, c), 1: (c, −s), 2: (−s, −c), 3: (−c, s).
        let sin = Self::select(q1, c, Self::select(q2, -s, Self::select(q3, -c, s)));
        let cos = Self::select(q1, -s, Self::select(q2, -c, Self::select(q3, s, c)));
        (sin, cos)
    }
    #[inline(always)]
    fn sin(self) -> Self {
        F64s(map(self.0, f64::sin))
    }
    #[inline(always)]
    fn cos(self) -> Self {
        F64s(map(self.0, f64::cos))
    }
    #[inline(always)]
    fn ln(self) -> Self {
        F64s(map(self.0, f64::ln))
    }
    #[inline(always)]
    fn sqrt(self) -> Self {
        F64s(map(self.0, f64::sqrt))
    }
    #[inline(always)]
    fn abs(self) -> Self {
        F64s(map(self.0, f64::abs))
    }
    #[inline(always)]
    fn max(self, o: Self) -> Self {
        F64s(zip(self.0, o.0, f64::max))
    }
    #[inline(always)]
    fn rint(self) -> Self {
        // The scalar `(x + ½·sign x) as i64 as f64`, equal to `trunc` for |x| < 2^62.
        F64s(map(self.0, |a| (a + 0.5f64.copysign(a)).trunc()))
    }
    #[inline(always)]
    fn greater(self, o: Self) -> Mask64<N> {
        cmp(self.0, o.0, |a, b| a > b)
    }
    #[inline(always)]
    fn less(self, o: Self) -> Mask64<N> {
        cmp(self.0, o.0, |a, b| a < b)
    }
    #[inline(always)]
    fn greater_eq(self, o: Self) -> Mask64<N> {
        cmp(self.0, o.0, |a, b| a >= b)
    }
    #[inline(always)]
    fn less_eq(self, o: Self) -> Mask64<N> {
        cmp(self.0, o.0, |a, b| a <= b)
    }
    #[inline(always)]
    fn not_eq(self, o: Self) -> Mask64<N> {
        cmp(self.0, o.0, |a, b| a != b)
    }
    #[inline(always)]
    fn select(m: Mask64<N>, a: Self, b: Self) -> Self {
        let mut r = [0.0; N];
        for i in 0..N {
            let bits = (a.0[i].to_bits() & m.0[i]) | (b.0[i].to_bits() & !m.0[i]);
            r[i] = f64::from_bits(bits);
        }
        F64s(r)
    }
    #[inline(always)]
    fn index_none() -> [i64; N] {
        [-1; N]
    }
    #[inline(always)]
    fn index_mark(idx: &mut [i64; N], m: Mask64<N>, n: i64) {
        for i in 0..N {
            idx[i] = (n & m.0[i] as i64) | (idx[i] & !m.0[i] as i64);
        }
    }
    #[inline(always)]
    fn index_lane(idx: [i64; N], i: usize) -> i64 {
        idx[i]
    }
}

impl<const N: usize> F64s<N> {
    #[inline(always)]
    fn eq_lit(self, v: f64) -> Mask64<N> {
        cmp(self.0, [v; N], |a, b| a == b)
    }
}

/// One scalar desired-trajectory table (`desired_table` in f64) read by every lane: what the
/// lane engine uses when all arms of a batch follow the same trajectory. Each entry is
/// broadcast to the lanes as it is read, so a block streams 32 B per step instead of `32·N` B,
/// and the table is computed once per batch instead of once per arm.
#[derive(Clone, Copy, Debug)]
pub struct Broadcast<'a>(pub &'a [(Vector2<f64>, Vector2<f64>)]);

impl<const N: usize> DesiredAt<F64s<N>> for Broadcast<'_> {
    #[inline(always)]
    fn at(&self, n: usize) -> (Vector2<F64s<N>>, Vector2<F64s<N>>) {
        let (y, v) = self.0[n];
        let s = F64s::splat;
        (
            Vector2::new(s(y[0]), s(y[1])),
            Vector2::new(s(v[0]), s(v[1])),
        )
    }
}
