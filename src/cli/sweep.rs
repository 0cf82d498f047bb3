//! `ilcsweep sweep`: arguments → [`SweepSpec`] → [`sweep_study::sweep`] → the ranking.

pub use crate::cli::args::SweepArgs;
use crate::output::sweep_robust::RobustRanking;
use crate::output::{study_figures, sweep_report};
use crate::runtime::sweep_study::{self, DryRun, SweepDone, SweepOutcome};
use crate::runtime::Invocation;
use crate::study::grid;
use crate::study::spec::SweepSpec;

/// `ilcsweep sweep`.
pub fn cmd_sweep(a: &SweepArgs) -> anyhow::Result<()> {
    let spec = spec(a)?;
    let mut inv = a.study.invocation(&a.out, a.engine.quiet)?;
    inv.dry_run = a.dry_run;
    run_recorded(&spec, &inv)
}

/// Runs a sweep spec (given, or recorded: a bare `--resume`, a merge) into `inv` and prints
/// what it did.
pub fn run_recorded(spec: &SweepSpec, inv: &Invocation) -> anyhow::Result<()> {
    report(sweep_study::sweep(spec, inv)?);
    Ok(())
}

/// What a sweep invocation did, on stdout.
pub fn report(o: SweepOutcome) {
    match o {
        SweepOutcome::Done(d) => match &d.robust {
            Some(r) => print_robust(&d, r),
            None => print_ranking(&d),
        },
        SweepOutcome::Shard(s) => println!("{s}"),
        SweepOutcome::DryRun(d) => print_dry_run(&d),
    }
}

/// The sweep's spec: the base configuration (file or preset, `--set`s, `--rows`) and the
/// grid, objective and heatmap as given.
fn spec(a: &SweepArgs) -> anyhow::Result<SweepSpec> {
    let resumed = a.cfg.resumed(a.study.resume.as_deref(), "sweep")?;
    let base = a.cfg.load(resumed, &a.study.sets())?;
    Ok(SweepSpec {
        config: base,
        grid: a.grid.clone(),
        arms_per_point: a.arms_per_point,
        objective: a.obj.spec(),
        heatmap: a.heatmap.clone(),
        heatmap_axes: a.heatmap_axes.clone(),
        rows_plant: a.rows_plant,
        chunk: a.study.chunk_units()?,
        engine: a.engine.choice(),
    })
}

/// `sweep --dry-run`: the grid's size, its work, and the arms the objective's interval needs.
fn print_dry_run(d: &DryRun) {
    println!(
        "{} points × {} arms per point × {} trials: {:.3e} arm-steps",
        d.points, d.arms, d.trials, d.arm_steps as f64
    );
    match d.needed {
        Some((q, n)) => println!(
            "objective {}: a finite 95% interval of its {q}th percentile needs at least {n} arms per point (here {}{})",
            d.objective,
            d.arms,
            if d.arms < n as u64 { ": too few" } else { ": enough" }
        ),
        None => println!(
            "objective {}: not a quantile below the maximum; its interval needs no minimum count",
            d.objective
        ),
    }
    println!("dry run: nothing ran and nothing was written");
}

/// The top five points and the one-line summary, on stdout: each with its value (or
/// "infeasible"), the arms it rests on and the shares of arms diverged and never tracked.
fn print_ranking(d: &SweepDone) {
    let c = &d.criterion;
    println!(
        "rank  point  objective {} ({}, {})  95% interval  ≈best  n  diverged  never  params",
        c.objective.name(),
        c.objective.unit(),
        c.trials_text()
    );
    for (r, &i) in d.order.iter().take(5).enumerate() {
        let ps = &d.stats[i];
        let value = match study_figures::value_mark(c, ps) {
            (_, Some(m)) if m == "infeasible" => m,
            (Some(v), _) if v == f64::INFINITY => "inf".into(),
            (v, _) => v.map_or("-".to_string(), crate::output::plot::fmt_num),
        };
        let ts = ps.trials.get(c.shown_trial(ps.trials.len()));
        let inf = d.inferred.rows.get(r);
        println!(
            "{:>4}  {:>5}  {:>12}  {:>18}  {:>5}  {:>4}  {:>7}  {:>5}  {}",
            r + 1,
            i,
            value,
            sweep_report::ci_text(inf).replace('∞', "inf"),
            sweep_report::same_text(inf),
            c.arms(ps),
            study_figures::diverged_text(c, ps),
            ts.map_or("-".into(), |t| study_figures::pct(t.never_fraction())),
            grid::point_label(&d.axes, &d.points[i].values)
        );
    }
    println!(
        "{} points × {} arms × {} trials on {} in {:.2} s ({:.3e} arm-steps/s); wrote {}",
        d.points.len(),
        d.arms,
        d.base.sim.trials,
        d.engine,
        d.engine_seconds,
        d.rate(),
        d.out.display()
    );
    if d.inferred.paired {
        println!(
            "≈: not distinguishably worse than the best on the same arms (not infeasible, not +inf, interval not above the best's, paired test p > 2.5%/(points − 1); best.json `intervals`); {} of {} points ≈",
            d.inferred.same_as_best.len(),
            d.points.len()
        );
    } else {
        println!(
            "≈: not infeasible, not +inf, interval not above the best's (the statistics are sketched, no arm's values kept: no paired test; best.json `intervals`); {} of {} points ≈",
            d.inferred.same_as_best.len(),
            d.points.len()
        );
    }
    if c.max_diverged.is_some() {
        println!("diverged (tN): the share at trial N that made the point infeasible");
    }
    if let Some(t) = &d.inferred.tie {
        println!("note: {t}");
    }
}

/// The top five robust points (`--objective-over worst:AXIS` or `mean:AXIS`) and the one-line
/// summary, on stdout: each with its combined value (or "infeasible"), interval, ≈, where the
/// worst is, the fewest arms a member rests on, the combined diverged share and the other axes.
fn print_robust(d: &SweepDone, r: &RobustRanking) {
    let c = &d.criterion;
    let axis = r.axis(&d.axes);
    println!(
        "rank  robust  {} over {} of {} ({}, {})  {}  ≈best  {}n  diverged  params",
        r.spec.combine(),
        axis.name,
        c.objective.name(),
        c.objective.unit(),
        c.trials_text(),
        r.interval_label(),
        if r.worst_at(&d.axes, &r.points[0]).is_some() {
            format!("worst at {}  ", axis.name)
        } else {
            String::new()
        }
    );
    for (pos, &i) in r.order.iter().take(5).enumerate() {
        let rp = &r.points[i];
        let inf = r.inference.rows.get(pos);
        let value = match rp.value {
            _ if !rp.feasible => "infeasible".to_string(),
            v if v == f64::INFINITY => "inf".into(),
            v => crate::output::plot::fmt_num(v),
        };
        let worst = r.worst_at(&d.axes, rp);
        println!(
            "{:>4}  {:>6}  {:>12}  {:>18}  {:>5}  {}{:>4}  {:>7}  {}",
            pos + 1,
            i,
            value,
            sweep_report::ci_text(inf).replace('∞', "inf"),
            sweep_report::same_text(inf),
            worst.map_or(String::new(), |(p, v)| format!("{v:>8} (#{p})  ")),
            rp.arms,
            study_figures::pct(rp.diverged),
            r.spec.label(&d.axes, &d.points[rp.members[0]].values)
        );
    }
    println!(
        "{} points ({} robust points × {} values of {}) × {} arms × {} trials on {} in {:.2} s ({:.3e} arm-steps/s); wrote {}",
        d.points.len(),
        r.points.len(),
        axis.values.len(),
        axis.name,
        d.arms,
        d.base.sim.trials,
        d.engine,
        d.engine_seconds,
        d.rate(),
        d.out.display()
    );
    println!(
        "≈: not distinguishably worse than the best robust point ({}); {} of {} robust points ≈; intervals combine the {} members' 95% intervals: {} (best.json `robust.rule`); every robust point: robust.csv",
        if r.paired {
            "not infeasible, not +inf, interval not above the best's, paired test on the same arms"
        } else {
            "not infeasible, not +inf, interval not above the best's; sketched statistics: no paired test"
        },
        r.inference.same_as_best.len(),
        r.points.len(),
        axis.values.len(),
        r.coverage_pct().map_or("no coverage bound (too many members for Bonferroni)".into(), |p| format!("coverage at least {p}%, not 95%"))
    );
    if let Some(t) = r.tie_text() {
        println!("note: {t}");
    }
}
