//! Statistics over arms: summaries with percentiles ([`summary`]), per-trial statistics
//! ([`trial`]), convergence and contraction ([`convergence`]), the sweep's objectives
//! ([`objective`]) and ranking ([`ranking`]), robust selection over a grid axis ([`robust`]),
//! tune's race and its schedule ([`race`]), and the paper's claims ([`claims`]).
//!
//! May use: `physics`, `setup`, `engine`. Knows nothing of how studies organise their work, and
//! writes no files.

pub mod claims;
pub mod convergence;
pub mod interval;
pub mod objective;
pub mod paired;
pub mod race;
pub mod ranking;
pub mod robust;
pub mod sketch;
pub mod state;
pub mod summary;
pub mod trial;
pub mod verdict;
