//! The stop flag a study watches, and the signals that set it on the command line.
//!
//! The runtime never exits the process: a study whose flag is set stops at its next check and
//! returns [`Interrupted`](super::error::Interrupted). The command line sets the flag on SIGINT
//! and SIGTERM ([`on_signals`], installed first thing in `cli::main`, so that a signal at any
//! moment gives exit code 130); another caller (the Python package) passes its own.

use std::sync::atomic::AtomicBool;
use std::sync::{Arc, OnceLock};

/// Set to stop a study.
pub type StopFlag = Arc<AtomicBool>;

/// A flag nothing sets (a study that runs to the end unless its caller sets it).
pub fn never() -> StopFlag {
    Arc::new(AtomicBool::new(false))
}

/// The flag SIGINT and SIGTERM set, registered once per process. A second signal while the
/// first is handled ends the process at once with code 130 (signal-hook's handler, in the
/// signal's context; the committed chunks stay valid).
pub fn on_signals() -> anyhow::Result<StopFlag> {
    use signal_hook::consts::{SIGINT, SIGTERM};
    static FLAG: OnceLock<StopFlag> = OnceLock::new();
    if let Some(f) = FLAG.get() {
        return Ok(f.clone());
    }
    let flag = never();
    for sig in [SIGINT, SIGTERM] {
        signal_hook::flag::register_conditional_shutdown(sig, 130, flag.clone())?;
        signal_hook::flag::register(sig, flag.clone())?;
    }
    Ok(FLAG.get_or_init(|| flag).clone())
}
