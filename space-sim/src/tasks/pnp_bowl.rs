//! `pnp-bowl`: move a soft, limp object from one bowl to another (the doll
//! analogue).
//!
//! - Object 0: the toy, a 4.5 × 4.5 × 5.5 cm box of 60 g, friction 1,
//!   restitution 0 and heavy velocity damping (linear 3/s, angular 5/s): it
//!   neither bounces nor rolls, as a stuffed toy.
//! - Two bowls, five fixed boxes each: an 18 cm square floor 1 cm thick and
//!   1 cm walls 4 cm high on it (16 × 16 cm inside, rim at z = 0.05).
//!   Bowl A (fixtures 0–4) at `(ox, oy)` holds the toy, turned `oyaw`; bowl
//!   B (fixtures 5–9) at `(gx, gy)`.
//! - Goal: the toy's centre on bowl B's floor.
//! - Success: the toy released and at rest inside bowl B (centre within the
//!   inner square shrunk by 1 cm, below the rim).
//!
//! Training ranges: `ox ∈ [0.44, 0.54]`, `oy ∈ [−0.20, −0.13]`,
//! `oyaw ∈ [−0.6, 0.6]`, `gx ∈ [0.44, 0.54]`, `gy ∈ [0.13, 0.20]`.
//! Evaluation layouts: [`EVAL`].

use nalgebra::Vector3;
use space_core::Pose;

use super::expert::{Phase, PickPlace};
use super::pose_xyz_yaw;
use super::scene::Container;
use super::Layout;
use crate::rapier::{BoxObject, Fixture};

/// Toy size, m.
pub(crate) const TOY: [f64; 3] = [0.045, 0.045, 0.055];
/// The bowls.
pub(crate) const BOWL: Container = Container {
    inner: 0.16,
    wall: 0.01,
    height: 0.04,
    floor: 0.01,
    friction: 0.9,
};

pub(crate) const RANGES: [[f64; 2]; 6] = [
    [0.44, 0.54],
    [-0.20, -0.13],
    [-0.6, 0.6],
    [0.44, 0.54],
    [0.13, 0.20],
    [0.0, 0.0],
];

/// The evaluation layouts `[ox, oy, oyaw, gx, gy, gyaw]`.
pub(crate) const EVAL: [[f64; 6]; 10] = [
    [0.48, -0.16, 0.0, 0.48, 0.16, 0.0],
    [0.45, -0.14, 0.3, 0.50, 0.15, 0.0],
    [0.52, -0.18, -0.3, 0.46, 0.18, 0.0],
    [0.54, -0.15, 0.5, 0.53, 0.14, 0.0],
    [0.44, -0.19, -0.5, 0.45, 0.19, 0.0],
    [0.50, -0.13, 0.2, 0.52, 0.20, 0.0],
    [0.47, -0.20, -0.1, 0.44, 0.13, 0.0],
    [0.53, -0.13, 0.4, 0.49, 0.17, 0.0],
    [0.46, -0.17, -0.2, 0.54, 0.16, 0.0],
    [0.51, -0.19, 0.1, 0.47, 0.14, 0.0],
];

pub(crate) fn scene() -> (Vec<BoxObject>, Vec<Fixture>) {
    let mut toy = BoxObject::cube("toy", 0.05, 0.06, Vector3::zeros());
    toy.size = Vector3::new(TOY[0], TOY[1], TOY[2]);
    toy.linear_damping = 3.0;
    toy.angular_damping = 5.0;
    let mut f = BOWL.fixtures("bowl-a");
    f.extend(BOWL.fixtures("bowl-b"));
    (vec![toy], f)
}

pub(crate) fn place(p: &[f64; 6]) -> (Vec<Pose>, Vec<Pose>, Pose) {
    let mut f = BOWL.poses(p[0], p[1]);
    f.extend(BOWL.poses(p[3], p[4]));
    let z = BOWL.floor_top() + TOY[2] / 2.0;
    (
        vec![pose_xyz_yaw(p[0], p[1], z, p[2])],
        f,
        pose_xyz_yaw(p[3], p[4], z, 0.0),
    )
}

pub(crate) fn success(obj: &Pose, layout: &Layout) -> bool {
    let c = Vector3::new(layout.params[3], layout.params[4], 0.0);
    BOWL.contains(&c, &obj.position, 0.01, 0.0)
}

pub(crate) fn plan() -> Vec<Phase> {
    let half = TOY[2] / 2.0;
    PickPlace {
        grasp_dz: 0.01,
        approach_dz: 0.10,
        lift_z: BOWL.rim() + half + 0.05,
        carry_dz: 0.10,
        place_dz: 0.02,
        min_width: 0.6 * TOY[0],
    }
    .plan()
}
