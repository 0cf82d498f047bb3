//! What the host does with a trial's read-back per-arm state: each arm's outcome (with the
//! segment stamps checked) and, under `init.redraw = "alignment"`, where the next trial starts.

use nalgebra::Vector4;

use super::adapter::GpuError;
use super::types::*;
use crate::engine::ArmOutcomes;
use crate::physics::rollout::{metric_finish, MetricAcc, SimParams, TrialInput, TrialOutcome};
use crate::setup::plan::ArmJob;

/// Each arm's state at the end of the trial just read back (f32, exactly as f64).
pub(super) fn end_states(states: &[GpuArmState], ends: &mut [Vector4<f64>]) {
    for (e, st) in ends.iter_mut().zip(states) {
        *e = Vector4::from_fn(|k, _| st.x[k] as f64);
    }
}

/// Trial `trial`'s inputs in place of the last trial's (`inputs`): the planned ones, or under
/// alignment each arm from where its last trial ended (`ends`, [`ArmJob::aligned_input`]).
pub(super) fn next_inputs(
    sim: &SimParams,
    jobs: &[ArmJob],
    trial: usize,
    inputs: &mut [TrialInput<f64>],
    ends: &[Vector4<f64>],
) {
    for (k, job) in jobs.iter().enumerate() {
        inputs[k] = job.aligned_input(sim.controller, trial, &inputs[k].x0, ends[k]);
    }
}

/// Appends trial `trial`'s outcome to every arm's `outcomes` from the read-back `states` (arms in
/// slot order, which is job order): every arm must carry the last segment's `stamp` (a stale
/// one means a submission did not run, and the readback is an earlier trial's); an arm that
/// diverged in an earlier trial stays diverged; one neither done nor diverged is an error.
pub(super) fn record_trial(
    states: &[GpuArmState],
    jobs: &[ArmJob],
    sim: &SimParams,
    trial: usize,
    stamp: u32,
    diverged: &mut [bool],
    outcomes: &mut [ArmOutcomes],
) -> Result<(), GpuError> {
    for (i, s) in states.iter().enumerate().take(jobs.len()) {
        if s.stamp != stamp {
            return Err(GpuError::Lost(format!(
                "arm {} of trial {trial}: the GPU's state carries segment stamp {}, not {stamp}: a submission did not run although the device reported no error",
                jobs[i].sample, s.stamp
            )));
        }
        if diverged[i] || s.status == STATUS_DIVERGED {
            diverged[i] = true;
            outcomes[i].push(TrialOutcome::Diverged);
        } else if s.status == STATUS_DONE {
            // The shader marks non-finite metrics diverged; checked again here in IEEE
            // arithmetic, as the CPU engine does (`metrics_finite`).
            let finite = [s.sup, s.sumsq, s.tail, s.end]
                .iter()
                .all(|v| v.iter().all(|c| c.is_finite()));
            if finite {
                outcomes[i].push(TrialOutcome::Done(finish(s, sim)));
            } else {
                diverged[i] = true;
                outcomes[i].push(TrialOutcome::Diverged);
            }
        } else {
            return Err(GpuError::Lost(format!(
                "arm {} of trial {trial} did not finish (status {})",
                jobs[i].sample, s.status
            )));
        }
    }
    Ok(())
}

/// The metrics of a finished trial from the read-back state (the CPU's `metric_finish`, fed
/// the shader's f32 accumulators).
pub fn finish(s: &GpuArmState, sim: &SimParams) -> crate::physics::rollout::TrialMetrics {
    let v = |a: [f32; 2]| nalgebra::Vector2::new(a[0], a[1]);
    let acc = MetricAcc::<f32> {
        sup: v(s.sup),
        sumsq: v(s.sumsq),
        tail: v(s.tail),
        last_bad: s.last_bad as i64,
    };
    metric_finish(&acc, v(s.end), sim)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn plan() -> crate::setup::plan::Plan {
        let sets = ["sim.arms=3".to_string(), "sim.t_end=0.2".to_string()];
        let (cfg, _) = crate::setup::table::load(None, "paper", &sets).unwrap();
        crate::setup::plan::Plan::new(cfg).unwrap()
    }

    fn done(stamp: u32) -> GpuArmState {
        GpuArmState {
            status: STATUS_DONE,
            stamp,
            ..Default::default()
        }
    }

    #[test]
    fn a_stale_stamp_is_an_error_not_a_result() {
        let p = plan();
        let jobs: Vec<ArmJob> = (0..3).map(|a| p.job(a)).collect();
        let mut div = vec![false; 3];
        let mut out: Vec<ArmOutcomes> = vec![Vec::new(); 3];
        let fresh = [done(7), done(7), done(7)];
        record_trial(&fresh, &jobs, &p.sim, 0, 7, &mut div, &mut out).unwrap();
        assert!(out.iter().all(|o| matches!(o[0], TrialOutcome::Done(_))));
        // Arm 1 still carries the previous trial's stamp: its submission did not run.
        let stale = [done(9), done(7), done(9)];
        let err = record_trial(&stale, &jobs, &p.sim, 1, 9, &mut div, &mut out).unwrap_err();
        assert!(err.to_string().contains("stamp 7, not 9"), "{err}");
    }

    #[test]
    fn non_finite_metrics_are_diverged() {
        let p = plan();
        let jobs: Vec<ArmJob> = (0..3).map(|a| p.job(a)).collect();
        let mut div = vec![false; 3];
        let mut out: Vec<ArmOutcomes> = vec![Vec::new(); 3];
        let mut s = [done(1), done(1), done(1)];
        s[0].sup[1] = f32::NAN;
        s[2].sumsq[0] = f32::INFINITY;
        record_trial(&s, &jobs, &p.sim, 0, 1, &mut div, &mut out).unwrap();
        assert_eq!(div, [true, false, true]);
        assert!(matches!(out[0][0], TrialOutcome::Diverged));
        assert!(matches!(out[1][0], TrialOutcome::Done(_)));
    }
}
