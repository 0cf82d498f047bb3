//! SVG plots from plain data (plotters' SVG backend; text is written as SVG `<text>`, so no
//! font files are needed): convergence bands over trials ([`band_plot`]), histograms
//! ([`histogram()`]), heatmaps over two grid axes ([`heatmap()`]) and time series ([`lines()`]).
//! Each function takes the data and its labels and writes one SVG file atomically; each has a
//! `_svg` twin returning the SVG text. Several cases can be overlaid in one convergence plot
//! (several [`Band`]s per panel) and in one histogram (several [`HistSeries`]). Missing values
//! are `NaN` and are left out of the drawing. The data types and the helpers the chart kinds
//! share live in `common`; this file re-exports what callers use.

mod band;
mod common;
mod heatmap;
mod histogram;
mod lines;

pub use band::{band_plot, band_plot_svg};
pub use common::{
    colour, decade, fmt_num, Band, BandPanel, Heatmap, HistSeries, Line, LinePanel, MARKER_MAX,
    PALETTE,
};
pub use heatmap::{heatmap, heatmap_svg, viridis};
pub use histogram::{histogram, histogram_svg};
pub use lines::{lines, lines_log, lines_log_svg, lines_svg, LOG_DECADES};

#[cfg(test)]
mod tests {
    use super::*;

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
            z: vec![vec![Some(1.25), None]],
        })
        .unwrap();
        assert!(svg.contains("best over h") && svg.contains("1.25") && svg.contains("n/a"));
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
