//! The sweep's `report.md`: what was run, the best points and the figures.

use std::fmt::Write as _;

use crate::output::figures::Figure;
use crate::output::plot;
use crate::stats::convergence::PointStats;
use crate::stats::objective::{self, Objective};
use crate::study::grid::Axis;
use crate::study::sweep::Point;

fn f3(x: Option<f64>) -> String {
    x.map_or("–".to_string(), plot::fmt_num)
}

/// What report.md says about the run.
pub struct ReportInfo<'a> {
    pub backend: &'a str,
    pub engine: &'a str,
    pub seed: u64,
    pub arms_per_point: u64,
    pub trials: u32,
    pub wall_s: f64,
    pub arm_steps_per_s: f64,
    pub config_toml: &'a str,
    pub argv: &'a [String],
}

/// report.md.
// layout: report template
pub fn report_md(
    info: &ReportInfo,
    axes: &[Axis],
    points: &[Point],
    stats: &[PointStats],
    objective: &Objective,
    order: &[usize],
    figs: &[Figure],
    top: usize,
) -> String {
    let mut s = String::new();
    let _ = writeln!(s, "# ilcsweep sweep report\n");
    let _ = writeln!(s, "Command: `{}`\n", info.argv.join(" "));
    let _ = writeln!(
        s,
        "- grid: {} points × {} arms per point × {} trials; seed {} (arm i of every point draws the same initial states, plant and noise)",
        points.len(),
        info.arms_per_point,
        info.trials,
        info.seed
    );
    let _ = writeln!(s, "- backend: {} ({})", info.backend, info.engine);
    let _ = writeln!(
        s,
        "- wall time {:.2} s; {:.3e} arm-steps/s in the engine",
        info.wall_s, info.arm_steps_per_s
    );
    let _ = writeln!(s, "- axes:");
    for a in axes {
        let keys: Vec<String> = a.targets.iter().map(|t| t.display()).collect();
        let vals: Vec<String> = a.values.iter().map(|v| plot::fmt_num(*v)).collect();
        let _ = writeln!(
            s,
            "  - `{}` → {}: {}",
            a.name,
            keys.iter()
                .map(|k| format!("`{k}`"))
                .collect::<Vec<_>>()
                .join(", "),
            vals.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "\n## Best points\n\nObjective `{}` ({}, minimised) at the last trial; ties broken by the p95 tail error, then the diverged fraction.\n",
        objective.name(),
        objective.unit()
    );
    let mut head = String::from("| rank | point |");
    let mut rule = String::from("|---:|---:|");
    for a in axes {
        let _ = write!(head, " {} |", a.name);
        rule.push_str("---:|");
    }
    head.push_str(" objective | t* p50 (s) | t* p95 (s) | tail p95 (rad) | diverged | converged | itc p50 | ratio p50 | ρ eq. 16 | ρ U-model |");
    rule.push_str("---:|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    let _ = writeln!(s, "{head}\n{rule}");
    for (rank, &i) in order.iter().take(top).enumerate() {
        let ps = &stats[i];
        let last = ps.trials.last();
        let st = |stat: &str, m: &str| last.and_then(|t| objective::metric_stat(t, stat, m));
        let div = last.map(objective::diverged_fraction).map_or(0.0, |d| d.0);
        let mut row = format!("| {} | {} |", rank + 1, i);
        for v in &points[i].values {
            let _ = write!(row, " {} |", plot::fmt_num(*v));
        }
        let _ = write!(
            row,
            " {} | {} | {} | {} | {:.1}% | {:.1}% | {} | {} | {} | {} |",
            f3(objective.value(ps)),
            f3(st("p50", "t_track")),
            f3(st("p95", "t_track")),
            f3(st("p95", "tail")),
            100.0 * div,
            100.0 * ps.conv.converged as f64 / ps.conv.arms.max(1) as f64,
            f3(ps.conv.itc_all.p50),
            f3(ps.conv.ratio_gm.p50),
            plot::fmt_num(ps.conv.rho_eq16),
            plot::fmt_num(ps.conv.rho_u_model),
        );
        let _ = writeln!(s, "{row}");
    }
    let _ = writeln!(
        s,
        "\n`converged`: share of arms whose tail error stays below ε = metrics.epsilon from some trial on; \
         `itc p50`: median iterations to converge (trial index, never counted as K); \
         `ratio p50`: median over arms of the geometric-mean per-trial contraction ratio of the tail error. \
         Every point: points.csv; per trial: summary.csv; convergence: convergence.csv.\n"
    );
    let _ = writeln!(s, "## Plots\n");
    for f in figs {
        let _ = writeln!(s, "![{}]({})\n\n{}\n", f.file, f.file, f.caption);
    }
    let _ = writeln!(
        s,
        "## Configuration (before the grid)\n\n```toml\n{}```",
        info.config_toml
    );
    s
}
