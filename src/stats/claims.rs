//! The paper's claims judged on the cases' results: one [`ClaimRow`] per claim and reading, each
//! with a plain verdict, and the statistics they rest on.

use crate::engine::ArmRecord;
use crate::physics::law::Pulse;
use crate::physics::metric::T_TRACK;
use crate::physics::rollout::TrialOutcome;
use crate::setup::cases::{kebab, Case, Reading, Variant, TRIAL_K10, TRIAL_K5};
use crate::setup::plan::Plan;
use crate::stats::convergence::iterations_to_converge;
use crate::stats::state::trial_stats;
use crate::stats::summary::Summary;
use crate::stats::trial::TrialStats;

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
    let s = crate::stats::summary::percentile_sorted(&x, 50.0)?;
    s.is_finite().then_some(s)
}

/// Tracking-time statistics at one trial, over the arms not diverged by then.
pub fn t_track_at(r: &CaseResult, trial: usize) -> (Summary, f64) {
    let s = &r.stats[trial];
    (
        s.metrics[T_TRACK].clone(),
        s.diverged as f64 / s.arms.max(1) as f64,
    )
}

/// One row of the claims table.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ClaimRow {
    pub claim: String,
    pub reading: String,
    /// `law.pulse` of the proposed law and of the comparison (`sampled`, `averaged`).
    pub pulse: String,
    pub comparison: String,
    pub paper: String,
    pub measured: String,
    /// `reproduced`, `partly` or `not reproduced`.
    pub verdict: String,
    /// Why, when the verdict is not `reproduced`.
    pub note: String,
    /// Claims 2 and 3: the proposed law's median t* relative to the comparison's,
    /// `(proposed − comparison)/comparison` (negative: the proposed law is faster).
    pub margin: Option<f64>,
}

pub fn fmt_s(s: &Summary) -> String {
    match (s.p50, s.p5, s.p95) {
        (Some(m), Some(a), Some(b)) => format!("{m:.2} s [{a:.2}, {b:.2}]"),
        _ => "no arm left".into(),
    }
}

/// The median over arms of a trial index (0-based), printed as a trial number (from 1), and the
/// share of arms where it never happens.
fn fmt_iters(v: &[Option<usize>]) -> String {
    let never = v.iter().filter(|c| c.is_none()).count() as f64 / v.len().max(1) as f64;
    let med = median_count(v).map_or("never".to_string(), |m| format!("trial {}", m + 1.0));
    format!("median {med}, never {:.0}%", 100.0 * never)
}

/// The case of `variant` under `reading` and `pulse` at the paper's control period. The case
/// without a rectifying term depends on the law kind only, and on no pulse.
pub fn find_case<'a>(
    results: &'a [CaseResult],
    variant: Variant,
    reading: &Reading,
    pulse: Pulse,
) -> Option<&'a CaseResult> {
    results.iter().find(|r| {
        let c = &r.case;
        c.dt.is_none()
            && c.variant == variant
            && if variant == Variant::NoRectify {
                c.reading.law == reading.law
            } else {
                c.reading == *reading && c.pulse == pulse
            }
    })
}

/// The verdicts of every claim under every reading and pulse that ran.
pub fn claims(results: &[CaseResult], eps: f64) -> Vec<ClaimRow> {
    let mut rows = Vec::new();
    for pulse in [Pulse::Sampled, Pulse::Averaged] {
        for reading in Reading::all() {
            let find = |v: Variant| find_case(results, v, &reading, pulse);
            let (Some(p), Some(f), Some(d)) = (
                find(Variant::Proposed),
                find(Variant::Fixed),
                find(Variant::Direct),
            ) else {
                continue;
            };
            let rid = reading.id();
            let start = rows.len();
            // Claim 1: Figs. 3–4.
            rows.push(claim1(&rid, p, d, eps));
            // Claims 2 and 3: Figs. 5–8, against each reading of the comparison law.
            let mut comps = vec![("fixed window (a = 1)", f)];
            if let Some(n) = find(Variant::NoRectify) {
                comps.push(("no rectifying term", n));
            }
            for (cname, c) in comps {
                for (claim, trial, paper_p, paper_c) in [
                    ("2 (Figs. 5-6)", TRIAL_K5, 2.5, 4.5),
                    ("3 (Figs. 7-8)", TRIAL_K10, 0.0, 0.5),
                ] {
                    let paper = (paper_p, paper_c);
                    rows.push(claim_t_track(claim, &rid, cname, p, c, trial, paper));
                }
            }
            for r in &mut rows[start..] {
                r.pulse = kebab(&pulse);
            }
        }
    }
    rows
}

/// Claim 1 (Figs. 3–4) under one reading: the U-model's tail error (`p`) within the bound after
/// one iteration, direct torque (`d`) after 2–3.
fn claim1(rid: &str, p: &CaseResult, d: &CaseResult, eps: f64) -> ClaimRow {
    let rid = rid.to_string();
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
    ClaimRow {
        claim: "1 (Figs. 3-4)".into(),
        reading: rid.clone(),
        pulse: String::new(),
        comparison: "direct torque, same law".into(),
        paper: "U-model: error within a boundary after 1 iteration (trial 2); without: 2-3 iterations (trials 3-4)".into(),
        measured: format!(
            "first trial with the tail error < {eps} rad / trial from which it stays there (trials numbered from 1): U-model {} / {}; direct {} / {}",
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
        margin: None,
    }
}

/// Claims 2 and 3 (Figs. 5–8): the proposed law's (`p`) tracking time in `trial` against a
/// comparison law's (`c`), and the paper's (proposed, comparison) times in seconds.
fn claim_t_track(
    claim: &str,
    rid: &str,
    cname: &str,
    p: &CaseResult,
    c: &CaseResult,
    trial: usize,
    (paper_p, paper_c): (f64, f64),
) -> ClaimRow {
    let rid = rid.to_string();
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
        format!(
            "{} iterations: proposed tracks from the start, comparison after {paper_c} s",
            trial + 1
        )
    } else {
        format!(
            "{} iterations: proposed tracks after {paper_p} s, comparison after {paper_c} s",
            trial + 1
        )
    };
    ClaimRow {
        claim: claim.into(),
        reading: rid.clone(),
        pulse: String::new(),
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
        margin: match (sp.p50, sc.p50) {
            (Some(mp), Some(mc)) if mc > 0.0 => Some((mp - mc) / mc),
            _ => None,
        },
    }
}

/// The typical arm of a case at a trial: the non-diverged arm whose tracking time is closest
/// to the median (lowest index on ties).
pub fn typical_arm(r: &CaseResult, trial: usize) -> Option<u64> {
    let med = r.stats[trial].metrics[T_TRACK].p50?;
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

/// A finished case (`study::cases::run_cases`): its plan and every arm's records. [`CaseResult`]
/// adds the per-trial statistics.
pub struct CaseRun {
    pub case: Case,
    pub plan: Plan,
    pub records: Vec<ArmRecord>,
    /// The GPU run's verify sample against the f64 CPU reference (JSON) and whether it was
    /// within tolerance.
    pub verify: (serde_json::Value, bool),
}

/// A finished case with its per-trial statistics over arms.
pub struct CaseResult {
    pub case: Case,
    pub plan: Plan,
    pub records: Vec<ArmRecord>,
    pub stats: Vec<TrialStats>,
    /// The GPU run's verify sample against the f64 CPU reference (JSON) and whether it was
    /// within tolerance.
    pub verify: (serde_json::Value, bool),
}

impl From<CaseRun> for CaseResult {
    fn from(r: CaseRun) -> CaseResult {
        let stats = trial_stats(&r.records, r.plan.trials as usize, r.plan.sim.tol);
        CaseResult {
            case: r.case,
            plan: r.plan,
            records: r.records,
            stats,
            verify: r.verify,
        }
    }
}

/// The literal-reading cases at every control period, under the sampled pulse (base 1 ms
/// first) then under the averaged one (the case without a rectifying term, the same under
/// both, only once).
pub fn dt_cases(results: &[CaseResult]) -> Vec<&CaseResult> {
    let lit = Reading::LITERAL;
    let mut v: Vec<&CaseResult> = Vec::new();
    for pulse in [Pulse::Sampled, Pulse::Averaged] {
        for variant in [Variant::Proposed, Variant::Fixed, Variant::NoRectify] {
            if pulse == Pulse::Averaged && variant == Variant::NoRectify {
                continue;
            }
            v.extend(find_case(results, variant, &lit, pulse));
        }
        v.extend(
            results
                .iter()
                .filter(|r| r.case.dt.is_some() && r.case.pulse == pulse),
        );
    }
    v
}
