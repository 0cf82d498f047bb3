//! The structs and constants the host shares with the WGSL (`shaders/common.wgsl`): every one is
//! `#[repr(C)]` + `bytemuck::Pod`, laid out to match WGSL's alignment rules (only `f32`/`u32`
//! scalars, `vec2<f32>` at multiples of 8 bytes and `vec4<f32>` at multiples of 16). Keep in sync
//! with `shaders/common.wgsl`; the size assertions at the bottom catch a field added on one side.

use bytemuck::{Pod, Zeroable};

use crate::physics::model::ArmParams;
use crate::physics::rollout::{ArmSetup, SimParams, TrialInput};

/// Invocations per workgroup (keep in sync with `WORKGROUP_SIZE` in `shaders/common.wgsl`).
pub const WORKGROUP_SIZE: u32 = 64;
/// Arm status codes (keep in sync with `STATUS_*` in `shaders/common.wgsl`).
pub const STATUS_RUNNING: u32 = 0;
pub const STATUS_DONE: u32 = 1;
pub const STATUS_DIVERGED: u32 = 2;

fn v2(v: nalgebra::Vector2<f64>) -> [f32; 2] {
    [v[0] as f32, v[1] as f32]
}

/// `ArmParams` in f32 (keep in sync with `ArmParams` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuArmParams {
    pub m1: f32,
    pub m2: f32,
    pub l1: f32,
    pub l2: f32,
    pub lc1: f32,
    pub lc2: f32,
    pub i1: f32,
    pub i2: f32,
    pub g: f32,
}

impl From<&ArmParams<f64>> for GpuArmParams {
    fn from(p: &ArmParams<f64>) -> Self {
        let p = p.cast::<f32>();
        GpuArmParams {
            m1: p.m1,
            m2: p.m2,
            l1: p.l1,
            l2: p.l2,
            lc1: p.lc1,
            lc2: p.lc2,
            i1: p.i1,
            i2: p.i2,
            g: p.g,
        }
    }
}

/// `Trajectory` in f32 (keep in sync with `Trajectory` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuTrajectory {
    pub amplitude: [f32; 2],
    pub omega: [f32; 2],
    pub phase: [f32; 2],
    pub offset: [f32; 2],
}

/// `Disturbance` in f32 (keep in sync with `Disturbance` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuDisturbance {
    pub constant: [f32; 2],
    pub amplitude: [f32; 2],
    pub omega: f32,
    pub phase: f32,
}

/// One arm's setup and global index (keep in sync with `ArmSetup` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuArmSetup {
    pub traj: GpuTrajectory,
    pub dist: GpuDisturbance,
    pub ua_hat: [f32; 2],
    pub gamma_p: [f32; 2],
    pub gamma_d: [f32; 2],
    pub noise_q: f32,
    pub noise_qd: f32,
    /// The arm's sample index (the stream of its measurement noise).
    pub sample: u32,
    /// The arm's pair of norm-optimal gain tables (`learn.wgsl`; 0 for the other laws).
    pub learn_table: u32,
    pub plant: GpuArmParams,
    pub nominal: GpuArmParams,
}

impl GpuArmSetup {
    pub fn new(s: &ArmSetup<f64>, sample: u64) -> Self {
        GpuArmSetup {
            traj: GpuTrajectory {
                amplitude: v2(s.traj.amplitude),
                omega: v2(s.traj.omega),
                phase: v2(s.traj.phase),
                offset: v2(s.traj.offset),
            },
            dist: GpuDisturbance {
                constant: v2(s.dist.constant),
                amplitude: v2(s.dist.amplitude),
                omega: s.dist.omega as f32,
                phase: s.dist.phase as f32,
            },
            ua_hat: v2(s.ua_hat),
            gamma_p: v2(s.gamma_p),
            gamma_d: v2(s.gamma_d),
            noise_q: s.noise_q as f32,
            noise_qd: s.noise_qd as f32,
            sample: sample as u32,
            learn_table: 0,
            plant: (&s.plant).into(),
            nominal: (&s.nominal).into(),
        }
    }
}

/// One trial's input (keep in sync with `TrialInput` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuTrialInput {
    pub x0: [f32; 4],
    pub rect: [f32; 2],
    pub window: f32,
    pub _pad: u32,
}

impl From<&TrialInput<f64>> for GpuTrialInput {
    fn from(i: &TrialInput<f64>) -> Self {
        GpuTrialInput {
            x0: [
                i.x0[0] as f32,
                i.x0[1] as f32,
                i.x0[2] as f32,
                i.x0[3] as f32,
            ],
            rect: v2(i.rect),
            window: i.window as f32,
            _pad: 0,
        }
    }
}

/// Per-arm state kept on the GPU between segments and trials, and read back after each trial
/// (keep in sync with `ArmState` in `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct GpuArmState {
    pub x: [f32; 4],
    pub sup: [f32; 2],
    pub sumsq: [f32; 2],
    pub tail: [f32; 2],
    /// |e(T)| per joint.
    pub end: [f32; 2],
    pub last_bad: i32,
    pub status: u32,
    /// The stamp of the last segment that ran on this arm ([`GpuSegment::stamp`]).
    pub stamp: u32,
    pub _pad1: u32,
}

/// `SimParams` in f32 (keep in sync with `Sim` in `shaders/common.wgsl`). The controller, the
/// law, `keep_rectify`, the pulse and the substeps are pipeline constants instead (`PipelineKey`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuSim {
    pub dt: f32,
    pub tol: f32,
    pub bound: f32,
    pub noise_key: u32,
    pub steps: u32,
    pub tail_start: u32,
    pub _pad0: u32,
    pub _pad1: u32,
}

impl From<&SimParams> for GpuSim {
    fn from(s: &SimParams) -> Self {
        GpuSim {
            dt: s.dt as f32,
            tol: s.tol as f32,
            bound: s.bound as f32,
            noise_key: s.noise_key,
            steps: s.steps,
            tail_start: s.tail_start,
            _pad0: 0,
            _pad1: 0,
        }
    }
}

/// The control steps `[n0, n1)` of one dispatch (keep in sync with `Segment` in
/// `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuSegment {
    pub n0: u32,
    pub n1: u32,
    pub trial: u32,
    /// One more than the previous segment's (the engine counts them): an arm runs the segment
    /// only if its state carries the previous stamp, or is fresh at the first segment of trial 0,
    /// and is then stamped with this one. A submission that silently did not run leaves stale
    /// stamps, which the host finds in the readback (`record_trial`).
    pub stamp: u32,
}

/// One chunk's size and the layout of its stored command: the `vec4<f32>` of arm `i` holding
/// steps `2p` and `2p + 1` at `i * arm_stride + p * pair_stride` (keep in sync with `Chunk` in
/// `shaders/common.wgsl`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Pod, Zeroable)]
pub struct GpuChunk {
    pub n_arms: u32,
    pub arm_stride: u32,
    pub pair_stride: u32,
    /// Invocations: `n_arms`, or `n_arms.div_ceil(2)` with two arms per invocation (`PAIR`;
    /// invocation `g` runs arms `g` and `g + lanes`).
    pub lanes: u32,
}

/// How the stored command of a chunk is laid out.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum CommandLayout {
    /// Each arm's S steps contiguous: every invocation streams through its own row, which CPU
    /// caches and prefetchers (lavapipe) handle well.
    ArmMajor,
    /// Each step's arms contiguous: neighbouring invocations touch neighbouring words
    /// (coalesced), which suits a GPU.
    StepMajor,
}

/// Elements of the stored command per arm: each `vec4<f32>` holds two control steps
/// (`stored` in `shaders/rollout.wgsl`).
pub fn command_pairs(steps: u32) -> u32 {
    steps.div_ceil(2)
}

/// Bytes of stored command per arm (16 per pair of steps).
pub fn command_bytes_per_arm(steps: u32) -> u64 {
    command_pairs(steps) as u64 * 16
}

impl GpuChunk {
    pub fn new(n_arms: u32, steps: u32, layout: CommandLayout, arms_per_invocation: u32) -> Self {
        let (arm_stride, pair_stride) = match layout {
            CommandLayout::ArmMajor => (command_pairs(steps), 1),
            CommandLayout::StepMajor => (1, n_arms),
        };
        GpuChunk {
            n_arms,
            arm_stride,
            pair_stride,
            lanes: n_arms.div_ceil(arms_per_invocation),
        }
    }
}

/// What every arm of a batch shares for the classical laws' between-trial update (keep in sync
/// with `Learn` in `shaders/learn.wgsl`): the gains, and the zero-phase Q-filter's sections,
/// `(b0, b1, b2, a1)` in `coef` and `(a2, zi0, zi1, 0)` in `coef2`.
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct GpuLearn {
    pub lp: [f32; 2],
    pub ld: [f32; 2],
    pub forget: f32,
    /// `ilc.gradient_step` or `ilc.inverse_gain`.
    pub beta: f32,
    pub dt: f32,
    pub steps: u32,
    pub q_kind: u32,
    pub n_sections: u32,
    pub pad: u32,
    pub alpha: f32,
    pub coef: [[f32; 4]; 4],
    pub coef2: [[f32; 4]; 4],
}

impl GpuLearn {
    pub fn new(sim: &SimParams, q: &crate::physics::ilc::QDesign) -> Self {
        use crate::physics::ilc::QKind;
        use crate::physics::law::LawKind;
        let l = &sim.learning;
        let f = |v: [f64; 2]| [v[0] as f32, v[1] as f32];
        let beta = match sim.law {
            LawKind::Inverse => l.inverse_gain,
            _ => l.gradient_step,
        };
        let mut g = GpuLearn {
            lp: f(l.lp),
            ld: f(l.ld),
            forget: l.forget as f32,
            beta: beta as f32,
            dt: sim.dt as f32,
            steps: sim.steps,
            q_kind: match q.kind {
                QKind::None => 0,
                QKind::ZeroPhase => 1,
                QKind::FirstOrder => 2,
            },
            n_sections: q.sections.len() as u32,
            pad: q.pad as u32,
            alpha: q.alpha as f32,
            ..Default::default()
        };
        for (s, (c, z)) in q.sections.iter().zip(&q.zi).enumerate().take(4) {
            g.coef[s] = [c[0] as f32, c[1] as f32, c[2] as f32, c[3] as f32];
            g.coef2[s] = [c[4] as f32, z[0] as f32, z[1] as f32, 0.0];
        }
        g
    }
}

/// One step of one joint's norm-optimal gains in f32 (keep in sync with `NoGain` in
/// `shaders/learn.wgsl`; `physics::ilc::NoGain`).
#[repr(C)]
#[derive(Clone, Copy, Debug, Default, Pod, Zeroable)]
pub struct GpuNoGain {
    pub m: [f32; 4],
    pub k: [f32; 2],
    pub g: [f32; 2],
    pub b: [f32; 2],
    pub _pad: [f32; 2],
}

impl From<&crate::physics::ilc::NoGain<f64>> for GpuNoGain {
    fn from(n: &crate::physics::ilc::NoGain<f64>) -> Self {
        let c = n.cast::<f32>();
        GpuNoGain {
            m: c.m,
            k: c.k,
            g: c.g,
            b: c.b,
            _pad: [0.0; 2],
        }
    }
}

// The WGSL sizes (alignment rules of WGSL's storage/uniform address spaces).
const _: () = assert!(std::mem::size_of::<GpuArmParams>() == 36);
const _: () = assert!(std::mem::size_of::<GpuTrajectory>() == 32);
const _: () = assert!(std::mem::size_of::<GpuDisturbance>() == 24);
const _: () = assert!(std::mem::size_of::<GpuArmSetup>() == 168);
const _: () = assert!(std::mem::size_of::<GpuTrialInput>() == 32);
const _: () = assert!(std::mem::size_of::<GpuArmState>() == 64);
const _: () = assert!(std::mem::size_of::<GpuSim>() == 32);
const _: () = assert!(std::mem::size_of::<GpuSegment>() == 16);
const _: () = assert!(std::mem::size_of::<GpuChunk>() == 16);
const _: () = assert!(std::mem::size_of::<GpuLearn>() == 176);
const _: () = assert!(std::mem::size_of::<GpuNoGain>() == 48);
