//! The lane engine, `--backend cpu`: the f64 reference physics run on several arms at once
//! in SIMD lanes ([`F64s`]), blocks of arms in parallel with rayon.
//!
//! Each rayon task takes a block of `N` arms, gathers their setups and inputs lane by lane and
//! runs [`rollout_lanes`] over the block's trials. The desired trajectory is tabulated once per
//! batch when every arm follows the same one (a Monte Carlo run, `bench`): one f64 table that
//! all blocks read and broadcast to their lanes ([`Broadcast`]); else (a sweep over the
//! trajectory) once per block, in lanes. Until 15 Dec 2026 it was tabulated per arm in scalar
//! code and gathered into lanes: about 35 % of the bench's time in a perf profile.
//!
//! The instruction set is chosen at run time (pulp's safe target-feature dispatch, as the crate
//! forbids `unsafe`): AVX-512 with `N = 8` (one 8-lane vector per operation; with the shared
//! trajectory table, two vectors per operation (`N = 16`) spilled registers and ran at 0.76× of
//! `N = 8` in three interleaved bench pairs, 15 Dec 2026 afternoon; 24 and 32 were slower
//! still), else AVX2 with `N = 8` (two 4-lane vectors; FMA is available there but never used for
//! contraction, so results do not change), else baseline x86-64 with `N = 4`. A block's last
//! lanes, when the jobs do not fill it, repeat its first arm and are dropped.
//!
//! Lane `i` computes bit for bit what [`CpuEngine`](super::cpu::CpuEngine) (now
//! `--backend cpu-scalar`, the readable reference) computes for that arm: same operations in
//! the same order (`physics/lanes.rs`); tests/it/lanes.rs compares the two on every metric, for
//! several block fills.

use std::marker::PhantomData;

use nalgebra::{Vector2, Vector4};
use rayon::prelude::*;

use super::{ArmOutcomes, Engine, EngineKind};
use crate::engine::cpu::Scratch;
use crate::engine::learn::Learner;
use crate::engine::progress::Progress;
use crate::physics::lanes::{Broadcast, F64s};
use crate::physics::model::ArmParams;
use crate::physics::real::{Mask, Real};
use crate::physics::rollout::{
    desired_table, rollout_lanes, trial_outcome, ArmSetup, LaneEnd, SimParams, TrialInput,
    TrialOutcome,
};
use crate::physics::trajectory::{desired, DesiredAt, Disturbance, Trajectory};
use crate::setup::plan::ArmJob;

/// The instruction set the lane engine runs on.
#[derive(Clone, Copy, Debug)]
pub enum Isa {
    /// AVX-512 (x86-64-v4): blocks of 8 arms, one vector.
    #[cfg(target_arch = "x86_64")]
    Avx512(pulp::x86::V4),
    /// AVX2 + FMA (x86-64-v3): blocks of 8 arms, 4 per vector.
    #[cfg(target_arch = "x86_64")]
    Avx2(pulp::x86::V3),
    /// Baseline x86-64 (or another architecture): blocks of 4 arms.
    Portable,
}

impl Isa {
    /// The best the CPU offers.
    pub fn detect() -> Isa {
        #[cfg(target_arch = "x86_64")]
        {
            if let Some(s) = pulp::x86::V4::try_new() {
                return Isa::Avx512(s);
            }
            if let Some(s) = pulp::x86::V3::try_new() {
                return Isa::Avx2(s);
            }
        }
        Isa::Portable
    }

    /// Arms per block.
    pub fn lanes(self) -> usize {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512(_) => 8,
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(_) => 8,
            Isa::Portable => 4,
        }
    }

    /// Its name in `describe()` and in `bench`.
    pub fn name(self) -> &'static str {
        match self {
            #[cfg(target_arch = "x86_64")]
            Isa::Avx512(_) => "AVX-512",
            #[cfg(target_arch = "x86_64")]
            Isa::Avx2(_) => "AVX2",
            Isa::Portable => "portable",
        }
    }
}

/// The lane-parallel f64 CPU engine.
#[derive(Clone, Copy, Debug)]
pub struct LaneEngine {
    isa: Isa,
}

impl Default for LaneEngine {
    fn default() -> Self {
        LaneEngine { isa: Isa::detect() }
    }
}

impl LaneEngine {
    /// The engine on the portable path whatever the CPU (for tests of the fallback).
    pub fn portable() -> Self {
        LaneEngine { isa: Isa::Portable }
    }

    /// The engine on the AVX2 path, if the CPU has it (for tests: AVX-512 is preferred).
    pub fn avx2() -> Option<Self> {
        #[cfg(target_arch = "x86_64")]
        return pulp::x86::V3::try_new().map(|s| LaneEngine { isa: Isa::Avx2(s) });
        #[cfg(not(target_arch = "x86_64"))]
        None
    }

    /// The instruction set it runs on.
    pub fn isa(&self) -> Isa {
        self.isa
    }
}

impl Engine for LaneEngine {
    fn backend(&self) -> EngineKind {
        EngineKind::Cpu
    }

    fn describe(&self) -> String {
        format!(
            "CPU lane engine (f64, {}, {} arms per block, {} threads)",
            self.isa.name(),
            self.isa.lanes(),
            rayon::current_num_threads()
        )
    }

    fn run_batch(
        &mut self,
        sim: &SimParams,
        jobs: &[ArmJob],
        progress: &Progress,
    ) -> anyhow::Result<Vec<ArmOutcomes>> {
        let shared = shared_table(sim, jobs);
        let shared = shared.as_deref();
        let learner = Learner::new(sim, jobs);
        let ctx = Ctx {
            sim,
            progress,
            shared,
            learner: learner.as_ref(),
        };
        // One compiled block function per sink: a classical law's recording of the error is a
        // second copy of the inlined rollout, kept out of the function that runs without it (in
        // one function, LLVM's optimisation of the four copies took over 20 minutes).
        let blocks = match ctx.learner {
            Some(_) => blocks::<Learn>(self.isa, ctx, jobs),
            None => blocks::<NoLearn>(self.isa, ctx, jobs),
        };
        Ok(blocks.into_iter().flatten().collect())
    }
}

/// Every block of `jobs`, on `isa`, with the sink `M`.
fn blocks<M: Mode>(isa: Isa, ctx: Ctx<'_>, jobs: &[ArmJob]) -> Vec<Vec<ArmOutcomes>> {
    match isa {
        #[cfg(target_arch = "x86_64")]
        Isa::Avx512(simd) => jobs
            .par_chunks(8)
            .map_init(Default::default, |st, b| {
                pulp::Simd::vectorize(simd, Block::<8, M>(ctx, b, st, PhantomData))
            })
            .collect(),
        #[cfg(target_arch = "x86_64")]
        Isa::Avx2(simd) => jobs
            .par_chunks(8)
            .map_init(Default::default, |st, b| {
                pulp::Simd::vectorize(simd, Block::<8, M>(ctx, b, st, PhantomData))
            })
            .collect(),
        Isa::Portable => jobs
            .par_chunks(4)
            .map_init(Default::default, |st, b| run_block::<4, M>(ctx, b, st))
            .collect(),
    }
}

/// Whether a block records each trial's measured error for a classical law's update: a type,
/// so that each compiled block function holds one rollout per trajectory table.
trait Mode {
    /// [`rollout_lanes`] with this mode's error sink (`errs`: S + 1 entries when recording).
    #[allow(clippy::too_many_arguments)]
    fn rollout<const N: usize, Y: DesiredAt<F64s<N>> + ?Sized>(
        sim: &SimParams,
        setup: &ArmSetup<F64s<N>>,
        input: &TrialInput<F64s<N>>,
        arms: &[u32; N],
        trial: u32,
        stored: &mut [Vector2<F64s<N>>],
        table: &Y,
        alive: <F64s<N> as Real>::Mask,
        errs: &mut [Vector2<F64s<N>>],
    ) -> LaneEnd<F64s<N>>;
}

/// No classical law: nothing recorded.
struct NoLearn;
/// A classical law: the error recorded into `errs`.
struct Learn;

impl Mode for NoLearn {
    #[inline(always)]
    fn rollout<const N: usize, Y: DesiredAt<F64s<N>> + ?Sized>(
        sim: &SimParams,
        setup: &ArmSetup<F64s<N>>,
        input: &TrialInput<F64s<N>>,
        arms: &[u32; N],
        trial: u32,
        stored: &mut [Vector2<F64s<N>>],
        table: &Y,
        alive: <F64s<N> as Real>::Mask,
        _: &mut [Vector2<F64s<N>>],
    ) -> LaneEnd<F64s<N>> {
        rollout_lanes(
            sim,
            setup,
            input,
            arms,
            trial,
            stored,
            table,
            alive,
            None,
            (),
        )
    }
}

impl Mode for Learn {
    #[inline(always)]
    fn rollout<const N: usize, Y: DesiredAt<F64s<N>> + ?Sized>(
        sim: &SimParams,
        setup: &ArmSetup<F64s<N>>,
        input: &TrialInput<F64s<N>>,
        arms: &[u32; N],
        trial: u32,
        stored: &mut [Vector2<F64s<N>>],
        table: &Y,
        alive: <F64s<N> as Real>::Mask,
        errs: &mut [Vector2<F64s<N>>],
    ) -> LaneEnd<F64s<N>> {
        rollout_lanes(
            sim, setup, input, arms, trial, stored, table, alive, None, errs,
        )
    }
}

/// A desired-trajectory table, one entry per control step (`desired_table`).
type Table<T> = [(Vector2<T>, Vector2<T>)];

/// The desired-trajectory table of the arms of `jobs` when they all follow the same trajectory
/// (bit for bit, as in a Monte Carlo run): computed once for the batch, in f64 as the scalar
/// engine computes it, and broadcast to the lanes ([`Broadcast`]). `None` when the trajectories
/// differ (a sweep over them): each block then computes its own, lane by lane.
fn shared_table(sim: &SimParams, jobs: &[ArmJob]) -> Option<Vec<(Vector2<f64>, Vector2<f64>)>> {
    let first = &jobs.first()?.setup.traj;
    let bits = |t: &Trajectory<f64>| {
        [t.amplitude, t.omega, t.phase, t.offset].map(|v| [v[0].to_bits(), v[1].to_bits()])
    };
    let b0 = bits(first);
    jobs.iter()
        .all(|j| bits(&j.setup.traj) == b0)
        .then(|| desired_table(first, sim.dt, sim.steps))
}

/// What every block of a batch shares.
#[derive(Clone, Copy)]
struct Ctx<'a> {
    sim: &'a SimParams,
    progress: &'a Progress,
    /// The batch's desired-trajectory table, when every arm follows the same one.
    shared: Option<&'a Table<f64>>,
    /// A classical law's between-trial update.
    learner: Option<&'a Learner>,
}

/// A block's buffers, reused by a rayon worker: the stored command in lanes (`v`, or a
/// classical law's `f`), a classical law's measured error in lanes (S + 1), and one lane's `f`
/// and error in scalars for its update.
#[derive(Default)]
struct Buffers<const N: usize> {
    stored: Vec<Vector2<F64s<N>>>,
    errs: Vec<Vector2<F64s<N>>>,
    lane: Scratch<f64>,
}

/// One block's work, for pulp to run inside a function compiled for its instruction set: all
/// of it is inlined there (`#[inline(always)]` down to the physics' leaves), so that the
/// compiler vectorises the lane loops with those instructions.
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
struct Block<'a, const N: usize, M>(Ctx<'a>, &'a [ArmJob], &'a mut Buffers<N>, PhantomData<M>);

impl<const N: usize, M: Mode> pulp::WithSimd for Block<'_, N, M> {
    type Output = Vec<ArmOutcomes>;

    #[inline(always)]
    fn with_simd<S: pulp::Simd>(self, _: S) -> Self::Output {
        run_block::<N, M>(self.0, self.1, self.2)
    }
}

/// Runs every trial of up to `N` arms in lanes; one outcome list per job of `block`. The
/// desired trajectory comes from `shared` (broadcast) if the batch has one, else from a table
/// of the block's own trajectories, computed here in lanes.
#[inline(always)]
fn run_block<const N: usize, M: Mode>(
    ctx: Ctx<'_>,
    block: &[ArmJob],
    bufs: &mut Buffers<N>,
) -> Vec<ArmOutcomes> {
    let job = |i: usize| &block[if i < block.len() { i } else { 0 }];
    let setup: ArmSetup<F64s<N>> = gather_setup(|i| &job(i).setup);
    match ctx.shared {
        Some(table) => run_trials::<N, M, _>(ctx, block, &setup, bufs, &Broadcast(table)),
        None => {
            let table = lane_table(ctx.sim, &setup.traj);
            run_trials::<N, M, _>(ctx, block, &setup, bufs, &table[..])
        }
    }
}

/// The trials of a block (see [`run_block`]), reading the desired trajectory from `table`.
#[inline(always)]
fn run_trials<const N: usize, M: Mode, Y: DesiredAt<F64s<N>> + ?Sized>(
    ctx: Ctx<'_>,
    block: &[ArmJob],
    setup: &ArmSetup<F64s<N>>,
    bufs: &mut Buffers<N>,
    table: &Y,
) -> Vec<ArmOutcomes> {
    let (sim, progress) = (ctx.sim, ctx.progress);
    let job = |i: usize| &block[if i < block.len() { i } else { 0 }];
    let arms: [u32; N] = std::array::from_fn(|i| job(i).sample as u32);
    let Buffers { stored, errs, lane } = bufs;
    stored.clear();
    stored.resize(sim.steps as usize, Vector2::zeros());
    errs.clear();
    if ctx.learner.is_some() {
        errs.resize(sim.steps as usize + 1, Vector2::zeros());
    }
    let trials = block[0].inputs.len();
    let mut out: Vec<ArmOutcomes> = block.iter().map(|_| Vec::with_capacity(trials)).collect();
    let mut alive = <F64s<N> as Real>::Mask::splat(true);
    // A disturbance that varies between trials (`ArmJob::dists`) replaces the setup's.
    let varying = block.iter().any(|j| !j.dists.is_empty());
    let mut trial_setup = *setup;
    // Under alignment, each lane's last start and end state, and this trial's inputs.
    let aligned = block[0].align.is_some();
    let mut prev: [Vector4<f64>; N] = std::array::from_fn(|i| job(i).inputs[0].x0);
    let mut ends = prev;
    let mut inputs: [TrialInput<f64>; N] = std::array::from_fn(|i| job(i).inputs[0]);
    for j in 0..trials {
        // A stopped study discards this batch: skip the work.
        if !alive.any() || progress.cancelled() {
            out.iter_mut().for_each(|o| o.push(TrialOutcome::Diverged));
            continue;
        }
        let input = if aligned {
            align_inputs(sim, block, j, &prev, &ends, &mut inputs);
            gather_input(|i| &inputs[i])
        } else {
            gather_input(|i| &job(i).inputs[j])
        };
        if varying {
            trial_setup.dist = gather_dist(|i| job(i).dist(j));
        }
        let end = M::rollout(
            sim,
            &trial_setup,
            &input,
            &arms,
            j as u32,
            stored,
            table,
            alive,
            &mut errs[..],
        );
        if aligned {
            (prev, ends) = (inputs.map(|i| i.x0), lane_states(&end.x_end));
        }
        let live = (0..block.len()).filter(|&i| alive.lane(i)).count() as u64;
        progress.add(live * sim.steps as u64);
        let mut next = end.alive;
        for (i, o) in out.iter_mut().enumerate() {
            let outcome = if end.alive.lane(i) {
                let e = Vector2::new(end.e_end[0].lane(i), end.e_end[1].lane(i));
                trial_outcome(&end.acc.lane(i), e, sim)
            } else {
                TrialOutcome::Diverged
            };
            // Non-finite metrics make the arm diverged, in this trial and the later ones.
            if outcome == TrialOutcome::Diverged {
                next.0[i] = 0;
            }
            o.push(outcome);
        }
        alive = next;
        if let Some(l) = ctx.learner {
            learn_lanes(l, sim, block, alive, stored, errs, lane);
        }
    }
    out
}

/// Trial `j`'s inputs of a block's lanes under alignment ([`ArmJob::aligned_input`]): each
/// lane from where its trial `j − 1` ended (`ends`), which started at `prev`. Scalar f64, as
/// the scalar engine computes them; kept out of the block's SIMD function.
#[inline(never)]
fn align_inputs<const N: usize>(
    sim: &SimParams,
    block: &[ArmJob],
    j: usize,
    prev: &[Vector4<f64>; N],
    ends: &[Vector4<f64>; N],
    inputs: &mut [TrialInput<f64>; N],
) {
    for (i, inp) in inputs.iter_mut().enumerate() {
        let job = &block[if i < block.len() { i } else { 0 }];
        *inp = job.aligned_input(sim.controller, j, &prev[i], ends[i]);
    }
}

/// Each lane's state out of the lanes.
#[inline(never)]
fn lane_states<const N: usize>(x: &Vector4<F64s<N>>) -> [Vector4<f64>; N] {
    std::array::from_fn(|i| Vector4::from_fn(|k, _| x[k].lane(i)))
}

/// A classical law's between-trial update of every live lane of a block: each lane's
/// feedforward and error taken out of the lanes, updated by the scalar f64 code the scalar
/// engine runs ([`Learner::update`]), and put back, so that lane `i` stays bit for bit what the
/// scalar engine computes for its arm.
fn learn_lanes<const N: usize>(
    learner: &Learner,
    sim: &SimParams,
    block: &[ArmJob],
    alive: <F64s<N> as Real>::Mask,
    stored: &mut [Vector2<F64s<N>>],
    errs: &[Vector2<F64s<N>>],
    (f, e): &mut Scratch<f64>,
) {
    let take = |v: &Vector2<F64s<N>>, i: usize| Vector2::new(v[0].lane(i), v[1].lane(i));
    for (i, job) in block.iter().enumerate().filter(|(i, _)| alive.lane(*i)) {
        f.clear();
        f.extend(stored.iter().map(|v| take(v, i)));
        e.clear();
        e.extend(errs.iter().map(|v| take(v, i)));
        learner.update(sim, &job.setup, f, e);
        for (s, x) in stored.iter_mut().zip(f.iter()) {
            s[0].0[i] = x[0];
            s[1].0[i] = x[1];
        }
    }
}

/// [`desired_table`] of a block's trajectories, computed in lanes (the lane `sincos` and
/// `rint` are the scalar ones bit for bit), inlined into the block's SIMD function.
#[inline(always)]
fn lane_table<const N: usize>(
    sim: &SimParams,
    traj: &Trajectory<F64s<N>>,
) -> Vec<(Vector2<F64s<N>>, Vector2<F64s<N>>)> {
    let dt = F64s::splat(sim.dt);
    let mut table = Vec::with_capacity(sim.steps as usize + 1);
    for n in 0..=sim.steps {
        table.push(desired(traj, F64s::splat(n as f64) * dt));
    }
    table
}

/// `Vector2` whose lane `i` is `f(i)`.
fn v2<T: Real>(f: impl Fn(usize) -> Vector2<T::Scalar>) -> Vector2<T> {
    Vector2::new(T::from_lanes(|i| f(i)[0]), T::from_lanes(|i| f(i)[1]))
}

/// The trial input whose lane `i` is `f(i)`.
fn gather_input<'a, T: Real<Scalar = f64>>(
    f: impl Fn(usize) -> &'a TrialInput<f64>,
) -> TrialInput<T> {
    let x0 = |c: usize| T::from_lanes(|i| f(i).x0[c]);
    TrialInput {
        x0: Vector4::new(x0(0), x0(1), x0(2), x0(3)),
        rect: v2(|i| f(i).rect),
        window: T::from_lanes(|i| f(i).window),
    }
}

/// The arm parameters whose lane `i` are `f(i)`'s.
fn gather_params<'a, T: Real<Scalar = f64>>(
    f: impl Fn(usize) -> &'a ArmParams<f64>,
) -> ArmParams<T> {
    let g = |k: fn(&ArmParams<f64>) -> f64| T::from_lanes(|i| k(f(i)));
    ArmParams {
        m1: g(|p| p.m1),
        m2: g(|p| p.m2),
        l1: g(|p| p.l1),
        l2: g(|p| p.l2),
        lc1: g(|p| p.lc1),
        lc2: g(|p| p.lc2),
        i1: g(|p| p.i1),
        i2: g(|p| p.i2),
        g: g(|p| p.g),
    }
}

/// The disturbance whose lane `i` is `f(i)`.
fn gather_dist<'a, T: Real<Scalar = f64>>(
    f: impl Fn(usize) -> &'a Disturbance<f64> + Copy,
) -> Disturbance<T> {
    Disturbance {
        constant: v2(|i| f(i).constant),
        amplitude: v2(|i| f(i).amplitude),
        omega: T::from_lanes(|i| f(i).omega),
        phase: T::from_lanes(|i| f(i).phase),
    }
}

/// The arm setup whose lane `i` is `f(i)`.
fn gather_setup<'a, T: Real<Scalar = f64>>(
    f: impl Fn(usize) -> &'a ArmSetup<f64> + Copy,
) -> ArmSetup<T> {
    let s = |k: fn(&ArmSetup<f64>) -> f64| T::from_lanes(|i| k(f(i)));
    ArmSetup {
        plant: gather_params(|i| &f(i).plant),
        nominal: gather_params(|i| &f(i).nominal),
        traj: Trajectory {
            amplitude: v2(|i| f(i).traj.amplitude),
            omega: v2(|i| f(i).traj.omega),
            phase: v2(|i| f(i).traj.phase),
            offset: v2(|i| f(i).traj.offset),
        },
        dist: gather_dist(|i| &f(i).dist),
        ua_hat: v2(|i| f(i).ua_hat),
        gamma_p: v2(|i| f(i).gamma_p),
        gamma_d: v2(|i| f(i).gamma_d),
        noise_q: s(|a| a.noise_q),
        noise_qd: s(|a| a.noise_qd),
    }
}
