//! The interfaces that a simulator, a trainer and a real robot implement.
//!
//! - [`Arm`]: takes a Cartesian delta command per policy tick and reports the
//!   TCP pose, the gripper and the command it actually executed.
//! - [`Policy`]: maps an observation to an action chunk.
//!
//! The executors in [`crate::exec`] are written once over these traits, so a
//! real-robot application gets SPACE execution by implementing [`Arm`].

use crate::{Error, Pose, Result, RotationConvention, Vec6};
use serde::{Deserialize, Serialize};

/// One action of a chunk: a 6-D part (a Cartesian state delta or a Cartesian
/// delta command, `[lin xyz (m); rot xyz (rad)]`, base frame, rotation in the
/// policy's [`RotationConvention`]) and the absolute gripper target.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Action {
    /// 6-D part, base frame: `[lin (m); rot (rad)]`.
    pub motion: Vec6,
    /// Absolute gripper target in [0, 1] (0 open, 1 closed); never adapted.
    pub gripper: f64,
}

/// What a policy's 6-D output means.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ActionTarget {
    /// The achieved Cartesian state delta `p_{t+1} ⊖ p_t` (SPACE).
    StateDelta,
    /// The controller command as the dataset recorded it (the baseline).
    Command,
}

/// Per-tick command limits: the linear and angular parts of a Cartesian delta
/// command are each clipped by norm (docs/controllers.md, DROID's values by default).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CommandLimits {
    /// Largest linear command norm per tick, m. Default 0.075.
    pub lin_max: f64,
    /// Largest angular command norm per tick (rotation-vector norm), rad. Default 0.15.
    pub ang_max: f64,
}

impl Default for CommandLimits {
    fn default() -> Self {
        Self {
            lin_max: 0.075,
            ang_max: 0.15,
        }
    }
}

/// Smallest accepted command limit (m or rad per tick). Far below any real
/// limit, and far above where the norms used to clip underflow: a vector
/// whose squared components underflow has a norm below 3e-154, so it is
/// always within such a limit.
const MIN_LIMIT: f64 = 1e-12;

impl CommandLimits {
    /// Validate the limits themselves: both finite and at least 1e-12 (a
    /// picometre or picoradian per tick).
    pub fn validate(&self) -> Result<()> {
        for (name, v) in [("lin_max", self.lin_max), ("ang_max", self.ang_max)] {
            if !(v.is_finite() && v >= MIN_LIMIT) {
                return Err(Error::InvalidParameter {
                    name,
                    value: v.to_string(),
                    reason: format!("a command limit must be finite and >= {MIN_LIMIT:e}"),
                });
            }
        }
        Ok(())
    }

    /// The command if it is within the limits, else [`Error::LimitExceeded`].
    pub fn check(&self, u: &Vec6) -> Result<Vec6> {
        let (lin, ang) = norms(u);
        if !(lin.is_finite() && ang.is_finite()) {
            return Err(Error::NonFinite { what: "command" });
        }
        if lin > self.lin_max {
            return Err(Error::LimitExceeded {
                what: "linear command norm (m)",
                value: lin,
                limit: self.lin_max,
            });
        }
        if ang > self.ang_max {
            return Err(Error::LimitExceeded {
                what: "angular command norm (rad)",
                value: ang,
                limit: self.ang_max,
            });
        }
        Ok(*u)
    }

    /// The command with each part scaled down by norm to its limit (direction
    /// kept). A non-finite part becomes zero, so the result is always finite.
    #[inline]
    pub fn clamp(&self, u: &Vec6) -> Vec6 {
        self.clamp_report(u).0
    }

    /// [`CommandLimits::clamp`] and whether it changed the command.
    #[inline]
    pub fn clamp_report(&self, u: &Vec6) -> (Vec6, bool) {
        // the common case without a square root: both norms within their
        // limits (NaN fails the comparison and takes the full path)
        let lin2 = u[0] * u[0] + u[1] * u[1] + u[2] * u[2];
        let ang2 = u[3] * u[3] + u[4] * u[4] + u[5] * u[5];
        if lin2 <= self.lin_max * self.lin_max && ang2 <= self.ang_max * self.ang_max {
            return (*u, false);
        }
        let (lin, ang) = norms(u);
        if lin <= self.lin_max && ang <= self.ang_max {
            return (*u, false);
        }
        let mut out = *u;
        scale_part(&mut out, 0, lin, self.lin_max);
        scale_part(&mut out, 3, ang, self.ang_max);
        (out, true)
    }

    /// True when `clamp` would change the command.
    pub fn would_clip(&self, u: &Vec6) -> bool {
        let (lin, ang) = norms(u);
        !(lin <= self.lin_max && ang <= self.ang_max)
    }
}

fn norms(u: &Vec6) -> (f64, f64) {
    let lin = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    let ang = (u[3] * u[3] + u[4] * u[4] + u[5] * u[5]).sqrt();
    (lin, ang)
}

fn scale_part(u: &mut Vec6, start: usize, norm: f64, max: f64) {
    if !norm.is_finite() {
        for i in start..start + 3 {
            u[i] = 0.0;
        }
    } else if norm > max {
        let k = max / norm;
        for i in start..start + 3 {
            u[i] *= k;
        }
    }
}

/// What an arm reports after one control tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ArmTick {
    /// The command the arm actually executed this tick (after its own clip),
    /// `[lin (m); rotvec (rad)]`, base frame. The adapter learns from this one.
    pub executed: Vec6,
    /// TCP pose in the base frame at the end of the tick, i.e. `p_{t+1}`,
    /// sampled just before the next command is issued.
    pub tcp_to_base: Pose,
    /// Measured finger opening at the end of the tick, m.
    pub gripper_width: f64,
    /// Time stamp of the `tcp_to_base` sample, ns.
    pub timestamp_ns: u64,
}

/// A robot arm commanded by Cartesian delta commands at the policy rate.
///
/// Contract (docs/controllers.md and docs/conventions.md): at each tick the
/// controller's target becomes `measured TCP pose ⊕ command` (the pose
/// measured at that tick), the arm
/// clips the command by [`Arm::limits`] and reports the command it executed,
/// and the low-level controller tracks the target until the next tick. All
/// poses and commands are at the TCP, in the base frame.
pub trait Arm {
    /// The observation type a policy for this arm consumes (TCP pose plus
    /// whatever the scene provides: object poses, images, ...).
    type Obs;

    /// The current TCP pose in the base frame, `p_t`, sampled just before the
    /// next command is issued.
    fn tcp_to_base(&self) -> Pose;

    /// The arm's command limits (it clips by them in [`Arm::step`]).
    fn limits(&self) -> CommandLimits;

    /// Control (policy) rate, Hz: one [`Arm::step`] lasts `1 / control_rate_hz` s.
    fn control_rate_hz(&self) -> f64;

    /// Advance one control tick with Cartesian delta command `command`
    /// (`[lin (m); rotvec (rad)]`, base frame; clipped by the arm) and absolute
    /// gripper target `gripper_target` in [0, 1].
    fn step(&mut self, command: &Vec6, gripper_target: f64) -> Result<ArmTick>;

    /// The observation at the current tick (for the policy).
    fn observe(&mut self) -> Result<Self::Obs>;
}

/// A policy that maps an observation to an action chunk.
pub trait Policy<O> {
    /// Chunk length H: how many actions [`Policy::act`] writes.
    fn horizon(&self) -> usize;

    /// What the 6-D part of each action means.
    fn target(&self) -> ActionTarget;

    /// How the rotation part of each action is written.
    fn rotation_convention(&self) -> RotationConvention {
        RotationConvention::RotationVector
    }

    /// Write the action chunk for `obs` into `chunk` (length [`Policy::horizon`]).
    /// Called from the control loop: should not allocate.
    fn act(&mut self, obs: &O, chunk: &mut [Action]) -> Result<()>;
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clamp_scales_each_part_by_norm() {
        let lim = CommandLimits::default();
        let u = Vec6::new(0.3, 0.4, 0.0, 0.0, 0.0, 0.05);
        let c = lim.clamp(&u);
        // lin norm 0.5 -> 0.075, direction kept
        assert!((c.fixed_rows::<3>(0).norm() - 0.075).abs() < 1e-15);
        assert!((c[0] / c[1] - 0.75).abs() < 1e-12);
        // ang within limit: untouched
        assert_eq!(c[5], 0.05);
        assert!(lim.would_clip(&u));
        assert!(lim.check(&u).is_err());
        assert_eq!(lim.check(&c).map(|v| v[5]).ok(), Some(0.05));
    }

    #[test]
    fn clamp_non_finite_is_zero() {
        let lim = CommandLimits::default();
        let u = Vec6::new(f64::NAN, 0.0, 0.0, 0.01, f64::INFINITY, 0.0);
        let c = lim.clamp(&u);
        assert!(c.iter().all(|v| *v == 0.0));
        assert!(matches!(lim.check(&u), Err(Error::NonFinite { .. })));
    }

    #[test]
    fn limits_validate() {
        assert!(CommandLimits::default().validate().is_ok());
        let bad = CommandLimits {
            lin_max: -1.0,
            ang_max: 0.1,
        };
        assert!(bad.validate().is_err());
    }

    /// Found by the `adapter_update` fuzzer: a subnormal limit (9e-323) was
    /// accepted, and a command of norm 2e-317 passed it unclipped, its
    /// squared components underflowing to a norm of 0.
    #[test]
    fn tiny_limits_are_refused_and_the_smallest_one_clips() {
        for v in [9e-323, f64::MIN_POSITIVE, 1e-13] {
            let lim = CommandLimits {
                lin_max: 0.1,
                ang_max: v,
            };
            let err = lim.validate().unwrap_err().to_string();
            assert!(err.contains("ang_max") && err.contains(">= 1e-12"), "{err}");
        }
        let lim = CommandLimits {
            lin_max: MIN_LIMIT,
            ang_max: MIN_LIMIT,
        };
        assert!(lim.validate().is_ok());
        let u = Vec6::new(3e-12, -4e-12, 0.0, 1e-160, 1e-160, 0.0);
        let c = lim.clamp(&u);
        let lin = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
        assert!((lin - MIN_LIMIT).abs() <= 1e-15 * MIN_LIMIT, "{lin:e}");
        assert!((c[0] / c[1] + 0.75).abs() < 1e-15, "direction kept");
        // The angular part (norm 1.4e-160) is within the limit.
        assert_eq!((c[3], c[4]), (1e-160, 1e-160));
    }
}
