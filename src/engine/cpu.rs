//! The CPU scalar reference engine (`--backend cpu-scalar`): every arm's trials in turn with
//! [`rollout_trial`], arms in parallel with rayon; the readable reference that the lane engine
//! ([`super::lanes`], `--backend cpu`) must match bit for bit. Generic over the float type: f64 is the reference, f32 separates
//! rounding from bugs when comparing with the GPU.

use nalgebra::Vector2;
use rayon::prelude::*;

use super::{ArmOutcomes, Engine, EngineKind};
use crate::engine::progress::Progress;
use crate::physics::real::RealScalar;
use crate::physics::rollout::{desired_table, rollout_trial, SimParams, TrialInput, TrialOutcome};
use crate::setup::plan::ArmJob;

/// Runs all trials of one arm, reusing `stored` for its command (reset to `v_{−1} = 0`).
pub fn run_arm<T: RealScalar>(
    sim: &SimParams,
    job: &ArmJob,
    stored: &mut Vec<Vector2<T>>,
    progress: &Progress,
) -> ArmOutcomes {
    stored.clear();
    stored.resize(sim.steps as usize, Vector2::zeros());
    let setup = job.setup.cast::<T>();
    let table = desired_table(&setup.traj, sim.dt, sim.steps);
    let mut out = Vec::with_capacity(job.inputs.len());
    let mut diverged = false;
    for (j, inp) in job.inputs.iter().enumerate() {
        // A stopped study discards this batch: skip the work.
        if diverged || progress.cancelled() {
            out.push(TrialOutcome::Diverged);
            continue;
        }
        let input = cast_input::<T>(inp);
        let o = rollout_trial(
            sim,
            &setup,
            &input,
            job.sample as u32,
            j as u32,
            stored,
            &table,
            None,
        );
        diverged = matches!(o, TrialOutcome::Diverged);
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
        jobs.par_iter()
            .map_init(Vec::<Vector2<T>>::new, |stored, job| {
                run_arm::<T>(sim, job, stored, progress)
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
