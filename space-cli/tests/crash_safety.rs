//! SIGKILL `record`, `train` and `reproduce` mid-run: no torn output file is
//! left behind, and a rerun resumes (training from its last checkpoint, to
//! the same weights) or restarts cleanly.

use std::path::Path;
use std::process::Child;
use std::time::{Duration, Instant};

mod common;
use common::{assert_same_experiments, json, run_ok, space_child, REPRODUCE_RAW_PAYLOAD};

/// Kill `child` with SIGKILL once `ready()` holds or `max` has passed.
fn kill_when(mut child: Child, max: Duration, ready: impl Fn() -> bool) {
    let t0 = Instant::now();
    while t0.elapsed() < max && !ready() {
        if child.try_wait().unwrap().is_some() {
            return;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill(); // SIGKILL on Unix
    let _ = child.wait();
}

fn record_small(dir: &Path) {
    run_ok(
        space_child()
            .args(["record", "--episodes", "3", "--threads", "2", "--out"])
            .arg(dir),
    );
}

#[test]
fn a_killed_training_resumes_from_its_checkpoint_to_the_same_weights() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    record_small(&d.join("rec"));
    let train = |out: &Path| {
        let mut c = space_child();
        c.args([
            "train",
            "--epochs",
            "150",
            "--steps-per-epoch",
            "3",
            "--batch",
            "64",
            "--checkpoint-every",
            "5",
            "--source",
        ])
        .arg(d.join("rec"))
        .arg("--out")
        .arg(out);
        c
    };
    run_ok(&mut train(&d.join("a")));
    let b = d.join("b");
    let json = b.join("model/trainer.json");
    let child = train(&b).spawn().unwrap();
    kill_when(child, Duration::from_secs(60), || {
        std::fs::read_to_string(&json)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["epoch"].as_u64())
            .is_some_and(|e| e >= 10)
    });
    // Whatever the kill left is either nothing or a readable checkpoint.
    if let Ok(text) = std::fs::read_to_string(b.join("results.json")) {
        serde_json::from_str::<serde_json::Value>(&text).expect("torn results.json");
    }
    if json.exists() {
        let t = std::fs::read_to_string(&json).unwrap();
        serde_json::from_str::<serde_json::Value>(&t).expect("torn trainer.json");
    }
    let err = run_ok(&mut train(&b));
    // A kill between the checkpoint's files makes it unusable: then the
    // rerun says so and starts over; either way the weights must agree.
    assert!(
        err.contains("resuming") || err.contains("from scratch") || !json.exists(),
        "{err}"
    );
    // Compare the weights bit for bit (the safetensors header's metadata
    // order is not fixed, so the files' bytes are not compared).
    let weights = |p: &Path| -> Vec<u32> {
        let m = space_policy::MlpPolicy::load(p.join("model")).unwrap();
        m.mlp().params().iter().map(|v| v.to_bits()).collect()
    };
    let wa = weights(&d.join("a"));
    assert!(
        wa == weights(&b),
        "the resumed run must end with the uninterrupted run's weights"
    );
    // --restart ignores the checkpoint and gives the same weights too.
    let err = run_ok(train(&b).arg("--restart"));
    assert!(!err.contains("resuming"), "{err}");
    assert!(weights(&b) == wa);
}

#[test]
fn a_killed_recording_leaves_no_torn_dataset_and_reruns_cleanly() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec");
    for delay_ms in [300, 900, 2000] {
        let child = space_child()
            .args(["record", "--episodes", "6", "--threads", "2", "--out"])
            .arg(&out)
            .spawn()
            .unwrap();
        let t0 = Instant::now();
        kill_when(child, Duration::from_millis(delay_ms), || false);
        let file = out.join("episodes.mcap");
        if file.exists() {
            let eps = space_core::dataset::read_episodes(&file)
                .unwrap_or_else(|e| panic!("killed after {:?}: torn dataset: {e}", t0.elapsed()));
            assert_eq!(eps.len(), 6);
        }
        if let Ok(text) = std::fs::read_to_string(out.join("results.json")) {
            serde_json::from_str::<serde_json::Value>(&text).expect("torn results.json");
        }
    }
    run_ok(
        space_child()
            .args(["record", "--episodes", "6", "--threads", "2", "--out"])
            .arg(&out),
    );
    assert_eq!(
        space_core::dataset::read_episodes(out.join("episodes.mcap"))
            .unwrap()
            .len(),
        6
    );
}

#[test]
fn a_killed_reproduce_resumes_to_the_uninterrupted_numbers() {
    let dir = tempfile::tempdir().unwrap();
    let args = REPRODUCE_RAW_PAYLOAD;
    let full = dir.path().join("full");
    run_ok(space_child().args(args).arg("--out").arg(&full));
    let cut = dir.path().join("cut");
    for delay_ms in [400, 1200, 2500] {
        let child = space_child()
            .args(args)
            .arg("--out")
            .arg(&cut)
            .spawn()
            .unwrap();
        kill_when(child, Duration::from_millis(delay_ms), || false);
        // Every cached file that exists parses.
        for sub in ["cache/evals", "cache/data"] {
            for e in std::fs::read_dir(cut.join(sub))
                .into_iter()
                .flatten()
                .flatten()
            {
                let p = e.path();
                if p.extension().is_some_and(|x| x == "json") {
                    let t = std::fs::read_to_string(&p).unwrap();
                    serde_json::from_str::<serde_json::Value>(&t)
                        .unwrap_or_else(|e| panic!("{p:?}: {e}"));
                }
            }
        }
    }
    run_ok(space_child().args(args).arg("--out").arg(&cut));
    assert_same_experiments(
        &json(&full.join("results.json")),
        &json(&cut.join("results.json")),
        &["numbers"],
    );
}
