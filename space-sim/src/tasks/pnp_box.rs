//! `pnp-box`: pick a box from the low area and place it on the desk.
//!
//! - Object 0: a 5 cm cube, 90 g (530 g in the payload experiment via
//!   [`TaskConfig::object_mass`](super::TaskConfig::object_mass)), friction
//!   0.8, standing on the table at `(ox, oy)` turned `oyaw`.
//! - Fixture 0: the desk, a fixed 0.20 × 0.26 × 0.10 m box centred at
//!   (0.50, 0.20) on the table: its top at z = 0.10, its near edge at
//!   y = 0.07. The box must be lifted over that edge.
//! - Goal: the box's centre on the desk top at `(gx, gy, 0.125)`.
//! - Success: the box released and at rest on the desk top (its centre's z
//!   within 1 cm of 0.125, its x–y inside the desk top shrunk by 1 cm).
//!
//! Training ranges: `ox ∈ [0.40, 0.58]`, `oy ∈ [−0.22, −0.06]`,
//! `oyaw ∈ [−0.6, 0.6]`, `gx ∈ [0.45, 0.55]`, `gy ∈ [0.15, 0.25]`.
//! Evaluation layouts: [`EVAL`].

use nalgebra::Vector3;
use space_core::Pose;

use super::expert::{Phase, PickPlace};
use super::pose_xyz_yaw;
use crate::rapier::{BoxObject, Fixture};

/// Box edge, m.
pub(crate) const EDGE: f64 = 0.05;
/// Default box mass, kg.
pub(crate) const MASS: f64 = 0.09;
/// Desk size (x, y, z), m.
pub(crate) const DESK: [f64; 3] = [0.20, 0.26, 0.10];
/// Desk centre (x, y), m.
pub(crate) const DESK_XY: [f64; 2] = [0.50, 0.20];

/// Training layout ranges.
pub(crate) const RANGES: [[f64; 2]; 6] = [
    [0.40, 0.58],
    [-0.22, -0.06],
    [-0.6, 0.6],
    [0.45, 0.55],
    [0.15, 0.25],
    [0.0, 0.0],
];

/// The evaluation layouts `[ox, oy, oyaw, gx, gy, gyaw]`.
pub(crate) const EVAL: [[f64; 6]; 10] = [
    [0.45, -0.12, 0.0, 0.50, 0.20, 0.0],
    [0.52, -0.15, 0.3, 0.48, 0.22, 0.0],
    [0.42, -0.08, -0.4, 0.52, 0.18, 0.0],
    [0.56, -0.10, 0.5, 0.50, 0.24, 0.0],
    [0.48, -0.20, -0.2, 0.46, 0.16, 0.0],
    [0.40, -0.18, 0.2, 0.54, 0.20, 0.0],
    [0.58, -0.18, -0.5, 0.47, 0.19, 0.0],
    [0.50, -0.07, 0.1, 0.53, 0.23, 0.0],
    [0.44, -0.14, 0.6, 0.50, 0.17, 0.0],
    [0.54, -0.22, -0.1, 0.49, 0.21, 0.0],
];

pub(crate) fn scene() -> (Vec<BoxObject>, Vec<Fixture>) {
    let mut b = BoxObject::cube("box", EDGE, MASS, Vector3::zeros());
    b.friction = 0.8;
    let desk = Fixture::on(
        "desk",
        Vector3::new(DESK[0], DESK[1], DESK[2]),
        Vector3::new(DESK_XY[0], DESK_XY[1], 0.0),
    );
    (vec![b], vec![desk])
}

pub(crate) fn place(p: &[f64; 6]) -> (Vec<Pose>, Vec<Pose>, Pose) {
    let desk = pose_xyz_yaw(DESK_XY[0], DESK_XY[1], DESK[2] / 2.0, 0.0);
    (
        vec![pose_xyz_yaw(p[0], p[1], EDGE / 2.0, p[2])],
        vec![desk],
        pose_xyz_yaw(p[3], p[4], DESK[2] + EDGE / 2.0, 0.0),
    )
}

pub(crate) fn success(obj: &Pose) -> bool {
    let p = obj.position;
    let m = 0.01;
    (p.z - (DESK[2] + EDGE / 2.0)).abs() < 0.01
        && (p.x - DESK_XY[0]).abs() <= DESK[0] / 2.0 - m
        && (p.y - DESK_XY[1]).abs() <= DESK[1] / 2.0 - m
}

pub(crate) fn plan() -> Vec<Phase> {
    PickPlace {
        grasp_dz: 0.0,
        approach_dz: 0.10,
        lift_z: DESK[2] + EDGE / 2.0 + 0.06,
        carry_dz: 0.06,
        place_dz: 0.012,
        min_width: 0.6 * EDGE,
    }
    .plan()
}
