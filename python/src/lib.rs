//! `ilcsweep._ilcsweep`: the study runtime of the `ilcsweep` library, for the Python package
//! (`python/ilcsweep`). A thin binding: a request (JSON, made by the package) becomes the same
//! typed spec and [`Invocation`](ilcsweep::runtime::Invocation) the command line makes, and the
//! runtime runs it on a thread of its own. The caller polls the [`Job`] with the GIL released
//! ([`Job::wait`]), draws its progress from [`Job::progress`], stops it with [`Job::stop`] (a
//! Ctrl-C in Python: the study commits what it finished and stays resumable) and reads the
//! outcome, or the error with its kind, from [`Job::outcome`].
//!
//! Nothing is printed: the runtime's warnings and notes are kept for the caller
//! ([`Job::notes`]), and no progress bar is drawn.

mod request;

use std::sync::atomic::Ordering;
use std::sync::{Arc, Condvar, Mutex};

use ilcsweep::engine::progress::Watch;
use ilcsweep::runtime::signals::{self, StopFlag};
use pyo3::prelude::*;

/// What the study's thread and the caller share.
struct Shared {
    /// The outcome (JSON), once the study has stopped.
    outcome: Mutex<Option<String>>,
    done: Condvar,
    stop: StopFlag,
    watch: Arc<Watch>,
    notes: Arc<Mutex<Vec<String>>>,
}

/// A study running on a thread of its own.
#[pyclass(frozen, module = "ilcsweep._ilcsweep")]
struct Job {
    shared: Arc<Shared>,
}

#[pymethods]
impl Job {
    /// Waits up to `timeout` seconds for the study to stop, with the GIL released; whether it
    /// has.
    fn wait(&self, py: Python<'_>, timeout: f64) -> bool {
        let shared = self.shared.clone();
        py.detach(move || {
            let dur = std::time::Duration::from_secs_f64(timeout.clamp(0.0, 3600.0));
            let g = shared.outcome.lock().unwrap_or_else(|e| e.into_inner());
            let (g, _) = shared
                .done
                .wait_timeout_while(g, dur, |o| o.is_none())
                .unwrap_or_else(|e| e.into_inner());
            g.is_some()
        })
    }

    /// (arm-steps done, arm-steps in all, label) of the work in flight.
    fn progress(&self) -> (u64, u64, String) {
        self.shared.watch.read()
    }

    /// Asks the study to stop: it commits the chunks it finished and stops at its next check
    /// (its manifest then says `interrupted`, and `resume` finishes it).
    fn stop(&self) {
        self.shared.stop.store(true, Ordering::Relaxed);
    }

    /// The warnings and notes given since the last call, in order.
    fn notes(&self) -> Vec<String> {
        std::mem::take(&mut *self.shared.notes.lock().unwrap_or_else(|e| e.into_inner()))
    }

    /// The outcome as JSON once the study has stopped (`{"ok": {...}}` or `{"error": {"kind":
    /// "usage" | "runtime" | "interrupted", "message": ...}}`), else `None`.
    fn outcome(&self) -> Option<String> {
        self.shared
            .outcome
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .clone()
    }
}

/// Starts the study that `request` (JSON) describes on a thread of its own.
#[pyfunction]
fn start(request: String) -> Job {
    let notes = Arc::new(Mutex::new(Vec::new()));
    let shared = Arc::new(Shared {
        outcome: Mutex::new(None),
        done: Condvar::new(),
        stop: signals::never(),
        watch: Arc::new(Watch::default()),
        notes: notes.clone(),
    });
    let s = shared.clone();
    std::thread::spawn(move || {
        let sink: ilcsweep::engine::notes::Sink = Arc::new(move |m: &str| {
            notes
                .lock()
                .unwrap_or_else(|e| e.into_inner())
                .push(m.to_string())
        });
        let before = ilcsweep::engine::notes::take(Some(sink));
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            request::execute(&request, s.stop.clone(), s.watch.clone())
        }));
        ilcsweep::engine::notes::take(before);
        let json = match outcome {
            Ok(r) => request::outcome_json(r),
            Err(_) => request::outcome_json(Err(anyhow::anyhow!(
                "the study's thread panicked (a bug in ilcsweep: please report it)"
            ))),
        };
        *s.outcome.lock().unwrap_or_else(|e| e.into_inner()) = Some(json);
        s.done.notify_all();
    });
    Job { shared }
}

/// Runs a short call that is not a study (`validate`, `devices`, `trace`) with the GIL
/// released; its outcome as [`Job::outcome`] gives it.
#[pyfunction]
fn call(py: Python<'_>, request: String) -> String {
    py.detach(move || request::outcome_json(request::call(&request)))
}

/// The version of the ilcsweep library this module was built from.
#[pyfunction]
fn version() -> &'static str {
    ilcsweep::VERSION
}

#[pymodule]
fn _ilcsweep(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add_class::<Job>()?;
    m.add_function(wrap_pyfunction!(start, m)?)?;
    m.add_function(wrap_pyfunction!(call, m)?)?;
    m.add_function(wrap_pyfunction!(version, m)?)?;
    Ok(())
}
