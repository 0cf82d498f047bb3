//! The CPU scalar reference engine (`--backend cpu-scalar`): every arm's trials in turn with
//! [`rollout_trial`], arms in parallel with rayon; the readable reference that the lane engine
//! ([`super::lanes`], `--backend cpu`) must match bit for bit. Generic over the float type: f64 is the reference, f32 separates
//! rounding from bugs when comparing with the GPU.

use nalgebra::Vector2;
use rayon::prelude::*;

use super::{ArmOutcomes, Engine, EngineKind};
use crate::engine::learn::Learner;
use crate::engine::progress::Progress;
use crate::physics::real::RealScalar;
use crate::physics::rollout::{desired_table, rollout_trial, SimParams, TrialInput, TrialOutcome};
use crate::setup::plan::ArmJob;

/// One worker's buffers: the stored command (one `v` or feedforward `f` per control step) and
/// the measured error of a trial (S + 1 entries, for a classical law).
pub type Scratch<T> = (Vec<Vector2<T>>, Vec<Vector2<T>>);

/// Runs all trials of one arm, reusing `scratch` for its command (reset to `v_{−1} = 0`) and,
/// with a classical law (`learner`), its error, learning between trials.
pub fn run_arm<T: RealScalar>(
    sim: &SimParams,
    job: &ArmJob,
    scratch: &mut Scratch<T>,
    learner: Option<&Learner>,
    progress: &Progress,
) -> ArmOutcomes {
    let (stored, errs) = scratch;
    stored.clear();
    stored.resize(sim.steps as usize, Vector2::zeros());
    errs.clear();
    if learner.is_some() {
        errs.resize(sim.steps as usize + 1, Vector2::zeros());
    }
    let mut setup = job.setup.cast::<T>();
    let table = desired_table(&setup.traj, sim.dt, sim.steps);
    let mut out = Vec::with_capacity(job.inputs.len());
    let mut diverged = false;
    // Under alignment: the last trial's start and end state.
    let (mut prev, mut end) = (job.inputs[0].x0, job.inputs[0].x0);
    for j in 0..job.inputs.len() {
        // A stopped study discards this batch: skip the work.
        if diverged || progress.cancelled() {
            out.push(TrialOutcome::Diverged);
            continue;
        }
        let inp = job.aligned_input(sim.controller, j, &prev, end);
        let input = cast_input::<T>(&inp);
        if !job.dists.is_empty() {
            setup = job.trial_setup(j).cast::<T>();
        }
        let (o, x_end) = rollout_trial(
            sim,
            &setup,
            &input,
            job.sample as u32,
            j as u32,
            stored,
            &table,
            None,
            learner.map(|_| &mut errs[..]),
        );
        diverged = matches!(o, TrialOutcome::Diverged);
        (prev, end) = (inp.x0, x_end.map(|v| v.to_f64()));
        if let (Some(l), false) = (learner, diverged) {
            l.update(sim, &job.setup, stored, errs);
        }
        progress.add(sim.steps as u64);
        out.push(o);
    }
    out
}

/// A trial input in another float type.
pub fn cast_input<T: RealScalar>(i: &TrialInput<f64>) -> TrialInput<T> {
    TrialInput {
        x0: i.x0.map(T::lit),
        rect: i.rect.map(T::lit),
        window: T::lit(i.window),
    }
}

/// The float type of a CPU engine.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Precision {
    F64,
    F32,
}

/// The CPU engine.
#[derive(Clone, Debug)]
pub struct CpuEngine {
    pub precision: Precision,
}

impl Default for CpuEngine {
    fn default() -> Self {
        CpuEngine {
            precision: Precision::F64,
        }
    }
}

impl CpuEngine {
    fn run_typed<T: RealScalar>(
        &self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> Vec<ArmOutcomes> {
        let learner = Learner::new(sim, jobs);
        jobs.par_iter()
            .map_init(Scratch::<T>::default, |scratch, job| {
                run_arm::<T>(sim, job, scratch, learner.as_ref(), progress)
            })
            .collect()
    }
}

impl Engine for CpuEngine {
    fn backend(&self) -> EngineKind {
        EngineKind::Cpu
    }

    fn describe(&self) -> String {
        let p = match self.precision {
            Precision::F64 => "f64",
            Precision::F32 => "f32",
        };
        format!(
            "CPU scalar reference engine ({p}, {} threads)",
            rayon::current_num_threads()
        )
    }

    fn run_batch(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> anyhow::Result<Vec<ArmOutcomes>> {
        Ok(match self.precision {
            Precision::F64 => self.run_typed::<f64>(sim, jobs, progress),
            Precision::F32 => self.run_typed::<f32>(sim, jobs, progress),
        })
    }
}
