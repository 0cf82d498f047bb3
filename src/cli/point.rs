//! `run --point DIR[@POINT|#RANK]`: a finished sweep's point or tune's candidate as the run's
//! configuration, at full precision: the study's recorded base configuration (manifest.json
//! `identity.config`) with the point's axis values as points.csv or candidates.csv records them
//! (each number in its shortest round-trip form, so read back bit for bit), and for a sweep
//! `sim.arms` = its arms per point; the run's `--set`s go on top (docs/sweep.md, "Re-running a
//! point").

use std::path::{Path, PathBuf};

use serde_json::Value;

use crate::cli::args::ConfigArgs;
use crate::setup::config::{Config, ConfigError};
use crate::setup::plan::Plan;
use crate::study::grid::{self, Axis};
use crate::study::manifest::{Manifest, Status};
use crate::study::spec::FromPoint;

/// Which point of the study.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Pick {
    /// The point (sweep) or candidate (tune) number, from 0, as points.csv and candidates.csv
    /// number them.
    Number(usize),
    /// The rank, from 1: a sweep's in best.json `ranking`, a tune's among best.json
    /// `survivors` (the last round's, best first).
    Rank(usize),
}

/// `--point DIR[@POINT|#RANK]`, parsed.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct PointRef {
    pub dir: PathBuf,
    pub pick: Pick,
}

fn bad(given: &str, why: impl std::fmt::Display) -> ConfigError {
    ConfigError::Usage(format!("--point {given}: {why}"))
}

/// Parses `DIR` (rank 1: the best), `DIR@POINT` or `DIR#RANK`.
pub fn parse(given: &str) -> Result<PointRef, ConfigError> {
    let expected = "expected DIR, DIR@POINT (the point number, from 0) or DIR#RANK (from 1)";
    let Some(i) = given.rfind(['@', '#']) else {
        return Ok(PointRef {
            dir: given.into(),
            pick: Pick::Rank(1),
        });
    };
    let (dir, rest) = (&given[..i], &given[i + 1..]);
    if dir.is_empty() || rest.is_empty() || !rest.bytes().all(|b| b.is_ascii_digit()) {
        if Path::new(given).is_dir() {
            return Ok(PointRef {
                dir: given.into(),
                pick: Pick::Rank(1),
            });
        }
        return Err(bad(given, expected));
    }
    let n: usize = rest.parse().map_err(|_| bad(given, expected))?;
    let pick = if given.as_bytes()[i] == b'@' {
        Pick::Number(n)
    } else if n == 0 {
        return Err(bad(given, "ranks are numbered from 1"));
    } else {
        Pick::Rank(n)
    };
    Ok(PointRef {
        dir: dir.into(),
        pick,
    })
}

/// The configuration of the point, as a table, and what it was taken from (for manifest.json
/// `from_point` and the line printed before the run).
pub struct Taken {
    pub table: toml::Table,
    pub record: FromPoint,
    pub text: String,
}

fn read_json(given: &str, path: &Path) -> Result<Value, ConfigError> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| bad(given, format!("cannot read {}: {e}", path.display())))?;
    serde_json::from_str(&text).map_err(|e| bad(given, format!("{}: {e}", path.display())))
}

/// The point's number: as given, or the study's point at that rank in best.json.
fn number(given: &str, dir: &Path, command: &str, pick: Pick) -> Result<usize, ConfigError> {
    let r = match pick {
        Pick::Number(n) => return Ok(n),
        Pick::Rank(r) => r,
    };
    let best = read_json(given, &dir.join("best.json"))?;
    let (list, key) = match command {
        "sweep" => ("ranking", "point"),
        _ => ("survivors", "candidate"),
    };
    let ranked = best[list].as_array().cloned().unwrap_or_default();
    match ranked.get(r - 1).and_then(|e| e[key].as_u64()) {
        Some(n) => Ok(n as usize),
        None if ranked.is_empty() => Err(bad(given, "best.json ranks no point")),
        None => Err(bad(
            given,
            format!(
                "best.json `{list}` ranks {} point(s); give DIR@POINT ({} numbers every point)",
                ranked.len(),
                if command == "sweep" {
                    "points.csv"
                } else {
                    "candidates.csv"
                }
            ),
        )),
    }
}

/// The study's axis names: a sweep's `identity.study.axes`, a tune's `identity.study.candidates`.
fn axis_names(m: &Manifest) -> Vec<String> {
    let Some(study) = m.identity.as_ref().map(|i| &i.study) else {
        return Vec::new();
    };
    match (&study.axes, &study.candidates) {
        (Some(a), _) => a.iter().map(|x| x.name.clone()).collect(),
        (None, Some(c)) => c.iter().map(|x| x.name.clone()).collect(),
        _ => Vec::new(),
    }
}

/// The cells of point `n`'s row in points.csv or candidates.csv, by column name.
fn row_of(given: &str, path: &Path, n: usize) -> Result<Vec<(String, String)>, ConfigError> {
    let mut r = csv::Reader::from_path(path)
        .map_err(|e| bad(given, format!("cannot read {}: {e}", path.display())))?;
    let head: Vec<String> = r
        .headers()
        .map_err(|e| bad(given, format!("{}: {e}", path.display())))?
        .iter()
        .map(String::from)
        .collect();
    let mut count = 0;
    for rec in r.records() {
        let rec = rec.map_err(|e| bad(given, format!("{}: {e}", path.display())))?;
        count += 1;
        if rec.get(0) == Some(n.to_string().as_str()) {
            return Ok(head
                .iter()
                .cloned()
                .zip(rec.iter().map(String::from))
                .collect());
        }
    }
    Err(bad(
        given,
        format!(
            "{} has points 0 to {} (numbered from 0), not {n}",
            path.display(),
            count.max(1) - 1
        ),
    ))
}

/// Writes the axis `name`'s recorded value `text` into `table`: a word for a categorical
/// axis, else the number (read back exactly from its shortest round-trip form).
fn apply_axis(
    given: &str,
    table: &mut toml::Table,
    name: &str,
    text: &str,
) -> Result<(), ConfigError> {
    let targets = grid::resolve_key(name).map_err(|e| bad(given, e))?;
    let categorical = targets.iter().any(|t| t.categorical);
    let (values, labels) = if categorical {
        (vec![0.0], vec![text.to_string()])
    } else {
        let v: f64 = text
            .parse()
            .map_err(|_| bad(given, format!("axis `{name}`: `{text}` is not a number")))?;
        (vec![v], Vec::new())
    };
    let axis = Axis {
        name: name.into(),
        targets,
        values,
        labels,
    };
    axis.apply(table, axis.values[0])
}

/// The configuration of `r`'s point: the study's base configuration with the point's values
/// (and, for a sweep, `sim.arms` = its arms per point).
pub fn take(given: &str, r: &PointRef) -> Result<Taken, ConfigError> {
    let dir = &r.dir;
    let m = Manifest::read(
        dir,
        &format!("--point {given}"),
        "not a finished run, sweep or tune",
    )?;
    let command = m.command.clone();
    let file = match command.as_str() {
        "sweep" => "points.csv",
        "tune" => "candidates.csv",
        other => {
            return Err(bad(
                given,
                format!("{} holds a `{other}`, not a sweep or a tune", dir.display()),
            ))
        }
    };
    if m.status != Some(Status::Complete) {
        return Err(bad(
            given,
            format!("the {command} in {} is not finished", dir.display()),
        ));
    }
    let ident = m.identity(&format!("--point {given}"))?;
    let base: Config = serde_json::from_value(ident.config.clone())
        .map_err(|e| bad(given, format!("manifest.json `identity.config`: {e}")))?;
    let mut table = base.to_table();
    if let Some(arms) = ident.study.arms_per_point {
        crate::setup::table::set_path(&mut table, "sim.arms", toml::Value::Integer(arms as i64))?;
    }
    let n = number(given, dir, &command, r.pick)?;
    let row = row_of(given, &dir.join(file), n)?;
    let mut values = std::collections::BTreeMap::new();
    let mut shown = Vec::new();
    for name in axis_names(&m) {
        let text = row
            .iter()
            .find(|(h, _)| *h == name)
            .map(|(_, v)| v.clone())
            .ok_or_else(|| bad(given, format!("{file} has no column `{name}`")))?;
        apply_axis(given, &mut table, &name, &text)?;
        shown.push(format!("{name}={text}"));
        values.insert(name, text);
    }
    let what = if command == "sweep" {
        "point"
    } else {
        "candidate"
    };
    let rank = match r.pick {
        Pick::Rank(k) => format!(" (rank {k})"),
        Pick::Number(_) => String::new(),
    };
    Ok(Taken {
        table,
        record: FromPoint {
            dir: dir.display().to_string(),
            command: command.clone(),
            point: (command == "sweep").then_some(n),
            candidate: (command != "sweep").then_some(n),
            rank: match r.pick {
                Pick::Rank(k) => Some(k),
                Pick::Number(_) => None,
            },
            values,
        },
        text: format!(
            "--point: the {command} in {}, {what} {n}{rank}: {}",
            dir.display(),
            shown.join(", ")
        ),
    })
}

/// The run's plan: `cfg` with `extra`, over `--point`'s configuration when it is given (then
/// said on stderr, and returned for manifest.json `from_point`).
pub fn plan(
    cfg: &ConfigArgs,
    point: Option<&str>,
    extra: &[String],
) -> anyhow::Result<(Plan, Option<Taken>)> {
    let taken = match point {
        Some(p) => Some(take(p, &parse(p)?)?),
        None => None,
    };
    let plan = cfg.plan_over(taken.as_ref().map(|t| t.table.clone()), extra)?;
    if let Some(t) = &taken {
        eprintln!("{}", t.text);
    }
    Ok((plan, taken))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn point_syntax() {
        let p = parse("out/sw@3").unwrap();
        assert_eq!((p.dir, p.pick), (PathBuf::from("out/sw"), Pick::Number(3)));
        let p = parse("out/sw#2").unwrap();
        assert_eq!(p.pick, Pick::Rank(2));
        assert_eq!(parse("out/sw").unwrap().pick, Pick::Rank(1));
        assert!(parse("out/sw#0").is_err());
        assert!(parse("out/sw@x").is_err());
        assert!(parse("@3").is_err());
    }
}
