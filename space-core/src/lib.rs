#![doc = include_str!("../README.md")]
#![forbid(unsafe_code)]

pub mod adapter;
pub mod calib;
pub mod dataset;
mod error;
pub mod exec;
pub mod interfaces;
pub mod linear_arm;
pub mod pose;
pub mod range;
pub mod relabel;
pub mod util;

pub use adapter::{
    ActionAdapter, AdapterParams, CalibrationFit, LeastSquares, UpdateRule, ValidAdapterParams,
};
pub use error::{Error, ErrorChain, Result};
pub use interfaces::{Action, ActionTarget, Arm, ArmTick, CommandLimits, Policy};
pub use pose::{CartesianDelta, EulerXyz, Pose, RotationConvention};
pub use range::RangeSpec;

/// A 6-vector `[lin x, y, z, ang x, y, z]` in the base frame: a Cartesian delta
/// command or a Cartesian state delta in flat form (metres, radians).
pub type Vec6 = nalgebra::Vector6<f64>;
/// A 6×6 matrix (the adapter's `W`).
pub type Mat6 = nalgebra::Matrix6<f64>;
