//! nalgebra ↔ rapier conversions: vectors, poses (isometries), mass
//! properties, and the robot model's collision shapes as rapier shapes placed
//! on the arm bodies that carry them.
//!
//! rapier3d's math types (glam-based `Vector`, `Pose`, `Rotation`) are not
//! nalgebra's; the conversions here copy components in the same frame and
//! units, nothing else (a rapier pose's rotation is renormalised on the way
//! back).

use nalgebra::{Isometry3, Quaternion, Translation3, UnitQuaternion, Vector3};
use rapier3d::geometry::SharedShape;
use rapier3d::math::{Pose as RPose, Rotation as RRotation, Vector as RVector};
use rapier3d::parry::mass_properties::MassProperties;

use crate::model::{Attachment, CollisionShape, Inertial, RobotModel};

/// A nalgebra vector as a rapier vector (same frame and unit).
pub(crate) fn rvec(v: &Vector3<f64>) -> RVector {
    RVector::new(v.x, v.y, v.z)
}

/// A rapier vector as a nalgebra vector (same frame and unit).
pub(crate) fn nvec(v: RVector) -> Vector3<f64> {
    Vector3::new(v.x, v.y, v.z)
}

/// A nalgebra isometry as a rapier pose.
pub(crate) fn rpose(iso: &Isometry3<f64>) -> RPose {
    let q = iso.rotation.quaternion();
    RPose::from_parts(
        rvec(&iso.translation.vector),
        RRotation::from_xyzw(q.i, q.j, q.k, q.w),
    )
}

/// A rapier pose as a nalgebra isometry (rotation renormalised).
pub(crate) fn niso(p: &RPose) -> Isometry3<f64> {
    let r = p.rotation;
    Isometry3::from_parts(
        Translation3::from(nvec(p.translation)),
        UnitQuaternion::new_normalize(Quaternion::new(r.w, r.x, r.y, r.z)),
    )
}

/// rapier mass properties of `i` (mass, kg; COM in the body frame, m;
/// inertia about the COM, kg·m², symmetrised).
pub(crate) fn mass_properties(i: &Inertial) -> MassProperties {
    let m = &i.inertia;
    let sym = (m + m.transpose()) * 0.5;
    MassProperties::with_inertia_matrix(
        rvec(&i.com),
        i.mass,
        rapier3d::math::Matrix::from_cols_slice(sym.as_slice()),
    )
}

/// The rapier shape of a URDF collision and the pose correction from the
/// URDF shape frame (cylinder along z) to rapier's (cylinder along y);
/// `None` for a mesh.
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

/// One collision shape of a robot model, placed on the arm body that
/// carries it.
#[derive(Clone)]
pub(crate) struct BodyShape {
    /// The arm body (0 = base, `i` = moved by joint `i − 1`).
    pub(crate) body: usize,
    /// Whether the shape's link is below the flange (part of the gripper).
    pub(crate) gripper: bool,
    /// The rapier shape.
    pub(crate) shape: SharedShape,
    /// Pose of the shape in the body's frame (fingers at their joints'
    /// reference positions).
    pub(crate) pose: Isometry3<f64>,
    /// For a shape on a finger: its gripper joint (index into
    /// [`RobotModel::gripper_joints`]) and the shape's pose in that joint's
    /// child frame.
    pub(crate) finger: Option<(usize, Isometry3<f64>)>,
}

/// Every primitive collision shape of `model`, in link and file order, on
/// the body carrying it, and the number of mesh collisions skipped.
pub(crate) fn body_shapes(model: &RobotModel) -> (Vec<BodyShape>, usize) {
    let mut skipped_meshes = 0;
    let mut out = Vec::new();
    for link in &model.links {
        let (body, link_in_body) = match link.attached_to {
            Attachment::Body(b) => (b, link.offset),
            Attachment::Gripper(k) => {
                let (b, pose) = model.gripper_joint_pose_in_body(k);
                (b, pose * link.offset)
            }
        };
        for c in &link.collisions {
            let Some((shape, fix)) = shape_of(&c.shape) else {
                skipped_meshes += 1;
                continue;
            };
            let finger = match link.attached_to {
                Attachment::Gripper(k) => Some((k, link.offset * c.origin * fix)),
                Attachment::Body(_) => None,
            };
            out.push(BodyShape {
                body,
                gripper: link.gripper,
                shape,
                pose: link_in_body * c.origin * fix,
                finger,
            });
        }
    }
    (out, skipped_meshes)
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{Matrix3, Point3};

    const EPS: f64 = 1e-12;

    fn some_pose() -> Isometry3<f64> {
        Isometry3::from_parts(
            Translation3::new(0.3, -1.2, 0.05),
            UnitQuaternion::from_euler_angles(0.4, -1.1, 2.9),
        )
    }

    #[test]
    fn vectors_round_trip_exactly() {
        let v = Vector3::new(1.5, -2.25e-3, 7.0e5);
        assert_eq!(nvec(rvec(&v)), v);
    }

    #[test]
    fn poses_round_trip_and_move_points_alike() {
        let iso = some_pose();
        let back = niso(&rpose(&iso));
        assert!((back.translation.vector - iso.translation.vector).norm() < EPS);
        assert!(back.rotation.angle_to(&iso.rotation) < EPS);
        // The rapier pose moves a point where the isometry does.
        let p = Point3::new(0.1, 0.2, -0.3);
        let expected = iso * p;
        let moved = rpose(&iso).transform_point(rvec(&p.coords));
        assert!((nvec(moved) - expected.coords).norm() < EPS);
    }

    #[test]
    fn mass_properties_keep_mass_and_com_and_symmetrise_inertia() {
        #[rustfmt::skip]
        let inertia = Matrix3::new(
            0.02, 0.001, 0.0,
            0.003, 0.03, 0.0,
            0.0, 0.0, 0.04,
        );
        let i = Inertial {
            mass: 1.7,
            com: Vector3::new(0.01, -0.02, 0.1),
            inertia,
        };
        let mp = mass_properties(&i);
        assert!((mp.mass() - 1.7).abs() < EPS);
        assert!((nvec(mp.local_com) - i.com).norm() < EPS);
        let back = mp.reconstruct_inertia_matrix();
        // The off-diagonal pair is averaged: (0.001 + 0.003) / 2.
        assert!((back.x_axis.y - 0.002).abs() < EPS && (back.y_axis.x - 0.002).abs() < EPS);
        assert!((back.x_axis.x - 0.02).abs() < EPS);
        assert!((back.z_axis.z - 0.04).abs() < EPS);
    }

    #[test]
    fn urdf_shapes_keep_their_extents_and_cylinders_turn_onto_z() {
        let (cuboid, fix) = shape_of(&CollisionShape::Box {
            size: Vector3::new(0.2, 0.4, 0.6),
        })
        .unwrap();
        assert_eq!(fix, Isometry3::identity());
        let he = cuboid.as_cuboid().unwrap().half_extents;
        assert!((nvec(he) - Vector3::new(0.1, 0.2, 0.3)).norm() < EPS);
        let (cyl, fix) = shape_of(&CollisionShape::Cylinder {
            radius: 0.05,
            length: 0.3,
        })
        .unwrap();
        let c = cyl.as_cylinder().unwrap();
        assert!((c.half_height - 0.15).abs() < EPS && (c.radius - 0.05).abs() < EPS);
        // rapier's cylinder axis (y) lands on the URDF's (z).
        assert!((fix * Vector3::y() - Vector3::z()).norm() < EPS);
        assert!(shape_of(&CollisionShape::Mesh {
            uri: "m.stl".into(),
            path: None,
            scale: Vector3::repeat(1.0),
        })
        .is_none());
    }

    #[test]
    fn fr3_shapes_sit_on_arm_bodies_and_fingers_know_their_joint() {
        let model = RobotModel::fr3().unwrap();
        let (shapes, skipped) = body_shapes(&model);
        assert_eq!(skipped, 0);
        assert!(shapes.iter().all(|s| s.body <= model.dof()));
        let fingers: Vec<_> = shapes.iter().filter(|s| s.finger.is_some()).collect();
        assert!(fingers.len() >= 2);
        // Finger shapes are on the hand's body, below the flange.
        assert!(fingers
            .iter()
            .all(|s| s.gripper && s.body == model.tcp.body));
        // A finger's pose in the body is its joint's pose times its pose in
        // the joint's child frame.
        for s in fingers {
            let (k, post) = s.finger.unwrap();
            let (_, joint) = model.gripper_joint_pose_in_body(k);
            let composed = joint * post;
            assert!((composed.translation.vector - s.pose.translation.vector).norm() < EPS);
            assert!(composed.rotation.angle_to(&s.pose.rotation) < EPS);
        }
    }
}
