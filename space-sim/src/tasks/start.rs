//! The start convention shared by every embodiment (docs/conventions.md):
//! each episode starts with the TCP at a pose from one documented box,
//! whatever records or runs it — the FR3, the UR5 or the hand-held gripper.
//!
//! - **TCP frame.** On every embodiment the TCP frame has z out of the
//!   fingers and, at the nominal start, x along the base's +x (forward),
//!   y along −y: the rotation [`tool_down`]
//!   (roll π). The fingers close along the TCP's y axis.
//! - **Start box.** Position uniform in
//!   [`START_CENTER`] ± [`START_HALF_EXTENT`] (base frame, m), yaw about the
//!   base z axis uniform in ± [`START_HALF_YAW`] rad, tool pointing down.
//!   Training layouts draw a start per episode (from the layout's seed);
//!   evaluation layout `i` has one fixed start ([`eval_start`]), the same
//!   for every rollout and every embodiment.
//! - **Reaching it.** A robot reaches the start by its own joint-space move
//!   before the episode (the inverse kinematics of its nominal model from
//!   its home configuration, [`SimArm::reset_to`](crate::arm::SimArm::reset_to));
//!   the hand-held gripper is placed there.

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use space_core::Pose;

use crate::arm::tool_down;

/// Centre of the start box, base frame, m: above the task area (objects at
/// x ∈ [0.40, 0.60], y ∈ [−0.25, 0.25]), inside both arms' comfortable
/// workspace.
pub const START_CENTER: [f64; 3] = [0.42, 0.0, 0.36];
/// Half edge lengths of the start box (x, y, z), m.
pub const START_HALF_EXTENT: [f64; 3] = [0.04, 0.06, 0.04];
/// Half range of the start yaw about the base z axis, rad.
pub const START_HALF_YAW: f64 = 0.15;

/// Salt of the start draw's RNG stream (kept apart from the layout's).
const START_SALT: u64 = 0x57a7_7b0c_0000_0013;

/// The nominal start: [`START_CENTER`], tool down, no yaw.
pub fn nominal_start() -> Pose {
    Pose::new(Vector3::from(START_CENTER), tool_down())
}

/// A start pose drawn uniformly from the box by `rng`.
pub fn sample_start<R: Rng + ?Sized>(rng: &mut R) -> Pose {
    let c = Vector3::from(START_CENTER);
    let h = Vector3::from(START_HALF_EXTENT);
    let p = Vector3::from_fn(|i, _| c[i] + rng.random_range(-h[i]..=h[i]));
    let yaw = rng.random_range(-START_HALF_YAW..=START_HALF_YAW);
    Pose::new(
        p,
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw) * tool_down(),
    )
}

/// The start of a training episode with layout seed `seed`.
pub fn training_start(seed: u64) -> Pose {
    sample_start(&mut ChaCha8Rng::seed_from_u64(seed ^ START_SALT))
}

/// The fixed start of evaluation layout `index` (the same for every
/// rollout seed, task and embodiment).
pub fn eval_start(index: usize) -> Pose {
    sample_start(&mut ChaCha8Rng::seed_from_u64(
        (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ START_SALT ^ 0xe7a1,
    ))
}

/// The fixed start of validation layout `index`
/// ([`Task::validation_layout`](super::Task::validation_layout)): drawn
/// from the box on ChaCha8 stream
/// [`VALIDATION_STREAM`](super::VALIDATION_STREAM) (training and
/// evaluation starts use stream 0).
pub fn validation_start(index: usize) -> Pose {
    let mut rng = ChaCha8Rng::seed_from_u64(
        (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ START_SALT ^ 0x7a11,
    );
    rng.set_stream(super::VALIDATION_STREAM);
    sample_start(&mut rng)
}

/// Whether `pose` lies in the start box (position within the extents plus
/// `tol` m, tool down within `tol_rad` besides the yaw range).
pub fn in_start_box(pose: &Pose, tol: f64, tol_rad: f64) -> bool {
    let c = Vector3::from(START_CENTER);
    let h = Vector3::from(START_HALF_EXTENT);
    let inside = (0..3).all(|i| (pose.position[i] - c[i]).abs() <= h[i] + tol);
    let z = pose.rotation * Vector3::z();
    let x = pose.rotation * Vector3::x();
    let down = -z.z >= tol_rad.cos() - 1e-12;
    let yaw = x.y.atan2(x.x);
    inside && down && yaw.abs() <= START_HALF_YAW + tol_rad
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn starts_are_in_the_box_and_seeded() {
        for s in 0..200 {
            let p = training_start(s);
            assert!(in_start_box(&p, 1e-12, 1e-9), "{p:?}");
            assert_eq!(p, training_start(s));
        }
        for i in 0..10 {
            assert!(in_start_box(&eval_start(i), 1e-12, 1e-9));
        }
        assert_ne!(eval_start(0), eval_start(1));
        for i in 0..200 {
            let v = validation_start(i);
            assert!(in_start_box(&v, 1e-12, 1e-9), "{v:?}");
            assert_eq!(v, validation_start(i));
            assert!((0..10).all(|e| v != eval_start(e)));
            assert!((0..200).all(|s| v != training_start(s)));
        }
        assert_ne!(validation_start(0), validation_start(1));
        assert!(in_start_box(&nominal_start(), 0.0, 1e-9));
        let outside = Pose::new(Vector3::new(0.3, 0.0, 0.36), tool_down());
        assert!(!in_start_box(&outside, 1e-3, 1e-3));
    }
}
