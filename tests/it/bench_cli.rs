//! `ilcsweep bench` and the two CPU backends, driven through the real binary.

use crate::common::bin;

#[test]
fn bench_json_has_the_stated_schema_for_every_engine_asked() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bench.json");
    let o = bin()
        .args([
            "bench",
            "--arms",
            "20",
            "--trials",
            "2",
            "--set",
            "sim.t_end=0.2",
        ])
        .args(["--engines", "cpu-scalar,cpu", "--json"])
        .arg(&path)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    assert!(out.contains("cpu / cpu-scalar:"), "{out}");
    let doc: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
    let w = &doc["workload"];
    assert_eq!(w["arms"], 20);
    assert_eq!(w["trials"], 2);
    assert_eq!(w["steps"], 200);
    let engines = doc["engines"].as_array().unwrap();
    let names: Vec<&str> = engines
        .iter()
        .map(|e| e["engine"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["cpu-scalar", "cpu"]);
    for e in engines {
        let keys: Vec<&String> = e.as_object().unwrap().keys().collect();
        assert_eq!(
            keys,
            [
                "arm_steps_per_s",
                "device",
                "engine",
                "gpu_buffer_bytes",
                "peak_host_bytes",
                "seconds_per_trial"
            ]
        );
        let rate = e["arm_steps_per_s"].as_f64().unwrap();
        let per_trial = e["seconds_per_trial"].as_f64().unwrap();
        // arm-steps/s and s/trial are one measurement: rate × s/trial = arms × steps.
        assert!((rate * per_trial / 4000.0 - 1.0).abs() < 1e-9, "{e}");
        assert!(
            e["gpu_buffer_bytes"].is_null(),
            "a CPU engine holds no GPU buffer"
        );
        assert!(e["peak_host_bytes"].as_u64().unwrap() > 0);
    }
    assert_ne!(engines[0]["device"], engines[1]["device"]);
}

#[test]
fn bench_refuses_bad_input_with_one_line() {
    for (args, flag) in [
        (vec!["--engines", "cpu,tpu"], "--engines tpu"),
        (vec!["--arms", "0"], "--arms 0"),
        (vec!["--trials", "0"], "--trials 0"),
    ] {
        let o = bin().arg("bench").args(&args).output().unwrap();
        assert_eq!(o.status.code(), Some(2), "{args:?}");
        let err = String::from_utf8_lossy(&o.stderr);
        assert_eq!(err.lines().count(), 1, "{err}");
        assert!(err.contains(flag), "{err}");
    }
}

#[test]
fn cpu_and_cpu_scalar_write_the_same_trials_csv() {
    let dir = tempfile::tempdir().unwrap();
    let mut csv = Vec::new();
    for b in ["cpu", "cpu-scalar"] {
        let out = dir.path().join(b);
        let o = bin()
            .args(["run", "--arms", "19", "--trials", "3", "--backend", b, "-q"])
            .args([
                "--set",
                "sim.t_end=0.5",
                "--set",
                "plant.mismatch=0.2",
                "--out",
            ])
            .arg(&out)
            .output()
            .unwrap();
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        csv.push(std::fs::read_to_string(out.join("trials.csv")).unwrap());
        let man = std::fs::read_to_string(out.join("manifest.json")).unwrap();
        assert!(man.contains("\"backend\": \"cpu\""), "{man}");
    }
    assert_eq!(csv[0], csv[1]);
}
