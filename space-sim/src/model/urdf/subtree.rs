//! The walk of the chain base's subtree, depth first in file order: every link with its
//! mass and collision shapes on the arm body (or gripper joint) it is attached to, every
//! moving joint as an arm joint (on the chain) or a gripper joint (off it), fixed joints
//! folded into the offsets.

use std::collections::HashSet;

use nalgebra::{Isometry3, Unit, Vector3};

use super::chain::{Chain, Tree};
use super::{Loader, MAX_EFFORT};
use crate::error::{Error, Result};
use crate::model::{
    ArmJoint, Attachment, ChainSpec, GripperJoint, JointDynamics, JointKind, JointLimits, LinkInfo,
    Mimic,
};

/// What the walk found: the arm joints (by body), the gripper joints and the links, in
/// the order the model keeps them.
pub(super) struct Parts {
    pub(super) joints: Vec<ArmJoint>,
    pub(super) gripper_joints: Vec<GripperJoint>,
    pub(super) links: Vec<LinkInfo>,
}

/// A link to visit: its name, what it is attached to, its offset in that frame, and
/// whether it is below the flange.
type Visit<'r> = (&'r str, Attachment, Isometry3<f64>, bool);

/// A moving joint's checked elements.
struct Moving {
    kind: JointKind,
    axis: Unit<Vector3<f64>>,
    limits: JointLimits,
    dynamics: JointDynamics,
}

impl<'r> Loader<'r> {
    /// Walks the subtree of `spec.base` (see the module docs).
    pub(super) fn walk(
        &mut self,
        spec: &ChainSpec,
        tree: &Tree<'r>,
        chain: &Chain,
    ) -> Result<Parts> {
        let robot = self.robot;
        let mut joints: Vec<Option<ArmJoint>> = vec![None; chain.dof];
        let mut gripper_joints = Vec::new();
        let mut links = Vec::new();
        let mut stack: Vec<Visit<'r>> = vec![(
            robot.links[tree.link_index[spec.base.as_str()]]
                .name
                .as_str(),
            Attachment::Body(0),
            Isometry3::identity(),
            false,
        )];
        let mut visited = HashSet::new();
        while let Some((name, attached_to, offset, gripper)) = stack.pop() {
            if !visited.insert(name) {
                continue;
            }
            let link = &robot.links[tree.link_index[name]];
            let inertial = self.inertial(link)?;
            let collisions = self.collisions(link)?;
            links.push(LinkInfo {
                name: name.to_string(),
                attached_to,
                offset,
                inertial,
                collisions,
                gripper,
            });
            let below_flange = gripper || name == spec.flange;
            let kids = tree.children.get(name).map(Vec::as_slice).unwrap_or(&[]);
            let mut pending = Vec::with_capacity(kids.len());
            for &ji in kids {
                let j = &robot.joints[ji];
                let origin =
                    offset * self.origin(&j.origin, || format!("joint `{}` <origin>", j.name))?;
                let child = j.child.link.as_str();
                let Some(m) = self.moving(j)? else {
                    pending.push((child, attached_to, origin, below_flange));
                    continue;
                };
                if let Some(&body) = chain.body_of_joint.get(&ji) {
                    joints[body - 1] = Some(ArmJoint {
                        name: j.name.clone(),
                        child_link: child.to_string(),
                        kind: m.kind,
                        origin,
                        axis: m.axis,
                        limits: m.limits,
                        dynamics: m.dynamics,
                    });
                    pending.push((child, Attachment::Body(body), Isometry3::identity(), false));
                } else {
                    let index = gripper_joints.len();
                    gripper_joints.push(GripperJoint {
                        name: j.name.clone(),
                        child_link: child.to_string(),
                        kind: m.kind,
                        parent: attached_to,
                        origin,
                        axis: m.axis,
                        limits: m.limits,
                        dynamics: m.dynamics,
                        mimic: self.mimic(j)?,
                        gripper: below_flange,
                    });
                    let visit = (
                        child,
                        Attachment::Gripper(index),
                        Isometry3::identity(),
                        below_flange,
                    );
                    pending.push(visit);
                }
            }
            // Reversed, so that the stack visits children in file order.
            stack.extend(pending.into_iter().rev());
        }
        // Every arm joint is on the path below the base, so the walk met it.
        let joints: Vec<ArmJoint> = joints.into_iter().flatten().collect();
        if joints.len() != chain.dof {
            return Err(Error::Topology {
                path: self.path(),
                element: format!("chain `{}` -> `{}`", spec.base, spec.tcp),
                message: "an arm joint was not reached from the base".into(),
            });
        }
        Ok(Parts {
            joints,
            gripper_joints,
            links,
        })
    }

    /// The checked elements of a moving joint (kind, axis, limits, dynamics); `None` for a
    /// fixed joint.
    fn moving(&mut self, j: &urdf_rs::Joint) -> Result<Option<Moving>> {
        let kind = match j.joint_type {
            urdf_rs::JointType::Fixed => return Ok(None),
            urdf_rs::JointType::Revolute => JointKind::Revolute,
            urdf_rs::JointType::Continuous => JointKind::Continuous,
            urdf_rs::JointType::Prismatic => JointKind::Prismatic,
            _ => return Err(self.unsupported_type(j)),
        };
        let axis = self.axis(j)?;
        let limits = self.limits(j, kind)?;
        let dynamics = j
            .dynamics
            .as_ref()
            .map(|d| JointDynamics {
                damping: d.damping,
                friction: d.friction,
            })
            .unwrap_or_default();
        let (damping, friction) = (dynamics.damping, dynamics.friction);
        let plausible = |v: f64| v.is_finite() && (0.0..=MAX_EFFORT).contains(&v);
        if !(plausible(damping) && plausible(friction)) {
            return Err(Error::MalformedUrdf {
                path: self.path(),
                element: format!("joint `{}` <dynamics>", j.name),
                message: format!(
                    "damping {damping} and friction {friction} must be finite, \
                     not negative and at most {MAX_EFFORT}"
                ),
            });
        }
        Ok(Some(Moving {
            kind,
            axis,
            limits,
            dynamics,
        }))
    }

    /// A gripper joint's `<mimic>`, its multiplier and offset finite.
    fn mimic(&self, j: &urdf_rs::Joint) -> Result<Option<Mimic>> {
        let Some(m) = &j.mimic else {
            return Ok(None);
        };
        let (k, c) = (m.multiplier.unwrap_or(1.0), m.offset.unwrap_or(0.0));
        if !(k.is_finite() && c.is_finite()) {
            return Err(Error::MalformedUrdf {
                path: self.path(),
                element: format!("joint `{}` <mimic>", j.name),
                message: format!("multiplier {k} and offset {c} must be finite"),
            });
        }
        Ok(Some(Mimic {
            joint: m.joint.clone(),
            multiplier: k,
            offset: c,
        }))
    }
}
