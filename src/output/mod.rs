//! Outputs: files written atomically ([`files`]), the summary columns `run` and `sweep` share
//! ([`summary`]), the run's CSV and JSON ([`run_files`]), the sweep's ([`sweep_files`]), its
//! robust ranking ([`sweep_robust`]) and its report ([`sweep_report`]), tune's files, race plot and report ([`tune_files`]), the plots
//! ([`plot`]), plot data built from statistics ([`figures`]), the run's and the sweep's figures
//! ([`study_figures`]), the paper's reproduction ([`paper`], [`paper_plots`], [`paper_pulse`]),
//! and redrawing from finished outputs ([`redraw`]); the study directory and its committed
//! chunks ([`store`]), per-arm rows ([`rows`]), and one writer per study directory with a
//! `--force` that loses nothing ([`claim`]: the lock, the old study set aside).
//!
//! May use every layer below: `physics`, `setup`, `engine`, `stats`, `study`.

pub mod claim;
pub mod figures;
pub mod files;
pub mod paper;
pub mod paper_plots;
pub mod paper_pulse;
pub mod plot;
pub mod redraw;
pub mod rows;
pub mod run_files;
pub mod store;
pub mod study_figures;
pub mod summary;
pub mod sweep_files;
pub mod sweep_report;
pub mod sweep_robust;
pub mod tune_files;
