//! Record rollouts of a compliant arm to MCAP, read them back, relabel the
//! poses into state deltas and refit the adapter from the recorded
//! (delta, executed command) pairs: the refit matches the arm's true inverse,
//! so a dataset written by one program calibrates a robot in another.
#![forbid(unsafe_code)]

use nalgebra::Vector3;
use rand::{Rng, SeedableRng};
use space_core::calib::{CalibParams, CalibrationMotion};
use space_core::dataset::{read_episodes, write_episodes, Episode, EpisodeMeta, Step};
use space_core::linear_arm::LinearArm;
use space_core::{relabel, Arm, CartesianDelta, LeastSquares, Mat6, RotationConvention, Vec6};

#[test]
fn recorded_episodes_refit_the_adapter() -> anyhow::Result<()> {
    let mut a = Mat6::identity() * 0.45;
    a[(0, 2)] = 0.03;
    let c = Vec6::new(0.0, 0.0, -0.001, 0.0, 0.0, 0.0);
    let mut arm = LinearArm::new(a, c);
    let params = CalibParams::default().check()?;
    let mut rng = rand::rngs::StdRng::seed_from_u64(3);
    let mut episodes = Vec::new();
    for (id, conv) in [
        RotationConvention::RotationVector,
        RotationConvention::EulerXyz,
    ]
    .into_iter()
    .cycle()
    .take(6)
    .enumerate()
    {
        arm.set_pose(LinearArm::home().apply_delta(&CartesianDelta::new(
            Vector3::from_fn(|_, _| rng.random_range(-0.05..0.05)),
            Vector3::zeros(),
        )));
        let mut motion = CalibrationMotion::new(&params, arm.tcp_to_base(), &mut rng);
        let mut steps = Vec::new();
        for k in 0..50u64 {
            let pose = arm.tcp_to_base();
            let u = motion.next_command(&pose, &mut rng);
            let tick = arm.step(&u, 0.0)?;
            // Commands are recorded in the episode's rotation convention.
            let cmd =
                CartesianDelta::from_vector(&tick.executed, RotationConvention::RotationVector)
                    .to_vector(conv);
            steps.push(Step {
                timestamp_ns: k * 66_666_667,
                tcp_to_base: pose,
                gripper_width: tick.gripper_width,
                gripper_target: 0.0,
                command: Some(cmd),
                joint_positions: vec![],
                task_obs: vec![],
            });
        }
        let meta = EpisodeMeta {
            episode_id: id as u64,
            robot: "linear_arm".into(),
            rotation_convention: conv,
            control_rate_hz: 15.0,
            ..Default::default()
        };
        episodes.push(Episode::new(meta, steps));
    }
    let dir = tempfile::tempdir()?;
    let path = dir.path().join("calib.mcap");
    write_episodes(&path, &episodes)?;

    let back = read_episodes(&path)?;
    assert_eq!(back, episodes);
    let mut ls = LeastSquares::new();
    for ep in &back {
        let poses: Vec<_> = ep.poses().copied().collect();
        let deltas = relabel::state_deltas(&poses);
        let conv = ep.meta.rotation_convention;
        // delta t pairs with command t (the last step has no successor)
        for (d, s) in deltas.iter().zip(&ep.steps) {
            let u = CartesianDelta::from_vector(s.command.as_ref().unwrap(), conv).to_rotvec6();
            ls.push(&d.to_rotvec6(), &u);
        }
    }
    assert_eq!(ls.len(), 6 * 49);
    let fit = ls.fit(0.0)?;
    let w_true = a.try_inverse().unwrap();
    assert!(
        (fit.w - w_true).abs().max() < 1e-7,
        "{}",
        (fit.w - w_true).abs().max()
    );
    assert!((fit.b + w_true * c).abs().max() < 1e-9);
    Ok(())
}
