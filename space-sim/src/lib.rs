#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod any;
pub mod arm;
pub mod controller;
pub mod diffik_qp;
mod error;
pub mod faults;
pub mod model;
pub mod plant;
pub mod rapier;
pub mod replay;
pub mod robots;
pub mod tasks;
pub mod unit;

pub use any::{AnyArm, AnyArmObs, AnyTaskEnv};
pub use error::{Error, Result};
pub use faults::FaultPlan;
pub use model::{ChainSpec, GripperInertia, NominalModel, RobotModel};
pub use robots::RobotKind;
pub use unit::HardwareUnit;
