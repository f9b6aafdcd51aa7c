//! Either simulated robot behind one type, chosen at run time.
//!
//! The FR3 has 7 joints and the UR5 6, so their arms are different types
//! ([`Fr3Arm`] = `SimArm<7, ..>`, [`Ur5Arm`] = `SimArm<6, ..>`). Code that
//! takes the robot from a flag or a configuration matches on
//! [`RobotKind`] once, when it builds the arm, and then works with:
//!
//! - [`AnyArm`]: either arm, implementing [`space_core::Arm`] and
//!   [`Embodiment`] by delegation, with [`AnyArm::home`] /
//!   [`AnyArm::reset_home`] for the home pose whatever its joint count;
//! - [`AnyTaskEnv`]: a task on either arm (a [`TaskEnv`] over [`AnyArm`]),
//!   with [`AnyTaskEnv::on`] to build it and [`AnyTaskEnv::calibrate`] for
//!   the adapter calibration in the task's scene; rollouts, resets and
//!   faults are [`TaskEnv`]'s own.
//!
//! Delegation changes no number: every call goes to the concrete arm.
//!
//! ```
//! use space_core::Arm;
//! use space_sim::{AnyArm, RobotKind};
//! for kind in RobotKind::ALL {
//!     let mut arm = AnyArm::new(kind, &Default::default())?;
//!     assert_eq!(arm.joints(), kind.joints());
//!     let start = arm.tcp_to_base();
//!     arm.step(&space_core::Vec6::zeros(), 0.0).map_err(space_sim::Error::from)?;
//!     arm.reset_home()?;
//!     assert!((arm.tcp_to_base().position - start.position).norm() < 1e-3);
//! }
//! # Ok::<(), space_sim::Error>(())
//! ```

use rand::Rng;
use space_core::calib::{CalibrationData, ValidCalibParams};
use space_core::dataset::ControllerInfo;
use space_core::{ActionAdapter, Arm, ArmTick, CommandLimits, Pose, ValidAdapterParams, Vec6};

use crate::arm::{ArmObs, FR3_HOME, UR5_HOME};
use crate::controller::Controller;
use crate::faults::{FaultEvent, FaultPlan};
use crate::rapier::RapierPlantConfig;
use crate::robots::{self, ArmSpec, Fr3Arm, RobotKind, Ur5Arm};
use crate::tasks::{Embodiment, EmbodimentInfo, Scene, Task, TaskEnv};
use crate::{Error, HardwareUnit, Result};

impl RobotKind {
    /// Number of arm joints: 7 or 6.
    pub fn joints(self) -> usize {
        match self {
            Self::Fr3 => FR3_HOME.len(),
            Self::Ur5 => UR5_HOME.len(),
        }
    }

    /// The robot's unit-1 hardware preset (its default unit).
    pub fn unit_1(self) -> HardwareUnit {
        match self {
            Self::Fr3 => HardwareUnit::fr3_unit_1(),
            Self::Ur5 => HardwareUnit::ur5_unit_1(),
        }
    }
}

/// A simulated FR3 or UR5 (see the [module docs](self)).
pub enum AnyArm {
    /// The FR3.
    Fr3(Box<Fr3Arm>),
    /// The UR5.
    Ur5(Box<Ur5Arm>),
}

/// What [`AnyArm`] observes at a tick: the concrete arm's observation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum AnyArmObs {
    /// The FR3's.
    Fr3(ArmObs<7>),
    /// The UR5's.
    Ur5(ArmObs<6>),
}

impl AnyArmObs {
    /// Measured TCP pose, base frame.
    pub fn tcp_to_base(&self) -> Pose {
        match self {
            Self::Fr3(o) => o.tcp_to_base,
            Self::Ur5(o) => o.tcp_to_base,
        }
    }

    /// Measured joint positions, rad (7 or 6).
    pub fn q(&self) -> &[f64] {
        match self {
            Self::Fr3(o) => o.q.as_slice(),
            Self::Ur5(o) => o.q.as_slice(),
        }
    }
}

impl AnyArm {
    /// The `kind` robot for `spec` at its home pose, on the plant
    /// `spec.plant` names (see [`robots::fr3`], [`robots::ur5`]).
    pub fn new(kind: RobotKind, spec: &ArmSpec) -> Result<Self> {
        Ok(match kind {
            RobotKind::Fr3 => Self::Fr3(Box::new(robots::fr3(spec)?)),
            RobotKind::Ur5 => Self::Ur5(Box::new(robots::ur5(spec)?)),
        })
    }

    /// The `kind` robot for `spec` on the rapier plant with the scene
    /// `scene` (see [`robots::fr3_in`], [`robots::ur5_in`]).
    pub fn in_scene(kind: RobotKind, spec: &ArmSpec, scene: RapierPlantConfig) -> Result<Self> {
        Ok(match kind {
            RobotKind::Fr3 => Self::Fr3(Box::new(robots::fr3_in(spec, scene)?)),
            RobotKind::Ur5 => Self::Ur5(Box::new(robots::ur5_in(spec, scene)?)),
        })
    }

    /// Which robot this is.
    pub fn kind(&self) -> RobotKind {
        match self {
            Self::Fr3(_) => RobotKind::Fr3,
            Self::Ur5(_) => RobotKind::Ur5,
        }
    }

    /// Number of joints: 7 or 6.
    pub fn joints(&self) -> usize {
        self.kind().joints()
    }

    /// The joint configuration the arm was built at (its home pose), rad.
    pub fn home(&self) -> Vec<f64> {
        match self {
            Self::Fr3(a) => a.home().as_slice().to_vec(),
            Self::Ur5(a) => a.home().as_slice().to_vec(),
        }
    }

    /// Reset to joint configuration `q` at rest (`q.len()` must be
    /// [`AnyArm::joints`]); see [`crate::arm::SimArm::reset`].
    pub fn reset(&mut self, q: &[f64]) -> Result<()> {
        if q.len() != self.joints() {
            return Err(Error::InvalidParameter {
                name: "q",
                value: format!("{} joint values", q.len()),
                reason: format!("the {} has {} joints", self.kind(), self.joints()),
            });
        }
        match self {
            Self::Fr3(a) => a.reset(&nalgebra::SVector::from_column_slice(q)),
            Self::Ur5(a) => a.reset(&nalgebra::SVector::from_column_slice(q)),
        }
    }

    /// Back to rest with the TCP at `tcp_to_base` (base frame), by a
    /// joint-space move from home ([`crate::arm::SimArm::reset_to`]).
    pub fn reset_to(&mut self, tcp_to_base: &Pose) -> Result<()> {
        match self {
            Self::Fr3(a) => a.reset_to(tcp_to_base),
            Self::Ur5(a) => a.reset_to(tcp_to_base),
        }
    }

    /// Reset to the home pose at rest.
    pub fn reset_home(&mut self) -> Result<()> {
        match self {
            Self::Fr3(a) => {
                let home = a.home();
                a.reset(&home)
            }
            Self::Ur5(a) => {
                let home = a.home();
                a.reset(&home)
            }
        }
    }

    /// Inject `plan`'s faults from the next tick on (see [`crate::faults`]).
    pub fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        match self {
            Self::Fr3(a) => a.set_faults(plan),
            Self::Ur5(a) => a.set_faults(plan),
        }
    }

    /// The controller and its gains, as recorded in episode metadata.
    pub fn controller_info(&self) -> ControllerInfo {
        match self {
            Self::Fr3(a) => a.controller().info(),
            Self::Ur5(a) => a.controller().info(),
        }
    }

    /// The hardware unit.
    pub fn unit(&self) -> &HardwareUnit {
        match self {
            Self::Fr3(a) => a.unit(),
            Self::Ur5(a) => a.unit(),
        }
    }

    /// The FR3, if this is one.
    pub fn as_fr3_mut(&mut self) -> Option<&mut Fr3Arm> {
        match self {
            Self::Fr3(a) => Some(a),
            Self::Ur5(_) => None,
        }
    }

    /// The UR5, if this is one.
    pub fn as_ur5_mut(&mut self) -> Option<&mut Ur5Arm> {
        match self {
            Self::Ur5(a) => Some(a),
            Self::Fr3(_) => None,
        }
    }
}

impl Arm for AnyArm {
    type Obs = AnyArmObs;

    fn tcp_to_base(&self) -> Pose {
        match self {
            Self::Fr3(a) => a.tcp_to_base(),
            Self::Ur5(a) => a.tcp_to_base(),
        }
    }

    fn limits(&self) -> CommandLimits {
        match self {
            Self::Fr3(a) => a.limits(),
            Self::Ur5(a) => a.limits(),
        }
    }

    fn control_rate_hz(&self) -> f64 {
        match self {
            Self::Fr3(a) => a.control_rate_hz(),
            Self::Ur5(a) => a.control_rate_hz(),
        }
    }

    fn step(&mut self, command: &Vec6, gripper_target: f64) -> space_core::Result<ArmTick> {
        match self {
            Self::Fr3(a) => a.step(command, gripper_target),
            Self::Ur5(a) => a.step(command, gripper_target),
        }
    }

    fn observe(&mut self) -> space_core::Result<AnyArmObs> {
        Ok(match self {
            Self::Fr3(a) => AnyArmObs::Fr3(a.observe()?),
            Self::Ur5(a) => AnyArmObs::Ur5(a.observe()?),
        })
    }
}

impl Embodiment for AnyArm {
    fn scene(&self) -> &dyn Scene {
        match self {
            Self::Fr3(a) => a.scene(),
            Self::Ur5(a) => a.scene(),
        }
    }

    fn set_layout(&mut self, objects: &[Pose], fixtures: &[Pose]) -> Result<()> {
        match self {
            Self::Fr3(a) => a.set_layout(objects, fixtures),
            Self::Ur5(a) => a.set_layout(objects, fixtures),
        }
    }

    fn reset_episode(&mut self, seed: u64, start: &Pose) -> Result<()> {
        match self {
            Self::Fr3(a) => a.reset_episode(seed, start),
            Self::Ur5(a) => a.reset_episode(seed, start),
        }
    }

    fn joint_positions(&self, out: &mut Vec<f64>) {
        match self {
            Self::Fr3(a) => a.joint_positions(out),
            Self::Ur5(a) => a.joint_positions(out),
        }
    }

    fn finger_width(&self) -> f64 {
        match self {
            Self::Fr3(a) => a.finger_width(),
            Self::Ur5(a) => a.finger_width(),
        }
    }

    fn link_poses(&self, out: &mut Vec<Pose>) {
        match self {
            Self::Fr3(a) => a.link_poses(out),
            Self::Ur5(a) => a.link_poses(out),
        }
    }

    fn info(&self) -> EmbodimentInfo {
        match self {
            Self::Fr3(a) => a.info(),
            Self::Ur5(a) => a.info(),
        }
    }

    fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        AnyArm::set_faults(self, plan)
    }

    fn fault_events(&self) -> &[FaultEvent] {
        match self {
            Self::Fr3(a) => a.fault_events(),
            Self::Ur5(a) => a.fault_events(),
        }
    }
}

/// A task on the FR3 or the UR5 (see the [module docs](self)).
pub type AnyTaskEnv = TaskEnv<AnyArm>;

impl TaskEnv<AnyArm> {
    /// `task` on the `kind` robot for `spec` (always the rapier plant, with
    /// the task's scene), reset to the task's first evaluation layout.
    pub fn on(kind: RobotKind, task: Task, spec: &ArmSpec) -> Result<Self> {
        let arm = AnyArm::in_scene(kind, spec, task.scene())?;
        Self::new(arm, task)
    }

    /// Which robot the task runs on.
    pub fn robot(&self) -> RobotKind {
        self.embodiment().kind()
    }

    /// Run the calibration motion from the shared nominal start pose
    /// ([`crate::tasks::start::nominal_start`]) in the current layout
    /// (resetting the arm there before each trajectory) and fit the
    /// adapter; see [`crate::replay::calibrate`].
    pub fn calibrate<R: Rng + ?Sized>(
        &mut self,
        calib: &ValidCalibParams,
        adapter: ValidAdapterParams,
        rng: &mut R,
    ) -> Result<(ActionAdapter, CalibrationData)> {
        let start = crate::tasks::start::nominal_start();
        crate::replay::calibrate(self.embodiment_mut(), calib, adapter, rng, |a, _| {
            a.reset_to(&start)
                .map_err(|e| space_core::Error::arm_fault("the reset to the start pose", e))
        })
    }

    /// Inject `plan`'s faults into the following rollouts (not into a
    /// calibration already done).
    pub fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        self.embodiment_mut().set_faults(plan)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn kinds_name_their_robot_and_joints() {
        assert_eq!(RobotKind::Fr3.name(), "fr3");
        assert_eq!(RobotKind::Ur5.to_string(), "ur5");
        assert_eq!(RobotKind::Fr3.joints(), 7);
        assert_eq!(RobotKind::Ur5.joints(), 6);
        assert_eq!(
            serde_json::to_string(&RobotKind::ALL).unwrap(),
            r#"["fr3","ur5"]"#
        );
    }

    #[test]
    fn a_wrong_joint_count_is_refused() {
        let mut arm = AnyArm::new(RobotKind::Ur5, &ArmSpec::default()).unwrap();
        assert_eq!(arm.home().len(), 6);
        assert!(arm.reset(&[0.0; 7]).is_err());
        let home = arm.home();
        arm.reset(&home).unwrap();
    }
}
