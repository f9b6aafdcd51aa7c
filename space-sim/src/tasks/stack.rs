//! `stack`: pick a cube and stack it on another.
//!
//! - Object 0: a 4.5 cm cube, 60 g, friction 0.8, at `(ox, oy)` turned `oyaw`.
//! - Object 1: a 6 cm cube, 250 g, friction 0.8, at `(gx, gy)` turned `gyaw`
//!   (free: a careless placement pushes it away).
//! - Goal: the small cube's centre on top of the large one, 5.25 cm above the
//!   large cube's centre (live: it follows the large cube).
//! - Success: the small cube released and at rest on the large cube (its
//!   centre within 2 cm of the large cube's vertical axis and within 1 cm of
//!   the goal height), the large cube upright.
//!
//! Training ranges: `ox ∈ [0.40, 0.58]`, `oy ∈ [−0.22, −0.06]`,
//! `oyaw ∈ [−0.6, 0.6]`, `gx ∈ [0.42, 0.58]`, `gy ∈ [0.06, 0.22]`,
//! `gyaw ∈ [−0.6, 0.6]`. Evaluation layouts: [`EVAL`].

use nalgebra::Vector3;
use space_core::Pose;

use super::expert::{Phase, PickPlace};
use super::{pose_xyz_yaw, Scene};
use crate::rapier::{BoxObject, Fixture};

/// Small cube edge, m.
pub(crate) const SMALL: f64 = 0.045;
/// Large cube edge, m.
pub(crate) const LARGE: f64 = 0.06;

pub(crate) const RANGES: [[f64; 2]; 6] = [
    [0.40, 0.58],
    [-0.22, -0.06],
    [-0.6, 0.6],
    [0.42, 0.58],
    [0.06, 0.22],
    [-0.6, 0.6],
];

/// The evaluation layouts `[ox, oy, oyaw, gx, gy, gyaw]`.
pub(crate) const EVAL: [[f64; 6]; 10] = [
    [0.45, -0.12, 0.0, 0.50, 0.12, 0.0],
    [0.52, -0.16, 0.3, 0.46, 0.15, -0.3],
    [0.42, -0.08, -0.4, 0.55, 0.10, 0.2],
    [0.56, -0.10, 0.5, 0.44, 0.18, 0.5],
    [0.48, -0.20, -0.2, 0.52, 0.08, -0.5],
    [0.40, -0.18, 0.2, 0.58, 0.14, 0.1],
    [0.58, -0.18, -0.5, 0.48, 0.20, -0.1],
    [0.50, -0.07, 0.1, 0.42, 0.12, 0.4],
    [0.44, -0.14, 0.6, 0.54, 0.22, -0.2],
    [0.54, -0.22, -0.1, 0.50, 0.16, 0.3],
];

pub(crate) fn scene() -> (Vec<BoxObject>, Vec<Fixture>) {
    let mut a = BoxObject::cube("small-cube", SMALL, 0.06, Vector3::zeros());
    a.friction = 0.8;
    let mut b = BoxObject::cube("large-cube", LARGE, 0.25, Vector3::zeros());
    b.friction = 0.8;
    (vec![a, b], Vec::new())
}

fn top_of(large: &Pose) -> Pose {
    Pose::new(
        large.position + Vector3::new(0.0, 0.0, (LARGE + SMALL) / 2.0),
        large.rotation,
    )
}

pub(crate) fn place(p: &[f64; 6]) -> (Vec<Pose>, Vec<Pose>, Pose) {
    let large = pose_xyz_yaw(p[3], p[4], LARGE / 2.0, p[5]);
    (
        vec![pose_xyz_yaw(p[0], p[1], SMALL / 2.0, p[2]), large],
        Vec::new(),
        top_of(&large),
    )
}

pub(crate) fn goal(scene: &dyn Scene) -> Option<Pose> {
    scene.object_pose(1).map(|b| top_of(&b))
}

pub(crate) fn success(obj: &Pose, scene: &dyn Scene) -> bool {
    let Some(large) = scene.object_pose(1) else {
        return false;
    };
    let upright = (large.rotation * Vector3::z()).z > 0.95;
    let d = obj.position - large.position;
    upright && (d.x * d.x + d.y * d.y).sqrt() < 0.02 && (d.z - (LARGE + SMALL) / 2.0).abs() < 0.01
}

pub(crate) fn plan() -> Vec<Phase> {
    PickPlace {
        grasp_dz: 0.0,
        approach_dz: 0.10,
        lift_z: LARGE + SMALL / 2.0 + 0.06,
        carry_dz: 0.05,
        place_dz: 0.008,
        min_width: 0.6 * SMALL,
    }
    .plan()
}
