//! [`RapierPlant`]: the arm as a rapier multibody in the scene, driven by
//! joint torques ([`JointPlant`]); its read-outs (bodies, frames, boxes,
//! contacts, gripper) and the scene changes allowed between episodes (start
//! poses of the boxes, fixture poses, payloads). How it is built is in
//! `build`; what it simulates is in the [module docs](super).

use nalgebra::{Isometry3, Matrix3, SVector, Vector3};
use rapier3d::dynamics::{
    IntegrationParameters, JointAxesMask, Multibody, RigidBodyHandle, RigidBodyVelocity,
};
use rapier3d::math::Vector as RVector;
use rapier3d::pipeline::PhysicsPipeline;
use space_core::Pose;

use super::build::{self, ArmBodies, ArmMultibody, Reference};
use super::config::RapierPlantConfig;
use super::convert::{mass_properties, niso, rvec};
use super::gripper::{self, build_gripper, place_fingers, Gripper, HandScene};
use super::world::{add_boxes, add_table, integration_parameters, Boxes, World};
use crate::model::{FrameRef, Inertial, JointKind, RobotModel};
use crate::plant::{joint_state_readouts, JointPlant, JointState, Payload};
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

/// The arm joints' parameters as the plant applies them.
#[derive(Clone, Copy, Debug)]
struct JointTable<const N: usize> {
    /// Joint `i`'s axis in body `i + 1`'s frame.
    axis: [RVector; N],
    /// Effort limits, N·m.
    effort: [f64; N],
    /// Position limits, rad.
    lower: [f64; N],
    upper: [f64; N],
    /// Whether joint `i` has finite position limits.
    limited: [bool; N],
}

impl<const N: usize> JointTable<N> {
    fn new(model: &RobotModel, reference: &Reference<N>) -> Self {
        let (lower, upper) = (reference.lower, reference.upper);
        Self {
            axis: std::array::from_fn(|i| rvec(&model.joints[i].axis.into_inner())),
            effort: std::array::from_fn(|i| model.joints[i].limits.effort),
            limited: std::array::from_fn(|i| {
                model.joints[i].kind == JointKind::Revolute
                    && lower[i].is_finite()
                    && upper[i].is_finite()
            }),
            lower,
            upper,
        }
    }
}

/// The arm in rapier (see the [module docs](super)).
pub struct RapierPlant<const N: usize> {
    name: String,
    config: RapierPlantConfig,
    unit: HardwareUnit,
    params: IntegrationParameters,
    gravity: RVector,
    pipeline: PhysicsPipeline,
    world: World,
    pristine: World,
    arm: ArmBodies<N>,
    multibody: ArmMultibody<N>,
    joints: JointTable<N>,
    tcp: FrameRef,
    flange: FrameRef,
    boxes: Boxes,
    /// The table's rigid body, if the scene has a table.
    table: Option<RigidBodyHandle>,
    /// Deepest penetration of an arm shape into the table or a fixture seen
    /// in a physics step since the last reset, m (from rapier's contacts).
    max_penetration: f64,
    object_names: Vec<String>,
    gripper: Option<Gripper>,
    table_excluded: Vec<usize>,
    skipped_meshes: usize,
    payload: Option<Payload>,
    state: JointState<N>,
    /// The joint torques applied in the last step, N·m.
    applied: SVector<f64, N>,
}

impl<const N: usize> std::fmt::Debug for RapierPlant<N> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RapierPlant")
            .field("robot", &self.name)
            .field("unit", &self.unit.name)
            .field("time", &self.state.time)
            .field("q", &self.state.q)
            .field("qd", &self.state.qd)
            .field("payload", &self.payload)
            .finish_non_exhaustive()
    }
}

impl<const N: usize> RapierPlant<N> {
    /// Builds the plant of `model` (which must have `N` revolute or
    /// continuous arm joints) with hardware unit `unit` (friction and
    /// mass scales are applied; it must be valid for `N` joints)
    /// and scene/physics settings `config`. The arm starts at rest at the
    /// reference configuration (every joint at 0 clamped into its limits).
    pub fn new(model: &RobotModel, unit: HardwareUnit, config: RapierPlantConfig) -> Result<Self> {
        build::check_inputs::<N>(model, &unit, &config)?;
        let reference = Reference::<N>::of(model)?;
        let mut world = World::new();
        let arm = build::add_arm_bodies(&mut world, model, &unit, &reference)?;
        let colliders = build::add_arm_colliders(&mut world, model, &config, &arm, &reference);
        let table = config.table.as_ref().map(|t| add_table(&mut world, t));
        let boxes = add_boxes(&mut world, &config);
        let gripper = build_gripper(
            model,
            &config.gripper,
            &colliders.fingers,
            &world,
            &Isometry3::identity(),
        )?;
        build::recompute_masses(&mut world, &arm.links);
        build::recompute_masses(&mut world, &boxes.objects);
        let armature = config.armature_for(N);
        let multibody = build::add_multibody(&mut world, model, &unit, &armature, &arm)?;
        if let Some(g) = &gripper {
            place_fingers(g, g.max_width(), &mut world.colliders);
        }
        let mut plant = Self {
            name: model.name.clone(),
            gravity: rvec(&config.gravity),
            params: integration_parameters(&config),
            joints: JointTable::new(model, &reference),
            unit,
            pipeline: PhysicsPipeline::new(),
            pristine: world.clone(),
            world,
            arm,
            multibody,
            tcp: model.tcp,
            flange: model.flange,
            object_names: config.objects.iter().map(|o| o.name.clone()).collect(),
            boxes,
            table,
            max_penetration: 0.0,
            gripper,
            table_excluded: colliders.table_excluded,
            skipped_meshes: colliders.skipped_meshes,
            payload: None,
            state: JointState::at_rest(reference.q),
            applied: SVector::zeros(),
            config,
        };
        plant.reset(&reference.q)?;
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
    /// clip), N·m.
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
            0 => self.arm.base,
            b if b <= N => self.arm.links[b - 1],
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
        self.boxes.objects.len()
    }

    /// The name of box `i` ([`BoxObject::name`](super::BoxObject::name)).
    pub fn object_name(&self, i: usize) -> Option<&str> {
        self.object_names.get(i).map(String::as_str)
    }

    /// Pose of box `i`'s centre in the base frame.
    pub fn object_pose(&self, i: usize) -> Option<Pose> {
        self.boxes.object_pose(&self.world, i)
    }

    /// Poses of all boxes' centres in the base frame.
    pub fn object_poses(&self) -> Vec<Pose> {
        (0..self.num_objects())
            .filter_map(|i| self.object_pose(i))
            .collect()
    }

    /// Linear velocity of box `i`'s centre of mass in the base frame, m/s.
    pub fn object_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        self.boxes.object_velocity(&self.world, i)
    }

    /// Angular velocity of box `i` in the base frame, rad/s.
    pub fn object_angular_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        self.boxes.object_angular_velocity(&self.world, i)
    }

    /// Full edge lengths of box `i`, m.
    pub fn object_size(&self, i: usize) -> Option<Vector3<f64>> {
        self.config.objects.get(i).map(|o| o.size)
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
        self.gripper.as_ref().map_or(0.0, Gripper::max_width)
    }

    /// The object held by the gripper (index into the boxes), if any.
    pub fn grasped_object(&self) -> Option<usize> {
        self.gripper.as_ref()?.grasped()
    }

    /// Grasps made since the last reset.
    pub fn grasp_count(&self) -> u32 {
        self.gripper.as_ref().map_or(0, Gripper::grasps)
    }

    /// The finger pads' extent in the TCP frame, m: `([x_lo, x_hi], [z_lo,
    /// z_hi])` (x across the pads' width, z along the fingers towards the
    /// tips; the fingers close along y). `None` without a gripper.
    pub fn finger_pads(&self) -> Option<([f64; 2], [f64; 2])> {
        self.gripper.as_ref().map(Gripper::pads)
    }

    /// Sets the start pose of box `i` (its centre, base frame): it is there
    /// after the next [`JointPlant::reset`] (the box does not move now).
    pub fn set_object_start_pose(&mut self, i: usize, pose: &Pose) -> Result<()> {
        let h = match self.boxes.objects.get(i) {
            Some(h) if pose.is_finite() => *h,
            _ => return Err(bad_box("object", "an object", i, pose, self.num_objects())),
        };
        self.pristine.set_pose(h, pose);
        self.config.objects[i].pose = *pose;
        Ok(())
    }

    /// Scale every free object's surface friction to `scale` (> 0) × its
    /// configured coefficient from the next reset on: a run's contact
    /// perturbation ([`crate::unit::RunVariation::contact_friction_log_sd`]).
    pub fn set_object_friction_scale(&mut self, scale: f64) {
        if !(scale.is_finite() && scale > 0.0) {
            return;
        }
        for (i, h) in self.boxes.objects.iter().enumerate() {
            let mu = self.config.objects[i].friction * scale;
            let colliders: Vec<_> = self
                .pristine
                .bodies
                .get(*h)
                .map(|rb| rb.colliders().to_vec())
                .unwrap_or_default();
            for c in colliders {
                if let Some(col) = self.pristine.colliders.get_mut(c) {
                    col.set_friction(mu);
                }
            }
        }
    }

    /// Number of fixed boxes.
    pub fn num_fixtures(&self) -> usize {
        self.boxes.fixtures.len()
    }

    /// Pose of fixed box `i`'s centre in the base frame.
    pub fn fixture_pose(&self, i: usize) -> Option<Pose> {
        self.boxes.fixture_pose(&self.world, i)
    }

    /// Moves fixed box `i` (its centre, base frame) from the next
    /// [`JointPlant::reset`] on.
    pub fn set_fixture_pose(&mut self, i: usize, pose: &Pose) -> Result<()> {
        let h = match self.boxes.fixtures.get(i) {
            Some(h) if pose.is_finite() => *h,
            _ => {
                return Err(bad_box(
                    "fixture",
                    "a fixture",
                    i,
                    pose,
                    self.num_fixtures(),
                ))
            }
        };
        self.pristine.set_pose(h, pose);
        self.config.fixtures[i].pose = *pose;
        Ok(())
    }

    /// One physics step of the gripper (see [`gripper::step_gripper`]).
    fn step_gripper(&mut self) {
        let Some(g) = self.gripper.as_mut() else {
            return;
        };
        let scene = HandScene {
            hand: self.arm.links[g.body() - 1],
            objects: &self.boxes.objects,
            specs: &self.config.objects,
        };
        gripper::step_gripper(g, &mut self.world, &scene, self.config.dt);
    }

    /// What a rigid body of the scene is.
    fn contactor(&self, h: RigidBodyHandle) -> Contactor {
        if h == self.arm.base {
            return Contactor::Arm(0);
        }
        if let Some(i) = self.arm.links.iter().position(|l| *l == h) {
            return Contactor::Arm(i + 1);
        }
        if let Some(i) = self.boxes.objects.iter().position(|l| *l == h) {
            return Contactor::Object(i);
        }
        if let Some(i) = self.boxes.fixtures.iter().position(|l| *l == h) {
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

    /// Whether rigid body `h` is the table or a fixture.
    fn is_fixed_surface(&self, h: RigidBodyHandle) -> bool {
        Some(h) == self.table || self.boxes.fixtures.contains(&h)
    }

    /// Whether rigid body `h` is a moving arm body (hand and fingers
    /// included).
    fn is_arm_link(&self, h: RigidBodyHandle) -> bool {
        self.arm.links.contains(&h)
    }

    /// The deepest penetration of an arm shape into the table or a fixture
    /// among rapier's contact points of the last step, m (0 when none
    /// penetrates).
    fn contact_penetration(&self) -> f64 {
        let parent = |c| self.world.colliders.get(c).and_then(|c| c.parent());
        let mut deepest = 0.0_f64;
        for pair in self.world.narrow_phase.contact_pairs() {
            if !pair.has_any_active_contact() {
                continue;
            }
            let (Some(a), Some(b)) = (parent(pair.collider1), parent(pair.collider2)) else {
                continue;
            };
            let arm_on_fixed = (self.is_arm_link(a) && self.is_fixed_surface(b))
                || (self.is_arm_link(b) && self.is_fixed_surface(a));
            if !arm_on_fixed {
                continue;
            }
            for m in pair.manifolds() {
                for p in &m.points {
                    deepest = deepest.max(-p.dist);
                }
            }
        }
        deepest
    }

    /// The deepest penetration of any arm shape that collides with the table
    /// (the hand's and the fingers' included) into the table or a fixture at
    /// the bodies' poses now, m (0 when none penetrates): exact geometry
    /// (parry's contact query on the simulated collider poses; for the
    /// floor, the depth of the shape's lowest point under it), independent
    /// of rapier's contact points.
    pub fn fixed_penetration(&self) -> f64 {
        let colliders = &self.world.colliders;
        let fixed: Vec<_> = colliders
            .iter()
            .filter(|(_, c)| c.parent().is_some_and(|h| self.is_fixed_surface(h)))
            .collect();
        let mut deepest = 0.0_f64;
        for (_, c) in colliders.iter() {
            let on_arm = c.parent().is_some_and(|h| self.is_arm_link(h));
            if !on_arm {
                continue;
            }
            for (_, f) in &fixed {
                if !c.collision_groups().test(f.collision_groups()) {
                    continue;
                }
                if f.shape().as_halfspace().is_some() {
                    // The floor: a horizontal half-space; the depth of the
                    // shape's lowest point below it.
                    let floor = f.position().translation.z;
                    deepest = deepest.max(floor - c.compute_aabb().mins.z);
                    continue;
                }
                let hit = rapier3d::parry::query::contact(
                    c.position(),
                    c.shape(),
                    f.position(),
                    f.shape(),
                    0.0,
                );
                if let Ok(Some(hit)) = hit {
                    deepest = deepest.max(-hit.dist);
                }
            }
        }
        deepest
    }

    /// The deepest penetration of an arm shape into the table or a fixture
    /// seen in any physics step since the last reset, m (from rapier's
    /// contact points after each step; see
    /// [`RapierPlant::fixed_penetration`] for the exact geometry now).
    pub fn max_penetration(&self) -> f64 {
        self.max_penetration
    }

    /// The lowest point of the shapes on the body carrying the hand and the
    /// fingers, z in the base frame, m (`None` without shapes there): the
    /// bottom of their axis-aligned bounding boxes.
    pub fn hand_lowest_z(&self) -> Option<f64> {
        let h = self.arm.links[self.tcp.body.checked_sub(1)?];
        let rb = self.world.bodies.get(h)?;
        rb.colliders()
            .iter()
            .filter_map(|c| self.world.colliders.get(*c))
            .map(|c| c.compute_aabb().mins.z)
            .reduce(f64::min)
    }

    fn multibody(&self) -> Option<&Multibody> {
        self.world
            .multibody_joints
            .get(self.multibody.handle)
            .map(|(mb, _)| mb)
    }

    /// Reads q and q̇ back from the multibody.
    fn read_state(&mut self) {
        let mut q = self.state.q;
        let mut qd = self.state.qd;
        if let Some(mb) = self.multibody() {
            let v = mb.generalized_velocity();
            for i in 0..N {
                q[i] = mb
                    .link(self.multibody.link_id[i])
                    .map_or(f64::NAN, |l| l.joint().coords()[3]);
                qd[i] = v.get(self.multibody.dof[i]).copied().unwrap_or(f64::NAN);
            }
        } else {
            q.fill(f64::NAN);
        }
        self.state.q = q;
        self.state.qd = qd;
    }

    /// Sets the mass properties of the body carrying the TCP (own mass
    /// plus the payload).
    fn apply_payload(&mut self) {
        let b = self.tcp.body;
        if b == 0 {
            return;
        }
        let own = self.arm.inertial[b - 1];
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
        if let Some(rb) = bodies.get_mut(self.arm.links[b - 1]) {
            rb.set_additional_mass_properties(mass_properties(&total), true);
            rb.recompute_mass_properties_from_colliders(colliders);
        }
        if let Some((mb, _)) = multibody_joints.get_mut(self.multibody.handle) {
            mb.forward_kinematics(bodies, true);
            mb.update_rigid_bodies(bodies, true);
        }
    }

    /// Applies `tau` (N·m) clipped to the effort limits as `±τ·axis` body
    /// torques (reset first).
    fn apply_torques(&mut self, tau: &SVector<f64, N>) {
        let mut body_torque = [RVector::ZERO; N];
        for i in 0..N {
            let t = tau[i].clamp(-self.joints.effort[i], self.joints.effort[i]);
            self.applied[i] = t;
            let Some(rb) = self.world.bodies.get(self.arm.links[i]) else {
                continue;
            };
            let a = (rb.position().rotation * self.joints.axis[i]) * t;
            body_torque[i] += a;
            if i > 0 {
                body_torque[i - 1] -= a;
            }
        }
        for (h, t) in self.arm.links.iter().zip(body_torque.iter()) {
            if let Some(rb) = self.world.bodies.get_mut(*h) {
                rb.reset_torques(false);
                rb.add_torque(*t, true);
            }
        }
    }

    /// Switches each limited joint's limit row on in the solver only near
    /// its limits (see [`LIMIT_MARGIN`]).
    fn update_live_limits(&mut self) {
        let Some((mb, _)) = self.world.multibody_joints.get_mut(self.multibody.handle) else {
            return;
        };
        let (s, j) = (&self.state, &self.joints);
        for i in 0..N {
            if !j.limited[i] {
                continue;
            }
            let margin = LIMIT_MARGIN + 2.0 * s.qd[i].abs() * self.config.dt;
            let near = s.q[i] < j.lower[i] + margin || s.q[i] > j.upper[i] - margin;
            if let Some(link) = mb.link_mut(self.multibody.link_id[i]) {
                link.joint.data.limit_axes.set(JointAxesMask::ANG_X, near);
            }
        }
    }

    /// An [`Error::Diverged`] if the joint state is non-finite or runaway,
    /// or a box's state non-finite.
    fn check_diverged(&self) -> Result<()> {
        let s = &self.state;
        let finite = s.q.iter().chain(s.qd.iter()).all(|v| v.is_finite());
        if !finite || s.qd.amax() > RUNAWAY_JOINT_VELOCITY {
            return Err(Error::Diverged {
                time: s.time,
                reason: format!(
                    "joint state non-finite or runaway (q = {:?}, q̇ = {:?})",
                    s.q.as_slice(),
                    s.qd.as_slice()
                ),
            });
        }
        for (i, h) in self.boxes.objects.iter().enumerate() {
            if let Some(rb) = self.world.bodies.get(*h) {
                let ok =
                    rb.linvel().is_finite() && rb.angvel().is_finite() && rb.position().is_finite();
                if !ok {
                    return Err(Error::Diverged {
                        time: s.time,
                        reason: format!("object {i} state non-finite"),
                    });
                }
            }
        }
        Ok(())
    }

    /// Refuses a configuration outside the joint limits (rad, 1e-9 slack).
    fn check_within_limits(&self, q: &SVector<f64, N>) -> Result<()> {
        let (lower, upper) = (&self.joints.lower, &self.joints.upper);
        for i in 0..N {
            let tol = 1e-9;
            if !(q[i].is_finite() && q[i] >= lower[i] - tol && q[i] <= upper[i] + tol) {
                return Err(Error::InvalidParameter {
                    name: "q",
                    value: format!("{:?}", q.as_slice()),
                    reason: format!(
                        "joint {} must be finite and within [{}, {}] rad",
                        i + 1,
                        lower[i],
                        upper[i]
                    ),
                });
            }
        }
        Ok(())
    }

    /// Puts the multibody's coordinates at exactly `q` (through exactly 0)
    /// at rest, places the bodies, and clears their velocities and torques.
    fn place_arm_at(&mut self, q: &SVector<f64, N>) {
        let World {
            bodies,
            multibody_joints,
            ..
        } = &mut self.world;
        let (link_id, dof) = (&self.multibody.link_id, &self.multibody.dof);
        if let Some((mb, _)) = multibody_joints.get_mut(self.multibody.handle) {
            // Coordinates to exactly 0, then to exactly q.
            let mut disp = [0.0; N];
            for i in 0..N {
                disp[dof[i]] = mb.link(link_id[i]).map_or(0.0, |l| -l.joint().coords()[3]);
            }
            mb.apply_displacements(&disp);
            for i in 0..N {
                disp[dof[i]] = q[i];
            }
            mb.apply_displacements(&disp);
            mb.generalized_velocity_mut().fill(0.0);
            mb.forward_kinematics(bodies, true);
            mb.update_rigid_bodies(bodies, true);
        }
        for h in &self.arm.links {
            if let Some(rb) = bodies.get_mut(*h) {
                rb.set_vels(RigidBodyVelocity::zero(), false);
                rb.reset_torques(false);
            }
        }
    }
}

/// The error of box index `i` past `len` or a non-finite pose (`name`: the
/// parameter, `what`: "an object" or "a fixture").
fn bad_box(name: &'static str, what: &str, i: usize, pose: &Pose, len: usize) -> Error {
    Error::InvalidParameter {
        name,
        value: format!("{i}: {pose:?}"),
        reason: format!("needs {what} index < {len} and a finite pose"),
    }
}

impl<const N: usize> JointPlant<N> for RapierPlant<N> {
    joint_state_readouts!(dt: config.dt, state: state);

    /// Scales the multibody's per-DoF Coulomb friction and damping to
    /// `scale` × the unit's (kept across resets until changed).
    fn set_friction_scale(&mut self, scale: f64) {
        if !(scale.is_finite() && scale > 0.0) {
            return;
        }
        let dof = self.multibody.dof;
        for world in [&mut self.world, &mut self.pristine] {
            if let Some((mb, _)) = world.multibody_joints.get_mut(self.multibody.handle) {
                for (i, &d) in dof.iter().enumerate() {
                    mb.damping_mut()[d] = self.unit.viscous(i) * scale;
                    mb.frictions_mut()[d] = self.unit.coulomb(i) * scale;
                }
            }
        }
    }

    /// One physics step: `tau` (N·m) clipped to the effort limits, applied
    /// as `±τ·axis` body torques (the arm serves the torque it is asked
    /// for); friction,
    /// armature, limits and contacts act inside rapier. A non-finite command
    /// is rejected before stepping; a non-finite or runaway state
    /// (|q̇| > [`RUNAWAY_JOINT_VELOCITY`]) after it is an
    /// [`Error::Diverged`].
    fn step(&mut self, tau: &SVector<f64, N>) -> Result<()> {
        if let Some(i) = tau.iter().position(|t| !t.is_finite()) {
            return Err(Error::Diverged {
                time: self.state.time,
                reason: format!("non-finite torque command on joint {} ({})", i + 1, tau[i]),
            });
        }
        self.apply_torques(tau);
        self.update_live_limits();
        self.step_gripper();
        self.world
            .step(&mut self.pipeline, self.gravity, &self.params);
        self.state.time += self.config.dt;
        self.max_penetration = self.max_penetration.max(self.contact_penetration());
        self.read_state();
        self.check_diverged()
    }

    /// Restores the world to its state at construction (boxes at their start
    /// poses, no contacts, solver caches empty), keeps the payload, and puts
    /// the arm at `q` (rad, within the joint limits) at rest; time to 0.
    fn reset(&mut self, q: &SVector<f64, N>) -> Result<()> {
        self.check_within_limits(q)?;
        self.world = self.pristine.clone();
        self.pipeline = PhysicsPipeline::new();
        self.place_arm_at(q);
        if let Some(g) = self.gripper.as_mut() {
            // The pristine world has the fingers open and no grasp joint.
            g.reset_open();
        }
        self.apply_payload();
        self.state.time = 0.0;
        self.max_penetration = 0.0;
        self.applied = SVector::zeros();
        self.read_state();
        self.state.qd = SVector::zeros();
        Ok(())
    }

    /// Attaches `payload` rigidly at the TCP by adding its mass and inertia
    /// to the mass properties of the body carrying the TCP (effective from
    /// the next step, kept across resets); `None` removes it.
    fn set_payload(&mut self, payload: Option<Payload>) -> Result<()> {
        if let Some(p) = payload {
            p.check_mass()?;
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
            g.set_target(target);
        }
    }

    /// The simulated opening between the finger pads, m (the held object's
    /// width while grasping).
    fn gripper_width(&self) -> Option<f64> {
        self.gripper.as_ref().map(Gripper::width)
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
        gripper::slip_grasp(g, &mut self.world, &self.boxes.objects)
    }
}
