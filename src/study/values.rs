//! JSON values compared and hashed as values, not as text: a number written `1` is `1.0`, and
//! the order of an object's keys does not count (a manifest rewritten by a JSON tool is the
//! same manifest). The study identity ([`Identity`](crate::study::manifest::Identity)) is
//! compared by [`first_difference`] and hashed by [`hash_value`].

use serde_json::Value;

/// Feeds `v` to `h` as values: a tag per kind, numbers as f64 bits, object keys sorted.
pub fn hash_value(v: &Value, h: &mut xxhash_rust::xxh3::Xxh3) {
    match v {
        Value::Null => h.update(b"n"),
        Value::Bool(b) => h.update(if *b { b"t" } else { b"f" }),
        Value::Number(x) => {
            h.update(b"#");
            h.update(&x.as_f64().unwrap_or(f64::NAN).to_bits().to_le_bytes());
        }
        Value::String(s) => {
            h.update(b"s");
            h.update(&(s.len() as u64).to_le_bytes());
            h.update(s.as_bytes());
        }
        Value::Array(a) => {
            h.update(b"[");
            h.update(&(a.len() as u64).to_le_bytes());
            a.iter().for_each(|x| hash_value(x, h));
        }
        Value::Object(o) => {
            let mut keys: Vec<&String> = o.keys().collect();
            keys.sort();
            h.update(b"{");
            h.update(&(keys.len() as u64).to_le_bytes());
            for k in keys {
                hash_value(&Value::String(k.clone()), h);
                hash_value(&o[k], h);
            }
        }
    }
}

/// The first place two JSON values differ, as `path` (there, here).
pub fn first_difference(a: &Value, b: &Value, path: &str) -> Option<(String, String, String)> {
    match (a, b) {
        (Value::Object(x), Value::Object(y)) => {
            let mut keys: Vec<&String> = x.keys().chain(y.keys()).collect();
            keys.sort();
            keys.dedup();
            keys.into_iter().find_map(|k| {
                let p = if path.is_empty() {
                    k.clone()
                } else {
                    format!("{path}.{k}")
                };
                first_difference(
                    x.get(k).unwrap_or(&Value::Null),
                    y.get(k).unwrap_or(&Value::Null),
                    &p,
                )
            })
        }
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => (x.iter().zip(y))
            .enumerate()
            .find_map(|(i, (u, v))| first_difference(u, v, &format!("{path}[{i}]"))),
        (Value::Number(x), Value::Number(y)) if x.as_f64() == y.as_f64() => None,
        _ if a == b => None,
        _ => Some((path.to_string(), a.to_string(), b.to_string())),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use serde_json::json;

    fn hash(v: &Value) -> u64 {
        let mut h = xxhash_rust::xxh3::Xxh3::new();
        hash_value(v, &mut h);
        h.digest()
    }

    #[test]
    fn numbers_and_key_order_compare_and_hash_as_values() {
        let a: Value = serde_json::from_str(r#"{"x": 1.0, "y": [2.5, 3.0], "z": "s"}"#).unwrap();
        let b: Value = serde_json::from_str(r#"{"z": "s", "y": [2.5, 3], "x": 1}"#).unwrap();
        assert_eq!(first_difference(&a, &b, ""), None);
        assert_eq!(hash(&a), hash(&b));
        let c = json!({"x": 1.0, "y": [2.5, 3.5], "z": "s"});
        assert_eq!(
            first_difference(&a, &c, ""),
            Some(("y[1]".into(), "3.0".into(), "3.5".into()))
        );
        assert_ne!(hash(&a), hash(&c));
        // A string is not the number it spells, and null is not absent from an array.
        assert_ne!(hash(&json!({"x": "1"})), hash(&json!({"x": 1})));
        assert_ne!(hash(&json!([null])), hash(&json!([])));
    }
}
