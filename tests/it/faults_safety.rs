//! Studies that never lose data (issue 24, items 2, 3, 5), through the real binary: `--force`
//! runs every check before it touches the old study, sets it aside until the new one commits
//! and puts it back when the new one fails or is interrupted first; a merge never writes into
//! its inputs and leaves no `--out` when it fails; one writer per study directory (a lock naming
//! its holder's PID, shared by a tune's shards, taken over from a killed process); exit code 130
//! for a signal at any moment, and a manifest that says `interrupted` or `failed` (with the
//! error), never `running`, once the process is gone; a full disk named, resumed byte for byte.

use std::path::{Path, PathBuf};
use std::process::{Child, Command as Proc, Stdio};
use std::time::{Duration, Instant};

use crate::common::{
    bin, child, code_err, manifest, merge, ok, resume, run_out, same_files, snapshot, states,
    SMALL_TUNE,
};

const LOCK: &str = ".ilcsweep.lock";
const REPLACED: &str = ".ilcsweep-replaced";
const RUN_FILES: [&str; 5] = [
    "trials.csv",
    "summary.csv",
    "summary.json",
    "convergence.svg",
    "hist_t_track.svg",
];

/// A run of `arms` arms × `trials` trials of T = `t_end` s in chunks of `chunk`, its engine and
/// quiet flag left to the caller.
fn base(arms: &str, trials: &str, t_end: &str, chunk: &str) -> Vec<String> {
    let t = format!("sim.t_end={t_end}");
    [
        "run", "--arms", arms, "--trials", trials, "--set", &t, "--chunk", chunk,
    ]
    .map(String::from)
    .to_vec()
}

fn cpu(mut args: Vec<String>) -> Vec<String> {
    args.extend(["--backend", "cpu", "-q"].map(String::from));
    args
}

/// A small run (CPU, 2 trials, T = 0.2 s) of `arms` arms in chunks of `chunk`.
fn run_args(arms: &str, chunk: &str) -> Vec<String> {
    cpu(base(arms, "2", "0.2", chunk))
}

/// A run long enough to be caught while it runs (T = `t_end` s, 3 trials).
fn long_args(arms: &str, chunk: &str, t_end: &str) -> Vec<String> {
    cpu(base(arms, "3", t_end, chunk))
}

/// Every temporary file (`.partial`, `.tmp`) under `dir`.
fn temporaries(dir: &Path) -> Vec<String> {
    snapshot(dir)
        .into_keys()
        .filter(|k| k.contains(".partial") || k.ends_with(".tmp"))
        .collect()
}

/// Asserts a refusal of bad input: exit code 2 and one line on stderr containing `needle`.
fn one_line_2(code: Option<i32>, err: &str, needle: &str) {
    assert_eq!(code, Some(2), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "not one line: {err}");
    assert!(err.contains(needle), "{err:?} lacks {needle:?}");
    assert!(!err.contains("panicked"), "{err}");
}

/// Starts `args` into `out` in the background (stderr piped).
fn start(args: &[String], out: &Path) -> Child {
    child()
        .args(args)
        .arg("--out")
        .arg(out)
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap()
}

/// Waits until `cond` holds, failing if `c` ends first or after two minutes.
fn wait_for(c: &mut Child, what: &str, cond: impl Fn() -> bool) {
    let t0 = Instant::now();
    while !cond() {
        assert!(
            t0.elapsed() < Duration::from_secs(120),
            "{what}: no progress"
        );
        if let Some(s) = c.try_wait().unwrap() {
            panic!("{what}: the child ended first ({s})");
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}

fn signal(c: &Child, sig: &str) {
    Proc::new("kill")
        .args([sig, &c.id().to_string()])
        .status()
        .unwrap();
}

/// Waits for `c`; returns its exit code and stderr.
fn finish(c: Child) -> (Option<i32>, String) {
    let (status, err) = finish_status(c);
    (status.code(), err)
}

fn finish_status(c: Child) -> (std::process::ExitStatus, String) {
    let o = c.wait_with_output().unwrap();
    (o.status, String::from_utf8_lossy(&o.stderr).into_owned())
}

/// Whether `status` is a death by the signal `sig` (`-INT`, `-TERM`): what a signal sent at
/// once after the spawn does when it comes before `main` (the dynamic loader's first
/// millisecond or so, which no handler of the program can cover; measured on this machine:
/// most signals sent by `kill` right after the spawn). The program then wrote nothing.
fn killed_before_main(status: std::process::ExitStatus, sig: &str) -> bool {
    use std::os::unix::process::ExitStatusExt;
    let n = match sig {
        "-INT" => 2,
        "-TERM" => 15,
        _ => 0,
    };
    status.signal() == Some(n)
}

#[test]
fn force_refused_by_any_check_leaves_the_old_study_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let old = d.path().join("old");
    let args = run_args("64", "16");
    ok(&args, &[], &old);
    let before = snapshot(&old);
    let huge = cpu(base("4000000000", "100", "0.2", "16"));
    let gpu = base("64", "2", "0.2", "16");
    // (the command, what is added to it, what the refusal names, its exit code if only one)
    type Case<'a> = (&'a [String], &'a [&'a str], &'a str, Option<i32>);
    let cases: [Case; 5] = [
        (&args, &["--shard", "5/4"], "--shard 5/4", Some(2)),
        (&huge, &["--rows", "csv"], "disk", Some(2)),
        (&args, &["--set", "sim.t_end=-1"], "sim.t_end", Some(2)),
        (
            &args,
            &["--set", "sim.no_such_key=1"],
            "no_such_key",
            Some(2),
        ),
        // No adapter 7 here (nor, on a machine without one, a GPU): refused, 2 or 1.
        (
            &gpu,
            &["--backend", "gpu", "--adapter", "7", "-q"],
            "",
            None,
        ),
    ];
    for (args, extra, needle, code) in cases {
        let mut extra = extra.to_vec();
        extra.push("--force");
        let (got, err) = code_err(&run_out(args, &extra, &old));
        match code {
            Some(_) => one_line_2(got, &err, needle),
            None => {
                assert!(matches!(got, Some(1 | 2)), "{extra:?}: {got:?} {err}");
                assert_eq!(err.trim_end().lines().count(), 1, "{err}");
            }
        }
        assert!(before == snapshot(&old), "{extra:?} touched the old study");
        assert!(!old.join(REPLACED).exists());
    }
    // A sweep and a tune refused with --force over it leave it too.
    let sweep: Vec<String> = [
        "sweep",
        "--grid",
        "gama=50,100",
        "--backend",
        "cpu",
        "--force",
    ]
    .map(String::from)
    .to_vec();
    let (got, err) = code_err(&run_out(&sweep, &[], &old));
    one_line_2(got, &err, "gama");
    let tune: Vec<String> = [
        "tune",
        "--space",
        "gamma=400:20",
        "--backend",
        "cpu",
        "--force",
    ]
    .map(String::from)
    .to_vec();
    let (got, err) = code_err(&run_out(&tune, &[], &old));
    one_line_2(got, &err, "--space gamma=400:20");
    assert!(before == snapshot(&old));
}

#[test]
fn force_that_succeeds_is_a_fresh_run_and_leaves_nothing_aside() {
    let d = tempfile::tempdir().unwrap();
    let (old, fresh) = (d.path().join("old"), d.path().join("fresh"));
    let args = run_args("64", "16");
    ok(&run_args("128", "16"), &["--seed", "5"], &old);
    // A leftover of an earlier --force cut short: a completed study removes it.
    std::fs::create_dir(old.join(REPLACED)).unwrap();
    std::fs::write(old.join(REPLACED).join("manifest.json"), b"older").unwrap();
    std::fs::write(old.join("notes.txt"), b"the user's").unwrap();
    ok(&args, &[], &fresh);
    ok(&args, &["--force"], &old);
    same_files(&fresh, &old, &RUN_FILES);
    assert!(!old.join(REPLACED).exists());
    assert_eq!(states(&old), 4, "the old study's 8 chunks are gone");
    assert_eq!(std::fs::read(old.join("notes.txt")).unwrap(), b"the user's");
    assert_eq!(manifest(&old)["config"]["sim"]["seed"], 1);
    // The lock file alone does not make a directory "not empty".
    let empty = d.path().join("empty");
    std::fs::create_dir(&empty).unwrap();
    std::fs::write(empty.join(LOCK), b"12345\n").unwrap();
    ok(&args, &[], &empty);
    same_files(&fresh, &empty, &RUN_FILES);
}

#[test]
fn force_interrupted_before_its_first_commit_puts_the_old_study_back() {
    let d = tempfile::tempdir().unwrap();
    let old = d.path().join("old");
    ok(&run_args("64", "16"), &[], &old);
    let before = snapshot(&old);
    // One chunk of many arms: nothing is committed for seconds.
    let mut long = long_args("60000", "60000", "2");
    long.push("--force".into());
    for sig in ["-INT", "-TERM"] {
        let mut c = start(&long, &old);
        wait_for(&mut c, "the old study set aside", || {
            old.join(REPLACED).exists()
        });
        signal(&c, sig);
        let (code, err) = finish(c);
        assert_eq!(code, Some(130), "{sig}: {err}");
        assert!(err.contains("is back as it was"), "{sig}: {err}");
        assert!(before == snapshot(&old), "{sig}: the old study is not back");
        assert!(!old.join(REPLACED).exists());
    }
    // At once: whatever the moment (before `main` too), the old study is there after.
    let c = start(&long, &old);
    signal(&c, "-INT");
    let (status, err) = finish_status(c);
    assert!(
        status.code() == Some(130) || killed_before_main(status, "-INT"),
        "{status:?}: {err}"
    );
    assert!(before == snapshot(&old));
}

/// `run --shard I/N` for I in 1..=n into `dir/sI`.
fn shards(dir: &Path, n: u32) -> Vec<PathBuf> {
    let args = run_args("90", "8");
    (1..=n)
        .map(|i| {
            let s = dir.join(format!("s{i}"));
            ok(&args, &["--shard", &format!("{i}/{n}")], &s);
            s
        })
        .collect()
}

#[test]
fn merge_into_one_of_its_inputs_is_refused_and_every_shard_stays() {
    let d = tempfile::tempdir().unwrap();
    let s = shards(d.path(), 2);
    let before: Vec<_> = s.iter().map(|x| snapshot(x)).collect();
    let ins: Vec<&Path> = s.iter().map(|x| x.as_path()).collect();
    let spelled = s[0].join("..").join("s1");
    let cases: [(PathBuf, &[&str], &str); 5] = [
        (s[0].clone(), &[], "is the input"),
        (s[0].clone(), &["--force"], "is the input"),
        (spelled, &["--force"], "is the input"),
        (s[1].join("merged"), &[], "is inside the input"),
        (d.path().to_path_buf(), &["--force"], "holds the input"),
    ];
    for (out, extra, needle) in cases {
        let (code, err) = code_err(&merge(&ins, &out, extra));
        one_line_2(code, &err, needle);
        assert!(err.contains("merge --out"), "{err}");
        for (x, b) in s.iter().zip(&before) {
            assert!(*b == snapshot(x), "{} changed", x.display());
        }
    }
    assert!(!s[1].join("merged").exists());
}

#[test]
fn a_failed_merge_leaves_no_out_and_names_the_missing_shards() {
    let d = tempfile::tempdir().unwrap();
    let s = shards(d.path(), 4);
    let out = d.path().join("m");
    let (s1, s3, s4) = (s[0].as_path(), s[2].as_path(), s[3].as_path());
    let (code, err) = code_err(&merge(&[s1, s3], &out, &[]));
    one_line_2(code, &err, "shards 2/4, 4/4 not given");
    assert!(!out.exists());
    // A partial merge says which shards it holds: the one missing beside it is named.
    let p13 = d.path().join("p13");
    let (code, err) = code_err(&merge(&[s1, s3], &p13, &["--partial"]));
    assert_eq!(code, Some(0), "{err}");
    let (code, err) = code_err(&merge(&[p13.as_path(), s4], &out, &[]));
    one_line_2(code, &err, "(shards 2/4 not given;");
    assert!(!out.exists());
    // A damaged chunk in a shard: the merge fails, leaves no --out, and with --force puts back
    // the study that was there.
    let damaged = s[1]
        .join("chunks")
        .join(format!("{:06}.state", first_chunk(&s[1])));
    let good = std::fs::read(&damaged).unwrap();
    std::fs::write(&damaged, b"ILCSTATE\x02\x00\x00\x00\xff\xff").unwrap();
    let ins: Vec<&Path> = s.iter().map(|x| x.as_path()).collect();
    let (code, err) = code_err(&merge(&ins, &out, &[]));
    assert!(matches!(code, Some(1 | 2)), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(err.contains(".state"), "{err}");
    assert!(!out.exists(), "a failed merge left {}", out.display());
    let old = d.path().join("old");
    ok(&run_args("64", "16"), &[], &old);
    let before = snapshot(&old);
    let (code, err) = code_err(&merge(&ins, &old, &["--force"]));
    assert!(matches!(code, Some(1 | 2)), "{err}");
    assert!(
        before == snapshot(&old),
        "the study --force replaced is not back"
    );
    // Mended, the same merge succeeds and removes what --force set aside.
    std::fs::write(&damaged, good).unwrap();
    let (code, err) = code_err(&merge(&ins, &old, &["--force"]));
    assert_eq!(code, Some(0), "{err}");
    assert!(!old.join(REPLACED).exists());
    assert_eq!(manifest(&old)["status"], "complete");
}

/// The first chunk a shard holds.
fn first_chunk(shard: &Path) -> u64 {
    manifest(shard)["shard"]["chunks"][0].as_u64().unwrap()
}

#[test]
fn a_second_writer_is_refused_naming_the_pid_and_a_killed_ones_lock_is_taken_over() {
    let d = tempfile::tempdir().unwrap();
    let mut args = long_args("40000", "2000", "2");
    args.extend(["--rows", "none"].map(String::from));
    let reference = d.path().join("reference");
    ok(&args, &[], &reference);
    let files = ["summary.csv", "summary.json", "convergence.svg"];
    let out = d.path().join("r");
    let mut c = start(&args, &out);
    wait_for(&mut c, "its manifest", || {
        out.join("manifest.json").exists()
    });
    let pid = format!("PID {}", c.id());
    for extra in [&["--resume"][..], &["--force", "--out"][..]] {
        let mut cmd = bin();
        if extra[0] == "--resume" {
            cmd.args(["run", "--resume"]).arg(&out);
        } else {
            cmd.args(&args).args(extra).arg(&out);
        }
        let o = cmd.output().unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        one_line_2(o.status.code(), &err, &pid);
        assert!(
            c.try_wait().unwrap().is_none(),
            "the first run ended too soon"
        );
    }
    let (code, err) = finish(c);
    assert_eq!(code, Some(0), "{err}");
    same_files(&reference, &out, &files);
    // A run killed with -9 leaves its lock file: it means nothing, and resume takes it over.
    let killed = d.path().join("killed");
    let mut c = start(&args, &killed);
    wait_for(&mut c, "a first commit", || states(&killed) >= 1);
    signal(&c, "-KILL");
    let (code, _) = finish(c);
    assert_eq!(code, None, "killed by a signal");
    assert!(killed.join(LOCK).exists());
    let o = resume("run", &killed);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&reference, &killed, &files);
}

/// What the tunes here add to [`SMALL_TUNE`] (T left to the caller).
const TUNE_EXTRA: [&str; 4] = ["--chunk", "5", "--backend", "cpu"];

/// [`SMALL_TUNE`] with [`TUNE_EXTRA`] and `extra`.
fn tune_args(extra: &[&str]) -> Vec<String> {
    SMALL_TUNE
        .iter()
        .chain(&TUNE_EXTRA)
        .chain(extra)
        .map(|s| s.to_string())
        .collect()
}

#[test]
fn two_tune_shards_at_once_share_one_directory() {
    let d = tempfile::tempdir().unwrap();
    let (whole, sh) = (d.path().join("whole"), d.path().join("sharded"));
    let tune = tune_args(&["--set", "sim.t_end=2"]);
    ok(&tune, &["-q"], &whole);
    let dry = || {
        let o = bin()
            .args(["tune", "--dry-run", "--resume"])
            .arg(&sh)
            .output()
            .unwrap();
        String::from_utf8_lossy(&o.stdout)
            .lines()
            .last()
            .unwrap_or_default()
            .to_string()
    };
    let mut passes = 0;
    loop {
        let both: Vec<Child> = (1..=2)
            .map(|i| {
                let mut a = tune.clone();
                a.extend(["-q".to_string(), "--shard".into(), format!("{i}/2")]);
                start(&a, &sh)
            })
            .collect();
        for c in both {
            let (code, err) = finish(c);
            assert_eq!(code, Some(0), "{err}");
        }
        passes += 1;
        if dry().starts_with("next: none") {
            break;
        }
        assert!(passes <= 8, "the race never ended: {}", dry());
    }
    let o = bin()
        .args(["tune", "-q", "--resume"])
        .arg(&sh)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(
        &whole,
        &sh,
        &["candidates.csv", "rounds.csv", "best.json", "race.svg"],
    );
}

/// What a signal `sig` sent `ms` after the start of `args` leaves: exit code 130 (or 0 when it
/// had finished), and a manifest, if any, that does not say `running`. At 0 ms the signal may
/// come before `main` ([`killed_before_main`]): then nothing is written.
fn early_signal(args: &[String], out: &Path, sig: &str, ms: u64) {
    let c = start(args, out);
    std::thread::sleep(Duration::from_millis(ms));
    signal(&c, sig);
    let (status, err) = finish_status(c);
    let code = status.code();
    if ms == 0 && killed_before_main(status, sig) {
        assert!(!out.exists(), "{sig} before main: wrote {}", out.display());
        return;
    }
    assert!(
        matches!(code, Some(130 | 0)),
        "{sig} at {ms} ms: {status:?} {err}"
    );
    if out.join("manifest.json").exists() {
        let status = manifest(out)["status"].as_str().unwrap().to_string();
        let want = if code == Some(0) {
            "complete"
        } else {
            "interrupted"
        };
        assert_eq!(status, want, "{sig} at {ms} ms: {err}");
    }
    if out.exists() {
        assert!(temporaries(out).is_empty(), "{:?}", temporaries(out));
    }
}

#[test]
fn a_signal_at_any_moment_exits_130_and_no_manifest_says_running() {
    let d = tempfile::tempdir().unwrap();
    let run = long_args("4000", "500", "1");
    let tune = tune_args(&["--set", "sim.t_end=2", "-q"]);
    for sig in ["-INT", "-TERM"] {
        for ms in [0, 20, 100] {
            early_signal(&run, &d.path().join(format!("run{sig}{ms}")), sig, ms);
            early_signal(&tune, &d.path().join(format!("tune{sig}{ms}")), sig, ms);
        }
    }
    // A command that does not stream a study ends at once with 130 too (reproduce takes
    // seconds: it has not finished 20 ms after its start).
    let c = child()
        .args([
            "reproduce",
            "--arms",
            "8",
            "--literal-only",
            "--backend",
            "cpu",
            "--out",
        ])
        .arg(d.path().join("reproduce"))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(20));
    signal(&c, "-TERM");
    let (code, err) = finish(c);
    assert_eq!(code, Some(130), "{err}");
}

#[test]
fn an_interrupted_tune_says_so_and_resumes_to_the_same_files() {
    let d = tempfile::tempdir().unwrap();
    let (whole, out) = (d.path().join("whole"), d.path().join("t"));
    let tune = tune_args(&["--first-arms", "32", "--set", "sim.t_end=10", "-q"]);
    ok(&tune, &[], &whole);
    let mut c = start(&tune, &out);
    let round1 = out.join("rounds").join("01");
    wait_for(&mut c, "a first commit", || states(&round1) >= 1);
    signal(&c, "-INT");
    let (code, err) = finish(c);
    assert_eq!(code, Some(130), "{err}");
    assert_eq!(manifest(&out)["status"], "interrupted");
    let o = resume("tune", &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&whole, &out, &["candidates.csv", "rounds.csv", "best.json"]);
    assert_eq!(manifest(&out)["status"], "complete");
}

#[test]
fn a_run_that_fails_while_running_says_failed_with_the_error_and_resumes() {
    let d = tempfile::tempdir().unwrap();
    let args = long_args("6000", "200", "2");
    let reference = d.path().join("reference");
    ok(&args, &[], &reference);
    let out = d.path().join("r");
    let mut c = start(&args, &out);
    wait_for(&mut c, "two commits", || states(&out) >= 2);
    // The chunks' directory goes away under the running study (a file in its place): the next
    // commit cannot be written.
    let (chunks, moved) = (out.join("chunks"), out.join("chunks.moved"));
    std::fs::rename(&chunks, &moved).unwrap();
    std::fs::write(&chunks, b"not a directory").unwrap();
    let (code, err) = finish(c);
    assert_eq!(code, Some(1), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains(&*chunks.to_string_lossy()),
        "names the file: {err}"
    );
    let m = manifest(&out);
    assert_eq!(m["status"], "failed", "{m}");
    let recorded = m["error"].as_str().unwrap();
    assert!(err.contains(recorded), "{recorded} / {err}");
    assert!(temporaries(&out)
        .iter()
        .all(|t| t.starts_with("chunks.moved")));
    std::fs::remove_file(&chunks).unwrap();
    std::fs::rename(&moved, &chunks).unwrap();
    let o = resume("run", &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&reference, &out, &RUN_FILES);
    assert_eq!(manifest(&out)["status"], "complete");
    assert!(manifest(&out).get("error").is_none());
}

/// A small tmpfs at `dir` (root only), unmounted when dropped.
struct Tmpfs(PathBuf);

impl Tmpfs {
    fn mount(dir: &Path, size: &str) -> Result<Tmpfs, String> {
        std::fs::create_dir_all(dir).unwrap();
        let o = Proc::new("mount")
            .args(["-t", "tmpfs", "-o", &format!("size={size}"), "tmpfs"])
            .arg(dir)
            .output()
            .map_err(|e| format!("no mount command: {e}"))?;
        match o.status.success() {
            true => Ok(Tmpfs(dir.to_path_buf())),
            false => Err(String::from_utf8_lossy(&o.stderr).trim().to_string()),
        }
    }
}

impl Drop for Tmpfs {
    fn drop(&mut self) {
        let _ = Proc::new("umount").arg(&self.0).status();
    }
}

/// Fills the file system of `path` with the file `path`, then frees `keep` bytes of it.
fn fill(path: &Path, keep: u64) {
    use std::io::Write;
    let mut f = std::fs::File::create(path).unwrap();
    let block = vec![7u8; 1 << 16];
    while f.write_all(&block).is_ok() {}
    let _ = f.flush();
    let len = f.metadata().unwrap().len();
    f.set_len(len.saturating_sub(keep)).unwrap();
}

#[test]
fn a_full_disk_is_named_leaves_no_temporary_and_resumes_byte_for_byte() {
    let d = tempfile::tempdir().unwrap();
    let fs = match Tmpfs::mount(&d.path().join("small"), "24m") {
        Ok(fs) => fs,
        Err(why) => {
            eprintln!("skipped: cannot mount a small tmpfs to fill ({why})");
            return;
        }
    };
    let args = long_args("4096", "256", "5");
    let reference = d.path().join("reference");
    ok(&args, &[], &reference);
    let out = fs.0.join("r");
    let filler = fs.0.join("filler");
    let mut c = start(&args, &out);
    wait_for(&mut c, "a first commit", || states(&out) >= 1);
    fill(&filler, 64 << 10);
    let (code, err) = finish(c);
    assert!(matches!(code, Some(1 | 2)), "{code:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains(&*out.to_string_lossy()) && err.contains("No space left"),
        "names the file: {err}"
    );
    assert!(temporaries(&out).is_empty(), "{:?}", temporaries(&out));
    assert_eq!(manifest(&out)["status"], "failed");
    std::fs::remove_file(&filler).unwrap();
    let o = resume("run", &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&reference, &out, &RUN_FILES);
}
