//! The physics: the arm (eq. 32, corrected), the desired trajectory and disturbance, the
//! measurement noise, the controllers (U-model eq. 8, direct), the learning law (eqs. 13–15, 18)
//! and one trial's rollout with its metrics, all generic over the float type ([`real::Real`]).
//!
//! This layer is the CPU twin of `shaders/` and nothing else: every function here that the GPU
//! also computes has a WGSL twin of the same name and arguments, with "keep in sync" notes on
//! both sides (docs/architecture.md, "The twin rule"). It imports nothing from the crate's
//! other layers.

pub mod control;
pub mod ilc;
pub mod lanes;
pub mod law;
pub mod metric;
pub mod model;
pub mod noise;
pub mod real;
pub mod rollout;
pub mod trajectory;
pub mod trig;
