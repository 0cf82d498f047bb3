//! `trace`: one arm, every control step of every trial, on the f64 CPU reference.

use nalgebra::{Vector2, Vector4};

use crate::engine::cpu::cast_input;
use crate::engine::learn::Learner;
use crate::engine::ArmRecord;
use crate::physics::rollout::{desired_table, rollout_trial, TraceRow, TrialOutcome};
use crate::setup::plan::{ArmJob, Plan};

/// One recorded sample of a trace.
#[derive(Clone, Copy, Debug)]
pub struct TraceSample {
    /// The trial, 0-based (trace.csv writes it from 1).
    pub trial: u32,
    pub row: TraceRow<f64>,
}

/// A traced arm: every sample of every trial and each trial's outcome.
#[derive(Clone, Debug)]
pub struct Trace {
    pub samples: Vec<TraceSample>,
    pub outcomes: Vec<TrialOutcome>,
}

/// Runs arm `sample` of `plan` from `states` (one per trial, +1 for reference = next),
/// recording every sample.
pub fn trace_arm(plan: &Plan, sample: u64, states: &[Vector4<f64>]) -> Trace {
    trace_job(plan, &plan.job_with_states(sample, states))
}

/// Runs `job` (an arm of `plan`) trial after trial as the f64 CPU engine does
/// (`engine::cpu::run_arm`: the same rollout, the same inputs, the arm's sample index for the
/// noise), recording every sample.
pub fn trace_job(plan: &Plan, job: &ArmJob) -> Trace {
    let mut stored = vec![Vector2::<f64>::zeros(); plan.sim.steps as usize];
    let table = desired_table(&job.setup.traj, plan.sim.dt, plan.sim.steps);
    // A classical law learns between trials, as the engines do.
    let learner = Learner::new(&plan.sim, std::slice::from_ref(job));
    let mut errs = vec![Vector2::<f64>::zeros(); plan.sim.steps as usize + 1];
    let mut samples = Vec::new();
    let mut outcomes = Vec::new();
    let mut diverged = false;
    // Under alignment: the last trial's start and end state.
    let (mut prev, mut end) = (job.inputs[0].x0, job.inputs[0].x0);
    for j in 0..job.inputs.len() {
        if diverged {
            outcomes.push(TrialOutcome::Diverged);
            continue;
        }
        let inp = job.aligned_input(plan.sim.controller, j, &prev, end);
        let input = cast_input::<f64>(&inp);
        let mut sink = |r: &TraceRow<f64>| {
            samples.push(TraceSample {
                trial: j as u32,
                row: *r,
            })
        };
        let (o, x_end) = rollout_trial(
            &plan.sim,
            &job.trial_setup(j),
            &input,
            job.sample as u32,
            j as u32,
            &mut stored,
            &table,
            Some(&mut sink),
            learner.as_ref().map(|_| &mut errs[..]),
        );
        diverged = matches!(o, TrialOutcome::Diverged);
        (prev, end) = (inp.x0, x_end);
        if let (Some(l), false) = (learner.as_ref(), diverged) {
            l.update(&plan.sim, &job.setup, &mut stored, &mut errs);
        }
        outcomes.push(o);
    }
    Trace { samples, outcomes }
}

/// The trace's outcomes as a run's record of arm `job.sample` (for a trials.csv of the trace).
pub fn trace_record(job: &ArmJob, trace: &Trace) -> ArmRecord {
    ArmRecord {
        arm: job.sample,
        x0: job.inputs.iter().map(|i| i.x0).collect(),
        outcomes: trace.outcomes.clone(),
    }
}

/// The columns of trace.csv.
pub const TRACE_COLUMNS: [&str; 21] = [
    "trial", "t", "q1", "q2", "qd1", "qd2", "yd1", "yd2", "e1", "e2", "v1", "v2", "u1", "u2",
    "qm1", "qm2", "qdm1", "qdm2", "rect1", "rect2", "window",
];

/// trace.csv as bytes, one row per sample ([`TRACE_COLUMNS`]): the trial from 1, t, the true
/// state, y_d, the true error e = y_d − q, the command v and torque u, the measured q and q̇
/// the controller saw, the rectifying term φ_j(t) R_j (inside v) and the trial's window w. v,
/// u, the measurement and the rectifying term are empty at t = T (no control step there).
pub fn trace_csv(trace: &Trace) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record(TRACE_COLUMNS)?;
    let f = |x: f64| format!("{x}");
    let pair = |v: Option<Vector2<f64>>| match v {
        Some(v) => [f(v[0]), f(v[1])],
        None => [String::new(), String::new()],
    };
    for s in &trace.samples {
        let r = &s.row;
        let mut row = vec![(s.trial + 1).to_string(), f(r.t)];
        row.extend((0..4).map(|k| f(r.x[k])));
        row.extend([f(r.yd[0]), f(r.yd[1]), f(r.e[0]), f(r.e[1])]);
        row.extend(pair(r.v));
        row.extend(pair(r.u));
        row.extend(pair(r.measured.map(|m| m.0)));
        row.extend(pair(r.measured.map(|m| m.1)));
        row.extend(pair(r.rect));
        row.push(f(r.window));
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}
