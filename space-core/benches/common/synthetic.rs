//! The synthetic dataset of the MCAP read benchmarks, shared by
//! `benches/mcap_read.rs` and `examples/read_throughput.rs` (included with
//! `#[path]`), so both time the very same episodes: 100 episodes × 300 steps,
//! 7 joint positions, 20 task observations, a command per step, seed 42.

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use space_core::dataset::{ControllerInfo, Episode, EpisodeMeta, SourceKind, Step};
use space_core::{Pose, RotationConvention, Vec6};

/// Episodes in the dataset.
pub(crate) const EPISODES: u64 = 100;
/// Steps per episode.
pub(crate) const STEPS: usize = 300;
const JOINTS: usize = 7;
const TASK_OBS: usize = 20;

/// The synthetic episodes (deterministic).
pub(crate) fn episodes() -> Vec<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(42);
    (0..EPISODES)
        .map(|id| {
            let meta = EpisodeMeta {
                episode_id: id,
                robot: "fr3".into(),
                hardware_unit: "unit-1".into(),
                controller: ControllerInfo {
                    name: "droid_joint_impedance".into(),
                    gains: [("kq", 400.0), ("kqd", 40.0)]
                        .into_iter()
                        .map(|(k, g)| (k.to_string(), vec![g; JOINTS]))
                        .collect(),
                },
                control_rate_hz: 15.0,
                task: "pnp-box".into(),
                instruction: "put the box on the shelf".into(),
                seed: id,
                source: SourceKind::Robot,
                rotation_convention: RotationConvention::RotationVector,
                task_obs_names: (0..TASK_OBS).map(|i| format!("obs_{i}")).collect(),
                joint_names: (1..=JOINTS).map(|i| format!("fr3_joint{i}")).collect(),
                success: Some(id % 2 == 0),
                extra: Default::default(),
            };
            let steps = (0..STEPS)
                .map(|i| Step {
                    timestamp_ns: i as u64 * 66_666_667,
                    tcp_to_base: Pose::new(
                        Vector3::from_fn(|_, _| rng.random_range(-0.5..0.5)),
                        UnitQuaternion::from_euler_angles(
                            rng.random_range(-3.0..3.0),
                            rng.random_range(-1.5..1.5),
                            rng.random_range(-3.0..3.0),
                        ),
                    ),
                    gripper_width: rng.random_range(0.0..0.08),
                    gripper_target: (i % 2) as f64,
                    command: Some(Vec6::from_fn(|_, _| rng.random_range(-0.05..0.05))),
                    joint_positions: (0..JOINTS).map(|_| rng.random_range(-2.8..2.8)).collect(),
                    task_obs: (0..TASK_OBS).map(|_| rng.random_range(-1.0..1.0)).collect(),
                })
                .collect();
            Episode::new(meta, steps)
        })
        .collect()
}
