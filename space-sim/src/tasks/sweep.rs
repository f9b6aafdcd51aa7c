//! `sweep`: push a flat, slippery slab across the table into a target
//! square without grasping it (the cloth-sweep analogue: contact-rich, and an
//! arm that under-reaches leaves the slab short).
//!
//! - Object 0: a 10 × 10 × 2 cm slab, 100 g, friction 0.15 (it slides about
//!   a centimetre after a push), at `(ox, oy)` turned `oyaw`.
//! - No fixtures; the target square is 12 × 12 cm centred at `(gx, gy)`,
//!   axis-aligned (the goal pose is its centre at the slab's resting height).
//! - Success: the slab at rest with its centre inside the target square, and
//!   no grasp ever made in the episode. The expert pushes with both
//!   fingertips of the open gripper (finger axis across the push), 1 cm
//!   above the table.
//! - The expert's plan: to [`BACK`] behind the slab at 10 cm, straight down
//!   to the push height there, push, lift. The descent closes in on the slab
//!   by nothing, so the push zone (less than [`BACK`] behind the slab) is
//!   entered only at the push height. A descent that also closed in (to
//!   8.5 cm behind, the plan before 2026-12-18) taught the policies to blend
//!   the two phases: they pushed while still descending, at 2.6–3.7 cm, and
//!   slid the fingertips over the 2 cm slab (docs/learner.md).
//!
//! Training ranges: `ox ∈ [0.42, 0.56]`, `oy ∈ [−0.20, −0.10]`,
//! `oyaw ∈ [−0.3, 0.3]`, `gx ∈ [0.44, 0.54]`, `gy ∈ [0.10, 0.18]`.
//! Evaluation layouts: [`EVAL`].

use nalgebra::Vector3;
use space_core::Pose;

use super::expert::{Orient, Phase, Target};
use super::{pose_xyz_yaw, Layout, Scene};
use crate::rapier::{BoxObject, Fixture};

/// Slab size, m.
pub(crate) const SLAB: [f64; 3] = [0.10, 0.10, 0.02];
/// Half edge of the target square, m.
pub(crate) const TARGET_HALF: f64 = 0.06;
/// TCP height while pushing, m.
pub(crate) const PUSH_Z: f64 = 0.02;
/// How far behind the slab's centre, along the push, the expert lines up
/// and descends, m.
pub(crate) const BACK: f64 = 0.10;

pub(crate) const RANGES: [[f64; 2]; 6] = [
    [0.42, 0.56],
    [-0.20, -0.10],
    [-0.3, 0.3],
    [0.44, 0.54],
    [0.10, 0.18],
    [0.0, 0.0],
];

/// The evaluation layouts `[ox, oy, oyaw, gx, gy, gyaw]`.
pub(crate) const EVAL: [[f64; 6]; 10] = [
    [0.48, -0.15, 0.0, 0.48, 0.14, 0.0],
    [0.44, -0.12, 0.2, 0.46, 0.12, 0.0],
    [0.52, -0.18, -0.2, 0.50, 0.16, 0.0],
    [0.56, -0.14, 0.1, 0.52, 0.11, 0.0],
    [0.42, -0.19, -0.1, 0.45, 0.17, 0.0],
    [0.50, -0.10, 0.3, 0.54, 0.13, 0.0],
    [0.46, -0.17, -0.3, 0.44, 0.15, 0.0],
    [0.54, -0.11, 0.15, 0.49, 0.18, 0.0],
    [0.43, -0.15, 0.25, 0.47, 0.10, 0.0],
    [0.55, -0.20, -0.15, 0.53, 0.14, 0.0],
];

pub(crate) fn scene() -> (Vec<BoxObject>, Vec<Fixture>) {
    let mut slab = BoxObject::cube("slab", 0.1, 0.1, Vector3::zeros());
    slab.size = Vector3::new(SLAB[0], SLAB[1], SLAB[2]);
    slab.friction = 0.15;
    (vec![slab], Vec::new())
}

pub(crate) fn place(p: &[f64; 6]) -> (Vec<Pose>, Vec<Pose>, Pose) {
    (
        vec![pose_xyz_yaw(p[0], p[1], SLAB[2] / 2.0, p[2])],
        Vec::new(),
        pose_xyz_yaw(p[3], p[4], SLAB[2] / 2.0, 0.0),
    )
}

pub(crate) fn success(obj: &Pose, layout: &Layout, scene: &dyn Scene) -> bool {
    let g = layout.goal.position;
    scene.grasp_count() == 0
        && (obj.position.x - g.x).abs() <= TARGET_HALF
        && (obj.position.y - g.y).abs() <= TARGET_HALF
        && obj.position.z < SLAB[2]
}

pub(crate) fn plan() -> Vec<Phase> {
    let mut push = Phase::go(
        Target::Push {
            back: 0.05,
            z: PUSH_Z,
        },
        0.0,
        0.012,
    )
    .slow()
    .orient(Orient::Push);
    push.max_ticks = 150;
    vec![
        Phase::go(
            Target::Behind {
                back: BACK,
                z: 0.10,
            },
            0.0,
            0.012,
        )
        .orient(Orient::Push),
        Phase::go(
            Target::Behind {
                back: BACK,
                z: PUSH_Z,
            },
            0.0,
            0.005,
        )
        .slow()
        .orient(Orient::Push),
        push,
        Phase::go(Target::Up(0.08), 0.0, 0.015),
    ]
}
