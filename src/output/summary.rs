//! The summary columns `run` and `sweep` share, built once as (name, value) cells so that
//! summary.csv and summary.json have the same names: per trial ([`trial_cells`]) and per point
//! or run ([`convergence_cells`]). Trials are numbered from 1. An infinite statistic (a failed
//! arm reached it) is `inf` in CSV and the string `"inf"` in JSON; an undefined one is empty
//! (CSV) or `null` (JSON).

use serde_json::{json, Value};

use crate::output::files;
use crate::physics::metric::METRIC_NAMES;
use crate::stats::convergence::{Convergence, PointStats};
use crate::stats::objective::{diverged_fraction, stat_of, Basis, STAT_NAMES};
use crate::stats::summary::Summary;
use crate::stats::trial::TrialStats;

/// One cell of a summary row.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Cell {
    Count(usize),
    Num(Option<f64>),
}

impl Cell {
    /// As CSV writes it: empty when undefined, `inf` when infinite.
    pub fn csv(self) -> String {
        match self {
            Cell::Count(n) => n.to_string(),
            Cell::Num(x) => opt_csv(x),
        }
    }

    /// As JSON writes it: `null` when undefined, `"inf"` when infinite.
    pub fn json(self) -> Value {
        match self {
            Cell::Count(n) => json!(n),
            Cell::Num(x) => num_json(x),
        }
    }
}

/// A number for CSV: empty when undefined or NaN, `inf` / `-inf` when infinite.
pub fn opt_csv(x: Option<f64>) -> String {
    match x {
        Some(v) if !v.is_nan() => files::fmt_f(v),
        _ => String::new(),
    }
}

/// A number for JSON: `null` when undefined or NaN, `"inf"` / `"-inf"` when infinite (JSON has
/// no infinity).
pub fn num_json(x: Option<f64>) -> Value {
    match x {
        Some(v) if v.is_nan() => Value::Null,
        Some(v) if v.is_infinite() => json!(if v > 0.0 { "inf" } else { "-inf" }),
        Some(v) => json!(v),
        None => Value::Null,
    }
}

/// A row of named cells.
pub type Cells = Vec<(String, Cell)>;

fn stats_cells(cells: &mut Cells, prefix: &str, name: &str, s: &Summary) {
    for st in STAT_NAMES {
        cells.push((format!("{prefix}{name}_{st}"), Cell::Num(stat_of(s, st))));
    }
}

/// The per-trial cells of a summary (docs/sweep.md, summary.csv): counts, shares of diverged
/// and never-tracked arms, every metric over every arm (`M_STAT`) and over the arms that did
/// not diverge (`finished_M_STAT`), and the contraction ratio from the second trial on.
pub fn trial_cells(ts: &TrialStats, ratio: &Summary) -> Cells {
    let (f, lo, hi) = diverged_fraction(ts);
    let mut c: Cells = vec![
        ("trial".into(), Cell::Count(ts.trial + 1)),
        ("arms".into(), Cell::Count(ts.arms)),
        ("count".into(), Cell::Count(ts.arms - ts.diverged)),
        ("diverged".into(), Cell::Count(ts.diverged)),
        ("diverged_fraction".into(), Cell::Num(Some(f))),
        ("diverged_lo95".into(), Cell::Num(Some(lo))),
        ("diverged_hi95".into(), Cell::Num(Some(hi))),
        ("never".into(), Cell::Count(ts.never)),
        (
            "never_fraction".into(),
            Cell::Num(Some(ts.never_fraction())),
        ),
        ("tracked".into(), Cell::Count(ts.tracked())),
    ];
    for basis in [Basis::All, Basis::Finished] {
        for (m, s) in METRIC_NAMES.iter().zip(basis.of(ts)) {
            stats_cells(&mut c, basis.prefix(), m, s);
        }
    }
    c.push(("ratio_count".into(), Cell::Count(ratio.count)));
    for (n, v) in [("p5", ratio.p5), ("p50", ratio.p50), ("p95", ratio.p95)] {
        c.push((format!("ratio_{n}"), Cell::Num(v)));
    }
    c
}

/// The cells of convergence.csv for one point (or run): counts, iterations to converge over
/// every arm and over the arms that did not diverge ("never" = +∞), the geometric-mean
/// contraction ratio with and without the first ratio, and ρ of eq. 16.
pub fn convergence_cells(c: &Convergence) -> Cells {
    let mut v: Cells = vec![
        ("arms".into(), Cell::Count(c.arms)),
        ("diverged".into(), Cell::Count(c.diverged)),
        ("converged".into(), Cell::Count(c.converged)),
        ("never_converged".into(), Cell::Count(c.arms - c.converged)),
        (
            "converged_fraction".into(),
            Cell::Num(Some(c.converged as f64 / c.arms.max(1) as f64)),
        ),
    ];
    stats_cells(&mut v, "", "itc", &c.itc);
    stats_cells(&mut v, "finished_", "itc", &c.itc_finished);
    for (name, s) in [
        ("ratio_gm", &c.ratio_gm),
        ("ratio_gm_from3", &c.ratio_gm_from3),
    ] {
        for (n, x) in [("p5", s.p5), ("p50", s.p50), ("p95", s.p95)] {
            v.push((format!("{name}_{n}"), Cell::Num(x)));
        }
    }
    v.push(("rho_eq16".into(), Cell::Num(Some(c.rho_eq16))));
    v.push(("rho_u_model".into(), Cell::Num(Some(c.rho_u_model))));
    v
}

/// The names of the per-trial columns (those of [`trial_cells`]).
pub fn trial_columns() -> Vec<String> {
    let ts = TrialStats {
        trial: 0,
        arms: 0,
        diverged: 0,
        never: 0,
        metrics: vec![Summary::default(); METRIC_NAMES.len()],
        all: vec![Summary::default(); METRIC_NAMES.len()],
        finished: vec![Summary::default(); METRIC_NAMES.len()],
    };
    names(&trial_cells(&ts, &Summary::default()))
}

/// The names of a row's cells.
pub fn names(cells: &Cells) -> Vec<String> {
    cells.iter().map(|(n, _)| n.clone()).collect()
}

/// A row's cells as CSV fields.
pub fn csv_fields(cells: &Cells) -> Vec<String> {
    cells.iter().map(|(_, c)| c.csv()).collect()
}

/// A row's cells as a JSON object.
pub fn json_object(cells: &Cells) -> serde_json::Map<String, Value> {
    cells.iter().map(|(n, c)| (n.clone(), c.json())).collect()
}

/// The per-trial rows of one point or run, its leading `lead` cells (the point and axis values
/// of a sweep) before each.
pub fn trial_rows(lead: &[String], ps: &PointStats) -> Vec<Vec<String>> {
    ps.trials
        .iter()
        .zip(&ps.ratio)
        .map(|(ts, r)| {
            let mut row = lead.to_vec();
            row.extend(csv_fields(&trial_cells(ts, r)));
            row
        })
        .collect()
}

/// The statistic definitions summary.json states beside its rows.
pub const NOTE: &str = "per trial (numbered from 1): M_STAT over every arm, a diverged arm's metrics and the t* of an arm that never tracked (error above metrics.tol at T) counted as +inf (written \"inf\"); finished_M_STAT over the arms that did not diverge, a never-tracked t* as +inf; percentiles interpolate linearly between order statistics; ratio_*: e_j / e_(j-1) of the tail error from the second trial on; null: no data";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn infinities_and_gaps_are_written_plainly() {
        assert_eq!(opt_csv(Some(f64::INFINITY)), "inf");
        assert_eq!(opt_csv(None), "");
        assert_eq!(opt_csv(Some(f64::NAN)), "");
        assert_eq!(num_json(Some(f64::INFINITY)), json!("inf"));
        assert_eq!(num_json(Some(0.5)), json!(0.5));
        assert_eq!(num_json(None), Value::Null);
        let cols = trial_columns();
        assert_eq!(cols[0], "trial");
        for c in [
            "t_track_p95",
            "finished_t_track_p99",
            "never",
            "diverged_lo95",
            "ratio_p50",
        ] {
            assert!(cols.iter().any(|x| x == c), "{c}");
        }
    }

    fn cell(cells: &Cells, name: &str) -> Cell {
        let found = cells.iter().find(|(n, _)| n == name);
        found.unwrap_or_else(|| panic!("no cell {name}")).1
    }

    /// Trial 3 (index 2) of 10 arms, 2 diverged and 3 never tracked; t* over every arm has a
    /// mean of 1.5 and an infinite p95.
    fn trial() -> TrialStats {
        let mut all = vec![Summary::default(); METRIC_NAMES.len()];
        all[8].mean = Some(1.5);
        all[8].p95 = Some(f64::INFINITY);
        TrialStats {
            trial: 2,
            arms: 10,
            diverged: 2,
            never: 3,
            metrics: vec![Summary::default(); METRIC_NAMES.len()],
            all,
            finished: vec![Summary::default(); METRIC_NAMES.len()],
        }
    }

    #[test]
    fn a_trial_s_cells_count_its_arms_and_write_its_statistics() {
        let ratio = Summary {
            count: 4,
            p5: Some(0.5),
            p50: Some(0.75),
            ..Summary::default()
        };
        let c = trial_cells(&trial(), &ratio);
        assert_eq!(cell(&c, "trial"), Cell::Count(3), "numbered from 1");
        assert_eq!(cell(&c, "count"), Cell::Count(8));
        assert_eq!(cell(&c, "tracked"), Cell::Count(5));
        assert_eq!(cell(&c, "never_fraction"), Cell::Num(Some(0.3)));
        assert_eq!(cell(&c, "diverged_fraction"), Cell::Num(Some(0.2)));
        // Wilson's 95% interval of 2 in 10: [0.0567, 0.5098].
        let Cell::Num(Some(lo)) = cell(&c, "diverged_lo95") else {
            panic!()
        };
        let Cell::Num(Some(hi)) = cell(&c, "diverged_hi95") else {
            panic!()
        };
        assert!(
            (lo - 0.05668).abs() < 1e-4 && (hi - 0.50984).abs() < 1e-4,
            "{lo} {hi}"
        );
        assert_eq!(cell(&c, "t_track_mean").csv(), "1.5");
        assert_eq!(cell(&c, "t_track_p95").csv(), "inf");
        assert_eq!(cell(&c, "t_track_p95").json(), json!("inf"));
        assert_eq!(cell(&c, "finished_t_track_p95").json(), Value::Null);
        assert_eq!(cell(&c, "ratio_count").csv(), "4");
        assert_eq!(cell(&c, "ratio_p50").csv(), "0.75");
        assert_eq!(cell(&c, "ratio_p95").csv(), "");
        let obj = json_object(&c);
        assert_eq!(obj["arms"], json!(10));
        assert_eq!(obj["ratio_p5"], json!(0.5));
        assert_eq!(csv_fields(&c).len(), c.len());
    }

    #[test]
    fn the_trial_columns_are_every_metric_and_statistic_twice_once_each() {
        let cols = trial_columns();
        // 10 counts and shares, 9 metrics × 7 statistics over every arm and over the finished
        // arms, 4 of the contraction ratio.
        assert_eq!(cols.len(), 10 + 2 * 9 * 7 + 4);
        assert_eq!(cols[10], "sup1_mean");
        assert_eq!(cols[10 + 6], "sup1_max");
        assert_eq!(cols[10 + 63], "finished_sup1_mean");
        assert_eq!(cols[10 + 62], "t_track_max");
        assert_eq!(cols.last().map(String::as_str), Some("ratio_p95"));
        let distinct: std::collections::BTreeSet<&String> = cols.iter().collect();
        assert_eq!(distinct.len(), cols.len());
        assert_eq!(cols, names(&trial_cells(&trial(), &Summary::default())));
    }
}
