//! Outputs: files written atomically ([`files`]), the run's CSV and JSON ([`run`]), the sweep's
//! ([`sweep`]) and its report ([`sweep_report`]), the plots ([`plot`]) and the figures built from
//! statistics ([`figures`]), and the paper's reproduction ([`paper`], [`paper_plots`], [`paper_pulse`]).
//!
//! May use every layer below: `physics`, `setup`, `engine`, `study`, `stats`.

pub mod figures;
pub mod files;
pub mod paper;
pub mod paper_plots;
pub mod paper_pulse;
pub mod plot;
pub mod run;
pub mod sweep;
pub mod sweep_report;
