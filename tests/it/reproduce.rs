//! A reduced reproduction: the report is written and its numbers are those of its CSV files.

use crate::common::bin;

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
    let o = bin()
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
    // The figures: t* over every arm (never tracked or diverged: +∞), the arms without one as
    // bars of their own; the tail error over the finished arms, as its legend says with the
    // share diverged.
    let svg = |f: &str| std::fs::read_to_string(out.join(f)).unwrap();
    assert!(svg("fig5-8_tracking_time_per_trial.svg").contains("t* = +∞"));
    for tag in ["5", "10"] {
        let h = svg(&format!("fig5-8_tracking_time_trial{tag}.svg"));
        assert!(h.contains("never tracked"), "trial {tag}");
        assert!(h.contains("(6 arms: "), "trial {tag}: every arm counted");
    }
    let e = svg("fig3-4_error_per_trial.svg");
    assert_eq!(
        e.matches("(finished arms only").count(),
        4,
        "both laws, both joints"
    );
    assert!(e.contains("diverged by trial 10)"));
    let claims = csv_rows(&out.join("claims.csv"));
    let summary = csv_rows(&out.join("summary.csv"));
    assert_eq!(
        claims.len(),
        10,
        "claim 1, and claims 2-3 against two comparison laws, under each pulse"
    );
    for pulse in ["sampled", "averaged"] {
        assert_eq!(claims.iter().filter(|c| c["pulse"] == pulse).count(), 5);
    }
    // Trials are numbered from 1 in summary.csv: 1..=10 for every case.
    let mut cases: Vec<&str> = summary.iter().map(|r| r["case"].as_str()).collect();
    cases.dedup();
    for case in &cases {
        let trials: Vec<&str> = summary
            .iter()
            .filter(|r| r["case"] == *case)
            .map(|r| r["trial"].as_str())
            .collect();
        let want: Vec<String> = (1..=10).map(|j| j.to_string()).collect();
        assert_eq!(trials, want, "{case}");
    }
    assert!(cases.contains(&"proposed-current-next-kept-averaged"));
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
    for (claim, trial) in [("2 (Figs. 5-6)", "5"), ("3 (Figs. 7-8)", "10")] {
        for c in claims.iter().filter(|c| c["claim"] == claim) {
            let suffix = if c["pulse"] == "averaged" {
                "-averaged"
            } else {
                ""
            };
            let case = format!("proposed-current-next-kept{suffix}");
            let proposed = format!("proposed {:.2} s", p50(&case, trial));
            assert!(
                c["measured"].contains(&proposed),
                "{} lacks {proposed}",
                c["measured"]
            );
            assert!(c["measured"].contains(&format!("t* in trial {trial}:")));
            let comp = if c["comparison"].starts_with("fixed") {
                format!("fixed-current-next-kept{suffix}")
            } else {
                "none-current".to_string()
            };
            let comparison = format!("comparison {:.2} s", p50(&comp, trial));
            assert!(
                c["measured"].contains(&comparison),
                "{} lacks {comparison}",
                c["measured"]
            );
        }
    }
    // The area each trial applies, under both pulses (eq. 14 sampled at 1 ms: 2·dt/w = 2.56 in
    // trial 8, 10.24 in trial 10; averaged: 1).
    assert!(
        report.contains("| 8 | 0.781 ms | 2.5600 | 1.0000 |"),
        "{report}"
    );
    assert!(report.contains("| 10 | 0.195 ms | 10.2400 | 1.0000 |"));
    assert!(report.contains("| 1 | 100.000 ms | 1.0100 | 1.0000 |"));
    assert!(report.contains("det = -0.2980"));
    assert!(report.contains("ρ = 3626"));
    let man: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("manifest.json")).unwrap()).unwrap();
    assert_eq!(man["arms_per_case"], 6);
}
