//! `space record → train → eval → merge` end to end on the simulated FR3,
//! sharding, `--config` files, determinism across thread counts, and the
//! one-line usage errors (exit code 2) of the new subcommands.

use std::path::Path;

mod common;
use common::{assert_same_experiments, json, ok, space, stderr, REPRODUCE_RAW_PAYLOAD};

fn record(dir: &Path, episodes: &str, extra: &[&str]) {
    ok(space()
        .args([
            "record",
            "--task",
            "pnp-box",
            "--episodes",
            episodes,
            "--threads",
            "2",
        ])
        .args(extra)
        .arg("--out")
        .arg(dir)
        .output()
        .unwrap());
}

fn train(data: &Path, out: &Path, extra: &[&str]) {
    ok(space()
        .args([
            "train",
            "--epochs",
            "2",
            "--steps-per-epoch",
            "3",
            "--batch",
            "64",
            "--source",
        ])
        .arg(data)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
}

fn eval(model: &Path, out: &Path, extra: &[&str]) -> serde_json::Value {
    ok(space()
        .args([
            "eval",
            "--rollouts",
            "3",
            "--calib-trajectories",
            "2",
            "--calib-steps",
            "30",
            "--model",
        ])
        .arg(model)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
    json(&out.join("results.json"))
}

#[test]
fn record_train_eval_writes_results_and_is_deterministic_across_threads() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    record(&d.join("rec"), "3", &["--compression", "zstd"]);
    let rec = json(&d.join("rec/results.json"));
    assert_eq!(rec["stats"]["kept"], 3);
    let eps = space_core::dataset::read_episodes(d.join("rec/episodes.mcap")).unwrap();
    assert_eq!(eps.len(), 3);
    assert!(eps
        .iter()
        .all(|e| e.meta.success == Some(true) && e.meta.task == "pnp-box"));

    train(&d.join("rec"), &d.join("train"), &[]);
    let model = d.join("train/model");
    let a = eval(&model, &d.join("e1"), &["--threads", "1"]);
    let b = eval(&model, &d.join("e2"), &["--threads", "2"]);
    // The task comes from the checkpoint, the executor from its target.
    assert_eq!(a["summary"]["task"], "pnp-box");
    assert_eq!(a["summary"]["executor"], "adapter");
    assert_eq!(a["summary"]["success"]["trials"], 3);
    let track = a["summary"]["tracking_error_mm"].as_f64().unwrap();
    assert!(
        track > 0.0 && track < 50.0,
        "Δp tracking error {track} mm/tick"
    );
    assert_eq!(a["eval"]["outcomes"].as_array().unwrap().len(), 3);
    // Same seed, same outcomes, whatever the thread count.
    assert_eq!(a["eval"]["outcomes"], b["eval"]["outcomes"]);
    // Every evaluation draws its rollouts' paths; the per-tick traces stay
    // in results.json only with --trace.
    assert_eq!(a["plots"], serde_json::json!(["paths.svg"]));
    let svg = std::fs::read_to_string(d.join("e1/paths.svg")).unwrap();
    assert!(svg.contains("top view") && svg.contains("side view"));
    assert_eq!(a["eval"]["setting"]["trace"], false);
    assert!(a["eval"]["outcomes"][0]["path_trace"]
        .as_array()
        .is_none_or(|p| p.is_empty()));
    let t = eval(&model, &d.join("et"), &["--trace"]);
    assert!(!t["eval"]["outcomes"][0]["path_trace"]
        .as_array()
        .unwrap()
        .is_empty());
    assert_eq!(a["eval"]["calibration"], b["eval"]["calibration"]);
    // The paper's execute-4-of-16 by default; temporal ensembling on
    // request, and the executed actions differ.
    assert_eq!(a["eval"]["setting"]["exec"]["execute"], 4);
    assert_eq!(
        a["eval"]["setting"]["exec"]["ensemble_decay"],
        serde_json::Value::Null
    );
    let e = eval(&model, &d.join("ee"), &["--ensemble-decay", "0.01"]);
    assert_eq!(e["eval"]["setting"]["exec"]["ensemble_decay"], 0.01);
    assert_ne!(
        e["eval"]["outcomes"][0]["tracking_error_mm"],
        a["eval"]["outcomes"][0]["tracking_error_mm"]
    );
    let w = a["eval"]["calibration"]["w0_diag"][0].as_f64().unwrap();
    assert!(
        w > 1.2,
        "the adapter amplifies the FR3's under-reach: W0[0][0] = {w}"
    );

    // A saved adapter (space calibrate) replaces the calibration before the rollouts.
    ok(space()
        .args(["calibrate", "--trajectories", "2", "--steps", "30", "--out"])
        .arg(d.join("cal"))
        .output()
        .unwrap());
    let c = eval(
        &model,
        &d.join("ec"),
        &["--adapter", d.join("cal/adapter.json").to_str().unwrap()],
    );
    let saved = space_core::ActionAdapter::load(&d.join("cal/adapter.json")).unwrap();
    assert_eq!(
        c["eval"]["calibration"]["w0_diag"][0].as_f64().unwrap(),
        saved.w0()[(0, 0)]
    );
    assert_eq!(c["eval"]["outcomes"].as_array().unwrap().len(), 3);

    // Sharded: two halves merge into the unsharded result.
    eval(&model, &d.join("s0"), &["--shard", "0/2"]);
    eval(&model, &d.join("s1"), &["--shard", "1/2"]);
    ok(space()
        .arg("merge")
        .arg(d.join("s0"))
        .arg(d.join("s1"))
        .arg("--out")
        .arg(d.join("merged"))
        .output()
        .unwrap());
    let m = json(&d.join("merged/results.json"));
    assert_eq!(m["eval"]["outcomes"], a["eval"]["outcomes"]);
    assert_eq!(m["summary"]["success"], a["summary"]["success"]);
    // A shard given twice is refused.
    let out = space()
        .arg("merge")
        .arg(d.join("s0"))
        .arg(d.join("s0"))
        .arg("--out")
        .arg(d.join("bad"))
        .output()
        .unwrap();
    assert!(!out.status.success());

    // Under injected faults the sweep runs every rollout and records what
    // was injected into each; the adapter stays finite (a non-finite one
    // would end its rollout with a fault).
    let f = eval(&model, &d.join("ef"), &["--faults", "standard"]);
    let outcomes = f["eval"]["outcomes"].as_array().unwrap();
    assert_eq!(outcomes.len(), 3);
    for o in outcomes {
        let kinds: Vec<&str> = o["faults"]
            .as_array()
            .unwrap()
            .iter()
            .map(|e| e["kind"].as_str().unwrap())
            .collect();
        assert!(kinds.contains(&"sensor_dropout"), "{kinds:?}");
        assert!(o["stale_ticks"].as_u64().unwrap() > 0);
        assert!(!o["end"].to_string().contains("non-finite"), "{}", o["end"]);
    }
    assert!(f["summary"]["injected"]["sensor_dropout"].as_u64().unwrap() > 0);
    assert!(
        f["eval"]["setting"]["faults"]["dropout_prob"]
            .as_f64()
            .unwrap()
            > 0.0
    );

    // A Δp policy cannot run as a command policy.
    let out = space()
        .args(["eval", "--executor", "command", "--model"])
        .arg(&model)
        .output()
        .unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = stderr(&out);
    assert!(err.contains("needs a command policy"), "{err}");
    assert_eq!(err.trim().lines().count(), 1, "{err}");
}

#[test]
fn record_shards_merge_into_one_dataset_and_config_files_set_flags() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let cfg = d.join("run.toml");
    std::fs::write(
        &cfg,
        "[record]\ntask = \"pnp-box\"\nepisodes = 4\nthreads = 2\n",
    )
    .unwrap();
    for i in 0..2 {
        ok(space()
            .args(["record", "--config"])
            .arg(&cfg)
            .args(["--shard", &format!("{i}/2"), "--out"])
            .arg(d.join(format!("r{i}")))
            .output()
            .unwrap());
    }
    let r0 = json(&d.join("r0/results.json"));
    assert_eq!(
        r0["config"]["episodes"], 2,
        "the config set --episodes 4, the shard half"
    );
    ok(space()
        .arg("merge")
        .arg(d.join("r1"))
        .arg(d.join("r0"))
        .arg("--out")
        .arg(d.join("all"))
        .output()
        .unwrap());
    let eps = space_core::dataset::read_episodes(d.join("all/episodes.mcap")).unwrap();
    let ids: Vec<u64> = eps.iter().map(|e| e.meta.episode_id).collect();
    assert_eq!(ids, [0, 1, 2, 3]);
    let seeds: std::collections::BTreeSet<u64> = eps.iter().map(|e| e.meta.seed).collect();
    assert_eq!(seeds.len(), 4, "the shards draw disjoint seeds");
}

#[test]
fn train_with_no_flags_uses_the_sample_dataset() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let dir = tempfile::tempdir().unwrap();
    // Only the budget is shrunk: the source is the default datasets-sample/fr3-pnp-box.
    ok(space()
        .current_dir(&root)
        .args(["train", "--epochs", "1", "--steps-per-epoch", "2", "--out"])
        .arg(dir.path())
        .output()
        .unwrap());
    let r = json(&dir.path().join("results.json"));
    assert_eq!(r["history"]["epochs"].as_array().unwrap().len(), 1);
    assert!(dir.path().join("model/model.json").exists());
}

#[test]
fn the_hand_held_source_records_at_the_rate_asked_for() {
    let dir = tempfile::tempdir().unwrap();
    record(dir.path(), "1", &["--robot", "hand", "--rate-hz", "30"]);
    let eps = space_core::dataset::read_episodes(dir.path().join("episodes.mcap")).unwrap();
    assert_eq!(eps[0].meta.robot, "hand_held_gripper");
    assert_eq!(eps[0].meta.control_rate_hz, 30.0);
}

#[test]
fn nonsense_flags_are_one_line_usage_errors() {
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("nothing");
    let cases: Vec<Vec<String>> = vec![
        vec!["record".into(), "--task".into(), "juggle".into()],
        vec!["record".into(), "--episodes".into(), "0".into()],
        vec![
            "record".into(),
            "--robot".into(),
            "hand".into(),
            "--unit".into(),
            "fr3-unit-2".into(),
        ],
        vec!["record".into(), "--shard".into(), "2/2".into()],
        vec!["record".into(), "--layouts".into(), "sideways".into()],
        vec!["record".into(), "--compression".into(), "rar".into()],
        vec![
            "eval".into(),
            "--model".into(),
            missing.display().to_string(),
        ],
        vec![
            "train".into(),
            "--source".into(),
            missing.display().to_string(),
        ],
        vec!["reproduce".into(), "--only".into(), "everything".into()],
        vec!["eval".into(), "--faults".into(), "gremlins".into()],
        vec![
            "eval".into(),
            "--faults".into(),
            missing.join("plan.toml").display().to_string(),
        ],
        vec!["reproduce".into(), "--quick".into(), "--full".into()],
        vec!["reproduce".into(), "--shard".into(), "1/0".into()],
        vec![
            "train".into(),
            "--config".into(),
            missing.display().to_string(),
        ],
    ];
    for args in cases {
        let out = space().args(&args).output().unwrap();
        let err = stderr(&out);
        assert!(
            out.status.code() == Some(2),
            "{args:?}: {:?} {err}",
            out.status
        );
        assert!(!err.trim().is_empty(), "{args:?}");
        if !args.contains(&"--full".to_string()) {
            assert_eq!(err.trim().lines().count(), 1, "{args:?}: {err}");
        }
    }
}

#[test]
fn reproduce_writes_report_plots_and_results_and_resumes_from_its_cache() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("r");
    let run = |extra: &[&str]| {
        ok(space()
            .args(REPRODUCE_RAW_PAYLOAD)
            .args(extra)
            .arg("--out")
            .arg(&out)
            .output()
            .unwrap())
    };
    let t0 = std::time::Instant::now();
    run(&[]);
    let first = t0.elapsed();
    let r = json(&out.join("results.json"));
    let ids: Vec<&str> = r["experiments"]
        .as_array()
        .unwrap()
        .iter()
        .map(|e| e["id"].as_str().unwrap())
        .collect();
    assert_eq!(ids, ["payload", "raw"], "report order, not flag order");
    for e in r["experiments"].as_array().unwrap() {
        assert!(!e["claims"].as_array().unwrap().is_empty());
        for p in e["plots"].as_array().unwrap() {
            let svg = std::fs::read_to_string(out.join(p.as_str().unwrap())).unwrap();
            assert!(svg.starts_with("<svg") && svg.contains("</svg>"), "{p}");
        }
        // one representative condition's rollout paths per experiment
        let paths = format!("plots/{}-paths.svg", e["id"].as_str().unwrap());
        assert!(
            e["plots"].as_array().unwrap().iter().any(|p| p == &paths),
            "{paths} in {}",
            e["plots"]
        );
        let svg = std::fs::read_to_string(out.join(&paths)).unwrap();
        assert!(svg.contains("top view") && svg.contains("side view"));
    }
    let report = std::fs::read_to_string(out.join("report.md")).unwrap();
    assert!(report.contains("| experiment | claim | rule | measured | 95 % interval | verdict |"));
    assert!(report.contains("Every claim is judged by one rule."));
    assert!(report.contains(" reproduced, ") && report.contains(" undecided at this size.**"));
    for e in r["experiments"].as_array().unwrap() {
        for c in e["claims"].as_array().unwrap() {
            let v = c["verdict"].as_str().unwrap();
            assert!(
                ["reproduced", "not reproduced", "undecided"].contains(&v),
                "{v}"
            );
            assert_eq!(c["reproduced"], v == "reproduced");
            assert!(!c["intervals"].as_array().unwrap().is_empty());
        }
    }
    assert!(report.contains("Payload 90 g → 530 g"));
    // Everything is cached: a rerun only re-renders, and gives the same numbers.
    let t1 = std::time::Instant::now();
    run(&[]);
    assert!(t1.elapsed() < first, "{:?} vs {first:?}", t1.elapsed());
    let again = json(&out.join("results.json"));
    assert_same_experiments(&r, &again, &["numbers", "claims"]);
}

/// Runs without `--out` are kept: each gets a dated folder with its
/// `run.json`, `latest` follows the newest, and `eval` with no flags reads
/// the newest `train` run's model. An explicit `--out` holding another
/// configuration is refused (exit 2) unless `--overwrite`.
#[test]
fn runs_without_out_are_kept_in_dated_folders_and_eval_reads_the_latest_train() {
    let sample = common::sample();
    let cwd = tempfile::tempdir().unwrap();
    let train = |extra: &[&str]| {
        space()
            .current_dir(cwd.path())
            .args([
                "train",
                "--epochs",
                "1",
                "--steps-per-epoch",
                "2",
                "--source",
            ])
            .arg(&sample)
            .args(extra)
            .output()
            .unwrap()
    };
    ok(train(&[]));
    ok(train(&["--tag", "second"]));
    let runs = cwd.path().join("out/train");
    let mut dated: Vec<String> = std::fs::read_dir(&runs)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n != "latest")
        .collect();
    dated.sort();
    assert_eq!(dated.len(), 2, "{dated:?}");
    assert!(dated[1].ends_with("-second"), "{dated:?}");
    for d in &dated {
        assert!(runs.join(d).join("model/model.json").exists(), "{d}");
        assert!(runs.join(d).join("results.json").exists(), "{d}");
        assert_eq!(json(&runs.join(d).join("run.json"))["command"], "train");
    }
    assert_eq!(
        std::fs::canonicalize(runs.join("latest")).unwrap(),
        std::fs::canonicalize(runs.join(&dated[1])).unwrap()
    );
    ok(space()
        .current_dir(cwd.path())
        .args(["eval", "--rollouts", "2", "--threads", "2"])
        .output()
        .unwrap());
    let evals = cwd.path().join("out/eval/latest/results.json");
    assert!(evals.exists());
    assert_eq!(
        json(&cwd.path().join("out/eval/latest/run.json"))["args"]["model"],
        "out/train/latest/model"
    );

    let mine = cwd.path().join("mine");
    let mine = mine.to_str().unwrap();
    ok(train(&["--out", mine]));
    let refused = train(&["--out", mine, "--seed", "3"]);
    assert_eq!(refused.status.code(), Some(2));
    let err = stderr(&refused);
    assert!(
        err.contains("holds a different `train` run (--seed 0 → 3)") && err.contains("--overwrite"),
        "{err}"
    );
    ok(train(&["--out", mine, "--seed", "3", "--overwrite"]));
    assert_eq!(json(&Path::new(mine).join("run.json"))["args"]["seed"], 3);
}

/// `deploy/slurm/space-array.sh` run as the three tasks of a simulated
/// Slurm job array (`sbatch --array=1-3`: the variables Slurm sets, the
/// tasks at once), then `deploy/merge.sh`: the merged `reproduce` equals
/// the unsharded run. Merging two of the three shards is refused.
#[test]
fn a_reproduce_fanned_out_as_a_slurm_array_of_3_and_merged_equals_the_unsharded_run() {
    let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    let dir = tempfile::tempdir().unwrap();
    let run = dir.path().join("run");
    let flags = [
        "--smoke", "--only", "raw", "--only", "rate", "--only", "payload",
    ];
    // two threads where each array task below has one: the numbers do
    // not depend on the thread count (every training has the same shards)
    ok(space()
        .arg("reproduce")
        .args(flags)
        .args(["--threads", "2", "--out"])
        .arg(dir.path().join("whole"))
        .output()
        .unwrap());
    let script = |name: &str| {
        let mut c = std::process::Command::new("bash");
        c.arg(deploy.join(name))
            .env("RUN", &run)
            .env("SPACE", env!("CARGO_BIN_EXE_space"));
        c
    };
    let tasks: Vec<_> = (1..=3)
        .map(|id| {
            script("slurm/space-array.sh")
                .arg("reproduce")
                .args(flags)
                .env("SLURM_ARRAY_TASK_ID", id.to_string())
                .env("SLURM_ARRAY_TASK_MIN", "1")
                .env("SLURM_ARRAY_TASK_COUNT", "3")
                .env("SLURM_CPUS_PER_TASK", "1")
                .stdout(std::process::Stdio::null())
                .stderr(std::process::Stdio::piped())
                .spawn()
                .unwrap()
        })
        .collect();
    for t in tasks {
        ok(t.wait_with_output().unwrap());
    }
    for id in 1..=3 {
        let shard = json(&run.join(format!("shard-{id}/results.json")));
        assert_eq!(
            shard["experiments"].as_array().unwrap().len(),
            1,
            "shard {id}"
        );
        assert_eq!(shard["shard"]["index"], id - 1);
    }
    ok(script("merge.sh").output().unwrap());
    let whole = json(&dir.path().join("whole/results.json"));
    let merged = json(&run.join("merged/results.json"));
    assert_same_experiments(&whole, &merged, &["id", "numbers", "claims", "rows"]);
    // a shard missing is refused, naming it
    let partial = space()
        .arg("merge")
        .arg(run.join("shard-1"))
        .arg(run.join("shard-3"))
        .arg("--out")
        .arg(dir.path().join("partial"))
        .output()
        .unwrap();
    assert_eq!(partial.status.code(), Some(2));
    assert!(
        stderr(&partial).contains("shard 1/3 is missing"),
        "{}",
        stderr(&partial)
    );
}
