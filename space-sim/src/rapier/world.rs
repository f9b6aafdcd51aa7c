//! The rapier world: every set rapier keeps between steps ([`World`], cloned
//! for a reset), the collision groups of the scene's parts, the table and the
//! boxes ([`add_table`], [`add_boxes`], [`Boxes`]) and the integration
//! parameters of a [`RapierPlantConfig`].
//!
//! Shared by the arm plant and the hand-held source; nothing here knows about
//! arm joints. The rapier world frame is the base frame (z up).

use nalgebra::{Isometry3, Vector3};
use rapier3d::dynamics::{
    CCDSolver, CoefficientCombineRule, ImpulseJointSet, IntegrationParameters, IslandManager,
    MultibodyJointSet, RigidBodyBuilder, RigidBodyHandle, RigidBodySet, SoftBodySet,
    SpringCoefficients,
};
use rapier3d::geometry::{
    BroadPhaseBvh, ColliderBuilder, ColliderHandle, ColliderSet, Group, InteractionGroups,
    InteractionTestMode, NarrowPhase, SharedShape,
};
use rapier3d::math::Vector as RVector;
use rapier3d::pipeline::PhysicsPipeline;
use space_core::Pose;

use super::config::{RapierPlantConfig, TableConfig};
use super::convert::{niso, nvec, rpose};

/// Collision group of the table and the fixtures.
const G_TABLE: Group = Group::GROUP_1;
/// Collision group of the arm, hand and fingers.
const G_ARM: Group = Group::GROUP_2;
/// Collision group of arm bodies kept off the table (the base, a mount).
const G_MOUNT: Group = Group::GROUP_3;
/// Collision group of the free boxes.
const G_OBJECT: Group = Group::GROUP_4;

fn groups(memberships: Group, filter: Group) -> InteractionGroups {
    InteractionGroups::new(memberships, filter, InteractionTestMode::And)
}

/// Collision groups of the arm's (and a hand's) shapes: they touch the
/// table, the fixtures and the objects, never each other.
pub(crate) fn hand_groups() -> InteractionGroups {
    groups(G_ARM, G_TABLE | G_OBJECT)
}

/// Collision groups of arm shapes kept off the table (the base, and a body
/// that sits in the table at the reference configuration): objects only.
pub(crate) fn mount_groups() -> InteractionGroups {
    groups(G_MOUNT, G_OBJECT)
}

/// Collision groups of the table and the fixtures.
fn table_groups() -> InteractionGroups {
    groups(G_TABLE, G_ARM | G_OBJECT)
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
    /// An empty world.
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

    /// Attaches a massless arm or hand shape to `parent` at `pose` (in the
    /// parent's frame), with the arm's surface friction.
    pub(crate) fn attach_arm_shape(
        &mut self,
        parent: RigidBodyHandle,
        shape: SharedShape,
        pose: &Isometry3<f64>,
        friction: f64,
        groups: InteractionGroups,
    ) -> ColliderHandle {
        self.colliders.insert_with_parent(
            ColliderBuilder::new(shape)
                .position(rpose(pose))
                .density(0.0)
                .friction(friction)
                .collision_groups(groups),
            parent,
            &mut self.bodies,
        )
    }

    /// Pose of rigid body `h` in the base frame.
    fn pose_of(&self, h: RigidBodyHandle) -> Option<Pose> {
        self.bodies
            .get(h)
            .map(|rb| Pose::from_isometry(&niso(rb.position())))
    }

    /// Moves rigid body `h` to `pose` (base frame), waking it.
    pub(crate) fn set_pose(&mut self, h: RigidBodyHandle, pose: &Pose) {
        if let Some(rb) = self.bodies.get_mut(h) {
            rb.set_position(rpose(&pose.to_isometry()), true);
        }
    }
}

/// The shape of the table top box.
pub(crate) fn table_shape(t: &TableConfig) -> SharedShape {
    SharedShape::cuboid(t.size.x / 2.0, t.size.y / 2.0, t.size.z / 2.0)
}

/// Adds the table of `t` to `world`: the table top box and, on the same
/// fixed body, the floor (a half-space [`TableConfig::floor_below`] under the
/// top; the table's first collider is the top, its second the floor).
pub(crate) fn add_table(world: &mut World, t: &TableConfig) -> RigidBodyHandle {
    let table = world
        .bodies
        .insert(RigidBodyBuilder::fixed().pose(rpose(&t.pose())));
    world.colliders.insert_with_parent(
        ColliderBuilder::new(table_shape(t))
            .friction(t.friction)
            .collision_groups(table_groups()),
        table,
        &mut world.bodies,
    );
    // The floor in the table body's frame (its centre is half the
    // thickness under the top).
    let floor_z = t.size.z / 2.0 - t.floor_below;
    world.colliders.insert_with_parent(
        ColliderBuilder::new(SharedShape::halfspace(RVector::Z))
            .position(rpose(&Isometry3::translation(0.0, 0.0, floor_z)))
            .friction(t.friction)
            .collision_groups(table_groups()),
        table,
        &mut world.bodies,
    );
    table
}

/// The rigid bodies of a scene's boxes, in the order of its config.
#[derive(Clone, Debug, Default)]
pub(crate) struct Boxes {
    /// The fixed boxes ([`RapierPlantConfig::fixtures`]).
    pub(crate) fixtures: Vec<RigidBodyHandle>,
    /// The free boxes ([`RapierPlantConfig::objects`]).
    pub(crate) objects: Vec<RigidBodyHandle>,
}

impl Boxes {
    /// Pose of free box `i`'s centre in the base frame.
    pub(crate) fn object_pose(&self, world: &World, i: usize) -> Option<Pose> {
        world.pose_of(*self.objects.get(i)?)
    }

    /// Linear velocity of free box `i`'s centre of mass, base frame, m/s.
    pub(crate) fn object_velocity(&self, world: &World, i: usize) -> Option<Vector3<f64>> {
        let h = *self.objects.get(i)?;
        world.bodies.get(h).map(|rb| nvec(rb.linvel()))
    }

    /// Angular velocity of free box `i`, base frame, rad/s.
    pub(crate) fn object_angular_velocity(&self, world: &World, i: usize) -> Option<Vector3<f64>> {
        let h = *self.objects.get(i)?;
        world.bodies.get(h).map(|rb| nvec(rb.angvel()))
    }

    /// Pose of fixed box `i`'s centre in the base frame.
    pub(crate) fn fixture_pose(&self, world: &World, i: usize) -> Option<Pose> {
        world.pose_of(*self.fixtures.get(i)?)
    }
}

/// Adds the fixtures and the free boxes of `config` to `world` (fixtures
/// collide with the arm and the objects, objects with everything).
pub(crate) fn add_boxes(world: &mut World, config: &RapierPlantConfig) -> Boxes {
    let mut fixtures = Vec::new();
    for f in &config.fixtures {
        let h = world
            .bodies
            .insert(RigidBodyBuilder::fixed().pose(rpose(&f.pose.to_isometry())));
        world.colliders.insert_with_parent(
            ColliderBuilder::cuboid(f.size.x / 2.0, f.size.y / 2.0, f.size.z / 2.0)
                .friction(f.friction)
                .restitution(f.restitution)
                .collision_groups(table_groups()),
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
    Boxes { fixtures, objects }
}

/// Turns the contacts between a free object and the arm (hand and fingers
/// included) on or off; its contacts with the table, fixtures and other
/// objects stay on.
pub(crate) fn set_object_contacts_with_arm(world: &mut World, object: RigidBodyHandle, on: bool) {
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

/// The integration parameters of `config` (no multibody specifics).
pub(crate) fn integration_parameters(config: &RapierPlantConfig) -> IntegrationParameters {
    let mut params = IntegrationParameters {
        dt: config.dt,
        num_solver_iterations: config.solver_substeps,
        num_internal_pgs_iterations: config.solver_iterations,
        ..IntegrationParameters::default()
    };
    let softness = SpringCoefficients::new(config.contact_frequency, config.contact_damping_ratio);
    params.contact_softness = softness;
    params.static_contact_softness = softness;
    params.max_ccd_substeps = usize::from(config.ccd);
    params.contact_recycling = config.contact_recycle_distance > 0.0;
    params.normalized_contact_recycle_distance = config.contact_recycle_distance;
    params
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rapier::config::{BoxObject, Fixture};

    const EPS: f64 = 1e-12;

    #[test]
    fn the_arm_touches_table_and_objects_a_mount_only_objects() {
        let (arm, mount, table) = (hand_groups(), mount_groups(), table_groups());
        let object = groups(G_OBJECT, Group::ALL);
        assert!(arm.test(table) && arm.test(object));
        assert!(!arm.test(arm), "no self-contacts");
        assert!(!mount.test(table) && mount.test(object) && !mount.test(arm));
        assert!(object.test(object) && object.test(table));
        // An object slipping out of the fingers ignores the arm only.
        let slipping = groups(G_OBJECT, !G_ARM);
        assert!(!slipping.test(arm) && slipping.test(table) && slipping.test(object));
    }

    #[test]
    fn table_top_face_is_at_its_height() {
        let t = TableConfig {
            top_height: 0.12,
            ..Default::default()
        };
        let mut world = World::new();
        let h = add_table(&mut world, &t);
        let c = world.bodies[h].colliders()[0];
        let aabb = world.colliders[c].compute_aabb();
        assert!((aabb.maxs.z - 0.12).abs() < EPS);
        assert!((aabb.mins.z - (0.12 - t.size.z)).abs() < EPS);
        assert!((aabb.mins.x - (t.center_xy.x - t.size.x / 2.0)).abs() < EPS);
    }

    #[test]
    fn boxes_get_their_mass_pose_and_order() {
        let config = RapierPlantConfig {
            objects: vec![
                BoxObject::cube("a", 0.05, 0.09, Vector3::new(0.5, 0.0, 0.0)),
                BoxObject::cube("b", 0.04, 0.53, Vector3::new(0.4, 0.2, 0.0)),
            ],
            fixtures: vec![Fixture::on(
                "desk",
                Vector3::new(0.3, 0.3, 0.1),
                Vector3::new(0.6, -0.3, 0.0),
            )],
            ..Default::default()
        };
        let mut world = World::new();
        let boxes = add_boxes(&mut world, &config);
        assert_eq!((boxes.fixtures.len(), boxes.objects.len()), (1, 2));
        for (i, o) in config.objects.iter().enumerate() {
            let rb = &world.bodies[boxes.objects[i]];
            assert!((rb.mass() - o.mass).abs() < EPS, "{}", rb.mass());
            let p = boxes.object_pose(&world, i).unwrap();
            assert!((p.position - o.pose.position).norm() < EPS);
            assert_eq!(boxes.object_velocity(&world, i), Some(Vector3::zeros()));
        }
        let f = boxes.fixture_pose(&world, 0).unwrap();
        assert!((f.position - Vector3::new(0.6, -0.3, 0.05)).norm() < EPS);
        assert!(boxes.object_pose(&world, 2).is_none());
    }

    #[test]
    fn integration_parameters_follow_the_config() {
        let config = RapierPlantConfig {
            dt: 0.002,
            solver_substeps: 3,
            solver_iterations: 7,
            contact_recycle_distance: 0.01,
            ccd: true,
            ..Default::default()
        };
        let p = integration_parameters(&config);
        assert!((p.dt - 0.002).abs() < EPS);
        assert_eq!(
            (p.num_solver_iterations, p.num_internal_pgs_iterations),
            (3, 7)
        );
        assert_eq!(p.max_ccd_substeps, 1);
        assert!(p.contact_recycling);
        let off = integration_parameters(&RapierPlantConfig::default());
        assert_eq!(off.max_ccd_substeps, 0);
        assert!(!off.contact_recycling);
    }
}
