//! Property test of the configuration loader and validator: over random TOML documents (known
//! and unknown keys, values of every type, broken syntax) and random `--set` values, loading
//! never panics and always ends in a `Plan` or in one line of error naming what is wrong.

use std::io::Write;

use ilcsweep::setup::plan::Plan;
use ilcsweep::setup::table;
use proptest::prelude::*;

/// A TOML value as text: numbers of every size and sign, booleans, strings (some of them words
/// the enums know), arrays, tables, and bare garbage.
fn value() -> impl Strategy<Value = String> {
    let words = prop::sample::select(vec![
        "\"corrected\"",
        "\"as-printed\"",
        "\"fixed\"",
        "\"shrinking\"",
        "\"none\"",
        "\"next\"",
        "\"previous\"",
        "\"box\"",
        "\"gaussian\"",
        "\"unit-uniform\"",
        "\"u-model\"",
        "\"direct\"",
        "\"averaged\"",
        "\"sampled\"",
        "\"csv\"",
        "\"parquet\"",
        "\"p95-t-track\"",
        "\"\"",
        "nan",
        "inf",
        "-inf",
        "1e309",
        "-0.0",
        "[]",
        "{}",
        "[1, 2]",
        "[0.5, -3]",
        "{ a = 1 }",
        "[[1]]",
        "0x10",
        "true",
        "false",
        "\"1:2:3\"",
        "=",
        "[1, \"a\"]",
    ]);
    prop_oneof![
        words.prop_map(String::from),
        any::<i64>().prop_map(|i| i.to_string()),
        any::<f64>()
            .prop_filter("finite", |f| f.is_finite())
            .prop_map(|f| format!("{f:e}")),
        (0u32..20).prop_map(|i| i.to_string()),
        (-3.0f64..3.0).prop_map(|f| f.to_string()),
        prop::collection::vec(-1e3f64..1e3, 0..5).prop_map(|v| format!("{v:?}")),
        "[a-z\"\\[\\]=. ]{0,12}",
    ]
}

/// A key: most often one the schema knows (or its table), else a near miss or nonsense.
fn key() -> impl Strategy<Value = String> {
    let known = table::key_paths();
    let tables: Vec<String> = known
        .iter()
        .filter_map(|k| k.rsplit_once('.').map(|(t, _)| t.to_string()))
        .collect();
    prop_oneof![
        6 => prop::sample::select(known),
        1 => prop::sample::select(tables),
        1 => "[a-z]{1,6}(\\.[a-z_]{1,8}){0,2}",
        1 => prop::sample::select(vec!["sweep.grid.gamma".to_string(), "sweep.grid.h".into(), "sweep.grid.sim.dt".into()]),
    ]
}

fn one_line(e: &str) {
    assert!(!e.is_empty(), "an empty error");
    assert!(!e.contains('\n'), "an error of several lines: {e:?}");
}

fn load(doc: &str, sets: &[String]) {
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(doc.as_bytes()).unwrap();
    match table::load(Some(f.path()), "paper", sets) {
        Err(e) => one_line(&e.to_string()),
        Ok((cfg, _)) => match Plan::new(cfg) {
            Ok(p) => assert!(p.sim.steps > 0 && p.trials > 0),
            Err(e) => one_line(&e.to_string()),
        },
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 400, .. ProptestConfig::default() })]

    #[test]
    fn random_documents_give_a_plan_or_one_line(
        lines in prop::collection::vec((key(), value()), 0..8),
        garbage in prop::option::weighted(0.1, "[\\[\\]a-z=\"# .\n]{1,20}"),
    ) {
        let mut doc: String = lines.iter().map(|(k, v)| format!("{k} = {v}\n")).collect();
        if let Some(g) = garbage {
            doc.push_str(&g);
        }
        load(&doc, &[]);
    }

    #[test]
    fn random_set_values_give_a_plan_or_one_line(
        sets in prop::collection::vec(
            prop_oneof![
                8 => (key(), value()).prop_map(|(k, v)| format!("{k}={v}")),
                1 => "[a-z.=\"\\[\\] ]{0,16}",
            ],
            0..5,
        ),
    ) {
        load("", &sets);
    }
}
