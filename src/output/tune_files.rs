//! The files of `ilcsweep tune` (docs/tune.md): candidates.csv, rounds.csv, best.json,
//! report.md with the race plot (race.svg) and the survivors' convergence bands
//! (convergence.svg).

use std::fmt::Write as _;
use std::path::Path;

use serde_json::{json, Value};

use crate::output::figures::{tail_panels, Figure};
use crate::output::plot::{self, Line, LinePanel};
use crate::output::summary::num_json;
use crate::stats::convergence::PointStats;
use crate::stats::interval::Interval;
use crate::stats::objective::Criterion;
use crate::stats::race::Race;
use crate::stats::verdict::{self, WorseBy};
use crate::study::grid::{self, Axis};

/// What the tune's files are made of.
pub struct TuneData<'a> {
    /// The candidates' axes (`values[i]` is candidate i's value).
    pub axes: &'a [Axis],
    pub race: &'a Race,
    pub criterion: &'a Criterion,
    /// Every candidate's statistics over the arms it ran (`None`: it never ran).
    pub stats: &'a [Option<PointStats>],
    /// The design, in words (`latin-hypercube` …, or `grid`).
    pub design: &'a str,
    pub budget: Option<u64>,
}

fn ci(i: Option<&Interval>) -> (Value, Value) {
    match i {
        Some(i) => (num_json(Some(i.lo)), num_json(Some(i.hi))),
        None => (Value::Null, Value::Null),
    }
}

fn cell(v: &Value) -> String {
    match v {
        Value::Null => String::new(),
        Value::String(s) => s.clone(),
        other => other.to_string(),
    }
}

/// A candidate's last round: (round, position in it).
fn last_seen(race: &Race, c: usize) -> Option<(usize, usize)> {
    let r = race.reached(c)?;
    let pos = race.rounds[r].ranked.iter().position(|&x| x == c)?;
    Some((r, pos))
}

/// What became of a candidate: `best`, `survivor`, `worse` or `halving` (its last round's
/// elimination).
fn status(race: &Race, c: usize) -> &'static str {
    let Some((r, _)) = last_seen(race, c) else {
        return "not run";
    };
    let round = &race.rounds[r];
    if c == race.best() {
        "best"
    } else if round.dropped_worse.contains(&c) {
        "worse"
    } else if round.dropped_halving.contains(&c) {
        "halving"
    } else {
        "survivor"
    }
}

/// candidates.csv: every candidate, its values, the last round it ran (from 1), the arms it
/// rests on, its objective and 95% interval there, and what became of it.
pub fn candidates_csv(d: &TuneData) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    let mut head = vec!["candidate".to_string()];
    head.extend(d.axes.iter().map(|a| a.name.clone()));
    head.extend(
        [
            "round",
            "arms",
            "objective",
            "ci_lo",
            "ci_hi",
            "p_value",
            "status",
        ]
        .map(String::from),
    );
    w.write_record(&head)?;
    let n = d.axes.first().map_or(0, |a| a.values.len());
    for c in 0..n {
        let mut row = vec![c.to_string()];
        row.extend(d.axes.iter().map(|a| a.value_text(a.values[c])));
        match last_seen(d.race, c) {
            Some((r, pos)) => {
                let round = &d.race.rounds[r];
                let (lo, hi) = ci(round.verdicts[pos].interval.as_ref());
                row.extend([
                    (r + 1).to_string(),
                    round.arms.end.to_string(),
                    cell(&num_json(round.values[pos])),
                    cell(&lo),
                    cell(&hi),
                    cell(&num_json(round.verdicts[pos].p_value)),
                ]);
            }
            None => row.extend(std::iter::repeat_n(String::new(), 6)),
        }
        row.push(status(d.race, c).into());
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}

/// rounds.csv: per round (from 1) the arms it added, its candidates, the leader and its value
/// and interval, the candidates dropped as worse and by halving, and the arm-steps.
pub fn rounds_csv(d: &TuneData) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "round",
        "arm_from",
        "arm_to",
        "candidates",
        "leader",
        "leader_objective",
        "leader_ci_lo",
        "leader_ci_hi",
        "dropped_worse",
        "dropped_halving",
        "survivors",
        "arm_steps",
        "arm_steps_total",
    ])?;
    let mut total = 0;
    for r in &d.race.rounds {
        total += r.arm_steps;
        let (lo, hi) = ci(r.verdicts[0].interval.as_ref());
        w.write_record([
            (r.round + 1).to_string(),
            r.arms.start.to_string(),
            r.arms.end.to_string(),
            r.ranked.len().to_string(),
            r.leader().to_string(),
            cell(&num_json(r.values[0])),
            cell(&lo),
            cell(&hi),
            r.dropped_worse.len().to_string(),
            r.dropped_halving.len().to_string(),
            r.survivors.len().to_string(),
            r.arm_steps.to_string(),
            total.to_string(),
        ])?;
    }
    Ok(w.into_inner()?)
}

/// A candidate's entry in best.json.
fn candidate_json(d: &TuneData, c: usize) -> Value {
    let params: serde_json::Map<String, Value> = d
        .axes
        .iter()
        .map(|a| (a.name.clone(), a.value_json(a.values[c])))
        .collect();
    let (r, pos) = last_seen(d.race, c).unwrap_or((0, 0));
    let round = &d.race.rounds[r];
    let iv = round.verdicts[pos].interval.as_ref();
    json!({
        "candidate": c,
        "params": params,
        "round": r + 1,
        "arms": round.arms.end,
        "objective_value": num_json(round.values[pos]),
        "objective_ci95": iv.map(|i| json!([num_json(Some(i.lo)), num_json(Some(i.hi))])),
        "objective_ci_method": iv.map(|i| i.method),
        "paired_p_value": round.verdicts[pos].p_value,
        "worse_by": round.verdicts[pos].worse_by.map(WorseBy::name),
        "status": status(d.race, c),
    })
}

/// What the last round's leader rests on when its objective cannot tell it from the next
/// candidate ([`verdict::tie`]; `None`: the objective decided).
pub fn tie_note_of(d: &TuneData, r: &crate::stats::race::Round) -> Option<String> {
    let stats: Vec<PointStats> = (r.ranked.iter())
        .map(|&c| d.stats[c].clone())
        .collect::<Option<_>>()?;
    let order: Vec<usize> = (0..stats.len()).collect();
    let t = verdict::tie(d.criterion, &stats, &order)?;
    let other = match t {
        verdict::Tie::With(pos) => format!("#{}", r.ranked[pos]),
        verdict::Tie::AllInfinite => String::new(),
    };
    Some(t.text("candidate", &other))
}

/// best.json: the criterion, the tuned candidate with its interval, the last round's
/// survivors (indistinguishable from it on the same arms) and why the race stopped.
pub fn best_json(d: &TuneData) -> Value {
    let c = d.criterion;
    let last = d.race.rounds.last();
    json!({
        "objective": c.objective.name(),
        "objective_unit": c.objective.unit(),
        "objective_trials": c.trials_text(),
        "arms_counted": c.basis_text(),
        "max_diverged": c.max_diverged,
        "design": d.design,
        "stop": d.race.stop.name(),
        "stop_reason": d.race.stop.text(),
        "rounds": d.race.rounds.len(),
        "arm_steps": d.race.arm_steps,
        "budget": d.budget,
        "best": last.map(|_| candidate_json(d, d.race.best())),
        "survivors": last.map_or(Vec::new(), |r| r.survivors.iter().map(|&s| candidate_json(d, s)).collect()),
        "intervals": verdict::method_text(c),
        "tie_note": last.and_then(|r| tie_note_of(d, r)),
        "rule": "after each round: candidates ranked as a sweep ranks points; dropped as worse when a sweep would call them distinguishably worse than the leader on the round's arms (infeasible while the leader is feasible, objective +inf while the leader's is finite, 95% interval wholly above the leader's, or the paired test at one-sided p <= 0.025/(m - 1) for m candidates; best.json `intervals`); of the rest the best half (rounded up) go on",
    })
}

/// race.svg: every candidate's objective after each round it ran (arms on the x axis); the
/// candidates eliminated grey and dashed, the last round's survivors in colour. +∞ is left out.
pub fn race_plot(out: &Path, d: &TuneData) -> anyhow::Result<Figure> {
    let n = d.axes.first().map_or(0, |a| a.values.len());
    let survivors = d
        .race
        .rounds
        .last()
        .map_or(Vec::new(), |r| r.survivors.clone());
    let mut lines = Vec::new();
    let mut colour = 0;
    for c in 0..n {
        let (mut x, mut y) = (Vec::new(), Vec::new());
        for r in &d.race.rounds {
            if let Some(pos) = r.ranked.iter().position(|&k| k == c) {
                x.push(r.arms.end as f64);
                y.push(r.values[pos].unwrap_or(f64::NAN));
            }
        }
        let alive = survivors.contains(&c);
        lines.push(Line {
            label: if alive {
                format!(
                    "#{c} {}",
                    grid::point_label(d.axes, &point_values(d.axes, c))
                )
            } else {
                String::new()
            },
            x,
            y,
            dashed: !alive,
            colour: if alive {
                [0, 1, 2, 3, 4, 5, 6, 8, 9][colour % 9]
            } else {
                7
            },
        });
        colour += usize::from(alive);
    }
    // Survivors drawn last, over the grey lines.
    lines.sort_by_key(|l| !l.label.is_empty());
    let c = d.criterion;
    plot::lines(
        &out.join("race.svg"),
        "The race: each candidate's objective after each round (grey: eliminated)",
        &[LinePanel {
            title: format!(
                "{} ({}), {}",
                c.objective.name(),
                c.objective.unit(),
                c.trials_text()
            ),
            x_label: "arms the candidate rests on (sample indices 0..n, common to every candidate)"
                .into(),
            y_label: format!("{} ({})", c.objective.name(), c.objective.unit()),
            x_ticks: Vec::new(),
            lines,
        }],
    )?;
    Ok(Figure {
        file: "race.svg".into(),
        caption: "Every candidate's objective after each round it ran, against the arms it rests on; eliminated candidates grey and dashed, the last round's survivors in colour (+∞ values are left out).".into(),
    })
}

fn point_values(axes: &[Axis], c: usize) -> Vec<f64> {
    axes.iter().map(|a| a.values[c]).collect()
}

/// convergence.svg: the survivors' tail error over trials (median and p5–p95 band).
pub fn survivors_plot(out: &Path, d: &TuneData) -> anyhow::Result<Option<Figure>> {
    let Some(last) = d.race.rounds.last() else {
        return Ok(None);
    };
    let cases: Vec<(String, &[crate::stats::trial::TrialStats])> = last
        .survivors
        .iter()
        .take(6)
        .filter_map(|&s| {
            d.stats[s]
                .as_ref()
                .map(|ps| (format!("#{s}"), ps.trials.as_slice()))
        })
        .collect();
    plot::band_plot(
        &out.join("convergence.svg"),
        "Survivors: tail error over trials, median and p5–p95 over the arms not diverged",
        "trial j (1 = the first)",
        true,
        &tail_panels(&cases),
    )?;
    Ok(Some(Figure {
        file: "convergence.svg".into(),
        caption: "The last round's survivors (at most six): per joint the tail sup |e| over trials, median and p5–p95 band over the arms not diverged by each trial.".into(),
    }))
}

/// report.md of a tune.
// layout: report template
pub fn report_md(d: &TuneData, argv: &[String], figs: &[Figure]) -> String {
    let c = d.criterion;
    let mut s = String::new();
    let _ = writeln!(s, "# ilcsweep tune report\n");
    let _ = writeln!(s, "Command: `{}`\n", argv.join(" "));
    let n = d.axes.first().map_or(0, |a| a.values.len());
    let _ = writeln!(
        s,
        "- candidates: {n} ({}); space: {}",
        d.design,
        d.axes
            .iter()
            .map(|a| format!("`{}`", a.name))
            .collect::<Vec<_>>()
            .join(", ")
    );
    let _ = writeln!(
        s,
        "- objective `{}` ({}, minimised) {}, {}",
        c.objective.name(),
        c.objective.unit(),
        c.trials_text(),
        c.basis_text()
    );
    let _ = writeln!(
        s,
        "- **stopped: {}** after {} rounds; arm-steps spent: {}{}",
        d.race.stop.text(),
        d.race.rounds.len(),
        d.race.arm_steps,
        d.budget.map_or(String::new(), |b| format!(
            " of a budget of {b} (planned, without divergence)"
        ))
    );
    if let Some(t) = (d.race.rounds.last()).and_then(|r| tie_note_of(d, r)) {
        let _ = writeln!(s, "- **note: {t}**");
    }
    let _ = writeln!(s, "\n## Rounds\n");
    let _ = writeln!(s, "Every candidate of a round ran on the same arms (sample indices 0..n: common random numbers), as one engine batch. Rule: {}.\n", best_json(d)["rule"].as_str().unwrap_or_default());
    let _ = writeln!(s, "| round | arms | candidates | leader | objective | 95% interval | dropped (worse) | dropped (halving) | arm-steps |");
    let _ = writeln!(s, "|---:|---:|---:|---:|---:|---:|---:|---:|---:|");
    for r in &d.race.rounds {
        let _ = writeln!(
            s,
            "| {} | {} | {} | #{} | {} | {} | {} | {} | {} |",
            r.round + 1,
            r.arms.end,
            r.ranked.len(),
            r.leader(),
            val_text(r.values[0]),
            iv_text(r.verdicts[0].interval.as_ref()),
            r.dropped_worse.len(),
            r.dropped_halving.len(),
            r.arm_steps
        );
    }
    let _ = writeln!(s, "\n## Best and survivors\n");
    let _ = writeln!(
        s,
        "| candidate | params | arms | objective | 95% interval | p (worse than best) |"
    );
    let _ = writeln!(s, "|---:|---|---:|---:|---:|---:|");
    if let Some(last) = d.race.rounds.last() {
        for (pos, &cand) in last.ranked.iter().enumerate() {
            if !last.survivors.contains(&cand) {
                continue;
            }
            let _ = writeln!(
                s,
                "| #{cand}{} | {} | {} | {} | {} | {} |",
                if cand == d.race.best() { " (best)" } else { "" },
                grid::point_label(d.axes, &point_values(d.axes, cand)),
                last.arms.end,
                val_text(last.values[pos]),
                iv_text(last.verdicts[pos].interval.as_ref()),
                last.verdicts[pos].p_value.map_or("–".into(), plot::fmt_num)
            );
        }
    }
    let _ = writeln!(s, "\nIntervals and the paired test: {}.\n\nEvery candidate: candidates.csv; every round: rounds.csv and rounds/NN/ (its committed chunks).\n", verdict::method_text(c));
    let _ = writeln!(s, "## Plots\n");
    for f in figs {
        let _ = writeln!(s, "![{}]({})\n\n{}\n", f.file, f.file, f.caption);
    }
    s
}

fn iv_text(i: Option<&Interval>) -> String {
    match i {
        Some(i) => format!("[{}, {}]", num_text(i.lo), num_text(i.hi)),
        None => "n/a".into(),
    }
}

fn val_text(v: Option<f64>) -> String {
    v.filter(|x| !x.is_nan()).map_or("–".into(), num_text)
}

fn num_text(v: f64) -> String {
    if v == f64::INFINITY {
        "∞".into()
    } else {
        plot::fmt_num(v)
    }
}
