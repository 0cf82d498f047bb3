//! Which points a robust selection combines (`--objective-over worst:AXIS` or `mean:AXIS`;
//! docs/sweep.md, "Robust selection"): the axis, found among the grid's axes by the name it was
//! given (or by the keys it sets: `mismatch` for a `plant.mismatch` axis), and the grid's points
//! grouped by the other axes' values, one group per combination of them. The combination of
//! the groups' objectives is `stats::robust`.

use crate::setup::config::ConfigError;
use crate::stats::objective::Over;
use crate::study::grid::{point_label, resolve_key, Axis};
use crate::study::spec::ObjectiveSpec;

/// `--objective-over worst:AXIS` or `mean:AXIS`, checked against the grid.
#[derive(Clone, Debug, PartialEq)]
pub struct RobustSpec {
    /// `--objective-over` as given (manifest.json and best.json `objective_over`).
    pub given: String,
    /// How the members combine: `Worst` or `Mean`.
    pub over: Over,
    /// The axis combined over: an index of the grid's axes.
    pub axis: usize,
}

fn bad(given: &str, msg: String) -> ConfigError {
    ConfigError::Usage(format!("--objective-over {given}: {msg}"))
}

fn names(axes: &[Axis]) -> String {
    axes.iter()
        .map(|a| a.name.as_str())
        .collect::<Vec<_>>()
        .join(", ")
}

/// The axis named `name`: by its name as given, else by the keys it sets.
fn find_axis(axes: &[Axis], name: &str) -> Option<usize> {
    (axes.iter().position(|a| a.name == name)).or_else(|| {
        let targets = resolve_key(name).ok()?;
        axes.iter().position(|a| a.targets == targets)
    })
}

impl RobustSpec {
    /// Splits `--objective-over` of `o`: `worst:AXIS` or `mean:AXIS` give the robust spec and the
    /// members' objective, read as with `single` (`--objective-trial` still chooses the trial);
    /// any other value passes through unchanged (the criterion checks it). Refused: an unknown
    /// combination word, an empty AXIS, an AXIS that is not an axis of the grid, and a grid
    /// whose other axes have fewer than two combinations of values (nothing to choose between).
    pub fn split(
        o: &ObjectiveSpec,
        axes: &[Axis],
    ) -> Result<(ObjectiveSpec, Option<RobustSpec>), ConfigError> {
        let given = o.over.as_str();
        let Some((word, name)) = given.split_once(':') else {
            return Ok((o.clone(), None));
        };
        let over = match word.trim() {
            "worst" => Over::Worst,
            "mean" => Over::Mean,
            w => {
                return Err(bad(
                    given,
                    format!("`{w}` is no combination over a grid axis: expected worst:AXIS or mean:AXIS (or single, worst, mean over trials)"),
                ))
            }
        };
        let name = name.trim();
        if name.is_empty() {
            return Err(bad(
                given,
                format!(
                    "no axis after the colon: give {}:AXIS with AXIS one of the grid's axes ({})",
                    word.trim(),
                    names(axes)
                ),
            ));
        }
        let Some(axis) = find_axis(axes, name) else {
            return Err(bad(
                given,
                format!(
                    "`{name}` is not an axis of the grid (axes: {})",
                    names(axes)
                ),
            ));
        };
        let combos: usize = (axes.iter().enumerate())
            .filter(|(k, _)| *k != axis)
            .map(|(_, a)| a.values.len())
            .product();
        if combos < 2 {
            let what = if axes.len() < 2 {
                format!("the grid has no axis besides `{}`", axes[axis].name)
            } else {
                "the grid's other axes have 1 combination of values".to_string()
            };
            return Err(bad(
                given,
                format!("{what}: nothing to choose between (a robust point is one combination of the other axes' values; add an axis with two or more values, or use --objective-over single)"),
            ));
        }
        let members = ObjectiveSpec {
            over: "single".into(),
            ..o.clone()
        };
        let spec = RobustSpec {
            given: given.to_string(),
            over,
            axis,
        };
        Ok((members, Some(spec)))
    }

    /// The axis's name as the grid has it.
    pub fn axis_name<'a>(&self, axes: &'a [Axis]) -> &'a str {
        &axes[self.axis].name
    }

    /// `worst` or `mean`.
    pub fn combine(&self) -> &'static str {
        self.over.name()
    }

    /// The grid's points grouped by the other axes' values: one group per combination of them,
    /// in the grid's order (the last other axis fastest), each the point numbers along the axis
    /// in the order of its values.
    pub fn groups(&self, axes: &[Axis]) -> Vec<Vec<usize>> {
        let sizes: Vec<usize> = axes.iter().map(|a| a.values.len()).collect();
        let n: usize = sizes.iter().product();
        let stride: usize = sizes[self.axis + 1..].iter().product();
        let len = sizes[self.axis];
        (0..n)
            .filter(|p| (p / stride).is_multiple_of(len))
            .map(|p0| (0..len).map(|v| p0 + v * stride).collect())
            .collect()
    }

    /// The other axes (indices) and their values at a group's first point (`values`: that
    /// point's values, one per axis).
    pub fn others<'a>(&self, axes: &'a [Axis], values: &[f64]) -> Vec<(&'a Axis, f64)> {
        (axes.iter().zip(values).enumerate())
            .filter(|(k, _)| *k != self.axis)
            .map(|(_, (a, v))| (a, *v))
            .collect()
    }

    /// `name=value, ...` of the other axes at a group's point, for messages and tables.
    pub fn label(&self, axes: &[Axis], values: &[f64]) -> String {
        let (ax, vs): (Vec<Axis>, Vec<f64>) = (self.others(axes, values).into_iter())
            .map(|(a, v)| (a.clone(), v))
            .unzip();
        point_label(&ax, &vs)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::study::grid::{grid_points, parse_grid_arg};

    fn spec(over: &str) -> ObjectiveSpec {
        ObjectiveSpec {
            objective: None,
            trial: Some(2),
            over: over.into(),
            max_diverged: None,
        }
    }

    fn axes(args: &[&str]) -> Vec<Axis> {
        args.iter().map(|a| parse_grid_arg(a).unwrap()).collect()
    }

    #[test]
    fn groups_hold_the_points_along_the_axis_for_each_combination_of_the_others() {
        let ax = axes(&["gamma=50,100", "mismatch=0,0.1,0.2", "a=1,2"]);
        let (members, r) = RobustSpec::split(&spec("worst:mismatch"), &ax).unwrap();
        let r = r.unwrap();
        assert_eq!((members.over.as_str(), members.trial), ("single", Some(2)));
        assert_eq!(
            (r.axis, r.over, r.given.as_str()),
            (1, Over::Worst, "worst:mismatch")
        );
        let g = r.groups(&ax);
        assert_eq!(
            g,
            vec![vec![0, 2, 4], vec![1, 3, 5], vec![6, 8, 10], vec![7, 9, 11]]
        );
        // Every member of a group has the same other axes' values, and its own axis value.
        let pts = grid_points(&ax);
        for grp in &g {
            let first = r.others(&ax, &pts[grp[0]]);
            for (v, &p) in grp.iter().enumerate() {
                assert_eq!(pts[p][1], ax[1].values[v]);
                assert_eq!(r.others(&ax, &pts[p]), first);
            }
        }
        assert_eq!(r.label(&ax, &pts[7]), "gamma=100, a=2");
        // By the keys it sets: `plant.mismatch` is the `mismatch` axis.
        let (_, r) = RobustSpec::split(&spec("mean:plant.mismatch"), &ax).unwrap();
        assert_eq!(r.map(|r| (r.axis, r.over)), Some((1, Over::Mean)));
        let (_, r) = RobustSpec::split(&spec("worst:a"), &ax).unwrap();
        assert_eq!(r.unwrap().groups(&ax)[0], vec![0, 1]);
        // Anything else passes through to the criterion.
        let (same, r) = RobustSpec::split(&spec("worst"), &ax).unwrap();
        assert_eq!((same, r), (spec("worst"), None));
    }

    #[test]
    fn bad_axes_and_words_are_refused_naming_the_flag_and_the_axes() {
        let ax = axes(&["gamma=50,100", "mismatch=0,0.1"]);
        let err = |s: &str, a: &[Axis]| RobustSpec::split(&spec(s), a).unwrap_err().to_string();
        let e = err("worst:h", &ax);
        assert!(e.starts_with("--objective-over worst:h: "), "{e}");
        assert!(
            e.contains("not an axis of the grid (axes: gamma, mismatch)"),
            "{e}"
        );
        assert!(err("worst:", &ax).contains("no axis after the colon"));
        assert!(err("best:gamma", &ax).contains("`best` is no combination"));
        assert!(err("single:gamma", &ax).contains("`single` is no combination"));
        let one = axes(&["mismatch=0,0.1"]);
        assert!(err("worst:mismatch", &one).contains("nothing to choose between"));
        let flat = axes(&["gamma=50", "mismatch=0,0.1"]);
        assert!(err("mean:mismatch", &flat).contains("1 combination of values"));
    }
}
