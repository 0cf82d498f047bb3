//! Studies: what organises the work. The chunked [`runner`] that hands a plan's arms to an
//! engine, the one-arm [`trace`] (and the [`replay`] of an arm of a finished run), the sweep's
//! grid axes ([`grid`]) and points ([`sweep`]), the paper's [`cases`], and the [`verify`] sample
//! that re-runs GPU arms on the f64 reference, arm by arm or, in a chaotic case, by
//! distribution ([`chaos`]).
//!
//! May use: `physics`, `setup`, `engine`. Computes no statistics and writes no files.

pub mod cases;
pub mod chaos;
pub mod chunks;
pub mod edge;
pub mod grid;
pub mod replay;
pub mod runner;
pub mod points;
pub mod trace;
pub mod design;
pub mod verify;
