//! `ActionAdapter::command` / `observe`, an executor tick and the callback
//! front-end's per-tick calls (`on_state`, `on_observation`, `next_command`)
//! allocate nothing: checked with the counting global allocator of
//! `space-testkit` in this test binary.

use space_core::exec::{CallbackExecutor, CallbackParams, ExecParams, Execution, Executor};
use space_core::linear_arm::{ConstantPolicy, LinearArm};
use space_core::{ActionAdapter, ActionTarget, AdapterParams, Arm, Mat6, UpdateRule, Vec6};
use space_testkit::alloc::{allocations_during, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// 1000 adapter commands, each followed by its observation (half the
/// command achieved, plus a slow drift).
fn drive(ad: &mut ActionAdapter) {
    let target = Vec6::new(0.004, 0.001, -0.002, 0.01, 0.0, 0.0);
    for i in 0..1000 {
        let u = ad.command(&target);
        let obs = u * 0.5 + Vec6::repeat(i as f64 * 1e-7);
        ad.observe(&obs, &u);
    }
}

// Allocations are counted on the calling thread (the loop runs on it).
#[test]
fn control_loop_does_not_allocate() {
    for update in [
        UpdateRule::Lms { mu: 0.2 },
        UpdateRule::Nlms { mu: 0.5, eps: 1e-6 },
        UpdateRule::rls(0.99),
    ] {
        let params = AdapterParams {
            update,
            ..Default::default()
        }
        .check()
        .unwrap();
        let mut ad = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), params);
        let n = allocations_during(|| {
            drive(&mut ad);
            ad.observe(
                &Vec6::repeat(f64::NAN),
                &Vec6::new(0.004, 0.001, -0.002, 0.01, 0.0, 0.0),
            );
            ad.reset();
        });
        assert_eq!(n, 0, "{update:?}: {n} allocations in command/observe");
    }

    // Offline calibration + RLS: the adapter started from a fit (its
    // covariance from the calibration's information matrix).
    let params = AdapterParams {
        update: UpdateRule::rls_default(),
        ..Default::default()
    }
    .check()
    .unwrap();
    let pairs: Vec<(Vec6, Vec6)> = (0..100)
        .map(|i| {
            let t = i as f64;
            let d = Vec6::new(
                (0.3 * t).sin(),
                (0.7 * t).cos(),
                (1.1 * t).sin(),
                (1.3 * t).cos(),
                (1.7 * t).sin(),
                (1.9 * t).cos(),
            ) * 0.005;
            (d, d * 2.0)
        })
        .collect();
    let (mut ad, _) = ActionAdapter::calibrate(pairs.iter().map(|(d, u)| (d, u)), params).unwrap();
    let n = allocations_during(|| {
        drive(&mut ad);
        ad.reset();
    });
    assert_eq!(n, 0, "RLS from the fit: {n} allocations in command/observe");

    // A whole executor tick, adapter mode, re-planning included, and with
    // temporal ensembling.
    for ensemble in [None, Some(0.1)] {
        let params = AdapterParams::default().check().unwrap();
        let ad = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), params);
        let mut arm = LinearArm::new(Mat6::identity() * 0.5, Vec6::zeros());
        let mut pol = ConstantPolicy::new(Vec6::repeat(0.001), 1.0, 16, ActionTarget::StateDelta);
        let ep = ExecParams {
            execute: if ensemble.is_some() { 1 } else { 4 },
            ensemble_decay: ensemble,
        };
        let mut ex = Executor::new(Execution::Adapter(ad), ep, 16).unwrap();
        let n = allocations_during(|| {
            for _ in 0..200 {
                ex.tick(&mut arm, &mut pol).unwrap();
            }
        });
        assert_eq!(
            n, 0,
            "executor tick allocated {n} times (ensemble {ensemble:?})"
        );
    }
}

// The callback front-end over a whole run: state, observation when due,
// command, the arm's tick, the pose that ends it; a hold and a missed
// state on the way.
#[test]
fn callback_front_end_does_not_allocate() {
    for ensemble in [None, Some(0.1)] {
        let params = AdapterParams::default().check().unwrap();
        let ad = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), params);
        let mut arm = LinearArm::new(Mat6::identity() * 0.5, Vec6::zeros());
        let mut pol = ConstantPolicy::new(Vec6::repeat(0.001), 1.0, 16, ActionTarget::StateDelta);
        let ep = ExecParams {
            execute: if ensemble.is_some() { 1 } else { 4 },
            ensemble_decay: ensemble,
        };
        let cb = CallbackParams::default().check().unwrap();
        let mut ex = CallbackExecutor::new(Execution::Adapter(ad), ep, 16, cb).unwrap();
        let mut stamp = 0;
        let n = allocations_during(|| {
            ex.on_state(arm.tcp_to_base(), stamp);
            for i in 0..200 {
                if ex.needs_observation() {
                    ex.on_observation(&arm.tcp_to_base(), &mut pol).unwrap();
                }
                let cmd = ex.next_command(stamp).unwrap();
                let tick = arm.step(&cmd.command, cmd.gripper).unwrap();
                stamp = tick.timestamp_ns;
                if i % 50 != 7 {
                    ex.on_state(tick.tcp_to_base, stamp);
                }
            }
            assert!(ex.next_command(stamp + 1_000_000_000).is_none());
        });
        assert_eq!(
            n, 0,
            "callback front-end allocated {n} times (ensemble {ensemble:?})"
        );
        assert_eq!(ex.stats().missed_states, 4);
        assert!(ex.adapter().unwrap().stats().updates > 150);
    }
}
