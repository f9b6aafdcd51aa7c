//! Faults in a rollout (sensor dropout, a latency spike, a torque-limit hit,
//! an object slipping from the grasp): each is injected where it would
//! happen on a robot, logged, and leaves the adapter finite; the rollout
//! recovers or ends with a reason, and an evaluation sweep carries on and
//! records what happened to every run.

use nalgebra::SVector;
use space_core::exec::{ExecParams, Execution, Executor};
use space_core::{Action, ActionAdapter, ActionTarget, AdapterParams, Arm, Mat6, Policy, Vec6};
use space_sim::arm::FR3_HOME;
use space_sim::faults::{FaultKind, FaultPlan, LatencySpike, TorqueLimit, Window};
use space_sim::plant::JointPlant;
use space_sim::robots::{self, ArmSpec};
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::rollout::{evaluate, RolloutEnd, RolloutOptions, RolloutOutcome};
use space_sim::tasks::{Embodiment, Task, TaskEnv, TaskKind, TaskObs};

/// The scripted expert read as a Δp policy: its per-tick command taken as
/// the motion to achieve (the adapter turns it into a command).
struct DeltaExpert(Expert);

impl Policy<TaskObs> for DeltaExpert {
    fn horizon(&self) -> usize {
        1
    }
    fn target(&self) -> ActionTarget {
        ActionTarget::StateDelta
    }
    fn act(&mut self, obs: &TaskObs, chunk: &mut [Action]) -> space_core::Result<()> {
        Policy::act(&mut self.0, obs, chunk)
    }
}

fn adapter_exec() -> Executor {
    let p = ExecParams {
        execute: 1,
        ..Default::default()
    };
    // Start from the identity map: the online update has to do the work,
    // under faults.
    let ad = ActionAdapter::new(
        Mat6::identity(),
        Vec6::zeros(),
        AdapterParams::default().check().unwrap(),
    );
    Executor::new(Execution::Adapter(ad), p, 1).unwrap()
}

fn window(start_s: f64, duration_s: f64) -> Window {
    Window {
        start_s,
        duration_s,
    }
}

fn kinds(o: &RolloutOutcome) -> Vec<FaultKind> {
    o.faults.iter().map(|e| e.kind).collect()
}

#[test]
fn a_sweep_under_every_fault_keeps_the_adapter_finite_and_records_each_run() {
    let task = Task::of(TaskKind::PnpBox);
    let mut env = TaskEnv::fr3(task, &ArmSpec::default()).unwrap();
    env.embodiment_mut()
        .set_faults(FaultPlan::standard())
        .unwrap();
    let run = |env: &mut TaskEnv<_>| {
        let mut exec = adapter_exec();
        let mut policy = DeltaExpert(Expert::new(TaskKind::PnpBox, ExpertParams::default()));
        let mut out = Vec::new();
        for i in 0..3 {
            policy.0.reset();
            out.extend(
                evaluate(
                    env,
                    &mut exec,
                    &mut policy,
                    i..i + 1,
                    11,
                    RolloutOptions::default(),
                )
                .unwrap(),
            );
            let a = exec.adapter().unwrap();
            assert!(
                a.w().iter().chain(a.b().iter()).all(|v| v.is_finite()),
                "the adapter went non-finite"
            );
        }
        out
    };
    let a = run(&mut env);
    assert_eq!(a.len(), 3, "the sweep ran every rollout");
    for o in &a {
        let k = kinds(o);
        for want in [
            FaultKind::SensorDropout,
            FaultKind::LatencySpike,
            FaultKind::TorqueLimit,
        ] {
            assert!(
                k.contains(&want) || o.ticks as f64 / 15.0 < 3.0,
                "{want:?} missing from {k:?}"
            );
        }
        assert!(o.stale_ticks > 0, "dropouts make stale ticks: {o:?}");
        match &o.end {
            RolloutEnd::Success | RolloutEnd::TimeLimit => {}
            RolloutEnd::Fault { reason } => assert!(!reason.is_empty()),
        }
        // Times in the log are in the episode's clock and in order.
        assert!(o.faults.windows(2).all(|w| w[0].time_s <= w[1].time_s));
    }
    // Under the standard mix the adapter still gets the box somewhere: at
    // least one rollout grasped (and so slipped) it.
    assert!(
        a.iter().any(|o| kinds(o).contains(&FaultKind::GraspSlip)),
        "{:?}",
        a.iter().map(kinds).collect::<Vec<_>>()
    );
    // The outcome serialises with its faults, so a results file records them.
    let json = serde_json::to_string(&a[0]).unwrap();
    assert!(json.contains("\"sensor_dropout\""), "{json}");
    // Same seeds, same faults, same bits.
    let b = run(&mut env);
    for (x, y) in a.iter().zip(&b) {
        assert_eq!(x.ticks, y.ticks);
        assert_eq!(x.faults, y.faults);
        assert_eq!(
            x.tracking_error_mm.map(f64::to_bits),
            y.tracking_error_mm.map(f64::to_bits)
        );
    }
}

#[test]
fn a_missing_reading_repeats_the_last_pose_and_time_stamp() {
    let mut arm = robots::fr3(&ArmSpec::default()).unwrap();
    arm.set_faults(FaultPlan {
        dropout: Some(window(0.3, 0.2)),
        ..Default::default()
    })
    .unwrap();
    arm.reset(&SVector::from(FR3_HOME)).unwrap();
    let u = Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
    let ticks: Vec<_> = (0..12).map(|_| arm.step(&u, 0.0).unwrap()).collect();
    // Ticks start at k / 15 s: ticks 5, 6, 7 (0.33–0.47 s) start in the window.
    for k in 1..12 {
        let (prev, now) = (&ticks[k - 1], &ticks[k]);
        let stale = (5..=7).contains(&k);
        assert_eq!(now.timestamp_ns == prev.timestamp_ns, stale, "tick {k}");
        assert_eq!(now.tcp_to_base == prev.tcp_to_base, stale, "tick {k}");
    }
    let dropped: Vec<u64> = arm.fault_events().iter().map(|e| e.tick).collect();
    assert_eq!(dropped, vec![5, 6, 7]);
    // The arm kept moving underneath: the first reading after the gap jumps.
    let jump = (ticks[8].tcp_to_base.position - ticks[7].tcp_to_base.position).norm();
    let normal = (ticks[3].tcp_to_base.position - ticks[2].tcp_to_base.position).norm();
    assert!(jump > 2.0 * normal, "{jump} vs {normal}");
}

#[test]
fn a_latency_spike_stamps_readings_with_their_sample_time() {
    let mut arm = robots::fr3(&ArmSpec::default()).unwrap();
    arm.set_faults(FaultPlan {
        latency_spike: Some(LatencySpike {
            window: window(0.5, 0.4),
            extra_s: 0.1,
        }),
        ..Default::default()
    })
    .unwrap();
    arm.reset(&SVector::from(FR3_HOME)).unwrap();
    let u = Vec6::new(0.005, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut exec = adapter_exec();
    let mut policy =
        space_core::linear_arm::ConstantPolicy::new(u, 0.0, 1, ActionTarget::StateDelta);
    let mut fresh = Vec::new();
    for _ in 0..20 {
        let r = exec.tick(&mut arm, &mut policy).unwrap();
        let lag_ns = (arm.plant().time() * 1e9) as i64 - r.arm.timestamp_ns as i64;
        fresh.push((r.fresh, lag_ns));
    }
    // In the spike (ticks 8–13 start in [0.5, 0.9) s) readings lag 100 ms.
    for (k, &(_, lag)) in fresh.iter().enumerate() {
        let want = if (8..=13).contains(&k) { 100e6 } else { 0.0 };
        assert!((lag as f64 - want).abs() < 1.5e6, "tick {k}: lag {lag} ns");
    }
    // The tick the spike starts (time stamps go back) and the tick it ends
    // (a gap of 1.5 periods or more) teach the adapter nothing.
    let stale: Vec<usize> = (0..20).filter(|&k| !fresh[k].0).collect();
    assert_eq!(stale, vec![8, 14], "{fresh:?}");
    let a = exec.adapter().unwrap();
    assert!(a.w().iter().all(|v| v.is_finite()));
}

#[test]
fn a_torque_limit_hit_sags_the_arm_and_it_recovers_after() {
    let mut arm = robots::fr3(&ArmSpec::default()).unwrap();
    arm.set_faults(FaultPlan {
        torque_limit: Some(TorqueLimit {
            window: window(0.4, 0.3),
            scale: 0.05,
        }),
        ..Default::default()
    })
    .unwrap();
    arm.reset(&SVector::from(FR3_HOME)).unwrap();
    let start = arm.true_tcp().position;
    let mut sag: f64 = 0.0;
    let mut late = Vec::new();
    for k in 0..45 {
        arm.step(&Vec6::zeros(), 0.0).unwrap();
        sag = sag.max(start.z - arm.true_tcp().position.z);
        if k >= 37 {
            late.push(arm.true_tcp().position);
        }
    }
    let kinds: Vec<FaultKind> = arm.fault_events().iter().map(|e| e.kind).collect();
    assert_eq!(kinds[0], FaultKind::TorqueLimit);
    assert!(kinds[1..].iter().all(|k| *k == FaultKind::TorqueSaturated));
    assert!(kinds.len() >= 3, "{kinds:?}");
    assert!(
        sag > 0.01,
        "the arm should sag with 5 % of its torque: {sag} m"
    );
    // With its torque back the controller holds the arm still again (at the
    // pose it measures: a zero delta command asks for no motion, not for a
    // return to where it was).
    let drift = (late[late.len() - 1] - late[0]).norm();
    assert!(drift < 0.002, "still moving {drift} m in the last 0.5 s");
}

#[test]
fn a_slipping_object_falls_and_cannot_be_regrasped_until_the_gripper_opens() {
    let task = Task::of(TaskKind::PnpBox);
    let mut env = TaskEnv::fr3(task, &ArmSpec::default()).unwrap();
    env.embodiment_mut()
        .set_faults(FaultPlan {
            grasp_slip_after_s: Some(0.3),
            ..Default::default()
        })
        .unwrap();
    let p = ExecParams {
        execute: 1,
        ..Default::default()
    };
    let mut exec = Executor::new(Execution::Command, p, 1).unwrap();
    let mut expert = Expert::new(TaskKind::PnpBox, ExpertParams::default());
    let o = evaluate(
        &mut env,
        &mut exec,
        &mut expert,
        0..1,
        3,
        RolloutOptions::default(),
    )
    .unwrap()
    .remove(0);
    let slip = o
        .faults
        .iter()
        .find(|e| e.kind == FaultKind::GraspSlip)
        .unwrap_or_else(|| panic!("no slip in {:?}", o.faults));
    assert!(slip.time_s > 0.3);
    // The rollout ran on to its end (a success only if the expert picked
    // the box up again after opening).
    assert!(
        matches!(o.end, RolloutEnd::Success | RolloutEnd::TimeLimit),
        "{o:?}"
    );
    // The box is not held at the end unless it was re-grasped after opening.
    let scene = env.embodiment().scene();
    let held = scene.grasped_object().is_some();
    assert!(
        !held || scene.grasp_count() >= 2,
        "held without a new grasp"
    );
}
