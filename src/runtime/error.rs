//! What kind of failure an error is, decided in one place: the exit code follows from it.
//!
//! - [`Kind::Usage`] (exit 2): what the user asked for cannot be done as asked — a flag, a key,
//!   a value, a grid, a study directory that is not one, a study that does not fit. Every such
//!   error is a `ConfigError` or a `SweepError` somewhere in its chain (`usage!` makes one).
//! - [`Kind::Interrupted`] (exit 130): a signal (or the caller) stopped a study; the work done
//!   is committed and `--resume` finishes it.
//! - [`Kind::Runtime`] (exit 1): anything else — the engine, the disk, a file that cannot be
//!   read.

use crate::setup::config::ConfigError;
use crate::study::grid::SweepError;
use crate::study::manifest::ManifestError;

/// A study stopped by its stop flag.
#[derive(Debug, thiserror::Error)]
pub enum Interrupted {
    /// While its chunks ran.
    #[error("interrupted: {committed} of {total} chunks are committed in {dir}; `{hint}` finishes the work")]
    Chunks {
        committed: u64,
        total: u64,
        dir: String,
        hint: String,
    },
    /// After every chunk, while the outputs were written.
    #[error("interrupted while writing the outputs; `{hint}` writes them")]
    Outputs { hint: String },
    /// A new study, before its first chunk was committed: what it wrote is gone, and what
    /// `--force` set aside is back (`what` says which).
    #[error("interrupted before the first chunk was committed; {what}")]
    Early { what: String },
}

/// The kinds of failure.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    Usage,
    Runtime,
    Interrupted,
}

impl Kind {
    /// The process exit code of this kind: 2, 1 or 130.
    pub fn exit_code(self) -> u8 {
        match self {
            Kind::Usage => 2,
            Kind::Runtime => 1,
            Kind::Interrupted => 130,
        }
    }
}

/// The kind of `e`, from the errors in its chain.
pub fn kind(e: &anyhow::Error) -> Kind {
    if e.chain().any(|c| c.is::<Interrupted>()) {
        Kind::Interrupted
    } else if e
        .chain()
        .any(|c| c.is::<ConfigError>() || c.is::<SweepError>() || c.is::<ManifestError>())
    {
        Kind::Usage
    } else {
        Kind::Runtime
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_follow_the_chain() {
        let usage: anyhow::Error = ConfigError::Usage("--arms 0".into()).into();
        assert_eq!(kind(&usage.context("while planning")), Kind::Usage);
        let stop: anyhow::Error = Interrupted::Outputs { hint: "x".into() }.into();
        assert_eq!(kind(&stop).exit_code(), 130);
        assert_eq!(kind(&anyhow::anyhow!("disk full")).exit_code(), 1);
        let m: anyhow::Error =
            ManifestError::Missing("--resume d".into(), "not a study".into()).into();
        assert_eq!(kind(&m), Kind::Usage);
    }
}
