//! The metrics of a trial ([`TrialMetrics`]) as columns: their names in trials.csv order
//! ([`METRIC_NAMES`]), the index of each ([`T_TRACK`], …), and the values in that order
//! ([`metric_values`]) and back ([`metric_from_values`]). Code reads a metric by its name here,
//! never by a number.

use crate::physics::rollout::TrialMetrics;

/// How many metrics a trial has.
pub const METRIC_COUNT: usize = 9;

/// Metric columns of trials.csv, in order.
pub const METRIC_NAMES: [&str; METRIC_COUNT] = [
    "sup1", "sup2", "rms1", "rms2", "tail1", "tail2", "end1", "end2", "t_track",
];

/// Index of sup |e1| in [`METRIC_NAMES`] and [`metric_values`].
pub const SUP1: usize = 0;
/// Index of sup |e2|.
pub const SUP2: usize = 1;
/// Index of the RMS of e1.
pub const RMS1: usize = 2;
/// Index of the RMS of e2.
pub const RMS2: usize = 3;
/// Index of the tail's sup |e1|.
pub const TAIL1: usize = 4;
/// Index of the tail's sup |e2|.
pub const TAIL2: usize = 5;
/// Index of |e1(T)|.
pub const END1: usize = 6;
/// Index of |e2(T)|.
pub const END2: usize = 7;
/// Index of the tracking time t*.
pub const T_TRACK: usize = 8;

/// The metric values in the order of [`METRIC_NAMES`].
pub fn metric_values(m: &TrialMetrics) -> [f64; METRIC_COUNT] {
    let mut v = [0.0; METRIC_COUNT];
    v[SUP1] = m.sup[0];
    v[SUP2] = m.sup[1];
    v[RMS1] = m.rms[0];
    v[RMS2] = m.rms[1];
    v[TAIL1] = m.tail[0];
    v[TAIL2] = m.tail[1];
    v[END1] = m.end[0];
    v[END2] = m.end[1];
    v[T_TRACK] = m.t_track;
    v
}

/// The metrics whose [`metric_values`] are `v`.
pub fn metric_from_values(v: &[f64; METRIC_COUNT]) -> TrialMetrics {
    TrialMetrics {
        sup: [v[SUP1], v[SUP2]],
        rms: [v[RMS1], v[RMS2]],
        tail: [v[TAIL1], v[TAIL2]],
        end: [v[END1], v[END2]],
        t_track: v[T_TRACK],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_round_trip_and_follow_the_names() {
        let m = TrialMetrics {
            sup: [1.0, 2.0],
            rms: [3.0, 4.0],
            tail: [5.0, 6.0],
            end: [7.0, 8.0],
            t_track: 9.0,
        };
        let v = metric_values(&m);
        assert_eq!(v, [1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
        assert_eq!(metric_from_values(&v), m);
        let named = [
            ("sup1", SUP1),
            ("sup2", SUP2),
            ("rms1", RMS1),
            ("rms2", RMS2),
            ("tail1", TAIL1),
            ("tail2", TAIL2),
            ("end1", END1),
            ("end2", END2),
            ("t_track", T_TRACK),
        ];
        for (name, i) in named {
            assert_eq!(METRIC_NAMES[i], name);
        }
        // Any values, bit for bit (what a committed chunk stores and reads back).
        let odd = [
            -0.0,
            f64::MIN_POSITIVE,
            1e-300,
            f64::MAX,
            0.1,
            0.2,
            0.3,
            2.5e-7,
            10.0,
        ];
        let back = metric_values(&metric_from_values(&odd));
        assert!(odd
            .iter()
            .zip(back)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
