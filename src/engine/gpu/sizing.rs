//! How much runs at once: the bytes of stored command held on the GPU together
//! ([`MEMORY_BUDGET`]), the arm-steps of one submission ([`SUBMIT_ARM_STEPS`]), and the control
//! steps of one segment ([`max_segment_steps`], [`even_segment`]), within the loop iterations
//! one invocation may run ([`LOOP_ITERATIONS`]).

/// Bytes of stored command held on the GPU at once (several chunks run together up to this).
pub const MEMORY_BUDGET: u64 = 2 << 30;
/// Arm-steps per submission at most (all chunks of a group together), so that no submission
/// runs long enough for a desktop driver's watchdog (about 2 s) even on a slow adapter.
pub const SUBMIT_ARM_STEPS: u64 = 1 << 24;
/// Loop iterations one invocation may run in a dispatch, counted over nested loops. llvmpipe
/// (lavapipe) ends any shader loop after 65,535 iterations (gallivm's loop limiter) and the
/// count includes inner loops: a longer segment silently stops early. Half of it, for margin.
pub const LOOP_ITERATIONS: u64 = 1 << 15;

/// The most control steps one segment may run, counting for each step one iteration of the
/// step loop and `substeps` of the RK4 loop per arm of the invocation (see
/// [`LOOP_ITERATIONS`]); an upper bound, since the step loop runs two steps per iteration and
/// the RK4 loop, with its trip count a pipeline constant, may be unrolled.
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
