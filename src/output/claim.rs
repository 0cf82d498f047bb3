//! One writer per study directory, and a `--force` that loses nothing.
//!
//! - **The lock**: `DIR/.ilcsweep.lock`, an advisory `flock` (fs4) held as long as this process
//!   writes the study, with the holder's PID as text. The kernel releases it when its holder
//!   dies, so a file left by a killed process means nothing: only the lock does. Whole studies,
//!   resumes and `--force` take it exclusive; the shards of a tune, which share one directory,
//!   take it shared. The thread that holds a directory's lock takes it again (a merge
//!   finishing its study); another thread of the process is a second writer. The file itself is never removed (removing it would let two
//!   processes lock two different files), except with a directory this invocation created and
//!   rolls back.
//! - **The old study** under `--force` is moved into `DIR/.ilcsweep-replaced/` just before the
//!   new one first writes ([`Claim::begin`]), deleted once the new study commits its first
//!   chunk or completes ([`Claim::committed`], [`Claim::complete`]), and moved back if the new
//!   one fails or is interrupted before that ([`Claim::fail`]); a completed study removes a
//!   leftover one.

use std::fs::File;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use anyhow::Context;

use crate::output::store::own_entries;
pub use crate::output::store::{LOCK_FILE, REPLACED_DIR};
use crate::setup::config::ConfigError;
use crate::study::manifest::{Manifest, Status};

/// How a study directory is locked.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LockMode {
    /// One writer: a whole study, a resume, `--force`, a merge's `--out`.
    Exclusive,
    /// The shards of a tune writing one directory together.
    Shared,
}

/// A lock this process holds (its open lock file).
struct Held {
    dir: PathBuf,
    file: File,
    mode: LockMode,
    count: usize,
    /// The thread that took it: only that one takes it again (a merge finishing its study);
    /// another thread of this process is a second writer.
    thread: std::thread::ThreadId,
}

static HELD: Mutex<Vec<Held>> = Mutex::new(Vec::new());

fn held() -> std::sync::MutexGuard<'static, Vec<Held>> {
    HELD.lock().unwrap_or_else(|e| e.into_inner())
}

/// A handle on the lock of a study directory; the lock is released when this process's last
/// handle on it drops.
pub struct StudyLock {
    dir: PathBuf,
    /// This process held the lock already (the outer handle does the directory's work).
    pub nested: bool,
}

impl StudyLock {
    /// Locks the existing directory `dir`, or refuses with one line naming `what` (e.g.
    /// `--resume out/run`) and the holder's PID (a usage error: exit code 2).
    pub fn take(dir: &Path, mode: LockMode, what: &str) -> anyhow::Result<StudyLock> {
        let key = dir
            .canonicalize()
            .with_context(|| format!("cannot open {}", dir.display()))?;
        let mut all = held();
        if let Some(h) = all.iter_mut().find(|h| h.dir == key) {
            if h.thread != std::thread::current().id() {
                return Err(refusal(what, Some(std::process::id())));
            }
            if mode == LockMode::Exclusive && h.mode == LockMode::Shared {
                try_lock(&h.file, mode, &dir.join(LOCK_FILE), what)?;
                h.mode = mode;
            }
            h.count += 1;
            return Ok(StudyLock {
                dir: key,
                nested: true,
            });
        }
        let file = open_locked(dir, mode, what)?;
        all.push(Held {
            dir: key.clone(),
            file,
            mode,
            count: 1,
            thread: std::thread::current().id(),
        });
        Ok(StudyLock {
            dir: key,
            nested: false,
        })
    }
}

impl Drop for StudyLock {
    fn drop(&mut self) {
        let mut all = held();
        if let Some(i) = all.iter().position(|h| h.dir == self.dir) {
            all[i].count -= 1;
            if all[i].count == 0 {
                all.remove(i);
            }
        }
    }
}

/// Opens and locks `dir/.ilcsweep.lock` (created if absent) and writes this process's PID in
/// it; locks again when the file was replaced between the open and the lock.
fn open_locked(dir: &Path, mode: LockMode, what: &str) -> anyhow::Result<File> {
    let path = dir.join(LOCK_FILE);
    loop {
        let file = std::fs::OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .with_context(|| format!("cannot open {}", path.display()))?;
        try_lock(&file, mode, &path, what)?;
        if !same_file(&file, &path) {
            continue;
        }
        write_pid(&file).with_context(|| format!("cannot write {}", path.display()))?;
        return Ok(file);
    }
}

fn try_lock(file: &File, mode: LockMode, path: &Path, what: &str) -> anyhow::Result<()> {
    let r = match mode {
        LockMode::Exclusive => fs4::FileExt::try_lock(file),
        LockMode::Shared => fs4::FileExt::try_lock_shared(file),
    };
    match r {
        Ok(()) => Ok(()),
        Err(fs4::TryLockError::WouldBlock) => Err(refusal(what, holder(path))),
        Err(fs4::TryLockError::Error(e)) => {
            // A file system without flock (some cluster file systems): the study runs, unlocked.
            crate::engine::notes::note(&format!(
                "warning: cannot lock {} ({e}): a second writer of this study would not be refused",
                path.display()
            ));
            Ok(())
        }
    }
}

/// The refusal of a second writer: one line naming `what` and the holder's PID (a usage
/// error: exit code 2).
fn refusal(what: &str, pid: Option<u32>) -> anyhow::Error {
    ConfigError::Usage(format!(
        "{what}: the study there is being written by another ilcsweep ({}); wait for it to finish, or stop it",
        pid.map_or("PID unknown".into(), |p| format!("PID {p}"))
    ))
    .into()
}

/// Whether `file` is still the file at `path` (not removed or replaced since it was opened).
#[cfg(unix)]
fn same_file(file: &File, path: &Path) -> bool {
    use std::os::unix::fs::MetadataExt;
    match (file.metadata(), std::fs::metadata(path)) {
        (Ok(a), Ok(b)) => a.dev() == b.dev() && a.ino() == b.ino(),
        _ => false,
    }
}

#[cfg(not(unix))]
fn same_file(_: &File, path: &Path) -> bool {
    path.exists()
}

/// Writes this process's PID at the start of the lock file (fixed width, so that the shards
/// sharing a lock overwrite each other whole).
fn write_pid(file: &File) -> std::io::Result<()> {
    use std::io::{Seek, SeekFrom, Write};
    let mut f = file;
    f.seek(SeekFrom::Start(0))?;
    f.write_all(format!("{:<20}\n", std::process::id()).as_bytes())
}

/// The PID written in the lock file at `path` (waiting a moment for a holder that has just
/// locked it to write its PID).
fn holder(path: &Path) -> Option<u32> {
    for _ in 0..20 {
        let text = std::fs::read_to_string(path).unwrap_or_default();
        if let Ok(pid) = text.trim().parse() {
            return Some(pid);
        }
        std::thread::sleep(std::time::Duration::from_millis(10));
    }
    None
}

/// What an invocation does with its directory.
#[derive(Clone, Debug)]
pub struct ClaimSpec {
    /// `None`: no lock (a dry run only reads).
    pub mode: Option<LockMode>,
    /// How the refusals name the directory (`--out DIR`, `--resume DIR`).
    pub what: String,
    /// `--force`: the study there is set aside at [`Claim::begin`].
    pub replace: bool,
    /// A new study (not a resume): rolled back when it fails before its first commit.
    pub new_study: bool,
    /// A merge: nothing is committed before it completes.
    pub commits_at_end: bool,
}

/// What [`Claim::fail`] did.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Rolled {
    /// The study had not begun: it wrote nothing.
    Untouched,
    /// The new study's files are gone (and its directory, if it made it); `restored`: the old
    /// study set aside is back.
    Back { restored: bool },
    /// What the study wrote stays (it committed something, or it is a resume): its manifest
    /// says why it stopped.
    Kept,
}

#[derive(Default)]
struct State {
    lock: Option<StudyLock>,
    began: bool,
    created: bool,
    aside: bool,
    closed: bool,
}

/// This invocation's claim on its study directory: its lock, and the old study `--force` set
/// aside. Dropped without [`complete`](Claim::complete) or [`fail`](Claim::fail) (a panic), it
/// fails.
pub struct Claim {
    root: PathBuf,
    spec: ClaimSpec,
    state: Mutex<State>,
    committed: AtomicBool,
}

impl Claim {
    /// Claims `root`: locks it now if it exists (before any check reads it or `--force` touches
    /// it), else at [`begin`](Claim::begin), which creates it. Another process writing the
    /// study there is refused (exit code 2).
    pub fn open(root: &Path, spec: ClaimSpec) -> anyhow::Result<Claim> {
        let mut state = State::default();
        if let (Some(mode), true) = (spec.mode, root.is_dir()) {
            match StudyLock::take(root, mode, &spec.what) {
                Ok(l) => state.lock = Some(l),
                Err(e) if e.downcast_ref::<ConfigError>().is_some() => return Err(e),
                // A directory where the lock file cannot be made (read-only): any refusal of
                // the study comes first; `begin` takes the lock or fails.
                Err(_) => {}
            }
        }
        Ok(Claim {
            root: root.to_path_buf(),
            spec,
            state: Mutex::new(state),
            committed: AtomicBool::new(false),
        })
    }

    fn state(&self) -> std::sync::MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// Whether this claim does the directory's work (it locks it exclusively, and no outer
    /// claim of this process does).
    fn owner(&self, s: &State) -> bool {
        self.spec.mode == Some(LockMode::Exclusive) && s.lock.as_ref().is_some_and(|l| !l.nested)
    }

    /// Just before the study first writes: creates the directory (and locks it), and under
    /// `--force` moves the old study's files aside. Once; later calls do nothing.
    pub fn begin(&self) -> anyhow::Result<()> {
        let mut s = self.state();
        if s.began {
            return Ok(());
        }
        if !self.root.exists() {
            std::fs::create_dir_all(&self.root)
                .with_context(|| format!("{}: cannot create directory", self.spec.what))?;
            s.created = true;
        }
        if let (Some(mode), false) = (self.spec.mode, s.lock.is_some()) {
            s.lock = Some(StudyLock::take(&self.root, mode, &self.spec.what)?);
        }
        s.began = true;
        if self.spec.replace && self.owner(&s) {
            s.aside = set_aside(&self.root)?;
        }
        Ok(())
    }

    /// After each chunk the study commits: the first removes the old study (a merge's chunks
    /// count only once it completes).
    pub fn committed(&self) {
        if self.spec.commits_at_end || self.committed.swap(true, Ordering::SeqCst) {
            return;
        }
        let s = self.state();
        if self.owner(&s) {
            remove_replaced(&self.root);
        }
    }

    /// The study completed: the old study (or a leftover one) is removed, the lock released.
    pub fn complete(self) {
        self.committed.store(true, Ordering::SeqCst);
        let mut s = self.state();
        if self.owner(&s) {
            remove_replaced(&self.root);
        }
        s.closed = true;
    }

    /// The study failed or was interrupted. Before its first commit, a new study's files are
    /// removed and the old study set aside comes back; otherwise what it wrote stays, less its
    /// temporary `.partial` files.
    pub fn fail(&self) -> anyhow::Result<Rolled> {
        let mut s = self.state();
        s.closed = true;
        if !s.began {
            return Ok(Rolled::Untouched);
        }
        let owner = self.owner(&s);
        remove_partials(&self.root, owner)?;
        if !owner || !self.spec.new_study || self.committed.load(Ordering::SeqCst) {
            return Ok(Rolled::Kept);
        }
        for p in own_entries(&self.root) {
            remove(&p)?;
        }
        let restored = s.aside;
        if s.aside {
            restore(&self.root)?;
        }
        if s.created && only_lock_left(&self.root) {
            std::fs::remove_dir_all(&self.root)
                .with_context(|| format!("cannot remove {}", self.root.display()))?;
            s.lock = None;
        }
        Ok(Rolled::Back { restored })
    }

    /// Whether this claim locks its directory exclusively (the manifest there is its study's).
    pub fn exclusive(&self) -> bool {
        self.spec.mode == Some(LockMode::Exclusive)
    }

    /// The directory claimed.
    pub fn root(&self) -> &Path {
        &self.root
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        if !self.state().closed {
            let _ = self.fail();
        }
    }
}

fn remove(p: &Path) -> anyhow::Result<()> {
    let r = if p.is_dir() {
        std::fs::remove_dir_all(p)
    } else {
        std::fs::remove_file(p)
    };
    r.with_context(|| format!("cannot remove {}", p.display()))
}

/// Moves the study in `root` into `root/.ilcsweep-replaced/`; returns whether one is there.
/// A leftover from an earlier `--force` cut short is the old study unless the study in `root`
/// committed something since (then the leftover goes).
fn set_aside(root: &Path) -> anyhow::Result<bool> {
    let aside = root.join(REPLACED_DIR);
    let current = own_entries(root);
    if aside.exists() {
        if !has_commits(root) {
            for p in &current {
                remove(p)?;
            }
            return Ok(true);
        }
        remove(&aside)?;
    }
    if current.is_empty() {
        return Ok(false);
    }
    std::fs::create_dir(&aside).with_context(|| format!("cannot create {}", aside.display()))?;
    for p in &current {
        let to = aside.join(p.file_name().unwrap_or_default());
        std::fs::rename(p, &to).with_context(|| format!("--force: cannot move {}", p.display()))?;
    }
    Ok(true)
}

/// Moves the old study back from `root/.ilcsweep-replaced/`.
fn restore(root: &Path) -> anyhow::Result<()> {
    let aside = root.join(REPLACED_DIR);
    let entries =
        std::fs::read_dir(&aside).with_context(|| format!("cannot read {}", aside.display()))?;
    for e in entries {
        let e = e.with_context(|| format!("cannot read {}", aside.display()))?;
        let to = root.join(e.file_name());
        std::fs::rename(e.path(), &to)
            .with_context(|| format!("cannot move {} back", e.path().display()))?;
    }
    remove(&aside)
}

/// Removes `root/.ilcsweep-replaced/` if it is there (a failure is a warning: the new study
/// goes on).
fn remove_replaced(root: &Path) {
    let aside = root.join(REPLACED_DIR);
    if aside.exists() {
        if let Err(e) = remove(&aside) {
            crate::engine::notes::note(&format!("warning: {e:#}; remove it yourself"));
        }
    }
}

/// Removes the temporary files in `root`: for its owner every `.partial` there and every
/// `.tmp` in `chunks/` (a commit cut short), else this process's `.partial` files (a shard's in
/// a shared directory). A full disk gets its room back for the manifest.
fn remove_partials(root: &Path, owner: bool) -> anyhow::Result<()> {
    let mine = format!(".{}.partial", std::process::id());
    let names = |dir: &Path| -> Vec<(String, PathBuf)> {
        std::fs::read_dir(dir).map_or_else(
            |_| Vec::new(),
            |d| {
                d.flatten()
                    .map(|e| (e.file_name().to_string_lossy().into_owned(), e.path()))
                    .collect()
            },
        )
    };
    for (name, p) in names(root) {
        if name.ends_with(&mine) || (owner && name.ends_with(".partial")) {
            remove(&p)?;
        }
    }
    if owner && root.join("chunks").is_dir() {
        for (name, p) in names(&root.join("chunks")) {
            if name.ends_with(".tmp") {
                remove(&p)?;
            }
        }
    }
    Ok(())
}

fn only_lock_left(root: &Path) -> bool {
    std::fs::read_dir(root).is_ok_and(|d| d.flatten().all(|e| e.file_name() == LOCK_FILE))
}

/// Whether the study in `root` has committed something: it is complete, or it has chunk
/// states and is not a merge in progress (which commits only once complete).
fn has_commits(root: &Path) -> bool {
    let status = std::fs::read_to_string(root.join("manifest.json"))
        .ok()
        .map(|t| Manifest::parse(&t, "manifest.json").map(|m| m.status));
    match status {
        Some(Ok(Some(Status::Complete))) => true,
        None | Some(Ok(Some(Status::Merging))) => false,
        _ => has_states(&root.join("chunks")) || rounds_have_states(&root.join("rounds")),
    }
}

fn has_states(chunks: &Path) -> bool {
    std::fs::read_dir(chunks).is_ok_and(|d| {
        d.flatten()
            .any(|e| e.file_name().to_string_lossy().ends_with(".state"))
    })
}

fn rounds_have_states(rounds: &Path) -> bool {
    std::fs::read_dir(rounds)
        .is_ok_and(|d| d.flatten().any(|e| has_states(&e.path().join("chunks"))))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    fn spec(replace: bool) -> ClaimSpec {
        ClaimSpec {
            mode: Some(LockMode::Exclusive),
            what: "--out d".into(),
            replace,
            new_study: true,
            commits_at_end: false,
        }
    }

    fn old_study(dir: &Path) {
        std::fs::create_dir_all(dir.join("chunks")).unwrap();
        std::fs::write(dir.join("manifest.json"), b"old manifest").unwrap();
        std::fs::write(dir.join("chunks/000000.state"), b"old state").unwrap();
        std::fs::write(dir.join("notes.txt"), b"mine").unwrap();
    }

    #[test]
    fn a_lock_held_elsewhere_is_refused_with_the_holders_pid_and_a_stale_file_is_not() {
        let d = tempfile::tempdir().unwrap();
        // A stale lock file (its holder is gone): taken over.
        std::fs::write(d.path().join(LOCK_FILE), b"999999999\n").unwrap();
        let lock = StudyLock::take(d.path(), LockMode::Exclusive, "--out d").unwrap();
        assert!(!lock.nested);
        let text = std::fs::read_to_string(d.path().join(LOCK_FILE)).unwrap();
        assert_eq!(text.trim(), std::process::id().to_string());
        // This thread again: nested, not refused; another thread of this process: refused.
        let again = StudyLock::take(d.path(), LockMode::Exclusive, "--out d").unwrap();
        assert!(again.nested);
        drop(again);
        let dir = d.path().to_path_buf();
        let other = std::thread::spawn(move || {
            StudyLock::take(&dir, LockMode::Exclusive, "--out d").map(|_| ())
        });
        let err = other.join().unwrap().unwrap_err().to_string();
        assert!(
            err.contains(&format!("PID {}", std::process::id())),
            "{err}"
        );
        drop(lock);
        // Another open file description holding it: refused, naming the PID in the file.
        let other = File::open(d.path().join(LOCK_FILE)).unwrap();
        fs4::FileExt::try_lock_shared(&other).unwrap();
        let err = StudyLock::take(d.path(), LockMode::Exclusive, "--resume d")
            .err()
            .unwrap();
        assert!(
            matches!(
                err.downcast_ref::<ConfigError>(),
                Some(ConfigError::Usage(_))
            ),
            "{err}"
        );
        let msg = err.to_string();
        assert!(
            msg.starts_with("--resume d: ") && msg.contains(&format!("PID {}", std::process::id())),
            "{msg}"
        );
        // A shared lock beside another shared one is granted.
        let shared = StudyLock::take(d.path(), LockMode::Shared, "--out d").unwrap();
        drop(shared);
        drop(other);
        StudyLock::take(d.path(), LockMode::Exclusive, "--out d").unwrap();
    }

    #[test]
    fn force_sets_the_old_study_aside_and_brings_it_back_when_nothing_was_committed() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path().join("s");
        old_study(&root);
        let c = Claim::open(&root, spec(true)).unwrap();
        assert_eq!(
            names(&root),
            [LOCK_FILE, "chunks", "manifest.json", "notes.txt"],
            "nothing moves before begin"
        );
        c.begin().unwrap();
        assert_eq!(names(&root), [REPLACED_DIR, LOCK_FILE, "notes.txt"]);
        std::fs::create_dir(root.join("chunks")).unwrap();
        std::fs::write(root.join("manifest.json"), b"new").unwrap();
        std::fs::write(root.join("trials.csv.partial"), b"new").unwrap();
        assert_eq!(c.fail().unwrap(), Rolled::Back { restored: true });
        assert_eq!(
            names(&root),
            [LOCK_FILE, "chunks", "manifest.json", "notes.txt"]
        );
        assert_eq!(
            std::fs::read(root.join("manifest.json")).unwrap(),
            b"old manifest"
        );
        assert_eq!(
            std::fs::read(root.join("chunks/000000.state")).unwrap(),
            b"old state"
        );
    }

    #[test]
    fn the_first_commit_removes_the_old_study_and_a_failure_after_it_keeps_the_new_one() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path().join("s");
        old_study(&root);
        let c = Claim::open(&root, spec(true)).unwrap();
        c.begin().unwrap();
        std::fs::write(root.join("manifest.json"), b"new").unwrap();
        std::fs::write(root.join("x.123.partial"), b"t").unwrap();
        c.committed();
        assert_eq!(
            names(&root),
            [LOCK_FILE, "manifest.json", "notes.txt", "x.123.partial"]
        );
        assert_eq!(c.fail().unwrap(), Rolled::Kept);
        assert_eq!(names(&root), [LOCK_FILE, "manifest.json", "notes.txt"]);
    }

    #[test]
    fn a_new_directory_rolled_back_goes_and_a_completed_study_removes_a_leftover() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path().join("new");
        let c = Claim::open(&root, spec(false)).unwrap();
        assert!(!root.exists(), "nothing made before begin");
        c.begin().unwrap();
        std::fs::write(root.join("manifest.json"), b"new").unwrap();
        assert_eq!(c.fail().unwrap(), Rolled::Back { restored: false });
        assert!(!root.exists());
        // A leftover of a --force cut short, under a study that committed: removed at the end.
        old_study(&root);
        std::fs::create_dir(root.join(REPLACED_DIR)).unwrap();
        let resume = ClaimSpec {
            new_study: false,
            ..spec(false)
        };
        let c = Claim::open(&root, resume).unwrap();
        c.begin().unwrap();
        c.complete();
        assert_eq!(
            names(&root),
            [LOCK_FILE, "chunks", "manifest.json", "notes.txt"]
        );
    }

    #[test]
    fn a_leftover_old_study_is_kept_when_the_study_over_it_committed_nothing() {
        let d = tempfile::tempdir().unwrap();
        let root = d.path().join("s");
        old_study(&root);
        // As a --force killed before its first commit leaves it: the old study aside, the new
        // one's manifest (no chunk states) in place.
        let aside = root.join(REPLACED_DIR);
        std::fs::create_dir(&aside).unwrap();
        std::fs::rename(root.join("chunks"), aside.join("chunks")).unwrap();
        std::fs::rename(root.join("manifest.json"), aside.join("manifest.json")).unwrap();
        std::fs::write(root.join("manifest.json"), b"crashed").unwrap();
        let c = Claim::open(&root, spec(true)).unwrap();
        c.begin().unwrap();
        assert_eq!(names(&root), [REPLACED_DIR, LOCK_FILE, "notes.txt"]);
        assert_eq!(c.fail().unwrap(), Rolled::Back { restored: true });
        assert_eq!(
            std::fs::read(root.join("manifest.json")).unwrap(),
            b"old manifest"
        );
    }
}
