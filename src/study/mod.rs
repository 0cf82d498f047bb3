//! Studies: what organises the work. The chunked [`runner`] that hands a plan's arms to an
//! engine, the work list of (point, arm) units cut into [`chunks`], the one-arm [`trace`] (and
//! the [`replay`] of an arm of a finished run), the sweep's grid axes ([`grid`]) and [`points`]
//! (and the groups of points a robust selection combines: [`robust`]),
//! tune's search space and candidates ([`design`]), the paper's [`cases`] run, and the
//! [`verify`] sample that re-runs GPU arms on the f64 reference, arm by arm or, in a chaotic
//! case, by distribution ([`chaos`]).
//!
//! May use: `physics`, `setup`, `engine`, `stats`. Writes no files.

pub mod cases;
pub mod chaos;
pub mod chunks;
pub mod design;
pub mod edge;
pub mod grid;
pub mod manifest;
pub mod points;
pub mod replay;
pub mod robust;
pub mod runner;
pub mod spec;
pub mod trace;
pub mod values;
pub mod verify;
