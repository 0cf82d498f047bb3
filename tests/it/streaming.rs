//! Streamed studies through the real binary: chunk-size independence, --rows, the --out
//! refusal, interruption by SIGINT and SIGTERM (and kill -9) with resume byte for byte, refusals
//! before work starts, and memory that does not grow with the number of arms.

use std::path::Path;

use crate::common::{bin, interrupt, manifest, ok, resume, same_files};

/// A short run's arguments (CPU engine, 3 trials, T = 0.5 s).
fn run_args(arms: &str) -> Vec<String> {
    [
        "run",
        "--arms",
        arms,
        "--trials",
        "3",
        "--set",
        "sim.t_end=0.5",
        "--backend",
        "cpu",
        "-q",
    ]
    .map(String::from)
    .to_vec()
}

#[test]
fn summaries_do_not_depend_on_the_chunk_size_in_either_statistics_mode() {
    let d = tempfile::tempdir().unwrap();
    let args = run_args("97");
    for (tag, set) in [
        ("exact", "metrics.exact_values=1048576"),
        ("sketched", "metrics.exact_values=0"),
    ] {
        let a = d.path().join(format!("{tag}-a"));
        let b = d.path().join(format!("{tag}-b"));
        ok(&args, &["--set", set], &a);
        ok(&args, &["--set", set, "--chunk", "7"], &b);
        same_files(
            &a,
            &b,
            &[
                "trials.csv",
                "summary.csv",
                "summary.json",
                "hist_t_track.svg",
            ],
        );
        assert_eq!(manifest(&a)["statistics"], tag);
        assert_eq!(manifest(&b)["chunks"]["total"], 14);
    }
    // The sketched percentiles of a continuous metric are within 2^-8 of the exact ones, and
    // t* (on the dt grid) is exact.
    let col = |dir: &str, name: &str| -> Vec<f64> {
        let s = std::fs::read_to_string(d.path().join(dir).join("summary.csv")).unwrap();
        let mut lines = s.lines();
        let head: Vec<&str> = lines.next().unwrap().split(',').collect();
        let i = head.iter().position(|h| *h == name).unwrap();
        lines
            .map(|l| l.split(',').nth(i).unwrap().parse().unwrap())
            .collect()
    };
    for (e, s) in col("exact-a", "tail1_p95")
        .iter()
        .zip(col("sketched-a", "tail1_p95"))
    {
        assert!((e - s).abs() <= e / 256.0, "{e} vs {s}");
    }
    assert_eq!(
        col("exact-a", "finished_t_track_p50"),
        col("sketched-a", "finished_t_track_p50")
    );
}

#[test]
fn sweep_summaries_do_not_depend_on_the_chunk_size() {
    let d = tempfile::tempdir().unwrap();
    let args: Vec<String> = [
        "sweep",
        "--grid",
        "gamma=50,200",
        "--grid",
        "sim.dt=0.001,0.002",
        "--arms-per-point",
        "9",
        "--trials",
        "3",
        "--set",
        "sim.t_end=0.4",
        "--backend",
        "cpu",
        "-q",
    ]
    .map(String::from)
    .to_vec();
    let (a, b) = (d.path().join("a"), d.path().join("b"));
    ok(&args, &[], &a);
    ok(&args, &["--chunk", "4"], &b);
    let files = [
        "trials.csv",
        "summary.csv",
        "convergence.csv",
        "best.json",
        "points.csv",
    ];
    same_files(&a, &b, &files);
    // report.md names the command (which has --chunk 4); everything else in it is the same.
    let report = |d: &Path| -> String {
        let s = std::fs::read_to_string(d.join("report.md")).unwrap();
        s.lines()
            .filter(|l| !l.starts_with("Command:"))
            .collect::<Vec<_>>()
            .join("\n")
    };
    assert_eq!(report(&a), report(&b));
    // Interrupted and resumed, with the same command: every file is the same, report included.
    let mut args = args.clone();
    args.extend(["--chunk", "3", "--set", "sim.t_end=3"].map(String::from));
    let full = d.path().join("full");
    ok(&args, &[], &full);
    let out = d.path().join("int");
    let (code, _) = interrupt(&args, &out, 4, "-INT");
    assert_eq!(code, Some(130));
    let o = resume("sweep", &out);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&full, &out, &files);
    same_files(
        &full,
        &out,
        &["report.md", "convergence.svg", "hist_t_track.svg"],
    );
}

#[test]
fn rows_parquet_and_none() {
    use parquet::file::reader::{FileReader, SerializedFileReader};
    let d = tempfile::tempdir().unwrap();
    let args = run_args("40");
    let (c, p, n) = (d.path().join("c"), d.path().join("p"), d.path().join("n"));
    ok(&args, &["--chunk", "16"], &c);
    ok(&args, &["--chunk", "16", "--rows", "parquet"], &p);
    ok(&args, &["--set", "output.rows=\"none\""], &n);
    assert!(!p.join("trials.csv").exists() && !n.join("trials.csv").exists());
    assert!(!n.join("trials.parquet").exists());
    same_files(&c, &p, &["summary.csv"]);
    same_files(&c, &n, &["summary.csv"]);
    let r =
        SerializedFileReader::new(std::fs::File::open(p.join("trials.parquet")).unwrap()).unwrap();
    let meta = r.metadata();
    assert_eq!(meta.file_metadata().num_rows(), 120);
    assert_eq!(meta.num_row_groups(), 3, "one row group per chunk");
    let names: Vec<String> = meta
        .file_metadata()
        .schema_descr()
        .columns()
        .iter()
        .map(|c| c.name().to_string())
        .collect();
    let csv = std::fs::read_to_string(c.join("trials.csv")).unwrap();
    assert_eq!(names.join(","), csv.lines().next().unwrap());
    // The parquet values are the CSV's: arm 39's t_track in trial 3.
    let last = csv.lines().last().unwrap().split(',').collect::<Vec<_>>();
    let row = r.get_row_iter(None).unwrap().last().unwrap().unwrap();
    let t = row
        .get_column_iter()
        .find(|(n, _)| *n == "t_track")
        .unwrap()
        .1
        .to_string();
    assert_eq!(t.parse::<f64>().unwrap(), last[14].parse::<f64>().unwrap());
    assert_eq!(manifest(&p)["files"][0], "trials.parquet");
}

#[test]
fn a_non_empty_out_is_refused_unless_forced() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("r");
    let args = run_args("6");
    ok(&args, &[], &out);
    let before = std::fs::read(out.join("trials.csv")).unwrap();
    let o = bin().args(&args).arg("--out").arg(&out).output().unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("--force")
            && err.contains("--resume")
            && err.contains(&*out.to_string_lossy()),
        "{err}"
    );
    assert_eq!(std::fs::read(out.join("trials.csv")).unwrap(), before);
    ok(&args, &["--force", "--seed", "5"], &out);
    assert_ne!(std::fs::read(out.join("trials.csv")).unwrap(), before);
    // Resuming a complete run, or another configuration, is refused with one line.
    let o = resume("run", &out);
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("complete"));
}

#[test]
fn studies_that_do_not_fit_are_refused_before_any_work() {
    let d = tempfile::tempdir().unwrap();
    let out = d.path().join("huge");
    let o = bin()
        .args([
            "run",
            "--arms",
            "4000000000",
            "--trials",
            "100",
            "--backend",
            "cpu",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("disk") && err.contains("--rows none"), "{err}");
    assert!(!out.exists(), "nothing left behind");
    let o = bin()
        .args(["run", "--arms", "4", "--chunk", "0", "--out"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("--chunk 0"));
    assert!(!out.exists());
}

#[test]
fn sigint_and_sigterm_stop_the_run_and_resume_is_byte_identical() {
    let d = tempfile::tempdir().unwrap();
    let mut args = run_args("240");
    args.extend(["--chunk", "8", "--set", "sim.t_end=2"].map(String::from));
    let full = d.path().join("full");
    ok(&args, &[], &full);
    for signal in ["-INT", "-TERM"] {
        let out = d.path().join(signal);
        let (code, secs) = interrupt(&args, &out, 3, signal);
        assert_eq!(code, Some(130), "{signal}");
        assert!(secs < 2.0, "{signal}: stopped {secs:.2} s after the signal");
        let m = manifest(&out);
        assert_eq!(m["status"], "interrupted");
        assert!(m["chunks"]["committed"].as_u64().unwrap() >= 3);
        assert!(!out.join("trials.csv").exists());
        let o = resume("run", &out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        same_files(
            &full,
            &out,
            &[
                "trials.csv",
                "summary.csv",
                "summary.json",
                "convergence.svg",
                "hist_t_track.svg",
            ],
        );
        let m = manifest(&out);
        assert_eq!(m["status"], "complete");
        assert!(m["timings"]["chunks_resumed"].as_u64().unwrap() >= 3);
    }
}

#[test]
fn kill_9_leaves_a_directory_that_resume_accepts() {
    let d = tempfile::tempdir().unwrap();
    let mut args = run_args("160");
    args.extend(["--chunk", "8", "--rows", "parquet", "--set", "sim.t_end=3"].map(String::from));
    let full = d.path().join("full");
    ok(&args, &[], &full);
    for (i, chunks) in [1usize, 4, 9].into_iter().enumerate() {
        let out = d.path().join(format!("k{i}"));
        let (code, _) = interrupt(&args, &out, chunks, "-KILL");
        assert_eq!(code, None, "killed by a signal");
        let o = resume("run", &out);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        same_files(
            &full,
            &out,
            &["trials.parquet", "summary.csv", "summary.json"],
        );
    }
}

#[test]
fn resume_refuses_another_configuration_with_one_line() {
    let d = tempfile::tempdir().unwrap();
    let mut args = run_args("120");
    args.extend(["--chunk", "8", "--set", "sim.t_end=2"].map(String::from));
    let out = d.path().join("r");
    let (code, _) = interrupt(&args, &out, 2, "-INT");
    assert_eq!(code, Some(130));
    let mut other = args.clone();
    other.extend(["--seed", "9"].map(String::from));
    let o = bin()
        .args(&other)
        .arg("--resume")
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(
        err.contains("config.sim.seed")
            && err.contains("--seed is 9 here and 1 in the study there"),
        "{err}"
    );
    let o = bin()
        .args(["sweep", "--resume"])
        .arg(&out)
        .output()
        .unwrap();
    assert_eq!(o.status.code(), Some(2));
    assert!(String::from_utf8_lossy(&o.stderr).contains("not a `sweep`"));
}

#[test]
fn peak_memory_does_not_grow_with_the_number_of_arms() {
    let d = tempfile::tempdir().unwrap();
    let rss = |arms: &str| -> f64 {
        let out = d.path().join(arms);
        let o = bin()
            .args([
                "run",
                "--arms",
                arms,
                "--trials",
                "2",
                "--set",
                "sim.t_end=0.02",
            ])
            .args(["--set", "law.h=0.01"])
            // Chunks of 4,096 arms: the chunks in flight (their timing varies) stay small
            // beside what the test looks for, growth with the number of arms.
            .args([
                "--rows",
                "none",
                "--backend",
                "cpu",
                "-q",
                "--chunk",
                "4096",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        manifest(&out)["timings"]["peak_rss_bytes"]
            .as_f64()
            .unwrap()
    };
    let small = rss("100000");
    let big = rss("1000000");
    assert!(
        big <= 1.25 * small,
        "peak RSS {:.0} MB at 10^6 arms against {:.0} MB at 10^5",
        big / 1e6,
        small / 1e6
    );
}

#[test]
fn gpu_batches_of_several_chunks_give_the_same_bytes() {
    let ok_gpu = ilcsweep::engine::gpu::GpuEngine::new(None, false).is_ok();
    if !ok_gpu {
        assert_ne!(
            std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref(),
            Ok("1"),
            "no GPU adapter"
        );
        eprintln!("skipped: no GPU adapter");
        return;
    }
    let d = tempfile::tempdir().unwrap();
    let mut args = run_args("150");
    let n = args.len();
    args[n - 2] = "gpu".into();
    let (a, b, c) = (d.path().join("a"), d.path().join("b"), d.path().join("c"));
    ok(&args, &["--verify", "3", "--chunk", "150"], &a);
    // 22 chunks of 7 in one engine batch.
    ok(&args, &["--verify", "3", "--chunk", "7"], &b);
    same_files(
        &a,
        &b,
        &[
            "trials.csv",
            "summary.csv",
            "summary.json",
            "hist_t_track.svg",
        ],
    );
    // As if interrupted after 9 of the 22 chunks: the rest run again in one batch on resume,
    // and the verify sample (kept in the states) is still checked in full.
    ok(
        &args,
        &["--verify", "3", "--chunk", "7", "--rows", "none"],
        &c,
    );
    let mut m = manifest(&c);
    m["status"] = "interrupted".into();
    std::fs::write(c.join("manifest.json"), m.to_string()).unwrap();
    for f in ["summary.csv", "summary.json", "hist_t_track.svg"] {
        std::fs::remove_file(c.join(f)).unwrap();
    }
    for k in 9..22 {
        std::fs::remove_file(c.join(format!("chunks/{k:06}.state"))).unwrap();
    }
    let o = bin().args(["run", "--resume"]).arg(&c).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&a, &c, &["summary.csv", "summary.json", "hist_t_track.svg"]);
    assert_eq!(manifest(&c)["timings"]["chunks_resumed"], 9);
    assert_eq!(
        manifest(&c)["verify"]["arms"],
        3,
        "{}",
        manifest(&c)["verify"]
    );
}

/// A bare `--resume DIR` runs the spec recorded in DIR's manifest.json, every option of it kept
/// (here `--rows-plant`, `--heatmap`, `--heatmap-axes`, `--verify`, `--objective-over`, which a
/// hand-kept list of flags once had to name); any other flag given with `--resume` makes this
/// invocation's own study, which must match the recorded one: it is refused (exit 2), not dropped.
/// (`--rows none`: a finished study has removed its chunks' rows, so the interruption is made
/// by removing committed chunk states.)
#[test]
fn a_bare_resume_runs_the_recorded_spec_with_every_flag() {
    let d = tempfile::tempdir().unwrap();
    let args: Vec<String> = [
        "sweep",
        "--grid",
        "gamma=50,100",
        "--grid",
        "h=0.02,0.05",
        "--arms-per-point",
        "24",
        "--trials",
        "3",
        "--set",
        "sim.t_end=1",
        "--backend",
        "cpu",
        "--rows-plant",
        "--heatmap",
        "p50-tail",
        "--heatmap-axes",
        "h,gamma",
        "--verify",
        "3",
        "--objective-over",
        "worst",
        "--chunk",
        "8",
        "--rows",
        "none",
        "-q",
    ]
    .map(String::from)
    .to_vec();
    let (full, part) = (d.path().join("full"), d.path().join("part"));
    ok(&args, &[], &full);
    ok(&args, &[], &part);
    // As if interrupted after 5 of the 12 chunks.
    let mut m = manifest(&part);
    m["status"] = "interrupted".into();
    std::fs::write(part.join("manifest.json"), m.to_string()).unwrap();
    for c in 5..12 {
        std::fs::remove_file(part.join(format!("chunks/{c:06}.state"))).unwrap();
    }
    let names = [
        "points.csv",
        "summary.csv",
        "convergence.csv",
        "best.json",
        "report.md",
        "heatmap.svg",
    ];
    for f in names {
        std::fs::remove_file(part.join(f)).unwrap();
    }
    // A flag that is not the invocation's own, given with --resume: refused, nothing touched.
    let o = bin()
        .args(["sweep", "--resume"])
        .arg(&part)
        .args(["--verify", "5"])
        .output()
        .unwrap();
    assert_eq!(
        o.status.code(),
        Some(2),
        "{}",
        String::from_utf8_lossy(&o.stderr)
    );
    assert_eq!(String::from_utf8_lossy(&o.stderr).lines().count(), 1);
    assert_eq!(manifest(&part)["status"], "interrupted");
    let o = bin()
        .args(["sweep", "--resume"])
        .arg(&part)
        .arg("-q")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    same_files(&full, &part, &names);
    let m = manifest(&part);
    assert_eq!(m["spec"]["kind"], "sweep");
    assert_eq!(m["spec"]["heatmap_axes"], "h,gamma");
    assert_eq!(m["identity"]["study"]["verify"], 3);
    assert_eq!(
        m["identity"]["study"]["rows_plant"], true,
        "--rows-plant kept"
    );
    assert_eq!(m["timings"]["chunks_resumed"], 5);
}
