//! Ready-made simulated arms: the FR3 and the UR5 with their controllers,
//! hardware units, plant and command interface, from one [`ArmSpec`].

use nalgebra::SVector;
use serde::{Deserialize, Serialize};

use crate::arm::{SimArm, SimArmConfig, FR3_HOME, UR5_HOME};
use crate::controller::{AnyController, Controller, ControllerKind};
use crate::model::{GripperInertia, NominalModel, RobotModel};
use crate::plant::{JointPlant, NominalPlant, Payload, FR3_ARMATURE, UR5_ARMATURE};
use crate::rapier::{RapierPlant, RapierPlantConfig};
use crate::unit::UnitPreset;
use crate::{Error, HardwareUnit, Result};
use space_core::RangeSpec;

/// The simulated robot models.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RobotKind {
    /// The Franka Research 3 (7 joints, torque-controlled): [`fr3`].
    Fr3,
    /// The UR5 (6 joints, position-controlled servos): [`ur5`].
    Ur5,
}

impl RobotKind {
    /// Every model, in [`RobotKind::NAMES`] order.
    pub const ALL: [RobotKind; 2] = [Self::Fr3, Self::Ur5];

    /// The models' names (as serialised and on the command line).
    pub const NAMES: &'static [&'static str] = &["fr3", "ur5"];

    /// The model's name, e.g. `"fr3"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The model's hardware unit 1 (the default unit).
    pub fn default_unit(self) -> UnitPreset {
        match self {
            Self::Fr3 => UnitPreset::Fr3Unit1,
            Self::Ur5 => UnitPreset::Ur5Unit1,
        }
    }

    /// The model's default controller.
    pub fn default_controller(self) -> ControllerKind {
        match self {
            Self::Fr3 => ControllerKind::Droid,
            Self::Ur5 => ControllerKind::Ur5,
        }
    }

    /// Whether `controller` drives this model (the DROID and OSC
    /// controllers the FR3, the QP diff-IK controller the UR5).
    pub fn supports(self, controller: ControllerKind) -> bool {
        matches!(
            (self, controller),
            (Self::Fr3, ControllerKind::Droid | ControllerKind::Osc)
                | (Self::Ur5, ControllerKind::Ur5)
        )
    }
}

impl std::fmt::Display for RobotKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for RobotKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|r| r.name() == s)
            .ok_or_else(|| Error::UnknownPreset {
                kind: "robot",
                name: s.into(),
                known: "fr3, ur5",
            })
    }
}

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

impl PlantKind {
    /// Every plant, in [`PlantKind::NAMES`] order.
    pub const ALL: [PlantKind; 2] = [Self::Nominal, Self::Rapier];

    /// The plants' names (as serialised and on the command line).
    pub const NAMES: &'static [&'static str] = &["nominal", "rapier"];

    /// The plant's name, e.g. `"rapier"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::fmt::Display for PlantKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for PlantKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| Error::UnknownPreset {
                kind: "plant",
                name: s.into(),
                known: "nominal, rapier",
            })
    }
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
    fn set_friction_scale(&mut self, scale: f64) {
        self.inner_mut().set_friction_scale(scale)
    }
    fn set_contact_friction_scale(&mut self, scale: f64) {
        if let Self::Rapier(p) = self {
            p.set_object_friction_scale(scale)
        }
    }
}

/// Everything that defines one simulated arm setting. Validate with
/// [`ArmSpec::check`] (building the arm does).
///
/// ```
/// use space_sim::robots::{ArmSpec, PlantKind};
/// let spec = ArmSpec::default().with_rate_hz(30.0).with_seed(7).with_plant(PlantKind::Rapier);
/// assert_eq!((spec.config.control_rate_hz, spec.config.seed), (30.0, 7));
/// spec.check()?;
/// # Ok::<(), space_sim::Error>(())
/// ```
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ArmSpec {
    /// Controller. Default: DROID-style (FR3) / QP diff-IK (UR5).
    pub controller: Option<ControllerKind>,
    /// Hardware unit. Default: the robot's unit 1.
    pub unit: Option<HardwareUnit>,
    /// The command interface: policy rate (default 15 Hz, range (0, 100]
    /// Hz), command clip, sensor-noise seed (default 0), workspace box.
    /// Serialised inline (`control_rate_hz`, `seed`, ... beside the other
    /// fields).
    #[serde(flatten)]
    pub config: SimArmConfig,
    /// Proportional-gain scale (damping held). Default 1, range
    /// [`ArmSpec::GAIN_SCALE`] = (0, 20].
    pub kp_scale: f64,
    /// Damping-gain scale (stiffness held). Default 1, range
    /// [`ArmSpec::GAIN_SCALE`] = (0, 20].
    pub kd_scale: f64,
    /// Payload at the TCP. Default none; its mass in
    /// [`ArmSpec::PAYLOAD_KG`] = [0, 5] kg.
    pub payload: Option<Payload>,
    /// Physics step, s. Default 0.001 (checked by the plant).
    pub dt: f64,
    /// Which physics. Default nominal.
    pub plant: PlantKind,
}

impl Default for ArmSpec {
    fn default() -> Self {
        Self {
            controller: None,
            unit: None,
            config: SimArmConfig::default(),
            kp_scale: 1.0,
            kd_scale: 1.0,
            payload: None,
            dt: 0.001,
            plant: PlantKind::Nominal,
        }
    }
}

impl ArmSpec {
    /// Valid gain scales (`kp_scale`, `kd_scale`).
    pub const GAIN_SCALE: RangeSpec<f64> = crate::controller::GAIN_SCALE;
    /// Valid payload masses, kg.
    pub const PAYLOAD_KG: RangeSpec<f64> = RangeSpec::new(0.0, 5.0).unit("kg");

    /// This spec with policy rate `hz`.
    pub fn with_rate_hz(mut self, hz: f64) -> Self {
        self.config.control_rate_hz = hz;
        self
    }

    /// This spec with sensor-noise seed `seed`.
    pub fn with_seed(mut self, seed: u64) -> Self {
        self.config.seed = seed;
        self
    }

    /// This spec on hardware unit `unit`.
    pub fn with_unit(mut self, unit: HardwareUnit) -> Self {
        self.unit = Some(unit);
        self
    }

    /// This spec on plant `plant`.
    pub fn with_plant(mut self, plant: PlantKind) -> Self {
        self.plant = plant;
        self
    }

    /// Check every range that does not depend on the robot model: the
    /// interface settings ([`SimArmConfig::check`]), the gain scales and
    /// the payload mass.
    pub fn check(&self) -> Result<()> {
        self.config.check()?;
        Self::GAIN_SCALE.check("kp_scale", self.kp_scale)?;
        Self::GAIN_SCALE.check("kd_scale", self.kd_scale)?;
        if let Some(p) = &self.payload {
            Self::PAYLOAD_KG.check("payload", p.mass)?;
        }
        Ok(())
    }
}

/// The simulated FR3.
pub type Fr3Arm = SimArm<7, AnyPlant<7>, AnyController<7>>;
/// The simulated UR5.
pub type Ur5Arm = SimArm<6, AnyPlant<6>, AnyController<6>>;

fn build<const N: usize>(
    model: &RobotModel,
    spec: &ArmSpec,
    robot: RobotKind,
    armature: &[f64],
    home: [f64; N],
    scene: Option<RapierPlantConfig>,
) -> Result<SimArm<N, AnyPlant<N>, AnyController<N>>> {
    spec.check()?;
    let nominal: NominalModel<N> = model.nominal(GripperInertia::Included)?;
    let unit = spec
        .unit
        .clone()
        .unwrap_or_else(|| robot.default_unit().unit());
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
    let mut controller = AnyController::new(
        spec.controller.unwrap_or(robot.default_controller()),
        &nominal,
    )?;
    controller.set_kp_scale(spec.kp_scale)?;
    controller.set_kd_scale(spec.kd_scale)?;
    SimArm::new(
        plant,
        controller,
        nominal,
        unit,
        spec.config,
        &SVector::from(home),
    )
}

fn build_fr3(spec: &ArmSpec, scene: Option<RapierPlantConfig>) -> Result<Fr3Arm> {
    let model = RobotModel::fr3()?;
    build(&model, spec, RobotKind::Fr3, &FR3_ARMATURE, FR3_HOME, scene)
}

fn build_ur5(spec: &ArmSpec, scene: Option<RapierPlantConfig>) -> Result<Ur5Arm> {
    let model = RobotModel::ur5()?;
    build(&model, spec, RobotKind::Ur5, &UR5_ARMATURE, UR5_HOME, scene)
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
    build_fr3(spec, None)
}

/// The FR3 for `spec` on the rapier plant with the scene `scene` (table,
/// fixtures, objects, gripper settings; its `dt` and `armature` are replaced
/// by the spec's physics step and the FR3's armature), at its home pose.
/// `spec.plant` is ignored: a scene needs the rapier plant.
pub fn fr3_in(spec: &ArmSpec, scene: RapierPlantConfig) -> Result<Fr3Arm> {
    build_fr3(spec, Some(scene))
}

/// The UR5 for `spec`, at its home pose.
pub fn ur5(spec: &ArmSpec) -> Result<Ur5Arm> {
    build_ur5(spec, None)
}

/// The UR5 for `spec` on the rapier plant with the scene `scene` (see
/// [`fr3_in`]), at its home pose.
pub fn ur5_in(spec: &ArmSpec, scene: RapierPlantConfig) -> Result<Ur5Arm> {
    build_ur5(spec, Some(scene))
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::str::FromStr;

    #[test]
    fn robot_and_plant_names_round_trip() {
        assert_eq!(RobotKind::ALL.len(), RobotKind::NAMES.len());
        for (r, name) in RobotKind::ALL.into_iter().zip(RobotKind::NAMES) {
            assert_eq!(r.to_string(), *name);
            assert_eq!(RobotKind::from_str(name).unwrap(), r);
            assert_eq!(serde_json::to_value(r).unwrap(), *name);
            assert!(r.supports(r.default_controller()));
            assert_eq!(r.default_unit().robot(), Some(r));
        }
        assert!(RobotKind::from_str("kuka").is_err());
        assert_eq!(PlantKind::ALL.len(), PlantKind::NAMES.len());
        for (p, name) in PlantKind::ALL.into_iter().zip(PlantKind::NAMES) {
            assert_eq!(p.to_string(), *name);
            assert_eq!(PlantKind::from_str(name).unwrap(), p);
            assert_eq!(serde_json::to_value(p).unwrap(), *name);
        }
        assert!(PlantKind::from_str("mujoco").is_err());
        assert_eq!(ControllerKind::ALL.len(), ControllerKind::NAMES.len());
        for (c, name) in ControllerKind::ALL.into_iter().zip(ControllerKind::NAMES) {
            assert_eq!(c.to_string(), *name);
            assert_eq!(ControllerKind::from_str(name).unwrap(), c);
            assert_eq!(serde_json::to_value(c).unwrap(), *name);
        }
        assert_eq!(
            ControllerKind::from_str("ur5_qp").unwrap(),
            ControllerKind::Ur5
        );
        assert!(ControllerKind::from_str("pid").is_err());
        assert!(!RobotKind::Ur5.supports(ControllerKind::Droid));
        assert!(!RobotKind::Fr3.supports(ControllerKind::Ur5));
    }

    #[test]
    fn controllers_report_the_info_name_datasets_record() {
        use crate::controller::Controller;
        for c in ControllerKind::ALL {
            let spec = ArmSpec {
                controller: Some(c),
                ..ArmSpec::default()
            };
            let name = if RobotKind::Fr3.supports(c) {
                fr3(&spec).unwrap().controller().info().name
            } else {
                ur5(&spec).unwrap().controller().info().name
            };
            assert_eq!(name, c.info_name());
            assert_eq!(ControllerKind::from_info_name(&name), Some(c));
        }
        assert_eq!(ControllerKind::from_info_name("droid"), None);
    }

    #[test]
    fn spec_ranges() {
        let ok = ArmSpec::default();
        ok.check().unwrap();
        let bad = |s: ArmSpec, field: &str| match s.check() {
            Err(Error::Core(space_core::Error::OutOfRange { name, .. })) => {
                assert_eq!(name, field)
            }
            other => panic!("{field}: {other:?}"),
        };
        for hz in [0.0, -15.0, 100.5, 1e5, f64::NAN, f64::INFINITY] {
            bad(ok.clone().with_rate_hz(hz), "control_rate_hz");
        }
        ok.clone().with_rate_hz(100.0).check().unwrap();
        for k in [0.0, -1.0, 20.5, f64::NAN] {
            bad(
                ArmSpec {
                    kp_scale: k,
                    ..ok.clone()
                },
                "kp_scale",
            );
            bad(
                ArmSpec {
                    kd_scale: k,
                    ..ok.clone()
                },
                "kd_scale",
            );
        }
        for m in [-0.5, 5.5, f64::NAN, 1e9] {
            bad(
                ArmSpec {
                    payload: Some(Payload::solid_box(m, nalgebra::Vector3::repeat(0.05))),
                    ..ok.clone()
                },
                "payload",
            );
        }
        // Building checks the spec too.
        assert!(fr3(&ok.clone().with_rate_hz(0.0)).is_err());
    }

    #[test]
    fn spec_serialises_the_interface_inline() {
        let spec = ArmSpec::default().with_rate_hz(30.0).with_seed(9);
        let v = serde_json::to_value(&spec).unwrap();
        assert_eq!(v["control_rate_hz"], 30.0);
        assert_eq!(v["seed"], 9);
        assert!(v.get("config").is_none());
        // A spec written before the interface settings were nested reads the same.
        let old = r#"{"controller":null,"unit":null,"control_rate_hz":30.0,"kp_scale":2.0,
            "kd_scale":1.0,"payload":null,"seed":9,"dt":0.001,"plant":"rapier"}"#;
        let back: ArmSpec = serde_json::from_str(old).unwrap();
        assert_eq!(
            back,
            ArmSpec {
                kp_scale: 2.0,
                ..spec.with_plant(PlantKind::Rapier)
            }
        );
        let back: ArmSpec = serde_json::from_value(v).unwrap();
        assert_eq!(back.config.seed, 9);
    }
}
