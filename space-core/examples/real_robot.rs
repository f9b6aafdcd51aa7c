//! Embedding `space-core` in a real robot's control stack: implement
//! [`Arm`] over your driver, calibrate the adapter on the robot, save it,
//! and run a Δp policy through the adapter executor.
//!
//! The "driver" here is a stand-in (a compliant arm that reaches 45 % of
//! each command and sags 1 mm per tick), so the example runs anywhere:
//! `cargo run -p space-core --example real_robot`. Replace the three
//! `Driver` calls with your robot's (read the TCP pose, send a Cartesian
//! target, wait for the next control tick).

use nalgebra::Vector3;
use rand::SeedableRng;
use space_core::calib::{run_calibration, CalibParams};
use space_core::exec::{ExecParams, Execution, Executor};
use space_core::linear_arm::{GoalPolicy, LinearArm};
use space_core::{
    ActionAdapter, ActionTarget, AdapterParams, Arm, ArmTick, CartesianDelta, CommandLimits, Mat6,
    Pose, Vec6,
};

/// Your robot's driver. Stand-in: a scripted compliant arm.
struct Driver {
    sim: LinearArm,
    t_ns: u64,
}

impl Driver {
    /// Measured TCP pose, base frame (your driver: forward kinematics of
    /// the measured joints, or the controller's reported pose).
    fn read_tcp(&self) -> Pose {
        self.sim.pose()
    }
    /// Send a Cartesian delta for the low-level controller to track and
    /// block until the next control tick (your driver: target = measured
    /// pose ⊕ delta, sent to the impedance / OSC / servo controller).
    fn send_delta_and_wait(&mut self, delta: &Vec6, gripper: f64) -> space_core::Result<()> {
        self.sim.step(delta, gripper)?;
        self.t_ns += 1_000_000_000 / 15;
        Ok(())
    }
    /// Measured finger opening, m.
    fn finger_width(&self) -> f64 {
        0.08
    }
    /// Time stamp of the last pose sample, ns.
    fn now_ns(&self) -> u64 {
        self.t_ns
    }
    /// Move to the home pose (between calibration trajectories).
    fn go_home(&mut self) {
        self.sim.set_pose(LinearArm::home());
    }
}

/// The [`Arm`] implementation: one `step` = one policy tick.
struct MyRobot {
    driver: Driver,
    limits: CommandLimits,
}

impl Arm for MyRobot {
    type Obs = Pose; // what your policy reads: here just the TCP pose

    fn tcp_to_base(&self) -> Pose {
        self.driver.read_tcp()
    }

    fn limits(&self) -> CommandLimits {
        self.limits
    }

    fn control_rate_hz(&self) -> f64 {
        15.0
    }

    fn step(&mut self, command: &Vec6, gripper_target: f64) -> space_core::Result<ArmTick> {
        // Clip by the robot's own limits and report what was executed: the
        // adapter learns from the executed command.
        let executed = self.limits.clamp(command);
        self.driver.send_delta_and_wait(&executed, gripper_target)?;
        Ok(ArmTick {
            executed,
            tcp_to_base: self.driver.read_tcp(),
            gripper_width: self.driver.finger_width(),
            timestamp_ns: self.driver.now_ns(),
        })
    }

    fn observe(&mut self) -> space_core::Result<Pose> {
        Ok(self.tcp_to_base())
    }
}

fn main() -> space_core::Result<()> {
    let sim = LinearArm::new(
        Mat6::identity() * 0.45,
        Vec6::new(0.0, 0.0, -0.001, 0.0, 0.0, 0.0),
    );
    let mut robot = MyRobot {
        driver: Driver { sim, t_ns: 0 },
        limits: CommandLimits::default(),
    };

    // 1. Calibrate: the paper's random motion, 10 trajectories × 50 ticks
    //    (about 35 s at 15 Hz), then the closed-form fit.
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(0);
    let data = run_calibration(
        &mut robot,
        &CalibParams::default().check()?,
        0.0,
        &mut rng,
        |r, _| {
            r.driver.go_home();
            Ok(())
        },
    )?;
    let (adapter, fit) = ActionAdapter::calibrate(data.pairs(), AdapterParams::default().check()?)?;
    println!(
        "calibrated on {} pairs: diag(W0) = {:.2?}, b0_z = {:.2} mm",
        fit.pairs,
        adapter.w0().diagonal().as_slice(),
        adapter.b0()[2] * 1e3
    );
    let path = std::env::temp_dir().join("my-robot-adapter.json");
    adapter.save(&path)?; // load it at start-up with ActionAdapter::load

    // 2. Execute a Δp policy through the adapter (SPACE). A trained
    //    `space_policy::MlpPolicy` implements `Policy` the same way; here a
    //    goal-reaching stand-in predicts per-step deltas toward a point 8 cm away.
    robot.driver.go_home();
    let goal = robot.tcp_to_base().apply_delta(&CartesianDelta::new(
        Vector3::new(0.08, -0.03, 0.0),
        Vector3::zeros(),
    ));
    let mut policy = GoalPolicy {
        goal,
        max_step: [0.008, 0.02],
        horizon: 16,
        target: ActionTarget::StateDelta,
    };
    let mut exec = Executor::new(Execution::Adapter(adapter), ExecParams::default(), 16)?;
    for _ in 0..30 {
        exec.tick(&mut robot, &mut policy)?; // re-plans every 4 ticks, LMS after every tick
    }
    let err = (robot.tcp_to_base().position - goal.position).norm();
    println!("Δp + adapter ended {:.2} mm from the goal", err * 1e3);
    assert!(err < 2e-3);
    Ok(())
}
