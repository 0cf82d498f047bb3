//! Statistics over arms: summaries with percentiles ([`summary`]), per-trial statistics
//! ([`trial`]), convergence and contraction ([`convergence`]), the sweep's objectives
//! ([`objective`]) and ranking ([`ranking`]), and the paper's claims ([`claims`]).
//!
//! May use: `physics`, `setup`, `engine`, `study`. Writes no files.

pub mod claims;
pub mod convergence;
pub mod interval;
pub mod objective;
pub mod paired;
pub mod race;
pub mod ranking;
pub mod sketch;
pub mod state;
pub mod summary;
pub mod trial;
pub mod verdict;
