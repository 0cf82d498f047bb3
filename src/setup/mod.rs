//! Setup: the TOML schema and presets ([`config`]), `--set`, validation key by key
//! ([`validate`]), the checks made before anything runs ([`stability`]: RK4's stability, the
//! sampled feedback gain, ρ of eq. 16), and the validated [`plan::Plan`] from which every arm's
//! [`plan::ArmJob`] (sampled initial states, perturbed plant, noise key, learning parameters) is
//! drawn; and the paper's experiments as configurations ([`cases`]).
//!
//! May use: `physics`.

pub mod cases;
pub mod config;
pub mod ilc_check;
pub mod ilc_config;
pub mod mismatch;
pub mod plan;
pub mod stability;
pub mod table;
pub mod validate;
