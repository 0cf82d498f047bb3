//! Distributions that merge exactly and in any order: the building blocks of a study's
//! statistics state (`stats::state`), so that a chunked, resumed or sharded study summarises to
//! the same bytes as one run in memory.
//!
//! A [`Dist`] is one of:
//! - **exact**: every value kept (while the study's values fit `stats.exact_values`); its
//!   [`Summary`] is [`Summary::of`] the values, as for a run held in memory;
//! - **histogram**: exact counts per distinct value, for values on a grid (t* on the dt grid,
//!   iterations to converge): exact percentiles at any size;
//! - **sketch**: a relative-error sketch of the DDSketch kind for continuous metrics beyond the
//!   exact budget. Every percentile is within [`SKETCH_RELATIVE_ERROR`] (2⁻⁸ ≈ 0.39%) of the
//!   exact one; min and max are exact; the mean and standard deviation come from exact sums.
//!
//! Why not the `sketches-ddsketch` crate: its bucket index comes from `ln`, whose last bit can
//! differ between libm builds (shards run on several machines), it collapses buckets in an
//! order-dependent way past its bin limit, and it sums in f64 in insertion order. Here a value's
//! bucket is read off its bits (exponent and the top [`SKETCH_BITS`] bits of the mantissa),
//! counts are integers and sums exact, so a merge is exact everywhere.
//!
//! A value of +∞ (or NaN, counted as +∞: worse than any number) is kept as a count; a sample
//! holding one has mean +∞ and no standard deviation, as in [`Summary::of`].

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::stats::summary::Summary;

/// Mantissa bits in a sketch bucket's key: 2⁷ buckets per octave.
pub const SKETCH_BITS: u32 = 7;

/// The bound on a sketch percentile's relative error: half a bucket's relative width.
pub const SKETCH_RELATIVE_ERROR: f64 = 1.0 / 256.0;

const LIMBS: usize = 67;
const LIMB_BITS: u32 = 32;
/// Additions before the limbs are normalised (each adds < 2³² to a limb; i64 holds 2⁶³).
const FLUSH_EVERY: u32 = 1 << 29;

/// An exact sum of f64 values: fixed-point limbs covering every finite double
/// (Σ limb[i]·2^(32·i − 1074)). Its [`ExactSum::value`] depends only on the multiset of values
/// added, never on their order or grouping.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ExactSum {
    limbs: Vec<i64>,
    pending: u32,
}

impl Default for ExactSum {
    fn default() -> Self {
        ExactSum {
            limbs: vec![0; LIMBS],
            pending: 0,
        }
    }
}

impl ExactSum {
    /// Adds a finite value (a non-finite one is the caller's to count).
    pub fn add(&mut self, x: f64) {
        debug_assert!(x.is_finite());
        if x == 0.0 {
            return;
        }
        let bits = x.to_bits();
        let exp = ((bits >> 52) & 0x7ff) as u32;
        let frac = bits & ((1u64 << 52) - 1);
        // x = m · 2^(shift − 1074) with m < 2⁵³.
        let (m, shift) = if exp == 0 {
            (frac, 0)
        } else {
            (frac | (1u64 << 52), exp - 1)
        };
        let i = (shift / LIMB_BITS) as usize;
        let v = (m as u128) << (shift % LIMB_BITS);
        let sign = if x < 0.0 { -1 } else { 1 };
        for k in 0..3 {
            let part = ((v >> (LIMB_BITS * k as u32)) & 0xffff_ffff) as i64;
            if part != 0 {
                self.limbs[i + k] += sign * part;
            }
        }
        self.pending += 1;
        if self.pending >= FLUSH_EVERY {
            self.normalize();
        }
    }

    /// Adds another sum.
    pub fn merge(&mut self, other: &ExactSum) {
        let mut o = other.clone();
        o.normalize();
        self.normalize();
        for (a, b) in self.limbs.iter_mut().zip(&o.limbs) {
            *a += b;
        }
        self.normalize();
    }

    /// Carries so that every limb but the top one is in [0, 2³²): a unique form of the sum.
    fn normalize(&mut self) {
        let mut carry = 0i64;
        for l in self.limbs.iter_mut() {
            let v = *l + carry;
            carry = v >> LIMB_BITS;
            *l = v & 0xffff_ffff;
        }
        let top = LIMBS - 1;
        self.limbs[top] += carry << LIMB_BITS;
        self.pending = 0;
    }

    /// The sum as an f64, from the normalised limbs (the same exact sum gives the same value).
    pub fn value(&self) -> f64 {
        let mut s = self.clone();
        s.normalize();
        let mut acc = 0.0f64;
        for (i, &l) in s.limbs.iter().enumerate().rev() {
            if l != 0 {
                acc += l as f64 * pow2(LIMB_BITS as i32 * i as i32 - 1074);
            }
        }
        acc
    }
}

/// 2^e, exactly, for e ≥ −1074 (+∞ beyond the largest double).
fn pow2(e: i32) -> f64 {
    if e > 1023 {
        f64::INFINITY
    } else if e >= -1022 {
        f64::from_bits(((e + 1023) as u64) << 52)
    } else {
        f64::from_bits(1u64 << (e + 1074))
    }
}

/// A relative-error sketch of positive values: counts per bucket, the bucket read off a value's
/// bits. Zero and negative values are counted apart (metrics are non-negative).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct LogSketch {
    buckets: BTreeMap<u64, u64>,
    zeros: u64,
    negatives: BTreeMap<u64, u64>,
}

fn key_of(x: f64) -> u64 {
    x.abs().to_bits() >> (52 - SKETCH_BITS)
}

/// The value a bucket stands for: the middle of its range.
fn bucket_value(key: u64) -> f64 {
    let lo = f64::from_bits(key << (52 - SKETCH_BITS));
    let hi = f64::from_bits((key + 1) << (52 - SKETCH_BITS));
    0.5 * (lo + hi)
}

impl LogSketch {
    fn add(&mut self, x: f64) {
        if x == 0.0 {
            self.zeros += 1;
        } else if x > 0.0 {
            *self.buckets.entry(key_of(x)).or_default() += 1;
        } else {
            *self.negatives.entry(key_of(x)).or_default() += 1;
        }
    }

    fn merge(&mut self, o: &LogSketch) {
        for (k, c) in &o.buckets {
            *self.buckets.entry(*k).or_default() += c;
        }
        for (k, c) in &o.negatives {
            *self.negatives.entry(*k).or_default() += c;
        }
        self.zeros += o.zeros;
    }

    /// The estimate of the `rank`-th smallest value (0-based) among the finite ones.
    fn order_stat(&self, rank: u64) -> f64 {
        let mut seen = 0;
        for (k, c) in self.negatives.iter().rev() {
            seen += c;
            if rank < seen {
                return -bucket_value(*k);
            }
        }
        seen += self.zeros;
        if rank < seen {
            return 0.0;
        }
        for (k, c) in &self.buckets {
            seen += c;
            if rank < seen {
                return bucket_value(*k);
            }
        }
        f64::NAN
    }

    /// Bounds on the `rank`-th smallest value (0-based) among the finite ones: the edges of the
    /// bucket it falls in (every value of a bucket lies within them).
    fn order_bounds(&self, rank: u64) -> (f64, f64) {
        let edges = |k: u64| {
            (
                f64::from_bits(k << (52 - SKETCH_BITS)),
                f64::from_bits((k + 1) << (52 - SKETCH_BITS)),
            )
        };
        let mut seen = 0;
        for (k, c) in self.negatives.iter().rev() {
            seen += c;
            if rank < seen {
                let (lo, hi) = edges(*k);
                return (-hi, -lo);
            }
        }
        seen += self.zeros;
        if rank < seen {
            return (0.0, 0.0);
        }
        for (k, c) in &self.buckets {
            seen += c;
            if rank < seen {
                return edges(*k);
            }
        }
        (f64::INFINITY, f64::INFINITY)
    }
}

/// How a [`Dist`] keeps its values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub enum DistKind {
    Exact,
    Histogram,
    Sketch,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
enum Body {
    Exact(Vec<f64>),
    Histogram(BTreeMap<u64, u64>),
    Sketch(LogSketch),
}

/// A mergeable distribution of values (see the module's documentation).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Dist {
    body: Body,
    /// Values counted (finite and infinite).
    n: u64,
    /// Values that are +∞ (or NaN).
    inf: u64,
    min: f64,
    max: f64,
    sum: ExactSum,
    sumsq: ExactSum,
    /// Some finite value's square overflowed: no standard deviation.
    sq_overflow: bool,
}

/// The bits of a finite f64 as a key whose order is the values' order.
fn ordered_bits(x: f64) -> u64 {
    let b = x.to_bits();
    if b >> 63 == 1 {
        !b
    } else {
        b | (1 << 63)
    }
}

fn from_ordered_bits(k: u64) -> f64 {
    if k >> 63 == 1 {
        f64::from_bits(k & !(1 << 63))
    } else {
        f64::from_bits(!k)
    }
}

impl Dist {
    pub fn new(kind: DistKind) -> Dist {
        Dist {
            body: match kind {
                DistKind::Exact => Body::Exact(Vec::new()),
                DistKind::Histogram => Body::Histogram(BTreeMap::new()),
                DistKind::Sketch => Body::Sketch(LogSketch::default()),
            },
            n: 0,
            inf: 0,
            min: f64::INFINITY,
            max: f64::NEG_INFINITY,
            sum: ExactSum::default(),
            sumsq: ExactSum::default(),
            sq_overflow: false,
        }
    }

    pub fn kind(&self) -> DistKind {
        match self.body {
            Body::Exact(_) => DistKind::Exact,
            Body::Histogram(_) => DistKind::Histogram,
            Body::Sketch(_) => DistKind::Sketch,
        }
    }

    /// Values counted.
    pub fn count(&self) -> u64 {
        self.n
    }

    /// Adds a value; +∞ and NaN count as +∞.
    pub fn push(&mut self, x: f64) {
        self.n += 1;
        if let Body::Exact(v) = &mut self.body {
            v.push(if x.is_nan() { f64::INFINITY } else { x });
            return;
        }
        if !x.is_finite() && !(x == f64::NEG_INFINITY) {
            self.inf += 1;
            self.max = f64::INFINITY;
            return;
        }
        self.min = self.min.min(x);
        self.max = self.max.max(x);
        if x.is_finite() {
            self.sum.add(x);
            let sq = x * x;
            if sq.is_finite() {
                self.sumsq.add(sq);
            } else {
                self.sq_overflow = true;
            }
        }
        match &mut self.body {
            Body::Histogram(h) => *h.entry(ordered_bits(x)).or_default() += 1,
            Body::Sketch(s) => s.add(x),
            Body::Exact(_) => unreachable!(),
        }
    }

    /// Adds every value of `other` (of the same kind).
    pub fn merge(&mut self, other: &Dist) {
        self.n += other.n;
        self.inf += other.inf;
        self.min = self.min.min(other.min);
        self.max = self.max.max(other.max);
        self.sum.merge(&other.sum);
        self.sumsq.merge(&other.sumsq);
        self.sq_overflow |= other.sq_overflow;
        match (&mut self.body, &other.body) {
            (Body::Exact(a), Body::Exact(b)) => a.extend_from_slice(b),
            (Body::Histogram(a), Body::Histogram(b)) => {
                for (k, c) in b {
                    *a.entry(*k).or_default() += c;
                }
            }
            (Body::Sketch(a), Body::Sketch(b)) => a.merge(b),
            _ => panic!("merging distributions of different kinds"),
        }
    }

    /// Every value, sorted, where they are known exactly (not for a sketch).
    pub fn values(&self) -> Option<Vec<f64>> {
        match &self.body {
            Body::Exact(v) => {
                let mut v = v.clone();
                v.sort_by(f64::total_cmp);
                Some(v)
            }
            Body::Histogram(h) => {
                let mut v = Vec::with_capacity(self.n as usize);
                for (k, c) in h {
                    v.extend(std::iter::repeat_n(from_ordered_bits(*k), *c as usize));
                }
                v.extend(std::iter::repeat_n(f64::INFINITY, self.inf as usize));
                Some(v)
            }
            Body::Sketch(_) => None,
        }
    }

    /// The summary of these values and `extra_inf` more values of +∞.
    pub fn summary_with_inf(&self, extra_inf: u64) -> Summary {
        if let Body::Exact(v) = &self.body {
            let mut v = v.clone();
            v.extend(std::iter::repeat_n(f64::INFINITY, extra_inf as usize));
            return Summary::of(&v);
        }
        let n = self.n + extra_inf;
        if n == 0 {
            return Summary::default();
        }
        let inf = self.inf + extra_inf;
        let finite = n - inf;
        let stat = |rank: u64| -> f64 {
            if rank >= finite {
                return f64::INFINITY;
            }
            match &self.body {
                Body::Histogram(h) => {
                    let mut seen = 0;
                    for (k, c) in h {
                        seen += c;
                        if rank < seen {
                            return from_ordered_bits(*k);
                        }
                    }
                    f64::INFINITY
                }
                // The bucket's value, within the exact extremes.
                Body::Sketch(s) => s.order_stat(rank).clamp(self.min, self.max),
                Body::Exact(_) => unreachable!(),
            }
        };
        let pct = |p: f64| percentile_of(n, p, &stat);
        let (mean, std) = if inf > 0 {
            (f64::INFINITY, None)
        } else {
            let nf = n as f64;
            let s1 = self.sum.value();
            let mean = s1 / nf;
            let std = if n > 1 {
                let var = ((self.sumsq.value() - s1 * mean) / (nf - 1.0)).max(0.0);
                (!self.sq_overflow).then(|| var.sqrt())
            } else {
                Some(0.0)
            };
            (mean, std)
        };
        Summary {
            count: n as usize,
            mean: Some(mean),
            std,
            min: Some(if finite > 0 { self.min } else { f64::INFINITY }),
            p5: pct(5.0),
            p50: pct(50.0),
            p95: pct(95.0),
            p99: pct(99.0),
            max: Some(if inf > 0 { f64::INFINITY } else { self.max }),
        }
    }

    /// Bounds on the `rank`-th smallest (0-based) of these values, or of these and any number
    /// of values of +∞ more (which rank after every finite one): the value itself where the
    /// values are known (exact, histogram), the edges of its bucket, within the exact extremes,
    /// for a sketch (at most 2⁻⁸ apart, relatively); +∞ beyond the finite values.
    pub fn rank_bounds(&self, rank: u64) -> (f64, f64) {
        if rank >= self.n - self.inf {
            return (f64::INFINITY, f64::INFINITY);
        }
        match &self.body {
            Body::Sketch(s) => {
                let (lo, hi) = s.order_bounds(rank);
                (lo.max(self.min), hi.min(self.max))
            }
            _ => {
                let v = self.values().expect("exact or histogram")[rank as usize];
                (v, v)
            }
        }
    }

    /// Whether the values are known exactly (not a sketch).
    pub fn is_exact(&self) -> bool {
        !matches!(self.body, Body::Sketch(_))
    }

    /// The summary of these values.
    pub fn summary(&self) -> Summary {
        self.summary_with_inf(0)
    }
}

/// `percentile_sorted`'s rule over `n` values whose `r`-th smallest is `stat(r)`.
fn percentile_of(n: u64, p: f64, stat: &dyn Fn(u64) -> f64) -> Option<f64> {
    let rank = p / 100.0 * (n - 1) as f64;
    let lo = rank.floor() as u64;
    let hi = rank.ceil() as u64;
    let f = rank - lo as f64;
    // The same interpolation (and +∞ rule) as `percentile_sorted`, on the two order statistics.
    let (a, b) = (stat(lo), stat(hi));
    if a.is_infinite() || b.is_infinite() {
        return Some(if f == 0.0 { a } else { b });
    }
    Some(a + (b - a) * f)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    fn sample(n: usize, seed: u64) -> Vec<f64> {
        let mut r = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        (0..n)
            .map(|_| 10f64.powf(r.random_range(-7.0..1.0)))
            .collect()
    }

    #[test]
    fn exact_sum_is_exact_and_order_free() {
        let v = [1e20, 1.0, -1e20, 3.5e-300, 0.1, 0.2];
        let mut a = ExactSum::default();
        for x in v {
            a.add(x);
        }
        // 1.0 + 0.1 + 0.2 survive the cancellation that naive summation loses.
        let naive: f64 = v.iter().sum();
        assert_ne!(naive, a.value());
        assert_eq!(a.value(), 1.0 + (0.1 + 0.2) + 3.5e-300);
        let mut b = ExactSum::default();
        let mut c = ExactSum::default();
        for x in v.iter().rev().take(3) {
            b.add(*x);
        }
        for x in v.iter().take(3) {
            c.add(*x);
        }
        b.merge(&c);
        assert_eq!(a.value(), b.value());
    }

    #[test]
    fn sketch_percentiles_are_within_the_stated_bound() {
        let v = sample(20_000, 1);
        let exact = Summary::of(&v);
        let mut d = Dist::new(DistKind::Sketch);
        for x in &v {
            d.push(*x);
        }
        let s = d.summary();
        for (a, b) in [
            (s.p5, exact.p5),
            (s.p50, exact.p50),
            (s.p95, exact.p95),
            (s.p99, exact.p99),
        ] {
            let (a, b) = (a.unwrap(), b.unwrap());
            assert!(
                (a - b).abs() <= SKETCH_RELATIVE_ERROR * b,
                "{a} vs {b}: {}",
                (a - b).abs() / b
            );
        }
        assert_eq!((s.min, s.max, s.count), (exact.min, exact.max, exact.count));
        let (m, e) = (s.mean.unwrap(), exact.mean.unwrap());
        assert!((m - e).abs() <= 1e-14 * e);
        let (sd, se) = (s.std.unwrap(), exact.std.unwrap());
        assert!((sd - se).abs() <= 1e-10 * se);
    }

    #[test]
    fn merges_in_any_grouping_give_the_same_summary() {
        let v = sample(5_000, 2);
        for kind in [DistKind::Exact, DistKind::Histogram, DistKind::Sketch] {
            let mut whole = Dist::new(kind);
            for x in &v {
                whole.push(*x);
            }
            whole.push(f64::INFINITY);
            let mut parts: Vec<Dist> = Vec::new();
            for (i, c) in v.chunks(777).enumerate() {
                let mut d = Dist::new(kind);
                for x in c.iter().rev() {
                    d.push(*x);
                }
                if i == 2 {
                    d.push(f64::NAN);
                }
                parts.push(d);
            }
            let mut merged = Dist::new(kind);
            for p in parts.iter().rev() {
                merged.merge(p);
            }
            assert_eq!(merged.summary(), whole.summary(), "{kind:?}");
            assert_eq!(merged.summary_with_inf(3), whole.summary_with_inf(3));
        }
    }

    #[test]
    fn histogram_is_exact_with_infinities() {
        let v = [0.5, 0.25, 0.25, 1.0, 0.75];
        let mut d = Dist::new(DistKind::Histogram);
        for x in v {
            d.push(x);
        }
        let mut all = v.to_vec();
        all.extend([f64::INFINITY; 2]);
        let exact = Summary::of(&all);
        let s = d.summary_with_inf(2);
        assert_eq!(
            (s.p5, s.p50, s.p95, s.min, s.max, s.mean, s.std),
            (exact.p5, exact.p50, exact.p95, exact.min, exact.max, exact.mean, exact.std)
        );
        assert_eq!(d.values().unwrap(), vec![0.25, 0.25, 0.5, 0.75, 1.0]);
    }
}
