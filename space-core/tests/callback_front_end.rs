//! The two front-ends of the executor are one executor: the same scenario
//! driven by `Executor::tick` and by `CallbackExecutor`'s
//! `on_observation` / `next_command` / `on_state` gives the same commands,
//! observed deltas, freshness and adapter state, bit for bit; and the
//! callback front-end's own checks (holds, missed states, call order).

use space_core::exec::{
    CallbackExecutor, CallbackParams, ExecParams, Execution, Executor, Hold, TickReport,
};
use space_core::linear_arm::{GoalPolicy, LinearArm, ScriptedPolicy};
use space_core::{
    ActionAdapter, ActionTarget, AdapterParams, Arm, ArmTick, CartesianDelta, Error, Mat6, Policy,
    Pose, UpdateRule, Vec6,
};

fn bits(v: &Vec6) -> [u64; 6] {
    std::array::from_fn(|i| v[i].to_bits())
}

fn mat_bits(m: &Mat6) -> Vec<u64> {
    m.iter().map(|v| v.to_bits()).collect()
}

/// Which ticks' pose readings are lost.
type DropRule = fn(u64) -> bool;

/// A coupled, under-reaching linear arm whose pose sensor repeats its last
/// reading (and time stamp) on every tick `drop` picks.
struct Plant {
    inner: LinearArm,
    drop: DropRule,
    ticks: u64,
    reported: (Pose, u64),
}

impl Plant {
    fn new(drop: DropRule) -> Self {
        let mut a = Mat6::identity() * 0.55;
        a[(0, 1)] = 0.05;
        a[(1, 0)] = -0.04;
        a[(5, 5)] = 0.6;
        let inner = LinearArm::new(a, Vec6::new(0.0, 0.0, -0.0015, 0.0, 0.0, 0.0));
        let reported = (inner.pose(), 0);
        Self {
            inner,
            drop,
            ticks: 0,
            reported,
        }
    }
}

impl Arm for Plant {
    type Obs = Pose;
    fn tcp_to_base(&self) -> Pose {
        self.reported.0
    }
    fn limits(&self) -> space_core::CommandLimits {
        self.inner.limits()
    }
    fn control_rate_hz(&self) -> f64 {
        self.inner.control_rate_hz()
    }
    fn step(&mut self, command: &Vec6, gripper: f64) -> space_core::Result<ArmTick> {
        let mut t = self.inner.step(command, gripper)?;
        self.ticks += 1;
        if (self.drop)(self.ticks) {
            t.tcp_to_base = self.reported.0;
            t.timestamp_ns = self.reported.1;
        }
        self.reported = (t.tcp_to_base, t.timestamp_ns);
        Ok(t)
    }
    fn observe(&mut self) -> space_core::Result<Pose> {
        Ok(self.reported.0)
    }
}

fn goal_policy(start: &Pose) -> GoalPolicy {
    GoalPolicy {
        goal: start.apply_delta(&CartesianDelta::new(
            nalgebra::Vector3::new(0.09, -0.05, 0.04),
            nalgebra::Vector3::new(0.1, 0.0, 0.25),
        )),
        max_step: [0.008, 0.02],
        horizon: 16,
        target: ActionTarget::StateDelta,
    }
}

fn execution(mode: &str) -> Execution {
    let params = AdapterParams {
        update: if mode == "rls" {
            UpdateRule::rls(0.99)
        } else {
            UpdateRule::Lms { mu: 0.2 }
        },
        ..Default::default()
    }
    .check()
    .unwrap();
    let mut w = Mat6::identity() * 1.7;
    w[(2, 0)] = 0.1;
    let ad = ActionAdapter::new(w, Vec6::new(0.0, 0.0, 0.001, 0.0, 0.0, 0.0), params);
    match mode {
        "raw" => Execution::Raw,
        "accumulate" => Execution::Accumulate,
        _ => Execution::Adapter(ad),
    }
}

/// `ticks` ticks through `Executor::tick`.
fn blocking<P: Policy<Pose>>(
    ex: &mut Executor,
    arm: &mut Plant,
    policy: &mut P,
    ticks: usize,
) -> Vec<TickReport> {
    (0..ticks).map(|_| ex.tick(arm, policy).unwrap()).collect()
}

/// The same ticks through the callbacks, as a node would call them: the
/// initial pose, then per tick: observation if due, command, the arm's
/// tick, the pose that ends it.
fn callbacks<P: Policy<Pose>>(
    ex: &mut CallbackExecutor,
    arm: &mut Plant,
    policy: &mut P,
    ticks: usize,
) -> Vec<TickReport> {
    ex.on_state(arm.tcp_to_base(), arm.reported.1);
    (0..ticks)
        .map(|_| {
            if ex.needs_observation() {
                let obs = arm.observe().unwrap();
                ex.on_observation(&obs, policy).unwrap();
            }
            let now = ex.latest_state().unwrap().1;
            let cmd = ex.next_command(now).expect("a command");
            let tick = arm.step(&cmd.command, cmd.gripper).unwrap();
            let seen = ex
                .on_state_executed(tick.tcp_to_base, tick.timestamp_ns, &tick.executed)
                .expect("a command was out");
            assert_eq!(bits(&seen.executed), bits(&tick.executed));
            TickReport {
                action: cmd.action,
                gripper: cmd.gripper,
                commanded: cmd.command,
                arm: tick,
                delta_obs: seen.delta_obs,
                replanned: cmd.replanned,
                adapter: seen.adapter,
                fresh: seen.fresh,
            }
        })
        .collect()
}

fn assert_same(a: &[TickReport], b: &[TickReport], what: &str) {
    assert_eq!(a.len(), b.len());
    for (k, (x, y)) in a.iter().zip(b).enumerate() {
        assert_eq!(
            bits(&x.commanded),
            bits(&y.commanded),
            "{what}: command {k}"
        );
        assert_eq!(bits(&x.action), bits(&y.action), "{what}: action {k}");
        assert_eq!(
            x.gripper.to_bits(),
            y.gripper.to_bits(),
            "{what}: gripper {k}"
        );
        assert_eq!(bits(&x.delta_obs), bits(&y.delta_obs), "{what}: Δp {k}");
        assert_eq!(
            (x.replanned, x.fresh, x.adapter),
            (y.replanned, y.fresh, y.adapter),
            "{what}: tick {k}"
        );
        assert_eq!(x.arm, y.arm, "{what}: arm tick {k}");
    }
}

#[test]
fn both_front_ends_give_the_same_commands_bit_for_bit() {
    let drops: [(&str, DropRule); 2] = [("no drops", |_| false), ("drops", |t| t % 7 == 3)];
    for mode in ["lms", "rls", "raw", "accumulate"] {
        for ensemble in [None, Some(0.2)] {
            if ensemble.is_some() && mode == "accumulate" {
                continue; // refused by ExecParams::check
            }
            for (drop_name, drop) in drops {
                let what = format!("{mode}, ensemble {ensemble:?}, {drop_name}");
                let params = ExecParams {
                    execute: if ensemble.is_some() { 1 } else { 4 },
                    ensemble_decay: ensemble,
                };
                let mut arm_a = Plant::new(drop);
                let mut arm_b = Plant::new(drop);
                let mut pol_a = goal_policy(&arm_a.tcp_to_base());
                let mut pol_b = pol_a.clone();
                let mut ex_a = Executor::new(execution(mode), params, 16).unwrap();
                let cb = CallbackParams::default().check().unwrap();
                let mut ex_b = CallbackExecutor::new(execution(mode), params, 16, cb).unwrap();
                let a = blocking(&mut ex_a, &mut arm_a, &mut pol_a, 45);
                let b = callbacks(&mut ex_b, &mut arm_b, &mut pol_b, 45);
                assert_same(&a, &b, &what);
                assert!(a.iter().any(|t| t.replanned));
                if drop_name == "drops" {
                    assert!(a.iter().any(|t| !t.fresh), "{what}: no stale tick");
                }
                match (ex_a.adapter(), ex_b.adapter()) {
                    (Some(x), Some(y)) => {
                        assert_eq!(mat_bits(x.w()), mat_bits(y.w()), "{what}: W");
                        assert_eq!(bits(x.b()), bits(y.b()), "{what}: b");
                        assert_eq!(x.stats(), y.stats(), "{what}");
                        assert!(x.stats().updates > 20, "{what}: {:?}", x.stats());
                    }
                    (None, None) => {}
                    _ => panic!("{what}: one front-end has an adapter"),
                }
                // A second rollout after a reset: the same again.
                ex_a.reset();
                ex_b.reset();
                let a = blocking(&mut ex_a, &mut arm_a, &mut pol_a, 9);
                let b = callbacks(&mut ex_b, &mut arm_b, &mut pol_b, 9);
                assert_same(&a, &b, &format!("{what}, after reset"));
            }
        }
    }
}

#[test]
fn on_state_takes_the_clipped_command_as_executed() {
    // A policy that asks for 10 cm per tick: the arm (and CallbackParams'
    // limits, the same DROID limits) clip it to 7.5 cm.
    let mut arm = Plant::new(|_| false);
    let mut pol = ScriptedPolicy::new(16, |_, _| Vec6::new(0.1, 0.0, 0.0, 0.0, 0.0, 0.0));
    let cb = CallbackParams::default().check().unwrap();
    let mut ex = CallbackExecutor::new(execution("raw"), ExecParams::default(), 16, cb).unwrap();
    let mut ex_b = Executor::new(execution("raw"), ExecParams::default(), 16).unwrap();
    let mut arm_b = Plant::new(|_| false);
    let report = ex_b.tick(&mut arm_b, &mut pol).unwrap();
    ex.on_state(arm.tcp_to_base(), 0);
    ex.on_observation(&arm.tcp_to_base(), &mut pol).unwrap();
    let cmd = ex.next_command(0).unwrap();
    let tick = arm.step(&cmd.command, cmd.gripper).unwrap();
    let seen = ex.on_state(tick.tcp_to_base, tick.timestamp_ns).unwrap();
    assert_eq!(seen.executed[0], 0.075);
    assert_eq!(bits(&seen.executed), bits(&report.arm.executed));
    assert_eq!(bits(&seen.delta_obs), bits(&report.delta_obs));
}

#[test]
fn holds_without_state_on_a_stale_state_and_before_a_chunk() {
    let period = (1e9 / 15.0) as u64;
    let cb = CallbackParams::default().check().unwrap();
    let mut ex = CallbackExecutor::new(execution("lms"), ExecParams::default(), 16, cb).unwrap();
    let mut pol = goal_policy(&LinearArm::home());
    assert_eq!(ex.hold_reason(0), Some(Hold::NoState));
    assert!(ex.next_command(0).is_none());
    let err = ex.on_observation(&LinearArm::home(), &mut pol).unwrap_err();
    assert!(matches!(err, Error::CallOrder { .. }), "{err}");
    ex.on_state(LinearArm::home(), 1_000 * period);
    assert_eq!(ex.hold_reason(1_000 * period), Some(Hold::NeedsObservation));
    assert!(ex.next_command(1_000 * period).is_none());
    ex.on_observation(&LinearArm::home(), &mut pol).unwrap();
    // 1.5 periods old is still usable, 1.6 is stale.
    assert_eq!(ex.hold_reason(1_000 * period + period * 3 / 2), None);
    assert_eq!(
        ex.hold_reason(1_000 * period + period * 8 / 5),
        Some(Hold::StaleState)
    );
    assert!(ex.next_command(1_000 * period + 2 * period).is_none());
    let first = ex.next_command(1_000 * period).unwrap();
    assert!(first.replanned);
    // No pose came back before the next command: that tick is given up,
    // and the next pose (two ticks after the last one) is not fresh.
    let second = ex.next_command(1_000 * period + period / 2).unwrap();
    assert!(!second.replanned);
    let seen = ex
        .on_state(LinearArm::home(), 1_002 * period)
        .expect("a command was out");
    assert!(!seen.fresh && seen.adapter.is_none());
    let s = *ex.stats();
    assert_eq!(
        (
            s.commands,
            s.held_no_state,
            s.held_needs_observation,
            s.held_stale_state,
            s.missed_states
        ),
        (2, 1, 1, 1, 1)
    );
    // A pose with no command out is only kept.
    assert!(ex.on_state(LinearArm::home(), 1_003 * period).is_none());
    assert_eq!(ex.adapter().unwrap().stats().updates, 0);
    // Wrong policies are refused as by Executor::tick.
    let mut command_policy = GoalPolicy {
        target: ActionTarget::Command,
        ..pol.clone()
    };
    assert!(ex
        .on_observation(&LinearArm::home(), &mut command_policy)
        .is_err());
    let mut short = GoalPolicy { horizon: 8, ..pol };
    assert!(ex.on_observation(&LinearArm::home(), &mut short).is_err());
    assert!(CallbackParams {
        max_state_age_periods: f64::NAN,
        ..Default::default()
    }
    .check()
    .is_err());
}
