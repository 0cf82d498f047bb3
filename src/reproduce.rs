//! `reproduce`: the paper's experiments (Figs. 3–8) as Monte Carlo runs under every reading of
//! its law (MODEL.md §3 a, c, d), each claim given a plain verdict. Writes `results/paper/`.

use std::path::Path;

use anyhow::Context;
use serde_json::json;

use crate::config;
use crate::engine::Engine;
use crate::law::{LawKind, Rectify, Reference};
use crate::output::{self, TrialStats, METRIC_NAMES};
use crate::plan::Plan;
use crate::progress::Progress;
use crate::rollout::TrialOutcome;
use crate::runner::{self, ArmRecord};
use crate::stats::Summary;

/// The trial indices (0-based) read as "after 5 iterations" and "after 10 iterations": the
/// 5th and the 10th trial.
pub const TRIAL_K5: usize = 4;
pub const TRIAL_K10: usize = 9;
/// Trials per case.
pub const TRIALS: u32 = 10;
/// Substeps for direct torque (the smallest stable count is 2 at Γ = 200; MODEL.md used 4).
pub const DIRECT_SUBSTEPS: u32 = 4;

/// A reading of the law: (a) whose error, (c) which reference states, (d) kept or not.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Reading {
    pub law: LawKind,
    pub reference: Reference,
    pub keep: bool,
}

impl Reading {
    /// The paper's literal reading: eq. 13 with eq. 15 as printed.
    pub const LITERAL: Reading = Reading {
        law: LawKind::Current,
        reference: Reference::Next,
        keep: true,
    };

    pub fn all() -> Vec<Reading> {
        let mut v = Vec::new();
        for law in [LawKind::Current, LawKind::Previous] {
            for reference in [Reference::Next, Reference::Previous, Reference::Desired] {
                for keep in [true, false] {
                    v.push(Reading {
                        law,
                        reference,
                        keep,
                    });
                }
            }
        }
        v
    }

    pub fn id(&self) -> String {
        format!(
            "{}-{}-{}",
            kebab(&self.law),
            kebab(&self.reference),
            if self.keep { "kept" } else { "not-kept" }
        )
    }

    fn sets(&self) -> Vec<String> {
        vec![
            format!("law.kind={}", kebab(&self.law)),
            format!("law.reference={}", kebab(&self.reference)),
            format!("law.keep_rectify={}", self.keep),
        ]
    }
}

fn kebab<T: serde::Serialize>(v: &T) -> String {
    serde_json::to_value(v)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// Which variant of the experiment a case is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// The proposed law (shrinking window), U-model.
    Proposed,
    /// The comparison law read as a fixed window (a = 1), U-model.
    Fixed,
    /// The comparison law read as no rectifying term, U-model.
    NoRectify,
    /// The proposed law with direct torque ("without U-model").
    Direct,
}

impl Variant {
    pub fn id(&self) -> &'static str {
        match self {
            Variant::Proposed => "proposed",
            Variant::Fixed => "fixed",
            Variant::NoRectify => "none",
            Variant::Direct => "direct",
        }
    }
}

/// One Monte Carlo case.
#[derive(Clone, Debug)]
pub struct Case {
    pub reading: Reading,
    pub variant: Variant,
}

impl Case {
    pub fn id(&self) -> String {
        if self.variant == Variant::NoRectify {
            // Without a rectifying term the reference and keep choices do not matter.
            format!("none-{}", kebab(&self.reading.law))
        } else {
            format!("{}-{}", self.variant.id(), self.reading.id())
        }
    }

    fn sets(&self) -> Vec<String> {
        let mut s = self.reading.sets();
        match self.variant {
            Variant::Proposed => s.push("law.rectify=shrinking".into()),
            Variant::Fixed => s.push("law.rectify=fixed".into()),
            Variant::NoRectify => s.push("law.rectify=none".into()),
            Variant::Direct => {
                s.push("law.rectify=shrinking".into());
                s.push("controller.kind=direct".into());
                s.push(format!("sim.substeps={DIRECT_SUBSTEPS}"));
            }
        }
        s
    }
}

/// Every case: each reading × {proposed, fixed, direct}, and no-rectify per law kind.
pub fn all_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for reading in Reading::all() {
        for variant in [Variant::Proposed, Variant::Fixed, Variant::Direct] {
            v.push(Case { reading, variant });
        }
    }
    for law in [LawKind::Current, LawKind::Previous] {
        v.push(Case {
            reading: Reading {
                law,
                reference: Reference::Next,
                keep: true,
            },
            variant: Variant::NoRectify,
        });
    }
    v
}

/// A finished case.
pub struct CaseResult {
    pub case: Case,
    pub plan: Plan,
    pub records: Vec<ArmRecord>,
    pub stats: Vec<TrialStats>,
}

/// The first trial from which both joints' tail errors stay below `eps` for every later trial
/// (`None`: never, including an arm that diverged).
pub fn iterations_to_converge(outcomes: &[TrialOutcome], eps: f64) -> Option<usize> {
    let below = |o: &TrialOutcome| {
        o.metrics()
            .is_some_and(|m| m.tail[0] < eps && m.tail[1] < eps)
    };
    let mut first = None;
    for (j, o) in outcomes.iter().enumerate().rev() {
        if below(o) {
            first = Some(j);
        } else {
            break;
        }
    }
    first
}

/// The first trial whose tail errors are both below `eps` (`None`: never).
pub fn first_below(outcomes: &[TrialOutcome], eps: f64) -> Option<usize> {
    outcomes.iter().position(|o| {
        o.metrics()
            .is_some_and(|m| m.tail[0] < eps && m.tail[1] < eps)
    })
}

/// Median of per-arm counts where `None` is +∞ (so the median is `None` when at least half never).
pub fn median_count(v: &[Option<usize>]) -> Option<f64> {
    let mut x: Vec<f64> = v
        .iter()
        .map(|c| c.map_or(f64::INFINITY, |c| c as f64))
        .collect();
    x.sort_by(f64::total_cmp);
    let s = crate::stats::percentile_sorted(&x, 50.0)?;
    s.is_finite().then_some(s)
}

/// Tracking-time statistics at one trial, over the arms not diverged by then.
fn t_track_at(r: &CaseResult, trial: usize) -> (Summary, f64) {
    let s = &r.stats[trial];
    (
        s.metrics[8].clone(),
        s.diverged as f64 / s.arms.max(1) as f64,
    )
}

/// One row of the claims table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ClaimRow {
    pub claim: String,
    pub reading: String,
    pub comparison: String,
    pub paper: String,
    pub measured: String,
    pub verdict: String,
}

fn fmt_s(s: &Summary) -> String {
    match (s.p50, s.p5, s.p95) {
        (Some(m), Some(a), Some(b)) => format!("{m:.2} s [{a:.2}, {b:.2}]"),
        _ => "no arm left".into(),
    }
}

fn fmt_iters(v: &[Option<usize>]) -> String {
    let never = v.iter().filter(|c| c.is_none()).count() as f64 / v.len().max(1) as f64;
    let med = median_count(v).map_or("never".to_string(), |m| format!("{m}"));
    format!("median {med}, never {:.0}%", 100.0 * never)
}

/// The verdicts of every claim under every reading.
pub fn claims(results: &[CaseResult], eps: f64) -> Vec<ClaimRow> {
    let find = |id: &str| results.iter().find(|r| r.case.id() == id);
    let mut rows = Vec::new();
    for reading in Reading::all() {
        let rid = reading.id();
        let (Some(p), Some(f), Some(d)) = (
            find(&format!("proposed-{rid}")),
            find(&format!("fixed-{rid}")),
            find(&format!("direct-{rid}")),
        ) else {
            continue;
        };
        let none = find(&format!("none-{}", kebab(&reading.law)));

        // Claim 1: Figs. 3–4.
        let iu: Vec<_> = p
            .records
            .iter()
            .map(|r| iterations_to_converge(&r.outcomes, eps))
            .collect();
        let idr: Vec<_> = d
            .records
            .iter()
            .map(|r| iterations_to_converge(&r.outcomes, eps))
            .collect();
        let fu: Vec<_> = p
            .records
            .iter()
            .map(|r| first_below(&r.outcomes, eps))
            .collect();
        let fd: Vec<_> = d
            .records
            .iter()
            .map(|r| first_below(&r.outcomes, eps))
            .collect();
        let u_stays = median_count(&iu).is_some_and(|m| m <= 1.0);
        let u_once = median_count(&fu).is_some_and(|m| m <= 1.0);
        let d_ok = median_count(&idr).is_some_and(|m| (2.0..=3.0).contains(&m));
        rows.push(ClaimRow {
            claim: "1 (Figs. 3-4)".into(),
            reading: rid.clone(),
            comparison: "direct torque, same law".into(),
            paper: "U-model: error within a boundary after 1 iteration; without: 2-3 iterations".into(),
            measured: format!(
                "trials until the tail error is < {eps} rad (first time / for good): U-model {} / {}; direct {} / {}",
                fmt_iters(&fu),
                fmt_iters(&iu),
                fmt_iters(&fd),
                fmt_iters(&idr)
            ),
            verdict: match (u_stays, u_once, d_ok) {
                (true, _, true) => "reproduced",
                (true, _, false) => "partly: U-model holds, direct does not converge in 2-3",
                (false, true, true) => "partly: U-model within the bound after 1 iteration but does not stay",
                (false, true, false) => "partly: U-model within the bound after 1 iteration but does not stay; direct does not converge in 2-3",
                (false, false, true) => "partly: direct holds, U-model does not",
                _ => "not reproduced",
            }
            .into(),
        });

        // Claims 2 and 3: Figs. 5–8, against each reading of the comparison law.
        let mut comps = vec![("fixed window (a = 1)", f)];
        if let Some(n) = none {
            comps.push(("no rectifying term", n));
        }
        for (cname, c) in comps {
            for (claim, trial, paper_p, paper_c) in [
                ("2 (Figs. 5-6)", TRIAL_K5, 2.5, 4.5),
                ("3 (Figs. 7-8)", TRIAL_K10, 0.0, 0.5),
            ] {
                let (sp, dp) = t_track_at(p, trial);
                let (sc, dc) = t_track_at(c, trial);
                let verdict = match (sp.p50, sc.p50) {
                    (Some(mp), Some(mc)) if dp <= 0.5 && dc <= 0.5 => {
                        let p_ok = if paper_p == 0.0 {
                            mp <= 0.1
                        } else {
                            (mp / paper_p - 1.0).abs() <= 0.25
                        };
                        let c_ok =
                            (mc / paper_c - 1.0).abs() <= if paper_p == 0.0 { 0.5 } else { 0.25 };
                        if p_ok && c_ok {
                            "reproduced"
                        } else if mp < mc {
                            "partly"
                        } else {
                            "not reproduced"
                        }
                    }
                    _ => "not reproduced",
                };
                let paper = if paper_p == 0.0 {
                    format!("{} iterations: proposed tracks from the start, comparison after {paper_c} s", trial + 1)
                } else {
                    format!("{} iterations: proposed tracks after {paper_p} s, comparison after {paper_c} s", trial + 1)
                };
                rows.push(ClaimRow {
                    claim: claim.into(),
                    reading: rid.clone(),
                    comparison: cname.into(),
                    paper,
                    measured: format!(
                        "t* in trial {}: proposed {} ({:.0}% diverged); comparison {} ({:.0}% diverged)",
                        trial + 1,
                        fmt_s(&sp),
                        100.0 * dp,
                        fmt_s(&sc),
                        100.0 * dc
                    ),
                    verdict: verdict.into(),
                });
            }
        }
    }
    rows
}

/// Runs every case on `engine` with `arms` arms each.
pub fn run_cases(
    engine: &mut dyn Engine,
    cases: Vec<Case>,
    arms: u64,
    seed: u64,
    quiet: bool,
) -> anyhow::Result<Vec<CaseResult>> {
    let plans: Vec<Plan> = cases
        .iter()
        .map(|c| {
            let mut sets = c.sets();
            sets.push(format!("sim.arms={arms}"));
            sets.push(format!("sim.trials={TRIALS}"));
            sets.push(format!("sim.seed={seed}"));
            let (cfg, _) = config::load(None, "paper", &sets)?;
            Plan::new(cfg).with_context(|| format!("case {}", c.id()))
        })
        .collect::<anyhow::Result<_>>()?;
    let total: u64 = plans
        .iter()
        .map(|p| p.arms * p.trials as u64 * p.sim.steps as u64)
        .sum();
    let progress = Progress::new(total, !quiet, "reproduce");
    let mut out = Vec::new();
    for (case, plan) in cases.into_iter().zip(plans) {
        let res = runner::run_plan(engine, &plan, runner::DEFAULT_CHUNK, &progress)?;
        let stats = output::trial_stats(&res.records, plan.trials as usize);
        out.push(CaseResult {
            case,
            plan,
            records: res.records,
            stats,
        });
    }
    progress.finish();
    Ok(out)
}

/// summary.csv: one row per case and trial.
pub fn summary_csv(results: &[CaseResult]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut h: Vec<String> = [
        "case",
        "variant",
        "law",
        "reference",
        "keep_rectify",
        "trial",
        "arms",
        "diverged_fraction",
    ]
    .iter()
    .map(|s| s.to_string())
    .collect();
    for m in METRIC_NAMES {
        for s in ["p5", "p50", "p95", "mean"] {
            h.push(format!("{m}_{s}"));
        }
    }
    w.write_record(&h)?;
    let f = |v: Option<f64>| v.map_or(String::new(), |x| format!("{x}"));
    for r in results {
        for s in &r.stats {
            let mut row = vec![
                r.case.id(),
                r.case.variant.id().to_string(),
                kebab(&r.case.reading.law),
                kebab(&r.case.reading.reference),
                r.case.reading.keep.to_string(),
                s.trial.to_string(),
                s.arms.to_string(),
                format!("{}", s.diverged as f64 / s.arms.max(1) as f64),
            ];
            for m in &s.metrics {
                row.extend([f(m.p5), f(m.p50), f(m.p95), f(m.mean)]);
            }
            w.write_record(&row)?;
        }
    }
    Ok(w.into_inner()?)
}

/// claims.csv
pub fn claims_csv(rows: &[ClaimRow]) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    for r in rows {
        w.serialize(r)?;
    }
    Ok(w.into_inner()?)
}

/// Everything `reproduce` writes, given the results.
pub fn write_all(
    out: &Path,
    results: &[CaseResult],
    eps: f64,
    meta: serde_json::Value,
) -> anyhow::Result<Vec<ClaimRow>> {
    let rows = claims(results, eps);
    output::prepare_dir(out)?;
    output::write_atomic(&out.join("summary.csv"), &summary_csv(results)?)?;
    output::write_atomic(&out.join("claims.csv"), &claims_csv(&rows)?)?;
    output::write_json(&out.join("manifest.json"), &meta)?;
    Ok(rows)
}

/// ρ of eq. 16 and the stability numbers of the paper's preset, for the report.
pub fn paper_facts() -> anyhow::Result<serde_json::Value> {
    let (cfg, _) = config::load(None, "paper", &[])?;
    let plan = Plan::new(cfg)?;
    let printed = crate::model::mass_matrix_as_printed(&plan.base.plant, 0.0);
    Ok(json!({
        "rho_eq16": plan.rho.eq16,
        "rho_u_model": plan.rho.u_model,
        "printed_m0": [[printed[(0, 0)], printed[(0, 1)]], [printed[(1, 0)], printed[(1, 1)]]],
        "printed_det": printed.determinant(),
        "rectify": kebab(&Rectify::Shrinking),
    }))
}

/// The typical arm of a case at a trial: the non-diverged arm whose tracking time is closest
/// to the median (lowest index on ties).
pub fn typical_arm(r: &CaseResult, trial: usize) -> Option<u64> {
    let med = r.stats[trial].metrics[8].p50?;
    r.records
        .iter()
        .filter_map(|a| {
            a.outcomes[trial]
                .metrics()
                .map(|m| (a.arm, (m.t_track - med).abs()))
        })
        .min_by(|x, y| x.1.total_cmp(&y.1).then(x.0.cmp(&y.0)))
        .map(|(a, _)| a)
}

/// A decimated time series of one arm: `(case, trial, t, q1, q2, yd1, yd2)` rows.
pub fn typical_series(
    r: &CaseResult,
    arm: u64,
    trials: &[usize],
    every: usize,
) -> Vec<(String, usize, [f64; 5])> {
    let states: Vec<_> = (0..r.plan.states_per_arm() as u32)
        .map(|j| r.plan.initial_state(arm, j))
        .collect();
    let tr = crate::trace::trace_arm(&r.plan, arm, &states);
    tr.samples
        .iter()
        .filter(|s| {
            trials.contains(&(s.trial as usize)) && (s.row.n as usize).is_multiple_of(every)
        })
        .map(|s| {
            (
                r.case.id(),
                s.trial as usize,
                [s.row.t, s.row.x[0], s.row.x[1], s.row.yd[0], s.row.yd[1]],
            )
        })
        .collect()
}

/// `ilcsweep reproduce`.
pub fn cmd_reproduce(
    out: &Path,
    arms: u64,
    seed: u64,
    literal_only: bool,
    eargs: &crate::cli::EngineArgs,
) -> anyhow::Result<()> {
    if arms == 0 {
        anyhow::bail!("--arms 0: need at least one arm per case");
    }
    let (mut engine, note) = crate::cli::select_engine(eargs)?;
    if let Some(n) = &note {
        eprintln!("{n}");
    }
    let cases: Vec<Case> = all_cases()
        .into_iter()
        .filter(|c| {
            !literal_only
                || c.reading == Reading::LITERAL
                || c.variant == Variant::NoRectify && c.reading.law == LawKind::Current
        })
        .collect();
    let t0 = std::time::Instant::now();
    let results = run_cases(engine.as_mut(), cases, arms, seed, eargs.quiet)?;
    let wall = t0.elapsed().as_secs_f64();
    let eps = results[0].plan.config.metrics.epsilon;
    let meta = json!({
        "tool": "ilcsweep",
        "version": env!("CARGO_PKG_VERSION"),
        "command": "reproduce",
        "argv": std::env::args().collect::<Vec<_>>(),
        "seed": seed,
        "arms_per_case": arms,
        "trials": TRIALS,
        "backend": engine.backend(),
        "engine": engine.describe(),
        "backend_note": note,
        "wall_s": wall,
        "cases": results.iter().map(|r| r.case.id()).collect::<Vec<_>>(),
        "paper": paper_facts()?,
    });
    let rows = write_all(out, &results, eps, meta)?;
    for r in rows.iter().filter(|r| r.reading == Reading::LITERAL.id()) {
        println!(
            "claim {} vs {}: {}\n    {}",
            r.claim, r.comparison, r.verdict, r.measured
        );
    }
    println!(
        "{} cases × {arms} arms in {wall:.1} s on {}; wrote {}",
        results.len(),
        engine.describe(),
        out.display()
    );
    Ok(())
}
