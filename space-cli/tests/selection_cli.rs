//! Closed-loop model selection in `space train` (`--val-every`,
//! `--val-rollouts`): validation success in the history at the right
//! epochs, the best checkpoint in OUT/model-best by the documented rule,
//! the curves as SVG, the full configuration in results.json, determinism,
//! and a killed run that resumes to the uninterrupted run's best.

use std::path::Path;
use std::time::{Duration, Instant};

mod common;
use common::{json, ok, run_ok, sample, space, space_child};

/// `space train` on the sample with a small budget and `extra` flags,
/// checked to succeed; its results.json.
fn train(out: &Path, source: &str, extra: &[&str]) -> serde_json::Value {
    ok(space()
        .args(["train", "--steps-per-epoch", "3", "--batch", "64"])
        .args(["--source", source])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
    json(&out.join("results.json"))
}

/// The (index, successes, trials, validation loss) of every validated epoch.
fn validated(r: &serde_json::Value) -> Vec<(u64, u64, u64, f64)> {
    r["history"]["epochs"]
        .as_array()
        .unwrap()
        .iter()
        .filter(|e| !e["val_success"].is_null())
        .map(|e| {
            let s = &e["val_success"];
            (
                e["epoch"].as_u64().unwrap(),
                s["successes"].as_u64().unwrap(),
                s["trials"].as_u64().unwrap(),
                e["val_loss"].as_f64().unwrap(),
            )
        })
        .collect()
}

fn weights(dir: &Path) -> Vec<u32> {
    let m = space_policy::MlpPolicy::load(dir).unwrap();
    m.mlp().params().iter().map(|v| v.to_bits()).collect()
}

fn is_svg(path: &Path) -> String {
    let svg = std::fs::read_to_string(path).unwrap();
    assert!(svg.starts_with("<svg") && svg.trim_end().ends_with("</svg>"));
    svg
}

#[test]
fn training_validates_every_n_epochs_keeps_the_best_and_plots_its_curves() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let src = sample();
    let src = src.to_str().unwrap();
    let flags = ["--epochs", "5", "--val-every", "2", "--val-rollouts", "2"];
    let r = train(&d.join("a"), src, &flags);

    // Validated after 2 and 4 epochs and after the last (5): indices 1, 3, 4.
    let v = validated(&r);
    let at: Vec<u64> = v.iter().map(|e| e.0).collect();
    assert_eq!(at, [1, 3, 4]);
    for e in r["history"]["epochs"].as_array().unwrap() {
        if let Some(s) = e["val_success"].as_object() {
            assert_eq!(s["trials"], 2);
            let (rate, lo, hi) = (
                s["rate"].as_f64().unwrap(),
                s["ci_low"].as_f64().unwrap(),
                s["ci_high"].as_f64().unwrap(),
            );
            assert!(lo <= rate && rate <= hi && hi <= 1.0 && lo >= 0.0, "{e}");
            assert!(hi > lo, "a 2-rollout interval is wide: {e}");
        }
    }

    // The best by the rule: highest success, then lowest loss, then latest.
    let want = v
        .iter()
        .max_by(|a, b| {
            (a.1 * b.2)
                .cmp(&(b.1 * a.2))
                .then(b.3.total_cmp(&a.3))
                .then(a.0.cmp(&b.0))
        })
        .unwrap();
    let best = &r["best"];
    assert_eq!(best["epoch"].as_u64(), Some(want.0), "{best}");
    assert_eq!(best["epochs_trained"].as_u64(), Some(want.0 + 1));
    assert_eq!(best["val_success"]["successes"].as_u64(), Some(want.1));
    assert!(r["selection_rule"]
        .as_str()
        .unwrap()
        .contains("lower validation loss"));
    let best_dir = d.join("a/model-best");
    assert_eq!(Path::new(r["model_best"].as_str().unwrap()), best_dir);
    assert_eq!(Path::new(r["model"].as_str().unwrap()), d.join("a/model"));
    let sel = json(&best_dir.join("selection.json"));
    assert_eq!(sel["epoch"], best["epoch"]);
    // model-best loads, and holds the best epoch's weights (the last
    // epoch's only when it is the best).
    let m = space_policy::MlpPolicy::load(&best_dir).unwrap();
    let trained = m.meta().training.as_ref().unwrap().epochs as u64;
    assert_eq!(trained, want.0 + 1);
    assert_eq!(
        weights(&best_dir) == weights(&d.join("a/model")),
        want.0 == 4
    );

    // Where the rollouts ran: the sample's FR3 unit 1, its task, the
    // adapter for a Δp policy, on the validation layouts.
    let val = &r["validation"];
    assert_eq!(val["task"], "pnp-box");
    assert_eq!(val["robot"], "fr3");
    assert_eq!(val["unit"], "fr3-unit-1");
    assert_eq!(val["executor"], "adapter");
    assert_eq!(val["setting"]["layouts"], "validation");
    assert_eq!(val["setting"]["rollouts"], 2);
    assert!(val["calibration"]["w0_diag"][0].as_f64().unwrap() > 1.0);

    // The full training configuration beside the flags.
    assert_eq!(r["config"]["epochs"], 5);
    assert_eq!(r["config"]["batch_size"], 64);
    assert_eq!(r["config"]["steps_per_epoch"], 3);
    assert_eq!(r["config"]["horizon"], 16);
    assert!(r["config"]["optimizer"]["lr"].as_f64().unwrap() > 0.0);
    assert_eq!(r["args"]["val_every"], 2);

    // The curves: both panels with validation, the loss panel alone without.
    assert_eq!(r["plot"], "curves.svg");
    let svg = is_svg(&d.join("a/curves.svg"));
    assert!(svg.contains("validation loss") && svg.contains("validation success"));

    // Deterministic: the same run gives the same validation outcomes.
    let again = train(&d.join("b"), src, &flags);
    assert_eq!(validated(&again), v);
    assert_eq!(again["best"]["epoch"], best["epoch"]);

    // Off by default: no validation, no model-best, loss curves only.
    let off = train(&d.join("c"), src, &["--epochs", "2"]);
    assert!(validated(&off).is_empty());
    assert!(off["best"].is_null() && off["model_best"].is_null());
    assert!(!d.join("c/model-best").exists());
    let svg = is_svg(&d.join("c/curves.svg"));
    assert!(svg.contains("training loss") && !svg.contains("validation success"));
    // A run from scratch into a folder with an old model-best removes it.
    std::fs::rename(d.join("b/model-best"), d.join("c/model-best")).unwrap();
    train(&d.join("c"), src, &["--epochs", "2", "--restart"]);
    assert!(!d.join("c/model-best").exists());
}

#[test]
fn a_command_policy_validates_with_its_commands() {
    let dir = tempfile::tempdir().unwrap();
    let src = format!("{}:command", sample().display());
    let r = train(
        dir.path(),
        &src,
        &["--epochs", "1", "--val-every", "1", "--val-rollouts", "1"],
    );
    assert_eq!(r["validation"]["executor"], "command");
    assert!(r["validation"]["calibration"].is_null());
    assert_eq!(validated(&r).len(), 1);
    assert!(dir.path().join("model-best/model.json").exists());
}

#[test]
fn a_killed_validated_run_resumes_to_the_uninterrupted_runs_best() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let src = sample();
    let args = |out: &Path| {
        let mut c = space_child();
        c.args(["train", "--epochs", "8", "--steps-per-epoch", "3"])
            .args(["--batch", "64", "--val-every", "2", "--val-rollouts", "2"])
            .arg("--source")
            .arg(&src)
            .arg("--out")
            .arg(out);
        c
    };
    run_ok(&mut args(&d.join("a")));
    let a = json(&d.join("a/results.json"));
    let b = d.join("b");
    let trainer_json = b.join("model/trainer.json");
    let mut child = args(&b).spawn().unwrap();
    // Kill it once the first validation is checkpointed.
    let t0 = Instant::now();
    while t0.elapsed() < Duration::from_secs(120) {
        let validated_once = std::fs::read_to_string(&trainer_json)
            .ok()
            .and_then(|t| serde_json::from_str::<serde_json::Value>(&t).ok())
            .and_then(|v| v["epoch"].as_u64())
            .is_some_and(|e| e >= 2);
        if validated_once || child.try_wait().unwrap().is_some() {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    let _ = child.kill();
    let _ = child.wait();
    let err = run_ok(&mut args(&b));
    assert!(
        err.contains("resuming") || err.contains("from scratch") || !trainer_json.exists(),
        "{err}"
    );
    let r = json(&b.join("results.json"));
    assert_eq!(validated(&r), validated(&a));
    assert_eq!(r["best"]["epoch"], a["best"]["epoch"]);
    assert!(weights(&b.join("model-best")) == weights(&d.join("a/model-best")));
    assert!(weights(&b.join("model")) == weights(&d.join("a/model")));
}
