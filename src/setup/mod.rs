//! Setup: the TOML schema and presets ([`config`]), `--set`, and validation into a [`plan::Plan`]
//! with its stability checks, from which every arm's [`plan::ArmJob`] (sampled initial states,
//! perturbed plant, noise key, learning parameters) is drawn.
//!
//! May use: `physics`.

pub mod config;
pub mod plan;
pub mod stability;
pub mod validate;
