//! The rectifying pulse in the reproduction's report (`law.pulse`, docs/model.md §3 k): the area
//! each trial applies, the verdicts that change between the sampled and the averaged pulse, and
//! how much of the control period's effect the pulse explains. Text computed from the results.

use crate::physics::law::{LawKind, Pulse};
use crate::setup::cases::{kebab, Variant, TRIAL_K10, TRIAL_K5};
use crate::stats::claims::{dt_cases, t_track_at, CaseResult, ClaimRow};

/// "reproduced in a of n reading/comparison pairs, ..." for claim `claim` under `pulse`.
pub fn verdict_counts(rows: &[ClaimRow], claim: &str, pulse: &str) -> Option<String> {
    let mine: Vec<&ClaimRow> = rows
        .iter()
        .filter(|r| r.claim.starts_with(claim) && r.pulse == pulse)
        .collect();
    let count = |v: &str| mine.iter().filter(|r| r.verdict == v).count();
    (!mine.is_empty()).then(|| {
        format!(
            "{pulse} pulse: reproduced in {} of {} reading/comparison pairs, partly in {}, not in {}",
            count("reproduced"),
            mine.len(),
            count("partly"),
            count("not reproduced")
        )
    })
}

/// The verdicts that the pulse's reading changes: every (claim, reading, comparison) run under
/// both pulses whose verdicts differ.
pub fn pulse_verdicts_md(rows: &[ClaimRow]) -> String {
    use std::fmt::Write;
    let pairs: Vec<(&ClaimRow, &ClaimRow)> = rows
        .iter()
        .filter(|r| r.pulse == "sampled")
        .filter_map(|a| {
            rows.iter()
                .find(|b| {
                    b.pulse == "averaged"
                        && b.claim == a.claim
                        && b.reading == a.reading
                        && b.comparison == a.comparison
                })
                .map(|b| (a, b))
        })
        .collect();
    if pairs.is_empty() {
        return String::new();
    }
    let changed: Vec<_> = pairs
        .iter()
        .filter(|(a, b)| a.verdict != b.verdict)
        .collect();
    let mut s = format!(
        "\n**Sampled against averaged pulse.** Of the {} claim/reading/comparison triples run under both pulses, \
         {} change verdict",
        pairs.len(),
        changed.len()
    );
    if changed.is_empty() {
        s.push_str(".\n");
        return s;
    }
    let pct = |m: Option<f64>| m.map_or("-".to_string(), |m| format!("{:+.0}%", 100.0 * m));
    s.push_str(
        ":\n\n| claim | reading | comparison | sampled | averaged | proposed vs comparison, sampled → averaged |\n\
         |---|---|---|---|---|---|\n",
    );
    for (a, b) in &changed {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {}: {} | {}: {} | {} → {} |",
            a.claim,
            a.reading,
            a.comparison,
            a.verdict,
            a.measured,
            b.verdict,
            b.measured,
            pct(a.margin),
            pct(b.margin)
        );
    }
    // A verdict that flips on a tie: "faster" decided by medians within 2 % of each other.
    let tie = |m: Option<f64>| m.is_some_and(|m| m.abs() < 0.02);
    let ties = changed
        .iter()
        .filter(|(a, b)| tie(a.margin) || tie(b.margin))
        .count();
    if ties > 0 {
        let _ = writeln!(
            s,
            "\n{ties} of these {} changes are ties: under one of the pulses the two laws' median t* are within 2% of \
             each other, which the verdict rule (is the proposed law faster?) reads one way or the other.",
            changed.len()
        );
    }
    s
}

/// The area the rectifying pulse applies in each trial, under each reading and control period
/// that ran (from the cases' plans, the same numbers as their manifests).
pub fn pulse_area_md(results: &[CaseResult]) -> String {
    use std::fmt::Write;
    let cases: Vec<&CaseResult> = dt_cases(results)
        .into_iter()
        .filter(|r| r.case.variant == Variant::Proposed)
        .collect();
    let Some(base) = cases.first() else {
        return String::new();
    };
    let l = &base.plan.config.law;
    let mut s = format!(
        "## The rectifying pulse as the law applies it\n\nEq. 14's pulse φ(t) = (2/w)(1 − t/w) on the window \
         w = h/a^k (h = {} s, a = {}) has unit area. A sampled controller holds a value over each control period; \
         two readings (`law.pulse`, `docs/model.md` §3 k): `sampled` holds φ(t_n), so a trial applies \
         Σ_n φ(n·dt)·dt; `averaged` holds the mean of φ over the period, which keeps the unit area. The area each \
         trial applies (trials numbered from 1; every manifest.json records it):\n\n| trial | window |",
        l.h, l.a
    );
    for r in &cases {
        let _ = write!(
            s,
            " {} at {} ms |",
            kebab(&r.case.pulse),
            r.plan.sim.dt * 1e3
        );
    }
    let _ = write!(s, "\n|---|---|{}\n", "---|".repeat(cases.len()));
    let areas: Vec<Vec<(u32, f64, f64)>> = cases.iter().map(|r| r.plan.pulse_areas()).collect();
    for (j, &(trial, w, _)) in areas[0].iter().enumerate() {
        let _ = write!(s, "| {trial} | {:.3} ms |", w * 1e3);
        for a in &areas {
            let _ = write!(s, " {:.4} |", a.get(j).map_or(f64::NAN, |x| x.2));
        }
        s.push('\n');
    }
    let _ = write!(s, "{}", pulse_area_text(base, &areas[0]));
    let dev = cases
        .iter()
        .zip(&areas)
        .filter(|(r, _)| r.case.pulse == Pulse::Averaged)
        .flat_map(|(_, a)| a.iter().map(|x| (x.2 - 1.0).abs()))
        .fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d))));
    if let Some(d) = dev {
        let _ = writeln!(
            s,
            "Averaged, every trial applies 1 at every period that ran (largest deviation {d:.1e})."
        );
    }
    s.push('\n');
    s
}

/// What the areas of the literal sampled case at 1 ms say, in words.
fn pulse_area_text(base: &CaseResult, areas: &[(u32, f64, f64)]) -> String {
    let dt = base.plan.sim.dt;
    let over: Vec<&(u32, f64, f64)> = areas.iter().filter(|a| a.2 > 1.0 + 1e-9).collect();
    let short = areas.iter().find(|a| a.1 < dt);
    let (Some(first), Some(last)) = (areas.first(), areas.last()) else {
        return String::new();
    };
    let mut s = format!(
        "\nSampled at {} ms the pulse applies more than unit area in {} of {} trials: {:.2} in trial {}, {:.2} in trial {}",
        dt * 1e3,
        over.len(),
        areas.len(),
        first.2,
        first.0,
        last.2,
        last.0
    );
    if let Some(k) = short {
        s.push_str(&format!(
            "; from trial {} on the window ({:.2} ms) is shorter than the period, the pulse is sampled once, at \
             t = 0, and applies 2·dt/w ({:.2} in trial {})",
            k.0,
            k.1 * 1e3,
            k.2,
            k.0
        ));
    }
    s.push_str(".\n");
    s
}

/// The median t* in `trial` of `variant` under `pulse` at the longest and the shortest control
/// period that ran: (dt, median) at each.
pub fn dt_spread(
    cases: &[&CaseResult],
    variant: Variant,
    pulse: Pulse,
    trial: usize,
) -> Option<((f64, f64), (f64, f64))> {
    let mut xs: Vec<(f64, f64)> = cases
        .iter()
        .filter(|r| r.case.pulse == pulse || variant == Variant::NoRectify)
        .filter(|r| r.case.variant == variant)
        .filter_map(|r| t_track_at(r, trial).0.p50.map(|m| (r.plan.sim.dt, m)))
        .collect();
    xs.sort_by(|a, b| b.0.total_cmp(&a.0));
    xs.dedup_by(|a, b| a.0 == b.0);
    match (xs.first(), xs.last()) {
        (Some(a), Some(b)) if xs.len() > 1 => Some((*a, *b)),
        _ => None,
    }
}

/// How much of the proposed law's dependence on the control period the pulse's reading
/// explains. The reference is the averaged pulse at the shortest period, the closest run to the
/// continuous law; the 1 ms run departs from it by `E_s` with the sampled pulse and by `E_a`
/// with the averaged one, and `1 − |E_a|/|E_s|` of the departure is the pulse's excess area.
// layout: report template
pub fn pulse_share_md(cases: &[&CaseResult]) -> String {
    use std::fmt::Write;
    let mut rows = String::new();
    let mut words = Vec::new();
    let mut periods = None;
    for trial in [1, TRIAL_K5, TRIAL_K10] {
        let at = |pulse| dt_spread(cases, Variant::Proposed, pulse, trial);
        let (Some(((d0, s0), (d1, s1))), Some(((a0, v0), (a1, v1)))) =
            (at(Pulse::Sampled), at(Pulse::Averaged))
        else {
            continue;
        };
        if d0 != a0 || d1 != a1 {
            continue;
        }
        periods = Some((d0, d1));
        let (es, ea) = (s0 - v1, v0 - v1);
        let share = if es.abs() >= 0.05 {
            Some(100.0 * (1.0 - ea.abs() / es.abs()).max(0.0))
        } else {
            None
        };
        let _ = writeln!(
            rows,
            "| {} | {s0:.2} s | {s1:.2} s | {v0:.2} s | {v1:.2} s | {es:+.2} s | {ea:+.2} s | {} |",
            trial + 1,
            share.map_or("-".to_string(), |p| format!("{p:.0}%"))
        );
        let window = cases
            .iter()
            .find(|r| r.case.pulse == Pulse::Averaged && r.plan.sim.dt == a0)
            .map(|r| r.plan.window(trial as u32));
        let under = window.filter(|&w| w < a0).map_or(String::new(), |w| {
            format!(
                " (its window, {:.2} ms, is shorter than the period: of unit area, the pulse is still one period wide)",
                w * 1e3
            )
        });
        words.push(match share {
            None => format!("in trial {} the sampled 1 ms run is within 0.05 s of the reference", trial + 1),
            Some(p) if p >= 80.0 => format!("in trial {} the pulse's excess area is nearly all of it ({p:.0}%)", trial + 1),
            Some(p) if p <= 20.0 => format!(
                "in trial {} it is not the pulse's area ({p:.0}%): the averaged 1 ms run departs as far{under}",
                trial + 1
            ),
            Some(p) => format!(
                "in trial {} the pulse's excess area is {p:.0}% of it; the rest remains with a pulse of unit area{under}",
                trial + 1
            ),
        });
    }
    let Some((d0, d1)) = periods else {
        return String::new();
    };
    let (d0, d1) = (d0 * 1e3, d1 * 1e3);
    let mut s = format!(
        "\n**How much of it is the pulse.** The averaged pulse applies unit area at every period; its run at the \
         shortest period ({d1} ms) is the closest to the continuous law of eq. 13-14 and is taken as the reference. \
         The proposed law's (literal reading) median t*, and how far the {d0} ms run departs from the reference under \
         each pulse; the share of the sampled run's departure that the averaged run removes is the part due to the \
         pulse's excess area:\n\n\
         | trial | sampled {d0} ms | sampled {d1} ms | averaged {d0} ms | averaged {d1} ms (reference) | \
         departure, sampled {d0} ms | departure, averaged {d0} ms | due to the pulse |\n\
         |---|---|---|---|---|---|---|---|\n"
    );
    s.push_str(&rows);
    let _ = writeln!(s, "\nSo {}.", words.join("; "));
    s
}

/// Which cases ran under the averaged pulse, and why the others did not: the previous-trial
/// law's arms diverge by its second trial under the sampled pulse, whose area there is within a
/// few per cent of the averaged pulse's 1.
pub fn averaged_note(results: &[CaseResult]) -> String {
    let avg: Vec<&CaseResult> = results
        .iter()
        .filter(|r| r.case.pulse == Pulse::Averaged)
        .collect();
    if avg.is_empty() {
        return "Every case ran under the sampled pulse only.".to_string();
    }
    let mut s = format!(
        "{} cases ran under the averaged pulse too (ids ending in `-averaged`; not every reading, which would double \
         the reproduction's time): the current-trial law under each reading that keeps the rectifying term in the \
         stored command (proposed, fixed window, direct torque), where the sampled pulse's excess area piles up \
         trial after trial, and the literal reading's shorter control periods. Readings that do not keep it apply \
         each trial's pulse in that trial only and ran sampled only; the case without a rectifying term is the same \
         under both pulses and ran once.",
        avg.len()
    );
    let prev: Vec<&CaseResult> = results
        .iter()
        .filter(|r| {
            r.case.pulse == Pulse::Sampled
                && r.case.dt.is_none()
                && r.case.variant == Variant::Proposed
                && r.case.reading.law == LawKind::Previous
        })
        .collect();
    let share = |r: &CaseResult| {
        r.stats
            .get(1)
            .map_or(0.0, |t| t.diverged as f64 / t.arms.max(1) as f64)
    };
    let min_share = prev.iter().map(|r| share(r)).fold(f64::INFINITY, f64::min);
    if let Some(p) = prev.first() {
        let (a1, a2) = (p.plan.pulse_area(0), p.plan.pulse_area(1));
        s.push_str(&format!(
            " The previous-trial law ran under the sampled pulse only: under each of its readings at least {:.0}% of \
             the arms have diverged by trial 2, where the sampled pulse applies {a1:.2} and {a2:.2} against the \
             averaged pulse's 1.",
            100.0 * min_share
        ));
    }
    s
}
