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
//! Arms are split into chunks whose buffers each fit one storage binding; several chunks (up to
//! [`MEMORY_BUDGET`] bytes of stored command) run together, each with its own bind group, and each
//! trial is split into segments of control steps so that no submission runs long.
//!
//! The files, each importing only those before it: `types.rs` (the structs shared with the
//! WGSL), `sizing.rs` (the memory budget, submission and segment sizes), `adapter.rs` (errors,
//! adapter choice, limits, device), `pipeline.rs` (the shader, its bind group layout and
//! pipelines), `run.rs` (a batch's groups, buffers, segments and readback), `engine.rs` (the
//! engine itself); this file only declares them and re-exports their public items.

mod adapter;
mod engine;
mod pipeline;
mod run;
mod sizing;
pub mod types;

pub use self::adapter::{adapter_json, adapters, choose_adapter, instance, GpuError};
pub use self::adapter::{command_layout, default_arms_per_invocation};
pub use self::engine::GpuEngine;
pub use self::pipeline::{PipelineKey, SHADER_COMMON, SHADER_ROLLOUT};
pub use self::run::finish;
pub use self::sizing::{even_segment, max_segment_steps, LOOP_ITERATIONS};
pub use self::sizing::{MEMORY_BUDGET, SUBMIT_ARM_STEPS};
