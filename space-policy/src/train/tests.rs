//! Unit tests of the trainer (`super`).

use super::*;
use crate::data::Source;
use crate::toy::{reach_episodes, ToyConfig};
use crate::ModelConfig;
use space_core::dataset::{read_episodes, Episode};
use space_core::Pose;

/// Input noise leaves a masked source's masked columns at exactly zero,
/// perturbs every other input, and draws by batch row, not by position
/// in the shard.
#[test]
fn input_noise_spares_masked_inputs_and_draws_per_batch_row() {
    let noise = InputNoise {
        std: 0.1,
        shift: 0.0,
        shift_columns: &[],
        seed: 4,
        step: 17,
        masked_sources: &[false, true],
        masked_columns: &[0, 2],
    };
    let d = 5;
    let idx = [(0u32, 3u32), (1, 8), (0, 1)];
    let mut x = vec![0.0f32; idx.len() * d];
    noise.apply(&mut x, d, &idx, 10);
    let (a, rest) = x.split_at(d);
    let (b, c) = rest.split_at(d);
    assert!(a.iter().all(|v| *v != 0.0), "{a:?}");
    assert_eq!((b[0], b[2]), (0.0, 0.0));
    assert!(b[1] != 0.0 && b[3] != 0.0 && b[4] != 0.0);
    assert!(c.iter().all(|v| v.abs() < 1.0));
    // the third row alone, as the first row of another shard
    let mut y = vec![0.0f32; d];
    noise.apply(&mut y, d, &idx[2..], 12);
    assert_eq!(y, c);
    // the spread is the configured std (2000 draws: within 10 %)
    let many: Vec<(u32, u32)> = (0..400).map(|i| (0, i)).collect();
    let mut z = vec![0.0f32; many.len() * d];
    noise.apply(&mut z, d, &many, 0);
    let var = z.iter().map(|v| (*v as f64).powi(2)).sum::<f64>() / z.len() as f64;
    assert!((var.sqrt() - 0.1).abs() < 0.01, "{}", var.sqrt());
}

/// The cross-entropy and its derivative against the textbook formula and
/// a central finite difference (epsilon 1e-3, in f64 around the f32 value).
#[test]
fn bce_loss_and_gradient_are_correct() {
    const EPS: f64 = 1e-3;
    for &t in &[0.0f32, 1.0] {
        for k in -40..=40 {
            let z = k as f32 * 0.2;
            let (l, g) = bce_with_logit(z, t);
            let p = 1.0 / (1.0 + (-(z as f64)).exp());
            let want = -(t as f64) * p.ln() - (1.0 - t as f64) * (1.0 - p).ln();
            assert!((l as f64 - want).abs() < 1e-5, "z {z} t {t}: {l} vs {want}");
            let f = |z: f64| z.max(0.0) - t as f64 * z + (-z.abs()).exp().ln_1p();
            let num = (f(z as f64 + EPS) - f(z as f64 - EPS)) / (2.0 * EPS);
            assert!((g as f64 - num).abs() < 1e-5, "z {z} t {t}: {g} vs {num}");
            assert!((g as f64 - (p - t as f64)).abs() < 1e-6);
        }
        // no overflow far out
        for z in [-200.0f32, 200.0] {
            let (l, g) = bce_with_logit(z, t);
            assert!(l.is_finite() && g.is_finite() && l >= 0.0);
        }
    }
    assert_eq!(bce_with_logit(200.0, 1.0).0, 0.0);
    assert_eq!(bce_with_logit(-200.0, 1.0).0, 200.0);
}

/// The gradient `run_shard` backpropagates for the classifier gripper and
/// the motion channels matches a finite difference of its loss, on the
/// output biases (the loss's derivative in the logits) and a hidden weight.
#[test]
fn shard_gradient_of_the_gripper_logit_matches_finite_differences() {
    const EPS: f32 = 1e-2;
    let eps = reach_episodes(&ToyConfig {
        episodes: 3,
        steps: 12,
        ..ToyConfig::default()
    });
    let config = TrainConfig {
        model: ModelConfig {
            hidden: vec![8],
            activation: crate::Activation::Tanh,
            ..ModelConfig::default()
        },
        horizon: 3,
        epochs: 1,
        batch_size: 8,
        val_fraction: 0.0,
        ..TrainConfig::default()
    };
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps)]).unwrap();
    // labels of both classes, and logits away from zero on some rows
    let set = &tr.train[0];
    let labels: Vec<f32> = set.act.chunks_exact(ACTION_DIM).map(|a| a[6]).collect();
    assert!(labels.iter().all(|l| *l == 0.0 || *l == 1.0));
    assert!(labels.contains(&0.0) && labels.contains(&1.0));
    let idx: Vec<(u32, u32)> = (0..set.n as u32).map(|i| (0, i)).collect();
    let dims = (tr.layout.dim(), 3, GripperHead::Classifier);
    let inv = 1.0 / 50.0;
    let mut shard = Shard {
        grad: vec![0.0; tr.mlp.num_params()],
        ..Shard::default()
    };
    run_shard(
        &mut shard,
        &tr.mlp,
        &tr.train,
        &idx,
        dims,
        inv,
        Pass::Train {
            noise: None,
            dropout: None,
        },
    );
    let grad = shard.grad.clone();
    let out_bias = tr.mlp.tensors().last().unwrap().clone();
    assert_eq!(out_bias.len(), 3 * ACTION_DIM);
    let loss_at = |mlp: &Mlp| {
        let mut s = Shard::default();
        run_shard(&mut s, mlp, &tr.train, &idx, dims, inv, Pass::Eval);
        s.sse * inv as f64
    };
    let params: Vec<usize> = [6, 13, 20, 0, 3]
        .iter()
        .map(|k| out_bias.offset + k)
        .chain([0, 5])
        .collect();
    let mut mlp = tr.mlp.clone();
    for p in params {
        let orig = mlp.params()[p];
        mlp.params_mut()[p] = orig + EPS;
        let lp = loss_at(&mlp);
        mlp.params_mut()[p] = orig - EPS;
        let lm = loss_at(&mlp);
        mlp.params_mut()[p] = orig;
        let num = (lp - lm) / (2.0 * EPS as f64);
        let ana = grad[p] as f64;
        assert!(
            (num - ana).abs() <= 1e-4 + 1e-2 * num.abs().max(ana.abs()),
            "param {p}: analytic {ana} numeric {num}"
        );
    }
    tr.train_step().unwrap();
}

/// A pose `tcp` moved by an amount that depends on `k`.
fn moved(tcp: &Pose, k: usize) -> Pose {
    let f = k as f64;
    let d = Pose::new(
        nalgebra::Vector3::new(0.05 + 0.01 * f.sin(), -0.07, 0.03 * f.cos()),
        nalgebra::UnitQuaternion::from_euler_angles(0.2, -0.1 + 0.01 * f, 0.4),
    );
    Pose::new(tcp.position + d.position, d.rotation * tcp.rotation)
}

/// Move every step's absolute TCP pose, in `tcp_to_base` and in every
/// task-observation copy of it, and the absolute object and goal poses
/// with it (the scene moved rigidly with the hand), so that every
/// TCP-relative observation stays what it was: a step of the same
/// situation seen from a robot whose hand is elsewhere.
pub(crate) fn perturb_tcp(episodes: &mut [Episode]) {
    for ep in episodes {
        let names = ep.meta.task_obs_names.clone();
        let pos: Vec<usize> = ["tcp.pos.x", "tcp.pos.y", "tcp.pos.z"]
            .iter()
            .map(|n| names.iter().position(|m| m == n).unwrap())
            .collect();
        let rot: Vec<usize> = (0..6)
            .map(|k| {
                names
                    .iter()
                    .position(|m| *m == format!("tcp.rot6d.{k}"))
                    .unwrap()
            })
            .collect();
        let find = |n: String| names.iter().position(|m| *m == n).unwrap();
        let scene: Vec<(Vec<usize>, Vec<usize>)> = ["object", "goal"]
            .iter()
            .map(|thing| {
                (
                    ["x", "y", "z"]
                        .iter()
                        .map(|a| find(format!("{thing}.pos.{a}")))
                        .collect(),
                    (0..6).map(|k| find(format!("{thing}.rot6d.{k}"))).collect(),
                )
            })
            .collect();
        for (t, s) in ep.steps.iter_mut().enumerate() {
            let p = moved(&s.tcp_to_base, t);
            // the rigid motion that takes the old hand to the new one
            let shift = p.position - s.tcp_to_base.position;
            let turn = p.rotation * s.tcp_to_base.rotation.inverse();
            for (pos, rot) in &scene {
                for (&j, d) in pos.iter().zip(shift.iter()) {
                    s.task_obs[j] += d;
                }
                for col in rot.chunks_exact(3) {
                    let c = nalgebra::Vector3::new(
                        s.task_obs[col[0]],
                        s.task_obs[col[1]],
                        s.task_obs[col[2]],
                    );
                    let c = turn * c;
                    for (&j, v) in col.iter().zip(c.iter()) {
                        s.task_obs[j] = *v;
                    }
                }
            }
            for (i, &j) in pos.iter().enumerate() {
                s.task_obs[j] = p.position[i];
            }
            for (v, &j) in p.rotation_6d().iter().zip(&rot) {
                s.task_obs[j] = *v;
            }
            s.tcp_to_base = p;
        }
    }
}

/// One epoch of a 16-wide network on batches of 16: a trainer to inspect.
fn tiny_config() -> TrainConfig {
    TrainConfig {
        model: ModelConfig {
            hidden: vec![16],
            ..ModelConfig::default()
        },
        epochs: 1,
        batch_size: 16,
        ..TrainConfig::default()
    }
}

fn sample_episodes(dir: &str, n: usize) -> Vec<Episode> {
    let path = format!(
        "{}/../datasets-sample/{dir}/episodes.mcap",
        env!("CARGO_MANIFEST_DIR")
    );
    let mut eps = read_episodes(&path).unwrap();
    eps.truncate(n);
    eps
}

/// The planar shift moves every absolute horizontal position input (the
/// TCP's, the box's, the goal's) by one offset per axis and row, in metres
/// within the configured half-width, and nothing else: the TCP-relative
/// poses, heights and rotations keep their bits; a masked source's masked
/// inputs stay zero; and the Gaussian noise is the same bits with or
/// without the shift.
#[test]
fn the_planar_shift_moves_the_whole_scene_and_nothing_else() {
    let fr3 = sample_episodes("fr3-pnp-box", 4);
    let config = TrainConfig {
        shift_augment: 0.03,
        ..tiny_config()
    };
    let tr = Trainer::new(config, vec![Source::new("fr3", fr3)]).unwrap();
    let names = tr.layout.names(&tr.spec);
    let moved: Vec<&str> = tr
        .shift_columns
        .iter()
        .map(|&(c, ..)| names[c].as_str())
        .collect();
    for want in [
        "tcp_pos_x",
        "tcp_pos_y",
        "task/object.pos.x",
        "task/object.pos.y",
    ] {
        assert!(moved.contains(&want), "{want} not in {moved:?}");
    }
    assert!(
        moved
            .iter()
            .all(|n| !n.contains(".rel.") && !n.ends_with('z')),
        "{moved:?}"
    );
    let d = tr.layout.dim();
    let idx: Vec<(u32, u32)> = (0..50).map(|i| (i % 2, i)).collect();
    let base: Vec<f32> = (0..idx.len() * d)
        .map(|i| (i as f32 * 0.37).sin())
        .collect();
    let shifted_only = |shift: f32, std: f32| {
        let mut x = base.clone();
        InputNoise {
            std,
            shift,
            shift_columns: &tr.shift_columns,
            seed: 3,
            step: 5,
            masked_sources: &[false, true],
            masked_columns: &tr.layout.masked,
        }
        .apply(&mut x, d, &idx, 0);
        x
    };
    let x = shifted_only(0.03, 0.0);
    let std = &tr.obs_norm.std;
    let mut seen = [false; 2];
    for (r, (row, b)) in x.chunks_exact(d).zip(base.chunks_exact(d)).enumerate() {
        let masked_row = idx[r].0 == 1;
        let mut offset = [None::<f32>; 2];
        for c in 0..d {
            if masked_row && tr.layout.masked.contains(&c) {
                assert_eq!(row[c], 0.0, "row {r} {}", names[c]);
                continue;
            }
            match tr.shift_columns.iter().find(|s| s.0 == c) {
                Some(&(_, axis, _)) => {
                    let metres = (row[c] - b[c]) * std[c];
                    assert!(metres.abs() <= 0.03 + 1e-5, "{metres}");
                    let o = *offset[axis].get_or_insert(metres);
                    assert!(
                        (metres - o).abs() < 1e-5,
                        "{} moved {metres}, not {o}",
                        names[c]
                    );
                    seen[axis] |= metres.abs() > 1e-3;
                }
                None => assert_eq!(row[c].to_bits(), b[c].to_bits(), "{}", names[c]),
            }
        }
    }
    assert_eq!(seen, [true, true]);
    // The Gaussian noise draws the same numbers with the shift on or off.
    let both = shifted_only(0.03, 0.1);
    let noise = shifted_only(0.0, 0.1);
    for (c, name) in names.iter().enumerate() {
        if tr.shift_columns.iter().all(|s| s.0 != c) {
            let column = |v: &[f32]| {
                v.iter()
                    .skip(c)
                    .step_by(d)
                    .map(|f| f.to_bits())
                    .collect::<Vec<_>>()
            };
            assert_eq!(column(&both), column(&noise), "{name}");
        }
    }
}

/// Co-training FR3 (unmasked) with a masked UR5 source: every UR5
/// training sample's network input is what the policy computes for that
/// step with masking on, and that input is bit-identical when the step's
/// absolute TCP pose is moved, in `tcp_to_base` and in every
/// task-observation copy; no quantity enters the network twice.
#[test]
fn masked_source_inputs_carry_no_absolute_tcp_pose() {
    let fr3 = sample_episodes("fr3-pnp-box", 4);
    let ur5 = sample_episodes("ur5-pnp-box", 4);
    let config = TrainConfig {
        steps_per_epoch: Some(2),
        val_fraction: 0.25,
        ..tiny_config()
    };
    let mut tr = Trainer::new(
        config,
        vec![
            Source::new("fr3", fr3.clone()),
            Source::new("ur5", ur5.clone()).with_proprio_mask(true),
        ],
    )
    .unwrap();
    tr.train().unwrap();
    let mut policy = tr.policy();
    assert!(!policy.meta().mask_proprio, "FR3 is unmasked");
    policy.set_mask_proprio(true); // deployed on the masked embodiment
    let spec = policy.feature_spec().clone();
    let d = tr.layout.dim();
    let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    // the first UR5 training episode's samples, in order
    let val_ids = &tr.sources()[1].val_episode_ids;
    let ep = ur5
        .iter()
        .find(|e| !val_ids.contains(&e.meta.episode_id))
        .unwrap();
    let mut moved_ep = ep.clone();
    perturb_tcp(std::slice::from_mut(&mut moved_ep));
    let mut x = vec![0.0f32; d];
    let mut x_moved = vec![0.0f32; d];
    for t in 0..ep.steps.len() - 1 {
        let raw = spec.observation(&ep.steps[t]).unwrap().features;
        let raw_moved = spec.observation(&moved_ep.steps[t]).unwrap().features;
        assert_ne!(raw, raw_moved);
        policy.network_input(&raw, &mut x).unwrap();
        policy.network_input(&raw_moved, &mut x_moved).unwrap();
        assert_eq!(bits(&x), bits(&x_moved), "step {t}");
        assert_eq!(
            bits(&x),
            bits(&tr.train[1].obs[t * d..(t + 1) * d]),
            "step {t}"
        );
    }
    // without masking the pose does reach the network
    policy.set_mask_proprio(false);
    let raw = spec.observation(&ep.steps[0]).unwrap().features;
    let raw_moved = spec.observation(&moved_ep.steps[0]).unwrap().features;
    policy.network_input(&raw, &mut x).unwrap();
    policy.network_input(&raw_moved, &mut x_moved).unwrap();
    assert_ne!(bits(&x), bits(&x_moved));
    // one copy of each quantity, no constant one
    let names = tr.layout.names(&tr.spec);
    let mut seen = std::collections::HashSet::new();
    assert!(names.iter().all(|n| seen.insert(n.clone())), "{names:?}");
    for n in &names {
        assert!(
            !n.starts_with("task/tcp.pos.") && !n.starts_with("task/tcp.rot6d."),
            "{n} repeats the fixed TCP pose"
        );
        assert!(n != "task/gripper.width", "{n} repeats gripper_width");
        assert!(!n.starts_with("task/task."), "{n}: one task, a constant id");
    }
    let dropped: Vec<&str> = tr.layout.dropped.iter().map(|f| f.name.as_str()).collect();
    for n in ["task/tcp.pos.x", "task/tcp.rot6d.5", "task/task.pnp-box"] {
        assert!(dropped.contains(&n), "{n} not dropped: {dropped:?}");
    }
    let masked: Vec<&str> = tr
        .layout
        .masked
        .iter()
        .map(|&p| names[p].as_str())
        .collect();
    // the absolute TCP pose, and the absolute object and goal poses
    // that give it with their TCP-relative counterparts (the goal's
    // roll and pitch entries are constant on this task and left out)
    assert_eq!(
        &masked[..9],
        &crate::features::FIXED_FEATURE_NAMES[crate::features::PROPRIO_RANGE]
    );
    for n in &masked[9..] {
        let entry = n.strip_prefix("task/").unwrap_or(n);
        assert!(
            ["object.pos.", "object.rot6d.", "goal.pos.", "goal.rot6d."]
                .iter()
                .any(|p| entry.starts_with(p)),
            "{n} masked"
        );
    }
    for n in [
        "task/object.pos.x",
        "task/object.rot6d.0",
        "task/goal.pos.y",
    ] {
        assert!(masked.contains(&n), "{n} not masked: {masked:?}");
    }
    assert!(!masked.iter().any(|n| n.contains(".rel.")), "{masked:?}");
}
