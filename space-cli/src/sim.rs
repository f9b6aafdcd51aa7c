//! Robot / unit / controller flags shared by the simulator subcommands.
//! The library works with [`space_sim::RobotKind`]; [`Robot`] converts.

use crate::flags::{self, typed, typed_with};
use crate::usage;
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use space_core::adapter::AdapterSetup;
use space_core::range::{CONTROL_RATE_HZ, DEFAULT_CONTROL_RATE_HZ};
use space_sim::arm::SimArmConfig;
use space_sim::controller::ControllerKind;
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::unit::UnitPreset;

/// The two simulated robot models (`space_sim::robots::RobotKind`).
pub(crate) use space_sim::robots::RobotKind as Robot;

/// `--robot`: a robot model, or `hand` (the hand-held gripper, which only
/// `space record` takes).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum RobotFlag {
    /// A simulated arm.
    Model(Robot),
    /// The hand-held gripper.
    Hand,
}

impl std::str::FromStr for RobotFlag {
    type Err = space_sim::Error;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        if s == "hand" {
            Ok(Self::Hand)
        } else {
            s.parse().map(Self::Model)
        }
    }
}

impl std::fmt::Display for RobotFlag {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Model(r) => r.fmt(f),
            Self::Hand => f.write_str("hand"),
        }
    }
}

impl Serialize for RobotFlag {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Which simulated arm, and how it is set up.
#[derive(Debug, Clone, Args, Serialize)]
pub(crate) struct RobotArgs {
    /// Robot model (`space record` also takes `hand`, the hand-held gripper).
    #[arg(long, default_value_t = RobotFlag::Model(Robot::Fr3),
          value_parser = typed_with::<RobotFlag>(Robot::NAMES, &["hand"]))]
    pub(crate) robot: RobotFlag,
    /// Hardware unit preset (`ideal` fits either robot); default: the robot's unit 1.
    #[arg(long, value_parser = typed::<UnitPreset>(UnitPreset::NAMES))]
    pub(crate) unit: Option<UnitPreset>,
    /// Controller: droid or osc (FR3), ur5 (UR5); default: droid / ur5.
    #[arg(long, value_parser = typed_with::<ControllerKind>(ControllerKind::NAMES, &["ur5_qp"]))]
    pub(crate) controller: Option<ControllerKind>,
    #[arg(long, default_value_t = DEFAULT_CONTROL_RATE_HZ,
          help = flags::help("Policy (command) rate, Hz", &CONTROL_RATE_HZ))]
    pub(crate) rate_hz: f64,
    #[arg(long, default_value_t = 1.0,
          help = flags::help("Proportional-gain scale (damping held)", &ArmSpec::GAIN_SCALE))]
    pub(crate) kp_scale: f64,
    #[arg(long, default_value_t = 0.0,
          help = flags::help("Payload held at the TCP, kg (0 = none)", &ArmSpec::PAYLOAD_KG))]
    pub(crate) payload_kg: f64,
    /// Physics: rapier (the true plant, default) or nominal (contact-free, faster).
    #[arg(long, default_value_t = PlantKind::Rapier, value_parser = typed::<PlantKind>(PlantKind::NAMES))]
    pub(crate) plant: PlantKind,
}

/// The fields of [`ArmSpec`] and its parts that [`RobotArgs`] sets, and their flags.
pub(crate) const ARM_FLAGS: &[(&str, &str)] = &[
    ("control_rate_hz", "--rate-hz"),
    ("kp_scale", "--kp-scale"),
    ("payload", "--payload-kg"),
];

impl RobotArgs {
    /// The robot model; a usage error for `--robot hand`.
    pub(crate) fn model(&self) -> Result<Robot> {
        match self.robot {
            RobotFlag::Model(r) => Ok(r),
            RobotFlag::Hand => {
                usage!("--robot hand is the hand-held gripper: only `space record` records with it")
            }
        }
    }

    /// Validate the flags into a robot and an [`ArmSpec`] (checked by
    /// [`ArmSpec::check`]).
    pub(crate) fn spec(&self, seed: u64) -> Result<(Robot, ArmSpec)> {
        let robot = self.model()?;
        if let Some(u) = self.unit {
            if !u.fits(robot) {
                usage!("--unit {u} is not a unit of the {robot}");
            }
        }
        if let Some(c) = self.controller {
            if !robot.supports(c) {
                match robot {
                    Robot::Ur5 => {
                        usage!("--controller droid/osc are FR3 controllers; the UR5 uses `ur5`")
                    }
                    Robot::Fr3 => {
                        usage!("--controller ur5 is the UR5's; the FR3 uses droid or osc")
                    }
                }
            }
        }
        let payload = (self.payload_kg != 0.0).then(|| {
            space_sim::plant::Payload::solid_box(
                self.payload_kg,
                nalgebra::Vector3::new(0.05, 0.05, 0.05),
            )
        });
        let spec = ArmSpec {
            controller: self.controller,
            unit: self.unit.map(UnitPreset::unit),
            config: SimArmConfig {
                control_rate_hz: self.rate_hz,
                seed,
                ..Default::default()
            },
            kp_scale: self.kp_scale,
            payload,
            plant: self.plant,
            ..Default::default()
        };
        spec.check().map_err(|e| flags::usage(e, ARM_FLAGS))?;
        Ok((robot, spec))
    }
}

/// The robot model, unit, controller and control rate of `spec` on `robot`,
/// in the words an adapter file records them (the defaults resolved: unit 1,
/// the robot's default controller).
pub(crate) fn adapter_setup(robot: Robot, spec: &ArmSpec) -> AdapterSetup {
    AdapterSetup {
        robot: robot.name().into(),
        unit: spec
            .unit
            .as_ref()
            .map_or_else(|| robot.unit_1().name, |u| u.name.clone()),
        controller: spec
            .controller
            .unwrap_or(robot.default_controller())
            .name()
            .into(),
        control_rate_hz: spec.config.control_rate_hz,
    }
}
