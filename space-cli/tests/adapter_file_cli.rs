//! The saved adapter file end to end: `space calibrate` records the robot,
//! unit, controller, rate, calibration and fit in `adapter.json` (format 2,
//! `W` row-major), and `space eval --adapter` refuses one calibrated on
//! another robot model or control rate (exit code 2, one line naming both)
//! unless `--allow-adapter-mismatch`, warns on another unit, and still
//! takes a format-1 file, as legacy.

use std::path::Path;

mod common;
use common::{json, ok, space, stderr, train_tiny};

fn calibrate(out: &Path, extra: &[&str]) {
    ok(space()
        .args(["calibrate", "--trajectories", "2", "--steps", "30"])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
}

/// `space eval` of `model` with `--adapter adapter` and `extra`, one rollout.
fn eval(model: &Path, adapter: &Path, out: &Path, extra: &[&str]) -> std::process::Output {
    space()
        .args(["eval", "--rollouts", "1", "--threads", "1", "--model"])
        .arg(model)
        .arg("--adapter")
        .arg(adapter)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn eval_refuses_an_adapter_from_another_robot_or_rate() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();

    // The file records where it came from.
    calibrate(&d.join("ur5"), &["--robot", "ur5", "--seed", "3"]);
    let ur5 = d.join("ur5/adapter.json");
    let v = json(&ur5);
    assert_eq!(v["format"], 2);
    assert_eq!(v["w_shape"], serde_json::json!([6, 6]));
    let p = &v["provenance"];
    assert_eq!(
        p["calibrated_on"],
        serde_json::json!({"robot": "ur5", "unit": "ur5-unit-1", "controller": "ur5",
                           "control_rate_hz": 15.0})
    );
    assert_eq!(
        p["calibration"],
        serde_json::json!({"pattern": "random", "trajectories": 2, "steps": 30, "seed": 3})
    );
    assert_eq!(p["fit"]["pairs"], 60);
    assert_eq!(p["fit"]["rms_residual"].as_array().unwrap().len(), 6);
    // W row-major: row 0 of the file is row 0 of results.json's W0.
    let results = json(&d.join("ur5/results.json"));
    assert_eq!(v["w"][0], results["w0"][0]);
    assert_eq!(v["w"][3], results["w0"][3]);

    // A small Δp policy for the FR3.
    train_tiny(&d.join("train"), &["--batch", "32"]);
    let model = d.join("train/model");

    // UR5 adapter on the FR3: refused, before any rollout.
    let out = eval(&model, &ur5, &d.join("e1"), &["--robot", "fr3"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert_eq!(err.lines().count(), 1, "{err}");
    assert_eq!(
        err.trim_end(),
        format!(
            "error: {} was calibrated on ur5 (ur5 controller) at 15 Hz; this run is fr3 \
             (droid controller) at 15 Hz (use --allow-adapter-mismatch to use it anyway)",
            ur5.display()
        )
    );
    assert!(!d.join("e1/results.json").exists());

    // With the flag it runs, and says what it is doing.
    let out = eval(
        &model,
        &ur5,
        &d.join("e2"),
        &["--robot", "fr3", "--allow-adapter-mismatch"],
    );
    let err = stderr(&ok(out));
    assert!(
        err.contains("was calibrated on ur5") && err.contains("using it anyway"),
        "{err}"
    );
    let r = json(&d.join("e2/results.json"));
    assert_eq!(r["summary"]["success"]["trials"], 1);
    assert_eq!(
        r["eval"]["calibration"]["w0_diag"][0].as_f64().unwrap(),
        v["w"][0][0].as_f64().unwrap()
    );

    // Another control rate: refused too.
    calibrate(&d.join("fr3"), &["--robot", "fr3"]);
    let fr3 = d.join("fr3/adapter.json");
    let out = eval(&model, &fr3, &d.join("e3"), &["--rate-hz", "30"]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    let err = stderr(&out);
    assert!(
        err.contains("at 15 Hz; this run is fr3 (droid controller) at 30 Hz"),
        "{err}"
    );

    // Another unit of the same robot: a warning only.
    let out = eval(&model, &fr3, &d.join("e4"), &["--unit", "fr3-unit-2"]);
    let err = stderr(&ok(out));
    assert!(
        err.contains("was calibrated on unit fr3-unit-1; this run is fr3-unit-2"),
        "{err}"
    );

    // A format-1 file (what `space calibrate` wrote before) still works, as legacy.
    let legacy = Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("../space-core/tests/fixtures/adapter-format1/adapter.json");
    let out = eval(&model, &legacy, &d.join("e5"), &[]);
    let err = stderr(&ok(out));
    assert!(err.contains("legacy, no provenance (format 1)"), "{err}");
}
