//! A scripted linear arm and simple policies: test doubles for the executors
//! and the adapter, and a template for implementing [`Arm`] and [`Policy`].
//!
//! [`LinearArm`] moves by `Δp = A u + c` per tick for the executed
//! (clipped) command `u`: `A` plays the controller's under- or over-reach and
//! coupling, `c` a constant drift such as a payload's sag. Its exact inverse
//! is `W = A⁻¹`, `b = −A⁻¹ c`, which a calibration must recover.

use crate::interfaces::{Action, ActionTarget, Arm, ArmTick, CommandLimits, Policy};
use crate::{CartesianDelta, Mat6, Pose, Result, Vec6};
use nalgebra::{UnitQuaternion, Vector3};

/// An arm whose TCP moves by `Δp = A u + c` each tick (see the module docs).
#[derive(Clone, Debug)]
pub struct LinearArm {
    /// Command-to-motion map `A` (dimensionless).
    pub a: Mat6,
    /// Constant motion per tick `c`, `[m; rad]`, base frame.
    pub c: Vec6,
    /// Command limits applied before `A`.
    pub limits: CommandLimits,
    /// Control rate, Hz. Default 15.
    pub rate_hz: f64,
    pose: Pose,
    gripper: f64,
    ticks: u64,
}

impl LinearArm {
    /// A linear arm starting at a TCP pose of (0.5, 0, 0.3) m pointing down.
    ///
    /// ```
    /// use space_core::linear_arm::LinearArm;
    /// use space_core::{Arm, Mat6, Vec6};
    /// let mut arm = LinearArm::new(Mat6::identity() * 0.5, Vec6::zeros());
    /// let tick = arm.step(&Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0), 0.0)?;
    /// assert!((tick.tcp_to_base.position.x - 0.505).abs() < 1e-12);
    /// # Ok::<(), space_core::Error>(())
    /// ```
    pub fn new(a: Mat6, c: Vec6) -> Self {
        Self {
            a,
            c,
            limits: CommandLimits::default(),
            rate_hz: crate::range::DEFAULT_CONTROL_RATE_HZ,
            pose: Self::home(),
            gripper: 0.0,
            ticks: 0,
        }
    }

    /// The start pose: (0.5, 0, 0.3) m, TCP pointing down (roll π).
    pub fn home() -> Pose {
        Pose::new(
            Vector3::new(0.5, 0.0, 0.3),
            UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0),
        )
    }

    /// The current TCP pose.
    pub fn pose(&self) -> Pose {
        self.pose
    }

    /// Move the TCP to `pose` (a reset).
    pub fn set_pose(&mut self, pose: Pose) {
        self.pose = pose;
    }
}

impl Arm for LinearArm {
    type Obs = Pose;

    fn tcp_to_base(&self) -> Pose {
        self.pose
    }

    fn limits(&self) -> CommandLimits {
        self.limits
    }

    fn control_rate_hz(&self) -> f64 {
        self.rate_hz
    }

    fn step(&mut self, command: &Vec6, gripper_target: f64) -> Result<ArmTick> {
        let executed = self.limits.clamp(command);
        let d = self.a * executed + self.c;
        self.pose = self.pose.apply_delta(&CartesianDelta::new(
            Vector3::new(d[0], d[1], d[2]),
            Vector3::new(d[3], d[4], d[5]),
        ));
        self.gripper = gripper_target.clamp(0.0, 1.0);
        self.ticks += 1;
        Ok(ArmTick {
            executed,
            tcp_to_base: self.pose,
            gripper_width: 0.08 * (1.0 - self.gripper),
            timestamp_ns: (self.ticks as f64 * 1e9 / self.rate_hz) as u64,
        })
    }

    fn observe(&mut self) -> Result<Pose> {
        Ok(self.pose)
    }
}

/// A policy that always predicts the same action.
#[derive(Clone, Debug)]
pub struct ConstantPolicy {
    action: Action,
    horizon: usize,
    target: ActionTarget,
    calls: usize,
}

impl ConstantPolicy {
    /// Predicts `motion` with `gripper` for every step of a chunk of `horizon`.
    pub fn new(motion: Vec6, gripper: f64, horizon: usize, target: ActionTarget) -> Self {
        Self {
            action: Action { motion, gripper },
            horizon,
            target,
            calls: 0,
        }
    }

    /// How many chunks were requested.
    pub fn calls(&self) -> usize {
        self.calls
    }
}

impl<O> Policy<O> for ConstantPolicy {
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn target(&self) -> ActionTarget {
        self.target
    }
    fn act(&mut self, _obs: &O, chunk: &mut [Action]) -> Result<()> {
        self.calls += 1;
        chunk.fill(self.action);
        Ok(())
    }
}

/// A state-delta policy scripted by a closure `f(call, k) -> Δp` giving the
/// `k`-th action of the `call`-th chunk.
pub struct ScriptedPolicy<F> {
    f: F,
    horizon: usize,
    calls: usize,
}

impl<F: FnMut(usize, usize) -> Vec6> ScriptedPolicy<F> {
    /// A policy with chunk length `horizon`.
    pub fn new(horizon: usize, f: F) -> Self {
        Self {
            f,
            horizon,
            calls: 0,
        }
    }
}

impl<O, F: FnMut(usize, usize) -> Vec6> Policy<O> for ScriptedPolicy<F> {
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn target(&self) -> ActionTarget {
        ActionTarget::StateDelta
    }
    fn act(&mut self, _obs: &O, chunk: &mut [Action]) -> Result<()> {
        for (k, a) in chunk.iter_mut().enumerate() {
            *a = Action {
                motion: (self.f)(self.calls, k),
                gripper: 0.0,
            };
        }
        self.calls += 1;
        Ok(())
    }
}

/// A policy that drives the TCP towards a goal pose in steps of at most
/// `max_step` (m and rad): `Δp = clamp(goal ⊖ p)`. Closes the loop on its
/// observation (the TCP pose), like a trained policy would.
#[derive(Clone, Debug)]
pub struct GoalPolicy {
    /// The goal TCP pose, base frame.
    pub goal: Pose,
    /// Largest per-step delta, `[m, rad]`.
    pub max_step: [f64; 2],
    /// Chunk length.
    pub horizon: usize,
    /// What the output means (a command policy trained on commands would
    /// have learned larger outputs; here the same output is used as either).
    pub target: ActionTarget,
}

impl Policy<Pose> for GoalPolicy {
    fn horizon(&self) -> usize {
        self.horizon
    }
    fn target(&self) -> ActionTarget {
        self.target
    }
    fn act(&mut self, obs: &Pose, chunk: &mut [Action]) -> Result<()> {
        // Plan a straight line to the goal, per-step deltas.
        let mut p = *obs;
        let lim = CommandLimits {
            lin_max: self.max_step[0],
            ang_max: self.max_step[1],
        };
        for a in chunk.iter_mut() {
            let d = lim.clamp(&p.delta_to(&self.goal).to_rotvec6());
            p = p.apply_delta(&CartesianDelta::new(
                Vector3::new(d[0], d[1], d[2]),
                Vector3::new(d[3], d[4], d[5]),
            ));
            *a = Action {
                motion: d,
                gripper: 0.0,
            };
        }
        Ok(())
    }
}
