//! A study's directory around its work ([`output::claim`](crate::output::claim)): claimed
//! before any check reads it ([`open`]: the lock, exclusive for a whole study, a resume,
//! `--force` and a merge's `--out`, shared for the shards of a tune), begun just before the study
//! first writes ([`begin`]: after every check, so that a refusal touches nothing; `--force`
//! sets the old study aside there), and closed with the study's result ([`close`]). On success
//! the old study goes. On a failure or an interruption, a new study that committed nothing is
//! removed and the old one put back; otherwise its manifest says `interrupted`, or `failed`
//! with the error, and `--resume` finishes it.

use std::path::Path;
use std::sync::atomic::Ordering;

use crate::output::claim::{Claim, ClaimSpec, LockMode, Rolled};
use crate::output::files;
use crate::runtime::error::{self, Interrupted, Kind};
use crate::runtime::Invocation;
use crate::study::manifest::{Manifest, Status};

/// The kind of study that claims a directory.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Study {
    /// A run or a sweep (a shard of one has its own directory).
    Streamed,
    /// A tune (its shards share one directory).
    Tune,
    /// A merge's `--out` (nothing in it is committed before the merge completes).
    Merge,
}

/// Claims `inv.out` for a study of kind `study`: locks it if it exists (a study being written
/// there by another process is refused, naming its PID), else at [`begin`].
pub fn open(inv: &Invocation, study: Study) -> anyhow::Result<Claim> {
    let mode = match (inv.dry_run, study) {
        (true, _) => None,
        (false, Study::Tune) if inv.shard.is_some() => Some(LockMode::Shared),
        _ => Some(LockMode::Exclusive),
    };
    let what = match (study, inv.resume) {
        (Study::Merge, _) => format!("merge --out {}", inv.out.display()),
        (_, true) => format!("--resume {}", inv.out.display()),
        _ => format!("--out {}", inv.out.display()),
    };
    Claim::open(
        &inv.out,
        ClaimSpec {
            mode,
            what,
            replace: inv.force && !inv.resume,
            new_study: !inv.resume,
            commits_at_end: study == Study::Merge,
        },
    )
}

/// Just before the study first writes (every check passed): the directory is created and
/// locked, and `--force` sets the old study aside. A new study whose stop is already set stops
/// here, having written nothing.
pub fn begin(claim: &Claim, inv: &Invocation) -> anyhow::Result<()> {
    if !inv.resume && inv.stop.load(Ordering::Relaxed) {
        return Err(Interrupted::Early {
            what: format!("nothing was written in {}", inv.out.display()),
        }
        .into());
    }
    claim.begin()
}

/// Closes the claim with the study's result `r` (see the module's note); returns `r`, its
/// error reworded where the new study was rolled back.
pub fn close<T>(claim: Claim, r: anyhow::Result<T>) -> anyhow::Result<T> {
    let e = match r {
        Ok(v) => {
            claim.complete();
            return Ok(v);
        }
        Err(e) => e,
    };
    let interrupted = error::kind(&e) == Kind::Interrupted;
    let dir = claim.root().display().to_string();
    match claim.fail() {
        Err(f) => Err(anyhow::anyhow!(
            "{e:#}; and then, putting {dir} back as it was: {f:#}"
        )),
        Ok(Rolled::Untouched) => Err(e),
        Ok(Rolled::Back { restored }) => {
            let what = match restored {
                true => format!("the study that was in {dir} is back as it was"),
                false => format!("nothing of it is left in {dir}"),
            };
            Err(match (interrupted, restored) {
                (true, _) => Interrupted::Early { what }.into(),
                (false, true) => e.context(format!("{what}; the new study failed")),
                (false, false) => e,
            })
        }
        Ok(Rolled::Kept) => {
            // A refusal (bad input, a foreign chunk) leaves the study as it was.
            if claim.exclusive() && error::kind(&e) != Kind::Usage {
                record(claim.root(), &e, interrupted);
            }
            Err(e)
        }
    }
}

/// Records in `dir/manifest.json` why the study stopped: `interrupted`, or `failed` with the
/// error (a complete study's manifest is left as it is). On a full disk it is written in
/// place, which needs no more room than the manifest took.
fn record(dir: &Path, e: &anyhow::Error, interrupted: bool) {
    let path = dir.join("manifest.json");
    let Ok(text) = std::fs::read_to_string(&path) else {
        return;
    };
    let Ok(mut m) = Manifest::parse(&text, &path.display().to_string()) else {
        return;
    };
    match (m.status, interrupted) {
        (None | Some(Status::Complete), _) | (Some(Status::Interrupted), true) => return,
        (_, true) => {
            m.status = Some(Status::Interrupted);
            m.error = None;
        }
        (_, false) => {
            m.status = Some(Status::Failed);
            m.error = Some(format!("{e:#}"));
        }
    }
    let v = m.to_value();
    if files::write_json(&path, &v).is_ok() {
        return;
    }
    let text = serde_json::to_string_pretty(&v).unwrap_or_default() + "\n";
    if let Err(w) = std::fs::write(&path, text) {
        crate::engine::notes::note(&format!(
            "warning: cannot record in {} that the study stopped: {w}",
            path.display()
        ));
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, status: Status) {
        let m = Manifest {
            status: Some(status),
            ..Manifest::new("run")
        };
        files::write_json(&dir.join("manifest.json"), &m.to_value()).unwrap();
    }

    fn read(dir: &Path) -> Manifest {
        let text = std::fs::read_to_string(dir.join("manifest.json")).unwrap();
        Manifest::parse(&text, "test").unwrap()
    }

    /// A resume's claim on `dir`, begun.
    fn claimed(dir: &Path) -> Claim {
        let mut inv = Invocation::new(dir);
        inv.resume = true;
        let c = open(&inv, Study::Streamed).unwrap();
        begin(&c, &inv).unwrap();
        c
    }

    #[test]
    fn a_study_that_stops_says_failed_with_the_error_or_interrupted() {
        let d = tempfile::tempdir().unwrap();
        write(d.path(), Status::Running);
        let r: anyhow::Result<()> = Err(anyhow::anyhow!("cannot write x: disk full"));
        let e = close(claimed(d.path()), r).unwrap_err();
        assert_eq!(
            format!("{e:#}"),
            "cannot write x: disk full",
            "the error is kept"
        );
        let m = read(d.path());
        assert_eq!(m.status, Some(Status::Failed));
        assert_eq!(m.error.as_deref(), Some("cannot write x: disk full"));
        let stop: anyhow::Error = Interrupted::Outputs { hint: "h".into() }.into();
        let e = close(claimed(d.path()), Err::<(), _>(stop)).unwrap_err();
        assert_eq!(error::kind(&e), Kind::Interrupted);
        let m = read(d.path());
        assert_eq!((m.status, m.error), (Some(Status::Interrupted), None));
        // A complete study's manifest stays as it is, and so does one nothing began.
        write(d.path(), Status::Complete);
        let _ = close(claimed(d.path()), Err::<(), _>(anyhow::anyhow!("late")));
        assert_eq!(read(d.path()).status, Some(Status::Complete));
        write(d.path(), Status::Running);
        let mut inv = Invocation::new(d.path());
        inv.resume = true;
        let c = open(&inv, Study::Streamed).unwrap();
        let _ = close(c, Err::<(), _>(anyhow::anyhow!("refused before any work")));
        assert_eq!(read(d.path()).status, Some(Status::Running));
    }

    #[test]
    fn a_new_study_interrupted_before_its_first_commit_leaves_nothing() {
        let d = tempfile::tempdir().unwrap();
        let out = d.path().join("new");
        let inv = Invocation::new(&out);
        let c = open(&inv, Study::Streamed).unwrap();
        begin(&c, &inv).unwrap();
        write(&out, Status::Running);
        let stop: anyhow::Error = Interrupted::Outputs { hint: "h".into() }.into();
        let e = close(c, Err::<(), _>(stop)).unwrap_err();
        assert_eq!(error::kind(&e), Kind::Interrupted);
        assert!(e.to_string().contains("nothing of it is left"), "{e}");
        assert!(!out.exists());
        // Its stop already set: it stops before writing anything.
        let c = open(&inv, Study::Streamed).unwrap();
        inv.stop.store(true, Ordering::Relaxed);
        let e = begin(&c, &inv).unwrap_err();
        assert_eq!(error::kind(&e), Kind::Interrupted);
        assert!(!out.exists());
    }
}
