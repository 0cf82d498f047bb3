//! The configuration as a TOML table: the key schema, a file or preset with `--set` overrides
//! laid over it ([`load`]), the short names ([`ALIASES`]) that `--set` and `--grid` share, a
//! number standing for every element of an array key (in a file as with `--set`), unknown keys
//! refused with a suggestion, and the dotted-path access the sweep's grid axes use.

use std::path::Path;

use crate::physics::law::Pulse;
use crate::setup::config::{preset, Config, ConfigError, Mismatch, NominalConfig};

/// The short names of `--set` and `--grid` (see `docs/sweep.md`): name → key paths (a trailing
/// `.N` is element N, numbered from 1, of an array key; an array key without it sets every
/// element).
pub const ALIASES: [(&str, &[&str]); 13] = [
    ("gamma", &["law.gamma_p", "law.gamma_d"]),
    ("gamma_p", &["law.gamma_p"]),
    ("gamma_d", &["law.gamma_d"]),
    ("gamma1", &["law.gamma_p.1", "law.gamma_d.1"]),
    ("gamma2", &["law.gamma_p.2", "law.gamma_d.2"]),
    ("gamma_p1", &["law.gamma_p.1"]),
    ("gamma_p2", &["law.gamma_p.2"]),
    ("gamma_d1", &["law.gamma_d.1"]),
    ("gamma_d2", &["law.gamma_d.2"]),
    ("a", &["law.a"]),
    ("h", &["law.h"]),
    ("mismatch", &["plant.mismatch"]),
    ("dt", &["sim.dt"]),
];

/// The tables that also take a number (`plant.mismatch = 0.3`, see [`Mismatch`]); the schema
/// lists their keys.
const SCALAR_TABLES: [&str; 1] = ["plant.mismatch"];

/// Whether the table at `path` also takes a number in its place.
pub fn takes_scalar(path: &str) -> bool {
    SCALAR_TABLES.contains(&path)
}

/// The table a number at `path` stands for, when a key below it is written
/// (`plant.mismatch.m2` over `plant.mismatch = 0.3`).
fn expand_scalar(path: &str, v: &toml::Value) -> Option<toml::Value> {
    let p = match v {
        toml::Value::Float(f) => *f,
        toml::Value::Integer(i) => *i as f64,
        _ => return None,
    };
    (path == "plant.mismatch").then(|| toml::Value::Table(Mismatch::all(p).to_table()))
}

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
    let mut t = toml::Table::try_from(&c).expect("default config serialises");
    // The keys a default config leaves out: `[ilc]`, `init.redraw`, `init.jitter`, the
    // disturbance's trial-to-trial variation.
    let ilc = toml::Table::try_from(crate::setup::ilc_config::IlcConfig::default())
        .expect("[ilc] serialises");
    t.insert("ilc".into(), toml::Value::Table(ilc));
    let jitter = crate::setup::ilc_config::DEFAULT_JITTER.map(toml::Value::Float);
    set_path(&mut t, "init.jitter", toml::Value::Array(jitter.to_vec())).expect("init is a table");
    set_path(&mut t, "init.redraw", "every-trial".into()).expect("init is a table");
    for k in ["amplitude_sd", "phase_sd", "rho"] {
        let v = match k {
            "amplitude_sd" => toml::Value::Array(vec![0.0.into(), 0.0.into()]),
            _ => 0.0.into(),
        };
        set_path(&mut t, &format!("plant.disturbance.{k}"), v).expect("a disturbance key");
    }
    let mismatch = toml::Value::Table(Mismatch::default().to_table());
    set_path(&mut t, "plant.mismatch", mismatch).expect("plant.mismatch is a key");
    t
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
            (Some(toml::Value::Table(_)), toml::Value::Integer(_) | toml::Value::Float(_))
                if takes_scalar(&path) => {}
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
    unknown_among(given, &key_paths())
}

fn unknown_among(given: &str, keys: &[String]) -> ConfigError {
    let hint = match closest(given, keys.iter().map(String::as_str)) {
        Some(k) => format!(" (did you mean `{k}`?)"),
        None => String::new(),
    };
    ConfigError::UnknownKey {
        key: given.to_string(),
        hint,
    }
}

fn is_num(v: &toml::Value) -> bool {
    matches!(v, toml::Value::Integer(_) | toml::Value::Float(_))
}

/// A number given for an array-of-numbers key (`--set law.gamma_p=300`, `gamma_p = 300` in a
/// file) stands for every element, as a grid axis on that key does; anything else is left as
/// given.
fn broadcast(schema: &toml::Table, path: &str, value: toml::Value) -> toml::Value {
    match get_path(schema, path) {
        Some(toml::Value::Array(a)) if is_num(&value) && !a.is_empty() && a.iter().all(is_num) => {
            toml::Value::Array(vec![value; a.len()])
        }
        _ => value,
    }
}

/// [`broadcast`] over every key of a table (free-form below `sweep.grid`).
fn broadcast_all(schema: &toml::Table, t: &mut toml::Table, prefix: &str) {
    for (k, v) in t.iter_mut() {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        match v {
            toml::Value::Table(sub) if path != "sweep.grid" => broadcast_all(schema, sub, &path),
            other if is_num(other) => *other = broadcast(schema, &path, other.clone()),
            _ => {}
        }
    }
}

/// Element `.N` (numbered from 1) of an array-of-numbers key: (`parent`, index from 0).
fn element<'a>(schema: &toml::Table, path: &'a str) -> Option<(&'a str, usize)> {
    let (parent, last) = path.rsplit_once('.')?;
    let n: usize = last.parse().ok()?;
    match get_path(schema, parent) {
        Some(toml::Value::Array(a)) if a.iter().all(is_num) && (1..=a.len()).contains(&n) => {
            Some((parent, n - 1))
        }
        _ => None,
    }
}

/// The key paths one `--set` key writes: an alias's ([`ALIASES`]), or the key itself; refused
/// (with a suggestion among the keys and the aliases) when it names no key.
fn set_targets(schema: &toml::Table, key: &str) -> Result<Vec<String>, ConfigError> {
    if let Some((_, paths)) = ALIASES.iter().find(|(a, _)| *a == key) {
        return Ok(paths.iter().map(|p| p.to_string()).collect());
    }
    let known = get_path(schema, key).is_some()
        || element(schema, key).is_some()
        || key.starts_with("sweep.grid.");
    if known {
        return Ok(vec![key.to_string()]);
    }
    let mut names = key_paths();
    names.extend(ALIASES.iter().map(|(a, _)| a.to_string()));
    Err(unknown_among(key, &names))
}

/// Writes one `--set` into the user's table `user`: at every key its name stands for, a number
/// broadcast over an array key, or one element of an array (the rest as `below`, the preset
/// and the file, has them).
fn apply_set(
    schema: &toml::Table,
    user: &mut toml::Table,
    below: &toml::Table,
    set: &str,
) -> Result<(), ConfigError> {
    let (k, v) = split_set(set)?;
    let value = parse_value(v);
    for path in set_targets(schema, k)? {
        match element(schema, &path) {
            Some((parent, i)) => {
                let merged = merge(below.clone(), user);
                let mut arr = match get_path(&merged, parent) {
                    Some(toml::Value::Array(a)) => a.clone(),
                    _ => return Err(unknown_key(&path)),
                };
                if i >= arr.len() {
                    return Err(unknown_key(&path));
                }
                arr[i] = value.clone();
                set_path(user, parent, toml::Value::Array(arr))?;
            }
            None => set_path(user, &path, broadcast(schema, &path, value.clone()))?,
        }
    }
    Ok(())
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
    for (n, p) in parts[..parts.len() - 1].iter().enumerate() {
        let entry = cur
            .entry(p.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()));
        if let Some(t) = expand_scalar(&parts[..=n].join("."), entry) {
            *entry = t;
        }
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
    let schema = schema();
    check_keys(table, &schema, "")?;
    let mut table = table.clone();
    broadcast_all(&schema, &mut table, "");
    let de = toml::Value::Table(table);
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
/// then each `--set` in order. Returns it with the table of what the file and the sets gave.
pub fn load(
    path: Option<&Path>,
    preset_name: &str,
    sets: &[String],
) -> Result<(Config, toml::Table), ConfigError> {
    let table = match path {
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
    let base = toml::Table::try_from(preset(preset_name)?).expect("preset serialises");
    load_over(base, table, sets)
}

/// The configuration of `user` laid over `base` (a preset's table, or a recorded study's), with
/// each `--set` applied to `user` in order; returns it with `user` as the sets left it.
pub fn load_over(
    base: toml::Table,
    mut user: toml::Table,
    sets: &[String],
) -> Result<(Config, toml::Table), ConfigError> {
    let schema = schema();
    for s in sets {
        apply_set(&schema, &mut user, &base, s)?;
    }
    let merged = merge(base, &user);
    let cfg = from_table(&merged)?;
    Ok((cfg, user))
}

/// `over` laid over `base`, table by table (a table over a number that stands for one, as
/// `plant.mismatch.g` over `plant.mismatch = 0.3`, is laid over the table the number is).
pub fn merge(base: toml::Table, over: &toml::Table) -> toml::Table {
    merge_at(base, over, "")
}

fn merge_at(mut base: toml::Table, over: &toml::Table, prefix: &str) -> toml::Table {
    for (k, v) in over {
        let path = if prefix.is_empty() {
            k.clone()
        } else {
            format!("{prefix}.{k}")
        };
        if let (Some(b), toml::Value::Table(_)) = (base.get_mut(k), v) {
            if let Some(t) = expand_scalar(&path, b) {
                *b = t;
            }
        }
        match (base.get_mut(k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => {
                let merged = merge_at(std::mem::take(b), o, &path);
                *b = merged;
            }
            _ => {
                base.insert(k.clone(), v.clone());
            }
        }
    }
    base
}
