//! Training, determinism, co-training, checkpoints and rollouts.

use space_core::dataset::{Episode, SourceKind};
use space_core::exec::{ExecParams, Execution, Executor};
use space_core::linear_arm::LinearArm;
use space_core::{Action, ActionTarget, Arm, ArmTick, CommandLimits, Mat6, Policy, Pose, Vec6};
use space_policy::toy::{reach_episodes, ToyConfig};
use space_policy::{
    Error, FeatureSpec, GripperHead, MlpPolicy, ModelConfig, Observation, OptimizerConfig, Source,
    TrainConfig, Trainer, PROPRIO_RANGE,
};

fn toy(
    episodes: usize,
    steps: usize,
    seed: u64,
    source: SourceKind,
    first_id: u64,
) -> Vec<Episode> {
    reach_episodes(&ToyConfig {
        episodes,
        steps,
        seed,
        source,
        first_id,
        ..ToyConfig::default()
    })
}

fn small_config(epochs: usize, seed: u64, threads: usize) -> TrainConfig {
    TrainConfig {
        model: ModelConfig {
            hidden: vec![48, 48],
            ..ModelConfig::default()
        },
        epochs,
        batch_size: 32,
        seed,
        threads,
        val_fraction: 0.2,
        optimizer: OptimizerConfig {
            warmup_steps: 5,
            ..OptimizerConfig::default()
        },
        ..TrainConfig::default()
    }
}

fn bits(x: &[f32]) -> Vec<u32> {
    x.iter().map(|v| v.to_bits()).collect()
}

#[test]
fn loss_falls_and_a_tiny_dataset_is_fitted() {
    let eps = toy(2, 10, 3, SourceKind::Robot, 0);
    let config = TrainConfig {
        model: ModelConfig {
            hidden: vec![128, 128],
            ..ModelConfig::default()
        },
        horizon: 4,
        epochs: 1000,
        batch_size: 18,
        val_fraction: 0.0,
        // a capacity test: no input noise, and the per-channel scale the
        // 1e-4 threshold is stated in
        obs_noise: 0.0,
        action_scale: space_policy::ActionScale::PerChannel,
        optimizer: OptimizerConfig {
            lr: 3e-3,
            warmup_steps: 20,
            weight_decay: 0.0,
            min_lr: 1e-5,
            max_grad_norm: None,
            ..OptimizerConfig::default()
        },
        ..TrainConfig::default()
    };
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps)]).unwrap();
    assert_eq!(tr.sources()[0].train_samples, 18);
    let before = tr.training_set_loss();
    let h = tr.train().unwrap();
    let after = tr.training_set_loss();
    let first = h.epochs[0].train_loss;
    let last = h.last_train_loss().unwrap();
    println!(
        "tiny fit: loss {before:.4} -> {after:.2e} (epoch 0 {first:.4}, last epoch {last:.2e})"
    );
    assert!(last < first * 0.01, "loss did not fall: {first} -> {last}");
    assert!(after < 1e-4, "tiny dataset not fitted: {after}");
    assert!(h.last_val_loss().is_none());
}

#[test]
fn same_seed_and_threads_give_bit_identical_weights() {
    let eps = toy(10, 20, 1, SourceKind::Robot, 0);
    let run = |seed, threads| {
        let mut tr = Trainer::new(
            small_config(3, seed, threads),
            vec![Source::new("arm", eps.clone())],
        )
        .unwrap();
        let h = tr.train().unwrap();
        (bits(tr.mlp().params()), h)
    };
    let (a, ha) = run(11, 1);
    let (b, hb) = run(11, 1);
    assert_eq!(a, b);
    assert_eq!(
        ha.epochs.iter().map(|e| e.val_loss).collect::<Vec<_>>(),
        hb.epochs.iter().map(|e| e.val_loss).collect::<Vec<_>>()
    );
    let (c, _) = run(11, 2);
    let (d, _) = run(11, 2);
    assert_eq!(c, d);
    let (e, _) = run(12, 1);
    assert_ne!(a, e);
}

/// Same seed, same files: two trainings with one seed write byte-identical
/// model files and trainer-state tensors (the safetensors header's
/// metadata is in key order, not in a `HashMap`'s order of the run).
#[test]
fn same_seed_gives_byte_identical_model_files() {
    let eps = toy(6, 15, 1, SourceKind::Robot, 0);
    let dirs: Vec<_> = (0..4).map(|_| tempfile::tempdir().unwrap()).collect();
    for dir in &dirs {
        let mut tr =
            Trainer::new(small_config(2, 3, 2), vec![Source::new("arm", eps.clone())]).unwrap();
        tr.train().unwrap();
        tr.policy().save(dir.path().join("model")).unwrap();
        tr.save_checkpoint(dir.path().join("ckpt")).unwrap();
    }
    let read = |dir: &tempfile::TempDir, file: &str| std::fs::read(dir.path().join(file)).unwrap();
    for file in [
        "model/model.safetensors",
        "model/model.json",
        "ckpt/trainer.safetensors",
    ] {
        let first = read(&dirs[0], file);
        for dir in &dirs[1..] {
            assert!(read(dir, file) == first, "{file} differs between two runs");
        }
    }
}

/// The shard count fixes the arithmetic, not the cores that run it: a
/// 2-shard trainer on its own 2-thread pool, on a 1-thread caller pool,
/// and as one of three trainers sharing a 2-thread caller pool give the
/// same bits (and 1 shard gives others).
#[test]
fn trainers_sharing_the_callers_pool_give_their_own_pools_bits() {
    let eps = toy(10, 20, 1, SourceKind::Robot, 0);
    let trainer = |seed, threads| {
        Trainer::new(
            small_config(3, seed, threads),
            vec![Source::new("arm", eps.clone())],
        )
        .unwrap()
    };
    let train = |mut tr: Trainer| {
        tr.train().unwrap();
        bits(tr.mlp().params())
    };
    let own: Vec<_> = (0..3).map(|s| train(trainer(20 + s, 2))).collect();
    let pool = |n| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(n)
            .build()
            .unwrap()
    };
    let one = pool(1).install(|| train(trainer(20, 2).on_caller_pool()));
    assert_eq!(one, own[0]);
    let shared: Vec<_> = pool(2).install(|| {
        use rayon::prelude::*;
        (0..3u64)
            .into_par_iter()
            .map(|s| train(trainer(20 + s, 2).on_caller_pool()))
            .collect()
    });
    assert_eq!(shared, own);
    assert_ne!(train(trainer(20, 1).on_caller_pool()), own[0]);
}

#[test]
fn save_then_load_gives_bit_identical_outputs() {
    let eps = toy(6, 15, 2, SourceKind::Robot, 0);
    let mut config = small_config(2, 5, 1);
    config.model.layer_norm = true;
    config.model.activation = space_policy::Activation::Gelu;
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
    tr.train().unwrap();
    let mut p1 = tr.policy();
    let dir = tempfile::tempdir().unwrap();
    p1.save(dir.path()).unwrap();
    let mut p2 = MlpPolicy::load(dir.path()).unwrap();
    assert_eq!(p1.meta(), p2.meta());
    let spec = p1.feature_spec().clone();
    for step in eps[0].steps.iter().take(5) {
        let obs = spec.observation(step).unwrap();
        let mut y1 = vec![0.0; 16 * 7];
        let mut y2 = vec![0.0; 16 * 7];
        p1.predict(&obs.features, &mut y1).unwrap();
        p2.predict(&obs.features, &mut y2).unwrap();
        assert_eq!(bits(&y1), bits(&y2));
        let mut c1 = vec![Action::default(); 16];
        let mut c2 = vec![Action::default(); 16];
        p1.act(&obs, &mut c1).unwrap();
        p2.act(&obs, &mut c2).unwrap();
        assert_eq!(c1, c2);
    }
    // the JSON carries the feature names and the safetensors file the torch names
    let json = std::fs::read_to_string(dir.path().join("model.json")).unwrap();
    assert!(json.contains("\"task/goal_rel_x\""));
    assert!(json.contains("\"tcp_rot6d_5\""));
    let st = std::fs::read(dir.path().join("model.safetensors")).unwrap();
    let st = safetensors::SafeTensors::deserialize(&st).unwrap();
    // the toy arm only yaws and never moves its fingers: rot6d 2 and 5 and
    // the gripper width are constant and rot6d 3 repeats rot6d 1 bit for
    // bit, so they stay out of the network (and the JSON says so)
    let layout = p1.input_layout().clone();
    let dropped: Vec<&str> = layout.dropped.iter().map(|d| d.name.as_str()).collect();
    assert_eq!(
        dropped,
        ["tcp_rot6d_2", "tcp_rot6d_3", "tcp_rot6d_5", "gripper_width"]
    );
    assert_eq!(
        layout.dropped[1].reason,
        space_policy::DropReason::Duplicate {
            of: "tcp_rot6d_1".into()
        }
    );
    assert_eq!(st.tensor("net.0.weight").unwrap().shape(), &[48, 14]);
    let v: serde_json::Value = serde_json::from_str(&json).unwrap();
    let names: Vec<&str> = v["feature_names"]
        .as_array()
        .unwrap()
        .iter()
        .map(|n| n.as_str().unwrap())
        .collect();
    assert_eq!(names, p1.meta().input_names());
    assert_eq!(names.len(), 14);
    assert!(!names.contains(&"tcp_rot6d_3"));
    assert_eq!(v["observation_feature_names"].as_array().unwrap().len(), 18);
    assert_eq!(v["input"]["dropped"][3]["reason"], "constant");
    assert_eq!(v["gripper_head"], "classifier");
    assert_eq!(st.tensor("net.1.weight").unwrap().shape(), &[48]); // LayerNorm
    assert_eq!(st.tensor("net.6.weight").unwrap().shape(), &[112, 48]);
}

#[test]
fn resume_continues_bit_identically() {
    let eps = toy(8, 20, 4, SourceKind::Robot, 0);
    let hand = toy(8, 20, 5, SourceKind::HandHeld, 100);
    let sources = || {
        vec![
            Source::new("arm", eps.clone()),
            Source::new("hand", hand.clone()).with_proprio_mask(true),
        ]
    };
    for threads in [1, 2] {
        let mut straight = Trainer::new(small_config(4, 9, threads), sources()).unwrap();
        let hs = straight.train().unwrap();

        let mut first = Trainer::new(small_config(4, 9, threads), sources()).unwrap();
        first.train_epoch().unwrap();
        first.train_epoch().unwrap();
        let dir = tempfile::tempdir().unwrap();
        first.save_checkpoint(dir.path()).unwrap();
        drop(first);
        let mut resumed = Trainer::resume(dir.path(), sources()).unwrap();
        assert_eq!(resumed.epoch(), 2);
        let hr = resumed.train().unwrap();
        assert_eq!(
            bits(straight.mlp().params()),
            bits(resumed.mlp().params()),
            "threads {threads}"
        );
        let losses = |h: &space_policy::History| {
            h.epochs
                .iter()
                .map(|e| (e.train_loss, e.val_loss))
                .collect::<Vec<_>>()
        };
        assert_eq!(losses(&hs), losses(&hr));
        // the checkpoint's model files load as a policy
        MlpPolicy::load(dir.path()).unwrap();
        // resuming with other data is refused, naming the file
        let other = vec![
            Source::new("arm", toy(8, 20, 99, SourceKind::Robot, 0)),
            Source::new("hand", hand.clone()).with_proprio_mask(true),
        ];
        let err = Trainer::resume(dir.path(), other).unwrap_err();
        assert!(matches!(err, Error::CheckpointMismatch { .. }), "{err}");
        assert!(err.to_string().contains("trainer.json"), "{err}");
    }
}

/// A closed-loop success recorded on an epoch survives a checkpoint and a
/// resume; a trainer.json written before the field existed still resumes.
#[test]
fn validation_success_survives_a_resume_and_old_checkpoints_load() {
    let eps = toy(6, 16, 8, SourceKind::Robot, 0);
    let sources = || vec![Source::new("arm", eps.clone())];
    let mut tr = Trainer::new(small_config(3, 2, 1), sources()).unwrap();
    let score = space_policy::ValSuccess {
        successes: 3,
        trials: 4,
        rate: 0.75,
        ci_low: 0.3,
        ci_high: 0.95,
        seconds: 1.5,
    };
    // Nothing to attach it to before the first epoch; counts are checked.
    assert!(tr.set_val_success(score).is_err());
    tr.train_epoch().unwrap();
    tr.train_epoch().unwrap();
    let bad = space_policy::ValSuccess {
        successes: 5,
        ..score
    };
    assert!(tr.set_val_success(bad).is_err());
    tr.set_val_success(score).unwrap();
    let dir = tempfile::tempdir().unwrap();
    tr.save_checkpoint(dir.path()).unwrap();
    let mut resumed = Trainer::resume(dir.path(), sources()).unwrap();
    let h = resumed.history().clone();
    assert_eq!(h.epochs[0].val_success, None);
    assert_eq!(h.epochs[1].val_success, Some(score));
    let h = resumed.train().unwrap();
    assert_eq!(h.epochs.len(), 3);
    assert_eq!(h.epochs[2].val_success, None);
    // Without the field (as written before it existed): loads, as None.
    let json = dir.path().join(space_policy::checkpoint::TRAINER_JSON);
    let text = std::fs::read_to_string(&json).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let epochs = v["history"]["epochs"].as_array_mut().unwrap();
    assert!(epochs[1]
        .as_object_mut()
        .unwrap()
        .remove("val_success")
        .is_some());
    assert!(epochs.iter().all(|e| e.get("val_success").is_none()));
    std::fs::write(&json, serde_json::to_vec(&v).unwrap()).unwrap();
    let old = Trainer::resume(dir.path(), sources()).unwrap();
    assert_eq!(old.epoch(), 2);
    assert!(old.history().epochs.iter().all(|e| e.val_success.is_none()));
}

#[test]
fn corrupt_or_mismatched_checkpoints_are_reported_with_the_file() {
    let eps = toy(4, 12, 6, SourceKind::Robot, 0);
    let mut tr =
        Trainer::new(small_config(1, 1, 1), vec![Source::new("arm", eps.clone())]).unwrap();
    tr.train().unwrap();
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    tr.policy().save(d).unwrap();
    let weights = d.join("model.safetensors");
    let json = d.join("model.json");
    let good_w = std::fs::read(&weights).unwrap();
    let good_j = std::fs::read_to_string(&json).unwrap();

    // missing file
    let empty = tempfile::tempdir().unwrap();
    let err = MlpPolicy::load(empty.path()).unwrap_err();
    assert!(
        matches!(err, Error::Io { .. }) && err.to_string().contains("model.json"),
        "{err}"
    );

    // truncated weights
    std::fs::write(&weights, &good_w[..good_w.len() / 2]).unwrap();
    let err = MlpPolicy::load(d).unwrap_err();
    assert!(matches!(err, Error::CorruptCheckpoint { .. }), "{err}");
    assert!(err.to_string().contains("model.safetensors"), "{err}");

    // flipped weight byte: checksum mismatch
    let mut w = good_w.clone();
    let n = w.len();
    w[n - 3] ^= 0x40;
    std::fs::write(&weights, &w).unwrap();
    let err = MlpPolicy::load(d).unwrap_err();
    assert!(matches!(err, Error::CheckpointMismatch { .. }), "{err}");
    assert!(err.to_string().contains("checksum"), "{err}");
    std::fs::write(&weights, &good_w).unwrap();

    // weights of another shape
    let bigger = good_j.replacen("\"hidden\": [\n      48,", "\"hidden\": [\n      64,", 1);
    assert_ne!(bigger, good_j);
    std::fs::write(&json, &bigger).unwrap();
    let err = MlpPolicy::load(d).unwrap_err();
    let msg = err.to_string();
    assert!(matches!(err, Error::CheckpointMismatch { .. }), "{msg}");
    assert!(
        msg.contains("num_params") || msg.contains("shape of `net.0.weight`"),
        "{msg}"
    );

    // garbage JSON
    std::fs::write(&json, "{ not json").unwrap();
    let err = MlpPolicy::load(d).unwrap_err();
    assert!(
        matches!(err, Error::CorruptCheckpoint { .. }) && err.to_string().contains("model.json"),
        "{err}"
    );

    // future format version
    std::fs::write(
        &json,
        good_j.replace("\"format_version\": 2", "\"format_version\": 7"),
    )
    .unwrap();
    let err = MlpPolicy::load(d).unwrap_err();
    assert!(
        err.to_string()
            .contains("format_version: expected 1 to 2, found 7"),
        "{err}"
    );

    // a normaliser with zero spread (it would divide by zero)
    let mut v: serde_json::Value = serde_json::from_str(&good_j).unwrap();
    let std0 = zero_first_std(&mut v);
    assert!(std0, "model.json has no normaliser std to damage");
    std::fs::write(&json, serde_json::to_string(&v).unwrap()).unwrap();
    let err = MlpPolicy::load(d).unwrap_err();
    assert!(
        matches!(err, Error::CorruptCheckpoint { .. }) && err.to_string().contains("std"),
        "{err}"
    );

    std::fs::write(&json, &good_j).unwrap();
    let mut policy = MlpPolicy::load(d).unwrap();
    // wrong input size and non-finite inputs are errors, not garbage actions
    let dim = policy.meta().features.dim();
    let mut chunk = vec![Action::default(); Policy::<Vec<f32>>::horizon(&policy)];
    let err = policy.act(&vec![0.0f32; dim + 1], &mut chunk).unwrap_err();
    assert!(
        matches!(err, space_core::Error::ShapeMismatch { .. })
            && err.to_string().contains(&dim.to_string()),
        "{err}"
    );
    let mut obs = vec![0.0f32; dim];
    obs[2] = f32::NAN;
    let err = policy.act(&obs, &mut chunk).unwrap_err();
    assert!(err.to_string().contains("feature 2"), "{err}");
    obs[2] = 0.0;
    policy.act(&obs, &mut chunk).unwrap();
    assert!(chunk.iter().all(|a| a.motion.iter().all(|v| v.is_finite())));
    // no temporary files are left behind
    let names: Vec<String> = std::fs::read_dir(d)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    assert!(names.iter().all(|n| !n.contains(".tmp")), "{names:?}");
}

/// Sets the first element of the first `"std"` array found to 0.
fn zero_first_std(v: &mut serde_json::Value) -> bool {
    match v {
        serde_json::Value::Object(m) => {
            if let Some(serde_json::Value::Array(a)) = m.get_mut("std") {
                if let Some(x) = a.first_mut() {
                    *x = serde_json::json!(0.0);
                    return true;
                }
            }
            m.values_mut().any(zero_first_std)
        }
        serde_json::Value::Array(a) => a.iter_mut().any(zero_first_std),
        _ => false,
    }
}

#[test]
fn co_training_balances_batches_and_masks_proprio() {
    let arm = toy(3, 20, 7, SourceKind::Robot, 0);
    let hand = toy(12, 20, 8, SourceKind::HandHeld, 100);
    let mut config = small_config(1, 3, 1);
    config.batch_size = 64;
    config.val_fraction = 0.0;
    let tr = Trainer::new(
        config.clone(),
        vec![
            Source::new("fr3", arm.clone()),
            Source::new("hand", hand.clone()).with_proprio_mask(true),
        ],
    )
    .unwrap();
    let s = tr.sources();
    assert_eq!((s[0].batch_count, s[1].batch_count), (32, 32));
    assert_eq!((s[0].train_samples, s[1].train_samples), (57, 228));
    // proprio statistics come from the unmasked source only
    let (obs, _) = tr.normalizers();
    let xs: Vec<f64> = arm
        .iter()
        .flat_map(|e| e.steps[..19].iter().map(|s| s.tcp_to_base.position.x))
        .collect();
    let mean = xs.iter().sum::<f64>() / xs.len() as f64;
    assert!(
        (obs.mean[0] as f64 - mean).abs() < 1e-6,
        "{} vs {mean}",
        obs.mean[0]
    );
    let policy = tr.policy();
    assert!(
        !policy.meta().mask_proprio,
        "one source unmasked: no inference masking"
    );
    assert_eq!(policy.meta().target, ActionTarget::StateDelta);

    // configurable weights
    let tr = Trainer::new(
        config.clone(),
        vec![
            Source::new("fr3", arm.clone()).with_weight(3.0),
            Source::new("hand", hand.clone()).with_proprio_mask(true),
        ],
    )
    .unwrap();
    assert_eq!(
        (tr.sources()[0].batch_count, tr.sources()[1].batch_count),
        (48, 16)
    );

    // every source masked: the policy masks at inference, and the masked
    // features do not change its output
    let mut tr = Trainer::new(
        config.clone(),
        vec![
            Source::new("fr3", arm.clone()).with_proprio_mask(true),
            Source::new("hand", hand.clone()).with_proprio_mask(true),
        ],
    )
    .unwrap();
    tr.train().unwrap();
    let mut p = tr.policy();
    assert!(p.meta().mask_proprio);
    let spec = p.feature_spec().clone();
    let mut f = spec.observation(&arm[0].steps[0]).unwrap().features;
    let mut y1 = vec![0.0; 112];
    p.predict(&f, &mut y1).unwrap();
    for i in PROPRIO_RANGE {
        f[i] += 0.3;
    }
    let mut y2 = vec![0.0; 112];
    p.predict(&f, &mut y2).unwrap();
    assert_eq!(bits(&y1), bits(&y2));
    f[spec.dim() - 1] += 0.3; // a task feature does matter
    p.predict(&f, &mut y2).unwrap();
    assert_ne!(bits(&y1), bits(&y2));

    // the command baseline: FR3 commands with hand deltas → a command policy
    let tr = Trainer::new(
        config,
        vec![
            Source::new("fr3", arm).with_target(ActionTarget::Command),
            Source::new("hand", hand).with_proprio_mask(true),
        ],
    )
    .unwrap();
    assert_eq!(tr.policy().meta().target, ActionTarget::Command);
}

#[test]
fn command_and_delta_targets_come_from_the_same_data() {
    let eps = toy(6, 20, 10, SourceKind::Robot, 0);
    let mut config = small_config(1, 0, 1);
    config.val_fraction = 0.0;
    config.action_scale = space_policy::ActionScale::PerChannel;
    let delta = Trainer::new(config.clone(), vec![Source::new("arm", eps.clone())]).unwrap();
    let cmd = Trainer::new(
        config,
        vec![Source::new("arm", eps).with_target(ActionTarget::Command)],
    )
    .unwrap();
    let (_, ad) = delta.normalizers();
    let (_, ac) = cmd.normalizers();
    for j in [0, 1, 2, 5] {
        // the toy arm achieves 60 % of each command (roll and pitch never move)
        let r = ac.std[j] as f64 / ad.std[j] as f64;
        assert!((r - 1.0 / 0.6).abs() < 1e-3, "dim {j}: ratio {r}");
    }
    assert_eq!(ac.mean[6], ad.mean[6]); // the gripper target is the same
    assert_eq!((ad.std[3], ad.std[4]), (1e-5, 1e-5)); // floored
}

#[test]
fn validation_split_is_by_episode() {
    let eps = toy(10, 12, 11, SourceKind::Robot, 50);
    let mut config = small_config(2, 4, 1);
    config.val_fraction = 0.25;
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps)]).unwrap();
    let info = tr.sources()[0].clone();
    assert_eq!((info.train_episodes, info.val_episodes), (7, 3)); // 10 × 0.25 = 2.5 → 3
    assert_eq!(info.val_samples, 3 * 11);
    assert!(info.val_episode_ids.iter().all(|id| (50..60).contains(id)));
    let h = tr.train().unwrap();
    assert!(h
        .epochs
        .iter()
        .all(|e| e.val_loss.is_some() && e.val_loss_per_source[0].is_some()));
    assert_eq!(h.sources, vec!["arm".to_string()]);
}

#[test]
fn bad_configs_and_data_are_refused() {
    let eps = toy(3, 10, 0, SourceKind::Robot, 0);
    let bad = TrainConfig {
        action_std_floor: 1e-3,
        ..TrainConfig::default()
    };
    assert!(matches!(
        Trainer::new(bad, vec![Source::new("a", eps.clone())]),
        Err(Error::InvalidParameter {
            name: "action_std_floor",
            ..
        })
    ));
    assert!(Trainer::new(TrainConfig::default(), vec![]).is_err());
    let dup = vec![Source::new("a", eps.clone()), Source::new("a", eps.clone())];
    assert!(Trainer::new(TrainConfig::default(), dup).is_err());
    // mismatched task observation names
    let mut other = eps.clone();
    other[1].meta.task_obs_names[0] = "something_else".into();
    let err = Trainer::new(TrainConfig::default(), vec![Source::new("a", other)]).unwrap_err();
    assert!(err.to_string().contains("source `a`"), "{err}");
    // mixed rotation conventions without a chosen one
    let mut mixed = eps.clone();
    mixed[2].meta.rotation_convention = space_core::RotationConvention::EulerXyz;
    let err = Trainer::new(
        TrainConfig::default(),
        vec![Source::new("a", mixed.clone())],
    )
    .unwrap_err();
    assert!(err.to_string().contains("rotation convention"), "{err}");
    let ok = TrainConfig {
        rotation_convention: Some(space_core::RotationConvention::RotationVector),
        ..TrainConfig::default()
    };
    assert!(Trainer::new(ok, vec![Source::new("a", mixed)]).is_ok());
}

/// A `LinearArm` whose observation is the policy's feature vector (TCP pose,
/// gripper, goal in base and TCP frames), as a simulator adapter would build it.
struct FeatureArm {
    arm: LinearArm,
    spec: FeatureSpec,
    goal: nalgebra::Vector3<f64>,
    goal_yaw: f64,
}

impl Arm for FeatureArm {
    type Obs = Observation;
    fn tcp_to_base(&self) -> Pose {
        self.arm.tcp_to_base()
    }
    fn limits(&self) -> CommandLimits {
        self.arm.limits()
    }
    fn control_rate_hz(&self) -> f64 {
        self.arm.control_rate_hz()
    }
    fn step(&mut self, command: &Vec6, gripper_target: f64) -> space_core::Result<ArmTick> {
        self.arm.step(command, gripper_target)
    }
    fn observe(&mut self) -> space_core::Result<Observation> {
        let p = self.arm.tcp_to_base();
        let (_, _, yaw) = p.rotation.euler_angles();
        let rel = self.goal - p.position;
        let task = [
            self.goal.x,
            self.goal.y,
            self.goal.z,
            rel.x,
            rel.y,
            rel.z,
            self.goal_yaw,
            self.goal_yaw - yaw,
        ];
        let mut features = vec![0.0; self.spec.dim()];
        self.spec
            .write_parts(&p, 0.08, &task, &mut features)
            .map_err(|e| space_core::Error::PolicyFault {
                reason: e.to_string(),
            })?;
        Ok(Observation { features })
    }
}

#[test]
fn the_core_executor_drives_the_policy_to_the_goal() {
    let eps = toy(40, 40, 12, SourceKind::Robot, 0);
    let config = TrainConfig {
        model: ModelConfig {
            hidden: vec![128, 128],
            ..ModelConfig::default()
        },
        epochs: 25,
        batch_size: 64,
        seed: 1,
        ..TrainConfig::default()
    };
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
    let h = tr.train().unwrap();
    println!("rollout policy: val loss {:?}", h.last_val_loss());
    let mut policy = tr.policy();
    let ep = &eps[tr.sources()[0].val_episode_ids[0] as usize];
    let start = ep.steps[0].tcp_to_base;
    let goal = nalgebra::Vector3::new(
        ep.steps[0].task_obs[0],
        ep.steps[0].task_obs[1],
        ep.steps[0].task_obs[2],
    );
    let mut lin = LinearArm::new(Mat6::identity(), Vec6::zeros());
    lin.set_pose(start);
    let mut arm = FeatureArm {
        arm: lin,
        spec: policy.feature_spec().clone(),
        goal,
        goal_yaw: ep.steps[0].task_obs[6],
    };
    let d0 = (start.position - goal).norm();
    let mut exec = Executor::new(Execution::Raw, ExecParams::default(), 16).unwrap();
    for _ in 0..40 {
        exec.tick(&mut arm, &mut policy).unwrap();
    }
    let d1 = (arm.tcp_to_base().position - goal).norm();
    println!("rollout: distance to goal {d0:.3} m -> {d1:.4} m");
    assert!(d1 < 0.25 * d0, "{d0} -> {d1}");
}

/// A checkpoint written before the input layout and the gripper head were
/// recorded (format 1: no `input`, no `gripper_head`, every feature in, the
/// gripper regressed) loads and acts as before.
#[test]
fn format_1_checkpoints_load_and_act_as_before() {
    let eps = toy(4, 12, 6, SourceKind::Robot, 0);
    let mut config = small_config(1, 1, 1);
    config.gripper_head = GripperHead::Regression;
    let tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
    // the same network and normalisers on the full layout, as format 1 stored them
    let trained = tr.policy();
    let spec = trained.feature_spec().clone();
    let d = spec.dim();
    let mut meta = trained.meta().clone();
    meta.input = None;
    meta.mlp.input_dim = d;
    meta.obs_normalizer = space_policy::Normalizer {
        mean: (0..d).map(|i| 0.01 * i as f32).collect(),
        std: vec![0.5; d],
    };
    let mlp = space_policy::Mlp::new(meta.mlp.clone(), 3).unwrap();
    let mut old = MlpPolicy::new(meta, mlp).unwrap();
    let dir = tempfile::tempdir().unwrap();
    old.save(dir.path()).unwrap();
    let json = dir.path().join("model.json");
    let mut v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let m = v.as_object_mut().unwrap();
    m.remove("input");
    m.remove("gripper_head");
    m.remove("observation_feature_names");
    m.insert("format_version".into(), serde_json::json!(1));
    std::fs::write(&json, serde_json::to_string_pretty(&v).unwrap()).unwrap();

    let mut loaded = MlpPolicy::load(dir.path()).unwrap();
    assert_eq!(loaded.meta().gripper_head, GripperHead::Regression);
    assert_eq!(loaded.meta().input, None);
    assert_eq!(loaded.input_layout().dim(), d);
    assert_eq!(
        loaded.input_layout().masked,
        PROPRIO_RANGE.collect::<Vec<_>>()
    );
    let h = loaded.horizon();
    for step in eps[0].steps.iter().take(5) {
        let obs = spec.observation(step).unwrap();
        let (mut y1, mut y2) = (vec![0.0; h * 7], vec![0.0; h * 7]);
        old.predict(&obs.features, &mut y1).unwrap();
        loaded.predict(&obs.features, &mut y2).unwrap();
        assert_eq!(bits(&y1), bits(&y2));
        let mut chunk = vec![Action::default(); h];
        loaded.act(&obs, &mut chunk).unwrap();
        for (a, row) in chunk.iter().zip(y2.chunks_exact(7)) {
            assert_eq!(a.gripper, (row[6] as f64).clamp(0.0, 1.0));
        }
    }
    // masking a format-1 policy zeroes features 0–8, as before
    loaded.set_mask_proprio(true);
    let mut f = spec.observation(&eps[0].steps[0]).unwrap().features;
    let mut x1 = vec![0.0; d];
    loaded.network_input(&f, &mut x1).unwrap();
    assert!(x1[..9].iter().all(|v| *v == 0.0) && x1[9] != 0.0);
    f[0] += 1.0;
    let mut x2 = vec![0.0; d];
    loaded.network_input(&f, &mut x2).unwrap();
    assert_eq!(bits(&x1), bits(&x2));
}

/// The classifier learns a step-function gripper label (closed once within
/// 2 cm of the goal, the toy expert's rule) and acts only with 0.0 or 1.0.
#[test]
fn the_gripper_classifier_learns_a_step_function() {
    let eps = toy(12, 30, 21, SourceKind::Robot, 0);
    let labels: usize = eps
        .iter()
        .flat_map(|e| e.steps.iter())
        .filter(|s| s.gripper_target > 0.5)
        .count();
    let total: usize = eps.iter().map(|e| e.steps.len()).sum();
    assert!(
        labels > total / 10 && labels < total * 9 / 10,
        "{labels}/{total}"
    );
    let config = TrainConfig {
        model: ModelConfig {
            hidden: vec![64, 64],
            ..ModelConfig::default()
        },
        horizon: 4,
        epochs: 300,
        batch_size: 64,
        seed: 2,
        val_fraction: 0.0,
        optimizer: OptimizerConfig {
            lr: 3e-3,
            warmup_steps: 10,
            ..OptimizerConfig::default()
        },
        ..TrainConfig::default()
    };
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
    assert_eq!(tr.policy().meta().gripper_head, GripperHead::Classifier);
    tr.train().unwrap();
    let mut policy = tr.policy();
    let spec = policy.feature_spec().clone();
    let (mut right, mut n) = (0, 0);
    let mut chunk = vec![Action::default(); 4];
    for ep in &eps {
        for step in &ep.steps[..ep.steps.len() - 1] {
            let obs = spec.observation(step).unwrap();
            policy.act(&obs, &mut chunk).unwrap();
            assert!(chunk.iter().all(|a| a.gripper == 0.0 || a.gripper == 1.0));
            let want = if step.gripper_target > 0.5 { 1.0 } else { 0.0 };
            right += (chunk[0].gripper == want) as usize;
            n += 1;
        }
    }
    let acc = right as f64 / n as f64;
    println!("gripper classifier: {right}/{n} = {acc:.3} of first chunk steps right");
    assert!(acc >= 0.99, "accuracy {acc}");
}

/// The physical action scale (the default) gives the three linear channels
/// one scale and the angular ones that scale over the lever arm; the
/// per-channel scale standardises each channel on its own.
#[test]
fn the_physical_action_scale_weighs_rotation_at_the_lever_arm() {
    use space_policy::ActionScale;
    let eps = toy(8, 20, 4, SourceKind::Robot, 0);
    let norm = |scale| {
        let config = TrainConfig {
            action_scale: scale,
            ..small_config(1, 0, 1)
        };
        let tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
        tr.normalizers().1.clone()
    };
    let per = norm(ActionScale::PerChannel);
    let phys = norm(ActionScale::Physical { lever_arm: 0.25 });
    assert_eq!(TrainConfig::default().action_scale, ActionScale::default());
    // the means are the same; the linear scale is the RMS of the three stds
    assert_eq!(per.mean, phys.mean);
    let rms = (per.std[..3]
        .iter()
        .map(|s| (*s as f64).powi(2))
        .sum::<f64>()
        / 3.0)
        .sqrt();
    for j in 0..3 {
        assert!((phys.std[j] as f64 - rms).abs() < 1e-6 * rms, "{j}");
        assert!(
            (phys.std[3 + j] as f64 - rms / 0.25).abs() < 1e-5 * rms / 0.25,
            "{j}"
        );
    }
    assert!(
        per.std[..3]
            .iter()
            .any(|s| (*s as f64 - rms).abs() > 1e-3 * rms),
        "the toy's channels must differ for this test to mean anything: {:?}",
        per.std
    );
    // the gripper channel is untouched
    assert_eq!(per.std[6], phys.std[6]);
}

/// `1 − R²` on the held-out episodes: near 1 (or above) for an untrained
/// network, far below after training, and the same for the same seed.
#[test]
fn held_out_unexplained_variance_falls_with_training() {
    let eps = toy(20, 20, 6, SourceKind::Robot, 0);
    let mut tr = Trainer::new(
        small_config(60, 3, 1),
        vec![Source::new("arm", eps.clone())],
    )
    .unwrap();
    let before = tr.validation_unexplained_variance().unwrap();
    tr.train().unwrap();
    let after = tr.validation_unexplained_variance().unwrap();
    println!("held-out 1 − R²: {before:.3} untrained, {after:.4} trained");
    assert!(before > 0.5, "{before}");
    assert!(after < 0.2 * before, "{before} -> {after}");
    let mut again = Trainer::new(small_config(60, 3, 1), vec![Source::new("arm", eps)]).unwrap();
    again.train().unwrap();
    assert_eq!(
        again.validation_unexplained_variance().unwrap().to_bits(),
        after.to_bits()
    );
    // no held-out episodes, no figure
    let config = TrainConfig {
        val_fraction: 0.0,
        ..small_config(1, 3, 1)
    };
    let mut none = Trainer::new(
        config,
        vec![Source::new("arm", toy(4, 10, 1, SourceKind::Robot, 0))],
    )
    .unwrap();
    assert_eq!(none.validation_unexplained_variance(), None);
}

/// Input noise changes what is learnt, is reproducible from the seed, and
/// does not depend on how the batch is split across threads (the draws
/// are per batch row): with 1 and 2 threads the first step's loss is equal.
#[test]
fn input_noise_is_seeded_per_batch_row() {
    let eps = toy(10, 20, 1, SourceKind::Robot, 0);
    let run = |noise, threads, epochs| {
        let config = TrainConfig {
            obs_noise: noise,
            ..small_config(epochs, 9, threads)
        };
        let mut tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
        let first = tr.train_step().unwrap().loss;
        tr.train().unwrap();
        (first, bits(tr.mlp().params()))
    };
    let (l0, plain) = run(0.0, 1, 2);
    let (l1, noisy) = run(0.1, 1, 2);
    let (_, noisy_again) = run(0.1, 1, 2);
    assert_ne!(plain, noisy);
    assert_ne!(l0.to_bits(), l1.to_bits());
    assert_eq!(noisy, noisy_again);
    let (l2, _) = run(0.1, 2, 1);
    assert!((l1 - l2).abs() < 1e-6 * l1, "{l1} vs {l2}");
    assert!(TrainConfig {
        obs_noise: 1.5,
        ..TrainConfig::default()
    }
    .validate()
    .is_err());
}

/// Dropout changes what is learnt, is reproducible from the seed, does not
/// depend on how the batch is split across threads (its masks are drawn per
/// batch row), and leaves the validation loss (a plain forward pass) alone:
/// before the first step, a trainer with and one without dropout report the
/// same validation loss.
#[test]
fn dropout_is_seeded_per_batch_row_and_off_at_validation() {
    let eps = toy(10, 20, 1, SourceKind::Robot, 0);
    let run = |dropout, threads, epochs| {
        let config = TrainConfig {
            dropout,
            ..small_config(epochs, 9, threads)
        };
        let mut tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).unwrap();
        let val = tr.validation_loss().0.unwrap();
        let first = tr.train_step().unwrap().loss;
        tr.train().unwrap();
        (val, first, bits(tr.mlp().params()))
    };
    let (v0, l0, plain) = run(0.0, 1, 2);
    let (v1, l1, dropped) = run(0.2, 1, 2);
    let (_, _, dropped_again) = run(0.2, 1, 2);
    assert_eq!(v0.to_bits(), v1.to_bits());
    assert_ne!(plain, dropped);
    assert_ne!(l0.to_bits(), l1.to_bits());
    assert_eq!(dropped, dropped_again);
    let (_, l2, _) = run(0.2, 2, 1);
    assert!((l1 - l2).abs() < 1e-6 * l1, "{l1} vs {l2}");
    for bad in [-0.1, 0.95, f64::NAN] {
        let config = TrainConfig {
            dropout: bad,
            ..TrainConfig::default()
        };
        assert!(config.validate().is_err(), "{bad}");
    }
}
