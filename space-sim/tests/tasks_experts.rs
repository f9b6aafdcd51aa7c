//! Each task's scripted expert succeeds on its own robot (FR3 unit 1 with
//! the DROID controller, UR5 unit 1), and with the hand-held gripper; small
//! N here (the 40-seed figures are in the crate README, from the
//! `task_success` example).

use space_core::dataset::SourceKind;
use space_sim::robots::ArmSpec;
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::record::rollout_expert;
use space_sim::tasks::{Embodiment, Task, TaskEnv, TaskKind};

fn successes<E: Embodiment>(env: &mut TaskEnv<E>, seeds: std::ops::Range<u64>) -> usize {
    let kind = env.task().kind();
    let mut expert = Expert::new(kind, ExpertParams::default());
    let mut ok = 0;
    for s in seeds {
        env.reset_eval(s as usize, 100 + s).unwrap();
        let ep = rollout_expert(env, &mut expert, s).unwrap();
        assert_eq!(ep.meta.success, Some(env.success()));
        assert_eq!(ep.meta.task, kind.name());
        let t = env.completion_time_s().unwrap_or(f64::NAN);
        eprintln!(
            "{kind} seed {s}: success {}, {t:.2} s (limit {}), {} steps",
            env.success(),
            env.time_limit_s(),
            ep.len()
        );
        if env.success() && t <= env.time_limit_s() {
            ok += 1;
        }
    }
    ok
}

fn fr3(kind: TaskKind) {
    let mut env = TaskEnv::fr3(Task::of(kind), &ArmSpec::default()).unwrap();
    assert_eq!(successes(&mut env, 0..3), 3, "{kind} on FR3");
}

fn ur5(kind: TaskKind) {
    let mut env = TaskEnv::ur5(Task::of(kind), &ArmSpec::default()).unwrap();
    assert_eq!(successes(&mut env, 3..5), 2, "{kind} on UR5");
}

macro_rules! per_task {
    ($($name:ident => $kind:expr),* $(,)?) => {
        mod fr3 {
            use super::*;
            $(#[test] fn $name() { fr3($kind) })*
        }
        mod ur5 {
            use super::*;
            $(#[test] fn $name() { ur5($kind) })*
        }
    };
}

per_task! {
    pnp_box => TaskKind::PnpBox,
    stack => TaskKind::Stack,
    sweep => TaskKind::Sweep,
    marker_to_cup => TaskKind::MarkerToCup,
    marker_from_cup => TaskKind::MarkerFromCup,
    pnp_bowl => TaskKind::PnpBowl,
}

#[test]
fn hand_held_demos_succeed_without_commands() {
    let mut ok = 0;
    for kind in TaskKind::ALL {
        let mut env = TaskEnv::hand(Task::of(kind), Default::default()).unwrap();
        let mut expert = Expert::new(kind, ExpertParams::default());
        env.reset_random(1).unwrap();
        let ep = rollout_expert(&mut env, &mut expert, 0).unwrap();
        assert_eq!(ep.meta.source, SourceKind::HandHeld);
        assert_eq!(ep.meta.robot, "hand_held_gripper");
        assert!(ep.steps.iter().all(|s| s.command.is_none()));
        assert!(ep.steps.iter().all(|s| s.joint_positions.is_empty()));
        eprintln!("hand {kind}: success {}", env.success());
        ok += usize::from(env.success());
    }
    assert!(ok >= 5, "{ok}/6 hand-held demos succeeded");
}

#[test]
fn the_expert_runs_through_the_executor() {
    use space_core::exec::{ExecParams, Execution, Executor};
    let kind = TaskKind::PnpBox;
    let mut env = TaskEnv::fr3(Task::of(kind), &ArmSpec::default()).unwrap();
    env.reset_eval(0, 5).unwrap();
    let mut expert = Expert::new(kind, ExpertParams::default());
    let params = ExecParams {
        execute: 1,
        ensemble_decay: None,
    };
    let mut exec = Executor::new(Execution::Command, params, 1).unwrap();
    while !space_sim::tasks::TaskEnv::done(&env) {
        exec.tick(&mut env, &mut expert).unwrap();
    }
    assert!(env.success());
    assert!(env.completion_time_s().unwrap() < env.time_limit_s());
}
