//! The true plant: an arm in rapier3d (f64), as a reduced-coordinates multibody
//! on a table with free boxes, driven by joint torques.
//!
//! [`RapierPlant<N>`] implements [`JointPlant<N>`](crate::plant::JointPlant) for
//! an `N`-joint arm built from a [`RobotModel`](crate::RobotModel), a
//! [`HardwareUnit`](crate::HardwareUnit) and a [`RapierPlantConfig`]. It is what
//! the controllers' nominal model ([`crate::NominalModel`]) only approximates:
//! the hardware unit's friction, actuator gains and mass errors, rotor armature,
//! payloads, joint limits and contacts live here and nowhere else.
//!
//! # Frames
//!
//! The rapier world frame *is* the chain's base frame (z up): the robot base
//! sits at the origin, on the table top when [`TableConfig::top_height`] is 0.
//! Every pose and vector this module takes or returns is in the base frame.
//!
//! # How the physics is set up
//!
//! * **Multibody.** One rapier `Multibody` (reduced coordinates, a fixed root at
//!   the base) with one revolute joint per arm joint. Joint `i`'s frames come
//!   from the model (`ArmJoint::origin`, `ArmJoint::axis`), so the multibody's
//!   generalized coordinate of joint `i` *is* `q[i]` (same zero, same sign) and
//!   its rigid bodies' frames are the URDF body frames.
//! * **Mass.** Colliders have zero density. Each moving body gets the mass
//!   properties of
//!   [`RobotModel::body_inertial`](crate::RobotModel::body_inertial) (every link
//!   rigidly attached to it; on the last body the hand, the fingers at their
//!   reference positions and the TCP — i.e. the gripper, as in the nominal
//!   model), with mass and inertia multiplied by the unit's
//!   [`HardwareUnit::mass`](crate::HardwareUnit::mass) scale. The fingers'
//!   collision shapes move with the gripper (see [Gripper and
//!   grasping](#gripper-and-grasping)); their 15–20 g stay in the last body's
//!   mass at the reference opening.
//! * **Torques.** rapier has no joint-torque input: each step the commanded
//!   torque is clipped to the URDF effort limit and applied (served as asked,
//!   as a torque-sensed arm does; a unit's gain tolerance acts on the
//!   controller's feedback in [`SimArm`](crate::arm::SimArm)) as a pair of
//!   body torques `+τ·a` on the child body and `−τ·a` on the parent body (`a` =
//!   the joint axis in the world frame). A pure couple on two bodies joined by a
//!   revolute joint is exactly a generalized force `τ` on that joint and nothing
//!   else. User torques are reset every step.
//! * **Friction.** The unit's viscous friction is the multibody's per-DoF
//!   damping (integrated implicitly; it replaces rapier's 0.1 default), its
//!   Coulomb friction the multibody's per-DoF dry friction (MuJoCo's
//!   `frictionloss`: a velocity constraint whose impulse is bounded by `friction
//!   · dt`, so it holds the joint still up to that torque). A run's friction
//!   factor ([`RunVariation`](crate::unit::RunVariation)) scales both.
//! * **Armature.** Rotor inertia on the mass-matrix diagonal
//!   ([`RapierPlantConfig::armature`]; the FR3 defaults are MuJoCo Menagerie's).
//!   The nominal model has none: a source of mismatch under acceleration, none
//!   at rest.
//! * **Limits.** The URDF position limits are rapier joint limits on the
//!   multibody joints (soft constraints that push back once a joint passes its
//!   limit), switched on in the solver only near a limit (see [`LIMIT_MARGIN`]);
//!   effort limits clip the torque command.
//! * **Contacts.** Collision shapes from the URDF (boxes, cylinders, capsules,
//!   spheres; meshes are skipped, see [`RapierPlant::skipped_meshes`]).
//!   Arm–table and arm–object contacts are on, self-contacts (any two bodies of
//!   the arm, base included) are off. The first moving body is excluded from
//!   table contact when its shapes overlap the table at the reference
//!   configuration (the FR3's link 1 sits in the base mount, below the table
//!   top); see [`RapierPlant::table_excluded_bodies`].
//! * **Payload.**
//!   [`JointPlant::set_payload`](crate::plant::JointPlant::set_payload) adds the
//!   payload's mass and inertia (at its centre of mass in the TCP frame) to the
//!   mass properties of the body carrying the TCP, a rigid attachment that loads
//!   the arm through the physics (gravity and inertia); `None` restores the
//!   body's own mass. The payload has no collision shape. It is kept across
//!   [`JointPlant::reset`](crate::plant::JointPlant::reset).
//! * **Scene.** The table, fixed boxes ([`Fixture`]: desks, container walls,
//!   trays; movable between episodes with [`RapierPlant::set_fixture_pose`]) and
//!   free boxes ([`BoxObject`]: mass, friction, restitution, damping; start
//!   poses set with [`RapierPlant::set_object_start_pose`]). Contacts with a
//!   free box use the smaller friction coefficient of the two surfaces. rapier's
//!   contact recycling is off by default
//!   ([`RapierPlantConfig::contact_recycle_distance`]).
//! * **Reset.** The world is rebuilt from a pristine copy taken at construction
//!   (so a reset plant reproduces a fresh one bit for bit), the joint
//!   coordinates are set to `q` at rest through the multibody's generalized
//!   coordinates, forward kinematics places the bodies, the boxes go back to
//!   their start poses and the gripper opens.
//!
//! # Gripper and grasping
//!
//! The model's prismatic finger joints below the flange (the first without a
//! `<mimic>` drives, the others follow) make a parallel gripper on the body
//! carrying the TCP; its opening is the distance between the finger pads (0–8 cm
//! on the FR3, 0–8.5 cm on the UR5).
//! [`JointPlant::set_gripper_target`](crate::plant::JointPlant::set_gripper_target)
//! takes the absolute target in [0, 1] (0 open, 1 closed); each physics step the
//! opening moves towards `(1 − target) × max` as a first-order lag
//! ([`GripperConfig::time_constant`]) with a rate limit
//! ([`GripperConfig::max_speed`]), and the finger shapes are placed there (so a
//! closing finger pushes a box it meets, and the fingers close fully on
//! nothing).
//! [`JointPlant::gripper_width`](crate::plant::JointPlant::gripper_width)
//! reports the simulated opening.
//!
//! A **grasp** starts only while the fingers close under a target past the
//! midpoint (> 0.5), when they bracket a box from opposite sides: one of its
//! face normals within [`GripperConfig::max_misalignment`] of the finger axis,
//! both pads touching its faces (gap at most
//! [`GripperConfig::contact_tolerance`], penetration at most
//! [`GripperConfig::max_pad_penetration`]: a pad deeper inside is cutting
//! through the box, not holding it), and the
//! pads overlapping it along their width and length (by
//! [`GripperConfig::min_pad_overlap`]; closing above a box, or beside it, grasps
//! nothing). Then a rapier *fixed impulse joint* is created between the hand's
//! body and the box, anchored at the box's pose relative to the hand at that
//! moment (no snapping), with contacts between the two bodies off while it
//! holds; the opening stays at the box's width. The box's mass and inertia load
//! the arm through the joint (a 530 g box sags the DROID FR3 by several
//! millimetres more than a 90 g one), and it still collides with everything
//! else. Opening past the held width ([`GripperConfig::release_margin`]) removes
//! the joint; the box falls. Nothing is teleported and nothing is carried
//! kinematically. [`RapierPlant::grasped_object`] and
//! [`RapierPlant::grasp_count`] report it.
//!
//! **Contacts** are stiff: rapier's contact softness is set by
//! [`RapierPlantConfig::contact_frequency`] (500 Hz, damping ratio
//! [`RapierPlantConfig::contact_damping_ratio`] 1), so a 100 g box pressed at
//! the command clip sinks at most a few millimetres into the table, and no TCP
//! or finger penetrates a fixed surface by more than 5 mm
//! (`tests/contacts_hold.rs`). A floor [`TableConfig::floor_below`] under the
//! table catches anything that leaves it, so no object leaves the world.
//!
//! The hardware unit's sensor noise and latency are *not* applied here: the
//! plant's readings are exact, the sensor layer adds noise and delay.
//!
//! # Determinism
//!
//! Single-threaded rapier with the same inputs gives bit-identical trajectories
//! (tested with `to_bits()`).
//!
//! # Allocation
//!
//! The plant's [`step`](crate::plant::JointPlant::step) itself allocates
//! nothing, but rapier's step does (the multibody's LU factorization is rebuilt
//! into fresh matrices each step, and per-step work lists are taken and
//! dropped); see the bench `physics_step` for the measured count.
//!
//! # Layout
//!
//! - `config`: the scene and physics settings ([`RapierPlantConfig`],
//!   [`TableConfig`], [`Fixture`], [`BoxObject`], [`GripperConfig`]) and their
//!   validation; plain data.
//! - `convert`: nalgebra ↔ rapier conversions (vectors, poses, mass properties)
//!   and the model's collision shapes as rapier shapes on the arm bodies.
//! - `world`: the rapier world (every set rapier keeps between steps), collision
//!   groups, the table and the boxes, integration parameters.
//! - `gripper`: the parallel gripper: finger kinematics, grasp detection, the
//!   grasp joint, release and slips.
//! - `plant` and `build`: [`RapierPlant`] (the arm as a multibody, its
//!   read-outs, [`JointPlant`](crate::plant::JointPlant)) and the steps of
//!   [`RapierPlant::new`].
//!
//! The hand-held gripper source ([`crate::tasks::hand`]) is built from `config`,
//! `convert`, `world` and `gripper`; it has no arm and never uses the plant.
//! `config`, `convert`, `world` and `gripper`; it has no arm and never uses
//! the plant.

mod build;
pub(crate) mod config;
pub(crate) mod convert;
pub(crate) mod gripper;
mod plant;
pub(crate) mod world;

pub use config::{BoxObject, Fixture, GripperConfig, RapierPlantConfig, TableConfig};
pub use plant::{
    Contactor, Fr3RapierPlant, RapierPlant, Ur5RapierPlant, LIMIT_MARGIN, RUNAWAY_JOINT_VELOCITY,
    TOUCH_DISTANCE,
};
