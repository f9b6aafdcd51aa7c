//! Ready-made simulated arms: the FR3 and the UR5 with their controllers,
//! hardware units, plant and command interface, from one [`ArmSpec`].

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::arm::{SimArm, SimArmConfig, FR3_HOME, UR5_HOME};
use crate::controller::{AnyController, Controller, ControllerKind};
use crate::model::{GripperInertia, NominalModel, RobotModel};
use crate::plant::{JointPlant, NominalPlant, Payload, FR3_ARMATURE, UR5_ARMATURE};
use crate::rapier::{RapierPlant, RapierPlantConfig};
use crate::{HardwareUnit, Result};

/// Which physics runs the arm.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PlantKind {
    /// The nominal rigid-body model integrated directly (with the unit's
    /// friction, gains and the rotor armature; no contacts). Fast and exact.
    #[default]
    Nominal,
    /// The true plant: rapier multibody with the unit's friction, actuator
    /// gains and mass errors, armature, a table, contacts.
    Rapier,
}

/// Either plant, chosen at run time.
// One per arm; never moved in a loop.
#[allow(clippy::large_enum_variant)]
pub enum AnyPlant<const N: usize> {
    /// [`NominalPlant`].
    Nominal(NominalPlant<N>),
    /// [`RapierPlant`].
    Rapier(RapierPlant<N>),
}

impl<const N: usize> AnyPlant<N> {
    fn inner(&self) -> &dyn JointPlant<N> {
        match self {
            Self::Nominal(p) => p,
            Self::Rapier(p) => p,
        }
    }
    fn inner_mut(&mut self) -> &mut dyn JointPlant<N> {
        match self {
            Self::Nominal(p) => p,
            Self::Rapier(p) => p,
        }
    }
    /// The rapier plant, if this is one (scene objects, contacts).
    pub fn rapier(&self) -> Option<&RapierPlant<N>> {
        match self {
            Self::Rapier(p) => Some(p),
            Self::Nominal(_) => None,
        }
    }
    /// The rapier plant, mutably, if this is one.
    pub fn rapier_mut(&mut self) -> Option<&mut RapierPlant<N>> {
        match self {
            Self::Rapier(p) => Some(p),
            Self::Nominal(_) => None,
        }
    }
}

impl<const N: usize> JointPlant<N> for AnyPlant<N> {
    fn dt(&self) -> f64 {
        self.inner().dt()
    }
    fn time(&self) -> f64 {
        self.inner().time()
    }
    fn q(&self) -> SVector<f64, N> {
        self.inner().q()
    }
    fn qd(&self) -> SVector<f64, N> {
        self.inner().qd()
    }
    fn step(&mut self, tau: &SVector<f64, N>) -> Result<()> {
        self.inner_mut().step(tau)
    }
    fn reset(&mut self, q: &SVector<f64, N>) -> Result<()> {
        self.inner_mut().reset(q)
    }
    fn set_payload(&mut self, payload: Option<Payload>) -> Result<()> {
        self.inner_mut().set_payload(payload)
    }
    fn set_gripper_target(&mut self, target: f64) {
        self.inner_mut().set_gripper_target(target)
    }
    fn gripper_width(&self) -> Option<f64> {
        self.inner().gripper_width()
    }
    fn holds_object(&self) -> bool {
        self.inner().holds_object()
    }
    fn slip_grasp(&mut self) -> bool {
        self.inner_mut().slip_grasp()
    }
}

/// Everything that defines one simulated arm setting.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ArmSpec {
    /// Controller. Default: DROID-style (FR3) / QP diff-IK (UR5).
    pub controller: Option<ControllerKind>,
    /// Hardware unit. Default: the robot's unit 1.
    pub unit: Option<HardwareUnit>,
    /// Policy rate, Hz. Default 15.
    pub control_rate_hz: f64,
    /// Proportional-gain scale (damping held). Default 1.
    pub kp_scale: f64,
    /// Damping-gain scale (stiffness held). Default 1.
    pub kd_scale: f64,
    /// Payload at the TCP. Default none.
    pub payload: Option<Payload>,
    /// Sensor-noise seed. Default 0.
    pub seed: u64,
    /// Physics step, s. Default 0.001.
    pub dt: f64,
    /// Which physics. Default nominal.
    pub plant: PlantKind,
}

impl Default for ArmSpec {
    fn default() -> Self {
        Self {
            controller: None,
            unit: None,
            control_rate_hz: 15.0,
            kp_scale: 1.0,
            kd_scale: 1.0,
            payload: None,
            seed: 0,
            dt: 0.001,
            plant: PlantKind::Nominal,
        }
    }
}

/// The simulated FR3.
pub type Fr3Arm = SimArm<7, AnyPlant<7>, AnyController<7>>;
/// The simulated UR5.
pub type Ur5Arm = SimArm<6, AnyPlant<6>, AnyController<6>>;

fn build<const N: usize>(
    model: &RobotModel,
    spec: &ArmSpec,
    default_controller: ControllerKind,
    default_unit: HardwareUnit,
    armature: &[f64],
    home: [f64; N],
    scene: Option<RapierPlantConfig>,
) -> Result<SimArm<N, AnyPlant<N>, AnyController<N>>> {
    let nominal: NominalModel<N> = model.nominal(GripperInertia::Included)?;
    let unit = spec.unit.clone().unwrap_or(default_unit);
    let mut plant = match (spec.plant, scene) {
        (PlantKind::Nominal, None) => AnyPlant::Nominal(
            NominalPlant::new(nominal.clone(), unit.clone(), spec.dt)?.with_armature(armature)?,
        ),
        (_, scene) => {
            let config = RapierPlantConfig {
                dt: spec.dt,
                armature: armature.to_vec(),
                ..scene.unwrap_or_default()
            };
            AnyPlant::Rapier(RapierPlant::new(model, unit.clone(), config)?)
        }
    };
    plant.set_payload(spec.payload)?;
    let mut controller =
        AnyController::new(spec.controller.unwrap_or(default_controller), &nominal)?;
    controller.set_kp_scale(spec.kp_scale)?;
    controller.set_kd_scale(spec.kd_scale)?;
    let config = SimArmConfig {
        control_rate_hz: spec.control_rate_hz,
        seed: spec.seed,
        ..Default::default()
    };
    SimArm::new(
        plant,
        controller,
        nominal,
        unit,
        config,
        &SVector::from(home),
    )
}

/// The FR3 for `spec`, at its home pose.
///
/// ```
/// use space_core::Arm;
/// let arm = space_sim::robots::fr3(&Default::default())?;
/// assert!((arm.tcp_to_base().position.z - 0.487).abs() < 1e-3);
/// # Ok::<(), space_sim::Error>(())
/// ```
pub fn fr3(spec: &ArmSpec) -> Result<Fr3Arm> {
    build(
        &RobotModel::fr3()?,
        spec,
        ControllerKind::Droid,
        HardwareUnit::fr3_unit_1(),
        &FR3_ARMATURE,
        FR3_HOME,
        None,
    )
}

/// The FR3 for `spec` on the rapier plant with the scene `scene` (table,
/// fixtures, objects, gripper settings; its `dt` and `armature` are replaced
/// by the spec's physics step and the FR3's armature), at its home pose.
/// `spec.plant` is ignored: a scene needs the rapier plant.
pub fn fr3_in(spec: &ArmSpec, scene: RapierPlantConfig) -> Result<Fr3Arm> {
    build(
        &RobotModel::fr3()?,
        spec,
        ControllerKind::Droid,
        HardwareUnit::fr3_unit_1(),
        &FR3_ARMATURE,
        FR3_HOME,
        Some(scene),
    )
}

/// The UR5 for `spec`, at its home pose.
pub fn ur5(spec: &ArmSpec) -> Result<Ur5Arm> {
    build(
        &RobotModel::ur5()?,
        spec,
        ControllerKind::Ur5,
        HardwareUnit::ur5_unit_1(),
        &UR5_ARMATURE,
        UR5_HOME,
        None,
    )
}

/// The UR5 for `spec` on the rapier plant with the scene `scene` (see
/// [`fr3_in`]), at its home pose.
pub fn ur5_in(spec: &ArmSpec, scene: RapierPlantConfig) -> Result<Ur5Arm> {
    build(
        &RobotModel::ur5()?,
        spec,
        ControllerKind::Ur5,
        HardwareUnit::ur5_unit_1(),
        &UR5_ARMATURE,
        UR5_HOME,
        Some(scene),
    )
}
