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
use crate::report::t_track_values;
use crate::rollout::TrialOutcome;
use crate::runner::{self, ArmRecord};
use crate::stats::Summary;
use crate::sweep::iterations_to_converge;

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
    /// A control period other than the paper preset's 1 ms (the sensitivity cases), s.
    pub dt: Option<f64>,
}

/// The control periods of the sensitivity cases (literal reading), s: the paper gives none.
pub const SENSITIVITY_DT: [(f64, &[Variant]); 2] = [
    (
        0.000_25,
        &[Variant::Proposed, Variant::Fixed, Variant::NoRectify],
    ),
    (0.000_1, &[Variant::Proposed]),
];

impl Case {
    pub fn id(&self) -> String {
        let base = if self.variant == Variant::NoRectify {
            // Without a rectifying term the reference and keep choices do not matter.
            format!("none-{}", kebab(&self.reading.law))
        } else {
            format!("{}-{}", self.variant.id(), self.reading.id())
        };
        match self.dt {
            Some(dt) => format!("{base}-dt{}ms", dt * 1e3),
            None => base,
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
        if let Some(dt) = self.dt {
            s.push(format!("sim.dt={dt}"));
        }
        s
    }
}

/// Every case: each reading × {proposed, fixed, direct}, and no-rectify per law kind.
pub fn all_cases() -> Vec<Case> {
    let mut v = Vec::new();
    for reading in Reading::all() {
        for variant in [Variant::Proposed, Variant::Fixed, Variant::Direct] {
            v.push(Case {
                reading,
                variant,
                dt: None,
            });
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
            dt: None,
        });
    }
    for (dt, variants) in SENSITIVITY_DT {
        for &variant in variants {
            v.push(Case {
                reading: Reading::LITERAL,
                variant,
                dt: Some(dt),
            });
        }
    }
    v
}

/// A finished case.
pub struct CaseResult {
    pub case: Case,
    pub plan: Plan,
    pub records: Vec<ArmRecord>,
    pub stats: Vec<TrialStats>,
    /// The GPU run's verify sample against the f64 CPU reference (JSON) and whether it was
    /// within tolerance.
    pub verify: (serde_json::Value, bool),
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
    /// `reproduced`, `partly` or `not reproduced`.
    pub verdict: String,
    /// Why, when the verdict is not `reproduced`.
    pub note: String,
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
            .map(|r| iterations_to_converge(r, eps))
            .collect();
        let idr: Vec<_> = d
            .records
            .iter()
            .map(|r| iterations_to_converge(r, eps))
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
            verdict: if u_stays && d_ok {
                "reproduced"
            } else if u_once || d_ok {
                "partly"
            } else {
                "not reproduced"
            }
            .into(),
            note: match (u_stays, u_once, d_ok) {
                (true, _, true) => "",
                (true, _, false) => "U-model holds; direct torque does not converge in 2-3 iterations",
                (false, true, true) => "U-model within the bound after 1 iteration, but it does not stay there",
                (false, true, false) => {
                    "U-model within the bound after 1 iteration, but it does not stay there; \
                     direct torque does not converge in 2-3 iterations"
                }
                (false, false, true) => "direct torque holds; the U-model does not",
                _ => "neither holds",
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
                let (verdict, note) = match (sp.p50, sc.p50) {
                    (Some(mp), Some(mc)) if dp <= 0.5 && dc <= 0.5 => {
                        let p_ok = if paper_p == 0.0 {
                            mp <= 0.1
                        } else {
                            (mp / paper_p - 1.0).abs() <= 0.25
                        };
                        let c_tol = if paper_p == 0.0 { 0.5 } else { 0.25 };
                        let c_ok = (mc / paper_c - 1.0).abs() <= c_tol;
                        if p_ok && c_ok {
                            ("reproduced", "")
                        } else if mp < mc {
                            (
                                "partly",
                                "the proposed law is faster, but the times differ from the paper's",
                            )
                        } else {
                            (
                                "not reproduced",
                                "the proposed law is not faster than the comparison",
                            )
                        }
                    }
                    _ => ("not reproduced", "more than half of the arms diverged"),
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
                    note: note.into(),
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
    verify: u64,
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
        let (v, ok, _) = crate::engine::verify_quiet(engine, &plan, &res, verify)?;
        let stats = output::trial_stats(&res.records, plan.trials as usize);
        out.push(CaseResult {
            case,
            plan,
            records: res.records,
            stats,
            verify: (v, ok),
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
    let plots = write_plots(out, results)?;
    output::write_atomic(&out.join("summary.csv"), &summary_csv(results)?)?;
    output::write_atomic(&out.join("claims.csv"), &claims_csv(&rows)?)?;
    output::write_json(&out.join("manifest.json"), &meta)?;
    output::write_atomic(
        &out.join("REPORT.md"),
        report_md(results, &rows, &meta, &plots).as_bytes(),
    )?;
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
                || c.dt.is_none()
                    && (c.reading == Reading::LITERAL
                        || c.variant == Variant::NoRectify && c.reading.law == LawKind::Current)
        })
        .collect();
    let t0 = std::time::Instant::now();
    let results = run_cases(
        engine.as_mut(),
        cases,
        arms,
        seed,
        eargs.quiet,
        eargs.verify,
    )?;
    let beyond: Vec<String> = results
        .iter()
        .filter(|r| !r.verify.1)
        .map(|r| r.case.id())
        .collect();
    if !beyond.is_empty() {
        eprintln!(
            "warning: in {} of {} cases the GPU's verify sample differs from the f64 CPU reference beyond tolerance \
             (f32 rounding amplified in ill-conditioned cases; manifest.json has the deviations): {}",
            beyond.len(),
            results.len(),
            beyond.join(", ")
        );
    }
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
        "verify": results.iter().map(|r| (r.case.id(), r.verify.0.clone())).collect::<serde_json::Map<_, _>>(),
        "verify_beyond_tolerance": beyond,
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

/// REPORT.md: the paper's statements, what was measured, under which reading, and a verdict.
pub fn report_md(
    results: &[CaseResult],
    rows: &[ClaimRow],
    meta: &serde_json::Value,
    plots: &[(String, String)],
) -> String {
    use std::fmt::Write;
    let mut s = String::new();
    let facts = &meta["paper"];
    let arms = meta["arms_per_case"].as_u64().unwrap_or(0);
    let _ = writeln!(s, "# Does the paper hold? A Monte Carlo reproduction\n");
    let _ = writeln!(
        s,
        "Paper: *Trajectory Tracking Control of Robot Manipulators Based on U-Model* (the seed paper). \
         Generated by `ilcsweep reproduce` (ilcsweep {}), seed {}, {} arms per case, {} trials per arm, \
         backend `{}` ({}). Every arm has its own random initial states, drawn as MATLAB's `rand` \
         (each component of x(0) uniform on [0, 1)) anew for every trial; the same draws are used in every \
         case, so cases differ only by the law. Horizon 10 s, control period 1 ms, RK4; `docs/model.md` \
         states the model and every choice. Numbers are medians over arms with the 5th–95th percentile \
         range in brackets; `summary.csv` has every case and trial, `claims.csv` every verdict.\n",
        meta["version"].as_str().unwrap_or("?"),
        meta["seed"],
        arms,
        meta["trials"],
        meta["backend"].as_str().unwrap_or("?"),
        meta["engine"].as_str().unwrap_or("?"),
    );
    let _ = writeln!(s, "## The paper's model and its Lemma\n");
    let m0 = &facts["printed_m0"];
    let _ = writeln!(
        s,
        "- **Eq. 32 has two typos.** `m11` prints `2 l1 l2 cos q2` for `2 l1 lc2 cos q2`, and `m12` adds \
         `l2` where the standard form adds `I2`. As printed, with eq. 33, M(q2 = 0) = [[{:.4}, {:.4}], [{:.4}, {:.4}]] \
         with det = {:.4} < 0: not positive definite, not a physical arm. ilcsweep uses the standard form and refuses \
         the printed one (`arm.model = \"as-printed\"`).",
        m0[0][0].as_f64().unwrap_or(f64::NAN),
        m0[0][1].as_f64().unwrap_or(f64::NAN),
        m0[1][0].as_f64().unwrap_or(f64::NAN),
        m0[1][1].as_f64().unwrap_or(f64::NAN),
        facts["printed_det"].as_f64().unwrap_or(f64::NAN),
    );
    let _ = writeln!(
        s,
        "- **Lemma 1 does not apply.** Its condition ρ = sup ‖I − M⁻¹Γ‖ < 1 (eq. 16) gives ρ = {:.0} for the paper's \
         arm and Γ = diag(200, 200) (and ‖I − Γ‖ = {:.0} with the U-model's B = [0; I]). The convergence proof does \
         not cover the paper's own experiment; what converges here is shown by simulation only.\n",
        facts["rho_eq16"].as_f64().unwrap_or(f64::NAN),
        facts["rho_u_model"].as_f64().unwrap_or(f64::NAN),
    );

    let lit = Reading::LITERAL.id();
    let _ = writeln!(
        s,
        "## Verdicts under the paper's literal reading\n\nLaw `current` (eq. 13: the error of the trial being run), \
         reference `next` (eq. 15: x_k(0) − x_{{k+1}}(0)), rectifying term kept in the stored command. \
         \"After 5 iterations\" is read as the 5th trial, \"after 10\" as the 10th.\n"
    );
    let _ = writeln!(
        s,
        "| claim | comparison | the paper says | ilcsweep measured | verdict |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|");
    for r in rows.iter().filter(|r| r.reading == lit) {
        let v = if r.note.is_empty() {
            format!("**{}**", r.verdict)
        } else {
            format!("**{}**: {}", r.verdict, r.note)
        };
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} |",
            r.claim, r.comparison, r.paper, r.measured, v
        );
    }

    let _ = writeln!(
        s,
        "\n## Under every reading\n\nThe paper leaves open (a) whose error the law uses (`current` trial, or `previous` \
         as in the proof's eq. 18), (c) which initial states X compares (`next`, `previous`, `desired`), and (d) whether \
         the rectifying term stays in the stored command; and (e) what its comparison law is (a fixed window, or no \
         rectifying term). One verdict per claim and reading:\n"
    );
    let _ = writeln!(s, "| reading (a-c-d) | claim 1 | claim 2 vs fixed | claim 2 vs none | claim 3 vs fixed | claim 3 vs none |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for reading in Reading::all() {
        let id = reading.id();
        let get = |claim: &str, comp: &str| {
            rows.iter()
                .find(|r| {
                    r.reading == id && r.claim.starts_with(claim) && r.comparison.starts_with(comp)
                })
                .map_or("-".to_string(), |r| r.verdict.clone())
        };
        if rows.iter().all(|r| r.reading != id) {
            continue;
        }
        let _ = writeln!(
            s,
            "| {id} | {} | {} | {} | {} | {} |",
            get("1", "direct"),
            get("2", "fixed"),
            get("2", "no"),
            get("3", "fixed"),
            get("3", "no")
        );
    }
    let count = |claim: &str, v: &str| {
        rows.iter()
            .filter(|r| r.claim.starts_with(claim) && r.verdict == v)
            .count()
    };
    let total = |claim: &str| rows.iter().filter(|r| r.claim.starts_with(claim)).count();
    let _ = writeln!(s, "\nIn short:");
    for (c, what) in [
        (
            "1",
            "one iteration with the U-model against two or three without",
        ),
        ("2", "tracked after 2.5 s against 4.5 s, 5 iterations"),
        (
            "3",
            "tracked from the start against after 0.5 s, 10 iterations",
        ),
    ] {
        let _ = writeln!(
            s,
            "- Claim {c} ({what}): reproduced in {} of {} reading/comparison pairs, partly in {}, not in {}.",
            count(c, "reproduced"),
            total(c),
            count(c, "partly"),
            count(c, "not reproduced")
        );
    }
    let _ = writeln!(s, "{}", trend_note(results));
    let _ = write!(s, "{}", sensitivity_md(results));

    if !plots.is_empty() {
        let _ = writeln!(s, "\n## Plots\n");
        for (title, file) in plots {
            let _ = writeln!(s, "**{title}**\n\n![{title}]({file})\n");
        }
    }
    let _ = writeln!(
        s,
        "## Notes\n\n- The typical arm of the time plots is the arm whose tracking time in the 5th trial of the \
         proposed law (literal reading) is closest to the median over arms (lowest index on ties); the same arm, \
         with the same initial states, is shown under the comparison law.\n\
         - Direct torque (\"without U-model\") runs with {DIRECT_SUBSTEPS} RK4 substeps per 1 ms control period (RK4 \
         needs at least 2 at Γ = 200); its feedback, held over each period, has gain Γ·λmax(M⁻¹)·dt ≈ 3.6 > 2.\n\
         - A diverged arm (a state beyond 1e6) is counted as never converging; tracking-time statistics are over \
         the arms not diverged by that trial, with the diverged share beside them.\n\
         - The tracking time t* is the first time after which both joint errors stay within 0.01 rad.\n\
         - {}\n\
         - {} cases ran: {}.",
        verify_note(results, meta),
        results.len(),
        results.iter().map(|r| format!("`{}`", r.case.id())).collect::<Vec<_>>().join(", ")
    );
    s
}

/// What the report says about the check of a GPU run against the f64 reference.
fn verify_note(results: &[CaseResult], meta: &serde_json::Value) -> String {
    if meta["backend"] != "gpu" {
        return "The runs are on the f64 CPU reference engine.".to_string();
    }
    let beyond: Vec<String> = results
        .iter()
        .filter(|r| !r.verify.1)
        .map(|r| format!("`{}`", r.case.id()))
        .collect();
    let n = results
        .first()
        .and_then(|r| r.verify.0["arms"].as_u64())
        .unwrap_or(0);
    let mut s = format!(
        "The runs are on the GPU engine (f32). In every case {n} sampled arms were re-run on the f64 CPU reference \
         (`manifest.json`, `verify`): within the tolerances of `docs/gpu.md` in {} of {} cases.",
        results.len() - beyond.len(),
        results.len()
    );
    if !beyond.is_empty() {
        s.push_str(&format!(
            " Beyond them in {}: cases whose error grows from trial to trial toward divergence, where f32 rounding is \
             amplified: `ilcsweep check` on such a configuration shows the f32 CPU engine departing from f64 as far as the \
             GPU does, so this is rounding, not a bug.",
            beyond.join(", ")
        ));
    }
    s
}

/// A per-trial band (p5, median, p95) of metric `metric`, trials counted from 1.
fn band(r: &CaseResult, metric: usize, label: &str) -> crate::plot::Band {
    let mut b = crate::report::metric_band(label, &r.stats, metric);
    b.x.iter_mut().for_each(|x| *x += 1.0);
    b
}

/// The median of metric `metric` per trial, as a band without its p5-p95 range.
fn median_line(r: &CaseResult, metric: usize, label: &str) -> crate::plot::Band {
    let mut b = band(r, metric, label);
    b.lo = vec![f64::NAN; b.x.len()];
    b.hi = vec![f64::NAN; b.x.len()];
    b
}

/// The x-axis label of per-trial plots.
const TRIAL_AXIS: &str = "trial (1 = the first, from v = 0)";

/// The plots of the literal reading; returns (title, file name) pairs for the report.
pub fn write_plots(out: &Path, results: &[CaseResult]) -> anyhow::Result<Vec<(String, String)>> {
    use crate::plot::{self, BandPanel, HistSeries, Line, LinePanel};
    let lit = Reading::LITERAL.id();
    let find = |id: String| results.iter().find(|r| r.case.id() == id);
    let mut plots = Vec::new();
    let (Some(p), Some(f), Some(d)) = (
        find(format!("proposed-{lit}")),
        find(format!("fixed-{lit}")),
        find(format!("direct-{lit}")),
    ) else {
        return Ok(plots);
    };
    let n = find("none-current".to_string());

    // Figs. 3-4: the tail error per trial, with and without the U-model.
    let panels: Vec<BandPanel> = (0..2)
        .map(|j| BandPanel {
            title: format!("joint {}", j + 1),
            y_label: format!("sup |e{}| over the last 5 s (rad)", j + 1),
            bands: vec![
                band(p, 4 + j, "with U-model"),
                band(d, 4 + j, "without U-model (direct torque)"),
            ],
        })
        .collect();
    let file = "fig3-4_error_per_trial.svg";
    plot::band_plot(
        &out.join(file),
        "Displacement error per trial (Figs. 3-4): median and p5-p95 over arms",
        TRIAL_AXIS,
        true,
        &panels,
    )?;
    plots.push((
        "Figs. 3-4: displacement error per trial, with and without the U-model".to_string(),
        file.to_string(),
    ));

    // Figs. 5-8: tracking time per trial, proposed against the comparison laws.
    let mut bands = vec![
        band(p, 8, "proposed (shrinking window)"),
        band(f, 8, "fixed window (a = 1)"),
    ];
    if let Some(n) = n {
        bands.push(band(n, 8, "no rectifying term"));
    }
    let file = "fig5-8_tracking_time_per_trial.svg";
    plot::band_plot(
        &out.join(file),
        "Tracking time t* per trial: median and p5-p95 over arms",
        TRIAL_AXIS,
        false,
        &[BandPanel {
            title: "t*: both joints within 0.01 rad from then on".into(),
            y_label: "tracking time t* (s)".into(),
            bands,
        }],
    )?;
    plots.push((
        "Figs. 5-8: tracking time per trial, proposed law against the comparison laws".to_string(),
        file.to_string(),
    ));

    for (trial, tag) in [(TRIAL_K5, "5"), (TRIAL_K10, "10")] {
        let mut series = vec![
            HistSeries {
                label: "proposed (shrinking window)".into(),
                values: t_track_values(&p.records, trial),
            },
            HistSeries {
                label: "fixed window (a = 1)".into(),
                values: t_track_values(&f.records, trial),
            },
        ];
        if let Some(n) = n {
            series.push(HistSeries {
                label: "no rectifying term".into(),
                values: t_track_values(&n.records, trial),
            });
        }
        let file = format!("fig5-8_tracking_time_trial{tag}.svg");
        plot::histogram(
            &out.join(&file),
            &format!("Tracking time over arms in trial {tag}"),
            "tracking time t* (s)",
            &series,
            40,
        )?;
        plots.push((format!("Tracking time over arms in trial {tag}"), file));

        // The typical arm: median tracking time of the proposed law in trial 5.
        if let Some(arm) = typical_arm(p, TRIAL_K5) {
            let mut cases = vec![(p, "proposed"), (f, "fixed window")];
            if let Some(n) = n {
                cases.push((n, "no rectifying term"));
            }
            // The first 5 s, where the laws differ; every 10th sample.
            let series: Vec<_> = cases
                .iter()
                .map(|(c, l)| {
                    let mut s = typical_series(c, arm, &[trial], 10);
                    s.retain(|r| r.2[0] <= 5.0);
                    (*l, s)
                })
                .collect();
            let panels: Vec<LinePanel> = (0..2)
                .map(|j| {
                    let mut lines: Vec<Line> = series
                        .iter()
                        .enumerate()
                        .map(|(i, (l, s))| Line {
                            label: format!("q{} {l}", j + 1),
                            x: s.iter().map(|r| r.2[0]).collect(),
                            y: s.iter().map(|r| r.2[1 + j]).collect(),
                            dashed: false,
                            colour: i + 1,
                        })
                        .collect();
                    if let Some((_, s)) = series.first() {
                        lines.insert(
                            0,
                            Line {
                                label: format!("desired y{}d", j + 1),
                                x: s.iter().map(|r| r.2[0]).collect(),
                                y: s.iter().map(|r| r.2[3 + j]).collect(),
                                dashed: true,
                                colour: 0,
                            },
                        );
                    }
                    LinePanel {
                        title: format!("joint {}", j + 1),
                        x_label: "t (s)".into(),
                        y_label: format!("q{} (rad)", j + 1),
                        lines,
                    }
                })
                .collect();
            let file = format!("fig5-8_typical_arm_trial{tag}.svg");
            plot::lines(
                &out.join(&file),
                &format!("Typical arm ({arm}) in trial {tag}: actual against desired"),
                &panels,
            )?;
            plots.push((
                format!("Typical arm in trial {tag} (the form of Figs. 5-8)"),
                file,
            ));
        }
    }
    // The control period: median tracking time per trial of the literal cases at each period.
    let cases = dt_cases(results);
    if cases.iter().any(|r| r.case.dt.is_some()) {
        let bands: Vec<_> = cases
            .iter()
            .map(|r| {
                let label = format!("{} at {} ms", r.case.variant.id(), r.plan.sim.dt * 1e3);
                median_line(r, 8, &label)
            })
            .collect();
        let file = "control_period_tracking_time_per_trial.svg";
        plot::band_plot(
            &out.join(file),
            "Tracking time per trial at each control period",
            TRIAL_AXIS,
            false,
            &[BandPanel {
                title: "median t* over arms, literal reading".into(),
                y_label: "tracking time t* (s)".into(),
                bands,
            }],
        )?;
        plots.push((
            "Tracking time per trial at each control period (the paper gives none)".to_string(),
            file.to_string(),
        ));
    }

    // The readings: the proposed law's median tracking time per trial under each reading.
    let mut bands = Vec::new();
    for reading in Reading::all()
        .into_iter()
        .filter(|r| r.law == LawKind::Current)
    {
        if let Some(r) = find(format!("proposed-{}", reading.id())) {
            bands.push(median_line(r, 8, &reading.id()));
        }
    }
    if bands.len() > 1 {
        let file = "readings_tracking_time_per_trial.svg";
        plot::band_plot(
            &out.join(file),
            "Proposed law under each reading: median t*",
            TRIAL_AXIS,
            false,
            &[BandPanel {
                title: "reading: law - reference of X - rectifying term kept or not".into(),
                y_label: "tracking time t* (s)".into(),
                bands,
            }],
        )?;
        plots.push((
            "The proposed law's tracking time under each reading of eq. 13-15".to_string(),
            file.to_string(),
        ));
    }
    Ok(plots)
}

/// What happens trial after trial under the literal reading, from the summary numbers.
fn trend_note(results: &[CaseResult]) -> String {
    let lit = Reading::LITERAL.id();
    let find = |id: String| results.iter().find(|r| r.case.id() == id);
    let (Some(p), Some(f)) = (
        find(format!("proposed-{lit}")),
        find(format!("fixed-{lit}")),
    ) else {
        return String::new();
    };
    let med = |r: &CaseResult, j: usize| r.stats.get(j).and_then(|s| s.metrics[8].p50);
    let div = |r: &CaseResult, j: usize| {
        r.stats
            .get(j)
            .map_or(0.0, |s| 100.0 * s.diverged as f64 / s.arms.max(1) as f64)
    };
    let last = p.stats.len().saturating_sub(1);
    let dt = p.plan.sim.dt;
    // The first trial whose pulse window is shorter than one control period.
    let unresolved = (0..p.plan.trials).find(|&j| p.plan.window(j) < dt);
    let sampling = match unresolved {
        Some(j) => format!(
            " From trial {} on, the window h/a^k ({:.2} ms) is shorter than the control period ({} ms): the pulse is \
             sampled once, at t = 0, and held for a whole period, so it acts with 2·dt/w times the unit area of \
             eq. 14 ({:.1}× in trial {}). This is what a sampled controller does with eq. 14; the paper does not say \
             how it discretised the pulse.",
            j + 1,
            1e3 * p.plan.window(j),
            1e3 * dt,
            2.0 * dt / p.plan.window(p.plan.trials - 1),
            p.plan.trials
        ),
        None => String::new(),
    };
    match (med(p, 1), med(p, last), med(f, 1), med(f, last)) {
        (Some(p1), Some(pl), Some(f1), Some(fl)) => format!(
            "\nTrial after trial (literal reading): with the shrinking window the median t* goes from {p1:.2} s in \
             trial 2 to {pl:.2} s in trial {}, and {:.0}% of the arms have diverged by then; with the window fixed \
             it goes from {f1:.2} s to {fl:.2} s ({:.0}% diverged). Under this reading every trial's rectifying \
             term stays in the stored command, so they add up.{sampling}",
            last + 1,
            div(p, last),
            div(f, last)
        ),
        _ => String::new(),
    }
}

/// The literal-reading cases at every control period, base (1 ms) first.
fn dt_cases(results: &[CaseResult]) -> Vec<&CaseResult> {
    let lit = Reading::LITERAL.id();
    let base = [
        format!("proposed-{lit}"),
        format!("fixed-{lit}"),
        "none-current".to_string(),
    ];
    let mut v: Vec<&CaseResult> = base
        .iter()
        .filter_map(|id| results.iter().find(|r| &r.case.id() == id))
        .collect();
    v.extend(results.iter().filter(|r| r.case.dt.is_some()));
    v
}

/// The section on the control period: the paper gives none, and eq. 14's pulse is sampled.
fn sensitivity_md(results: &[CaseResult]) -> String {
    use std::fmt::Write;
    let cases = dt_cases(results);
    if !cases.iter().any(|r| r.case.dt.is_some()) {
        return String::new();
    }
    let mut s = String::new();
    let _ = writeln!(
        s,
        "\n## Sensitivity to the control period\n\nThe paper gives no control period. The verdicts above use 1 ms. \
         The same arms and initial states under a shorter period (literal reading), t* median [p5, p95] over arms:\n"
    );
    let _ = writeln!(s, "| case | control period | t* in trial 2 | t* in trial 5 | t* in trial 10 | diverged by trial 10 |");
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for r in &cases {
        let last = r.stats.len() - 1;
        let (_, d) = t_track_at(r, last);
        let _ = writeln!(
            s,
            "| {} | {} ms | {} | {} | {} | {:.0}% |",
            r.case.variant.id(),
            r.plan.sim.dt * 1e3,
            fmt_s(&t_track_at(r, 1).0),
            fmt_s(&t_track_at(r, TRIAL_K5).0),
            fmt_s(&t_track_at(r, TRIAL_K10.min(last)).0),
            100.0 * d
        );
    }
    // How much the median t* of trial 5 moves between the longest and the shortest period.
    let spread = |v: Variant| -> Option<(f64, f64, f64, f64)> {
        let mut xs: Vec<(f64, f64)> = cases
            .iter()
            .filter(|r| r.case.variant == v)
            .filter_map(|r| t_track_at(r, TRIAL_K5).0.p50.map(|m| (r.plan.sim.dt, m)))
            .collect();
        xs.sort_by(|a, b| b.0.total_cmp(&a.0));
        match (xs.first(), xs.last()) {
            (Some(a), Some(b)) if xs.len() > 1 => Some((a.0, a.1, b.0, b.1)),
            _ => None,
        }
    };
    let mut lines = Vec::new();
    let mut proposed_ratio = None;
    let mut others_max_ratio: f64 = 1.0;
    for v in [Variant::Proposed, Variant::Fixed, Variant::NoRectify] {
        if let Some((d0, m0, d1, m1)) = spread(v) {
            lines.push(format!(
                "{}: {m0:.2} s at {} ms, {m1:.2} s at {} ms",
                v.id(),
                d0 * 1e3,
                d1 * 1e3
            ));
            let ratio = (m0.max(m1) / m0.min(m1).max(1e-9)).max(1.0);
            if v == Variant::Proposed {
                proposed_ratio = Some(ratio);
            } else {
                others_max_ratio = others_max_ratio.max(ratio);
            }
        }
    }
    let _ = writeln!(s, "\nMedian t* in trial 5: {}.", lines.join("; "));
    if let Some(r) = proposed_ratio {
        if r >= 2.0 && others_max_ratio < 1.5 {
            let _ = writeln!(
                s,
                "The proposed law's tracking time changes {r:.1}-fold with the control period, the comparison laws' by \
                 at most {:.0}%: how close the 1 ms run comes to the paper's 2.5 s in trial 5 is a property of that period, \
                 not of the law alone. A claim about tracking times under this law needs the control period it was \
                 measured with.",
                100.0 * (others_max_ratio - 1.0)
            );
        }
    }
    s
}
