//! Writing files: atomically (a temporary name, then a rename, so an error never leaves a
//! half-written file), the output directory, JSON, and floats as CSV writes them.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::Context;
use serde_json::Value;

/// Writes `bytes` to `path` atomically (temporary file, then rename).
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp: PathBuf = {
        // Named by the process, so that processes writing the same file at once (the shards of
        // a tune joining its directory) do not write into each other's temporary file.
        let mut s = path.as_os_str().to_owned();
        s.push(format!(".{}.partial", std::process::id()));
        s.into()
    };
    write_via(&tmp, path, bytes)
}

/// Writes `bytes` to `tmp`, syncs it and renames it over `path`; on failure removes `tmp` (no
/// temporary is left behind: a full disk, a directory that went away).
pub fn write_via(tmp: &Path, path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let written = std::fs::File::create(tmp)
        .and_then(|mut f| f.write_all(bytes).and_then(|_| f.sync_all()))
        .and_then(|_| std::fs::rename(tmp, path));
    if let Err(e) = written {
        let _ = std::fs::remove_file(tmp);
        return Err(anyhow::Error::new(e).context(format!("cannot write {}", path.display())));
    }
    Ok(())
}

/// Creates the output directory (and its parents).
pub fn prepare_dir(dir: &Path) -> anyhow::Result<()> {
    std::fs::create_dir_all(dir)
        .with_context(|| format!("--out {}: cannot create directory", dir.display()))
}

/// Formats a float for CSV: shortest round-trip representation.
pub fn fmt_f(x: f64) -> String {
    format!("{x}")
}

/// Writes a JSON value pretty-printed, atomically.
pub fn write_json(path: &Path, v: &Value) -> anyhow::Result<()> {
    let mut s = serde_json::to_string_pretty(v)?;
    s.push('\n');
    write_atomic(path, s.as_bytes())
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;

    /// The names of the entries of `dir`, sorted (the output unit tests' view of a directory).
    pub(crate) fn names(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn write_atomic_replaces_the_whole_file_and_leaves_no_temporary() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("a.csv");
        write_atomic(&p, b"a much longer first version\n").unwrap();
        write_atomic(&p, b"short\n").unwrap();
        assert_eq!(std::fs::read(&p).unwrap(), b"short\n");
        assert_eq!(names(d.path()), ["a.csv"]);
    }

    #[test]
    fn write_atomic_where_it_cannot_write_fails_in_one_line_and_writes_nothing() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("missing").join("a.csv");
        let err = format!("{:#}", write_atomic(&p, b"x").unwrap_err());
        assert!(
            err.starts_with("cannot write ") && err.contains("a.csv:"),
            "{err}"
        );
        assert!(!err.contains('\n'), "{err}");
        assert!(names(d.path()).is_empty());
    }

    #[test]
    fn floats_are_written_in_their_shortest_round_trip_form() {
        assert_eq!(fmt_f(0.1), "0.1");
        assert_eq!(fmt_f(1.0), "1");
        assert_eq!(fmt_f(-2.5e-7), "-0.00000025");
        assert_eq!(fmt_f(1.0 / 3.0), "0.3333333333333333");
        assert_eq!(fmt_f(0.1 + 0.2), "0.30000000000000004");
        assert_eq!(fmt_f(f64::INFINITY), "inf");
        for x in [0.1 + 0.2, 1e-300, 123_456.789, f64::MAX, -0.0, 9.81] {
            let back: f64 = fmt_f(x).parse().unwrap();
            assert_eq!(back.to_bits(), x.to_bits(), "{x:e}");
        }
    }

    #[test]
    fn json_is_written_pretty_with_a_final_newline() {
        let d = tempfile::tempdir().unwrap();
        let p = d.path().join("m.json");
        write_json(&p, &serde_json::json!({"a": 1, "b": [true]})).unwrap();
        assert_eq!(
            std::fs::read_to_string(&p).unwrap(),
            "{\n  \"a\": 1,\n  \"b\": [\n    true\n  ]\n}\n"
        );
        prepare_dir(&d.path().join("x/y")).unwrap();
        assert!(d.path().join("x/y").is_dir());
    }
}
