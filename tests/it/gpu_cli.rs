//! The GPU-related commands through the real binary: `devices`, `check`, `run --backend`,
//! manifest.json's adapter/verify/backend_note, and one-line errors for bad flags.

use crate::common::{bin, manifest};

fn have_gpu() -> bool {
    let ok = ilcsweep::engine::gpu::GpuEngine::new(None, false).is_ok();
    if !ok && std::env::var("ILCSWEEP_REQUIRE_GPU").as_deref() == Ok("1") {
        panic!("ILCSWEEP_REQUIRE_GPU=1 but no GPU adapter");
    }
    if !ok {
        eprintln!("skipped: no GPU adapter");
    }
    ok
}

#[test]
fn devices_lists_adapters() {
    let out = bin().arg("devices").output().unwrap();
    assert!(out.status.success());
    let s = String::from_utf8_lossy(&out.stdout);
    if have_gpu() {
        assert!(s.contains("name | backend"), "{s}");
        assert!(s.contains("the GPU engine would use"), "{s}");
    } else {
        // No adapter at all (no Vulkan driver): one line saying so and what to install.
        assert!(s.contains("no GPU adapters found"), "{s}");
    }
}

#[test]
fn gpu_run_records_adapter_and_verify() {
    if !have_gpu() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    bin()
        .args([
            "run",
            "--arms",
            "40",
            "--trials",
            "2",
            "--set",
            "sim.t_end=1",
        ])
        .args(["--backend", "gpu", "--verify", "5", "-q", "--out"])
        .arg(dir.path())
        .assert()
        .success();
    let m = manifest(dir.path());
    assert_eq!(m["backend"], "gpu", "{m}");
    assert!(m["adapter"]["name"].is_string(), "{m}");
    assert_eq!(m["verify"]["arms"], 5, "{m}");
    assert_eq!(m["verify"]["within_tolerance"], true, "{m}");
}

#[test]
fn auto_falls_back_to_cpu_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let out = bin()
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .args([
            "run",
            "--arms",
            "4",
            "--trials",
            "1",
            "--set",
            "sim.t_end=0.5",
            "-q",
        ])
        .arg("--out")
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("running on the CPU engine"), "{err}");
    let m = manifest(dir.path());
    assert_eq!(m["backend"], "cpu");
    assert!(
        m["backend_note"].as_str().unwrap().contains("CPU engine"),
        "{m}"
    );
    // --backend gpu with no matching adapter: one line, naming the flag.
    let out = bin()
        .env("WGPU_ADAPTER_NAME", "no-such-adapter-anywhere")
        .args(["run", "--arms", "4", "--backend", "gpu", "--out"])
        .arg(dir.path().join("gpu"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("--backend gpu") && err.trim().lines().count() == 1,
        "{err}"
    );
}

#[test]
fn bad_chunk_arms_is_one_line() {
    crate::common::refused(
        &["run", "--arms", "4", "--chunk-arms", "0"],
        "--chunk-arms 0",
    );
    if have_gpu() {
        // More arms than one storage binding holds: refused before any work, not at the first
        // batch.
        let args = ["run", "--arms", "4", "--backend", "gpu"];
        let args: Vec<&str> = args
            .iter()
            .chain(&["--chunk-arms", "100000000"])
            .copied()
            .collect();
        crate::common::refused(
            &args,
            "--chunk-arms 100000000: 100000000 arms × S = 10000 steps",
        );
    }
}

#[test]
fn check_passes_on_a_stable_config_and_on_an_unstable_one_by_distribution() {
    if !have_gpu() {
        return;
    }
    let out = bin()
        .args([
            "check",
            "--arms",
            "8",
            "--trials",
            "2",
            "--set",
            "sim.t_end=1",
        ])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        s.contains("t_track") && s.contains("ok: within tolerance"),
        "{s}"
    );
    // The direct controller at Γ = 200 is unstable (sampled feedback gain 3.6 ≥ 2): rounding
    // grows until the engines part arm by arm, as f64 parts from itself with x(0) moved by
    // 1e-9. check tells that chaos from error, as verify does: it compares the case by
    // distribution and passes (a real disagreement fails: tests/it/chaos.rs).
    let out = bin()
        .args([
            "check",
            "--arms",
            "16",
            "--trials",
            "2",
            "--set",
            "sim.t_end=2",
        ])
        .args(["--set", "controller.kind=direct", "--set", "sim.substeps=4"])
        .output()
        .unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{s}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(
        s.contains("chaotic case") && s.contains("agree in distribution"),
        "{s}"
    );
}

/// Lines of stderr that start with `error:` (what libwayland, reached through Mesa's
/// device-select layer, printed when `XDG_RUNTIME_DIR` is unset).
fn error_lines(stderr: &[u8]) -> Vec<String> {
    String::from_utf8_lossy(stderr)
        .lines()
        .filter(|l| l.trim_start().starts_with("error:"))
        .map(str::to_string)
        .collect()
}

#[test]
fn no_error_lines_without_xdg_runtime_dir() {
    let dir = tempfile::tempdir().unwrap();
    // `devices` probes every adapter; `run` opens the GPU engine when there is one, else falls
    // back to the CPU. Neither may print an `error:` line on success, in a shell without
    // XDG_RUNTIME_DIR (a container, `ssh host cmd`, cron, a Slurm batch step). The binary must
    // quiet the device-select layer itself: NODEVICE_SELECT, which this test process sets once
    // any test here has opened a GPU engine (`engine::gpu::adapter`), is not passed on.
    let out = bin()
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .arg("devices")
        .output()
        .unwrap();
    assert!(out.status.success());
    assert_eq!(error_lines(&out.stderr), Vec::<String>::new());
    let backend = if have_gpu() { "gpu" } else { "auto" };
    let out = bin()
        .env_remove("XDG_RUNTIME_DIR")
        .env_remove("NODEVICE_SELECT")
        .args(["run", "--arms", "4", "--trials", "1"])
        .args([
            "--set",
            "sim.t_end=0.2",
            "-q",
            "--backend",
            backend,
            "--out",
        ])
        .arg(dir.path().join("r"))
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(error_lines(&out.stderr), Vec::<String>::new());
}

#[test]
fn devices_numbers_the_adapters_and_adapter_picks_one() {
    if !have_gpu() {
        return;
    }
    let out = bin().arg("devices").output().unwrap();
    let s = String::from_utf8_lossy(&out.stdout);
    assert!(s.lines().any(|l| l.starts_with("0 | ")), "{s}");
    assert!(s.contains("the GPU engine would use: 0"), "{s}");
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "run",
        "--arms",
        "4",
        "--trials",
        "1",
        "--set",
        "sim.t_end=0.5",
        "-q",
    ];
    bin()
        .args(args)
        .args([
            "--backend",
            "gpu",
            "--adapter",
            "0",
            "--verify",
            "0",
            "--out",
        ])
        .arg(dir.path())
        .assert()
        .success();
    let m = manifest(dir.path());
    for k in ["index", "name", "vendor", "device", "driver"] {
        assert!(!m["adapter"][k].is_null(), "{k}: {m}");
    }
    assert_eq!(m["adapter"]["index"], 0);
    // No such adapter: one line naming the flag (or the variable), exit 2, whatever the backend.
    for (i, (flag, env)) in [(Some("99"), None), (None, Some("99"))]
        .into_iter()
        .enumerate()
    {
        let mut c = bin();
        c.args(args)
            .arg("--out")
            .arg(dir.path().join(format!("bad{i}")));
        if let Some(f) = flag {
            c.args(["--adapter", f]);
        }
        if let Some(e) = env {
            c.env("ILCSWEEP_ADAPTER", e);
        }
        let out = c.output().unwrap();
        assert_eq!(out.status.code(), Some(2));
        let err = String::from_utf8_lossy(&out.stderr);
        let want = if flag.is_some() {
            "--adapter 99"
        } else {
            "ILCSWEEP_ADAPTER 99"
        };
        assert!(
            err.contains(want) && err.trim().lines().count() == 1,
            "{err}"
        );
    }
}

#[test]
fn a_gpu_failure_under_auto_warns_and_the_manifest_says_where_arms_ran() {
    if !have_gpu() {
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let args = [
        "run",
        "--arms",
        "6",
        "--trials",
        "1",
        "--set",
        "sim.t_end=0.5",
        "-q",
    ];
    let out = bin()
        .env("ILCSWEEP_GPU_FAIL_AFTER", "0")
        .args(args)
        .args(["--verify", "2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("warning: --backend auto: the GPU engine failed after 0 arms"),
        "{err}"
    );
    let m = manifest(dir.path());
    assert_eq!(m["backend"], "gpu+cpu", "{m}");
    assert_eq!(
        m["adapter"]["ran_on_cpu"],
        serde_json::json!([[0, 6]]),
        "{m}"
    );
    assert!(
        m["backend_note"].as_str().unwrap().contains("failed"),
        "{m}"
    );
    // Still verified (not skipped as a CPU run would be).
    assert_eq!(m["verify"]["arms"], 2, "{m}");
    // --backend gpu: one line, exit 1.
    let out = bin()
        .env("ILCSWEEP_GPU_FAIL_AFTER", "0")
        .args(args)
        .args(["--backend", "gpu", "--out"])
        .arg(dir.path().join("gpu"))
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(
        err.contains("injected failure") && err.trim().lines().count() == 1,
        "{err}"
    );
}

/// `scripts/device-check.sh OUT --expect-gpu` cannot pass without a GPU: on a CPU adapter
/// (lavapipe, as in CI) or none it exits 3 and names the likely cause, in one line, and writes a
/// device-check.json that says it did not pass. (On a real GPU it would run the whole check:
/// that is the device's job, not this test's.)
#[test]
fn device_check_expecting_a_gpu_fails_on_a_cpu_adapter() {
    let devices = bin().arg("devices").output().unwrap();
    let listed = String::from_utf8_lossy(&devices.stdout).into_owned();
    let cpu_or_none = !listed.contains("the GPU engine would use")
        || listed
            .lines()
            .filter(|l| l.contains(" | "))
            .any(|l| l.contains("| Cpu |") && l.starts_with(&chosen_index(&listed)));
    if !cpu_or_none {
        eprintln!("skipped: a real GPU is the engine's choice here");
        return;
    }
    let dir = tempfile::tempdir().unwrap();
    let bin_path = bin().get_program().to_owned();
    let o = std::process::Command::new("bash")
        .arg(concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/scripts/device-check.sh"
        ))
        .arg(dir.path())
        .arg("--expect-gpu")
        .env("ILCSWEEP_BIN", &bin_path)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(3), "{err}");
    assert_eq!(err.trim_end().lines().count(), 1, "{err}");
    assert!(
        err.contains("--expect-gpu, but") && err.contains("likely cause: "),
        "{err}"
    );
    let json = std::fs::read_to_string(dir.path().join("device-check.json")).unwrap();
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    assert_eq!(v["passed"], false, "{json}");
    assert!(
        v["likely_cause"].as_str().is_some_and(|c| !c.is_empty()),
        "{json}"
    );
}

/// The index that `devices` says the GPU engine would use, as the start of its table row.
fn chosen_index(listed: &str) -> String {
    let line = listed
        .lines()
        .find_map(|l| l.strip_prefix("the GPU engine would use: "))
        .unwrap_or("");
    format!("{} | ", line.split_whitespace().next().unwrap_or("?"))
}
