//! ilcsweep: Monte Carlo studies of iterative learning control of a 2-DOF arm with a U-model
//! controller (the seed paper), on the GPU through wgpu with an f64 CPU reference.
//!
//! The data path: config → validated [`plan::Plan`] → per-arm [`plan::ArmJob`]s → an
//! [`engine::Engine`] (CPU or GPU) → per-arm, per-trial metrics → statistics → outputs.

pub mod cli;
pub mod config;
pub mod control;
pub mod engine;
pub mod law;
pub mod model;
pub mod noise;
pub mod output;
pub mod plan;
pub mod plot;
pub mod progress;
pub mod real;
pub mod report;
pub mod reproduce;
pub mod rollout;
pub mod runner;
pub mod stats;
pub mod sweep;
pub mod trace;
pub mod trajectory;
