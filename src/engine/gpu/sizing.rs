//! How much runs at once: the arms in flight ([`target_arms_in_flight`], within the device-memory
//! budget [`default_memory_budget`], halved down to [`MIN_ARMS_IN_FLIGHT`] on an allocation
//! failure), the bytes of one binding ([`MAX_BINDING_BYTES`]), the arm-substeps of one
//! submission ([`SUBMIT_ARM_SUBSTEPS`]), the control steps of one segment ([`segment_len`],
//! [`max_segment_steps`], [`even_segment`]) within the loop iterations one invocation may run on
//! a CPU adapter ([`LOOP_ITERATIONS`]), and the longest trial ([`MAX_GPU_STEPS`]).

/// Device memory the engine's buffers may take by default on a discrete GPU: 262,144 arms at
/// S = 10,000 (21 GB of stored command) fit; a smaller GPU fails the allocation and the engine
/// halves the arms in flight until it fits. `--gpu-memory` / `ILCSWEEP_GPU_MEMORY` override it.
pub const MEMORY_BUDGET_DISCRETE: u64 = 24 << 30;
/// The same on any other adapter (integrated GPUs share host memory; lavapipe is host memory).
pub const MEMORY_BUDGET: u64 = 2 << 30;
/// Fewest arms in flight (one workgroup) before an allocation failure becomes an error.
pub const MIN_ARMS_IN_FLIGHT: u64 = 64;
/// Largest storage binding the engine uses, whatever the adapter allows (Metal reports its
/// `maxBufferLength`, up to 13 GB, as the binding limit): 2 GiB keeps every byte offset within
/// i32, which HLSL's `ByteAddressBuffer` (u32 byte offsets) and every other backend index with.
pub const MAX_BINDING_BYTES: u64 = 1 << 31;
/// Longest trial the GPU engine runs: the shader's time `t = f32(n) * dt` is exact only for
/// n ≤ 2^24. Longer horizons are refused with one line (the CPU engine runs them).
pub const MAX_GPU_STEPS: u32 = 1 << 24;
/// Arm-substeps (RK4 steps of one arm) per submission at most, all chunks of a group together,
/// so that no submission comes near a desktop driver's watchdog (about 2 s): at 10^9 arm-substeps
/// per second, a small GPU's rate on this shader, one submission is 17 ms (lavapipe: 0.1 s).
pub const SUBMIT_ARM_SUBSTEPS: u64 = 1 << 24;
/// Loop iterations one invocation may run in a dispatch on a CPU adapter, counted over nested
/// loops. llvmpipe (lavapipe) ends any shader loop after 65,535 iterations (gallivm's loop
/// limiter) and the count includes inner loops: a longer segment silently stops early. Half of
/// it, for margin. GPUs have no such limit; there the segment is bounded by
/// [`SUBMIT_ARM_SUBSTEPS`] only.
pub const LOOP_ITERATIONS: u64 = 1 << 15;

/// Loop iterations of a classical law's between-trial update of one arm (`shaders/learn.wgsl`),
/// counted as [`LOOP_ITERATIONS`] counts them: one pass over the trial for the law (two for
/// norm-optimal), and for a Q-filter the forward pass over the padded trial and the backward
/// pass (zero-phase) or one more pass (first order).
pub fn learn_loop_iterations(sim: &crate::physics::rollout::SimParams) -> u64 {
    use crate::physics::ilc::QKind;
    use crate::physics::law::LawKind;
    let s = sim.steps as u64;
    let pad = 3 * (sim.learning.q_order as u64 + 1);
    let filter = match sim.learning.q_filter {
        QKind::None => 0,
        QKind::FirstOrder => s,
        QKind::ZeroPhase => 2 * s + 4 * pad,
    };
    match sim.law {
        LawKind::Pd | LawKind::Inverse => s + filter,
        LawKind::NormOptimal => 2 * s,
        _ => s,
    }
}

/// Default arms in flight for an adapter type: enough for 8 warps per scheduler on a large
/// discrete GPU (an H100's 132 SMs × 4 schedulers × 8 warps × 32 lanes = 135,168; 262,144 leaves
/// room for latency hiding), fewer on shared-memory or CPU adapters (lavapipe is saturated by a
/// few thousand arms: 16,384, the CPU engine's batch).
pub fn target_arms_in_flight(t: wgpu::DeviceType) -> u64 {
    match t {
        wgpu::DeviceType::DiscreteGpu => 262_144,
        wgpu::DeviceType::VirtualGpu => 65_536,
        wgpu::DeviceType::IntegratedGpu => 32_768,
        wgpu::DeviceType::Cpu | wgpu::DeviceType::Other => crate::engine::DEFAULT_BATCH_ARMS,
    }
}

/// Default device-memory budget for an adapter type.
pub fn default_memory_budget(t: wgpu::DeviceType) -> u64 {
    match t {
        wgpu::DeviceType::DiscreteGpu => MEMORY_BUDGET_DISCRETE,
        _ => MEMORY_BUDGET,
    }
}

/// The most control steps one segment may run on a CPU adapter, counting for each step one
/// iteration of the step loop and `substeps` of the RK4 loop per arm of the invocation (see
/// [`LOOP_ITERATIONS`]); an upper bound, since the step loop runs two steps per iteration and the
/// RK4 loop, with its trip count a pipeline constant, may be unrolled.
pub fn max_segment_steps(substeps: u32, arms_per_invocation: u32) -> u32 {
    let per_step = 1 + arms_per_invocation as u64 * substeps as u64;
    (LOOP_ITERATIONS / per_step).max(1) as u32
}

/// A segment length that keeps every segment's first step even (the shader handles two steps
/// per stored element, `stored` in `shaders/rollout.wgsl`): `len` rounded down to an even
/// number (at least 2), or the whole trial if `len` covers it.
pub fn even_segment(len: u32, steps: u32) -> u32 {
    if len >= steps {
        steps
    } else {
        (len & !1).max(2)
    }
}

/// Control steps per segment for `n` arms in flight: `forced` (tests) or as many as
/// [`SUBMIT_ARM_SUBSTEPS`] allows at `substeps` RK4 steps per control step; on a CPU adapter
/// (`loop_cap`) within [`max_segment_steps`]; made even ([`even_segment`]).
pub fn segment_len(
    forced: Option<u32>,
    n: u64,
    steps: u32,
    substeps: u32,
    arms_per_invocation: u32,
    loop_cap: bool,
) -> u32 {
    let seg_max = if loop_cap {
        max_segment_steps(substeps, arms_per_invocation).min(steps)
    } else {
        steps
    };
    let len = match forced {
        Some(s) => s.clamp(1, seg_max),
        None => {
            let per_step = n.max(1) * substeps.max(1) as u64;
            (SUBMIT_ARM_SUBSTEPS / per_step).clamp(1, seg_max as u64) as u32
        }
    };
    even_segment(len, steps)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn submissions_count_substeps_and_the_loop_cap_is_for_cpu_adapters() {
        // 16,384 arms × 1 substep: 1,024 steps; × 4 substeps: 256.
        assert_eq!(segment_len(None, 16_384, 10_000, 1, 1, false), 1024);
        assert_eq!(segment_len(None, 16_384, 10_000, 4, 1, false), 256);
        // Few arms on a GPU: the whole trial; on a CPU adapter, llvmpipe's loop cap.
        assert_eq!(segment_len(None, 3, 30_000, 1, 1, false), 30_000);
        assert_eq!(segment_len(None, 3, 30_000, 1, 1, true), 16_384);
        assert_eq!(segment_len(None, 3, 30_000, 4, 1, true), 6_552);
        assert_eq!(segment_len(Some(7), 3, 30_000, 1, 1, false), 6);
    }
}
