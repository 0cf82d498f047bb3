//! `ilcsweep plot DIR...`: redraws and overlays finished runs and sweeps from their files, with
//! no rerun: bands over trials of any metric (runs and sweep points overlaid), and for a sweep a
//! heatmap over two axes and profiles along each axis, sliced at fixed values (`--at h=0.05`),
//! with log axes for log-spaced grids.

use std::path::PathBuf;

use clap::Args;

use crate::output::files;
use crate::output::plot::{self, BandPanel};
use crate::output::redraw::{self, Source};

/// Options of `plot`.
#[derive(Args, Debug)]
pub struct PlotArgs {
    /// Output directories of `run` or `sweep` to draw (several are overlaid).
    #[arg(required = true, value_name = "DIR")]
    pub dirs: Vec<PathBuf>,
    /// Legend label of each DIR, in order (default: the directory's name).
    #[arg(long = "label", value_name = "LABEL")]
    pub labels: Vec<String>,
    /// The metric: a summary.csv column stem (t_track, tail1, tail2, sup1, rms2, end1, ...).
    #[arg(long, default_value = "t_track")]
    pub metric: String,
    /// The statistic of the heatmap and profiles, and the band's middle line (p50, mean, p95, ...).
    #[arg(long, default_value = "p50")]
    pub stat: String,
    /// The band's lower and upper statistics.
    #[arg(long, default_value = "p5,p95", value_name = "LO,HI")]
    pub band: String,
    /// Sweep points to overlay (default: every point of the slice, at most 12).
    #[arg(long, value_delimiter = ',', value_name = "P,...")]
    pub points: Vec<usize>,
    /// A slice: only the points with this axis value (repeatable), e.g. --at h=0.05, or a word
    /// of a categorical axis, e.g. --at law.rectify=shrinking.
    #[arg(long = "at", value_name = "AXIS=VALUE")]
    pub at: Vec<String>,
    /// The trial of the heatmap and profiles, as summary.csv numbers it (default: the last).
    #[arg(long, value_name = "J")]
    pub trial: Option<f64>,
    /// The heatmap's axes X,Y (default: the first two axes not fixed by --at).
    #[arg(long, value_name = "X,Y")]
    pub heatmap: Option<String>,
    /// Draw these axes of the profiles on a log scale (log-spaced axes are, by default).
    #[arg(long = "log", value_name = "AXIS")]
    pub log: Vec<String>,
    /// Log scale for the band's values.
    #[arg(long)]
    pub log_y: bool,
    /// Output directory for the SVGs.
    #[arg(long)]
    pub out: PathBuf,
}

/// The most series one overlay draws.
const MAX_SERIES: usize = 12;

pub fn cmd_plot(a: &PlotArgs) -> anyhow::Result<()> {
    if a.labels.len() > a.dirs.len() {
        crate::usage!(
            "--label given {} times for {} directories",
            a.labels.len(),
            a.dirs.len()
        );
    }
    let sources = a
        .dirs
        .iter()
        .enumerate()
        .map(|(i, d)| Source::open(d, a.labels.get(i).map(String::as_str)))
        .collect::<anyhow::Result<Vec<_>>>()
        .map_err(|e| crate::setup::config::ConfigError::Usage(format!("{e:#}")))?;
    let at = parse_at(&a.at)?;
    let (lo, hi) = match a.band.split_once(',') {
        Some((l, h)) => (l.trim().to_string(), h.trim().to_string()),
        None => crate::usage!("--band {}: expected LO,HI (e.g. p5,p95)", a.band),
    };
    let bands = overlay_bands(a, &sources, &at, [&lo, &a.stat, &hi])?;
    // Everything is computed (and every request checked) before the first file is written.
    let sweep = match sources.iter().find(|s| s.points.is_some()) {
        Some(src) => Some(sweep_figures(a, src, &at)?),
        None => None,
    };
    files::prepare_dir(&a.out)?;
    let mut wrote = vec!["overlay.svg".to_string()];
    plot::band_plot(
        &a.out.join("overlay.svg"),
        &format!(
            "{} over trials: {} and {lo}–{hi} over arms",
            a.metric, a.stat
        ),
        "trial",
        a.log_y,
        &[BandPanel {
            title: a.metric.clone(),
            y_label: redraw::metric_label(&a.metric),
            bands,
        }],
    )?;
    if let Some(f) = sweep {
        if let Some(hm) = &f.heatmap {
            plot::heatmap(&a.out.join("heatmap.svg"), hm)?;
            wrote.push("heatmap.svg".to_string());
        }
        plot::lines(&a.out.join("profile.svg"), &f.profile_title, &f.profile)?;
        wrote.push("profile.svg".to_string());
    }
    println!("wrote {} in {}", wrote.join(", "), a.out.display());
    Ok(())
}

/// `--at AXIS=VALUE` pairs (each sweep checks its value: a number, or a categorical axis's
/// word).
fn parse_at(at: &[String]) -> anyhow::Result<Vec<(String, String)>> {
    at.iter()
        .map(|s| match s.split_once('=') {
            Some((k, v)) if !k.trim().is_empty() && !v.trim().is_empty() => {
                Ok((k.trim().to_string(), v.trim().to_string()))
            }
            _ => {
                crate::usage!("--at {s}: expected AXIS=VALUE, e.g. h=0.05 or law.rectify=shrinking")
            }
        })
        .collect()
}

/// One band per run, and one per selected point of each sweep.
fn overlay_bands(
    a: &PlotArgs,
    sources: &[Source],
    at: &[(String, String)],
    stats: [&str; 3],
) -> anyhow::Result<Vec<plot::Band>> {
    let mut bands = Vec::new();
    for src in sources {
        if src.points.is_none() {
            bands.push(redraw::trial_band(
                src,
                None,
                &a.metric,
                stats,
                src.label.clone(),
            )?);
            continue;
        }
        for kv in at {
            src.check_at(kv)?;
        }
        let pts = if a.points.is_empty() {
            src.matching_points(at)
        } else {
            a.points.clone()
        };
        if pts.is_empty() || pts.len() > MAX_SERIES {
            crate::usage!(
                "{}: {} points selected; choose 1 to {MAX_SERIES} with --points P,... or a slice --at AXIS=VALUE",
                src.dir.display(),
                pts.len()
            );
        }
        for p in pts {
            let vals = src.point_values(p);
            if vals.is_empty() {
                crate::usage!("--points {p}: {} has no point {p}", src.dir.display());
            }
            let params: Vec<String> = vals.iter().map(|(k, v)| format!("{k}={v}")).collect();
            let label = format!("{} #{p} {}", src.label, params.join(", "));
            bands.push(redraw::trial_band(src, Some(p), &a.metric, stats, label)?);
        }
    }
    Ok(bands)
}

/// A sweep's figures in the slice: the heatmap (two free axes or more) and the profiles.
struct SweepFigures {
    heatmap: Option<plot::Heatmap>,
    profile_title: String,
    profile: Vec<plot::LinePanel>,
}

/// The heatmap and profiles of a sweep, in the slice.
fn sweep_figures(
    a: &PlotArgs,
    src: &Source,
    at: &[(String, String)],
) -> anyhow::Result<SweepFigures> {
    let column = format!("{}_{}", a.metric, a.stat);
    let in_slice = src.matching_points(at);
    let values: Vec<(usize, f64)> = redraw::point_values_at(src, &column, a.trial)?
        .into_iter()
        .filter(|(p, _)| in_slice.contains(p))
        .collect();
    let trial = a
        .trial
        .map_or("the last trial".to_string(), |t| format!("trial {t}"));
    let free: Vec<&String> = src
        .axes
        .iter()
        .filter(|x| !at.iter().any(|(k, _)| k == *x))
        .collect();
    let pair = match &a.heatmap {
        Some(s) => match s.split_once(',') {
            Some((x, y))
                if src.axes.iter().any(|a| a == x.trim())
                    && src.axes.iter().any(|a| a == y.trim()) =>
            {
                Some((x.trim().to_string(), y.trim().to_string()))
            }
            _ => crate::usage!(
                "--heatmap {s}: expected two axes X,Y of {} ({})",
                src.dir.display(),
                src.axes.join(", ")
            ),
        },
        None => (free.len() >= 2).then(|| (free[0].clone(), free[1].clone())),
    };
    let heatmap = pair.map(|(x, y)| {
        let others: Vec<&str> = free
            .iter()
            .map(|s| s.as_str())
            .filter(|s| *s != x && *s != y)
            .collect();
        let mut note = format!("at {trial}; grey: undefined or +∞ (failed arms)");
        if !others.is_empty() {
            note = format!("{note}; each cell the lowest over {}", others.join(", "));
        }
        if !at.is_empty() {
            let fixed: Vec<String> = at.iter().map(|(k, v)| format!("{k}={v}")).collect();
            note = format!("{note}; slice {}", fixed.join(", "));
        }
        redraw::heatmap_of(src, &values, (&x, &y), redraw::metric_label(&column), note)
    });
    Ok(SweepFigures {
        heatmap,
        profile_title: format!("{column} at {trial}, lowest over the other axes"),
        profile: redraw::profile_panels(
            src,
            &free,
            &values,
            &redraw::metric_label(&column),
            &a.log,
        ),
    })
}
