//! The GPU engine: the CPU reference's `rollout_trial` in WGSL (`shaders/common.wgsl` +
//! `shaders/rollout.wgsl`), one invocation per arm and trial, f32 throughout.
//!
//! What lives where (`docs/gpu.md`):
//! - on the GPU, per chunk of arms: the arms' setups (written once), the trial inputs (written
//!   before each trial), the per-arm state (plant state, metric accumulators, status; it persists
//!   between segments and trials) and the stored command `v_{j−1}(t_n)` (S × 2 f32 per arm,
//!   updated in place by the shader and never copied to the host);
//! - on the host: the jobs (initial states and rectifying vectors, drawn exactly as for the CPU
//!   engine) and, after each trial, the read-back per-arm state, from which `metric_finish`
//!   makes the metrics.
//!
//! Arms run in groups of arms in flight sized to the device (262,144 on a discrete GPU, within a
//! device-memory budget, halved on an allocation failure), split into chunks whose buffers each
//! fit one storage binding, each with its own bind group; the buffers are allocated once and
//! reused. Each trial is split into segments of control steps so that no submission runs long,
//! and every segment is stamped into the arms' state so that a submission that silently did not
//! run is caught.
//!
//! The files, each importing only those before it: `types.rs` (the structs shared with the
//! WGSL), `sizing.rs` (the memory budget, submission and segment sizes), `adapter.rs` (errors,
//! adapter choice, limits, device), `pipeline.rs` (the shader, its bind group layout and
//! pipelines), `probe.rs` (one-dispatch probes of the adapter's arithmetic), `learn_pass.rs` (the classical laws' between-trial pass), `dispatch.rs` (a batch's groups, buffers, segments and readback), `engine.rs` (the
//! engine itself); this file only declares them and re-exports their public items.

mod adapter;
mod dispatch;
mod engine;
mod learn_pass;
mod pipeline;
mod probe;
mod readback;
mod sizing;
pub mod types;

pub use self::adapter::{adapter_json, adapters, choose_adapter, choose_index, instance, GpuError};
pub use self::adapter::{command_layout, default_arms_per_invocation};
pub use self::dispatch::device_bytes_per_arm;
pub use self::engine::GpuEngine;
pub use self::pipeline::{PipelineKey, SHADER_COMMON, SHADER_LEARN, SHADER_ROLLOUT};
pub use self::probe::{Numerics, Probe};
pub use self::readback::finish;
pub use self::sizing::{even_segment, max_segment_steps, segment_len, LOOP_ITERATIONS};
pub use self::sizing::{MAX_BINDING_BYTES, MAX_GPU_STEPS, MIN_ARMS_IN_FLIGHT};
pub use self::sizing::{MEMORY_BUDGET, MEMORY_BUDGET_DISCRETE, SUBMIT_ARM_SUBSTEPS};
