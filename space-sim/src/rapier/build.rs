//! The construction steps of [`RapierPlant::new`](super::RapierPlant::new),
//! in the order they run (the order of insertion into the rapier world is
//! part of the plant's bit-for-bit determinism): inputs checked, the
//! reference configuration, the arm's rigid bodies, the arm's colliders (and
//! which body stays off the table), and the multibody with the unit's
//! friction and the armature. The table, boxes and gripper come from
//! [`world`](super::world) and [`gripper`](super::gripper).

use nalgebra::{Isometry3, Matrix3, SVector, Vector3};
use rapier3d::dynamics::{
    GenericJointBuilder, JointAxesMask, JointAxis, MultibodyJointHandle, RigidBodyBuilder,
    RigidBodyHandle,
};
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};

use super::config::RapierPlantConfig;
use super::convert::{body_shapes, mass_properties, rpose, rvec, BodyShape};
use super::gripper::FingerCollider;
use super::world::{hand_groups, mount_groups, table_shape, World};
use crate::model::{GripperInertia, Inertial, JointKind, RobotModel};
use crate::{Error, HardwareUnit, Result};

/// Refuses a model, unit or config the plant cannot simulate with `N`
/// revolute or continuous arm joints.
pub(super) fn check_inputs<const N: usize>(
    model: &RobotModel,
    unit: &HardwareUnit,
    config: &RapierPlantConfig,
) -> Result<()> {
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
    Ok(())
}

/// The reference configuration the plant is built at: every joint at 0
/// clamped into its limits (rad), and the bodies' poses there (base frame).
pub(super) struct Reference<const N: usize> {
    /// Lower position limits, rad.
    pub(super) lower: [f64; N],
    /// Upper position limits, rad.
    pub(super) upper: [f64; N],
    /// The configuration, rad.
    pub(super) q: SVector<f64, N>,
    /// Pose of body `i + 1` at `q`.
    pub(super) poses: [Isometry3<f64>; N],
}

impl<const N: usize> Reference<N> {
    /// The reference configuration of `model` (from its nominal model, the
    /// gripper included).
    pub(super) fn of(model: &RobotModel) -> Result<Self> {
        let nominal = model.nominal::<N>(GripperInertia::Included)?;
        let lower: [f64; N] = std::array::from_fn(|i| model.joints[i].limits.lower);
        let upper: [f64; N] = std::array::from_fn(|i| model.joints[i].limits.upper);
        let q = SVector::<f64, N>::from_fn(|i, _| 0.0_f64.clamp(lower[i], upper[i]));
        let poses = nominal.body_isometries(&q);
        Ok(Self {
            lower,
            upper,
            q,
            poses,
        })
    }

    /// Pose of body `b` (0 = base).
    fn body_pose(&self, b: usize) -> Isometry3<f64> {
        if b == 0 {
            Isometry3::identity()
        } else {
            self.poses[b - 1]
        }
    }
}

/// The arm's rigid bodies.
#[derive(Clone, Copy, Debug)]
pub(super) struct ArmBodies<const N: usize> {
    /// The fixed base (body 0).
    pub(super) base: RigidBodyHandle,
    /// Rigid body of body `i + 1` (moved by joint `i`).
    pub(super) links: [RigidBodyHandle; N],
    /// Scaled mass properties of body `i + 1`, in its frame (no payload).
    pub(super) inertial: [Inertial; N],
}

impl<const N: usize> ArmBodies<N> {
    /// The rigid body of body `b` (0 = base).
    fn handle(&self, b: usize) -> RigidBodyHandle {
        if b == 0 {
            self.base
        } else {
            self.links[b - 1]
        }
    }
}

/// Adds the fixed base and one dynamic body per arm joint, at the reference
/// poses, carrying the model's mass properties scaled by the unit's.
pub(super) fn add_arm_bodies<const N: usize>(
    world: &mut World,
    model: &RobotModel,
    unit: &HardwareUnit,
    reference: &Reference<N>,
) -> Result<ArmBodies<N>> {
    let base = world.bodies.insert(RigidBodyBuilder::fixed());
    let mut inertial = [Inertial {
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
        inertial[i] = Inertial {
            mass: own.mass * s,
            com: own.com,
            inertia: own.inertia * s,
        };
        links[i] = world.bodies.insert(
            RigidBodyBuilder::dynamic()
                .pose(rpose(&reference.poses[i]))
                .can_sleep(false)
                .additional_mass_properties(mass_properties(&inertial[i])),
        );
    }
    Ok(ArmBodies {
        base,
        links,
        inertial,
    })
}

/// What adding the arm's colliders found.
pub(super) struct ArmColliders {
    /// Arm bodies kept out of table contact.
    pub(super) table_excluded: Vec<usize>,
    /// URDF mesh collisions skipped.
    pub(super) skipped_meshes: usize,
    /// The finger shapes, for the gripper.
    pub(super) fingers: Vec<FingerCollider>,
}

/// Whether body 1's shapes overlap the table at the reference configuration
/// (the FR3's link 1 sits in the base mount, below the table top).
fn body1_in_table<const N: usize>(
    shapes: &[BodyShape],
    reference: &Reference<N>,
    config: &RapierPlantConfig,
) -> bool {
    let Some(t) = &config.table else {
        return false;
    };
    let (tshape, tpose) = (table_shape(t), t.pose());
    shapes.iter().any(|s| {
        s.body == 1
            && rapier3d::parry::query::intersection_test(
                &rpose(&(reference.body_pose(1) * s.pose)),
                s.shape.as_ref(),
                &rpose(&tpose),
                tshape.as_ref(),
            )
            .map(|r| r.intersecting)
            .unwrap_or(true)
    })
}

/// Adds every link's collision shapes on the body it is part of (the base
/// and a body sitting in the table touch objects only), with the arm's
/// friction and no density.
pub(super) fn add_arm_colliders<const N: usize>(
    world: &mut World,
    model: &RobotModel,
    config: &RapierPlantConfig,
    bodies: &ArmBodies<N>,
    reference: &Reference<N>,
) -> ArmColliders {
    let (shapes, skipped_meshes) = body_shapes(model);
    let mut table_excluded = Vec::new();
    if body1_in_table(&shapes, reference, config) {
        table_excluded.push(1);
    }
    let mut fingers = Vec::new();
    for s in shapes {
        let g = if s.body == 0 || table_excluded.contains(&s.body) {
            mount_groups()
        } else {
            hand_groups()
        };
        let collider = world.attach_arm_shape(
            bodies.handle(s.body),
            s.shape,
            &s.pose,
            config.arm_friction,
            g,
        );
        if let Some((joint, post)) = s.finger {
            fingers.push(FingerCollider {
                body: s.body,
                collider,
                joint,
                post,
            });
        }
    }
    ArmColliders {
        table_excluded,
        skipped_meshes,
        fingers,
    }
}

/// Makes the bodies' mass properties include their colliders' (the boxes'
/// masses; the arm's shapes have no density).
pub(super) fn recompute_masses(world: &mut World, handles: &[RigidBodyHandle]) {
    for h in handles {
        if let Some(rb) = world.bodies.get_mut(*h) {
            rb.recompute_mass_properties_from_colliders(&world.colliders);
        }
    }
}

/// The arm's multibody: its handle, and per joint the multibody link and
/// the index of its DoF in the generalized vectors.
#[derive(Clone, Copy, Debug)]
pub(super) struct ArmMultibody<const N: usize> {
    /// Handle of the first joint (identifies the multibody).
    pub(super) handle: MultibodyJointHandle,
    /// Multibody link id of body `i + 1`.
    pub(super) link_id: [usize; N],
    /// Index of joint `i`'s DoF in the multibody's generalized vectors.
    pub(super) dof: [usize; N],
}

/// Inserts one revolute multibody joint per arm joint, with the model's
/// frames (so the generalized coordinate of joint `i` is `q[i]`) and its
/// position limits.
fn insert_joints<const N: usize>(
    world: &mut World,
    model: &RobotModel,
    bodies: &ArmBodies<N>,
) -> Result<MultibodyJointHandle> {
    let mut mb_handle = None;
    for (i, j) in model.joints.iter().enumerate() {
        let align = RRotation::from_rotation_arc(RVector::X, rvec(&j.axis.into_inner()));
        let frame2 = RPose::from_rotation(align);
        let frame1 = rpose(&j.origin) * frame2;
        let mut b = GenericJointBuilder::new(JointAxesMask::LOCKED_REVOLUTE_AXES)
            .local_frame1(frame1)
            .local_frame2(frame2)
            .contacts_enabled(false);
        if j.kind == JointKind::Revolute && j.limits.lower.is_finite() && j.limits.upper.is_finite()
        {
            b = b.limits(JointAxis::AngX, [j.limits.lower, j.limits.upper]);
        }
        let parent = if i == 0 {
            bodies.base
        } else {
            bodies.links[i - 1]
        };
        let h = world
            .multibody_joints
            .insert(parent, bodies.links[i], b.build(), true)
            .ok_or_else(|| Error::InvalidParameter {
                name: "model.joints",
                value: j.name.clone(),
                reason: "rapier refused the multibody joint".into(),
            })?;
        mb_handle.get_or_insert(h);
    }
    mb_handle.ok_or_else(|| Error::InvalidParameter {
        name: "model.joints",
        value: "[]".into(),
        reason: "the arm has no joints".into(),
    })
}

/// Builds the arm's multibody: the joints, the root collapsed into a fixed
/// joint (exactly `N` DoFs), self-contacts off, the unit's viscous and
/// Coulomb friction as per-DoF damping and dry friction, and `armature`
/// (kg·m² per joint) on the mass-matrix diagonal.
pub(super) fn add_multibody<const N: usize>(
    world: &mut World,
    model: &RobotModel,
    unit: &HardwareUnit,
    armature: &[f64],
    bodies: &ArmBodies<N>,
) -> Result<ArmMultibody<N>> {
    let handle = insert_joints(world, model, bodies)?;
    let link_id: [usize; N] = std::array::from_fn(|i| {
        world
            .multibody_joints
            .rigid_body_link(bodies.links[i])
            .map(|l| l.id)
            .unwrap_or(usize::MAX)
    });
    let mut dof = [0; N];
    let World {
        bodies: rigid_bodies,
        multibody_joints,
        ..
    } = world;
    let (mb, _) = multibody_joints
        .get_mut(handle)
        .ok_or_else(|| Error::InvalidParameter {
            name: "model.joints",
            value: model.name.clone(),
            reason: "the multibody was not created".into(),
        })?;
    // Collapses the root's free joint into a fixed one (the base is
    // fixed): the generalized vectors then have exactly N entries.
    mb.forward_kinematics(rigid_bodies, true);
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
    mb.update_rigid_bodies(rigid_bodies, true);
    Ok(ArmMultibody {
        handle,
        link_id,
        dof,
    })
}
