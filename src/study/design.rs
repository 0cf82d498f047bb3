//! What `ilcsweep tune` races (docs/tune.md): the search space (`--space KEY=LO:HI[:log]`, the
//! keys and aliases of `sweep --grid`) and its candidates (a Latin hypercube with a seeded
//! generator, or a grid's points). The race itself, its successive-halving schedule of arms per
//! round ([`Schedule`](crate::stats::race::Schedule)) and the elimination rule, is the statistics
//! layer's (`stats::race`).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::study::grid::{self, Axis, SweepError};

/// One dimension of the search space.
#[derive(Clone, Debug, PartialEq)]
pub struct Dim {
    /// The axis (its name and the keys it sets; `values` are the candidates' values).
    pub axis: Axis,
    pub lo: f64,
    pub hi: f64,
    /// Sampled uniformly in log(value).
    pub log: bool,
}

/// Parses `--space KEY=LO:HI[:log|:lin]`; KEY as `sweep --grid` takes it (numeric keys only).
pub fn parse_space(arg: &str) -> Result<Dim, SweepError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| SweepError::BadGridArg(arg.to_string()))?;
    let bad = |msg: &str| SweepError::BadAxis {
        origin: "--space".into(),
        key: key.trim().into(),
        raw: raw.into(),
        msg: msg.into(),
    };
    let parts: Vec<&str> = raw.split(':').map(str::trim).collect();
    let (lo, hi, log) = match parts.as_slice() {
        [lo, hi] => (*lo, *hi, false),
        [lo, hi, "log"] => (*lo, *hi, true),
        [lo, hi, "lin"] => (*lo, *hi, false),
        _ => return Err(bad("expected LO:HI or LO:HI:log (e.g. gamma=20:400:log)")),
    };
    let num = |s: &str| s.parse::<f64>().ok().filter(|v| v.is_finite());
    let (Some(lo), Some(hi)) = (num(lo), num(hi)) else {
        return Err(bad("LO and HI must be finite numbers"));
    };
    if lo >= hi {
        return Err(bad("LO must be below HI"));
    }
    if log && lo <= 0.0 {
        return Err(bad("a log range needs LO > 0"));
    }
    // The key, its targets and their checks, as --grid resolves them.
    let axis = grid::parse_grid_arg(&format!("{}={lo},{hi}", key.trim())).map_err(|e| match e {
        SweepError::BadAxis { msg, .. } => bad(&msg),
        other => other,
    })?;
    if axis.is_categorical() || axis.targets.iter().any(|t| t.integer) {
        return Err(bad("tune searches continuous keys only (a word or an integer key is a --grid axis of a sweep)"));
    }
    Ok(Dim { axis, lo, hi, log })
}

impl Dim {
    /// The value at `u` in [0, 1).
    pub fn at(&self, u: f64) -> f64 {
        if self.log {
            (self.lo.ln() + u * (self.hi.ln() - self.lo.ln())).exp()
        } else {
            self.lo + u * (self.hi - self.lo)
        }
    }
}

/// `n` candidates of a Latin hypercube over `dims`: in every dimension each of the `n` equal
/// strata (in log space for a log dimension) holds one candidate, at a uniform place within it;
/// the strata are shuffled per dimension. Depends only on (`seed`, `n`, the dimensions).
pub fn latin_hypercube(dims: &[Dim], n: usize, seed: u64) -> Vec<Vec<f64>> {
    let mut r = ChaCha8Rng::seed_from_u64(seed ^ 0x7475_6e65);
    let mut cols: Vec<Vec<f64>> = Vec::new();
    for d in dims {
        let mut strata: Vec<usize> = (0..n).collect();
        // Fisher–Yates with the seeded generator.
        for i in (1..n).rev() {
            let j = r.random_range(0..=i as u64) as usize;
            strata.swap(i, j);
        }
        cols.push(
            strata
                .into_iter()
                .map(|s| d.at((s as f64 + r.random_range(0.0..1.0)) / n as f64))
                .collect(),
        );
    }
    (0..n)
        .map(|i| cols.iter().map(|c| c[i]).collect())
        .collect()
}

/// The axes the candidates are points of: every dimension's axis with the candidates' values.
pub fn candidate_axes(dims: &[Dim], cands: &[Vec<f64>]) -> Vec<Axis> {
    dims.iter()
        .enumerate()
        .map(|(k, d)| {
            let mut a = d.axis.clone();
            a.values = cands.iter().map(|c| c[k]).collect();
            a
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn space_parses_like_a_grid_axis() {
        let d = parse_space("gamma=20:400:log").unwrap();
        assert!(d.log && d.lo == 20.0 && d.hi == 400.0);
        // law.gamma_p and law.gamma_d, every joint.
        assert_eq!(d.axis.targets.len(), 2);
        assert!((d.at(0.5) - (20.0f64 * 400.0).sqrt()).abs() < 1e-9);
        assert!(!parse_space("a=1:4").unwrap().log);
        for bad in [
            "a=4:1",
            "a=1",
            "h=0:1:log",
            "gama=1:2",
            "law.rectify=1:2",
            "a=1:x",
        ] {
            assert!(parse_space(bad).is_err(), "{bad}");
        }
        let e = parse_space("a=4:1").unwrap_err().to_string();
        assert!(e.starts_with("--space a=4:1"), "{e}");
    }

    #[test]
    fn latin_hypercube_fills_every_stratum() {
        let dims = [
            parse_space("gamma=20:400:log").unwrap(),
            parse_space("a=1:4").unwrap(),
        ];
        let c = latin_hypercube(&dims, 16, 3);
        assert_eq!(c, latin_hypercube(&dims, 16, 3));
        assert_ne!(c, latin_hypercube(&dims, 16, 4));
        let mut strata: Vec<usize> = c
            .iter()
            .map(|v| ((v[1] - 1.0) / 3.0 * 16.0) as usize)
            .collect();
        strata.sort();
        assert_eq!(strata, (0..16).collect::<Vec<_>>());
        let mut g: Vec<usize> = c
            .iter()
            .map(|v| ((v[0] / 20.0).ln() / 20f64.ln() * 16.0) as usize)
            .collect();
        g.sort();
        assert_eq!(g, (0..16).collect::<Vec<_>>());
    }
}
