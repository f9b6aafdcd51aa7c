//! `space demo` end to end: files written, JSON parsable, adapter wins, bad
//! flags give a one-line error and a non-zero exit.

mod common;
use common::{run_json, space, stderr};

#[test]
fn demo_writes_results_and_the_adapter_reaches_the_goals() {
    let dir = tempfile::tempdir().unwrap();
    let v = run_json(&["demo", "--goals", "4", "--ticks", "20"], dir.path());
    let modes = v["modes"].as_array().unwrap();
    let by = |name: &str| {
        modes
            .iter()
            .find(|m| m["mode"] == name)
            .unwrap_or_else(|| panic!("no {name}"))
            .clone()
    };
    assert_eq!(by("adapter")["success_rate"], 1.0);
    assert!(by("raw")["mean_pos_err_mm"].as_f64().unwrap() > 5.0);
    for f in ["rollouts.mcap", "adapter.json", "results.json"] {
        assert!(dir.path().join(f).exists(), "{f} missing");
    }
    let eps = space_core::dataset::read_episodes(dir.path().join("rollouts.mcap")).unwrap();
    assert_eq!(eps.len(), 16);
    assert!(eps.iter().all(|e| e.steps.len() == 20));
    space_core::ActionAdapter::load(&dir.path().join("adapter.json")).unwrap();
}

#[test]
fn bad_flags_fail_with_one_line() {
    let out = space().args(["demo", "--alpha=-1"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert_eq!(err.trim().lines().count(), 1, "{err}");
    assert!(err.contains("--alpha"), "{err}");
    let out = space().args(["demo", "--goals", "0"]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    // An unwritable output folder is a runtime error (exit 1) naming the path.
    let out = space()
        .args(["demo", "--out", "/proc/space-rs-cannot-write-here"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    assert!(stderr(&out).contains("/proc/space-rs-cannot-write-here"));
}
