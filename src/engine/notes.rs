//! Warnings and notes a study gives while it runs (a chunk run again, a fallback, a plan's
//! warning): on stderr, as the command line prints them, unless a caller took them with
//! [`take`] (the Python package turns them into Python warnings, and prints nothing itself).

use std::sync::{Arc, RwLock};

/// Where the notes go instead of stderr.
pub type Sink = Arc<dyn Fn(&str) + Send + Sync>;

static SINK: RwLock<Option<Sink>> = RwLock::new(None);

/// Gives `msg` (one line, as printed: `warning: …` or a note) to the sink, or prints it on
/// stderr when none took them.
pub fn note(msg: &str) {
    let sink = SINK.read().ok().and_then(|s| s.clone());
    match sink {
        Some(s) => s(msg),
        None => eprintln!("{msg}"),
    }
}

/// Sends every note of the process to `sink` (`None`: back to stderr) and returns the sink
/// it replaces. One per process: a caller that runs two studies at once gets the notes of
/// both in the sink it set last.
pub fn take(sink: Option<Sink>) -> Option<Sink> {
    match SINK.write() {
        Ok(mut s) => std::mem::replace(&mut *s, sink),
        Err(e) => std::mem::replace(&mut *e.into_inner(), sink),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::sync::Mutex;

    #[test]
    fn notes_go_to_the_sink_that_took_them_and_back_to_stderr() {
        let got = Arc::new(Mutex::new(Vec::<String>::new()));
        let g = got.clone();
        let before = take(Some(Arc::new(move |m: &str| {
            g.lock().unwrap().push(m.to_string())
        })));
        note("warning: one");
        note("two");
        let mine = take(before);
        assert!(mine.is_some());
        assert_eq!(*got.lock().unwrap(), ["warning: one", "two"]);
        note("three (on stderr)");
        assert_eq!(got.lock().unwrap().len(), 2);
    }
}
