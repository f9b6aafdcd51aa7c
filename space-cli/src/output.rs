//! What the subcommands write: `results.json` (atomically, the JSON also on
//! stdout with `--json`), other JSON files, and progress bars on stderr.

use anyhow::{Context, Result};
use indicatif::{ProgressBar, ProgressStyle};
use serde::Serialize;
use std::path::{Path, PathBuf};

/// A progress bar of `len` steps: `what [=====     ] pos/len (elapsed)`.
pub fn spinner(len: u64, what: &str) -> ProgressBar {
    let pb = ProgressBar::new(len);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({elapsed}, ETA {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar()),
    );
    pb.set_message(what.to_string());
    pb
}

/// Write `value` as pretty JSON to `path` atomically (a temporary file,
/// fsync, rename), creating the folder it goes in.
pub fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    space_core::util::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

/// Write `results` to `out/results.json` (atomically). With `json` the same
/// JSON goes to stdout and the result is `None`; otherwise it is the path
/// written, for the caller's human-readable summary.
pub fn write_results<T: Serialize>(out: &Path, results: &T, json: bool) -> Result<Option<PathBuf>> {
    let path = out.join("results.json");
    write_json(&path, results)?;
    if json {
        println!("{}", serde_json::to_string_pretty(results)?);
        Ok(None)
    } else {
        Ok(Some(path))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn results_are_written_atomically_into_a_new_folder() {
        let dir = tempfile::tempdir().unwrap();
        let out = dir.path().join("a/b");
        let path = write_results(&out, &serde_json::json!({"x": 1}), false)
            .unwrap()
            .unwrap();
        assert_eq!(path, out.join("results.json"));
        let back: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(back["x"], 1);
        assert!(write_results(&out, &1, true).unwrap().is_none());
    }
}
