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
    let mut f =
        std::fs::File::create(&tmp).with_context(|| format!("cannot write {}", tmp.display()))?;
    f.write_all(bytes)
        .and_then(|_| f.sync_all())
        .with_context(|| format!("cannot write {}", tmp.display()))?;
    std::fs::rename(&tmp, path).with_context(|| format!("cannot write {}", path.display()))?;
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
