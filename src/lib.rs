//! ilcsweep: Monte Carlo studies of iterative learning control of a 2-DOF arm with a U-model
//! controller (the seed paper), on the GPU through wgpu with an f64 CPU reference.
//!
//! One folder per layer; a module imports only from its own layer or the ones listed before it
//! (`tests/it/layers.rs` checks this). The data path: config → validated [`setup::plan::Plan`] →
//! per-arm [`setup::plan::ArmJob`]s → an [`engine::Engine`] (CPU or GPU) →
//! [`physics::rollout::TrialOutcome`]s → statistics → files. See docs/architecture.md.

/// This library's version (Cargo.toml), as the binary and the Python package report it.
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

pub mod cli;
pub mod engine;
pub mod output;
pub mod physics;
pub mod runtime;
pub mod setup;
pub mod stats;
pub mod study;

/// Returns a usage error (a bad flag or value; exit code 2) from the enclosing function:
/// `usage!("--arms {n}: need at least one arm")`.
#[macro_export]
macro_rules! usage {
    ($($arg:tt)*) => {
        return Err($crate::setup::config::ConfigError::Usage(format!($($arg)*)).into())
    };
}
