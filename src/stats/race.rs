//! The race of `ilcsweep tune`: rounds of successive halving with common random numbers and
//! the elimination rule (docs/tune.md).
//!
//! **Schedule.** Round `r` (from 0) adds the `n0·2^r` arms `n0·(2^r − 1) .. n0·(2^(r+1) − 1)`
//! of the sample index to every candidate still in the race, so a candidate in round `r` rests
//! on arms `0 .. n0·(2^(r+1) − 1)` and every candidate of a round sees the same arms (common
//! random numbers): [`Schedule`].
//!
//! **Rule.** After each round every candidate still in the race rests on the same arms. They
//! are ranked as a sweep ranks its points (`ranking::rank`); the first is the leader. A
//! candidate is dropped as **worse** when a sweep would call it distinguishably worse than its
//! best ([`crate::stats::verdict`], with m candidates): infeasible while the leader is feasible,
//! objective +∞ while the leader's is finite, its interval wholly above the leader's, or the
//! paired test on those arms at one-sided p ≤ 2.5%/(m − 1). Of the others, the best half (rounded
//! up) go on (**halving**). The race stops when one candidate is left, when the next round does
//! not fit the budget of arm-steps, or after the last round allowed.

use std::ops::Range;

use crate::stats::convergence::PointStats;
use crate::stats::interval;
use crate::stats::objective::Criterion;
use crate::stats::ranking;
use crate::stats::state::PointState;
use crate::stats::verdict::{Inference, Judge};

/// The successive-halving schedule: round `r` adds `n0·2^r` arms, so a survivor of round `r`
/// rests on `n0·(2^(r+1) − 1)`; about half the candidates survive a round.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Schedule {
    pub n0: u64,
}

impl Schedule {
    /// The arms (sample indices) round `r` adds: `first .. end`.
    pub fn arms(&self, r: usize) -> std::ops::Range<u64> {
        let end = |r: usize| self.n0 * ((1u64 << r.min(40)) * 2 - 1);
        let start = if r == 0 { 0 } else { end(r - 1) };
        start..end(r)
    }

    /// How many candidates a round of `alive` keeps at most: half, rounded up, at least one.
    pub fn keep(alive: usize) -> usize {
        alive.div_ceil(2).max(1)
    }
}

/// What one round did.
#[derive(Clone, Debug, PartialEq)]
pub struct Round {
    /// From 0.
    pub round: usize,
    /// The arms (sample indices) this round added; every candidate rests on `0..arms.end`.
    pub arms: Range<u64>,
    /// The candidates that ran, best first.
    pub ranked: Vec<usize>,
    /// Per candidate of `ranked`: its objective over `0..arms.end`, and its 95% interval, the
    /// paired test's p-value of "worse than the leader" and why it is worse, if it is
    /// ([`crate::stats::verdict`]).
    pub values: Vec<Option<f64>>,
    pub verdicts: Vec<Inference>,
    pub dropped_worse: Vec<usize>,
    pub dropped_halving: Vec<usize>,
    /// The candidates that go on, best first.
    pub survivors: Vec<usize>,
    /// Arm-steps the engine simulated in this round.
    pub arm_steps: u64,
}

impl Round {
    pub fn leader(&self) -> usize {
        self.ranked[0]
    }
}

/// Why the race stopped.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    OneLeft,
    Budget,
    MaxRounds,
}

impl Stop {
    pub fn text(self) -> &'static str {
        match self {
            Stop::OneLeft => "one candidate left",
            Stop::Budget => "budget spent (the next round does not fit)",
            Stop::MaxRounds => "the last round allowed (--max-rounds) ran",
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Stop::OneLeft => "one-left",
            Stop::Budget => "budget",
            Stop::MaxRounds => "max-rounds",
        }
    }
}

/// A finished race.
pub struct Race {
    pub rounds: Vec<Round>,
    pub stop: Stop,
    /// Every candidate's merged state over the arms it ran (`None`: never ran).
    pub states: Vec<Option<PointState>>,
    /// Arm-steps the engine simulated (a diverged arm's skipped trials not counted).
    pub arm_steps: u64,
    /// Arm-steps the rounds planned (arms × trials × steps): what the budget counts.
    pub planned: u64,
}

impl Race {
    /// The last round's leader: the tuned candidate.
    pub fn best(&self) -> usize {
        self.rounds.last().map_or(0, Round::leader)
    }

    /// The last round a candidate ran in (0-based), if any.
    pub fn reached(&self, cand: usize) -> Option<usize> {
        self.rounds.iter().rposition(|r| r.ranked.contains(&cand))
    }
}

/// What a race needs to know.
pub struct RaceSpec<'a> {
    pub criterion: &'a Criterion,
    pub candidates: usize,
    pub schedule: Schedule,
    /// The most arm-steps the rounds may plan in all (`None`: no limit).
    pub budget: Option<u64>,
    /// Planned arm-steps of one arm of a candidate (trials × steps).
    pub arm_cost: &'a dyn Fn(usize) -> u64,
    pub max_rounds: usize,
    /// (ρ of eq. 16, with the U-model's B) of a candidate, for its statistics.
    pub rho: &'a dyn Fn(usize) -> (f64, f64),
}

/// The planned arm-steps of round `r` for `alive`.
pub fn round_cost(spec: &RaceSpec, r: usize, alive: &[usize]) -> u64 {
    let n = spec.schedule.arms(r);
    alive
        .iter()
        .map(|&c| (spec.arm_cost)(c) * (n.end - n.start))
        .sum()
}

/// Runs the race: `run(round, alive, arms)` simulates the arms `arms` of every candidate in
/// `alive` (as one batch) and returns their states (in `alive`'s order) and the arm-steps spent.
pub fn race<F>(spec: &RaceSpec, mut run: F) -> anyhow::Result<Race>
where
    F: FnMut(usize, &[usize], Range<u64>) -> anyhow::Result<(Vec<PointState>, u64)>,
{
    let mut alive: Vec<usize> = (0..spec.candidates).collect();
    let mut states: Vec<Option<PointState>> = vec![None; spec.candidates];
    let mut rounds = Vec::new();
    let (mut planned, mut spent) = (0u64, 0u64);
    let stop = loop {
        let r = rounds.len();
        if r >= spec.max_rounds {
            break Stop::MaxRounds;
        }
        let cost = round_cost(spec, r, &alive);
        if spec.budget.is_some_and(|b| planned + cost > b) {
            break Stop::Budget;
        }
        planned += cost;
        let arms = spec.schedule.arms(r);
        let (new, steps) = run(r, &alive, arms.clone())?;
        spent += steps;
        for (&c, s) in alive.iter().zip(new) {
            match &mut states[c] {
                Some(old) => old.merge(&s),
                slot => *slot = Some(s),
            }
        }
        let round = eliminate(spec, r, arms, &alive, &states, steps);
        alive = round.survivors.clone();
        rounds.push(round);
        if alive.len() <= 1 {
            break Stop::OneLeft;
        }
    };
    Ok(Race {
        rounds,
        stop,
        states,
        arm_steps: spent,
        planned,
    })
}

/// Ranks the candidates of a round and applies the rule of the module's documentation.
fn eliminate(
    spec: &RaceSpec,
    r: usize,
    arms: Range<u64>,
    alive: &[usize],
    states: &[Option<PointState>],
    arm_steps: u64,
) -> Round {
    let c = spec.criterion;
    let st = |i: usize| states[i].as_ref().expect("a candidate that ran");
    let stats: Vec<PointStats> = alive.iter().map(|&i| st(i).finish((spec.rho)(i))).collect();
    let order = ranking::rank(c, &stats);
    let ranked: Vec<usize> = order.iter().map(|&k| alive[k]).collect();
    let rows: Vec<Option<Vec<_>>> = ranked.iter().map(|&i| st(i).arm_rows()).collect();
    let interval_of = |pos: usize| {
        let ps = &stats[order[pos]];
        let counts: Vec<(usize, usize)> = ps.trials.iter().map(|t| (t.diverged, t.arms)).collect();
        interval::interval(c, &counts, rows[pos].as_deref(), ps.trials.len())
    };
    let judge = Judge::new(
        c,
        &stats[order[0]],
        rows[0].clone(),
        interval_of(0),
        ranked.len(),
    );
    let mut values = Vec::new();
    let mut verdicts = Vec::new();
    let (mut dropped_worse, mut rest) = (Vec::new(), Vec::new());
    for (pos, &cand) in ranked.iter().enumerate() {
        let ps = &stats[order[pos]];
        values.push(c.value(ps));
        let v = if pos == 0 {
            judge.best()
        } else {
            judge.judge(ps, rows[pos].as_deref(), &|| interval_of(pos), true)
        };
        if v.worse_by.is_some() {
            dropped_worse.push(cand);
        } else {
            rest.push(cand);
        }
        verdicts.push(v);
    }
    let keep = Schedule::keep(alive.len());
    let dropped_halving = rest.split_off(keep.min(rest.len()));
    Round {
        round: r,
        arms,
        ranked,
        values,
        verdicts,
        dropped_worse,
        dropped_halving,
        survivors: rest,
        arm_steps,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::engine::ArmRecord;
    use crate::physics::rollout::{TrialMetrics, TrialOutcome};
    use crate::stats::objective::{Objective, Over};
    use crate::stats::state::StatsMode;
    use nalgebra::Vector4;
    use rand::{Rng, SeedableRng};

    /// A synthetic objective: candidate `c`'s t* on arm `a` is `1 + (c − 11)²/100` plus the
    /// arm's noise (the same for every candidate: common random numbers) plus the candidate's
    /// own on that arm. The optimum is candidate 11.
    fn synthetic(cands: &[usize], arms: Range<u64>) -> Vec<PointState> {
        cands
            .iter()
            .map(|&c| {
                let mut s = PointState::new(1, StatsMode::Exact);
                for a in arms.clone() {
                    let mut arm_rng = rand_chacha::ChaCha8Rng::seed_from_u64(a);
                    let mut own = rand_chacha::ChaCha8Rng::seed_from_u64(a * 1000 + c as u64);
                    let d = c as f64 - 11.0;
                    let t = 1.0
                        + d * d / 100.0
                        + arm_rng.random_range(0.0..0.5)
                        + own.random_range(0.0..0.3);
                    let rec = ArmRecord {
                        arm: a,
                        x0: vec![Vector4::zeros()],
                        outcomes: vec![TrialOutcome::Done(TrialMetrics {
                            t_track: t,
                            ..Default::default()
                        })],
                    };
                    s.add(&rec, 1.0, 0.1);
                }
                s
            })
            .collect()
    }

    fn spec<'a>(c: &'a Criterion, budget: Option<u64>) -> RaceSpec<'a> {
        RaceSpec {
            criterion: c,
            candidates: 32,
            schedule: Schedule { n0: 4 },
            budget,
            arm_cost: &|_| 10,
            max_rounds: 20,
            rho: &|_| (0.0, 0.0),
        }
    }

    fn crit() -> Criterion {
        Criterion {
            objective: Objective::parse("p50-t-track").unwrap(),
            trial: None,
            over: Over::Single,
            max_diverged: None,
        }
    }

    #[test]
    fn the_race_finds_the_known_optimum() {
        let c = crit();
        let mut calls = Vec::new();
        let race = race(&spec(&c, None), |r, alive, arms| {
            calls.push((r, alive.len(), arms.clone()));
            let s = synthetic(alive, arms.clone());
            Ok((s, alive.len() as u64 * (arms.end - arms.start) * 10))
        })
        .unwrap();
        assert_eq!(race.stop, Stop::OneLeft);
        // The optimum or a neighbour (true objective within 0.04 of the optimum's, where the
        // candidates span 4.0 and one arm's own noise 0.3).
        assert!(race.best().abs_diff(11) <= 2, "{}", race.best());
        // Every round ran its candidates on the arms after the last round's, all at once.
        assert_eq!(calls[0], (0, 32, 0..4));
        assert_eq!(calls[1].2, 4..12);
        for w in race.rounds.windows(2) {
            // The next round runs exactly this round's survivors, at most half of them.
            let mut next = w[1].ranked.clone();
            let mut surv = w[0].survivors.clone();
            next.sort();
            surv.sort();
            assert_eq!(next, surv);
            assert!(surv.len() <= Schedule::keep(w[0].ranked.len()));
        }
        let spent: u64 = race.rounds.iter().map(|r| r.arm_steps).sum();
        assert_eq!(spent, race.arm_steps);
    }

    #[test]
    fn the_budget_stops_the_race() {
        let c = crit();
        // Round 0 costs 32 × 4 × 10 = 1,280, round 1 16 × 8 × 10 = 1,280, round 2 at most
        // 8 × 16 × 10 = 1,280: a budget of 3,000 allows two rounds.
        let race = race(&spec(&c, Some(3000)), |_, alive, arms| {
            Ok((synthetic(alive, arms), 0))
        })
        .unwrap();
        assert_eq!(race.stop, Stop::Budget);
        assert_eq!(race.rounds.len(), 2);
        // Four arms never tell candidates apart: round 0 only halves.
        assert!(race.rounds[0].dropped_worse.is_empty());
        assert_eq!(race.rounds[0].survivors.len(), 16);
        // On 12 arms a candidate far from the optimum is worse, and the optimum is still in.
        let r1 = &race.rounds[1];
        assert!(!r1.dropped_worse.is_empty());
        assert!(r1.survivors.contains(&11), "{:?}", r1.survivors);
    }

    #[test]
    fn rounds_add_arms() {
        let s = Schedule { n0: 4 };
        assert_eq!(s.arms(0), 0..4);
        assert_eq!(s.arms(1), 4..12);
        assert_eq!(s.arms(2), 12..28);
        assert_eq!(Schedule::keep(9), 5);
        assert_eq!(Schedule::keep(1), 1);
    }
}
