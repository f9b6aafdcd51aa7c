//! The true plant: an arm in rapier3d (f64), as a reduced-coordinates
//! multibody on a table with free boxes, driven by joint torques.
//!
//! [`RapierPlant<N>`] implements [`JointPlant<N>`] for an `N`-joint arm built
//! from a [`RobotModel`], a [`HardwareUnit`] and a [`RapierPlantConfig`]. It
//! is what the controllers' nominal model ([`crate::NominalModel`]) only
//! approximates: the hardware unit's friction, actuator gains and mass errors,
//! rotor armature, payloads, joint limits and contacts live here and nowhere
//! else.
//!
//! # Frames
//!
//! The rapier world frame *is* the chain's base frame (z up): the robot base
//! sits at the origin, on the table top when [`TableConfig::top_height`] is 0.
//! Every pose and vector this module takes or returns is in the base frame.
//!
//! # How the physics is set up
//!
//! * **Multibody.** One rapier [`Multibody`] (reduced coordinates, a fixed
//!   root at the base) with one revolute joint per arm joint. Joint `i`'s
//!   frames come from the model (`ArmJoint::origin`, `ArmJoint::axis`), so
//!   the multibody's generalized coordinate of joint `i` *is* `q[i]` (same
//!   zero, same sign) and its rigid bodies' frames are the URDF body frames.
//! * **Mass.** Colliders have zero density. Each moving body gets the mass
//!   properties of [`RobotModel::body_inertial`] (every link rigidly attached
//!   to it; on the last body the hand, the fingers at their reference
//!   positions and the TCP — i.e. the gripper, as in the nominal model),
//!   with mass and inertia multiplied by the unit's [`HardwareUnit::mass`]
//!   scale. The fingers' collision shapes move with the gripper (see
//!   [Gripper and grasping](#gripper-and-grasping)); their 15–20 g stay in
//!   the last body's mass at the reference opening.
//! * **Torques.** rapier has no joint-torque input: each step the commanded
//!   torque is clipped to the URDF effort limit, multiplied by the unit's
//!   [`HardwareUnit::gain`], and applied as a pair of body torques `+τ·a` on
//!   the child body and `−τ·a` on the parent body (`a` = the joint axis in
//!   the world frame). A pure couple on two bodies joined by a revolute joint
//!   is exactly a generalized force `τ` on that joint and nothing else. User
//!   torques are reset every step.
//! * **Friction.** The unit's viscous friction is the multibody's per-DoF
//!   damping (integrated implicitly; it replaces rapier's 0.1 default), its
//!   Coulomb friction the multibody's per-DoF dry friction (MuJoCo's
//!   `frictionloss`: a velocity constraint whose impulse is bounded by
//!   `friction · dt`, so it holds the joint still up to that torque).
//! * **Armature.** Rotor inertia on the mass-matrix diagonal
//!   ([`RapierPlantConfig::armature`]; the FR3 defaults are MuJoCo
//!   Menagerie's). The nominal model has none: a source of mismatch under
//!   acceleration, none at rest.
//! * **Limits.** The URDF position limits are rapier joint limits on the
//!   multibody joints (soft constraints that push back once a joint passes
//!   its limit), switched on in the solver only near a limit (see
//!   [`LIMIT_MARGIN`]); effort limits clip the torque command.
//! * **Contacts.** Collision shapes from the URDF (boxes, cylinders,
//!   capsules, spheres; meshes are skipped, see
//!   [`RapierPlant::skipped_meshes`]). Arm–table and arm–object contacts are
//!   on, self-contacts (any two bodies of the arm, base included) are off. The
//!   first moving body is excluded from table contact when its shapes overlap
//!   the table at the reference configuration (the FR3's link 1 sits in the
//!   base mount, below the table top); see
//!   [`RapierPlant::table_excluded_bodies`].
//! * **Payload.** [`JointPlant::set_payload`] adds the payload's mass and
//!   inertia (at its centre of mass in the TCP frame) to the mass properties
//!   of the body carrying the TCP, a rigid attachment that loads the arm
//!   through the physics (gravity and inertia); `None` restores the body's
//!   own mass. The payload has no collision shape. It is kept across
//!   [`JointPlant::reset`].
//! * **Scene.** The table, fixed boxes ([`Fixture`]: desks, container
//!   walls, trays; movable between episodes with
//!   [`RapierPlant::set_fixture_pose`]) and free boxes ([`BoxObject`]: mass,
//!   friction, restitution, damping; start poses set with
//!   [`RapierPlant::set_object_start_pose`]). Contacts with a free box use
//!   the smaller friction coefficient of the two surfaces. rapier's contact
//!   recycling is off by default
//!   ([`RapierPlantConfig::contact_recycle_distance`]).
//! * **Reset.** The world is rebuilt from a pristine copy taken at
//!   construction (so a reset plant reproduces a fresh one bit for bit), the
//!   joint coordinates are set to `q` at rest through the multibody's
//!   generalized coordinates, forward kinematics places the bodies, the
//!   boxes go back to their start poses and the gripper opens.
//!
//! # Gripper and grasping
//!
//! The model's prismatic finger joints below the flange (the first without a
//! `<mimic>` drives, the others follow) make a parallel gripper on the body
//! carrying the TCP; its opening is the distance between the finger pads
//! (0–8 cm on the FR3, 0–8.5 cm on the UR5). [`JointPlant::set_gripper_target`]
//! takes the absolute target in [0, 1] (0 open, 1 closed); each physics step
//! the opening moves towards `(1 − target) × max` as a first-order lag
//! ([`GripperConfig::time_constant`]) with a rate limit
//! ([`GripperConfig::max_speed`]), and the finger shapes are placed there
//! (so a closing finger pushes a box it meets, and the fingers close fully on
//! nothing). [`JointPlant::gripper_width`] reports the simulated opening.
//!
//! A **grasp** happens while closing, when the fingers bracket a box: one of
//! its face normals within [`GripperConfig::max_misalignment`] of the finger
//! axis, both pads within [`GripperConfig::contact_tolerance`] of its faces,
//! and the pads overlapping it along their width and length (by
//! [`GripperConfig::min_pad_overlap`]; closing above a box, or beside it,
//! grasps nothing). Then a rapier *fixed impulse joint* is created between
//! the hand's body and the box, anchored at the box's pose relative to the
//! hand at that moment (no snapping), with contacts between the two bodies
//! off while it holds; the opening stays at the box's width. The box's mass
//! and inertia load the arm through the joint (a 530 g box sags the DROID
//! FR3 by several millimetres more than a 90 g one), and it still collides
//! with everything else. Opening past the held width
//! ([`GripperConfig::release_margin`]) removes the joint; the box falls.
//! Nothing is teleported and nothing is carried kinematically.
//! [`RapierPlant::grasped_object`] and [`RapierPlant::grasp_count`] report
//! it.
//!
//! The hardware unit's sensor noise and latency are *not* applied here: the
//! plant's readings are exact, the sensor layer adds noise and delay.
//!
//! # Determinism
//!
//! Single-threaded rapier with the same inputs gives bit-identical
//! trajectories (tested with `to_bits()`).
//!
//! # Allocation
//!
//! [`RapierPlant::step`] itself allocates nothing, but rapier's step does
//! (the multibody's LU factorization is rebuilt into fresh matrices each step,
//! and per-step work lists are taken and dropped); see the bench
//! `physics_step` for the measured count.

use nalgebra::{Isometry3, Matrix3, Quaternion, SVector, Translation3, UnitQuaternion, Vector3};
use rapier3d::dynamics::{
    CCDSolver, CoefficientCombineRule, FixedJointBuilder, GenericJointBuilder, ImpulseJointHandle,
    ImpulseJointSet, IntegrationParameters, IslandManager, JointAxesMask, JointAxis, Multibody,
    MultibodyJointHandle, MultibodyJointSet, RigidBodyBuilder, RigidBodyHandle, RigidBodySet,
    RigidBodyVelocity, SoftBodySet,
};
use rapier3d::geometry::{
    BroadPhaseBvh, ColliderBuilder, ColliderHandle, ColliderSet, Group, InteractionGroups,
    InteractionTestMode, NarrowPhase, SharedShape,
};
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};
use rapier3d::parry::mass_properties::MassProperties;
use rapier3d::pipeline::PhysicsPipeline;
use serde::{Deserialize, Serialize};
use space_core::Pose;

use crate::model::{
    Attachment, CollisionShape, FrameRef, GripperInertia, Inertial, JointKind, RobotModel,
};
use crate::plant::{JointPlant, Payload};
use crate::{Error, HardwareUnit, Result};

/// The FR3's true plant (7 joints).
pub type Fr3RapierPlant = RapierPlant<7>;
/// The UR5's true plant (6 joints).
pub type Ur5RapierPlant = RapierPlant<6>;

/// Joint velocity above which the state counts as diverged, rad/s.
pub const RUNAWAY_JOINT_VELOCITY: f64 = 100.0;

/// A joint limit is live in rapier's solver only while the joint is within
/// this distance (plus twice its travel in one step) of it, rad. rapier's
/// limit constraint exerts nothing inside the limits, so this changes no
/// result and skips the limit rows' per-step `M⁻¹` solves.
pub const LIMIT_MARGIN: f64 = 0.05;

/// Contact points closer than this count as touching in
/// [`RapierPlant::contact_count`], m (rapier also keeps speculative contacts
/// up to 2 cm apart).
pub const TOUCH_DISTANCE: f64 = 1e-3;

/// A part of the scene, as [`RapierPlant::touching`] reports contacts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Contactor {
    /// Arm body `i` (0 = base, `i` = moved by joint `i − 1`; the last one
    /// carries the hand and fingers).
    Arm(usize),
    /// The table.
    Table,
    /// Fixed box `i`.
    Fixture(usize),
    /// Free box `i`.
    Object(usize),
}

/// The table: a fixed box whose top surface is at [`TableConfig::top_height`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TableConfig {
    /// Height of the table's top surface in the base frame, m. Default 0
    /// (the robot base stands on the table).
    pub top_height: f64,
    /// Full edge lengths of the table top box (x, y, thickness), m.
    /// Default 1.4 × 1.2 × 0.05.
    pub size: Vector3<f64>,
    /// Centre of the table top in the base frame's x–y plane, m. Default
    /// (0.4, 0): the table spans x ∈ [−0.3, 1.1], y ∈ [−0.6, 0.6].
    pub center_xy: nalgebra::Vector2<f64>,
    /// Coulomb friction coefficient of the table surface. Default 1.0.
    pub friction: f64,
}

impl Default for TableConfig {
    fn default() -> Self {
        Self {
            top_height: 0.0,
            size: Vector3::new(1.4, 1.2, 0.05),
            center_xy: nalgebra::Vector2::new(0.4, 0.0),
            friction: 1.0,
        }
    }
}

/// A free box in the scene (a uniform-density solid cuboid).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct BoxObject {
    /// A name for reports.
    pub name: String,
    /// Full edge lengths, m. Default 5 cm cube.
    pub size: Vector3<f64>,
    /// Mass, kg (> 0). Default 0.1.
    pub mass: f64,
    /// Start pose of the box centre in the base frame (restored by
    /// [`JointPlant::reset`]). Default: resting on a table at z = 0, 0.5 m in
    /// front of the base.
    pub pose: Pose,
    /// Coulomb friction coefficient. Default 1.0. Contacts with an object
    /// use the smaller of the two surfaces' coefficients, so a slippery
    /// object stays slippery on a grippy table.
    pub friction: f64,
    /// Restitution (bounciness) in [0, 1]. Default 0: objects do not bounce.
    pub restitution: f64,
    /// Linear velocity damping, 1/s (rapier's `linear_damping`: velocity
    /// decays as `exp(−d t)` besides contacts). Default 0. A soft, limp
    /// object (a doll) gets a few per second.
    pub linear_damping: f64,
    /// Angular velocity damping, 1/s. Default 0.
    pub angular_damping: f64,
}

impl Default for BoxObject {
    fn default() -> Self {
        Self::cube("box", 0.05, 0.1, Vector3::new(0.5, 0.0, 0.0))
    }
}

impl BoxObject {
    /// A cube of edge `edge` (m) and `mass` (kg) resting with its bottom face
    /// centred at `bottom_center` (base frame, m), axis-aligned, friction 1.
    pub fn cube(name: &str, edge: f64, mass: f64, bottom_center: Vector3<f64>) -> Self {
        Self {
            name: name.to_string(),
            size: Vector3::repeat(edge),
            mass,
            pose: Pose::new(
                bottom_center + Vector3::new(0.0, 0.0, edge / 2.0),
                UnitQuaternion::identity(),
            ),
            friction: 1.0,
            restitution: 0.0,
            linear_damping: 0.0,
            angular_damping: 0.0,
        }
    }
}

/// A fixed box in the scene (a desk, a container wall, a tray): it never
/// moves during an episode, collides with the arm and the objects, and can be
/// moved between episodes with [`RapierPlant::set_fixture_pose`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Fixture {
    /// A name for reports.
    pub name: String,
    /// Full edge lengths, m. Default 0.1 m cube.
    pub size: Vector3<f64>,
    /// Pose of the box centre in the base frame. Default: identity.
    pub pose: Pose,
    /// Coulomb friction coefficient. Default 0.8.
    pub friction: f64,
    /// Restitution in [0, 1]. Default 0.
    pub restitution: f64,
}

impl Default for Fixture {
    fn default() -> Self {
        Self {
            name: "fixture".into(),
            size: Vector3::repeat(0.1),
            pose: Pose::identity(),
            friction: 0.8,
            restitution: 0.0,
        }
    }
}

impl Fixture {
    /// An axis-aligned box of full edge lengths `size` (m) whose bottom face
    /// is centred at `bottom_center` (base frame, m), friction 0.8.
    pub fn on(name: &str, size: Vector3<f64>, bottom_center: Vector3<f64>) -> Self {
        Self {
            name: name.into(),
            size,
            pose: Pose::new(
                bottom_center + Vector3::new(0.0, 0.0, size.z / 2.0),
                UnitQuaternion::identity(),
            ),
            ..Default::default()
        }
    }
}

/// The parallel gripper's finger motion and grasp detection (see the
/// [module docs](self#gripper-and-grasping)).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct GripperConfig {
    /// Time constant of the first-order finger motion towards the target
    /// opening, s. Default 0.05.
    pub time_constant: f64,
    /// Largest rate of change of the opening (both fingers together), m/s.
    /// Default 0.15 (an 8 cm stroke in about 0.6 s).
    pub max_speed: f64,
    /// A finger pad within this distance of an object's face counts as
    /// touching it, m. Default 0.002.
    pub contact_tolerance: f64,
    /// Least overlap of the finger pads and the object along the pads'
    /// width and length (TCP x and z), m. Default 0.005.
    pub min_pad_overlap: f64,
    /// Largest angle between the finger axis and the nearest box face
    /// normal for the fingers to close flat on the faces, rad. Default 0.35
    /// (20°).
    pub max_misalignment: f64,
    /// The grasp is released when the target opening exceeds the held
    /// opening by this much, m. Default 0.002.
    pub release_margin: f64,
}

impl Default for GripperConfig {
    fn default() -> Self {
        Self {
            time_constant: 0.05,
            max_speed: 0.15,
            contact_tolerance: 0.002,
            min_pad_overlap: 0.005,
            max_misalignment: 0.35,
            release_margin: 0.002,
        }
    }
}

impl GripperConfig {
    fn check(&self) -> Result<()> {
        let ok = self.time_constant.is_finite()
            && self.time_constant >= 0.0
            && self.max_speed.is_finite()
            && self.max_speed > 0.0
            && [
                self.contact_tolerance,
                self.min_pad_overlap,
                self.release_margin,
            ]
            .iter()
            .all(|v| v.is_finite() && (0.0..0.05).contains(v))
            && self.max_misalignment.is_finite()
            && (0.0..=std::f64::consts::FRAC_PI_4).contains(&self.max_misalignment);
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidParameter {
                name: "gripper",
                value: format!("{self:?}"),
                reason: "time constant ≥ 0, speed > 0, tolerances in [0, 0.05) m, \
                         misalignment in [0, π/4] rad"
                    .into(),
            })
        }
    }
}

/// Settings of the rapier plant. Every field has a default (see
/// [`RapierPlantConfig::default`]); SI units.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RapierPlantConfig {
    /// Physics step, s. Default 0.001 (1 kHz).
    pub dt: f64,
    /// Gravity in the base frame, m/s². Default (0, 0, −9.81).
    pub gravity: Vector3<f64>,
    /// Solver substeps per physics step (rapier's `num_solver_iterations`:
    /// rapier 0.36 splits each step into that many substeps and rebuilds the
    /// multibody's mass matrix in each, so the cost grows about linearly).
    /// Default 1: one solve per 1 ms step, as MuJoCo at 1 kHz.
    pub solver_substeps: usize,
    /// Gauss–Seidel iterations per substep over the constraints (contacts,
    /// joint friction, joint limits; rapier's `num_internal_pgs_iterations`).
    /// Default 4.
    pub solver_iterations: usize,
    /// Rotor armature per joint, kg·m² (added to the joint-space mass
    /// matrix diagonal; not in the nominal model). Empty (the default): the
    /// FR3 Menagerie values for a 7-joint arm (0.195 on joints 1–4, 0.074 on
    /// 5–7), otherwise 0.1 on all joints but the last three and 0.05 on those
    /// (the wrist). Otherwise one entry per joint.
    pub armature: Vec<f64>,
    /// The table, or `None` for no table. Default: [`TableConfig::default`].
    pub table: Option<TableConfig>,
    /// Free boxes. Default none.
    pub objects: Vec<BoxObject>,
    /// Fixed boxes (desk, containers, trays). Default none.
    pub fixtures: Vec<Fixture>,
    /// The gripper's finger motion and grasp detection.
    pub gripper: GripperConfig,
    /// Coulomb friction coefficient of the arm's and gripper's collision
    /// shapes. Default 1.0.
    pub arm_friction: f64,
    /// rapier's contact recycling: a contact pair whose relative pose moved
    /// less than this since its last full update keeps its old contact
    /// points and normals, m. Default 0 (off): rapier's own default of 5 cm
    /// is far too coarse for a gripper a few millimetres from an object (a
    /// stale normal pushes on a finger still a centimetre away) and skips
    /// the per-step joint contact filtering a grasp relies on.
    pub contact_recycle_distance: f64,
    /// Continuous collision detection. Default `false`: at 1 kHz with
    /// rapier's 2 cm speculative contacts, tunnelling needs 20 m/s, far
    /// beyond the arm's and the objects' speeds; CCD only costs time.
    pub ccd: bool,
}

impl Default for RapierPlantConfig {
    fn default() -> Self {
        Self {
            dt: 0.001,
            gravity: Vector3::new(0.0, 0.0, -crate::model::dynamics::STANDARD_GRAVITY),
            solver_substeps: 1,
            solver_iterations: 4,
            armature: Vec::new(),
            table: Some(TableConfig::default()),
            objects: Vec::new(),
            fixtures: Vec::new(),
            gripper: GripperConfig::default(),
            arm_friction: 1.0,
            contact_recycle_distance: 0.0,
            ccd: false,
        }
    }
}

impl RapierPlantConfig {
    /// The armature used for an `n`-joint arm, kg·m² (see
    /// [`RapierPlantConfig::armature`]).
    pub fn armature_for(&self, n: usize) -> Vec<f64> {
        if !self.armature.is_empty() {
            return self.armature.clone();
        }
        if n == 7 {
            return vec![0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074];
        }
        (0..n)
            .map(|i| if i + 3 >= n { 0.05 } else { 0.1 })
            .collect()
    }

    pub(crate) fn check(&self, n: usize) -> Result<()> {
        let bad = |name: &'static str, value: String, reason: &str| Error::InvalidParameter {
            name,
            value,
            reason: reason.into(),
        };
        if !(self.dt.is_finite() && self.dt > 0.0 && self.dt <= 0.01) {
            return Err(bad(
                "dt",
                self.dt.to_string(),
                "the physics step must be in (0, 0.01] s",
            ));
        }
        if !self.gravity.iter().all(|g| g.is_finite()) {
            return Err(bad(
                "gravity",
                format!("{:?}", self.gravity),
                "must be finite",
            ));
        }
        if !(1..=64).contains(&self.solver_substeps) {
            return Err(bad(
                "solver_substeps",
                self.solver_substeps.to_string(),
                "must be in [1, 64]",
            ));
        }
        if !(1..=200).contains(&self.solver_iterations) {
            return Err(bad(
                "solver_iterations",
                self.solver_iterations.to_string(),
                "must be in [1, 200]",
            ));
        }
        if !self.armature.is_empty() && self.armature.len() != n {
            return Err(bad(
                "armature",
                format!("{:?}", self.armature),
                &format!("needs one entry per joint ({n}) or none"),
            ));
        }
        if !self
            .armature
            .iter()
            .all(|a| a.is_finite() && (0.0..=100.0).contains(a))
        {
            return Err(bad(
                "armature",
                format!("{:?}", self.armature),
                "entries must be in [0, 100] kg·m²",
            ));
        }
        if !(self.contact_recycle_distance.is_finite()
            && (0.0..=0.1).contains(&self.contact_recycle_distance))
        {
            return Err(bad(
                "contact_recycle_distance",
                self.contact_recycle_distance.to_string(),
                "must be in [0, 0.1] m",
            ));
        }
        if !(self.arm_friction.is_finite() && self.arm_friction >= 0.0) {
            return Err(bad(
                "arm_friction",
                self.arm_friction.to_string(),
                "must be finite and ≥ 0",
            ));
        }
        if let Some(t) = &self.table {
            let ok = t.top_height.is_finite()
                && t.size.iter().all(|s| s.is_finite() && *s > 0.0)
                && t.center_xy.iter().all(|c| c.is_finite())
                && t.friction.is_finite()
                && t.friction >= 0.0;
            if !ok {
                return Err(bad(
                    "table",
                    format!("{t:?}"),
                    "height and centre finite, sizes > 0, friction ≥ 0",
                ));
            }
        }
        for o in &self.objects {
            let ok = o.size.iter().all(|s| s.is_finite() && *s > 0.0)
                && o.mass.is_finite()
                && o.mass > 0.0
                && o.pose.is_finite()
                && o.friction.is_finite()
                && o.friction >= 0.0
                && (0.0..=1.0).contains(&o.restitution)
                && o.linear_damping.is_finite()
                && o.linear_damping >= 0.0
                && o.angular_damping.is_finite()
                && o.angular_damping >= 0.0;
            if !ok {
                return Err(bad(
                    "objects",
                    format!("{o:?}"),
                    "sizes and mass > 0, pose finite, friction and damping ≥ 0, \
                     restitution in [0, 1]",
                ));
            }
        }
        for f in &self.fixtures {
            let ok = f.size.iter().all(|s| s.is_finite() && *s > 0.0)
                && f.pose.is_finite()
                && f.friction.is_finite()
                && f.friction >= 0.0
                && (0.0..=1.0).contains(&f.restitution);
            if !ok {
                return Err(bad(
                    "fixtures",
                    format!("{f:?}"),
                    "sizes > 0, pose finite, friction ≥ 0, restitution in [0, 1]",
                ));
            }
        }
        self.gripper.check()
    }
}

/// Collision groups: the table, the arm, arm bodies kept off the table, objects.
const G_TABLE: Group = Group::GROUP_1;
const G_ARM: Group = Group::GROUP_2;
const G_MOUNT: Group = Group::GROUP_3;
const G_OBJECT: Group = Group::GROUP_4;

fn groups(memberships: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(memberships, filter, InteractionTestMode::And)
}

/// Collision groups of a hand's shapes (as the arm's: table, fixtures and
/// objects).
pub(crate) fn hand_groups() -> InteractionGroups {
    groups(G_ARM, G_TABLE | G_OBJECT)
}

/// Everything rapier keeps between steps (cloned for reset).
#[derive(Clone)]
pub(crate) struct World {
    pub(crate) bodies: RigidBodySet,
    pub(crate) colliders: ColliderSet,
    pub(crate) impulse_joints: ImpulseJointSet,
    pub(crate) multibody_joints: MultibodyJointSet,
    pub(crate) soft_bodies: SoftBodySet,
    pub(crate) islands: IslandManager,
    pub(crate) broad_phase: BroadPhaseBvh,
    pub(crate) narrow_phase: NarrowPhase,
    pub(crate) ccd_solver: CCDSolver,
}

impl World {
    pub(crate) fn new() -> Self {
        Self {
            bodies: RigidBodySet::new(),
            colliders: ColliderSet::new(),
            impulse_joints: ImpulseJointSet::new(),
            multibody_joints: MultibodyJointSet::new(),
            soft_bodies: SoftBodySet::new(),
            islands: IslandManager::new(),
            broad_phase: BroadPhaseBvh::new(),
            narrow_phase: NarrowPhase::new(),
            ccd_solver: CCDSolver::new(),
        }
    }

    /// One rapier step.
    pub(crate) fn step(
        &mut self,
        pipeline: &mut PhysicsPipeline,
        gravity: RVector,
        params: &IntegrationParameters,
    ) {
        pipeline.step(
            gravity,
            params,
            &mut self.islands,
            &mut self.broad_phase,
            &mut self.narrow_phase,
            &mut self.bodies,
            &mut self.colliders,
            &mut self.impulse_joints,
            &mut self.multibody_joints,
            &mut self.soft_bodies,
            &mut self.ccd_solver,
            &(),
            &(),
        );
    }
}

/// One collision shape of a finger, moved with the finger's joint.
#[derive(Clone, Copy, Debug)]
struct FingerShape {
    collider: ColliderHandle,
    /// Pose of the finger joint's frame at joint position 0, in the hand
    /// body's frame.
    pre: Isometry3<f64>,
    /// Unit joint axis in the joint frame.
    axis: Vector3<f64>,
    /// Pose of the shape in the joint's child frame.
    post: Isometry3<f64>,
    /// This finger's joint position is `mult · q_drive + offset`, clamped
    /// to `[lo, hi]`.
    mult: f64,
    offset: f64,
    lo: f64,
    hi: f64,
}

/// A grasp: the fixed joint holding an object in the hand.
#[derive(Clone, Copy, Debug)]
struct Grasp {
    object: usize,
    joint: ImpulseJointHandle,
    width: f64,
}

/// The parallel gripper: finger kinematics, pads, state.
#[derive(Clone, Debug)]
pub(crate) struct Gripper {
    config: GripperConfig,
    /// Arm body carrying the hand (the TCP's body).
    body: usize,
    fingers: Vec<FingerShape>,
    /// Opening = `scale · q_drive + bias`.
    scale: f64,
    bias: f64,
    max_width: f64,
    /// TCP pose in the hand body's frame.
    tcp_in_body: Isometry3<f64>,
    /// The pads' extent in the TCP frame along x (pad width) and z (pad
    /// length, towards the fingertips).
    pad_x: [f64; 2],
    pad_z: [f64; 2],
    /// Opening now, and the target opening, m.
    width: f64,
    target: f64,
    /// Opening the finger shapes were last placed at, m.
    placed: f64,
    grasp: Option<Grasp>,
    /// Grasps made since the last reset.
    grasps: u32,
    /// An object slipping out of the fingers (fault injection): its index
    /// and the opening it was held at.
    slipping: Option<(usize, f64)>,
}

impl Gripper {
    /// Sets the target opening from an absolute target in [0, 1] (0 open,
    /// 1 closed; NaN keeps the last).
    pub(crate) fn set_target(&mut self, target: f64) {
        if target.is_finite() {
            self.target = self.max_width * (1.0 - target.clamp(0.0, 1.0));
        }
    }

    /// The opening now, m.
    pub(crate) fn width(&self) -> f64 {
        self.width
    }

    /// The largest opening, m.
    pub(crate) fn max_width(&self) -> f64 {
        self.max_width
    }

    /// The held object, if any.
    pub(crate) fn grasped(&self) -> Option<usize> {
        self.grasp.map(|g| g.object)
    }

    /// Grasps since the last reset.
    pub(crate) fn grasps(&self) -> u32 {
        self.grasps
    }

    /// Open, nothing held (the world must have been restored to one with the
    /// fingers open and no grasp joint).
    pub(crate) fn reset_open(&mut self) {
        self.width = self.max_width;
        self.target = self.max_width;
        self.placed = self.max_width;
        self.grasp = None;
        self.grasps = 0;
        self.slipping = None;
    }

    /// The joint position of a finger for opening `width`.
    fn finger_q(&self, f: &FingerShape, width: f64) -> f64 {
        let qd = if self.scale.abs() > 1e-12 {
            (width - self.bias) / self.scale
        } else {
            0.0
        };
        (f.mult * qd + f.offset).clamp(f.lo, f.hi)
    }

    /// Pose of finger shape `f` in the hand body's frame at opening `width`.
    fn shape_pose(&self, f: &FingerShape, width: f64) -> Isometry3<f64> {
        let q = self.finger_q(f, width);
        f.pre * Translation3::from(f.axis * q) * f.post
    }
}

/// The arm in rapier (see the [module docs](self)).
pub struct RapierPlant<const N: usize> {
    name: String,
    config: RapierPlantConfig,
    unit: HardwareUnit,
    params: IntegrationParameters,
    gravity: RVector,
    pipeline: PhysicsPipeline,
    world: World,
    pristine: World,
    /// Rigid body of body `i + 1` (moved by joint `i`).
    links: [RigidBodyHandle; N],
    base: RigidBodyHandle,
    /// Handle of the first joint (identifies the multibody).
    mb_handle: MultibodyJointHandle,
    /// Multibody link id of body `i + 1`.
    link_id: [usize; N],
    /// Index of joint `i`'s DoF in the multibody's generalized vectors.
    dof: [usize; N],
    /// Joint `i`'s axis in body `i + 1`'s frame.
    axis: [RVector; N],
    effort: [f64; N],
    gain: [f64; N],
    lower: [f64; N],
    upper: [f64; N],
    /// Whether joint `i` has finite position limits.
    limited: [bool; N],
    /// Scaled mass properties of body `i + 1`, in its frame (no payload).
    body_inertial: [Inertial; N],
    tcp: FrameRef,
    flange: FrameRef,
    objects: Vec<RigidBodyHandle>,
    object_names: Vec<String>,
    fixtures: Vec<RigidBodyHandle>,
    gripper: Option<Gripper>,
    table_excluded: Vec<usize>,
    skipped_meshes: usize,
    payload: Option<Payload>,
    time: f64,
    q: SVector<f64, N>,
    qd: SVector<f64, N>,
    applied: SVector<f64, N>,
}

impl<const N: usize> std::fmt::Debug for RapierPlant<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierPlant")
            .field("robot", &self.name)
            .field("unit", &self.unit.name)
            .field("time", &self.time)
            .field("q", &self.q)
            .field("qd", &self.qd)
            .field("payload", &self.payload)
            .finish_non_exhaustive()
    }
}

pub(crate) fn rvec(v: &Vector3<f64>) -> RVector {
    RVector::new(v.x, v.y, v.z)
}

pub(crate) fn nvec(v: RVector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

pub(crate) fn rpose(iso: &Isometry3<f64>) -> RPose {
    let q = iso.rotation.quaternion();
    RPose::from_parts(
        rvec(&iso.translation.vector),
        RRotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

pub(crate) fn niso(p: &RPose) -> Isometry3<f64> {
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::from(nvec(p.translation)),
        UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

fn mass_properties(i: &Inertial) -> MassProperties {
    let m = &i.inertia;
    let sym = (m + m.transpose()) * 0.5;
    MassProperties::with_inertia_matrix(
        rvec(&i.com),
        i.mass,
        rapier3d::math::Matrix::from_cols_slice(sym.as_slice()),
    )
}

/// The rapier shape of a URDF collision and the pose correction from the
/// URDF shape frame (cylinder along z) to rapier's (cylinder along y).
pub(crate) fn shape_of(shape: &CollisionShape) -> Option<(SharedShape, Isometry3<f64>)> {
    let id = Isometry3::identity();
    match shape {
        CollisionShape::Box { size } => Some((
            SharedShape::cuboid(size.x / 2.0, size.y / 2.0, size.z / 2.0),
            id,
        )),
        CollisionShape::Cylinder { radius, length } => Some((
            SharedShape::cylinder(length / 2.0, *radius),
            // Rotating +y onto +z: +90° about x.
            Isometry3::rotation(Vector3::x() * std::f64::consts::FRAC_PI_2),
        )),
        CollisionShape::Capsule { radius, length } => {
            Some((SharedShape::capsule_z(length / 2.0, *radius), id))
        }
        CollisionShape::Sphere { radius } => Some((SharedShape::ball(*radius), id)),
        CollisionShape::Mesh { .. } => None,
    }
}

/// The gripper of `model` from its finger shapes (hand body, collider,
/// gripper joint, pose in the joint's child frame): the first prismatic
/// gripper joint without a `<mimic>` drives, the others follow it (by their
/// mimic relation, or equally). `None` when the model has no prismatic
/// fingers on the TCP's body moving along the TCP's y axis.
pub(crate) fn build_gripper(
    model: &RobotModel,
    config: &GripperConfig,
    shapes: &[(usize, ColliderHandle, usize, Isometry3<f64>)],
    world: &World,
    reframe: &Isometry3<f64>,
) -> Result<Option<Gripper>> {
    let body = model.tcp.body;
    let fingers_of = |k: usize| {
        let j = &model.gripper_joints[k];
        j.gripper && j.kind == JointKind::Prismatic
    };
    let Some(drive) = (0..model.gripper_joints.len())
        .find(|&k| fingers_of(k) && model.gripper_joints[k].mimic.is_none())
    else {
        return Ok(None);
    };
    let dj = &model.gripper_joints[drive];
    let mut fingers = Vec::new();
    let (mut scale, mut bias) = (0.0, 0.0);
    // Per finger joint: (inner |y| of its innermost shape, its pad box).
    let mut pads: Vec<(usize, f64, [f64; 2], [f64; 2])> = Vec::new();
    for k in (0..model.gripper_joints.len()).filter(|&k| fingers_of(k)) {
        let j = &model.gripper_joints[k];
        let (mult, offset) = match &j.mimic {
            Some(m) if m.joint == dj.name => (m.multiplier, m.offset),
            Some(_) => continue,
            None if k == drive => (1.0, 0.0),
            None => (1.0, 0.0),
        };
        let pre = reframe
            * match j.parent {
                Attachment::Body(b) if b == body => j.origin,
                Attachment::Body(_) => continue,
                Attachment::Gripper(p) => {
                    let (b, parent) = model.gripper_joint_pose_in_body(p);
                    if b != body {
                        continue;
                    }
                    parent * j.origin
                }
            };
        let tcp_inv = (reframe * model.tcp.offset).inverse();
        let axis_tcp = tcp_inv.rotation * (pre.rotation * j.axis.into_inner());
        if axis_tcp.y.abs() < 0.99 {
            return Ok(None);
        }
        scale += mult;
        bias += offset;
        for &(b, ch, kk, post) in shapes {
            if kk != k || b != body {
                continue;
            }
            let f = FingerShape {
                collider: ch,
                pre,
                axis: j.axis.into_inner(),
                post,
                mult,
                offset,
                lo: j.limits.lower,
                hi: j.limits.upper,
            };
            // The shape's box in the TCP frame with the finger at 0.
            let pose = tcp_inv * pre * f.post;
            if let Some(c) = world.colliders.get(ch) {
                let aabb = c.shape().compute_aabb(&rpose(&pose));
                let inner = if aabb.mins.y >= 0.0 {
                    aabb.mins.y
                } else if aabb.maxs.y <= 0.0 {
                    -aabb.maxs.y
                } else {
                    0.0
                };
                let entry = (
                    k,
                    inner,
                    [aabb.mins.x, aabb.maxs.x],
                    [aabb.mins.z, aabb.maxs.z],
                );
                match pads.iter_mut().find(|p| p.0 == k) {
                    Some(p) if p.1 <= inner => {}
                    Some(p) => *p = entry,
                    None => pads.push(entry),
                }
            }
            fingers.push(f);
        }
    }
    if pads.len() < 2 || fingers.is_empty() || scale.abs() < 1e-9 {
        return Ok(None);
    }
    let pad_x = pads.iter().fold([f64::MIN, f64::MAX], |a, p| {
        [a[0].max(p.2[0]), a[1].min(p.2[1])]
    });
    let pad_z = pads.iter().fold([f64::MIN, f64::MAX], |a, p| {
        [a[0].max(p.3[0]), a[1].min(p.3[1])]
    });
    if pad_x[0] >= pad_x[1] || pad_z[0] >= pad_z[1] {
        return Err(Error::InvalidParameter {
            name: "model.gripper_joints",
            value: model.name.clone(),
            reason: "the fingers' pads do not face each other".into(),
        });
    }
    let max_width = scale * dj.limits.upper + bias;
    Ok(Some(Gripper {
        config: *config,
        body,
        fingers,
        scale,
        bias,
        max_width,
        tcp_in_body: reframe * model.tcp.offset,
        pad_x,
        pad_z,
        width: max_width,
        target: max_width,
        placed: max_width,
        grasp: None,
        grasps: 0,
        slipping: None,
    }))
}

/// Whether the fingers of `g`, closing at the TCP pose `tcp`, bracket the
/// box of half-extents `half` at pose `obj` (both base frame): a box face
/// normal within [`GripperConfig::max_misalignment`] of the finger axis, the
/// box between the fingers with both pads within
/// [`GripperConfig::contact_tolerance`] of its faces, and the pads
/// overlapping it by [`GripperConfig::min_pad_overlap`] along their width and
/// length. Returns the box's extent between the pads (the held opening), m.
fn bracket(
    g: &Gripper,
    tcp: &Isometry3<f64>,
    obj: &Isometry3<f64>,
    half: &Vector3<f64>,
) -> Option<f64> {
    let rel = tcp.inverse() * obj;
    let r = rel.rotation.to_rotation_matrix();
    let r = r.matrix();
    let c = rel.translation.vector;
    let extent = |a: usize| (0..3).map(|k| r[(a, k)].abs() * half[k]).sum::<f64>();
    let aligned = (0..3).map(|k| r[(1, k)].abs()).fold(0.0, f64::max);
    if aligned < g.config.max_misalignment.cos() {
        return None;
    }
    let (ex, ey, ez) = (extent(0), extent(1), extent(2));
    let w2 = g.width * 0.5;
    // Gaps between each pad and the face it faces (negative: penetrating).
    let gap_hi = w2 - (c.y + ey);
    let gap_lo = (c.y - ey) + w2;
    let tol = g.config.contact_tolerance;
    if gap_hi.max(gap_lo) > tol || c.y.abs() > w2 {
        return None;
    }
    let overlap = |lo: f64, hi: f64, pad: [f64; 2]| hi.min(pad[1]) - lo.max(pad[0]);
    let need_x = g.config.min_pad_overlap.min(2.0 * ex);
    let need_z = g.config.min_pad_overlap.min(2.0 * ez);
    if overlap(c.x - ex, c.x + ex, g.pad_x) < need_x
        || overlap(c.z - ez, c.z + ez, g.pad_z) < need_z
    {
        return None;
    }
    Some(2.0 * ey)
}

/// Moves the finger shapes to opening `width`.
pub(crate) fn place_fingers(g: &Gripper, width: f64, colliders: &mut ColliderSet) {
    for f in &g.fingers {
        if let Some(c) = colliders.get_mut(f.collider) {
            c.set_position_wrt_parent(rpose(&g.shape_pose(f, width)));
        }
    }
}

/// One physics step of gripper `g` on the body `hand` (which carries the
/// finger shapes): release when the target opens past the held object,
/// first-order finger motion, grasp detection among `objects` (with their
/// settings `specs`) while closing, finger shapes placed.
pub(crate) fn step_gripper(
    g: &mut Gripper,
    world: &mut World,
    hand: RigidBodyHandle,
    objects: &[RigidBodyHandle],
    specs: &[BoxObject],
    dt: f64,
) {
    if let Some((object, width)) = g.slipping {
        // The fingers hold their opening and do not touch the slipping
        // object until the gripper opens past it.
        if g.target > width + g.config.release_margin {
            g.slipping = None;
            set_object_contacts_with_arm(world, objects[object], true);
        } else {
            return;
        }
    }
    let World {
        bodies,
        colliders,
        impulse_joints,
        ..
    } = world;
    if let Some(held) = g.grasp {
        if g.target > held.width + g.config.release_margin {
            impulse_joints.remove(held.joint, true);
            g.grasp = None;
        } else {
            g.width = held.width;
        }
    }
    if g.grasp.is_none() {
        let err = g.target - g.width;
        let rate = if g.config.time_constant > 0.0 {
            err / g.config.time_constant
        } else {
            err / dt
        };
        let mut step = rate.clamp(-g.config.max_speed, g.config.max_speed) * dt;
        if step.abs() > err.abs() {
            step = err;
        }
        g.width = (g.width + step).clamp(0.0, g.max_width);
        if step < 0.0 {
            if let Some(hb) = bodies.get(hand) {
                let hand_pose = niso(hb.position());
                let tcp = hand_pose * g.tcp_in_body;
                for (i, (h, spec)) in objects.iter().zip(specs).enumerate() {
                    let Some(rb) = bodies.get(*h) else {
                        continue;
                    };
                    let obj = niso(rb.position());
                    if let Some(width) = bracket(g, &tcp, &obj, &(spec.size * 0.5)) {
                        let joint = FixedJointBuilder::new()
                            .local_frame1(rpose(&(hand_pose.inverse() * obj)))
                            .local_frame2(RPose::IDENTITY)
                            .contacts_enabled(false)
                            .build();
                        let handle = impulse_joints.insert(hand, *h, joint, true);
                        g.width = width.clamp(0.0, g.max_width);
                        g.grasp = Some(Grasp {
                            object: i,
                            joint: handle,
                            width: g.width,
                        });
                        g.grasps += 1;
                        break;
                    }
                }
            }
        }
    }
    if (g.width - g.placed).abs() > 1e-7 {
        place_fingers(g, g.width, colliders);
        g.placed = g.width;
    }
}

/// Turns the contacts between a free object and the arm (hand and fingers
/// included) on or off; its contacts with the table, fixtures and other
/// objects stay on.
fn set_object_contacts_with_arm(world: &mut World, object: RigidBodyHandle, on: bool) {
    let filter = if on { Group::ALL } else { !G_ARM };
    let World {
        bodies, colliders, ..
    } = world;
    let Some(rb) = bodies.get(object) else {
        return;
    };
    for c in rb.colliders() {
        if let Some(col) = colliders.get_mut(*c) {
            col.set_collision_groups(groups(G_OBJECT, filter));
        }
    }
}

/// Adds the fixtures and the free boxes of `config` to `world` (collision
/// groups as in [`RapierPlant`]); returns their body handles.
pub(crate) fn add_boxes(
    world: &mut World,
    config: &RapierPlantConfig,
) -> (Vec<RigidBodyHandle>, Vec<RigidBodyHandle>) {
    let mut fixtures = Vec::new();
    for f in &config.fixtures {
        let h = world
            .bodies
            .insert(RigidBodyBuilder::fixed().pose(rpose(&f.pose.to_isometry())));
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(f.size.x / 2.0, f.size.y / 2.0, f.size.z / 2.0)
                .friction(f.friction)
                .restitution(f.restitution)
                .collision_groups(groups(G_TABLE, G_ARM | G_OBJECT)),
            h,
            &mut world.bodies,
        );
        fixtures.push(h);
    }
    let mut objects = Vec::new();
    for o in &config.objects {
        let h = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(rpose(&o.pose.to_isometry()))
                .linear_damping(o.linear_damping)
                .angular_damping(o.angular_damping)
                .ccd_enabled(config.ccd),
        );
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(o.size.x / 2.0, o.size.y / 2.0, o.size.z / 2.0)
                .mass(o.mass)
                .friction(o.friction)
                .friction_combine_rule(CoefficientCombineRule::Min)
                .restitution(o.restitution)
                .collision_groups(groups(G_OBJECT, Group::ALL)),
            h,
            &mut world.bodies,
        );
        objects.push(h);
    }
    (fixtures, objects)
}

/// Adds the table of `t` to `world`.
pub(crate) fn add_table(world: &mut World, t: &TableConfig) -> RigidBodyHandle {
    let pose = Isometry3::translation(t.center_xy.x, t.center_xy.y, t.top_height - t.size.z / 2.0);
    let table = world
        .bodies
        .insert(RigidBodyBuilder::fixed().pose(rpose(&pose)));
    world.colliders.insert_with_parent(
        ColliderBuilder::cuboid(t.size.x / 2.0, t.size.y / 2.0, t.size.z / 2.0)
            .friction(t.friction)
            .collision_groups(groups(G_TABLE, G_ARM | G_OBJECT)),
        table,
        &mut world.bodies,
    );
    table
}

/// The integration parameters of `config` (no multibody specifics).
pub(crate) fn integration_parameters(config: &RapierPlantConfig) -> IntegrationParameters {
    let mut params = IntegrationParameters {
        dt: config.dt,
        num_solver_iterations: config.solver_substeps,
        num_internal_pgs_iterations: config.solver_iterations,
        ..IntegrationParameters::default()
    };
    params.max_ccd_substeps = usize::from(config.ccd);
    params.contact_recycling = config.contact_recycle_distance > 0.0;
    params.normalized_contact_recycle_distance = config.contact_recycle_distance;
    params
}

impl<const N: usize> RapierPlant<N> {
    /// Builds the plant of `model` (which must have `N` revolute or
    /// continuous arm joints) with hardware unit `unit` (friction, torque
    /// gains and mass scales are applied; it must be valid for `N` joints)
    /// and scene/physics settings `config`. The arm starts at rest at the
    /// reference configuration (every joint at 0 clamped into its limits).
    pub fn new(model: &RobotModel, unit: HardwareUnit, config: RapierPlantConfig) -> Result<Self> {
        if model.dof() != N {
            return Err(Error::DofMismatch {
                robot: model.name.clone(),
                expected: N,
                found: model.dof(),
            });
        }
        unit.check(N)?;
        config.check(N)?;
        if let Some(j) = model.joints.iter().find(|j| !j.kind.is_rotational()) {
            return Err(Error::InvalidParameter {
                name: "model.joints",
                value: j.name.clone(),
                reason: "the rapier plant supports revolute and continuous arm joints only".into(),
            });
        }
        if model.tcp.body > N || model.flange.body > N {
            return Err(Error::InvalidParameter {
                name: "model.tcp",
                value: model.tcp.body.to_string(),
                reason: "the TCP and flange must be on an arm body".into(),
            });
        }
        let armature = config.armature_for(N);
        let nominal = model.nominal::<N>(GripperInertia::Included)?;
        let lower: [f64; N] = std::array::from_fn(|i| model.joints[i].limits.lower);
        let upper: [f64; N] = std::array::from_fn(|i| model.joints[i].limits.upper);
        let q_ref = SVector::<f64, N>::from_fn(|i, _| 0.0_f64.clamp(lower[i], upper[i]));
        let ref_poses = nominal.body_isometries(&q_ref);
        let body_pose = |b: usize| {
            if b == 0 {
                Isometry3::identity()
            } else {
                ref_poses[b - 1]
            }
        };

        let mut world = World::new();

        // Bodies: the fixed base and one dynamic body per arm joint.
        let base = world.bodies.insert(RigidBodyBuilder::fixed());
        let mut body_inertial = [Inertial {
            mass: 0.0,
            com: Vector3::zeros(),
            inertia: Matrix3::zeros(),
        }; N];
        let mut links = [base; N];
        for i in 0..N {
            let own = model
                .body_inertial(i + 1, GripperInertia::Included)
                .filter(|b| b.mass > 0.0)
                .ok_or_else(|| Error::InvalidParameter {
                    name: "model.links",
                    value: model.joints[i].child_link.clone(),
                    reason: "every moving arm body needs mass".into(),
                })?;
            let s = unit.mass(i);
            body_inertial[i] = Inertial {
                mass: own.mass * s,
                com: own.com,
                inertia: own.inertia * s,
            };
            links[i] = world.bodies.insert(
                RigidBodyBuilder::dynamic()
                    .pose(rpose(&ref_poses[i]))
                    .can_sleep(false)
                    .additional_mass_properties(mass_properties(&body_inertial[i])),
            );
        }

        // The table, and whether body 1 sits in it.
        let table_shape = config.table.as_ref().map(|t| {
            let shape = SharedShape::cuboid(t.size.x / 2.0, t.size.y / 2.0, t.size.z / 2.0);
            let pose =
                Isometry3::translation(t.center_xy.x, t.center_xy.y, t.top_height - t.size.z / 2.0);
            (shape, pose, t.friction)
        });

        // Arm colliders: every link's shapes on the body it is part of.
        let mut skipped_meshes = 0;
        // (body, shape, pose in body, (gripper joint, pose in its child frame)).
        type ArmShape = (
            usize,
            SharedShape,
            Isometry3<f64>,
            Option<(usize, Isometry3<f64>)>,
        );
        let mut arm_shapes: Vec<ArmShape> = Vec::new();
        for link in &model.links {
            let (body, link_in_body) = match link.attached_to {
                Attachment::Body(b) => (b, link.offset),
                Attachment::Gripper(k) => {
                    let (b, pose) = model.gripper_joint_pose_in_body(k);
                    (b, pose * link.offset)
                }
            };
            for c in &link.collisions {
                match shape_of(&c.shape) {
                    Some((shape, fix)) => {
                        let finger = match link.attached_to {
                            Attachment::Gripper(k) => Some((k, link.offset * c.origin * fix)),
                            Attachment::Body(_) => None,
                        };
                        arm_shapes.push((body, shape, link_in_body * c.origin * fix, finger))
                    }
                    None => skipped_meshes += 1,
                }
            }
        }
        let mut table_excluded = Vec::new();
        if let Some((tshape, tpose, _)) = &table_shape {
            let overlaps = arm_shapes.iter().any(|(b, shape, pose, _)| {
                *b == 1
                    && rapier3d::parry::query::intersection_test(
                        &rpose(&(body_pose(1) * pose)),
                        shape.as_ref(),
                        &rpose(tpose),
                        tshape.as_ref(),
                    )
                    .map(|r| r.intersecting)
                    .unwrap_or(true)
            });
            if overlaps {
                table_excluded.push(1);
            }
        }
        let mut finger_shapes: Vec<(usize, ColliderHandle, usize, Isometry3<f64>)> = Vec::new();
        for (body, shape, pose, finger) in arm_shapes {
            let handle = if body == 0 { base } else { links[body - 1] };
            let g = if body == 0 || table_excluded.contains(&body) {
                groups(G_MOUNT, G_OBJECT)
            } else {
                groups(G_ARM, G_TABLE | G_OBJECT)
            };
            let ch = world.colliders.insert_with_parent(
                ColliderBuilder::new(shape)
                    .position(rpose(&pose))
                    .density(0.0)
                    .friction(config.arm_friction)
                    .collision_groups(g),
                handle,
                &mut world.bodies,
            );
            if let Some((k, post)) = finger {
                finger_shapes.push((body, ch, k, post));
            }
        }
        if let Some((shape, pose, friction)) = table_shape {
            let table = world
                .bodies
                .insert(RigidBodyBuilder::fixed().pose(rpose(&pose)));
            world.colliders.insert_with_parent(
                ColliderBuilder::new(shape)
                    .friction(friction)
                    .collision_groups(groups(G_TABLE, G_ARM | G_OBJECT)),
                table,
                &mut world.bodies,
            );
        }
        let (fixtures, objects) = add_boxes(&mut world, &config);
        let gripper = build_gripper(
            model,
            &config.gripper,
            &finger_shapes,
            &world,
            &Isometry3::identity(),
        )?;
        for h in links.iter().chain(objects.iter()) {
            if let Some(rb) = world.bodies.get_mut(*h) {
                rb.recompute_mass_properties_from_colliders(&world.colliders);
            }
        }

        // The multibody: revolute joints with the model's frames.
        let mut mb_handle = None;
        for (i, j) in model.joints.iter().enumerate() {
            let align = RRotation::from_rotation_arc(RVector::X, rvec(&j.axis.into_inner()));
            let frame2 = RPose::from_rotation(align);
            let frame1 = rpose(&j.origin) * frame2;
            let mut b = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
                .local_frame1(frame1)
                .local_frame2(frame2)
                .contacts_enabled(false);
            if j.kind == JointKind::Revolute
                && j.limits.lower.is_finite()
                && j.limits.upper.is_finite()
            {
                b = b.limits(JointAxis::AngX, [j.limits.lower, j.limits.upper]);
            }
            let parent = if i == 0 { base } else { links[i - 1] };
            let h = world
                .multibody_joints
                .insert(parent, links[i], b.build(), true)
                .ok_or_else(|| Error::InvalidParameter {
                    name: "model.joints",
                    value: j.name.clone(),
                    reason: "rapier refused the multibody joint".into(),
                })?;
            mb_handle.get_or_insert(h);
        }
        let mb_handle = mb_handle.ok_or_else(|| Error::InvalidParameter {
            name: "model.joints",
            value: "[]".into(),
            reason: "the arm has no joints".into(),
        })?;

        let mut link_id = [0; N];
        for i in 0..N {
            link_id[i] = world
                .multibody_joints
                .rigid_body_link(links[i])
                .map(|l| l.id)
                .unwrap_or(usize::MAX);
        }
        let mut dof = [0; N];
        {
            let World {
                bodies,
                multibody_joints,
                ..
            } = &mut world;
            let (mb, _) =
                multibody_joints
                    .get_mut(mb_handle)
                    .ok_or_else(|| Error::InvalidParameter {
                        name: "model.joints",
                        value: model.name.clone(),
                        reason: "the multibody was not created".into(),
                    })?;
            // Collapses the root's free joint into a fixed one (the base is
            // fixed): the generalized vectors then have exactly N entries.
            mb.forward_kinematics(bodies, true);
            if mb.ndofs() != N {
                return Err(Error::InvalidParameter {
                    name: "model.joints",
                    value: mb.ndofs().to_string(),
                    reason: format!("the multibody has that many DoFs, expected {N}"),
                });
            }
            mb.set_self_contacts_enabled(false);
            for i in 0..N {
                let link = mb.link(link_id[i]).ok_or_else(|| Error::InvalidParameter {
                    name: "model.joints",
                    value: model.joints[i].name.clone(),
                    reason: "no multibody link for this joint".into(),
                })?;
                dof[i] = link.assembly_id();
            }
            for i in 0..N {
                mb.damping_mut()[dof[i]] = unit.viscous(i);
                mb.frictions_mut()[dof[i]] = unit.coulomb(i);
                mb.armature_mut()[dof[i]] = armature[i];
            }
            mb.update_rigid_bodies(bodies, true);
        }

        let params = integration_parameters(&config);

        if let Some(g) = &gripper {
            place_fingers(g, g.max_width, &mut world.colliders);
        }
        let mut plant = Self {
            name: model.name.clone(),
            gravity: rvec(&config.gravity),
            unit: unit.clone(),
            params,
            pipeline: PhysicsPipeline::new(),
            pristine: world.clone(),
            world,
            links,
            base,
            mb_handle,
            link_id,
            dof,
            axis: std::array::from_fn(|i| rvec(&model.joints[i].axis.into_inner())),
            effort: std::array::from_fn(|i| model.joints[i].limits.effort),
            gain: std::array::from_fn(|i| unit.gain(i)),
            limited: std::array::from_fn(|i| {
                model.joints[i].kind == JointKind::Revolute
                    && lower[i].is_finite()
                    && upper[i].is_finite()
            }),
            lower,
            upper,
            body_inertial,
            tcp: model.tcp,
            flange: model.flange,
            object_names: config.objects.iter().map(|o| o.name.clone()).collect(),
            objects,
            fixtures,
            gripper,
            table_excluded,
            skipped_meshes,
            payload: None,
            time: 0.0,
            q: q_ref,
            qd: SVector::zeros(),
            applied: SVector::zeros(),
            config,
        };
        plant.reset(&q_ref)?;
        Ok(plant)
    }

    /// The robot's name.
    pub fn robot_name(&self) -> &str {
        &self.name
    }

    /// The settings the plant was built with.
    pub fn config(&self) -> &RapierPlantConfig {
        &self.config
    }

    /// The hardware unit simulated.
    pub fn unit(&self) -> &HardwareUnit {
        &self.unit
    }

    /// The payload attached at the TCP, if any.
    pub fn payload(&self) -> Option<Payload> {
        self.payload
    }

    /// The joint torques applied in the last step (after the effort-limit
    /// clip and the unit's torque gain), N·m.
    pub fn applied_torque(&self) -> SVector<f64, N> {
        self.applied
    }

    /// Arm bodies kept out of table contact (see the module docs), by body
    /// index (`i` = moved by joint `i − 1`).
    pub fn table_excluded_bodies(&self) -> &[usize] {
        &self.table_excluded
    }

    /// Number of URDF mesh collisions skipped (only primitive shapes collide).
    pub fn skipped_meshes(&self) -> usize {
        self.skipped_meshes
    }

    /// Pose of body `body` (0 = base, `i` = moved by joint `i − 1`) in the
    /// base frame, as an isometry; `None` past the last body.
    pub fn body_isometry(&self, body: usize) -> Option<Isometry3<f64>> {
        let h = match body {
            0 => self.base,
            b if b <= N => self.links[b - 1],
            _ => return None,
        };
        self.world.bodies.get(h).map(|rb| niso(rb.position()))
    }

    fn body_iso(&self, body: usize) -> Isometry3<f64> {
        self.body_isometry(body).unwrap_or_else(Isometry3::identity)
    }

    /// Pose of every moving body's frame (body `i + 1`, the URDF frame of
    /// joint `i`'s child link) in the base frame, from the simulated bodies.
    pub fn link_poses(&self) -> [Pose; N] {
        std::array::from_fn(|i| Pose::from_isometry(&self.body_iso(i + 1)))
    }

    /// Pose of a frame rigidly attached to an arm body (e.g. from
    /// [`RobotModel::frame`]) in the base frame.
    pub fn frame_pose(&self, frame: &FrameRef) -> Pose {
        Pose::from_isometry(&(self.body_iso(frame.body) * frame.offset))
    }

    /// The TCP pose in the base frame: the simulated pose of the body
    /// carrying it (the last link) times the model's TCP offset.
    pub fn tcp_pose(&self) -> Pose {
        self.frame_pose(&self.tcp)
    }

    /// The flange pose in the base frame.
    pub fn flange_pose(&self) -> Pose {
        self.frame_pose(&self.flange)
    }

    /// Number of free boxes.
    pub fn num_objects(&self) -> usize {
        self.objects.len()
    }

    /// The name of box `i` ([`BoxObject::name`]).
    pub fn object_name(&self, i: usize) -> Option<&str> {
        self.object_names.get(i).map(String::as_str)
    }

    /// Pose of box `i`'s centre in the base frame.
    pub fn object_pose(&self, i: usize) -> Option<Pose> {
        let h = *self.objects.get(i)?;
        self.world
            .bodies
            .get(h)
            .map(|rb| Pose::from_isometry(&niso(rb.position())))
    }

    /// Poses of all boxes' centres in the base frame.
    pub fn object_poses(&self) -> Vec<Pose> {
        (0..self.objects.len())
            .filter_map(|i| self.object_pose(i))
            .collect()
    }

    /// Linear velocity of box `i`'s centre of mass in the base frame, m/s.
    pub fn object_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        let h = *self.objects.get(i)?;
        self.world.bodies.get(h).map(|rb| nvec(rb.linvel()))
    }

    /// Number of contact points in the scene (arm–table, arm–object,
    /// object–table, object–object) closer than [`TOUCH_DISTANCE`], from
    /// the last step.
    pub fn contact_count(&self) -> usize {
        self.world
            .narrow_phase
            .contact_pairs()
            .map(|pair| {
                pair.solver_manifolds()
                    .iter()
                    .map(|m| {
                        m.data
                            .solver_contacts
                            .iter()
                            .filter(|c| c.dist <= TOUCH_DISTANCE)
                            .count()
                    })
                    .sum::<usize>()
            })
            .sum()
    }

    /// Whether the plant simulates a parallel gripper (fingers and grasps).
    pub fn has_gripper(&self) -> bool {
        self.gripper.is_some()
    }

    /// The gripper's largest opening, m (0 without a gripper).
    pub fn gripper_max_width(&self) -> f64 {
        self.gripper.as_ref().map_or(0.0, |g| g.max_width)
    }

    /// The object held by the gripper (index into the boxes), if any.
    pub fn grasped_object(&self) -> Option<usize> {
        self.gripper.as_ref()?.grasp.map(|g| g.object)
    }

    /// Grasps made since the last reset.
    pub fn grasp_count(&self) -> u32 {
        self.gripper.as_ref().map_or(0, |g| g.grasps)
    }

    /// The finger pads' extent in the TCP frame, m: `([x_lo, x_hi], [z_lo,
    /// z_hi])` (x across the pads' width, z along the fingers towards the
    /// tips; the fingers close along y). `None` without a gripper.
    pub fn finger_pads(&self) -> Option<([f64; 2], [f64; 2])> {
        self.gripper.as_ref().map(|g| (g.pad_x, g.pad_z))
    }

    /// Full edge lengths of box `i`, m.
    pub fn object_size(&self, i: usize) -> Option<Vector3<f64>> {
        self.config.objects.get(i).map(|o| o.size)
    }

    /// Angular velocity of box `i` in the base frame, rad/s.
    pub fn object_angular_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        let h = *self.objects.get(i)?;
        self.world.bodies.get(h).map(|rb| nvec(rb.angvel()))
    }

    /// Sets the start pose of box `i` (its centre, base frame): it is there
    /// after the next [`JointPlant::reset`] (the box does not move now).
    pub fn set_object_start_pose(&mut self, i: usize, pose: &Pose) -> Result<()> {
        let h = self.object_handle(i, pose)?;
        if let Some(rb) = self.pristine.bodies.get_mut(h) {
            rb.set_position(rpose(&pose.to_isometry()), true);
        }
        self.config.objects[i].pose = *pose;
        Ok(())
    }

    /// Number of fixed boxes.
    pub fn num_fixtures(&self) -> usize {
        self.fixtures.len()
    }

    /// Pose of fixed box `i`'s centre in the base frame.
    pub fn fixture_pose(&self, i: usize) -> Option<Pose> {
        let h = *self.fixtures.get(i)?;
        self.world
            .bodies
            .get(h)
            .map(|rb| Pose::from_isometry(&niso(rb.position())))
    }

    /// Moves fixed box `i` (its centre, base frame) from the next
    /// [`JointPlant::reset`] on.
    pub fn set_fixture_pose(&mut self, i: usize, pose: &Pose) -> Result<()> {
        let h = match self.fixtures.get(i) {
            Some(h) if pose.is_finite() => *h,
            _ => {
                return Err(Error::InvalidParameter {
                    name: "fixture",
                    value: format!("{i}: {pose:?}"),
                    reason: format!(
                        "needs a fixture index < {} and a finite pose",
                        self.fixtures.len()
                    ),
                })
            }
        };
        if let Some(rb) = self.pristine.bodies.get_mut(h) {
            rb.set_position(rpose(&pose.to_isometry()), true);
        }
        self.config.fixtures[i].pose = *pose;
        Ok(())
    }

    fn object_handle(&self, i: usize, pose: &Pose) -> Result<RigidBodyHandle> {
        match self.objects.get(i) {
            Some(h) if pose.is_finite() => Ok(*h),
            _ => Err(Error::InvalidParameter {
                name: "object",
                value: format!("{i}: {pose:?}"),
                reason: format!(
                    "needs an object index < {} and a finite pose",
                    self.objects.len()
                ),
            }),
        }
    }

    /// One physics step of the gripper (see [`step_gripper`]).
    fn step_gripper(&mut self) {
        let Some(g) = self.gripper.as_mut() else {
            return;
        };
        let hand = self.links[g.body - 1];
        step_gripper(
            g,
            &mut self.world,
            hand,
            &self.objects,
            &self.config.objects,
            self.config.dt,
        );
    }

    /// What a rigid body of the scene is.
    fn contactor(&self, h: RigidBodyHandle) -> Contactor {
        if h == self.base {
            return Contactor::Arm(0);
        }
        if let Some(i) = self.links.iter().position(|l| *l == h) {
            return Contactor::Arm(i + 1);
        }
        if let Some(i) = self.objects.iter().position(|l| *l == h) {
            return Contactor::Object(i);
        }
        if let Some(i) = self.fixtures.iter().position(|l| *l == h) {
            return Contactor::Fixture(i);
        }
        Contactor::Table
    }

    /// The pairs of scene parts touching (contact points closer than
    /// [`TOUCH_DISTANCE`]) after the last step, each pair once.
    pub fn touching(&self) -> Vec<(Contactor, Contactor)> {
        let mut out = Vec::new();
        for pair in self.world.narrow_phase.contact_pairs() {
            let touching = pair.solver_manifolds().iter().any(|m| {
                m.data
                    .solver_contacts
                    .iter()
                    .any(|c| c.dist <= TOUCH_DISTANCE)
            });
            if !touching {
                continue;
            }
            let body = |c| {
                self.world
                    .colliders
                    .get(c)
                    .and_then(|c| c.parent())
                    .map(|h| self.contactor(h))
            };
            if let (Some(a), Some(b)) = (body(pair.collider1), body(pair.collider2)) {
                let p = if a <= b { (a, b) } else { (b, a) };
                if !out.contains(&p) {
                    out.push(p);
                }
            }
        }
        out
    }

    fn multibody(&self) -> Option<&Multibody> {
        self.world
            .multibody_joints
            .get(self.mb_handle)
            .map(|(mb, _)| mb)
    }

    /// Reads q and q̇ back from the multibody.
    fn read_state(&mut self) {
        let mut q = self.q;
        let mut qd = self.qd;
        if let Some(mb) = self.multibody() {
            let v = mb.generalized_velocity();
            for i in 0..N {
                q[i] = mb
                    .link(self.link_id[i])
                    .map_or(f64::NAN, |l| l.joint().coords()[3]);
                qd[i] = v.get(self.dof[i]).copied().unwrap_or(f64::NAN);
            }
        } else {
            q.fill(f64::NAN);
        }
        self.q = q;
        self.qd = qd;
    }

    /// Sets the mass properties of the body carrying the TCP (own mass
    /// plus the payload).
    fn apply_payload(&mut self) {
        let b = self.tcp.body;
        if b == 0 {
            return;
        }
        let own = self.body_inertial[b - 1];
        let total = match self.payload {
            Some(p) if p.mass > 0.0 => {
                let r = self.tcp.offset.rotation.to_rotation_matrix();
                let part = Inertial {
                    mass: p.mass,
                    com: (self.tcp.offset * nalgebra::Point3::from(p.com_in_tcp)).coords,
                    inertia: r.matrix()
                        * Matrix3::from_diagonal(&p.inertia_diag)
                        * r.matrix().transpose(),
                };
                Inertial::combine([own, part]).unwrap_or(own)
            }
            _ => own,
        };
        let World {
            bodies,
            colliders,
            multibody_joints,
            ..
        } = &mut self.world;
        if let Some(rb) = bodies.get_mut(self.links[b - 1]) {
            rb.set_additional_mass_properties(mass_properties(&total), true);
            rb.recompute_mass_properties_from_colliders(colliders);
        }
        if let Some((mb, _)) = multibody_joints.get_mut(self.mb_handle) {
            mb.forward_kinematics(bodies, true);
            mb.update_rigid_bodies(bodies, true);
        }
    }
}

impl<const N: usize> JointPlant<N> for RapierPlant<N> {
    fn dt(&self) -> f64 {
        self.config.dt
    }

    fn time(&self) -> f64 {
        self.time
    }

    fn q(&self) -> SVector<f64, N> {
        self.q
    }

    fn qd(&self) -> SVector<f64, N> {
        self.qd
    }

    /// One physics step: `tau` (N·m) clipped to the effort limits, times the
    /// unit's torque gains, applied as `±τ·axis` body torques; friction,
    /// armature, limits and contacts act inside rapier. A non-finite command
    /// is rejected before stepping; a non-finite or runaway state
    /// (|q̇| > [`RUNAWAY_JOINT_VELOCITY`]) after it is an
    /// [`Error::Diverged`].
    fn step(&mut self, tau: &SVector<f64, N>) -> Result<()> {
        if let Some(i) = tau.iter().position(|t| !t.is_finite()) {
            return Err(Error::Diverged {
                time: self.time,
                reason: format!("non-finite torque command on joint {} ({})", i + 1, tau[i]),
            });
        }
        let mut body_torque = [RVector::ZERO; N];
        for i in 0..N {
            let t = tau[i].clamp(-self.effort[i], self.effort[i]) * self.gain[i];
            self.applied[i] = t;
            let Some(rb) = self.world.bodies.get(self.links[i]) else {
                continue;
            };
            let a = (rb.position().rotation * self.axis[i]) * t;
            body_torque[i] += a;
            if i > 0 {
                body_torque[i - 1] -= a;
            }
        }
        for (h, t) in self.links.iter().zip(body_torque.iter()) {
            if let Some(rb) = self.world.bodies.get_mut(*h) {
                rb.reset_torques(false);
                rb.add_torque(*t, true);
            }
        }
        if let Some((mb, _)) = self.world.multibody_joints.get_mut(self.mb_handle) {
            for i in 0..N {
                if !self.limited[i] {
                    continue;
                }
                let margin = LIMIT_MARGIN + 2.0 * self.qd[i].abs() * self.config.dt;
                let near = self.q[i] < self.lower[i] + margin || self.q[i] > self.upper[i] - margin;
                if let Some(link) = mb.link_mut(self.link_id[i]) {
                    link.joint.data.limit_axes.set(JointAxesMask::ANG_X, near);
                }
            }
        }
        self.step_gripper();
        let w = &mut self.world;
        self.pipeline.step(
            self.gravity,
            &self.params,
            &mut w.islands,
            &mut w.broad_phase,
            &mut w.narrow_phase,
            &mut w.bodies,
            &mut w.colliders,
            &mut w.impulse_joints,
            &mut w.multibody_joints,
            &mut w.soft_bodies,
            &mut w.ccd_solver,
            &(),
            &(),
        );
        self.time += self.config.dt;
        self.read_state();
        let finite = self.q.iter().chain(self.qd.iter()).all(|v| v.is_finite());
        if !finite || self.qd.amax() > RUNAWAY_JOINT_VELOCITY {
            return Err(Error::Diverged {
                time: self.time,
                reason: format!(
                    "joint state non-finite or runaway (q = {:?}, q̇ = {:?})",
                    self.q.as_slice(),
                    self.qd.as_slice()
                ),
            });
        }
        for (i, h) in self.objects.iter().enumerate() {
            if let Some(rb) = self.world.bodies.get(*h) {
                let ok =
                    rb.linvel().is_finite() && rb.angvel().is_finite() && rb.position().is_finite();
                if !ok {
                    return Err(Error::Diverged {
                        time: self.time,
                        reason: format!("object {i} state non-finite"),
                    });
                }
            }
        }
        Ok(())
    }

    /// Restores the world to its state at construction (boxes at their start
    /// poses, no contacts, solver caches empty), keeps the payload, and puts
    /// the arm at `q` (rad, within the joint limits) at rest; time to 0.
    fn reset(&mut self, q: &SVector<f64, N>) -> Result<()> {
        for i in 0..N {
            let tol = 1e-9;
            if !(q[i].is_finite() && q[i] >= self.lower[i] - tol && q[i] <= self.upper[i] + tol) {
                return Err(Error::InvalidParameter {
                    name: "q",
                    value: format!("{:?}", q.as_slice()),
                    reason: format!(
                        "joint {} must be finite and within [{}, {}] rad",
                        i + 1,
                        self.lower[i],
                        self.upper[i]
                    ),
                });
            }
        }
        self.world = self.pristine.clone();
        self.pipeline = PhysicsPipeline::new();
        {
            let World {
                bodies,
                multibody_joints,
                ..
            } = &mut self.world;
            if let Some((mb, _)) = multibody_joints.get_mut(self.mb_handle) {
                // Coordinates to exactly 0, then to exactly q.
                let mut disp = [0.0; N];
                for i in 0..N {
                    disp[self.dof[i]] = mb
                        .link(self.link_id[i])
                        .map_or(0.0, |l| -l.joint().coords()[3]);
                }
                mb.apply_displacements(&disp);
                for i in 0..N {
                    disp[self.dof[i]] = q[i];
                }
                mb.apply_displacements(&disp);
                mb.generalized_velocity_mut().fill(0.0);
                mb.forward_kinematics(bodies, true);
                mb.update_rigid_bodies(bodies, true);
            }
            for h in &self.links {
                if let Some(rb) = bodies.get_mut(*h) {
                    rb.set_vels(RigidBodyVelocity::zero(), false);
                    rb.reset_torques(false);
                }
            }
        }
        if let Some(g) = self.gripper.as_mut() {
            // The pristine world has the fingers open and no grasp joint.
            g.reset_open();
        }
        self.apply_payload();
        self.time = 0.0;
        self.applied = SVector::zeros();
        self.read_state();
        self.qd = SVector::zeros();
        Ok(())
    }

    /// Attaches `payload` rigidly at the TCP by adding its mass and inertia
    /// to the mass properties of the body carrying the TCP (effective from
    /// the next step, kept across resets); `None` removes it.
    fn set_payload(&mut self, payload: Option<Payload>) -> Result<()> {
        if let Some(p) = payload {
            if !(p.mass.is_finite() && p.mass >= 0.0 && p.mass < 50.0) {
                return Err(Error::InvalidParameter {
                    name: "payload.mass",
                    value: p.mass.to_string(),
                    reason: "must be in [0, 50) kg".into(),
                });
            }
            let ok = p.com_in_tcp.iter().all(|c| c.is_finite() && c.abs() < 1.0)
                && p.inertia_diag.iter().all(|i| i.is_finite() && *i >= 0.0);
            if !ok {
                return Err(Error::InvalidParameter {
                    name: "payload",
                    value: format!("{p:?}"),
                    reason: "COM within 1 m of the TCP, principal inertias finite and ≥ 0".into(),
                });
            }
        }
        self.payload = payload;
        self.apply_payload();
        Ok(())
    }

    /// Sets the target opening to `(1 − target) ×` the largest opening
    /// (`target` clipped to [0, 1]; NaN keeps the last target). The fingers
    /// move there from the next step (see the module docs).
    fn set_gripper_target(&mut self, target: f64) {
        if let Some(g) = self.gripper.as_mut() {
            if target.is_finite() {
                g.target = g.max_width * (1.0 - target.clamp(0.0, 1.0));
            }
        }
    }

    /// The simulated opening between the finger pads, m (the held object's
    /// width while grasping).
    fn gripper_width(&self) -> Option<f64> {
        self.gripper.as_ref().map(|g| g.width)
    }

    fn holds_object(&self) -> bool {
        self.grasped_object().is_some()
    }

    /// Removes the grasp joint and lets the held object fall out of the
    /// fingers: they hold their opening and do not touch it until the
    /// gripper opens past it (so it cannot be re-grasped before that).
    fn slip_grasp(&mut self) -> bool {
        let Some(g) = self.gripper.as_mut() else {
            return false;
        };
        let Some(held) = g.grasp.take() else {
            return false;
        };
        self.world.impulse_joints.remove(held.joint, true);
        g.slipping = Some((held.object, held.width));
        set_object_contacts_with_arm(&mut self.world, self.objects[held.object], false);
        true
    }
}
