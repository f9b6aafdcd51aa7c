//! Robot / unit / controller flags shared by the simulator subcommands.
//! The library works with [`space_sim::RobotKind`]; [`Robot`] converts.

use crate::usage;
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use space_sim::controller::ControllerKind;
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::HardwareUnit;

/// Which simulated arm, and how it is set up.
#[derive(Debug, Clone, Args, Serialize)]
pub(crate) struct RobotArgs {
    /// Robot model: fr3 or ur5.
    #[arg(long, default_value = "fr3")]
    pub(crate) robot: String,
    /// Hardware unit preset (fr3-unit-1, fr3-unit-2, ur5-unit-1, ideal); default: the robot's unit 1.
    #[arg(long)]
    pub(crate) unit: Option<String>,
    /// Controller: droid or osc (FR3), ur5 (UR5); default: droid / ur5.
    #[arg(long)]
    pub(crate) controller: Option<String>,
    /// Policy (command) rate, Hz.
    #[arg(long, default_value_t = 15.0)]
    pub(crate) rate_hz: f64,
    /// Proportional-gain scale (damping held).
    #[arg(long, default_value_t = 1.0)]
    pub(crate) kp_scale: f64,
    /// Payload held at the TCP, kg (0 = none).
    #[arg(long, default_value_t = 0.0)]
    pub(crate) payload_kg: f64,
    /// Physics: rapier (the true plant, default) or nominal (contact-free, faster).
    #[arg(long, default_value = "rapier")]
    pub(crate) plant: String,
}

/// The two simulated robot models.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub(crate) enum Robot {
    Fr3,
    Ur5,
}

impl From<Robot> for space_sim::RobotKind {
    fn from(r: Robot) -> Self {
        match r {
            Robot::Fr3 => Self::Fr3,
            Robot::Ur5 => Self::Ur5,
        }
    }
}

impl RobotArgs {
    /// Validate the flags into a robot and an [`ArmSpec`].
    pub(crate) fn spec(&self, seed: u64) -> Result<(Robot, ArmSpec)> {
        let robot = match self.robot.as_str() {
            "fr3" => Robot::Fr3,
            "ur5" => Robot::Ur5,
            other => usage!("unknown robot `{other}`: use fr3 or ur5"),
        };
        let unit = match &self.unit {
            Some(name) => match HardwareUnit::preset(name) {
                Ok(u) => Some(u),
                Err(e) => usage!("--unit: {e}"),
            },
            None => None,
        };
        if let Some(u) = &unit {
            let prefix = match robot {
                Robot::Fr3 => "fr3",
                Robot::Ur5 => "ur5",
            };
            if u.name != "ideal" && !u.name.starts_with(prefix) {
                usage!("--unit {} is not a unit of the {prefix}", u.name);
            }
        }
        let controller = match &self.controller {
            Some(c) => match ControllerKind::parse(c) {
                Ok(k) => Some(k),
                Err(e) => usage!("--controller: {e}"),
            },
            None => None,
        };
        match (robot, controller) {
            (Robot::Ur5, Some(ControllerKind::Droid | ControllerKind::Osc)) => {
                usage!("--controller droid/osc are FR3 controllers; the UR5 uses `ur5`")
            }
            (Robot::Fr3, Some(ControllerKind::Ur5)) => {
                usage!("--controller ur5 is the UR5's; the FR3 uses droid or osc")
            }
            _ => {}
        }
        if !(self.rate_hz.is_finite() && self.rate_hz > 0.0 && self.rate_hz <= 100.0) {
            usage!("--rate-hz must be in (0, 100], got {}", self.rate_hz);
        }
        if !(self.kp_scale.is_finite() && self.kp_scale > 0.0 && self.kp_scale <= 20.0) {
            usage!("--kp-scale must be in (0, 20], got {}", self.kp_scale);
        }
        if !(self.payload_kg.is_finite() && (0.0..=5.0).contains(&self.payload_kg)) {
            usage!("--payload-kg must be in [0, 5], got {}", self.payload_kg);
        }
        let plant = match self.plant.as_str() {
            "rapier" => PlantKind::Rapier,
            "nominal" => PlantKind::Nominal,
            other => usage!("unknown --plant `{other}`: use rapier or nominal"),
        };
        let payload = (self.payload_kg > 0.0).then(|| {
            space_sim::plant::Payload::solid_box(
                self.payload_kg,
                nalgebra::Vector3::new(0.05, 0.05, 0.05),
            )
        });
        Ok((
            robot,
            ArmSpec {
                controller,
                unit,
                control_rate_hz: self.rate_hz,
                kp_scale: self.kp_scale,
                payload,
                seed,
                plant,
                ..Default::default()
            },
        ))
    }
}
