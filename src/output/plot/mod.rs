//! SVG plots from plain data (plotters' SVG backend; text is written as SVG `<text>`, so no
//! font files are needed): convergence bands over trials ([`band_plot`]), histograms
//! ([`histogram()`]), heatmaps over two grid axes ([`heatmap()`]) and time series ([`lines()`]).
//! Each function takes the data and its labels and writes one SVG file atomically; each has a
//! `_svg` twin returning the SVG text. Several cases can be overlaid in one convergence plot
//! (several [`Band`]s per panel) and in one histogram (several [`HistSeries`]). A histogram of
//! tracking times can show the arms without one as bars of their own ([`histogram_outcomes`]);
//! heatmap cells and profile points ([`profile()`]) that are not numbers to colour (+∞,
//! infeasible) are marked, not drawn as values. Missing values are `NaN` and are left out of
//! the drawing. The data types and the helpers the chart kinds
//! share live in `common`; this file re-exports what callers use.

mod band;
mod common;
mod heatmap;
mod histogram;
mod lines;
mod profile;

pub use band::{band_plot, band_plot_svg};
pub use common::{
    colour, dash, decade, fmt_num, tick, Band, BandPanel, Heatmap, HistSeries, Line, LinePanel,
    OutcomeSeries, ProfilePanel, ProfilePoint, MARKER_MAX, PALETTE,
};
pub use heatmap::{heatmap, heatmap_svg, viridis};
pub use histogram::{
    histogram, histogram_outcomes, histogram_outcomes_svg, histogram_svg, outcome_shares,
};
pub use lines::{lines, lines_log, lines_log_svg, lines_svg, LOG_DECADES};
pub use profile::{profile, profile_svg};

#[cfg(test)]
mod tests {
    use super::*;

    /// The text of every `<text>` element of an SVG, trimmed.
    fn texts(svg: &str) -> Vec<String> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| t.split_once('>'))
            .map(|(_, rest)| {
                rest.split("</text>")
                    .next()
                    .unwrap_or("")
                    .trim()
                    .to_string()
            })
            .collect()
    }

    #[test]
    fn overlays_write_text_and_every_series() {
        let band = |l: &str, k: f64| Band {
            label: l.into(),
            x: vec![0.0, 1.0, 2.0],
            lo: vec![0.1 * k, 0.01 * k, f64::NAN],
            mid: vec![0.2 * k, 0.02 * k, 0.002 * k],
            hi: vec![0.4 * k, 0.04 * k, f64::NAN],
        };
        let svg = band_plot_svg(
            "T",
            "trial j",
            true,
            &[BandPanel {
                title: "joint 1".into(),
                y_label: "e (rad)".into(),
                bands: vec![band("case A", 1.0), band("case B", 3.0)],
            }],
        )
        .unwrap();
        assert!(svg.contains("case A") && svg.contains("case B") && svg.contains("e (rad)"));
        let svg = histogram_svg(
            "H",
            "t* (s)",
            &[
                HistSeries {
                    label: "A".into(),
                    values: vec![1.0, 2.0, 2.5],
                },
                HistSeries {
                    label: "B".into(),
                    values: vec![f64::NAN, 3.0],
                },
            ],
            10,
        )
        .unwrap();
        assert!(svg.contains("A (n = 3)") && svg.contains("B (n = 1)"));
        let svg = heatmap_svg(&Heatmap {
            title: "p95".into(),
            note: "best over h".into(),
            x_label: "gamma".into(),
            y_label: "a".into(),
            z_label: "s".into(),
            x_values: vec![50.0, 100.0],
            y_values: vec![1.0],
            x_ticks: Vec::new(),
            y_ticks: Vec::new(),
            z: vec![vec![Some(1.25), None]],
            ..Default::default()
        })
        .unwrap();
        assert!(svg.contains("best over h") && svg.contains("1.25") && svg.contains("n/a"));
        let svg = heatmap_svg(&Heatmap {
            title: "p95".into(),
            x_values: vec![50.0, 100.0, 200.0],
            y_values: vec![1.0],
            x_ticks: Vec::new(),
            y_ticks: Vec::new(),
            z: vec![vec![Some(1.25), Some(f64::INFINITY), Some(0.5)]],
            marks: vec![vec![None, Some("∞".into()), Some("infeasible".into())]],
            notes: vec![vec!["n 64".into(), "div 40%".into(), "div 98%".into()]],
            ..Default::default()
        })
        .unwrap();
        let t = texts(&svg);
        let has = |x: &str| t.iter().any(|s| s == x);
        assert!(has("∞") && has("infeasible") && has("div 98%") && has("1.25"));
        assert!(!has("0.5"), "an infeasible cell is not written as a number");
        let svg = histogram_outcomes_svg(
            "H",
            "t* (s)",
            &[OutcomeSeries {
                label: "A".into(),
                values: vec![1.0, 2.0],
                never: 1,
                diverged: 1,
            }],
            10,
        )
        .unwrap();
        let t = texts(&svg);
        assert!(t.iter().any(|s| s == "never tracked") && t.iter().any(|s| s == "diverged"));
        assert!(t
            .iter()
            .any(|s| s == "A (4 arms: 2 tracked, 1 never, 1 diverged)"));
        let svg = profile_svg(
            "P",
            &[ProfilePanel {
                title: "gamma".into(),
                x_label: "gamma".into(),
                y_label: "s".into(),
                x_ticks: Vec::new(),
                points: vec![
                    ProfilePoint {
                        x: 1.0,
                        y: Some(0.5),
                        mark: None,
                        note: "n 8".into(),
                    },
                    ProfilePoint {
                        x: 2.0,
                        y: Some(f64::INFINITY),
                        mark: Some("∞".into()),
                        note: "div 50%".into(),
                    },
                ],
            }],
        )
        .unwrap();
        let t = texts(&svg);
        assert!(
            ["∞", "div 50%", "n 8"]
                .iter()
                .all(|x| t.iter().any(|s| s == x)),
            "{t:?}"
        );
    }

    /// The (y, text) of every `<text>` element of an SVG.
    fn texts_at(svg: &str) -> Vec<(f64, String)> {
        svg.split("<text")
            .skip(1)
            .filter_map(|t| {
                let y = t.split_once(" y=\"")?.1.split_once('"')?.0.parse().ok()?;
                let (_, rest) = t.split_once('>')?;
                Some((y, rest.split("</text>").next()?.trim().to_string()))
            })
            .collect()
    }

    #[test]
    fn twelve_overlaid_series_stay_apart_with_the_legend_below_the_data() {
        // Colours differ for 20 series, neighbours differ in dash too, and the pair repeats
        // only after 80.
        let colours: Vec<_> = (0..20).map(colour).collect();
        for i in 0..20 {
            assert!(!colours[..i].contains(&colours[i]), "colour {i} repeats");
        }
        assert!((0..80).all(|i| dash(i) != dash(i + 1)));
        let pairs: Vec<_> = (0..80).map(|i| (colour(i), dash(i))).collect();
        for i in 0..80 {
            assert!(
                !pairs[..i].contains(&pairs[i]),
                "series {i} looks like an earlier one"
            );
        }
        let svg_with = |top: f64| {
            let bands: Vec<Band> = (0..12)
                .map(|k| Band {
                    label: format!("series {k}"),
                    x: vec![1.0, 2.0, 3.0],
                    lo: vec![0.5, 0.4, 0.3],
                    mid: vec![1.0 + k as f64, 0.8, if k == 3 { top } else { 0.6 }],
                    hi: vec![2.0, 1.5, top],
                })
                .collect();
            band_plot_svg(
                "T",
                "trial j",
                false,
                &[BandPanel {
                    title: "t*".into(),
                    y_label: "t* (s)".into(),
                    bands,
                }],
            )
            .unwrap()
        };
        let (svg, finite) = (svg_with(f64::INFINITY), svg_with(3.0));
        for i in 0..12 {
            let c = colour(i);
            let hex = format!("#{:02X}{:02X}{:02X}", c.0, c.1, c.2);
            assert!(svg.contains(&hex), "series {i}'s colour {hex} is not drawn");
        }
        let t = texts_at(&svg);
        let axis_y = t.iter().find(|(_, s)| s == "trial j").expect("x label").0;
        for k in 0..12 {
            let (y, _) = t
                .iter()
                .find(|(_, s)| *s == format!("series {k}"))
                .unwrap_or_else(|| panic!("no legend entry for series {k}"));
            assert!(*y > axis_y, "series {k}'s legend entry is over the data");
        }
        // Where a statistic is +∞, a marker (a filled triangle where the line is, a hollow one
        // where only the upper edge is), and the legend says what it means; none without.
        assert!(t.iter().any(|(_, s)| s.contains("+∞")), "{t:?}");
        assert!(!texts(&finite).iter().any(|s| s.contains("+∞")));
        let count = |svg: &str, e: &str| svg.matches(e).count();
        // Series 3's filled triangle and the legend's key (the hollow ones are polylines).
        assert_eq!(count(&svg, "<polygon"), count(&finite, "<polygon") + 2);
    }

    #[test]
    fn ticks_meant_as_zero_read_zero() {
        assert_eq!(tick(8.67e-19, 1.0), "0");
        assert_eq!(tick(0.25, 1.0), "0.25");
        assert_eq!(tick(1e-12, 1e-10), "1e-12");
        let svg = profile_svg(
            "P",
            &[ProfilePanel {
                title: "law.rectify".into(),
                x_label: "law.rectify".into(),
                y_label: "s".into(),
                x_ticks: vec!["fixed".into(), "shrinking".into()],
                points: vec![
                    ProfilePoint {
                        x: 0.0,
                        y: Some(-0.3),
                        ..Default::default()
                    },
                    ProfilePoint {
                        x: 1.0,
                        y: Some(0.3),
                        ..Default::default()
                    },
                ],
            }],
        )
        .unwrap();
        let t = texts(&svg);
        assert!(t.iter().any(|s| s == "fixed") && t.iter().any(|s| s == "shrinking"));
        let tiny = |s: &String| s.parse::<f64>().is_ok_and(|v| v != 0.0 && v.abs() < 1e-9);
        assert!(!t.iter().any(tiny), "{t:?}");
    }

    #[test]
    fn outcome_bars_are_shares_of_all_arms() {
        let s = OutcomeSeries {
            label: "A".into(),
            values: vec![0.1, 0.2, 0.3, 0.4, 0.5, 0.6],
            never: 2,
            diverged: 2,
        };
        let (bins, never, diverged) = outcome_shares(&s, 0.0, 1.0, 2);
        assert_eq!(bins, vec![40.0, 20.0]);
        assert_eq!((never, diverged), (20.0, 20.0));
        let total: f64 = bins.iter().sum::<f64>() + never + diverged;
        assert!((total - 100.0).abs() < 1e-9);
    }

    #[test]
    fn numbers_read_well() {
        assert_eq!(fmt_num(0.2), "0.2");
        assert_eq!(fmt_num(1.2744), "1.27");
        assert_eq!(fmt_num(200.0), "200");
        assert_eq!(fmt_num(1e-4), "1e-4");
        assert_eq!(decade(-3), "10⁻³");
    }
}
