//! `trace`: one arm, every control step of every trial, on the f64 CPU reference.

use nalgebra::{Vector2, Vector4};

use crate::engine::cpu::cast_input;
use crate::physics::rollout::{desired_table, rollout_trial, TraceRow, TrialOutcome};
use crate::setup::plan::Plan;

/// One recorded sample of a trace.
#[derive(Clone, Copy, Debug)]
pub struct TraceSample {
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
    let job = plan.job_with_states(sample, states);
    let mut stored = vec![Vector2::<f64>::zeros(); plan.sim.steps as usize];
    let table = desired_table(&job.setup.traj, plan.sim.dt, plan.sim.steps);
    let mut samples = Vec::new();
    let mut outcomes = Vec::new();
    let mut diverged = false;
    for (j, inp) in job.inputs.iter().enumerate() {
        if diverged {
            outcomes.push(TrialOutcome::Diverged);
            continue;
        }
        let input = cast_input::<f64>(inp);
        let mut sink = |r: &TraceRow<f64>| {
            samples.push(TraceSample {
                trial: j as u32,
                row: *r,
            })
        };
        let o = rollout_trial(
            &plan.sim,
            &job.setup,
            &input,
            sample as u32,
            j as u32,
            &mut stored,
            &table,
            Some(&mut sink),
        );
        diverged = matches!(o, TrialOutcome::Diverged);
        outcomes.push(o);
    }
    Trace { samples, outcomes }
}

/// trace.csv as bytes: `trial,t,q1,q2,qd1,qd2,yd1,yd2,e1,e2,v1,v2,u1,u2` (v and u empty at t = T).
pub fn trace_csv(trace: &Trace) -> anyhow::Result<Vec<u8>> {
    let mut w = csv::Writer::from_writer(Vec::new());
    w.write_record([
        "trial", "t", "q1", "q2", "qd1", "qd2", "yd1", "yd2", "e1", "e2", "v1", "v2", "u1", "u2",
    ])?;
    let f = |x: f64| format!("{x}");
    for s in &trace.samples {
        let r = &s.row;
        let mut row = vec![s.trial.to_string(), f(r.t)];
        row.extend((0..4).map(|k| f(r.x[k])));
        row.extend([f(r.yd[0]), f(r.yd[1]), f(r.e[0]), f(r.e[1])]);
        for v in [r.v, r.u] {
            match v {
                Some(v) => row.extend([f(v[0]), f(v[1])]),
                None => row.extend([String::new(), String::new()]),
            }
        }
        w.write_record(&row)?;
    }
    Ok(w.into_inner()?)
}
