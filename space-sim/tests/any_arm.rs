//! `AnyArm` / `AnyTaskEnv`: one scenario on both robots through the enum,
//! and the same numbers as the concrete arm types, bit for bit.

use rand::SeedableRng;
use space_core::calib::{CalibParams, ValidCalibParams};
use space_core::exec::{ExecParams, Execution, Executor};
use space_core::{AdapterParams, Arm};
use space_sim::robots::ArmSpec;
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::rollout::{rollout, RolloutOptions, RolloutOutcome};
use space_sim::tasks::{Task, TaskEnv, TaskKind};
use space_sim::{AnyArm, AnyTaskEnv, RobotKind};

fn small_calib() -> ValidCalibParams {
    CalibParams {
        trajectories: 3,
        steps: 20,
        ..Default::default()
    }
    .check()
    .unwrap()
}

/// Calibrate, then replay a recorded teleop episode by Δp + adapter: the
/// mean tracking error (mm) and the fitted diag(W0).
fn calibrate_and_replay<A: Arm>(
    arm: &mut A,
    reset: &mut dyn FnMut(&mut A) -> space_sim::Result<()>,
) -> (f64, Vec<f64>) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let (mut adapter, _) = space_sim::replay::calibrate(
        arm,
        &small_calib(),
        AdapterParams::default().check().unwrap(),
        &mut rng,
        |a, _| reset(a).map_err(|e| space_core::Error::arm_fault("the reset to home", e)),
    )
    .unwrap();
    reset(arm).unwrap();
    let wps = space_sim::replay::random_waypoints(3, 0.05, &mut rng);
    let ep = space_sim::replay::record_teleop(arm, &wps, &Default::default(), Default::default())
        .unwrap();
    reset(arm).unwrap();
    let err = space_sim::replay::replay_deltas(arm, &ep, &mut adapter).unwrap();
    let w0: Vec<f64> = adapter.w0().diagonal().iter().copied().collect();
    (err.mean_pos_mm, w0)
}

#[test]
fn any_arm_runs_the_calibration_and_a_replay_on_both_robots_like_the_concrete_arms() {
    let spec = ArmSpec::default().with_seed(3);
    for kind in RobotKind::ALL {
        let mut any = AnyArm::new(kind, &spec).unwrap();
        assert_eq!(any.kind(), kind);
        assert_eq!(any.home().len(), kind.joints());
        let via_enum = calibrate_and_replay(&mut any, &mut |a| a.reset_home());
        let direct = match kind {
            RobotKind::Fr3 => {
                let mut arm = space_sim::robots::fr3(&spec).unwrap();
                let home = arm.home();
                calibrate_and_replay(&mut arm, &mut |a| a.reset(&home))
            }
            RobotKind::Ur5 => {
                let mut arm = space_sim::robots::ur5(&spec).unwrap();
                let home = arm.home();
                calibrate_and_replay(&mut arm, &mut |a| a.reset(&home))
            }
        };
        assert_eq!(via_enum.0.to_bits(), direct.0.to_bits(), "{kind}");
        assert_eq!(via_enum.1, direct.1, "{kind}");
        assert!(
            via_enum.0.is_finite() && via_enum.0 < 50.0,
            "{kind}: {via_enum:?}"
        );
        // The adapter's diagonal is near 1/α > 0 on both robots.
        assert!(
            via_enum.1.iter().all(|&w| w > 0.2 && w < 5.0),
            "{kind}: {via_enum:?}"
        );
    }
}

fn expert_rollout<E: space_sim::tasks::Embodiment>(env: &mut TaskEnv<E>) -> RolloutOutcome {
    let exec_params = ExecParams {
        execute: 1,
        ..Default::default()
    };
    let mut exec = Executor::new(Execution::Command, exec_params, 1).unwrap();
    let mut expert = Expert::new(TaskKind::PnpBox, ExpertParams::default());
    let layout = env.task().eval_layout(1, 9);
    rollout(
        env,
        &mut exec,
        &mut expert,
        layout,
        RolloutOptions::default(),
    )
    .unwrap()
}

#[test]
fn any_task_env_rolls_the_expert_out_on_both_robots_like_the_concrete_envs() {
    let spec = ArmSpec::default();
    for kind in RobotKind::ALL {
        let task = Task::of(TaskKind::PnpBox);
        let mut env = AnyTaskEnv::on(kind, task.clone(), &spec).unwrap();
        assert_eq!(env.robot(), kind);
        // Calibration in the task's scene, then the faults switch (empty plan).
        env.reset_eval(0, 1).unwrap();
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(2);
        let (adapter, data) = env
            .calibrate(
                &small_calib(),
                AdapterParams::default().check().unwrap(),
                &mut rng,
            )
            .unwrap();
        assert_eq!(data.trajectories.len(), 3);
        assert!(adapter.w0()[(0, 0)] > 0.2);
        env.set_faults(Default::default()).unwrap();
        let via_enum = expert_rollout(&mut env);
        let direct = match kind {
            RobotKind::Fr3 => expert_rollout(&mut TaskEnv::fr3(task, &spec).unwrap()),
            RobotKind::Ur5 => expert_rollout(&mut TaskEnv::ur5(task, &spec).unwrap()),
        };
        assert!(via_enum.success, "{kind}: {via_enum:?}");
        assert_eq!(via_enum.ticks, direct.ticks, "{kind}");
        assert_eq!(
            via_enum.completion_time_s.map(f64::to_bits),
            direct.completion_time_s.map(f64::to_bits),
            "{kind}"
        );
    }
}
