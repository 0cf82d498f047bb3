//! A reduced reproduction: the report is written and its numbers are those of its CSV files.

use assert_cmd::Command;

fn csv_rows(path: &std::path::Path) -> Vec<std::collections::HashMap<String, String>> {
    let mut r = csv::Reader::from_path(path).unwrap();
    let h = r.headers().unwrap().clone();
    r.records()
        .map(|rec| {
            h.iter()
                .zip(rec.unwrap().iter())
                .map(|(k, v)| (k.to_string(), v.to_string()))
                .collect()
        })
        .collect()
}

#[test]
fn reduced_reproduction_report_matches_its_csv() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("paper");
    let o = Command::cargo_bin("ilcsweep")
        .unwrap()
        .args([
            "reproduce",
            "--arms",
            "6",
            "--literal-only",
            "--backend",
            "cpu",
            "-q",
            "--out",
        ])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let report = std::fs::read_to_string(out.join("REPORT.md")).unwrap();
    let claims = csv_rows(&out.join("claims.csv"));
    let summary = csv_rows(&out.join("summary.csv"));
    assert_eq!(
        claims.len(),
        5,
        "claim 1, and claims 2-3 against two comparison laws"
    );
    for c in &claims {
        assert!(
            report.contains(&c["measured"]),
            "REPORT.md lacks {:?}",
            c["measured"]
        );
        assert!(["reproduced", "partly", "not reproduced"].contains(&c["verdict"].as_str()));
    }
    // The medians quoted for claims 2 and 3 are summary.csv's t_track_p50 of those trials.
    let p50 = |case: &str, trial: &str| -> f64 {
        let row = summary
            .iter()
            .find(|r| r["case"] == case && r["trial"] == trial)
            .unwrap();
        row["t_track_p50"].parse().unwrap()
    };
    for (claim, trial) in [("2 (Figs. 5-6)", "4"), ("3 (Figs. 7-8)", "9")] {
        for c in claims.iter().filter(|c| c["claim"] == claim) {
            let proposed = format!("proposed {:.2} s", p50("proposed-current-next-kept", trial));
            assert!(
                c["measured"].contains(&proposed),
                "{} lacks {proposed}",
                c["measured"]
            );
            let comp = if c["comparison"].starts_with("fixed") {
                "fixed-current-next-kept"
            } else {
                "none-current"
            };
            let comparison = format!("comparison {:.2} s", p50(comp, trial));
            assert!(
                c["measured"].contains(&comparison),
                "{} lacks {comparison}",
                c["measured"]
            );
        }
    }
    assert!(report.contains("det = -0.2980"));
    assert!(report.contains("ρ = 3626"));
    let man: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(man["arms_per_case"], 6);
}
