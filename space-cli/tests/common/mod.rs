//! Helpers shared by the `space` CLI tests: running the binary, checking
//! that it succeeded, reading what it wrote.
#![allow(dead_code)] // each test binary uses a subset

use std::path::Path;
use std::process::{Command, Output, Stdio};

/// The 20-demo FR3 sample dataset of the repository.
pub(crate) fn sample() -> std::path::PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../datasets-sample/fr3-pnp-box")
}

/// `space train` on [`sample`] with the smallest budget (1 epoch of 2
/// steps) and `extra` flags into `out`, checked to succeed.
pub(crate) fn train_tiny(out: &Path, extra: &[&str]) {
    ok(space()
        .args([
            "train",
            "--epochs",
            "1",
            "--steps-per-epoch",
            "2",
            "--source",
        ])
        .arg(sample())
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
}

/// `space merge` of the shard folders `shards` into `out`, checked to succeed.
pub(crate) fn merge(shards: &[std::path::PathBuf], out: &Path) {
    ok(space()
        .arg("merge")
        .args(shards)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
}

/// The `space` binary (`.output()` captures stdout and stderr).
pub(crate) fn space() -> Command {
    Command::new(env!("CARGO_BIN_EXE_space"))
}

/// The `space` binary for a child that may be spawned and killed: stdout
/// discarded, stderr piped.
pub(crate) fn space_child() -> Command {
    let mut c = space();
    c.stdout(Stdio::null()).stderr(Stdio::piped());
    c
}

/// `out`, once it is known to have succeeded; otherwise a panic showing the
/// status, stdout and stderr.
#[track_caller]
pub(crate) fn ok(out: Output) -> Output {
    assert!(
        out.status.success(),
        "status {:?}\nstdout: {}\nstderr: {}",
        out.status,
        String::from_utf8_lossy(&out.stdout),
        stderr(&out)
    );
    out
}

/// Runs `c` to completion, checks that it succeeded ([`ok`]) and returns its
/// stderr.
#[track_caller]
pub(crate) fn run_ok(c: &mut Command) -> String {
    stderr(&ok(c.output().expect("the space binary runs")))
}

/// What the run printed on stderr.
pub(crate) fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The JSON file at `path`.
#[track_caller]
pub(crate) fn json(path: &Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// `space <args> --json --out <dir>`, checked to succeed; the JSON it
/// printed on stdout.
#[track_caller]
pub(crate) fn run_json(args: &[&str], dir: &Path) -> serde_json::Value {
    let out = ok(space()
        .args(args)
        .args(["--json", "--out"])
        .arg(dir)
        .output()
        .expect("the space binary runs"));
    serde_json::from_slice(&out.stdout).expect("JSON on stdout")
}

/// Two `reproduce` results hold the same experiments, in order, agreeing in
/// each of `fields`.
#[track_caller]
pub(crate) fn assert_same_experiments(
    a: &serde_json::Value,
    b: &serde_json::Value,
    fields: &[&str],
) {
    let (a, b) = (
        a["experiments"].as_array().expect("experiments"),
        b["experiments"].as_array().expect("experiments"),
    );
    assert_eq!(a.len(), b.len(), "experiment counts differ");
    for (x, y) in a.iter().zip(b) {
        for f in fields {
            assert_eq!(x[f], y[f], "{} differs in {f}", x["id"]);
        }
    }
}

/// The quick `reproduce` of the tests: smoke budget, the `raw` and
/// `payload` experiments, two threads.
pub(crate) const REPRODUCE_RAW_PAYLOAD: [&str; 8] = [
    "reproduce",
    "--smoke",
    "--only",
    "raw",
    "--only",
    "payload",
    "--threads",
    "2",
];
