//! Progress reporting: an indicatif bar on a terminal (arm-steps done, arm-steps/s, ETA),
//! nothing with `--quiet` or when stderr is not a terminal.

use std::io::IsTerminal;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};

/// Counts arm-steps done; thread-safe.
pub struct Progress {
    bar: Option<ProgressBar>,
    done: AtomicU64,
    start: Instant,
    /// Arm-steps of one arm (all its trials), to show arms done; 0 when arms differ in size.
    arm_size: AtomicU64,
    total: u64,
    /// Set when the study is to stop (a signal, or the caller): engines check it between arms
    /// or trials and return early; the caller discards that batch's results.
    stop: Option<Arc<AtomicBool>>,
    /// The caller's own view of the count ([`Watch`]), when it draws its own bar.
    watch: Option<Arc<Watch>>,
}

/// What a caller polls to draw its own progress bar (the Python package's tqdm bar): the
/// arm-steps of the work in flight, done and in all, and its label. A study sets `total` and
/// `label` when it starts streaming (each tune round anew) and adds to `done` as its engines do.
#[derive(Debug, Default)]
pub struct Watch {
    pub done: AtomicU64,
    pub total: AtomicU64,
    pub label: Mutex<String>,
}

impl Watch {
    /// (done, total, label).
    pub fn read(&self) -> (u64, u64, String) {
        let label = self.label.lock().map(|l| l.clone()).unwrap_or_default();
        (
            self.done.load(Ordering::Relaxed),
            self.total.load(Ordering::Relaxed),
            label,
        )
    }
}

impl Progress {
    /// A progress counter for `total` arm-steps; a visible bar only if `show` and stderr is a
    /// terminal.
    pub fn new(total: u64, show: bool, label: &str) -> Progress {
        let bar = (show && std::io::stderr().is_terminal()).then(|| {
            let b =
                ProgressBar::with_draw_target(Some(total), ProgressDrawTarget::stderr_with_hz(4));
            b.set_style(
                ProgressStyle::with_template(
                    "{prefix} [{elapsed_precise}] {wide_bar} {percent:>3}% {msg} ETA {eta}",
                )
                .expect("valid template"),
            );
            b.set_prefix(label.to_string());
            b
        });
        Progress {
            bar,
            done: AtomicU64::new(0),
            start: Instant::now(),
            arm_size: AtomicU64::new(0),
            total,
            stop: None,
            watch: None,
        }
    }

    /// A counter that shows nothing.
    pub fn hidden() -> Progress {
        Progress::new(0, false, "")
    }

    /// Adds `arm_steps` finished arm-steps.
    pub fn add(&self, arm_steps: u64) {
        let done = self.done.fetch_add(arm_steps, Ordering::Relaxed) + arm_steps;
        if let Some(w) = &self.watch {
            w.done.store(done, Ordering::Relaxed);
        }
        if let Some(b) = &self.bar {
            b.set_position(done);
            let rate = done as f64 / self.start.elapsed().as_secs_f64().max(1e-9);
            let size = self.arm_size.load(Ordering::Relaxed);
            match (done.checked_div(size), self.total.checked_div(size)) {
                (Some(a), Some(n)) => {
                    b.set_message(format!("{a}/{n} arms, {rate:.2e} arm-steps/s"))
                }
                _ => b.set_message(format!("{rate:.2e} arm-steps/s")),
            }
        }
    }

    /// Shows arms done, counting `arm_steps` arm-steps (trials × steps) per arm.
    pub fn with_arm_size(self, arm_steps: u64) -> Progress {
        self.arm_size.store(arm_steps, Ordering::Relaxed);
        self
    }

    /// Mirrors the count into `watch` (from what is counted so far, with this counter's total
    /// and `label`).
    pub fn with_watch(mut self, watch: Option<Arc<Watch>>, label: &str) -> Progress {
        if let Some(w) = &watch {
            w.done.store(self.done(), Ordering::Relaxed);
            w.total.store(self.total, Ordering::Relaxed);
            if let Ok(mut l) = w.label.lock() {
                *l = label.to_string();
            }
        }
        self.watch = watch;
        self
    }

    /// Stops the engines early once `stop` is set ([`cancelled`](Self::cancelled)).
    pub fn with_stop(mut self, stop: Arc<AtomicBool>) -> Progress {
        self.stop = Some(stop);
        self
    }

    /// Whether the work is to stop: an engine that sees it returns at once, with outcomes the
    /// caller discards.
    pub fn cancelled(&self) -> bool {
        self.stop
            .as_ref()
            .is_some_and(|s| s.load(Ordering::Relaxed))
    }

    /// Arm-steps counted so far.
    pub fn done(&self) -> u64 {
        self.done.load(Ordering::Relaxed)
    }

    /// Removes the bar.
    pub fn finish(&self) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
    }
}
