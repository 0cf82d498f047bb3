//! The configuration as a TOML table: the key schema, a file or preset with `--set` overrides
//! laid over it ([`load`]), unknown keys refused with a suggestion, and the dotted-path access
//! the sweep's grid axes use.

use std::path::Path;

use crate::physics::law::Pulse;
use crate::setup::config::{preset, Config, ConfigError, NominalConfig};

/// The key schema: every known key path, as a TOML table of the default values (with every
/// optional `nominal` key present, and `law.pulse`, which a default config leaves out).
pub fn schema() -> toml::Table {
    let mut c = Config::default();
    c.law.pulse = Pulse::Averaged;
    c.engine.gpu_memory_mib = Some(2048);
    let a = c.arm.params();
    c.nominal = NominalConfig {
        m1: Some(a.m1),
        m2: Some(a.m2),
        l1: Some(a.l1),
        l2: Some(a.l2),
        lc1: Some(a.lc1),
        lc2: Some(a.lc2),
        i1: Some(a.i1),
        i2: Some(a.i2),
        g: Some(a.g),
    };
    toml::Table::try_from(&c).expect("default config serialises")
}

/// Checks that every key of `user` exists in `schema` (free-form below `sweep.grid`).
fn check_keys(user: &toml::Table, schema: &toml::Table, prefix: &str) -> Result<(), ConfigError> {
    for (k, v) in user {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        if path == "sweep.grid" {
            continue;
        }
        match (schema.get(k), v) {
            (None, _) => return Err(unknown_key(&path)),
            (Some(toml::Value::Table(s)), toml::Value::Table(u)) => check_keys(u, s, &path)?,
            (Some(toml::Value::Table(_)), _) => {
                return Err(ConfigError::BadType {
                    key: path,
                    msg: "expected a table".into(),
                })
            }
            _ => {}
        }
    }
    Ok(())
}

/// Every leaf key path of the schema (`law.gamma_p`, `sim.dt`, ...), tables left out.
pub fn key_paths() -> Vec<String> {
    fn walk(t: &toml::Table, prefix: &str, out: &mut Vec<String>) {
        for (k, v) in t {
            let path = if prefix.is_empty() {
                k.clone()
            } else {
                format!("{prefix}.{k}")
            };
            match v {
                toml::Value::Table(sub) => walk(sub, &path, out),
                _ => out.push(path),
            }
        }
    }
    let mut out = Vec::new();
    walk(&schema(), "", &mut out);
    out
}

/// The known name closest to `given` when it is close enough to be a typo (at most a third
/// of its characters edited, or the same last segment under another table).
pub fn closest<'a>(given: &str, known: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let last = |s: &str| s.rsplit('.').next().unwrap_or(s).to_string();
    let mut best: Option<(usize, &str)> = None;
    for k in known {
        let d = if last(k) == last(given) && k != given {
            1
        } else {
            strsim::levenshtein(given, k)
        };
        if d * 3 <= given.chars().count().max(3) && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, k));
        }
    }
    best.map(|(_, k)| k)
}

/// The error for an unknown key path, with ` (did you mean `law.gamma_p`?)` when it is close
/// to a known one.
pub fn unknown_key(given: &str) -> ConfigError {
    let keys = key_paths();
    let hint = match closest(given, keys.iter().map(String::as_str)) {
        Some(k) => format!(" (did you mean `{k}`?)"),
        None => String::new(),
    };
    ConfigError::UnknownKey {
        key: given.to_string(),
        hint,
    }
}

/// A number given for an array-of-numbers key (`--set law.gamma_p=300`) stands for every
/// element, as a grid axis on that key does; anything else is left as given.
fn broadcast(path: &str, value: toml::Value) -> toml::Value {
    let is_num = |v: &toml::Value| matches!(v, toml::Value::Integer(_) | toml::Value::Float(_));
    match get_path(&schema(), path) {
        Some(toml::Value::Array(a)) if is_num(&value) && !a.is_empty() && a.iter().all(is_num) => {
            toml::Value::Array(vec![value; a.len()])
        }
        _ => value,
    }
}

/// Parses a `--set` value as a TOML value; a bare word that is not TOML is taken as a string.
pub fn parse_value(raw: &str) -> toml::Value {
    let doc = format!("v = {raw}");
    match doc.parse::<toml::Table>() {
        Ok(mut t) => t
            .remove("v")
            .unwrap_or(toml::Value::String(raw.to_string())),
        Err(_) => toml::Value::String(raw.to_string()),
    }
}

/// Sets `path` (dotted) in `table` to `value`, creating tables on the way.
pub fn set_path(
    table: &mut toml::Table,
    path: &str,
    value: toml::Value,
) -> Result<(), ConfigError> {
    let parts: Vec<&str> = path.split('.').collect();
    if parts.iter().any(|p| p.is_empty()) {
        return Err(ConfigError::BadSet(path.to_string()));
    }
    let mut cur = table;
    for p in &parts[..parts.len() - 1] {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        cur = match entry {
            toml::Value::Table(t) => t,
            _ => return Err(unknown_key(path)),
        };
    }
    cur.insert(parts[parts.len() - 1].to_string(), value);
    Ok(())
}

/// Reads a value at a dotted path of a table.
pub fn get_path<'a>(table: &'a toml::Table, path: &str) -> Option<&'a toml::Value> {
    let mut parts = path.split('.');
    let first = parts.next()?;
    let mut cur = table.get(first)?;
    for p in parts {
        cur = cur.as_table()?.get(p)?;
    }
    Some(cur)
}

/// Deserialises a config table, with unknown keys and type errors named by their key path.
pub fn from_table(table: &toml::Table) -> Result<Config, ConfigError> {
    check_keys(table, &schema(), "")?;
    let de = toml::Value::Table(table.clone());
    serde_path_to_error::deserialize(de).map_err(|e| ConfigError::BadType {
        key: e.path().to_string(),
        msg: one_line(&e.inner().to_string()),
    })
}

fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Splits `key.path=value`.
pub fn split_set(s: &str) -> Result<(&str, &str), ConfigError> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| ConfigError::BadSet(s.to_string()))?;
    let k = k.trim();
    if k.is_empty() {
        return Err(ConfigError::BadSet(s.to_string()));
    }
    Ok((k, v.trim()))
}

/// Loads the configuration: the preset (or the file, which starts from the paper's defaults),
/// then each `--set` in order.
pub fn load(
    path: Option<&Path>,
    preset_name: &str,
    sets: &[String],
) -> Result<(Config, toml::Table), ConfigError> {
    let mut table = match path {
        Some(p) => {
            let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Read {
                path: p.display().to_string(),
                source,
            })?;
            text.parse::<toml::Table>()
                .map_err(|e| ConfigError::Parse {
                    path: p.display().to_string(),
                    msg: one_line(&e.to_string()),
                })?
        }
        None => {
            preset(preset_name)?;
            toml::Table::new()
        }
    };
    for s in sets {
        let (k, v) = split_set(s)?;
        set_path(&mut table, k, broadcast(k, parse_value(v)))?;
    }
    let base = toml::Table::try_from(preset(preset_name)?).expect("preset serialises");
    let merged = merge(base, &table);
    let cfg = from_table(&merged)?;
    Ok((cfg, table))
}

/// `over` laid over `base`, table by table.
pub fn merge(mut base: toml::Table, over: &toml::Table) -> toml::Table {
    for (k, v) in over {
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => {
                let merged = merge(std::mem::take(b), o);
                *b = merged;
            }
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
    base
}
