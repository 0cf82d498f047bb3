//! Between-trial learning of the classical ILC laws on the CPU engines (`law.kind = "pd"`,
//! `"gradient"`, `"inverse"`, `"norm-optimal"`): what a batch shares (the designed Q-filter, the
//! norm-optimal Riccati gains per distinct feedback `(Kp, Kd)`, computed once in f64) and the
//! update of one arm's feedforward from its trial's error ([`Learner::update`], O(S), the
//! functions of `physics::ilc`). The GPU engine runs the same update in `shaders/learn.wgsl`.

use nalgebra::Vector2;

use crate::physics::ilc::{
    design_q, gradient_update, inverse_update, norm_optimal_table, norm_optimal_update, pd_update,
    NoGain, QDesign,
};
use crate::physics::law::LawKind;
use crate::physics::real::RealScalar;
use crate::physics::rollout::{ArmSetup, SimParams};
use crate::setup::plan::ArmJob;

/// A norm-optimal gain table and the feedback `(Kp, Kd)` of one joint it is for (as bits).
type Table = ((u64, u64), Vec<NoGain<f64>>);

/// What the arms of a batch share for their between-trial update.
#[derive(Clone, Debug)]
pub struct Learner {
    kind: LawKind,
    q: QDesign,
    tables: Vec<Table>,
}

/// A joint's feedback gains as bits, the key of its norm-optimal table.
fn key(setup: &ArmSetup<f64>, j: usize) -> (u64, u64) {
    (setup.gamma_p[j].to_bits(), setup.gamma_d[j].to_bits())
}

impl Learner {
    /// The batch's learner; `None` for the paper's laws (they learn within the trial).
    pub fn new(sim: &SimParams, jobs: &[ArmJob]) -> Option<Learner> {
        if !sim.law.is_classical() {
            return None;
        }
        let l = &sim.learning;
        let q = design_q(l.q_filter, l.q_order, l.q_cutoff, sim.dt, sim.steps)
            .expect("the Q-filter was validated with the plan");
        let mut tables: Vec<Table> = Vec::new();
        if sim.law == LawKind::NormOptimal {
            for job in jobs {
                for j in 0..2 {
                    let k = key(&job.setup, j);
                    if !tables.iter().any(|(t, _)| *t == k) {
                        let (kp, kd) = (job.setup.gamma_p[j], job.setup.gamma_d[j]);
                        let t = norm_optimal_table(kp, kd, sim.dt, l.w, l.rho, sim.steps);
                        tables.push((k, t));
                    }
                }
            }
        }
        Some(Learner {
            kind: sim.law,
            q,
            tables,
        })
    }

    /// The norm-optimal table of joint `j` of an arm.
    fn table(&self, setup: &ArmSetup<f64>, j: usize) -> &[NoGain<f64>] {
        let k = key(setup, j);
        let (_, t) = self
            .tables
            .iter()
            .find(|(t, _)| *t == k)
            .expect("a table for every arm of the batch");
        t
    }

    /// Learns `f_{j+1}` in place in `f` (S entries) from trial j's measured error `e`
    /// (S + 1 entries; overwritten as scratch) for the arm of `setup` (f64: its feedback
    /// gains).
    pub fn update<T: RealScalar>(
        &self,
        sim: &SimParams,
        setup: &ArmSetup<f64>,
        f: &mut [Vector2<T>],
        e: &mut [Vector2<T>],
    ) {
        let l = &sim.learning;
        let v2 = |v: [f64; 2]| Vector2::new(T::lit(v[0]), T::lit(v[1]));
        let kp = setup.gamma_p.map(T::lit);
        let kd = setup.gamma_d.map(T::lit);
        let dt = T::lit(sim.dt);
        match self.kind {
            LawKind::Pd => pd_update(f, e, v2(l.lp), v2(l.ld), T::lit(l.forget), dt, &self.q),
            LawKind::Gradient => gradient_update(f, e, T::lit(l.gradient_step), kp, kd, dt),
            LawKind::Inverse => inverse_update(f, e, T::lit(l.inverse_gain), kp, kd, dt, &self.q),
            LawKind::NormOptimal => {
                let cast = |t: &[NoGain<f64>]| t.iter().map(|g| g.cast::<T>()).collect::<Vec<_>>();
                let (t0, t1) = (cast(self.table(setup, 0)), cast(self.table(setup, 1)));
                norm_optimal_update(f, e, [&t0, &t1]);
            }
            LawKind::Current | LawKind::Previous => unreachable!("not a classical law"),
        }
    }
}

impl Learner {
    /// The designed Q-filter of the batch.
    pub fn q(&self) -> &QDesign {
        &self.q
    }

    /// The norm-optimal tables of `jobs` as the GPU engine lays them out: one index per job
    /// into a list of (joint 1, joint 2) table pairs, and the pairs' tables in order, joint 1's
    /// then joint 2's (`learn.wgsl`). Empty for the other laws.
    pub fn table_pairs<'a>(&'a self, jobs: &[ArmJob]) -> (Vec<u32>, Vec<&'a [NoGain<f64>]>) {
        if self.kind != LawKind::NormOptimal {
            return (vec![0; jobs.len()], Vec::new());
        }
        let mut pairs: Vec<[(u64, u64); 2]> = Vec::new();
        let mut index = Vec::with_capacity(jobs.len());
        for job in jobs {
            let k = [key(&job.setup, 0), key(&job.setup, 1)];
            let i = match pairs.iter().position(|p| *p == k) {
                Some(i) => i,
                None => {
                    pairs.push(k);
                    pairs.len() - 1
                }
            };
            index.push(i as u32);
        }
        let find = |k: (u64, u64)| {
            let (_, t) = self.tables.iter().find(|(t, _)| *t == k).expect("a table");
            &t[..]
        };
        let tables = pairs
            .iter()
            .flat_map(|p| [find(p[0]), find(p[1])])
            .collect();
        (index, tables)
    }
}
