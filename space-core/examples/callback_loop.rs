//! Embedding `space-core` where nothing blocks: the executor driven from a
//! control timer and a state subscription, the way a ROS 2 node runs it
//! (no ROS needed: this file plays the executor of callbacks, the driver's
//! state topic and the arm).
//!
//! - the **arm**: a tiny first-order model at 1 kHz. At each command its
//!   controller's target becomes the measured TCP pose ⊕ the command, and
//!   the TCP follows the target with a 90 ms time constant, so it reaches
//!   about half of each command in one 15 Hz tick (like the DROID FR3);
//! - the **state topic**: the TCP pose at 100 Hz, with its time stamp; its
//!   subscription callback keeps the newest message; 300 ms of it are lost
//!   while the arm moves, to show the executor holding on a stale pose;
//! - the **control timer** at 15 Hz: hand the newest pose to
//!   [`CallbackExecutor::on_state`] (the adapter's LMS update), query the
//!   policy if a chunk is due ([`CallbackExecutor::on_observation`]) and
//!   publish [`CallbackExecutor::next_command`], or nothing when it holds.
//!
//! The adapter is calibrated first, through the blocking [`Arm`] front-end
//! of the same model (10 × 50 random ticks), as `space calibrate` does.
//! `cargo run -p space-core --example callback_loop`; `cargo test -p
//! space-core --example callback_loop` runs it as a test.

use nalgebra::Vector3;
use rand::SeedableRng;
use space_core::calib::{run_calibration, CalibParams};
use space_core::exec::{CallbackExecutor, CallbackParams, ExecParams, Execution, Hold};
use space_core::linear_arm::{GoalPolicy, LinearArm};
use space_core::{
    ActionAdapter, ActionTarget, AdapterParams, Arm, ArmTick, CartesianDelta, CommandLimits, Pose,
    Vec6,
};

/// Physics step of the arm model, ns (1 kHz).
const PHYSICS_NS: u64 = 1_000_000;
/// State topic period, ns (100 Hz).
const STATE_NS: u64 = 10_000_000;
/// Control rate, Hz.
const RATE_HZ: f64 = 15.0;
/// Time constant of the arm's target tracking, s.
const TAU_S: f64 = 0.09;

/// The simulated arm: the TCP follows its controller's target to first order.
struct FirstOrderArm {
    tcp: Pose,
    target: Pose,
    limits: CommandLimits,
    t_ns: u64,
}

impl FirstOrderArm {
    fn new() -> Self {
        Self {
            tcp: LinearArm::home(),
            target: LinearArm::home(),
            limits: CommandLimits::default(),
            t_ns: 0,
        }
    }

    /// A command arrives: target = measured pose ⊕ clipped command.
    fn command(&mut self, command: &Vec6) -> Vec6 {
        let u = self.limits.clamp(command);
        self.target = self.tcp.apply_delta(&delta(&u));
        u
    }

    /// One physics step towards the target.
    fn step_physics(&mut self) {
        let k = 1.0 - (-(PHYSICS_NS as f64) * 1e-9 / TAU_S).exp();
        let d = self.tcp.delta_to(&self.target).to_rotvec6() * k;
        self.tcp = self.tcp.apply_delta(&delta(&d));
        self.t_ns += PHYSICS_NS;
    }

    fn home(&mut self) {
        self.tcp = LinearArm::home();
        self.target = self.tcp;
    }
}

fn delta(v: &Vec6) -> CartesianDelta {
    CartesianDelta::new(
        Vector3::new(v[0], v[1], v[2]),
        Vector3::new(v[3], v[4], v[5]),
    )
}

/// The same arm behind the blocking [`Arm`] trait, for the calibration.
impl Arm for FirstOrderArm {
    type Obs = Pose;
    fn tcp_to_base(&self) -> Pose {
        self.tcp
    }
    fn limits(&self) -> CommandLimits {
        self.limits
    }
    fn control_rate_hz(&self) -> f64 {
        RATE_HZ
    }
    fn step(&mut self, command: &Vec6, _gripper: f64) -> space_core::Result<ArmTick> {
        let executed = self.command(command);
        let end = self.t_ns + (1e9 / RATE_HZ) as u64;
        while self.t_ns < end {
            self.step_physics();
        }
        Ok(ArmTick {
            executed,
            tcp_to_base: self.tcp,
            gripper_width: 0.08,
            timestamp_ns: self.t_ns,
        })
    }
    fn observe(&mut self) -> space_core::Result<Pose> {
        Ok(self.tcp)
    }
}

/// The node: what a ROS 2 node holds, and its two callbacks.
struct Node {
    exec: CallbackExecutor,
    policy: GoalPolicy,
    /// The newest state message, kept by the subscription callback.
    newest_state: Option<(Pose, u64)>,
}

impl Node {
    /// Subscription callback of the state topic: keep the newest message.
    fn on_state_msg(&mut self, tcp_to_base: Pose, stamp_ns: u64) {
        self.newest_state = Some((tcp_to_base, stamp_ns));
    }

    /// Control timer callback: the end-of-tick pose, a chunk if due, the command.
    fn on_timer(&mut self, now_ns: u64) -> space_core::Result<Option<Vec6>> {
        if let Some((pose, stamp)) = self.newest_state.take() {
            self.exec.on_state(pose, stamp);
        }
        if self.exec.needs_observation() {
            if let Some((pose, _)) = self.exec.latest_state() {
                self.exec.on_observation(&pose, &mut self.policy)?;
            }
        }
        Ok(self.exec.next_command(now_ns).map(|c| c.command))
    }
}

/// What one run of the loop did.
#[derive(Debug)]
struct Outcome {
    /// Final distance to the goal, m.
    final_error_m: f64,
    /// Distance to the goal after 1 s, m.
    error_after_1s_m: f64,
    commands: u64,
    held_stale: u64,
    adapter_updates: u64,
}

/// Calibrate, then drive to a goal 8 cm away for `seconds` s of simulated time.
fn run(seconds: f64) -> space_core::Result<Outcome> {
    // 1. Calibration through the blocking front-end.
    let mut arm = FirstOrderArm::new();
    let mut rng = rand::rngs::StdRng::seed_from_u64(0);
    let data = run_calibration(
        &mut arm,
        &CalibParams::default().check()?,
        0.0,
        &mut rng,
        |a, _| {
            a.home();
            Ok(())
        },
    )?;
    let (adapter, fit) = ActionAdapter::calibrate(data.pairs(), AdapterParams::default().check()?)?;
    println!(
        "calibrated: diag(W0) = {:.2?}, fit RMS residual {:.1e} m",
        adapter.w0().diagonal().as_slice(),
        fit.rmse.fixed_rows::<3>(0).max()
    );

    // 2. The node, fed by callbacks.
    arm.home();
    arm.t_ns = 0;
    let start = arm.tcp;
    let goal = start.apply_delta(&CartesianDelta::new(
        Vector3::new(0.12, -0.06, 0.05),
        Vector3::new(0.0, 0.0, 0.3),
    ));
    let policy = GoalPolicy {
        goal,
        max_step: [0.008, 0.02],
        horizon: 16,
        target: ActionTarget::StateDelta,
    };
    let callback = CallbackParams {
        control_rate_hz: RATE_HZ,
        ..Default::default()
    }
    .check()?;
    let exec = CallbackExecutor::new(
        Execution::Adapter(adapter),
        ExecParams::default(),
        16,
        callback,
    )?;
    let mut node = Node {
        exec,
        policy,
        newest_state: None,
    };
    let control_ns = (1e9 / RATE_HZ) as u64;
    // The state topic is lost for 300 ms while the arm is on its way.
    let (loss_from, loss_to) = (400_000_000, 700_000_000);
    let (mut next_state, mut next_timer) = (0, STATE_NS / 2);
    let mut error_after_1s_m = f64::NAN;
    let end_ns = (seconds * 1e9) as u64;
    while arm.t_ns < end_ns {
        // The executor of callbacks: whatever is due at this instant.
        if arm.t_ns >= next_state {
            if !(loss_from..loss_to).contains(&arm.t_ns) {
                node.on_state_msg(arm.tcp, arm.t_ns);
            }
            next_state += STATE_NS;
        }
        if arm.t_ns >= next_timer {
            if let Some(command) = node.on_timer(arm.t_ns)? {
                arm.command(&command); // publish
            }
            next_timer += control_ns;
        }
        if arm.t_ns == 1_000_000_000 {
            error_after_1s_m = (arm.tcp.position - goal.position).norm();
        }
        arm.step_physics();
    }
    let stats = node.exec.stats();
    let outcome = Outcome {
        final_error_m: (arm.tcp.position - goal.position).norm(),
        error_after_1s_m,
        commands: stats.commands,
        held_stale: stats.held_stale_state,
        adapter_updates: node.exec.adapter().map_or(0, |a| a.stats().updates),
    };
    assert_eq!(
        node.exec.hold_reason(arm.t_ns + 10 * control_ns),
        Some(Hold::StaleState)
    );
    Ok(outcome)
}

fn main() -> space_core::Result<()> {
    let o = run(4.0)?;
    println!(
        "{} commands at {RATE_HZ} Hz ({} held on a stale pose during the 300 ms state loss), \
         {} adapter updates; distance to the goal {:.1} mm after 1 s, {:.2} mm at the end",
        o.commands,
        o.held_stale,
        o.adapter_updates,
        o.error_after_1s_m * 1e3,
        o.final_error_m * 1e3
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_callback_loop_reaches_the_goal_and_holds_on_a_stale_pose() {
        let o = run(4.0).unwrap();
        assert!(o.final_error_m < 1e-3, "{o:?}");
        assert!(o.error_after_1s_m < 0.05, "{o:?}");
        // 300 ms without a pose: the timer fires 4 or 5 times, the first
        // one or two still within 1.5 periods of the last sample.
        assert!((2..=5).contains(&o.held_stale), "{o:?}");
        assert!(o.commands > 50, "{o:?}");
        assert!(o.adapter_updates > 40, "{o:?}");
    }
}
