//! Statistics over arms: percentiles by linear interpolation between order statistics (the
//! default of numpy and of spreadsheets' PERCENTILE.INC), and Wilson score intervals.
//!
//! A sample may hold +∞ (an arm that diverged or never tracked, counted as worse than any
//! number): a percentile whose rank reaches an infinite order statistic is +∞, the mean of a
//! sample with +∞ is +∞ and its standard deviation undefined (`None`).

use serde::Serialize;

/// The `p`-th percentile (0..=100) of sorted data, by linear interpolation between order
/// statistics at rank `p/100 · (n − 1)`. `None` for no data.
pub fn percentile_sorted(sorted: &[f64], p: f64) -> Option<f64> {
    if sorted.is_empty() {
        return None;
    }
    let rank = p / 100.0 * (sorted.len() - 1) as f64;
    let lo = rank.floor() as usize;
    let hi = rank.ceil() as usize;
    let f = rank - lo as f64;
    if sorted[lo].is_infinite() || sorted[hi].is_infinite() {
        // Interpolating towards an infinite order statistic gives it; on it exactly, itself.
        return Some(if f == 0.0 { sorted[lo] } else { sorted[hi] });
    }
    Some(sorted[lo] + (sorted[hi] - sorted[lo]) * f)
}

/// Summary statistics of a sample. Every field is `None` when the sample is empty.
#[derive(Clone, Debug, Default, PartialEq, Serialize)]
pub struct Summary {
    pub count: usize,
    pub mean: Option<f64>,
    /// Sample standard deviation (n − 1 in the denominator; 0 for one value; `None` when a
    /// value is infinite).
    pub std: Option<f64>,
    pub min: Option<f64>,
    pub p5: Option<f64>,
    pub p50: Option<f64>,
    pub p95: Option<f64>,
    pub p99: Option<f64>,
    pub max: Option<f64>,
}

impl Summary {
    /// Summarises `values` (any order).
    pub fn of(values: &[f64]) -> Summary {
        let mut v: Vec<f64> = values.to_vec();
        v.sort_by(f64::total_cmp);
        let n = v.len();
        if n == 0 {
            return Summary::default();
        }
        let mean = v.iter().sum::<f64>() / n as f64;
        let var = if n > 1 {
            v.iter().map(|x| (x - mean) * (x - mean)).sum::<f64>() / (n - 1) as f64
        } else {
            0.0
        };
        let finite = v.iter().all(|x| x.is_finite());
        Summary {
            count: n,
            mean: Some(mean),
            std: finite.then(|| var.sqrt()),
            min: Some(v[0]),
            p5: percentile_sorted(&v, 5.0),
            p50: percentile_sorted(&v, 50.0),
            p95: percentile_sorted(&v, 95.0),
            p99: percentile_sorted(&v, 99.0),
            max: Some(v[n - 1]),
        }
    }
}

/// Wilson score 95% interval for `k` successes out of `n` trials: `(low, high)`; (0, 1) for n = 0.
pub fn wilson95(k: usize, n: usize) -> (f64, f64) {
    if n == 0 {
        return (0.0, 1.0);
    }
    let z = 1.959_963_984_540_054_f64;
    let n_f = n as f64;
    let p = k as f64 / n_f;
    let denom = 1.0 + z * z / n_f;
    let centre = (p + z * z / (2.0 * n_f)) / denom;
    let half = z * (p * (1.0 - p) / n_f + z * z / (4.0 * n_f * n_f)).sqrt() / denom;
    // The interval reaches 0 (or 1) exactly when none (or all) of the trials succeed.
    let lo = if k == 0 {
        0.0
    } else {
        (centre - half).max(0.0)
    };
    let hi = if k == n {
        1.0
    } else {
        (centre + half).min(1.0)
    };
    (lo, hi)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn infinities_are_worse_than_any_number() {
        let inf = f64::INFINITY;
        let s = Summary::of(&[1.0, 2.0, inf, 3.0]);
        assert_eq!(s.count, 4);
        assert_eq!(s.mean, Some(inf));
        assert_eq!(s.std, None);
        assert_eq!(s.max, Some(inf));
        assert_eq!(s.p50, Some(2.5));
        assert_eq!(s.p95, Some(inf));
        // Exactly on a finite order statistic next to an infinite one.
        assert_eq!(percentile_sorted(&[1.0, 2.0, inf], 50.0), Some(2.0));
        assert_eq!(percentile_sorted(&[1.0, inf, inf], 50.0), Some(inf));
        let s = Summary::of(&[inf, inf]);
        assert_eq!((s.p5, s.p50, s.mean), (Some(inf), Some(inf), Some(inf)));
    }

    #[test]
    fn wilson_ends_are_exact() {
        assert_eq!(wilson95(0, 50).0, 0.0);
        assert_eq!(wilson95(50, 50).1, 1.0);
        let (lo, hi) = wilson95(5, 50);
        assert!(lo > 0.0 && lo < 0.1 && hi > 0.1 && hi < 1.0);
    }
}
