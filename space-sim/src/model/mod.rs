//! Robot models: a URDF loaded into a serial arm chain ([`RobotModel`]) and
//! the controllers' nominal rigid-body model built from it ([`NominalModel`]).
//!
//! # Frames and conventions
//!
//! * The chain starts at a named **base** link. Every pose, position, vector
//!   and Jacobian the model returns is expressed in the base link's frame
//!   unless its doc says otherwise. Both bundled robots name their
//!   scene-aligned root `base` (z up).
//! * **Bodies.** Body 0 is the base (it never moves). Arm joint `i`
//!   (0-based, `joints[i]`) moves body `i + 1`, whose frame is the URDF frame
//!   of the joint's child link. Links attached to a body through fixed joints
//!   are folded into it; [`LinkInfo::offset`] places them.
//! * **Flange and TCP.** Two named links on the chain, after the last arm
//!   joint: the tool flange and the tool centre point (between the
//!   fingertips, docs/conventions.md).
//! * **Gripper.** Moving joints that branch off the chain (the fingers) are
//!   kept in [`RobotModel::gripper_joints`], not in the arm chain. Links below
//!   the flange are marked [`LinkInfo::gripper`].
//! * Units: metres, radians, kilograms, seconds, newtons; inertia tensors in
//!   kg·m² about the centre of mass.
//!
//! # Example
//!
//! ```
//! use space_sim::model::{GripperInertia, RobotModel};
//! let fr3 = RobotModel::fr3().unwrap();
//! let nominal = fr3.nominal::<7>(GripperInertia::Included).unwrap();
//! let q = nalgebra::SVector::<f64, 7>::from([0.0, 0.0, 0.0, -1.5708, 0.0, 1.5708, -0.7853]);
//! let tcp = nominal.tcp_pose(&q);
//! assert!((tcp.position.z - (0.6245 - 0.1034)).abs() < 1e-3);
//! let g = nominal.gravity_torque(&q);
//! assert!(g[1] < -20.0);
//! ```

pub mod dynamics;
mod urdf;

use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Matrix3, Unit, Vector3};

use crate::error::{Error, Result};

pub use dynamics::{Fr3Nominal, GripperInertia, NominalModel, Ur5Nominal};

/// The FR3 description shipped with the crate (`robots/fr3.urdf`).
pub const FR3_URDF: &str = include_str!("../../robots/fr3.urdf");
/// The UR5 description shipped with the crate (`robots/ur5.urdf`).
pub const UR5_URDF: &str = include_str!("../../robots/ur5.urdf");
/// Directory of the bundled URDFs in the source tree (`space-sim/robots`).
pub const ROBOTS_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/robots");

/// Which links of a URDF form the arm chain.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct ChainSpec {
    /// The chain's root link; every model output is in this link's frame.
    pub base: String,
    /// The tool-flange link (on the chain, after the last arm joint).
    pub flange: String,
    /// The TCP link (on the chain, at or after the flange).
    pub tcp: String,
}

impl ChainSpec {
    /// A chain from `base` through `flange` to `tcp`.
    #[must_use]
    pub fn new(base: impl Into<String>, flange: impl Into<String>, tcp: impl Into<String>) -> Self {
        Self {
            base: base.into(),
            flange: flange.into(),
            tcp: tcp.into(),
        }
    }

    /// The bundled FR3: `base` → `fr3_link8` (flange) → `tcp`.
    pub fn fr3() -> Self {
        Self::new("base", "fr3_link8", "tcp")
    }

    /// The bundled UR5: `base` → `tool0` (flange) → `tcp`.
    pub fn ur5() -> Self {
        Self::new("base", "tool0", "tcp")
    }
}

/// Options for loading a URDF.
#[derive(Clone, Debug, Default)]
pub struct LoadOptions {
    /// Directories of ROS packages, for resolving `package://NAME/…` mesh
    /// URIs: `(NAME, directory)`. Without an entry the loader also tries the
    /// URDF file's ancestor directories named `NAME` (and `NAME` folders
    /// inside them); an unresolved mesh is kept, with a warning.
    pub package_dirs: Vec<(String, PathBuf)>,
}

/// How a joint moves.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum JointKind {
    /// Rotation about the axis, within position limits (rad).
    Revolute,
    /// Rotation about the axis without position limits.
    Continuous,
    /// Translation along the axis (m).
    Prismatic,
}

impl JointKind {
    /// Whether the joint rotates (revolute or continuous).
    pub fn is_rotational(self) -> bool {
        !matches!(self, JointKind::Prismatic)
    }
}

/// A joint's limits (URDF `<limit>`), in the joint's units: rad, rad/s, N·m
/// for rotational joints; m, m/s, N for prismatic ones.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct JointLimits {
    /// Lower position limit (`-inf` for a continuous joint).
    pub lower: f64,
    /// Upper position limit (`+inf` for a continuous joint).
    pub upper: f64,
    /// Velocity limit (> 0; `+inf` where the file gives none).
    pub velocity: f64,
    /// Effort limit (> 0; `+inf` where the file gives none).
    pub effort: f64,
}

/// A joint's URDF `<dynamics>`: viscous damping and Coulomb friction, in
/// N·m·s/rad and N·m (N·s/m and N for prismatic joints). Zero when absent.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct JointDynamics {
    /// Viscous damping coefficient.
    pub damping: f64,
    /// Coulomb (static) friction.
    pub friction: f64,
}

/// A URDF `<mimic>`: `q = multiplier · q_joint + offset`.
#[derive(Clone, Debug, PartialEq)]
pub struct Mimic {
    /// The joint mimicked.
    pub joint: String,
    /// Multiplier (1 when absent).
    pub multiplier: f64,
    /// Offset, rad or m (0 when absent).
    pub offset: f64,
}

/// One moving joint of the arm chain.
#[derive(Clone, Debug, PartialEq)]
pub struct ArmJoint {
    /// The URDF joint name.
    pub name: String,
    /// The URDF name of the child link (whose frame is the moved body's frame).
    pub child_link: String,
    /// How it moves (never [`JointKind::Continuous`] with finite limits).
    pub kind: JointKind,
    /// Pose of the joint frame (the moved body's frame at zero joint
    /// position) in the frame of the preceding body (body `i` for joint `i`;
    /// body 0 = base); fixed joints between the two are folded in.
    pub origin: Isometry3<f64>,
    /// Unit joint axis, in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position, velocity and effort limits.
    pub limits: JointLimits,
    /// Damping and friction from the URDF.
    pub dynamics: JointDynamics,
}

/// A moving joint off the arm chain (a gripper finger), kept out of the
/// arm's joint vector.
#[derive(Clone, Debug, PartialEq)]
pub struct GripperJoint {
    /// The URDF joint name.
    pub name: String,
    /// The URDF name of the child link.
    pub child_link: String,
    /// How it moves.
    pub kind: JointKind,
    /// What the joint's parent side is rigidly part of.
    pub parent: Attachment,
    /// Pose of the joint frame (the child link's frame at zero joint
    /// position) in the frame of [`GripperJoint::parent`] (an arm body's frame
    /// or another gripper joint's frame).
    pub origin: Isometry3<f64>,
    /// Unit joint axis, in the joint frame.
    pub axis: Unit<Vector3<f64>>,
    /// Position, velocity and effort limits.
    pub limits: JointLimits,
    /// Damping and friction from the URDF.
    pub dynamics: JointDynamics,
    /// The URDF `<mimic>`, if any.
    pub mimic: Option<Mimic>,
    /// Whether the joint is below the flange (part of the gripper/tool).
    pub gripper: bool,
}

/// What a link is rigidly part of.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Attachment {
    /// Arm body `i` (0 = base, `i` = moved by arm joint `i − 1`).
    Body(usize),
    /// The child side of [`RobotModel::gripper_joints`]`[j]`.
    Gripper(usize),
}

/// A link's mass properties.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Inertial {
    /// Mass, kg (> 0).
    pub mass: f64,
    /// Centre of mass, m, in the frame the inertial belongs to (the link's
    /// frame in [`LinkInfo`], the body's frame from [`RobotModel::body_inertial`]).
    pub com: Vector3<f64>,
    /// Inertia tensor about the centre of mass, kg·m², in the axes of that
    /// same frame.
    pub inertia: Matrix3<f64>,
}

impl Inertial {
    /// The same mass properties expressed in a parent frame in which this
    /// inertial's frame sits at `pose`.
    pub fn transformed(&self, pose: &Isometry3<f64>) -> Inertial {
        let r = pose.rotation.to_rotation_matrix();
        Inertial {
            mass: self.mass,
            com: (pose * nalgebra::Point3::from(self.com)).coords,
            inertia: r.matrix() * self.inertia * r.matrix().transpose(),
        }
    }

    /// The combined mass properties of rigidly joined parts (all in one
    /// frame); `None` when the total mass is zero.
    pub fn combine(parts: impl IntoIterator<Item = Inertial> + Clone) -> Option<Inertial> {
        let mut mass = 0.0;
        let mut moment = Vector3::zeros();
        for p in parts.clone() {
            mass += p.mass;
            moment += p.com * p.mass;
        }
        if mass <= 0.0 {
            return None;
        }
        let com = moment / mass;
        let mut inertia = Matrix3::zeros();
        for p in parts {
            let d = p.com - com;
            inertia +=
                p.inertia + p.mass * (Matrix3::identity() * d.norm_squared() - d * d.transpose());
        }
        Some(Inertial { mass, com, inertia })
    }
}

/// A collision shape of a link.
#[derive(Clone, Debug, PartialEq)]
pub struct Collision {
    /// The URDF `<collision name>`, if any.
    pub name: Option<String>,
    /// Pose of the shape in the link's frame (a cylinder's or capsule's
    /// axis is the shape frame's z).
    pub origin: Isometry3<f64>,
    /// The shape.
    pub shape: CollisionShape,
}

/// A collision geometry, m.
#[derive(Clone, Debug, PartialEq)]
pub enum CollisionShape {
    /// A box with these full edge lengths along the shape frame's x, y, z.
    Box {
        /// Full edge lengths.
        size: Vector3<f64>,
    },
    /// A cylinder along the shape frame's z.
    Cylinder {
        /// Radius.
        radius: f64,
        /// Full length.
        length: f64,
    },
    /// A capsule along the shape frame's z: a cylinder of `length` between
    /// the two cap centres, capped by hemispheres of `radius`.
    Capsule {
        /// Radius.
        radius: f64,
        /// Length of the cylindrical part (between the cap centres).
        length: f64,
    },
    /// A sphere.
    Sphere {
        /// Radius.
        radius: f64,
    },
    /// A mesh file.
    Mesh {
        /// The URI as written (`package://…`, `file://…` or a path).
        uri: String,
        /// The resolved file, or `None` when it was not found (a warning
        /// says so).
        path: Option<PathBuf>,
        /// Per-axis scale.
        scale: Vector3<f64>,
    },
}

/// One URDF link of the modelled subtree.
#[derive(Clone, Debug, PartialEq)]
pub struct LinkInfo {
    /// The URDF link name.
    pub name: String,
    /// What the link is rigidly part of.
    pub attached_to: Attachment,
    /// Pose of the link's frame in the frame of [`LinkInfo::attached_to`].
    pub offset: Isometry3<f64>,
    /// Mass properties in the link's frame; `None` for a massless link.
    pub inertial: Option<Inertial>,
    /// Collision shapes, in the link's frame.
    pub collisions: Vec<Collision>,
    /// Whether the link is below the flange (the gripper or tool).
    pub gripper: bool,
}

/// A frame rigidly attached to an arm body: what FK and Jacobians are asked
/// for. Get one from [`RobotModel::frame`], [`RobotModel::flange`] or
/// [`RobotModel::tcp`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrameRef {
    /// The arm body (0 = base, `i` = moved by arm joint `i − 1`).
    pub body: usize,
    /// Pose of the frame in the body's frame.
    pub offset: Isometry3<f64>,
}

/// A robot loaded from a URDF: the serial arm chain from a base link to a
/// TCP link, the gripper's joints, and every link of the base's subtree with
/// its mass properties and collision shapes (for the physics builder).
#[derive(Clone, Debug, PartialEq)]
pub struct RobotModel {
    /// The URDF `<robot name>`.
    pub name: String,
    /// Where it was loaded from (a file, or `<embedded …>`).
    pub source: PathBuf,
    /// The chain's base / flange / TCP link names.
    pub spec: ChainSpec,
    /// The arm joints, base to tip.
    pub joints: Vec<ArmJoint>,
    /// Moving joints off the chain (the fingers), parents before children.
    pub gripper_joints: Vec<GripperJoint>,
    /// Every link in the base's subtree (the base first).
    pub links: Vec<LinkInfo>,
    /// The flange frame.
    pub flange: FrameRef,
    /// The TCP frame.
    pub tcp: FrameRef,
    /// What the loader tolerated (unresolved meshes, ignored inertias,
    /// unspecified limits), one sentence each.
    pub warnings: Vec<String>,
}

impl RobotModel {
    /// Loads a URDF file with the default [`LoadOptions`].
    pub fn from_urdf_file(path: impl AsRef<Path>, spec: &ChainSpec) -> Result<Self> {
        Self::from_urdf_file_with(path, spec, &LoadOptions::default())
    }

    /// Loads a URDF file; mesh paths resolve relative to its directory.
    pub fn from_urdf_file_with(
        path: impl AsRef<Path>,
        spec: &ChainSpec,
        options: &LoadOptions,
    ) -> Result<Self> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        urdf::load(&text, path, path.parent(), spec, options)
    }

    /// Loads URDF text. `source` names it in errors (e.g. `<embedded fr3.urdf>`);
    /// relative mesh paths are not resolved.
    pub fn from_urdf_str(text: &str, source: impl AsRef<Path>, spec: &ChainSpec) -> Result<Self> {
        urdf::load(text, source.as_ref(), None, spec, &LoadOptions::default())
    }

    /// The bundled FR3 with its gripper ([`FR3_URDF`], [`ChainSpec::fr3`]).
    pub fn fr3() -> Result<Self> {
        Self::from_urdf_str(FR3_URDF, "<embedded fr3.urdf>", &ChainSpec::fr3())
    }

    /// The bundled UR5 with its gripper ([`UR5_URDF`], [`ChainSpec::ur5`]).
    pub fn ur5() -> Result<Self> {
        Self::from_urdf_str(UR5_URDF, "<embedded ur5.urdf>", &ChainSpec::ur5())
    }

    /// Number of arm joints.
    pub fn dof(&self) -> usize {
        self.joints.len()
    }

    /// The link named `name` in the modelled subtree.
    pub fn link(&self, name: &str) -> Option<&LinkInfo> {
        self.links.iter().find(|l| l.name == name)
    }

    /// The arm joint named `name` and its index in the joint vector.
    pub fn joint(&self, name: &str) -> Option<(usize, &ArmJoint)> {
        self.joints.iter().enumerate().find(|(_, j)| j.name == name)
    }

    /// The frame of link `name`, if it is rigidly part of an arm body (the
    /// base, an arm link, or a fixed link such as the flange, hand or TCP).
    pub fn frame(&self, name: &str) -> Option<FrameRef> {
        self.link(name).and_then(|l| match l.attached_to {
            Attachment::Body(body) => Some(FrameRef {
                body,
                offset: l.offset,
            }),
            Attachment::Gripper(_) => None,
        })
    }

    /// The URDF link whose frame is body `body`'s frame (`None` past the last body).
    pub fn body_link(&self, body: usize) -> Option<&str> {
        match body {
            0 => Some(&self.spec.base),
            b => self.joints.get(b - 1).map(|j| j.child_link.as_str()),
        }
    }

    /// A gripper joint's reference position: 0 clamped into its limits, or
    /// its mimic relation applied to the mimicked joint's reference.
    pub fn gripper_reference_position(&self, index: usize) -> f64 {
        let j = &self.gripper_joints[index];
        let own = 0.0_f64.clamp(j.limits.lower, j.limits.upper);
        let Some(m) = &j.mimic else {
            return own;
        };
        match self.gripper_joints.iter().find(|g| g.name == m.joint) {
            Some(g) if g.name != j.name => {
                (m.multiplier * 0.0_f64.clamp(g.limits.lower, g.limits.upper) + m.offset)
                    .clamp(j.limits.lower, j.limits.upper)
            }
            _ => own,
        }
    }

    /// Pose of gripper joint `index`'s frame (at its reference position, and
    /// its parents' at theirs) in the frame of the arm body it hangs from,
    /// with that body's index.
    pub fn gripper_joint_pose_in_body(&self, index: usize) -> (usize, Isometry3<f64>) {
        let j = &self.gripper_joints[index];
        let q = self.gripper_reference_position(index);
        let motion = joint_motion(j.kind, &j.axis, q);
        match j.parent {
            Attachment::Body(b) => (b, j.origin * motion),
            Attachment::Gripper(k) => {
                let (b, parent) = self.gripper_joint_pose_in_body(k);
                (b, parent * j.origin * motion)
            }
        }
    }

    /// The mass properties of arm body `body` in the body's frame: every
    /// link rigidly attached to it and, with [`GripperInertia::Included`], the
    /// gripper's links (the fingers at their reference positions, see
    /// [`RobotModel::gripper_reference_position`]); off-chain moving links
    /// that are not below the flange are always included. `None` when
    /// massless.
    pub fn body_inertial(&self, body: usize, gripper: GripperInertia) -> Option<Inertial> {
        let include = |l: &LinkInfo| gripper == GripperInertia::Included || !l.gripper;
        let parts: Vec<Inertial> = self
            .links
            .iter()
            .filter(|l| include(l))
            .filter_map(|l| {
                let inertial = l.inertial?;
                match l.attached_to {
                    Attachment::Body(b) if b == body => Some(inertial.transformed(&l.offset)),
                    Attachment::Gripper(k) => {
                        let (b, pose) = self.gripper_joint_pose_in_body(k);
                        (b == body).then(|| inertial.transformed(&(pose * l.offset)))
                    }
                    _ => None,
                }
            })
            .collect();
        Inertial::combine(parts.iter().copied())
    }

    /// The mass properties of the child side of gripper joint `index` (its
    /// rigidly attached links), in that joint's frame; `None` when massless.
    pub fn gripper_inertial(&self, index: usize) -> Option<Inertial> {
        let parts: Vec<Inertial> = self
            .links
            .iter()
            .filter(|l| l.attached_to == Attachment::Gripper(index))
            .filter_map(|l| l.inertial.map(|i| i.transformed(&l.offset)))
            .collect();
        Inertial::combine(parts.iter().copied())
    }

    /// The nominal model with `N` arm joints (`N` must equal [`RobotModel::dof`]).
    pub fn nominal<const N: usize>(&self, gripper: GripperInertia) -> Result<NominalModel<N>> {
        NominalModel::from_model(self, gripper)
    }
}

/// The motion of a joint at position `q`: a rotation about, or a translation
/// along, `axis` (in the joint frame).
pub(crate) fn joint_motion(kind: JointKind, axis: &Unit<Vector3<f64>>, q: f64) -> Isometry3<f64> {
    if kind.is_rotational() {
        Isometry3::from_parts(
            nalgebra::Translation3::identity(),
            nalgebra::UnitQuaternion::from_axis_angle(axis, q),
        )
    } else {
        Isometry3::from_parts(
            nalgebra::Translation3::from(axis.into_inner() * q),
            nalgebra::UnitQuaternion::identity(),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inertial_transform_moves_and_rotates() {
        let rod = Inertial {
            mass: 2.0,
            com: Vector3::new(0.1, 0.0, 0.0),
            inertia: Matrix3::from_diagonal(&Vector3::new(0.001, 0.02, 0.02)),
        };
        let pose = Isometry3::new(
            Vector3::new(0.0, 0.0, 1.0),
            Vector3::z() * std::f64::consts::FRAC_PI_2,
        );
        let t = rod.transformed(&pose);
        assert!((t.com - Vector3::new(0.0, 0.1, 1.0)).norm() < 1e-12);
        assert!(
            (t.inertia - Matrix3::from_diagonal(&Vector3::new(0.02, 0.001, 0.02))).amax() < 1e-12
        );
    }

    #[test]
    fn inertial_combine_uses_parallel_axes() {
        let point = |x: f64| Inertial {
            mass: 1.0,
            com: Vector3::new(x, 0.0, 0.0),
            inertia: Matrix3::zeros(),
        };
        let both = Inertial::combine([point(-0.5), point(0.5)]).unwrap();
        assert_eq!(both.mass, 2.0);
        assert!(both.com.norm() < 1e-15);
        assert!(
            (both.inertia - Matrix3::from_diagonal(&Vector3::new(0.0, 0.5, 0.5))).amax() < 1e-15
        );
        assert!(Inertial::combine([]).is_none());
    }
}
