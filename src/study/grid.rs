//! Grid axes of a sweep: `--grid KEY=VALUES` and `[sweep.grid]` parsed into [`Axis`]es
//! (aliases resolved, values parsed and checked), their cartesian product, and how an axis value
//! is written into a configuration table. The syntax is in `docs/sweep.md`.

use std::collections::BTreeMap;

use crate::setup::config::{self, ConfigError};
use crate::setup::table;

/// Most grid points a sweep may have.
pub const MAX_POINTS: usize = 100_000;

/// A problem with the grid or the sweep's options, naming the flag or key and the bad value.
#[derive(Debug, thiserror::Error)]
pub enum SweepError {
    #[error("{origin} {key}={raw}: {msg}")]
    BadAxis {
        /// `--grid` or `[sweep.grid]`.
        origin: String,
        key: String,
        raw: String,
        msg: String,
    },
    #[error("--grid {0}: expected KEY=VALUES (e.g. gamma=50,100,200 or a=1:4:7)")]
    BadGridArg(String),
    #[error("no grid: give --grid KEY=VALUES or a [sweep.grid] table")]
    NoGrid,
    #[error("grid axes `{0}` and `{1}` both set `{2}`")]
    Overlap(String, String, String),
    #[error("the grid has {0} points (most allowed: {MAX_POINTS})")]
    TooBig(usize),
    #[error("--arms-per-point {0}: must be 1 to 4294967295 in all (points × arms = {1})")]
    BadArms(u64, u128),
    /// `err` is not marked as the source, so that `{:#}` prints it once.
    #[error("grid point {index} ({params}): {err}")]
    BadPoint {
        index: usize,
        params: String,
        err: ConfigError,
    },
    #[error("grid axis `{axis}`: {reason}; drop the axis or change the configuration")]
    InertAxis { axis: String, reason: String },
    /// The same axis given twice on the command line (by one name, or by an alias and its key
    /// path): the later one would silently replace the first.
    #[error("{origin} {second}: the same axis as {origin} {first}; give each axis once")]
    Repeated {
        /// `--grid` or `--space`.
        origin: String,
        first: String,
        second: String,
    },
}

/// Where an axis writes its value: a key path, and for an array key one element (0-based) or
/// every element.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Target {
    pub path: String,
    /// `Some(i)`: element `i` of an array key; `None`: the scalar, or every element of an array.
    pub index: Option<usize>,
    /// The key holds whole numbers (e.g. `sim.substeps`).
    pub integer: bool,
    /// The key holds a word or a boolean (`law.rectify`, `law.keep_rectify`): the axis's values
    /// are indices into its labels.
    pub categorical: bool,
}

impl Target {
    /// The key as the docs write it: `law.gamma_p.1` for element 0 (elements numbered from 1).
    pub fn display(&self) -> String {
        match self.index {
            Some(i) => format!("{}.{}", self.path, i + 1),
            None => self.path.clone(),
        }
    }
}

/// One axis of the grid: its name as given, the keys it sets and its values.
#[derive(Clone, Debug, PartialEq)]
pub struct Axis {
    pub name: String,
    pub targets: Vec<Target>,
    /// The values; for a categorical axis the indices 0, 1, … of `labels`.
    pub values: Vec<f64>,
    /// A categorical axis's values as given (`shrinking`, `fixed`, `true`); empty for a numeric
    /// axis.
    pub labels: Vec<String>,
}

impl Axis {
    /// Whether the axis sets a word or boolean key (`--grid law.rectify=shrinking,fixed,none`).
    pub fn is_categorical(&self) -> bool {
        !self.labels.is_empty()
    }

    /// A value as people read it: the label of a categorical axis, else the number (shortest
    /// round-trip form, as in the CSV files).
    pub fn value_text(&self, v: f64) -> String {
        match self.labels.get(v as usize) {
            Some(l) if self.is_categorical() => l.clone(),
            _ => format!("{v}"),
        }
    }

    /// A value for JSON: the label (a string or boolean) or the number.
    pub fn value_json(&self, v: f64) -> serde_json::Value {
        if self.is_categorical() {
            match self.value_toml(v) {
                toml::Value::Boolean(b) => serde_json::Value::Bool(b),
                other => serde_json::Value::String(other.as_str().unwrap_or_default().into()),
            }
        } else {
            serde_json::json!(v)
        }
    }

    /// A value as the TOML the configuration takes.
    fn value_toml(&self, v: f64) -> toml::Value {
        let label = &self.labels[v as usize];
        match label.as_str() {
            "true" => toml::Value::Boolean(true),
            "false" => toml::Value::Boolean(false),
            _ => toml::Value::String(label.clone()),
        }
    }

    /// Writes the axis's value `v` into a config table, at every key the axis sets.
    pub fn apply(&self, table: &mut toml::Table, v: f64) -> Result<(), ConfigError> {
        for t in &self.targets {
            if t.categorical {
                apply_value(table, t, self.value_toml(v))?;
            } else {
                apply(table, t, v)?;
            }
        }
        Ok(())
    }
}

/// The short names of `--grid` and `--set` (see `docs/sweep.md`), kept with the schema.
pub use crate::setup::table::ALIASES;

fn is_number(v: &toml::Value) -> bool {
    matches!(v, toml::Value::Integer(_) | toml::Value::Float(_))
}

/// Resolves one key path (no alias) to a target, or says why not.
fn resolve_path(schema: &toml::Table, key: &str) -> Result<Target, String> {
    if key.starts_with("sweep.") || key == "sweep" {
        return Err(format!("`{key}` cannot be a grid axis"));
    }
    if key == "sim.arms" {
        return Err("`sim.arms` cannot be a grid axis (use --arms-per-point)".into());
    }
    if let Some(v) = table::get_path(schema, key) {
        return match v {
            toml::Value::Integer(_) => Ok(Target {
                path: key.into(),
                index: None,
                integer: true,
                categorical: false,
            }),
            toml::Value::Float(_) => Ok(Target {
                path: key.into(),
                index: None,
                integer: false,
                categorical: false,
            }),
            toml::Value::Array(a) if a.iter().all(is_number) => Ok(Target {
                path: key.into(),
                index: None,
                integer: false,
                categorical: false,
            }),
            toml::Value::String(_) | toml::Value::Boolean(_) => Ok(Target {
                path: key.into(),
                index: None,
                integer: false,
                categorical: true,
            }),
            // A table that takes a number in its place (`plant.mismatch`): the number.
            toml::Value::Table(_) if table::takes_scalar(key) => Ok(Target {
                path: key.into(),
                index: None,
                integer: false,
                categorical: false,
            }),
            toml::Value::Table(_) => Err(format!("`{key}` is a table, not a numeric key")),
            _ => Err(format!("`{key}` is not a numeric key")),
        };
    }
    if let Some((parent, last)) = key.rsplit_once('.') {
        if let (Ok(n), Some(toml::Value::Array(a))) =
            (last.parse::<usize>(), table::get_path(schema, parent))
        {
            if !a.iter().all(is_number) {
                return Err(format!("`{parent}` is not a numeric key"));
            }
            if n == 0 || n > a.len() {
                return Err(format!(
                    "`{parent}` has elements .1 to .{} (numbered from 1), not .{n}",
                    a.len()
                ));
            }
            return Ok(Target {
                path: parent.into(),
                index: Some(n - 1),
                integer: false,
                categorical: false,
            });
        }
    }
    let keys = table::key_paths();
    let names = ALIASES
        .iter()
        .map(|(a, _)| *a)
        .chain(keys.iter().map(String::as_str));
    let hint = match table::closest(key, names) {
        Some(k) => format!(" (did you mean `{k}`?)"),
        None => String::new(),
    };
    Err(format!("unknown config key `{key}`{hint}"))
}

/// The targets of an axis name: an alias, or a key path.
pub fn resolve_key(key: &str) -> Result<Vec<Target>, String> {
    let schema = table::schema();
    match ALIASES.iter().find(|(a, _)| *a == key) {
        Some((_, paths)) => paths.iter().map(|p| resolve_path(&schema, p)).collect(),
        None => Ok(vec![resolve_path(&schema, key)?]),
    }
}

fn parse_number(s: &str) -> Result<f64, String> {
    let t = s.trim();
    if t.is_empty() {
        return Err("empty value".into());
    }
    match t.parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        Ok(_) => Err(format!("`{t}` is not a finite number")),
        Err(_) => Err(format!("`{t}` is not a number")),
    }
}

/// Parses `v1,v2,...` or `start:stop:count` (`count` values evenly spaced, both ends included).
pub fn parse_values(raw: &str) -> Result<Vec<f64>, String> {
    let raw = raw.trim();
    if raw.is_empty() {
        return Err("no values (give v1,v2,... or start:stop:count)".into());
    }
    if raw.contains(':') {
        let parts: Vec<&str> = raw.split(':').collect();
        if parts.len() != 3 {
            return Err("a range is start:stop:count".into());
        }
        let start = parse_number(parts[0])?;
        let stop = parse_number(parts[1])?;
        let count: u64 = parts[2]
            .trim()
            .parse()
            .map_err(|_| format!("count `{}` is not a whole number", parts[2].trim()))?;
        if count == 0 {
            return Err("count 0: a range needs at least one value".into());
        }
        if count > MAX_POINTS as u64 {
            return Err(format!("count {count} is too large"));
        }
        if count == 1 {
            return Ok(vec![start]);
        }
        let n = (count - 1) as f64;
        return Ok((0..count)
            .map(|i| {
                if i == count - 1 {
                    stop
                } else {
                    start + (stop - start) * i as f64 / n
                }
            })
            .collect());
    }
    raw.split(',').map(parse_number).collect()
}

/// Parses the values of a `[sweep.grid]` entry: an array of numbers, a number, or a string in
/// the `--grid` syntax.
fn values_of_toml(v: &toml::Value) -> Result<Vec<f64>, String> {
    match v {
        toml::Value::Array(a) => {
            if a.is_empty() {
                return Err("no values (empty array)".into());
            }
            a.iter()
                .map(|x| match x {
                    toml::Value::Integer(i) => Ok(*i as f64),
                    toml::Value::Float(f) if f.is_finite() => Ok(*f),
                    other => Err(format!("`{other}` is not a finite number")),
                })
                .collect()
        }
        toml::Value::Integer(i) => Ok(vec![*i as f64]),
        toml::Value::Float(f) if f.is_finite() => Ok(vec![*f]),
        toml::Value::String(s) => parse_values(s),
        other => Err(format!(
            "`{other}` is not a number, an array or a range string"
        )),
    }
}

/// The words of a categorical axis in `[sweep.grid]`: an array of strings or booleans, or one
/// string in the `--grid` syntax (`"shrinking,fixed"`).
fn words_of_toml(v: &toml::Value) -> Result<Vec<String>, String> {
    let word = |x: &toml::Value| match x {
        toml::Value::String(s) => Ok(s.trim().to_string()),
        toml::Value::Boolean(b) => Ok(b.to_string()),
        other => Err(format!("`{other}` is not a word or a boolean")),
    };
    match v {
        toml::Value::Array(a) => a.iter().map(word).collect(),
        toml::Value::String(s) => Ok(s.split(',').map(|w| w.trim().to_string()).collect()),
        other => Ok(vec![word(other)?]),
    }
}

/// A categorical axis from its words, each checked against the configuration (so that a
/// misspelt variant is refused here, naming the key and the known variants).
fn categorical_axis(key: &str, targets: Vec<Target>, words: Vec<String>) -> Result<Axis, String> {
    if words.is_empty() || words.iter().any(String::is_empty) {
        return Err("empty value (give the words separated by commas)".into());
    }
    for (i, w) in words.iter().enumerate() {
        if words[..i].contains(w) {
            return Err(format!("`{w}` is given twice"));
        }
    }
    let axis = Axis {
        name: key.into(),
        targets,
        values: (0..words.len()).map(|i| i as f64).collect(),
        labels: words,
    };
    let base = toml::Table::try_from(config::Config::default()).expect("config serialises");
    for v in &axis.values {
        let mut t = base.clone();
        axis.apply(&mut t, *v).map_err(|e| e.to_string())?;
        table::from_table(&t).map_err(|e| e.to_string())?;
    }
    Ok(axis)
}

fn check_integer(axis: &Axis) -> Result<(), String> {
    if axis.targets.iter().any(|t| t.integer) {
        for v in &axis.values {
            if v.fract() != 0.0 || *v < 0.0 || *v > u32::MAX as f64 {
                return Err(format!("`{v}`: this key takes whole numbers ≥ 0"));
            }
        }
    }
    Ok(())
}

/// One axis from `KEY=VALUES` (`--grid`).
pub fn parse_grid_arg(arg: &str) -> Result<Axis, SweepError> {
    let (key, raw) = arg
        .split_once('=')
        .ok_or_else(|| SweepError::BadGridArg(arg.to_string()))?;
    let key = key.trim();
    if key.is_empty() {
        return Err(SweepError::BadGridArg(arg.to_string()));
    }
    let bad = |msg: String| SweepError::BadAxis {
        origin: "--grid".into(),
        key: key.into(),
        raw: raw.into(),
        msg,
    };
    let targets = resolve_key(key).map_err(bad)?;
    let axis = if targets.iter().any(|t| t.categorical) {
        let words: Vec<String> = raw.split(',').map(|w| w.trim().to_string()).collect();
        categorical_axis(key, targets, words).map_err(bad)?
    } else {
        Axis {
            name: key.into(),
            targets,
            values: parse_values(raw).map_err(bad)?,
            labels: Vec::new(),
        }
    };
    check_integer(&axis).map_err(bad)?;
    Ok(axis)
}

/// The axes of `[sweep.grid]`, in key order.
pub fn axes_from_config(grid: &BTreeMap<String, toml::Value>) -> Result<Vec<Axis>, SweepError> {
    grid.iter()
        .map(|(key, v)| {
            let bad = |msg: String| SweepError::BadAxis {
                origin: "[sweep.grid]".into(),
                key: key.clone(),
                raw: v.to_string(),
                msg,
            };
            let targets = resolve_key(key).map_err(bad)?;
            let axis = if targets.iter().any(|t| t.categorical) {
                categorical_axis(key, targets, words_of_toml(v).map_err(bad)?).map_err(bad)?
            } else {
                Axis {
                    name: key.clone(),
                    targets,
                    values: values_of_toml(v).map_err(bad)?,
                    labels: Vec::new(),
                }
            };
            check_integer(&axis).map_err(bad)?;
            Ok(axis)
        })
        .collect()
}

/// Whether `a` and `b` are one axis: the same name, or the same keys (an alias and its key
/// path, `gamma_p` and `law.gamma_p`).
fn same_axis(a: &Axis, b: &Axis) -> bool {
    a.name == b.name || a.targets == b.targets
}

/// Refuses an axis given twice among the axes of one flag (`origin`: `--grid`, `--space`), by
/// one name or by an alias and its key path.
pub fn check_distinct(origin: &str, axes: &[Axis]) -> Result<(), SweepError> {
    for (i, b) in axes.iter().enumerate() {
        if let Some(a) = axes[..i].iter().find(|a| same_axis(a, b)) {
            return Err(SweepError::Repeated {
                origin: origin.into(),
                first: a.name.clone(),
                second: b.name.clone(),
            });
        }
    }
    Ok(())
}

/// The grid: the file's axes, each replaced by the `--grid` axis of the same name (or the same
/// keys), then the other `--grid` axes in order. Refuses a `--grid` axis given twice
/// ([`check_distinct`]) and two axes that set the same key.
pub fn combine_axes(file: Vec<Axis>, cli: Vec<Axis>) -> Result<Vec<Axis>, SweepError> {
    check_distinct("--grid", &cli)?;
    let mut axes = file;
    for a in cli {
        match axes.iter_mut().find(|x| same_axis(x, &a)) {
            Some(x) => *x = a,
            None => axes.push(a),
        }
    }
    if axes.is_empty() {
        return Err(SweepError::NoGrid);
    }
    for (i, a) in axes.iter().enumerate() {
        for b in &axes[i + 1..] {
            for ta in &a.targets {
                for tb in &b.targets {
                    let nested =
                        |x: &Target, y: &Target| x.path.starts_with(&format!("{}.", y.path));
                    let clash = (ta.path == tb.path
                        && (ta.index.is_none() || tb.index.is_none() || ta.index == tb.index))
                        || nested(ta, tb)
                        || nested(tb, ta);
                    if clash {
                        let key = if ta.index.is_some() { ta } else { tb };
                        return Err(SweepError::Overlap(
                            a.name.clone(),
                            b.name.clone(),
                            key.display(),
                        ));
                    }
                }
            }
        }
    }
    let n = axes
        .iter()
        .try_fold(1usize, |acc, a| acc.checked_mul(a.values.len()))
        .unwrap_or(usize::MAX);
    if n > MAX_POINTS {
        return Err(SweepError::TooBig(n));
    }
    Ok(axes)
}

/// Every grid point's values, one per axis; the last axis varies fastest.
pub fn grid_points(axes: &[Axis]) -> Vec<Vec<f64>> {
    let mut pts: Vec<Vec<f64>> = vec![Vec::new()];
    for a in axes {
        pts = pts
            .into_iter()
            .flat_map(|p| {
                a.values.iter().map(move |v| {
                    let mut q = p.clone();
                    q.push(*v);
                    q
                })
            })
            .collect();
    }
    pts
}

fn get_path_mut<'a>(table: &'a mut toml::Table, path: &str) -> Option<&'a mut toml::Value> {
    let mut parts = path.split('.');
    let mut cur = table.get_mut(parts.next()?)?;
    for p in parts {
        cur = cur.as_table_mut()?.get_mut(p)?;
    }
    Some(cur)
}

/// Writes the number `v` at `target` in a config table.
pub fn apply(table: &mut toml::Table, target: &Target, v: f64) -> Result<(), ConfigError> {
    let value = if target.integer {
        toml::Value::Integer(v as i64)
    } else {
        toml::Value::Float(v)
    };
    apply_value(table, target, value)
}

/// Writes `value` at `target` in a config table (every element of an array key without index).
fn apply_value(
    table: &mut toml::Table,
    target: &Target,
    value: toml::Value,
) -> Result<(), ConfigError> {
    match get_path_mut(table, &target.path) {
        Some(toml::Value::Array(a)) => match target.index {
            Some(i) if i < a.len() => a[i] = value,
            Some(_) => return Err(table::unknown_key(&target.display())),
            None => a.iter_mut().for_each(|x| *x = value.clone()),
        },
        Some(slot) => *slot = value,
        None => table::set_path(table, &target.path, value)?,
    }
    Ok(())
}

/// `name=value, ...` of a point, for messages and tables.
pub fn point_label(axes: &[Axis], values: &[f64]) -> String {
    axes.iter()
        .zip(values)
        .map(|(a, v)| format!("{}={}", a.name, a.value_text(*v)))
        .collect::<Vec<_>>()
        .join(", ")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::setup::config::Config;

    #[test]
    fn ranges_and_lists() {
        assert_eq!(
            parse_values("1:4:7").unwrap(),
            [1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0]
        );
        assert_eq!(parse_values("5:9:1").unwrap(), [5.0]);
        assert_eq!(parse_values(" 50, 100,200 ").unwrap(), [50.0, 100.0, 200.0]);
        assert!(parse_values("1:4:0").unwrap_err().contains("count 0"));
        assert!(parse_values("1,inf").is_err());
        assert!(parse_values("").is_err());
    }

    #[test]
    fn aliases_and_elements() {
        let t = resolve_key("gamma").unwrap();
        assert_eq!(t.len(), 2);
        assert!(t.iter().all(|t| t.index.is_none()));
        let t = resolve_key("gamma_d2").unwrap();
        assert_eq!(t[0].path, "law.gamma_d");
        assert_eq!(t[0].index, Some(1));
        assert!(resolve_key("sim.substeps").unwrap()[0].integer);
        assert!(resolve_key("nominal.m2").is_ok());
        assert!(resolve_key("init.sigma.5").is_err());
        assert!(resolve_key("law.rectify").unwrap()[0].categorical);
        assert!(resolve_key("law").is_err());
    }

    #[test]
    fn apply_sets_one_element_or_all() {
        let mut t = Config::default().to_table();
        let g = resolve_key("gamma_p2").unwrap();
        apply(&mut t, &g[0], 7.0).unwrap();
        let c = table::from_table(&t).unwrap();
        assert_eq!(c.law.gamma_p, [200.0, 7.0]);
        for tg in resolve_key("gamma").unwrap() {
            apply(&mut t, &tg, 3.0).unwrap();
        }
        let c = table::from_table(&t).unwrap();
        assert_eq!((c.law.gamma_p, c.law.gamma_d), ([3.0; 2], [3.0; 2]));
        apply(&mut t, &resolve_key("nominal.m1").unwrap()[0], 1.5).unwrap();
        assert_eq!(table::from_table(&t).unwrap().nominal.m1, Some(1.5));
    }

    #[test]
    fn points_last_axis_fastest() {
        let ax = |n: &str, v: &[f64]| Axis {
            labels: Vec::new(),
            name: n.into(),
            targets: vec![],
            values: v.to_vec(),
        };
        let p = grid_points(&[ax("x", &[1.0, 2.0]), ax("y", &[10.0, 20.0, 30.0])]);
        assert_eq!(p.len(), 6);
        assert_eq!(p[1], [1.0, 20.0]);
        assert_eq!(p[3], [2.0, 10.0]);
    }
}
