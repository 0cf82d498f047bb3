//! Keys as a researcher writes them (issue 23, items 5 and 8): `--set` takes every alias and
//! element `--grid` takes, with did-you-mean; a TOML number broadcasts over an array key as
//! `--set` does; `plant.mismatch` never draws an arm that validation refuses, leaves g alone
//! unless asked, and takes one p per parameter.

use crate::common::bin;
use ilcsweep::setup::config::Mismatch;
use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;
use ilcsweep::setup::validate::validate_arm;
use ilcsweep::study::grid;

fn load(sets: &[&str]) -> Plan {
    let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
    let (cfg, _) = table::load(None, "paper", &sets).unwrap();
    Plan::new(cfg).unwrap()
}

/// Runs `validate` with `args`; asserts exit 2 and one line on stderr containing `needle`.
fn refused(args: &[&str], needle: &str) {
    let o = bin().arg("validate").args(args).output().unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert_eq!(o.status.code(), Some(2), "{args:?}: {err}");
    assert_eq!(err.trim_end().lines().count(), 1, "one line: {err}");
    assert!(err.contains(needle), "{args:?}: {err}");
}

fn validated(args: &[&str]) -> String {
    let o = bin().arg("validate").args(args).output().unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

#[test]
fn set_takes_every_grid_alias_as_the_grid_writes_it() {
    for (name, _) in table::ALIASES {
        let v = match name {
            "a" => 3.0,
            "h" => 0.05,
            "mismatch" => 0.1,
            "dt" => 0.002,
            _ => 300.0,
        };
        let set = load(&[&format!("{name}={v}")]).config;
        let axis = grid::parse_grid_arg(&format!("{name}={v}")).unwrap();
        let mut t = ilcsweep::setup::config::Config::default().to_table();
        axis.apply(&mut t, v).unwrap();
        let grid = table::from_table(&t).unwrap();
        assert_eq!(
            set, grid,
            "--set {name}={v} is not what --grid {name}={v} writes"
        );
    }
    let c = load(&["gamma=400"]).config;
    assert_eq!((c.law.gamma_p, c.law.gamma_d), ([400.0; 2], [400.0; 2]));
    let c = load(&["law.gamma_d.1=5", "gamma_p2=7"]).config;
    assert_eq!((c.law.gamma_p, c.law.gamma_d), ([200.0, 7.0], [5.0, 200.0]));
}

#[test]
fn unknown_set_keys_get_a_suggestion_among_keys_and_aliases() {
    refused(
        &["--set", "gama=400"],
        "unknown config key `gama` (did you mean `gamma`?)",
    );
    refused(
        &["--set", "law.gamma_p.3=1"],
        "unknown config key `law.gamma_p.3`",
    );
    refused(
        &["--set", "plant.mismatch.m3=0.1"],
        "unknown config key `plant.mismatch.m3` (did you mean `plant.mismatch.m",
    );
    let s = validated(&["--set", "gamma=400"]);
    assert!(s.contains("gamma_p = [400.0, 400.0]"), "{s}");
    assert!(s.contains("gamma_d = [400.0, 400.0]"), "{s}");
}

#[test]
fn a_toml_number_broadcasts_over_an_array_key() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("c.toml");
    std::fs::write(
        &cfg,
        "[law]\ngamma_p = 300\n[init]\nkind = \"gaussian\"\nsigma = 0.2\n[plant.disturbance]\nconstant = 1\n",
    )
    .unwrap();
    let s = validated(&[cfg.to_str().unwrap()]);
    assert!(s.contains("gamma_p = [300.0, 300.0]"), "{s}");
    assert!(s.contains("sigma = [0.2, 0.2, 0.2, 0.2]"), "{s}");
    assert!(s.contains("constant = [1.0, 1.0]"), "{s}");
    std::fs::write(&cfg, "[law]\ngamma_p = \"x\"\n").unwrap();
    refused(&[cfg.to_str().unwrap()], "law.gamma_p");
}

#[test]
fn mismatch_never_draws_an_arm_validation_refuses_and_leaves_g_alone() {
    let p = load(&["plant.mismatch=0.4", "sim.arms=1024"]);
    let base = p.base.plant;
    let mut capped = 0;
    for a in 0..1024 {
        let arm = p.plant_of(a);
        validate_arm("arm", &arm).unwrap_or_else(|e| panic!("arm {a}: {e}"));
        assert_eq!(arm.g, base.g, "g is left alone unless asked");
        assert!((arm.m2 / base.m2 - 1.0).abs() <= 0.4);
        capped += usize::from(arm.lc1 == arm.l1) + usize::from(arm.lc2 == arm.l2);
    }
    // The old draw put lc beyond l in some of these arms; the rule caps them at l.
    assert!(
        capped > 0,
        "no arm reached the cap: the test does not test the rule"
    );
    let g = load(&["plant.mismatch=0.4", "plant.mismatch.g=0.1"]);
    let (a, b) = (g.plant_of(0), g.plant_of(1));
    assert!(
        a.g != base.g && (a.g / base.g - 1.0).abs() <= 0.1,
        "{}",
        a.g
    );
    assert_ne!(a.g, b.g);
    // The scalar's parameters are drawn as before: the same masses with or without g.
    assert_eq!(
        (a.m1, a.l2, a.i2),
        (p.plant_of(0).m1, p.plant_of(0).l2, p.plant_of(0).i2)
    );
}

#[test]
fn mismatch_per_parameter_perturbs_only_what_it_names() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = dir.path().join("payload.toml");
    std::fs::write(&cfg, "[plant.mismatch]\nm2 = 0.3\n").unwrap();
    let (c, _) = table::load(Some(&cfg), "paper", &[]).unwrap();
    let from_file = Plan::new(c).unwrap();
    let from_set = load(&["plant.mismatch.m2=0.3"]);
    let base = from_set.base.plant;
    for a in 0..64 {
        let arm = from_set.plant_of(a);
        assert_eq!(arm, from_file.plant_of(a));
        assert_ne!(arm.m2, base.m2);
        assert!((arm.m2 / base.m2 - 1.0).abs() <= 0.3);
        let others = [
            arm.m1, arm.l1, arm.l2, arm.lc1, arm.lc2, arm.i1, arm.i2, arm.g,
        ];
        let want = [
            base.m1, base.l1, base.l2, base.lc1, base.lc2, base.i1, base.i2, base.g,
        ];
        assert_eq!(others, want, "arm {a}");
    }
    // A grid axis on one parameter, and the resolved configuration shows the table.
    let axis = grid::parse_grid_arg("plant.mismatch.m2=0,0.3").unwrap();
    let mut t = ilcsweep::setup::config::Config::default().to_table();
    axis.apply(&mut t, 0.3).unwrap();
    let c = table::from_table(&t).unwrap();
    assert_eq!(c.plant.mismatch.0.m2, 0.3);
    assert_eq!(c.plant.mismatch.0.m1, 0.0);
    let s = validated(&[cfg.to_str().unwrap()]);
    assert!(
        s.contains("[plant.mismatch]") && s.contains("m2 = 0.3"),
        "{s}"
    );
    assert!(s.contains("m2 ±30%; g unperturbed"), "{s}");
    assert!(s.contains("lc = min(lc, l)"), "{s}");
}

#[test]
fn mismatch_bad_values_name_their_key() {
    refused(&["--set", "plant.mismatch=1"], "`plant.mismatch` = 1");
    refused(
        &["--set", "plant.mismatch.m2=1.5"],
        "`plant.mismatch.m2` = 1.5",
    );
    refused(
        &["--set", "plant.mismatch.g=-0.1"],
        "`plant.mismatch.g` = -0.1",
    );
    refused(&["--set", "plant.mismatch.m2=\"x\""], "plant.mismatch.m2");
}

#[test]
fn a_scalar_mismatch_is_written_back_as_a_number() {
    // The paper's configuration reads as it did (results/paper/manifest.json unchanged).
    let c = ilcsweep::setup::config::Config::default();
    assert_eq!(c.plant.mismatch, Mismatch::all(0.0));
    let j = serde_json::to_value(&c).unwrap();
    assert_eq!(j["plant"]["mismatch"], serde_json::json!(0.0));
    let c = load(&["plant.mismatch=0.2"]).config;
    assert!(toml::to_string(&c).unwrap().contains("mismatch = 0.2"));
}
