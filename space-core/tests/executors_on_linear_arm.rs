//! The executors of Algorithm 1 against a scripted linear arm `Δp = A u + c`
//! with known `A` and `c`: the calibration fit recovers `W ≈ A⁻¹`, and the
//! adapter executor reaches targets that the command and raw executors miss.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use space_core::calib::{run_calibration, CalibParams};
use space_core::exec::{ExecMode, ExecParams, Execution, Executor};
use space_core::linear_arm::{GoalPolicy, LinearArm};
use space_core::{ActionAdapter, ActionTarget, AdapterParams, Arm, Mat6, Pose, UpdateRule, Vec6};

/// An under-reaching, coupled arm with a payload sag in z: roughly the
/// DROID-style FR3's α ≈ 0.5 with cross-talk.
fn plant() -> (Mat6, Vec6) {
    let mut a = Mat6::identity() * 0.55;
    a[(0, 1)] = 0.05;
    a[(1, 0)] = -0.04;
    a[(2, 2)] = 0.5;
    a[(3, 4)] = 0.03;
    a[(5, 5)] = 0.6;
    let c = Vec6::new(0.0, 0.0, -0.0015, 0.0, 0.0, 0.0);
    (a, c)
}

fn calibrated(a: Mat6, c: Vec6, update: UpdateRule) -> ActionAdapter {
    let mut arm = LinearArm::new(a, c);
    let params = CalibParams::default().check().unwrap();
    let mut rng = ChaCha8Rng::seed_from_u64(0);
    let data = run_calibration(&mut arm, &params, 0.0, &mut rng, |arm, _| {
        arm.set_pose(LinearArm::home());
        Ok(())
    })
    .unwrap();
    assert_eq!(data.deltas.len(), 500);
    let p = AdapterParams {
        update,
        ..Default::default()
    }
    .check()
    .unwrap();
    ActionAdapter::calibrate(data.pairs(), p).unwrap().0
}

#[test]
fn calibration_fit_recovers_the_inverse_map() {
    let (a, c) = plant();
    let ad = calibrated(a, c, UpdateRule::Frozen);
    let w_true = a.try_inverse().unwrap();
    let b_true = -(w_true * c);
    // Noise-free linear plant: exact up to round-off.
    assert!(
        (ad.w() - w_true).abs().max() < 1e-8,
        "{}",
        (ad.w() - w_true).abs().max()
    );
    assert!((ad.b() - b_true).abs().max() < 1e-10);
}

/// Drive to a goal 12 cm away and 0.2 rad about z with each executor for a
/// fixed time budget; return the final position error (m).
fn final_error(execution: Execution) -> f64 {
    let (a, c) = plant();
    let mut arm = LinearArm::new(a, c);
    let start = arm.tcp_to_base();
    let goal = start.apply_delta(&space_core::CartesianDelta::new(
        nalgebra::Vector3::new(0.08, -0.06, 0.06),
        nalgebra::Vector3::new(0.0, 0.0, 0.2),
    ));
    let target = if execution.mode() == ExecMode::Command {
        ActionTarget::Command
    } else {
        ActionTarget::StateDelta
    };
    // The policy plans in per-step deltas of at most 8 mm; it re-plans from
    // its observation every 4 ticks, so all executors close the loop, but only
    // within the tick budget (a time limit, as the tasks have).
    let mut policy = GoalPolicy {
        goal,
        max_step: [0.008, 0.02],
        horizon: 16,
        target,
    };
    let mut ex = Executor::new(execution, ExecParams::default(), 16).unwrap();
    for _ in 0..20 {
        ex.tick(&mut arm, &mut policy).unwrap();
    }
    let p: Pose = arm.tcp_to_base();
    (p.position - goal.position).norm()
}

#[test]
fn adapter_executor_reaches_targets_the_others_miss() {
    let (a, c) = plant();
    let ad = calibrated(a, c, UpdateRule::Lms { mu: 0.2 });
    let e_adapter = final_error(Execution::Adapter(ad));
    let e_raw = final_error(Execution::Raw);
    let e_cmd = final_error(Execution::Command);
    let e_acc = final_error(Execution::Accumulate);
    eprintln!(
        "final error (mm): adapter {:.3}, raw {:.3}, command {:.3}, accumulate {:.3}",
        e_adapter * 1e3,
        e_raw * 1e3,
        e_cmd * 1e3,
        e_acc * 1e3
    );
    // 20 ticks × 8 mm = 16 cm of budget for a 11.7 cm move: enough at α = 1,
    // not at α ≈ 0.55 with a sag.
    assert!(e_adapter < 1e-3, "adapter {e_adapter}");
    assert!(e_raw > 10.0 * e_adapter.max(1e-4), "raw {e_raw}");
    assert!(e_cmd > 10.0 * e_adapter.max(1e-4), "command {e_cmd}");
    assert!(e_acc < e_raw, "accumulate {e_acc} raw {e_raw}");
}

#[test]
fn online_update_absorbs_a_payload_change() {
    // Calibrate without payload, then deploy with a 3 mm/tick sag: the
    // frozen adapter drifts, LMS learns the bias (b_z rises).
    let (a, _) = plant();
    let ad_lms = calibrated(a, Vec6::zeros(), UpdateRule::Lms { mu: 0.2 });
    let ad_frozen = calibrated(a, Vec6::zeros(), UpdateRule::Frozen);
    let sag = Vec6::new(0.0, 0.0, -0.003, 0.0, 0.0, 0.0);
    let run = |ad: ActionAdapter| {
        let mut arm = LinearArm::new(a, sag);
        let goal = arm
            .tcp_to_base()
            .apply_delta(&space_core::CartesianDelta::new(
                nalgebra::Vector3::new(0.05, 0.0, 0.0),
                nalgebra::Vector3::zeros(),
            ));
        let mut policy = GoalPolicy {
            goal,
            max_step: [0.008, 0.02],
            horizon: 16,
            target: ActionTarget::StateDelta,
        };
        let mut ex = Executor::new(Execution::Adapter(ad), ExecParams::default(), 16).unwrap();
        // Mean |z error| over the last 10 of 30 ticks (after the transient).
        let mut late_dev_z = 0.0;
        for t in 0..30 {
            let r = ex.tick(&mut arm, &mut policy).unwrap();
            if t >= 20 {
                late_dev_z += (r.arm.tcp_to_base.position.z - goal.position.z).abs() / 10.0;
            }
        }
        (late_dev_z, ex.adapter().unwrap().b()[2])
    };
    let (dev_lms, bz_lms) = run(ad_lms);
    let (dev_frozen, bz_frozen) = run(ad_frozen);
    eprintln!(
        "late mean |z error| mm: lms {:.2}, frozen {:.2}; b_z lms {bz_lms:.4}",
        dev_lms * 1e3,
        dev_frozen * 1e3
    );
    assert!(
        bz_lms > bz_frozen + 0.003,
        "b_z should rise: {bz_lms} vs {bz_frozen}"
    );
    assert!(
        dev_lms < 0.25 * dev_frozen,
        "lms {dev_lms} frozen {dev_frozen}"
    );
}
