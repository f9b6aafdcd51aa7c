//! `space calibrate` and `space replay` end to end on the simulated arms,
//! and their one-line usage errors (exit code 2).

mod common;
use common::{ok, run_json, space, stderr};

#[test]
fn calibrate_writes_an_adapter_that_inverts_the_under_reach() {
    let dir = tempfile::tempdir().unwrap();
    let v = run_json(
        &["calibrate", "--plant", "nominal", "--trajectories", "4"],
        dir.path(),
    );
    assert_eq!(v["pairs"], 200);
    // The DROID-controlled FR3 achieves well under half of each command:
    // the fitted W0 amplifies (diagonal > 1.5) on every linear axis.
    for i in 0..3 {
        let w = v["w0"][i][i].as_f64().unwrap();
        assert!(w > 1.5 && w < 6.0, "W0[{i}][{i}] = {w}");
    }
    let adapter = space_core::ActionAdapter::load(&dir.path().join("adapter.json")).unwrap();
    assert!(adapter.w0()[(0, 0)] > 1.5);
}

#[test]
fn replay_ur5_on_fr3_adapter_beats_commands() {
    let dir = tempfile::tempdir().unwrap();
    let v = run_json(
        &[
            "replay",
            "--source",
            "teleop",
            "--plant",
            "nominal",
            "--from",
            "ur5:ur5-unit-1",
            "--episodes",
            "2",
        ],
        dir.path(),
    );
    let cmd = v["mean_commands_mm"].as_f64().unwrap();
    let ada = v["mean_deltas_adapter_mm"].as_f64().unwrap();
    assert!(cmd > 1.5 * ada, "commands {cmd} mm vs adapter {ada} mm");
    assert!(dir.path().join("recorded.mcap").exists());
    // The recorded file replays again from --dataset.
    ok(space()
        .args([
            "replay",
            "--source",
            "teleop",
            "--plant",
            "nominal",
            "--json",
            "--dataset",
        ])
        .arg(dir.path().join("recorded.mcap"))
        .arg("--out")
        .arg(dir.path().join("again"))
        .output()
        .unwrap());
}

/// The paper's protocol: expert task demos (one per task) recorded on the
/// UR5, replayed on the FR3 from each episode's start pose.
#[test]
fn replay_task_demos_ur5_on_fr3_adapter_beats_commands() {
    let dir = tempfile::tempdir().unwrap();
    let v = run_json(
        &["replay", "--from", "ur5:ur5-unit-1", "--episodes", "1"],
        dir.path(),
    );
    let cmd = v["mean_commands_mm"].as_f64().unwrap();
    let ada = v["mean_deltas_adapter_mm"].as_f64().unwrap();
    assert_eq!(
        v["episodes"].as_array().unwrap().len(),
        6,
        "one demo per task"
    );
    // The paper: 116–170 mm by commands, 15–20 mm through the adapter.
    assert!(cmd > 3.0 * ada, "commands {cmd} mm vs adapter {ada} mm");
    assert!(ada < 40.0, "adapter {ada} mm");
    assert!(dir.path().join("recorded.mcap").exists());
}

#[test]
fn contradictory_flags_are_usage_errors() {
    for args in [
        vec!["calibrate", "--robot", "ur5", "--controller", "osc"],
        vec!["calibrate", "--robot", "fr3", "--unit", "ur5-unit-1"],
        vec!["calibrate", "--robot", "kuka"],
        vec!["calibrate", "--pattern", "zigzag"],
        vec!["calibrate", "--rate-hz=0"],
        vec!["replay", "--from", "abb:x"],
        vec!["replay", "--plant", "mujoco"],
        vec!["train", "--source", "x.mcap", "--epochs", "0"],
    ] {
        let out = space().args(&args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}");
        let err = stderr(&out);
        assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
    }
    let out = space()
        .args(["replay", "--dataset", "/nonexistent/x.mcap"])
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(1));
    let err = stderr(&out);
    assert!(err.contains("/nonexistent/x.mcap"), "{err}");
    // The error chain names the I/O cause once (no variant repeats its source).
    assert_eq!(err.matches("No such file or directory").count(), 1, "{err}");
}
