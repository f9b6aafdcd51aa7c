//! The parallel gripper and its grasps (see the
//! [module docs](super#gripper-and-grasping)): finger kinematics from the
//! robot model's prismatic gripper joints ([`build_gripper`]), the
//! first-order finger motion, grasp detection by bracketing a box between the
//! pads ([`bracket`]), the fixed joint that holds a grasped box, release and
//! fault-injected slips ([`step_gripper`], [`slip_grasp`]).
//!
//! The gripper lives on one rigid body (the arm body carrying the TCP, or a
//! hand-held body); poses are in that body's frame, the TCP frame or the base
//! frame as each item says; openings in m.

use nalgebra::{Isometry3, Translation3, Vector3};
use rapier3d::dynamics::{
    FixedJointBuilder, ImpulseJointHandle, ImpulseJointSet, RigidBodyHandle, RigidBodySet,
};
use rapier3d::geometry::{ColliderHandle, ColliderSet};
use rapier3d::math::Pose as RPose;

use super::config::{BoxObject, GripperConfig};
use super::convert::{niso, rpose};
use super::world::{set_object_contacts_with_arm, World};
use crate::model::{Attachment, GripperJoint, JointKind, RobotModel};
use crate::{Error, Result};

/// A grasp may start only while the closing command (0 open, 1 closed) is
/// above this: the gripper is closing past its midpoint. A command of 1e-5
/// (a policy's "open" with noise) moves the fingers by 1e-5 of their stroke
/// and never grasps.
pub(crate) const GRASP_COMMAND_MIN: f64 = 0.5;

/// A finger's collision shape as built: on `body`, for gripper joint
/// `joint`, at pose `post` in that joint's child frame.
#[derive(Clone, Copy, Debug)]
pub(crate) struct FingerCollider {
    /// The body carrying the gripper (index of the arm body).
    pub(crate) body: usize,
    /// The collider.
    pub(crate) collider: ColliderHandle,
    /// The gripper joint (index into [`RobotModel::gripper_joints`]).
    pub(crate) joint: usize,
    /// Pose of the shape in the joint's child frame.
    pub(crate) post: Isometry3<f64>,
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
    /// The closing command the target opening came from, in [0, 1] (0
    /// open, 1 closed).
    command: f64,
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
            self.command = target.clamp(0.0, 1.0);
            self.target = self.max_width * (1.0 - self.command);
        }
    }

    /// Whether the closing command is past its midpoint
    /// ([`GRASP_COMMAND_MIN`]): only then may a grasp start.
    fn closing_past_midpoint(&self) -> bool {
        self.command > GRASP_COMMAND_MIN
    }

    /// The opening now, m.
    pub(crate) fn width(&self) -> f64 {
        self.width
    }

    /// The largest opening, m.
    pub(crate) fn max_width(&self) -> f64 {
        self.max_width
    }

    /// The arm body carrying the hand.
    pub(crate) fn body(&self) -> usize {
        self.body
    }

    /// The pads' extent in the TCP frame, m: `([x_lo, x_hi], [z_lo, z_hi])`.
    pub(crate) fn pads(&self) -> ([f64; 2], [f64; 2]) {
        (self.pad_x, self.pad_z)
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
        self.command = 0.0;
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

/// A finger pad: the innermost shape of one finger joint, as a box in the
/// TCP frame with the finger at 0.
#[derive(Clone, Copy, Debug)]
struct Pad {
    joint: usize,
    /// Distance of the shape's inner face from the TCP's x–z plane, m.
    inner: f64,
    x: [f64; 2],
    z: [f64; 2],
}

/// The fingers found on the gripper's body: their shapes, their pads, and
/// the opening's linear map `scale · q_drive + bias`.
struct Fingers {
    shapes: Vec<FingerShape>,
    pads: Vec<Pad>,
    scale: f64,
    bias: f64,
}

/// Pose of gripper joint `j`'s frame (at position 0) in the frame of body
/// `body` after `reframe`, or `None` if the joint is not on that body.
fn joint_frame_on(
    model: &RobotModel,
    j: &GripperJoint,
    body: usize,
    reframe: &Isometry3<f64>,
) -> Option<Isometry3<f64>> {
    let in_body = match j.parent {
        Attachment::Body(b) if b == body => j.origin,
        Attachment::Body(_) => return None,
        Attachment::Gripper(p) => {
            let (b, parent) = model.gripper_joint_pose_in_body(p);
            if b != body {
                return None;
            }
            parent * j.origin
        }
    };
    Some(reframe * in_body)
}

/// The pad of shape `collider` at pose `pose` (TCP frame) for finger joint
/// `joint`; `None` if the collider is gone.
fn pad_of(
    world: &World,
    collider: ColliderHandle,
    pose: &Isometry3<f64>,
    joint: usize,
) -> Option<Pad> {
    let c = world.colliders.get(collider)?;
    let aabb = c.shape().compute_aabb(&rpose(pose));
    let inner = if aabb.mins.y >= 0.0 {
        aabb.mins.y
    } else if aabb.maxs.y <= 0.0 {
        -aabb.maxs.y
    } else {
        0.0
    };
    Some(Pad {
        joint,
        inner,
        x: [aabb.mins.x, aabb.maxs.x],
        z: [aabb.mins.z, aabb.maxs.z],
    })
}

/// Keeps the innermost pad per finger joint.
fn keep_innermost(pads: &mut Vec<Pad>, pad: Pad) {
    match pads.iter_mut().find(|p| p.joint == pad.joint) {
        Some(p) if p.inner <= pad.inner => {}
        Some(p) => *p = pad,
        None => pads.push(pad),
    }
}

/// The finger shapes of the prismatic gripper joints following `drive` on
/// `body`. `None` when a finger does not move along the TCP's y axis.
fn collect_fingers(
    model: &RobotModel,
    drive: usize,
    shapes: &[FingerCollider],
    world: &World,
    reframe: &Isometry3<f64>,
) -> Option<Fingers> {
    let body = model.tcp.body;
    let dj = &model.gripper_joints[drive];
    let tcp_inv = (reframe * model.tcp.offset).inverse();
    let mut out = Fingers {
        shapes: Vec::new(),
        pads: Vec::new(),
        scale: 0.0,
        bias: 0.0,
    };
    for (k, j) in model.gripper_joints.iter().enumerate() {
        if !is_finger(j) {
            continue;
        }
        let (mult, offset) = match &j.mimic {
            Some(m) if m.joint == dj.name => (m.multiplier, m.offset),
            Some(_) => continue,
            None => (1.0, 0.0),
        };
        let Some(pre) = joint_frame_on(model, j, body, reframe) else {
            continue;
        };
        let axis_tcp = tcp_inv.rotation * (pre.rotation * j.axis.into_inner());
        if axis_tcp.y.abs() < 0.99 {
            return None;
        }
        out.scale += mult;
        out.bias += offset;
        for s in shapes.iter().filter(|s| s.joint == k && s.body == body) {
            let f = FingerShape {
                collider: s.collider,
                pre,
                axis: j.axis.into_inner(),
                post: s.post,
                mult,
                offset,
                lo: j.limits.lower,
                hi: j.limits.upper,
            };
            // The shape's box in the TCP frame with the finger at 0.
            if let Some(pad) = pad_of(world, s.collider, &(tcp_inv * pre * f.post), k) {
                keep_innermost(&mut out.pads, pad);
            }
            out.shapes.push(f);
        }
    }
    Some(out)
}

/// Whether gripper joint `j` moves a finger (a prismatic joint below the
/// flange).
fn is_finger(j: &GripperJoint) -> bool {
    j.gripper && j.kind == JointKind::Prismatic
}

/// The overlap of the pads (the box both pads cover), TCP x and z, m.
fn pad_overlap(pads: &[Pad]) -> ([f64; 2], [f64; 2]) {
    let pad_x = pads.iter().fold([f64::MIN, f64::MAX], |a, p| {
        [a[0].max(p.x[0]), a[1].min(p.x[1])]
    });
    let pad_z = pads.iter().fold([f64::MIN, f64::MAX], |a, p| {
        [a[0].max(p.z[0]), a[1].min(p.z[1])]
    });
    (pad_x, pad_z)
}

/// The gripper of `model` from its finger shapes (`reframe`: the gripper
/// body's frame from the model's body frame): the first prismatic gripper
/// joint without a `<mimic>` drives, the others follow it (by their mimic
/// relation, or equally). `None` when the model has no prismatic fingers on
/// the TCP's body moving along the TCP's y axis.
pub(crate) fn build_gripper(
    model: &RobotModel,
    config: &GripperConfig,
    shapes: &[FingerCollider],
    world: &World,
    reframe: &Isometry3<f64>,
) -> Result<Option<Gripper>> {
    let Some(drive) = model
        .gripper_joints
        .iter()
        .position(|j| is_finger(j) && j.mimic.is_none())
    else {
        return Ok(None);
    };
    let Some(fingers) = collect_fingers(model, drive, shapes, world, reframe) else {
        return Ok(None);
    };
    if fingers.pads.len() < 2 || fingers.shapes.is_empty() || fingers.scale.abs() < 1e-9 {
        return Ok(None);
    }
    let (pad_x, pad_z) = pad_overlap(&fingers.pads);
    if pad_x[0] >= pad_x[1] || pad_z[0] >= pad_z[1] {
        return Err(Error::InvalidParameter {
            name: "model.gripper_joints",
            value: model.name.clone(),
            reason: "the fingers' pads do not face each other".into(),
        });
    }
    let max_width = fingers.scale * model.gripper_joints[drive].limits.upper + fingers.bias;
    Ok(Some(Gripper {
        config: *config,
        body: model.tcp.body,
        fingers: fingers.shapes,
        scale: fingers.scale,
        bias: fingers.bias,
        max_width,
        tcp_in_body: reframe * model.tcp.offset,
        pad_x,
        pad_z,
        width: max_width,
        target: max_width,
        command: 0.0,
        placed: max_width,
        grasp: None,
        grasps: 0,
        slipping: None,
    }))
}

/// Whether the fingers of `g`, closing at the TCP pose `tcp`, bracket the
/// box of half-extents `half` at pose `obj` (both base frame): a box face
/// normal within [`GripperConfig::max_misalignment`] of the finger axis, the
/// box between the fingers with *both* pads touching its opposite faces —
/// each pad's gap to the face it faces within
/// [`GripperConfig::contact_tolerance`] and no more negative (penetrating)
/// than [`GripperConfig::max_pad_penetration`] — and the pads overlapping it
/// by [`GripperConfig::min_pad_overlap`] along their width and length.
/// Returns the box's extent between the pads (the held opening), m.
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
    let touching =
        |gap: f64| (-g.config.max_pad_penetration..=g.config.contact_tolerance).contains(&gap);
    if !(touching(gap_hi) && touching(gap_lo)) {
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

/// The held opening if `g` may grasp the box (half-extents `half`, pose
/// `obj`, base frame) now with its TCP at `tcp`: the closing command past
/// its midpoint ([`GRASP_COMMAND_MIN`]) and the box [`bracket`]ed by both
/// pads.
fn grasp_check(
    g: &Gripper,
    tcp: &Isometry3<f64>,
    obj: &Isometry3<f64>,
    half: &Vector3<f64>,
) -> Option<f64> {
    if !g.closing_past_midpoint() {
        return None;
    }
    bracket(g, tcp, obj, half)
}

/// Moves the finger shapes to opening `width`.
pub(crate) fn place_fingers(g: &Gripper, width: f64, colliders: &mut ColliderSet) {
    for f in &g.fingers {
        if let Some(c) = colliders.get_mut(f.collider) {
            c.set_position_wrt_parent(rpose(&g.shape_pose(f, width)));
        }
    }
}

/// The scene `step_gripper` acts on: the hand's body and the free boxes
/// (handles and settings).
pub(crate) struct HandScene<'a> {
    /// The body carrying the finger shapes.
    pub(crate) hand: RigidBodyHandle,
    /// The free boxes' bodies.
    pub(crate) objects: &'a [RigidBodyHandle],
    /// The free boxes' settings (sizes).
    pub(crate) specs: &'a [BoxObject],
}

/// One physics step of gripper `g` on `scene.hand` (which carries the finger
/// shapes): release when the target opens past the held object, first-order
/// finger motion, grasp detection among the objects while the fingers close
/// under a command past its midpoint ([`grasp_check`]), finger shapes
/// placed.
pub(crate) fn step_gripper(g: &mut Gripper, world: &mut World, scene: &HandScene<'_>, dt: f64) {
    if let Some((object, width)) = g.slipping {
        // The fingers hold their opening and do not touch the slipping
        // object until the gripper opens past it.
        if g.target > width + g.config.release_margin {
            g.slipping = None;
            set_object_contacts_with_arm(world, scene.objects[object], true);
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
    if g.grasp.is_none() && move_fingers(g, dt) < 0.0 && g.closing_past_midpoint() {
        try_grasp(g, bodies, impulse_joints, scene);
    }
    if (g.width - g.placed).abs() > 1e-7 {
        place_fingers(g, g.width, colliders);
        g.placed = g.width;
    }
}

/// Moves the opening one step of `dt` towards the target (first-order lag,
/// rate limit, no overshoot); returns the step taken, m.
fn move_fingers(g: &mut Gripper, dt: f64) -> f64 {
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
    step
}

/// Grasps the first object the closing fingers bracket ([`grasp_check`]): a
/// fixed joint from the hand to the box where it is (contacts between them
/// off), the opening set to the box's width.
fn try_grasp(
    g: &mut Gripper,
    bodies: &RigidBodySet,
    impulse_joints: &mut ImpulseJointSet,
    scene: &HandScene<'_>,
) {
    let Some(hb) = bodies.get(scene.hand) else {
        return;
    };
    let hand_pose = niso(hb.position());
    let tcp = hand_pose * g.tcp_in_body;
    for (i, (h, spec)) in scene.objects.iter().zip(scene.specs).enumerate() {
        let Some(rb) = bodies.get(*h) else {
            continue;
        };
        let obj = niso(rb.position());
        if let Some(width) = grasp_check(g, &tcp, &obj, &(spec.size * 0.5)) {
            let joint = FixedJointBuilder::new()
                .local_frame1(rpose(&(hand_pose.inverse() * obj)))
                .local_frame2(RPose::IDENTITY)
                .contacts_enabled(false)
                .build();
            let handle = impulse_joints.insert(scene.hand, *h, joint, true);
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

/// Removes the grasp joint and lets the held object fall out of the
/// fingers: they hold their opening and do not touch it until the gripper
/// opens past it. Returns whether an object was held.
pub(crate) fn slip_grasp(g: &mut Gripper, world: &mut World, objects: &[RigidBodyHandle]) -> bool {
    let Some(held) = g.grasp.take() else {
        return false;
    };
    world.impulse_joints.remove(held.joint, true);
    g.slipping = Some((held.object, held.width));
    set_object_contacts_with_arm(world, objects[held.object], false);
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::UnitQuaternion;

    const EPS: f64 = 1e-12;

    /// A gripper whose pads span x ∈ [−1, 1] cm and z ∈ [−2, 0] cm in the
    /// TCP frame, open `width`, its TCP at the hand body's origin.
    fn gripper(width: f64) -> Gripper {
        Gripper {
            config: GripperConfig::default(),
            body: 1,
            fingers: Vec::new(),
            scale: 2.0,
            bias: 0.0,
            max_width: 0.08,
            tcp_in_body: Isometry3::identity(),
            pad_x: [-0.01, 0.01],
            pad_z: [-0.02, 0.0],
            width,
            target: width,
            command: 1.0 - width / 0.08,
            placed: width,
            grasp: None,
            grasps: 0,
            slipping: None,
        }
    }

    /// A 4 cm cube at `offset` from the TCP, turned by `rot`.
    fn cube_at(offset: Vector3<f64>, rot: UnitQuaternion<f64>) -> (Isometry3<f64>, Vector3<f64>) {
        (
            Isometry3::from_parts(Translation3::from(offset), rot),
            Vector3::repeat(0.02),
        )
    }

    #[test]
    fn a_centred_box_within_tolerance_is_held_at_its_width() {
        let tcp = Isometry3::translation(0.4, 0.1, 0.3);
        let (rel, half) = cube_at(Vector3::new(0.0, 0.0, -0.01), UnitQuaternion::identity());
        let obj = tcp * rel;
        // Pads 1.5 mm from the faces (tolerance 2 mm): held at 4 cm.
        let held = bracket(&gripper(0.043), &tcp, &obj, &half).unwrap();
        assert!((held - 0.04).abs() < EPS);
        // 2.5 mm away: not touching.
        assert!(bracket(&gripper(0.045), &tcp, &obj, &half).is_none());
    }

    #[test]
    fn a_box_turned_in_the_pad_plane_is_held_at_its_extent_between_the_pads() {
        let tcp = Isometry3::identity();
        let a = 10f64.to_radians();
        let (obj, half) = cube_at(
            Vector3::new(0.0, 0.0, -0.01),
            UnitQuaternion::from_axis_angle(&Vector3::z_axis(), a),
        );
        let extent = 2.0 * 0.02 * (a.cos() + a.sin());
        let held = bracket(&gripper(extent + 0.002), &tcp, &obj, &half).unwrap();
        assert!((held - extent).abs() < EPS, "{held} vs {extent}");
    }

    #[test]
    fn a_tilted_box_or_one_beside_the_pads_is_not_grasped() {
        let tcp = Isometry3::identity();
        // 30° about the pads' normal axis x: no face within 20° of y.
        let (obj, half) = cube_at(
            Vector3::new(0.0, 0.0, -0.01),
            UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 30f64.to_radians()),
        );
        let w = 2.0 * 0.02 * (30f64.to_radians().cos() + 30f64.to_radians().sin()) + 0.002;
        assert!(bracket(&gripper(w), &tcp, &obj, &half).is_none());
        // Above the fingertips (z > 0 + half): no pad overlap.
        let (obj, half) = cube_at(Vector3::new(0.0, 0.0, 0.05), UnitQuaternion::identity());
        assert!(bracket(&gripper(0.043), &tcp, &obj, &half).is_none());
        // Off to the side along x by more than the pad width.
        let (obj, half) = cube_at(Vector3::new(0.035, 0.0, -0.01), UnitQuaternion::identity());
        assert!(bracket(&gripper(0.043), &tcp, &obj, &half).is_none());
    }

    /// The gripper of [`gripper`] under closing command `command`, its
    /// fingers at `width`.
    fn commanded(width: f64, command: f64) -> Gripper {
        let mut g = gripper(width);
        g.set_target(command);
        g.width = width;
        g
    }

    /// A `w`-wide (along the finger axis y) box, 4 cm along x and z, with
    /// its centre `dy` off the fingers' midplane, 1 cm below the TCP.
    fn slab(w: f64, dy: f64) -> (Isometry3<f64>, Vector3<f64>) {
        (
            Isometry3::translation(0.0, dy, -0.01),
            Vector3::new(0.02, w / 2.0, 0.02),
        )
    }

    #[test]
    fn a_barely_closing_command_never_grasps_even_with_both_pads_touching() {
        let tcp = Isometry3::identity();
        // Both pads 0.5 mm from the faces of a 4 cm cube: they touch.
        let (obj, half) = slab(0.04, 0.0);
        assert!(bracket(&commanded(0.041, 1e-5), &tcp, &obj, &half).is_some());
        for command in [0.0, 1e-5, 0.3, GRASP_COMMAND_MIN] {
            let g = commanded(0.041, command);
            assert!(grasp_check(&g, &tcp, &obj, &half).is_none(), "{command}");
        }
        // The case: a 10 cm slab in the open (8 cm) fingers.
        let (obj, half) = slab(0.10, 0.0);
        let g = commanded(0.08 * (1.0 - 1e-5), 1e-5);
        assert!(grasp_check(&g, &tcp, &obj, &half).is_none());
    }

    #[test]
    fn a_command_past_the_midpoint_with_both_pads_on_opposite_faces_grasps() {
        let tcp = Isometry3::translation(0.4, 0.1, 0.3);
        let (rel, half) = slab(0.04, 0.0);
        let obj = tcp * rel;
        // Pads 0.5 mm from the faces, command 0.6.
        let held = grasp_check(&commanded(0.041, 0.6), &tcp, &obj, &half).unwrap();
        assert!((held - 0.04).abs() < EPS, "{held}");
        // Each pad 0.9 mm inside its face (within the 1 mm allowed).
        let held = grasp_check(&commanded(0.0382, 0.6), &tcp, &obj, &half).unwrap();
        assert!((held - 0.04).abs() < EPS, "{held}");
    }

    #[test]
    fn a_pad_penetrating_the_box_beyond_the_allowance_is_refused() {
        let tcp = Isometry3::identity();
        let pen = GripperConfig::default().max_pad_penetration;
        assert!((pen - 0.001).abs() < EPS);
        let (obj, half) = slab(0.04, 0.0);
        // Both pads 1.1 mm inside (opening 4 cm − 2.2 mm): refused.
        let g = commanded(0.04 - 2.0 * (pen + 1e-4), 1.0);
        assert!(grasp_check(&g, &tcp, &obj, &half).is_none());
        // One pad on its face, the other 3 mm inside (box off-centre).
        let (obj, half) = slab(0.04, -0.0015);
        let g = commanded(0.037, 1.0);
        assert!(bracket(&g, &tcp, &obj, &half).is_none());
        // A box wider than the opening: both pads deep inside.
        let (obj, half) = slab(0.10, 0.0);
        assert!(grasp_check(&commanded(0.08, 1.0), &tcp, &obj, &half).is_none());
    }

    #[test]
    fn one_sided_contact_is_refused() {
        let tcp = Isometry3::identity();
        // A 4 cm cube against the +y pad of a 6 cm opening: that pad
        // touches (gap 0), the −y pad is 2 cm away.
        let (obj, half) = slab(0.04, 0.01);
        let g = commanded(0.06, 1.0);
        assert!(grasp_check(&g, &tcp, &obj, &half).is_none());
        // Its tolerance is what separates touching from not: the far pad
        // at 2.5 mm is refused, at 1.5 mm accepted.
        let tol = GripperConfig::default().contact_tolerance;
        assert!((tol - 0.002).abs() < EPS);
        let (obj, half) = slab(0.04, 0.00125);
        assert!(grasp_check(&commanded(0.0425, 1.0), &tcp, &obj, &half).is_none());
        let (obj, half) = slab(0.04, 0.00075);
        assert!(grasp_check(&commanded(0.0415, 1.0), &tcp, &obj, &half).is_some());
    }

    #[test]
    fn the_opening_maps_linearly_onto_the_finger_joints() {
        let g = gripper(0.04);
        let f = FingerShape {
            collider: ColliderHandle::invalid(),
            pre: Isometry3::translation(0.0, 0.0, 0.05),
            axis: Vector3::y(),
            post: Isometry3::translation(0.0, 0.0, 0.01),
            mult: -1.0,
            offset: 0.0,
            lo: -0.04,
            hi: 0.0,
        };
        // opening = 2 q_drive: 4 cm → q = −2 cm on this (mirrored) finger.
        assert!((g.finger_q(&f, 0.04) + 0.02).abs() < EPS);
        let p = g.shape_pose(&f, 0.04);
        assert!((p.translation.vector - Vector3::new(0.0, -0.02, 0.06)).norm() < EPS);
        // Clamped at the joint limit.
        assert!((g.finger_q(&f, 0.2) + 0.04).abs() < EPS);
    }

    #[test]
    fn the_target_opening_is_the_complement_of_the_closing_command() {
        let mut g = gripper(0.08);
        g.set_target(0.25);
        assert!((g.target - 0.06).abs() < EPS);
        g.set_target(f64::NAN);
        assert!((g.target - 0.06).abs() < EPS);
        g.set_target(3.0);
        assert!(g.target.abs() < EPS);
        // First-order lag with a rate limit: 0.15 m/s × 1 ms at most.
        g.width = 0.08;
        let step = move_fingers(&mut g, 0.001);
        assert!((step + 0.15 * 0.001).abs() < EPS);
        assert!((g.width - (0.08 - 0.00015)).abs() < EPS);
    }
}
