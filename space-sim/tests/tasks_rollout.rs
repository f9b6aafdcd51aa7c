//! Policy rollouts on a task through `space-core`'s executor: the scripted
//! expert succeeds as a (command, horizon-1) policy, a faulty policy ends
//! the rollout with a reason instead of an error, an idle one runs into the
//! time limit, and evaluations are deterministic.

use space_core::exec::{ExecParams, Execution, Executor};
use space_core::linear_arm::ConstantPolicy;
use space_core::{ActionTarget, Vec6};
use space_sim::robots::ArmSpec;
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::rollout::{
    evaluate, rollout, rollout_watched, RolloutEnd, RolloutOptions, SceneFrame, SceneTrace,
    SuccessRate,
};
use space_sim::tasks::{Task, TaskEnv, TaskKind};

fn command_exec(h: usize) -> Executor {
    let p = ExecParams {
        execute: 1,
        ..Default::default()
    };
    Executor::new(Execution::Command, p, h).unwrap()
}

#[test]
fn the_expert_succeeds_as_a_policy_and_evaluations_repeat_bit_for_bit() {
    let task = Task::of(TaskKind::PnpBox);
    let mut env = TaskEnv::fr3(task, &ArmSpec::default()).unwrap();
    let mut expert = Expert::new(TaskKind::PnpBox, ExpertParams::default());
    let mut exec = command_exec(1);
    let run = |env: &mut _, exec: &mut _, expert: &mut Expert| {
        expert.reset();
        let mut out = Vec::new();
        for i in 0..2 {
            expert.reset();
            out.extend(
                evaluate(env, exec, expert, i..i + 1, 7, RolloutOptions::default()).unwrap(),
            );
        }
        out
    };
    let a = run(&mut env, &mut exec, &mut expert);
    let b = run(&mut env, &mut exec, &mut expert);
    for (o, p) in a.iter().zip(&b) {
        assert!(o.success, "{o:?}");
        assert_eq!(o.end, RolloutEnd::Success);
        let t = o.completion_time_s.unwrap();
        assert!(t > 1.0 && t <= TaskKind::PnpBox.time_limit_s(), "{t}");
        assert_eq!(
            o.ticks as f64 / 15.0,
            t,
            "the rollout stops at the first success"
        );
        assert_eq!(t.to_bits(), p.completion_time_s.unwrap().to_bits());
        assert_eq!(o.seed, p.seed);
    }
    assert_eq!(a[0].layout, Some(0));
    assert_eq!(a[1].layout, Some(1));
    assert_eq!(SuccessRate::of(&a).successes, 2);
}

#[test]
fn a_faulty_policy_ends_the_rollout_with_a_reason_and_an_idle_one_times_out() {
    let task = Task::of(TaskKind::PnpBox);
    let mut env = TaskEnv::fr3(task.clone(), &ArmSpec::default()).unwrap();
    let mut exec = command_exec(4);
    let mut nan = ConstantPolicy::new(Vec6::repeat(f64::NAN), 0.0, 4, ActionTarget::Command);
    let o = rollout(
        &mut env,
        &mut exec,
        &mut nan,
        task.eval_layout(0, 1),
        RolloutOptions::default(),
    )
    .unwrap();
    assert!(!o.success);
    match &o.end {
        RolloutEnd::Fault { reason } => assert!(reason.contains("non-finite"), "{reason}"),
        other => panic!("expected a fault, got {other:?}"),
    }
    assert_eq!(o.ticks, 0);
    // The same environment runs the next rollout normally.
    let mut idle = ConstantPolicy::new(Vec6::zeros(), 0.0, 4, ActionTarget::Command);
    let opts = RolloutOptions {
        trace: true,
        ..Default::default()
    };
    let o = rollout(&mut env, &mut exec, &mut idle, task.eval_layout(1, 2), opts).unwrap();
    assert_eq!(o.end, RolloutEnd::TimeLimit);
    assert_eq!(
        o.ticks,
        (TaskKind::PnpBox.time_limit_s() * 15.0).ceil() as u64
    );
    assert_eq!(o.gripper_trace.len() as u64, o.ticks);
    assert!(o.bias_trace.is_empty(), "no adapter, no bias trace");
}

/// The observation's last delta is the measured TCP motion of the last
/// tick, per tick (not per second), in the base frame: zero right after a
/// reset, then equal to the difference of two measured poses, at any rate.
#[test]
fn the_observed_last_delta_is_the_last_ticks_measured_motion() {
    use space_core::Arm;
    use space_sim::tasks::TaskObs;
    let task = Task::of(TaskKind::PnpBox);
    for rate_hz in [15.0, 30.0] {
        let mut spec = ArmSpec::default();
        spec.config.control_rate_hz = rate_hz;
        let mut env = TaskEnv::fr3(task.clone(), &spec).unwrap();
        assert_eq!(env.control_rate_hz(), rate_hz);
        env.reset_eval(3, 11).unwrap();
        assert!(
            env.obs().tcp_delta.norm() < 1e-12,
            "{}",
            env.obs().tcp_delta
        );
        let mut before = env.obs().tcp;
        for k in 0..6 {
            let cmd = Vec6::new(0.004, -0.002, 0.003, 0.0, 0.0, 0.01);
            env.step(&cmd, 0.0).unwrap();
            let obs = env.obs();
            let lin = obs.tcp.position - before.position;
            for i in 0..3 {
                assert_eq!(
                    obs.tcp_delta[i].to_bits(),
                    lin[i].to_bits(),
                    "tick {k} axis {i}"
                );
            }
            let ang = (obs.tcp.rotation * before.rotation.inverse()).scaled_axis();
            for i in 0..3 {
                assert!(
                    (obs.tcp_delta[3 + i] - ang[i]).abs() < 1e-12,
                    "tick {k} axis {i}"
                );
            }
            if k > 2 {
                // the arm is moving the commanded way (x forward, y back, z up),
                // millimetres per tick
                assert!(obs.tcp_delta[0] > 0.0 && obs.tcp_delta[1] < 0.0 && obs.tcp_delta[2] > 0.0);
                assert!(
                    obs.tcp_delta.fixed_rows::<3>(0).norm() < 0.01,
                    "{}",
                    obs.tcp_delta
                );
            }
            // the flat layout carries it under its names
            let flat = obs.to_vec();
            let ix = TaskObs::NAMES
                .iter()
                .position(|n| *n == "tcp.delta.lin.x")
                .unwrap();
            assert_eq!(flat[ix].to_bits(), obs.tcp_delta[0].to_bits());
            let back = TaskObs::from_slice(&flat).unwrap();
            assert_eq!(back.tcp_delta, obs.tcp_delta);
            before = obs.tcp;
        }
        // an older recording without the last-delta entries reads as zero
        let old = &env.obs().to_vec()[..TaskObs::DIM_WITHOUT_DELTA];
        assert_eq!(TaskObs::from_slice(old).unwrap().tcp_delta, Vec6::zeros());
    }
}

/// The scene trace only reads the state: a rollout with it is bit-for-bit
/// the rollout without it. It holds the reset and every tick, the TCP of
/// the path trace, every link (FR3: 7, near the base), the task's object
/// and the default table.
#[test]
fn the_scene_trace_follows_the_rollout_without_changing_it() {
    let task = Task::of(TaskKind::PnpBox);
    let mut env = TaskEnv::fr3(task.clone(), &ArmSpec::default()).unwrap();
    let mut expert = Expert::new(TaskKind::PnpBox, ExpertParams::default());
    let mut exec = command_exec(1);
    let mut run = |scene: bool| {
        expert.reset();
        let opts = RolloutOptions {
            trace: true,
            scene,
            ..Default::default()
        };
        rollout(
            &mut env,
            &mut exec,
            &mut expert,
            task.eval_layout(2, 5),
            opts,
        )
        .unwrap()
    };
    let plain = run(false);
    let mut seen = run(true);
    let trace = seen.scene_trace.take().expect("a scene trace");
    assert!(plain.scene_trace.is_none());
    assert_eq!(seen, plain, "recording the scene changes nothing");
    assert_eq!(trace.frames.len() as u64, seen.ticks + 1);
    assert_eq!(trace.frames[0].elapsed_s, 0.0);
    let table = trace.table.as_ref().expect("the task's table");
    assert_eq!(table.top_height, 0.0);
    assert_eq!(trace.object_sizes_m.len(), 1);
    assert!(trace.object_sizes_m[0].is_some());
    assert_eq!(trace.fixture_sizes_m.len(), task.scene().fixtures.len());
    for (k, f) in trace.frames.iter().enumerate() {
        assert!((f.elapsed_s - k as f64 / 15.0).abs() < 1e-12);
        assert_eq!(f.link_poses.len(), 7);
        for p in &f.link_poses {
            assert!(p.position.norm() < 1.5, "{p:?}");
        }
        assert_eq!(f.objects.len(), 1);
        assert_eq!(f.fixtures.len(), trace.fixture_sizes_m.len());
        if k > 0 {
            let path = &seen.path_trace[k - 1];
            for i in 0..3 {
                assert_eq!(f.tcp.position[i].to_bits(), path[i].to_bits());
                assert_eq!(f.objects[0].position[i].to_bits(), path[3 + i].to_bits());
            }
        }
    }
    // The TCP lies a hand's length past the last link.
    let last = trace.frames.last().unwrap();
    let d = (last.tcp.position - last.link_poses[6].position).norm();
    assert!(d > 0.05 && d < 0.3, "{d}");

    // A watcher sees the same frames as they happen, with the geometry,
    // and changes nothing either.
    let mut watched = Vec::new();
    let mut geometry = None;
    expert.reset();
    let opts = RolloutOptions {
        trace: true,
        ..Default::default()
    };
    let mut watch = |g: &SceneTrace, f: &SceneFrame| {
        geometry.get_or_insert_with(|| (g.table.clone(), g.object_sizes_m.clone()));
        watched.push(f.clone());
    };
    let live = rollout_watched(
        &mut env,
        &mut exec,
        &mut expert,
        task.eval_layout(2, 5),
        opts,
        Some(&mut watch),
    )
    .unwrap();
    assert_eq!(live, plain, "watching changes nothing");
    assert_eq!(watched, trace.frames);
    assert_eq!(
        geometry,
        Some((trace.table.clone(), trace.object_sizes_m.clone()))
    );
}
