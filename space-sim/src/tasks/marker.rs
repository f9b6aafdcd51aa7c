//! `marker-to-cup` and `marker-from-cup`: a thin, upright object into and
//! out of a cup (also the bottle-into-pot analogue).
//!
//! - Object 0 (both): a marker, a 2 × 2 × 12 cm box of 30 g, friction 1,
//!   standing upright.
//! - The cup (both): five fixed boxes, a 8.6 cm square floor 1 cm thick and
//!   8 mm walls 8 cm high on it: 7 × 7 cm inside, rim at z = 0.09.
//! - The tray (`marker-from-cup`): a fixed 20 × 20 × 1 cm slab.
//!
//! `marker-to-cup`: the marker stands on the table at `(ox, oy)` turned
//! `oyaw`; the cup at `(gx, gy)`. Goal: the marker's centre upright on the
//! cup floor. Success: the marker released and at rest with its centre
//! inside the cup (x–y within the inner square shrunk by 5 mm, z below the
//! rim). Ranges: `ox ∈ [0.42, 0.56]`, `oy ∈ [−0.20, −0.08]`,
//! `oyaw ∈ [−0.6, 0.6]`, `gx ∈ [0.45, 0.55]`, `gy ∈ [0.10, 0.20]`.
//! Evaluation layouts: [`EVAL_TO_CUP`].
//!
//! `marker-from-cup`: the cup at `(ox, oy)` with the marker standing in it
//! turned `oyaw`; the tray at `(gx, gy)`. Goal: the marker's centre upright
//! on the tray. Success: the marker released and at rest on the tray
//! (centre x–y over the tray, z below 7.5 cm above its top: standing or
//! lying). Ranges: `ox ∈ [0.42, 0.56]`, `oy ∈ [−0.20, −0.10]`,
//! `oyaw ∈ [−0.6, 0.6]`, `gx ∈ [0.45, 0.55]`, `gy ∈ [0.12, 0.20]`.
//! Evaluation layouts: [`EVAL_FROM_CUP`].

use nalgebra::Vector3;
use space_core::Pose;

use super::expert::{Phase, PickPlace};
use super::pose_xyz_yaw;
use super::scene::Container;
use super::Layout;
use crate::rapier::{BoxObject, Fixture};

/// Marker size (x, y, length), m.
pub(crate) const MARKER: [f64; 3] = [0.02, 0.02, 0.12];
/// The cup.
pub(crate) const CUP: Container = Container {
    inner: 0.07,
    wall: 0.008,
    height: 0.08,
    floor: 0.01,
    friction: 0.8,
};
/// Tray size, m.
pub(crate) const TRAY: [f64; 3] = [0.20, 0.20, 0.01];

pub(crate) const RANGES_TO_CUP: [[f64; 2]; 6] = [
    [0.42, 0.56],
    [-0.20, -0.08],
    [-0.6, 0.6],
    [0.45, 0.55],
    [0.10, 0.20],
    [0.0, 0.0],
];

pub(crate) const RANGES_FROM_CUP: [[f64; 2]; 6] = [
    [0.42, 0.56],
    [-0.20, -0.10],
    [-0.6, 0.6],
    [0.45, 0.55],
    [0.12, 0.20],
    [0.0, 0.0],
];

/// The evaluation layouts of `marker-to-cup` `[ox, oy, oyaw, gx, gy, gyaw]`.
pub(crate) const EVAL_TO_CUP: [[f64; 6]; 10] = [
    [0.48, -0.14, 0.0, 0.50, 0.15, 0.0],
    [0.44, -0.10, 0.3, 0.47, 0.12, 0.0],
    [0.52, -0.18, -0.3, 0.53, 0.18, 0.0],
    [0.56, -0.12, 0.5, 0.49, 0.11, 0.0],
    [0.42, -0.16, -0.5, 0.55, 0.16, 0.0],
    [0.50, -0.08, 0.2, 0.46, 0.19, 0.0],
    [0.46, -0.20, -0.1, 0.51, 0.13, 0.0],
    [0.54, -0.09, 0.4, 0.45, 0.15, 0.0],
    [0.43, -0.13, -0.2, 0.52, 0.20, 0.0],
    [0.55, -0.17, 0.1, 0.48, 0.10, 0.0],
];

/// The evaluation layouts of `marker-from-cup` `[ox, oy, oyaw, gx, gy, gyaw]`.
pub(crate) const EVAL_FROM_CUP: [[f64; 6]; 10] = [
    [0.48, -0.15, 0.0, 0.50, 0.16, 0.0],
    [0.44, -0.12, 0.3, 0.47, 0.14, 0.0],
    [0.52, -0.18, -0.3, 0.53, 0.18, 0.0],
    [0.56, -0.13, 0.5, 0.49, 0.13, 0.0],
    [0.42, -0.17, -0.5, 0.55, 0.17, 0.0],
    [0.50, -0.10, 0.2, 0.46, 0.20, 0.0],
    [0.46, -0.20, -0.1, 0.51, 0.15, 0.0],
    [0.54, -0.11, 0.4, 0.45, 0.16, 0.0],
    [0.43, -0.14, -0.2, 0.52, 0.19, 0.0],
    [0.55, -0.16, 0.1, 0.48, 0.12, 0.0],
];

fn marker() -> BoxObject {
    let mut m = BoxObject::cube("marker", 0.02, 0.03, Vector3::zeros());
    m.size = Vector3::new(MARKER[0], MARKER[1], MARKER[2]);
    m
}

pub(crate) fn scene_to_cup() -> (Vec<BoxObject>, Vec<Fixture>) {
    (vec![marker()], CUP.fixtures("cup"))
}

pub(crate) fn scene_from_cup() -> (Vec<BoxObject>, Vec<Fixture>) {
    let mut f = CUP.fixtures("cup");
    f.push(Fixture {
        name: "tray".into(),
        size: Vector3::new(TRAY[0], TRAY[1], TRAY[2]),
        ..Default::default()
    });
    (vec![marker()], f)
}

pub(crate) fn place_to_cup(p: &[f64; 6]) -> (Vec<Pose>, Vec<Pose>, Pose) {
    (
        vec![pose_xyz_yaw(p[0], p[1], MARKER[2] / 2.0, p[2])],
        CUP.poses(p[3], p[4]),
        pose_xyz_yaw(p[3], p[4], CUP.floor_top() + MARKER[2] / 2.0, 0.0),
    )
}

pub(crate) fn place_from_cup(p: &[f64; 6]) -> (Vec<Pose>, Vec<Pose>, Pose) {
    let mut fixtures = CUP.poses(p[0], p[1]);
    fixtures.push(pose_xyz_yaw(p[3], p[4], TRAY[2] / 2.0, 0.0));
    (
        vec![pose_xyz_yaw(
            p[0],
            p[1],
            CUP.floor_top() + MARKER[2] / 2.0,
            p[2],
        )],
        fixtures,
        pose_xyz_yaw(p[3], p[4], TRAY[2] + MARKER[2] / 2.0, 0.0),
    )
}

pub(crate) fn success_to_cup(obj: &Pose, layout: &Layout) -> bool {
    let c = Vector3::new(layout.params[3], layout.params[4], 0.0);
    CUP.contains(&c, &obj.position, 0.005, 0.0)
}

pub(crate) fn success_from_cup(obj: &Pose, layout: &Layout) -> bool {
    let g = layout.goal.position;
    let p = obj.position;
    (p.x - g.x).abs() <= TRAY[0] / 2.0
        && (p.y - g.y).abs() <= TRAY[1] / 2.0
        && p.z > TRAY[2]
        && p.z < TRAY[2] + 0.075
}

pub(crate) fn plan_to_cup() -> Vec<Phase> {
    let half = MARKER[2] / 2.0;
    PickPlace {
        grasp_dz: half - 0.02,
        approach_dz: half + 0.08,
        lift_z: CUP.rim() + half + 0.04,
        carry_dz: CUP.rim() + half + 0.04 - (CUP.floor_top() + half),
        place_dz: 0.035,
        min_width: 0.6 * MARKER[0],
    }
    .plan()
}

pub(crate) fn plan_from_cup() -> Vec<Phase> {
    let half = MARKER[2] / 2.0;
    PickPlace {
        grasp_dz: half - 0.015,
        approach_dz: half + 0.08,
        lift_z: CUP.rim() + half + 0.05,
        carry_dz: 0.12,
        place_dz: 0.008,
        min_width: 0.6 * MARKER[0],
    }
    .plan()
}
