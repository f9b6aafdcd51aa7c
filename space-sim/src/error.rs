//! The one error type of `space-sim`.

use std::path::PathBuf;

/// Everything that can go wrong in `space-sim`.
///
/// Errors about a robot description carry `path`: the URDF file, or a
/// `<…>`-bracketed name such as `<embedded fr3.urdf>` for descriptions loaded
/// from a string. `element` names the offending URDF element in words, e.g.
/// ``joint `fr3_joint4` <limit>`` or ``link `fr3_link7` <inertial>``.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// Reading a file failed. The message names the file; the I/O error is
    /// the [`source`](std::error::Error::source) (not repeated in the
    /// message, so a printed error chain shows it once).
    #[error("{}: cannot read", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying I/O error.
        #[source]
        source: std::io::Error,
    },
    /// The file is not well-formed XML, or not a URDF `<robot>` that can be
    /// parsed (a missing required element or attribute, a number that does
    /// not parse).
    #[error("{}: malformed URDF at {element}: {message}", path.display())]
    MalformedUrdf {
        /// The URDF file.
        path: PathBuf,
        /// Where: the element (and line:column when known).
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A joint `type` that is not a URDF joint type, or one the serial-chain
    /// model cannot represent (`floating`, `planar`, `spherical`) inside the
    /// modelled subtree.
    #[error("{}: joint `{joint}` has joint type `{joint_type}`: {message}", path.display())]
    UnsupportedJointType {
        /// The URDF file.
        path: PathBuf,
        /// The joint's name.
        joint: String,
        /// The type as written in the file.
        joint_type: String,
        /// Why it is rejected.
        message: String,
    },
    /// An element refers to a link that is not defined.
    #[error("{}: {element} refers to link `{link}`, which is not defined", path.display())]
    MissingLink {
        /// The URDF file.
        path: PathBuf,
        /// The referring element (a joint's `<parent>`/`<child>`, or the
        /// requested chain base / flange / TCP).
        element: String,
        /// The missing link's name.
        link: String,
    },
    /// An element refers to a joint that is not defined.
    #[error("{}: {element} refers to joint `{joint}`, which is not defined", path.display())]
    MissingJoint {
        /// The URDF file.
        path: PathBuf,
        /// The referring element (e.g. a `<mimic>`).
        element: String,
        /// The missing joint's name.
        joint: String,
    },
    /// Two links or two joints share a name.
    #[error("{}: duplicate {kind} name `{name}`", path.display())]
    DuplicateName {
        /// The URDF file.
        path: PathBuf,
        /// `"link"` or `"joint"`.
        kind: &'static str,
        /// The repeated name.
        name: String,
    },
    /// The links and joints do not form one tree with the requested chain in
    /// it: a cycle, a link with two parent joints, several roots, a TCP that
    /// is not below the base, an arm joint after the flange.
    #[error("{}: {element}: {message}", path.display())]
    Topology {
        /// The URDF file.
        path: PathBuf,
        /// Where (a link, a joint, or the chain).
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A link's mass is negative or non-finite, or a moving link of the arm
    /// has no mass.
    #[error("{}: {element}: mass {mass} kg: {message}", path.display())]
    InvalidMass {
        /// The URDF file.
        path: PathBuf,
        /// The link (``link `x` <inertial><mass>``).
        element: String,
        /// The mass found, kg.
        mass: f64,
        /// What is wrong.
        message: String,
    },
    /// A link's inertia tensor is not symmetric positive definite, violates
    /// the triangle inequality of principal moments, or is non-finite.
    #[error("{}: {element}: {message}", path.display())]
    InvalidInertia {
        /// The URDF file.
        path: PathBuf,
        /// The link (``link `x` <inertial><inertia>``).
        element: String,
        /// What is wrong, with the principal moments found.
        message: String,
    },
    /// A joint's limits are missing or absurd (lower ≥ upper, non-finite,
    /// non-positive velocity or effort, implausibly large).
    #[error("{}: {element}: {message}", path.display())]
    InvalidLimit {
        /// The URDF file.
        path: PathBuf,
        /// The joint (``joint `x` <limit>``).
        element: String,
        /// What is wrong.
        message: String,
    },
    /// A construct the robot model does not support (a mimic joint in the
    /// arm chain).
    #[error("{}: {element}: {message}", path.display())]
    Unsupported {
        /// The URDF file.
        path: PathBuf,
        /// Where.
        element: String,
        /// What is not supported.
        message: String,
    },
    /// A fixed-size nominal model was requested for the wrong number of joints.
    #[error("robot `{robot}` has {found} arm joints, a {expected}-joint model was requested")]
    DofMismatch {
        /// The robot's name.
        robot: String,
        /// The compile-time DoF asked for.
        expected: usize,
        /// The robot's DoF.
        found: usize,
    },
    /// A named preset (hardware unit, controller, robot) does not exist.
    #[error("unknown {kind} `{name}`; known: {known}")]
    UnknownPreset {
        /// What kind of preset.
        kind: &'static str,
        /// The name asked for.
        name: String,
        /// The names that exist.
        known: &'static str,
    },
    /// A hardware unit description is inconsistent or out of range.
    #[error("hardware unit `{unit}`: `{field}` {reason}")]
    InvalidUnit {
        /// The unit's name.
        unit: String,
        /// The offending field.
        field: &'static str,
        /// What is wrong.
        reason: String,
    },
    /// A user-set parameter is out of its valid range.
    #[error("invalid parameter `{name}` = {value}: {reason}")]
    InvalidParameter {
        /// The parameter, as the config field is spelled.
        name: &'static str,
        /// The value, formatted.
        value: String,
        /// Why it is rejected and what is allowed.
        reason: String,
    },
    /// The simulation diverged (NaN or runaway state); the episode ends here.
    #[error("simulation diverged at t = {time:.3} s: {reason}")]
    Diverged {
        /// Simulated time, s.
        time: f64,
        /// What was detected.
        reason: String,
    },
    /// The differential-IK QP was built for a joint count it does not
    /// support (0, or above [`MAX_JOINTS`](crate::diffik_qp::MAX_JOINTS)).
    #[error("joint count {count} is outside 1..={max}", max = crate::diffik_qp::MAX_JOINTS)]
    InvalidJointCount {
        /// The joint count asked for.
        count: usize,
    },
    /// A [`DiffIkParams`](crate::diffik_qp::DiffIkParams) field is out of
    /// range.
    #[error("invalid diff-IK parameter `{field}`: {reason}")]
    InvalidDiffIkParameter {
        /// The offending field.
        field: &'static str,
        /// What is wrong with it.
        reason: &'static str,
    },
    /// The joint limits given to the differential-IK QP are inconsistent.
    #[error("invalid joint limits at joint {joint}: {reason}")]
    InvalidJointLimits {
        /// Joint index (0-based).
        joint: usize,
        /// What is wrong.
        reason: &'static str,
    },
    /// An input of the differential-IK QP has the wrong shape.
    #[error("dimension mismatch for {what}: expected {expected}, got {got}")]
    DimensionMismatch {
        /// Which input.
        what: &'static str,
        /// The expected size.
        expected: usize,
        /// The size received.
        got: usize,
    },
    /// An input of the differential-IK QP contains NaN or ±∞.
    #[error("non-finite value in {what} at index {index}")]
    NonFinite {
        /// Which input.
        what: &'static str,
        /// Flat index of the first bad element (column-major for the Jacobian).
        index: usize,
    },
    /// Finite inputs whose intermediate results overflow (|J| or |dx| near
    /// `f64::MAX` in the differential-IK QP's normal equations).
    #[error("{what} overflow (inputs too large)")]
    Overflow {
        /// What overflowed.
        what: &'static str,
    },
    /// The QP solver (clarabel) rejected the problem setup or a data update
    /// (a bug in `diffik_qp`).
    #[error("clarabel: {reason}")]
    QpSolver {
        /// What was rejected.
        reason: &'static str,
    },
    /// An error from `space-core` (adapter, calibration, datasets).
    #[error(transparent)]
    Core(#[from] space_core::Error),
}

/// `Result` with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

#[cfg(test)]
mod tests {
    use super::*;

    /// The chain as anyhow's `{:#}` prints it: each error's message, then
    /// its sources', joined by ": ".
    fn chain(e: &dyn std::error::Error) -> String {
        let mut out = e.to_string();
        let mut cur = e.source();
        while let Some(s) = cur {
            out.push_str(": ");
            out.push_str(&s.to_string());
            cur = s.source();
        }
        out
    }

    #[test]
    fn an_io_error_chain_prints_its_cause_once() {
        let e = Error::Io {
            path: PathBuf::from("/robots/arm.urdf"),
            source: std::io::Error::new(std::io::ErrorKind::NotFound, "disk on fire"),
        };
        let printed = chain(&e);
        assert_eq!(printed.matches("disk on fire").count(), 1, "{printed}");
        assert_eq!(printed, "/robots/arm.urdf: cannot read: disk on fire");
        // The message alone names the file, not the cause.
        assert!(!e.to_string().contains("disk on fire"));
    }

    #[test]
    fn a_core_error_is_transparent_and_printed_once() {
        let core = space_core::Error::arm_fault("a control tick", "joint 3 overheated");
        let e = Error::from(core);
        let printed = chain(&e);
        assert_eq!(
            printed.matches("joint 3 overheated").count(),
            1,
            "{printed}"
        );
    }

    #[test]
    fn diff_ik_messages_are_unchanged_by_the_fold() {
        let cases = [
            (
                Error::InvalidJointCount { count: 8 },
                "joint count 8 is outside 1..=7",
            ),
            (
                Error::InvalidDiffIkParameter {
                    field: "dt",
                    reason: "must be finite and > 0",
                },
                "invalid diff-IK parameter `dt`: must be finite and > 0",
            ),
            (
                Error::Overflow {
                    what: "normal equations",
                },
                "normal equations overflow (inputs too large)",
            ),
            (
                Error::QpSolver {
                    reason: "settings rejected",
                },
                "clarabel: settings rejected",
            ),
        ];
        for (e, text) in cases {
            assert_eq!(e.to_string(), text);
            assert!(std::error::Error::source(&e).is_none());
        }
    }
}
