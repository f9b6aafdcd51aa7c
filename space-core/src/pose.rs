//! Poses, Cartesian state deltas and rotation conventions.
//!
//! docs/method.md: the Cartesian state delta between two poses of the same frame is
//! `Δp = p_{t+1} ⊖ p_t` with the linear part `x_{t+1} − x_t` and the rotation
//! `ΔR = R_{t+1} R_tᵀ`, both expressed in the base frame, so that
//! `p_t ⊕ Δp = p_{t+1}` exactly.
//!
//! [`CartesianDelta`] stores the rotation part as a rotation vector
//! (axis · angle, radians, base frame), the representation without wrap or
//! gimbal lock. [`RotationConvention`] selects how a delta is written as a flat
//! 6-vector for a policy, a dataset or the adapter: the rotation vector, or
//! the paper's Euler angles ([`EulerXyz`], extrinsic X-Y-Z as DROID records).

use nalgebra::{Matrix3, Quaternion, Rotation3, UnitQuaternion, Vector3, Vector6};
use serde::{Deserialize, Serialize};

/// Below this rotation angle (rad) the small-angle series are used instead of
/// the closed forms, which lose precision (or divide by zero) near identity.
const SMALL_ANGLE: f64 = 1e-6;

/// A rigid pose: a position and a unit-quaternion orientation.
///
/// Which frame it maps to is carried by the name of the variable holding it
/// (`tcp_to_base`, `base_to_world`). Positions in metres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position of the frame's origin, in the parent (base) frame, metres.
    pub position: Vector3<f64>,
    /// Orientation of the frame relative to the parent (base) frame.
    pub rotation: UnitQuaternion<f64>,
}

impl Default for Pose {
    fn default() -> Self {
        Self::identity()
    }
}

impl Pose {
    /// A pose from a position (m, parent frame) and an orientation.
    ///
    /// ```
    /// use nalgebra::{UnitQuaternion, Vector3};
    /// use space_core::Pose;
    /// let p = Pose::new(Vector3::new(0.4, 0.0, 0.3), UnitQuaternion::identity());
    /// assert_eq!(p.position.x, 0.4);
    /// ```
    pub fn new(position: Vector3<f64>, rotation: UnitQuaternion<f64>) -> Self {
        Self { position, rotation }
    }

    /// The identity pose (origin, no rotation).
    pub fn identity() -> Self {
        Self::new(Vector3::zeros(), UnitQuaternion::identity())
    }

    /// A pose from a position and extrinsic X-Y-Z Euler angles.
    pub fn from_euler(position: Vector3<f64>, euler: EulerXyz) -> Self {
        Self::new(position, euler.to_quaternion())
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.position.iter().all(|v| v.is_finite())
            && self.rotation.coords.iter().all(|v| v.is_finite())
    }

    /// The Cartesian state delta `next ⊖ self` (docs/method.md): linear part
    /// `next.position − self.position` and rotation `R_next R_selfᵀ`, both in
    /// the base frame.
    ///
    /// ```
    /// use nalgebra::{UnitQuaternion, Vector3};
    /// use space_core::Pose;
    /// let a = Pose::new(Vector3::new(0.4, 0.0, 0.3), UnitQuaternion::identity());
    /// let b = Pose::new(Vector3::new(0.41, 0.0, 0.3), UnitQuaternion::from_euler_angles(0.0, 0.0, 0.1));
    /// let d = a.delta_to(&b);
    /// assert!((d.lin.x - 0.01).abs() < 1e-12);
    /// assert!((d.ang.z - 0.1).abs() < 1e-12);
    /// assert!(a.apply_delta(&d).distance(&b) < 1e-12);
    /// ```
    pub fn delta_to(&self, next: &Pose) -> CartesianDelta {
        let d_rot = next.rotation * self.rotation.inverse();
        CartesianDelta {
            lin: next.position - self.position,
            ang: quat_to_rotvec(&d_rot),
        }
    }

    /// `self ⊕ delta`: translate by `delta.lin` and pre-multiply the rotation
    /// by `exp(delta.ang)` (base frame). Inverse of [`Pose::delta_to`].
    pub fn apply_delta(&self, delta: &CartesianDelta) -> Pose {
        let d_rot = rotvec_to_quat(&delta.ang);
        let rotation = UnitQuaternion::new_normalize((d_rot * self.rotation).into_inner());
        Pose::new(self.position + delta.lin, rotation)
    }

    /// A scalar distance for tests and tolerances: position error (m) plus
    /// rotation angle error (rad).
    pub fn distance(&self, other: &Pose) -> f64 {
        (self.position - other.position).norm() + self.rotation.angle_to(&other.rotation)
    }

    /// Orientation as extrinsic X-Y-Z Euler angles.
    pub fn euler(&self) -> EulerXyz {
        EulerXyz::from_quaternion(&self.rotation)
    }

    /// The 6-D continuous rotation representation (Zhou et al.): the first two
    /// columns of the rotation matrix, `[c0.x, c0.y, c0.z, c1.x, c1.y, c1.z]`.
    /// No sign flips and no wrap, so a policy can regress it.
    pub fn rotation_6d(&self) -> [f64; 6] {
        let m = self.rotation.to_rotation_matrix();
        let m = m.matrix();
        [
            m[(0, 0)],
            m[(1, 0)],
            m[(2, 0)],
            m[(0, 1)],
            m[(1, 1)],
            m[(2, 1)],
        ]
    }

    /// Inverse of [`Pose::rotation_6d`] by Gram-Schmidt; any two non-parallel
    /// columns give a valid rotation.
    pub fn rotation_from_6d(r6: &[f64; 6]) -> UnitQuaternion<f64> {
        let a = Vector3::new(r6[0], r6[1], r6[2]);
        let b = Vector3::new(r6[3], r6[4], r6[5]);
        let c0 = a.normalize();
        let c1 = (b - c0 * c0.dot(&b)).normalize();
        let c2 = c0.cross(&c1);
        let m = Matrix3::from_columns(&[c0, c1, c2]);
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
    }

    /// The pose as an `nalgebra` isometry.
    pub fn to_isometry(&self) -> nalgebra::Isometry3<f64> {
        nalgebra::Isometry3::from_parts(self.position.into(), self.rotation)
    }

    /// A pose from an `nalgebra` isometry.
    pub fn from_isometry(iso: &nalgebra::Isometry3<f64>) -> Self {
        Self::new(iso.translation.vector, iso.rotation)
    }
}

/// A Cartesian state delta (or a Cartesian delta command): a translation and
/// a rotation, both in the base frame.
///
/// `ang` is a rotation vector (unit axis × angle in rad, angle in [0, π]);
/// convert with [`CartesianDelta::to_vector`] / [`CartesianDelta::from_vector`]
/// for another [`RotationConvention`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CartesianDelta {
    /// Translation, base frame, metres.
    pub lin: Vector3<f64>,
    /// Rotation as a rotation vector (axis · angle), base frame, radians.
    pub ang: Vector3<f64>,
}

impl CartesianDelta {
    /// A delta from its linear (m) and rotation-vector (rad) parts, base frame.
    ///
    /// ```
    /// use nalgebra::Vector3;
    /// use space_core::CartesianDelta;
    /// let d = CartesianDelta::new(Vector3::new(0.01, 0.0, 0.0), Vector3::zeros());
    /// assert_eq!(d.lin.norm(), 0.01);
    /// ```
    pub fn new(lin: Vector3<f64>, ang: Vector3<f64>) -> Self {
        Self { lin, ang }
    }

    /// The zero delta.
    pub fn zero() -> Self {
        Self::default()
    }

    /// True when every component is finite.
    pub fn is_finite(&self) -> bool {
        self.lin
            .iter()
            .chain(self.ang.iter())
            .all(|v| v.is_finite())
    }

    /// The delta as `[lin; rotvec]` (6-vector, base frame).
    pub fn to_rotvec6(&self) -> Vector6<f64> {
        Vector6::new(
            self.lin.x, self.lin.y, self.lin.z, self.ang.x, self.ang.y, self.ang.z,
        )
    }

    /// The delta as a flat 6-vector `[lin xyz, rot xyz]` in the given convention.
    pub fn to_vector(&self, conv: RotationConvention) -> Vector6<f64> {
        let ang = match conv {
            RotationConvention::RotationVector => self.ang,
            RotationConvention::EulerXyz => {
                EulerXyz::from_quaternion(&rotvec_to_quat(&self.ang)).to_vector()
            }
        };
        Vector6::new(self.lin.x, self.lin.y, self.lin.z, ang.x, ang.y, ang.z)
    }

    /// A delta from a flat 6-vector `[lin xyz, rot xyz]` in the given convention.
    pub fn from_vector(v: &Vector6<f64>, conv: RotationConvention) -> Self {
        let lin = Vector3::new(v[0], v[1], v[2]);
        let raw = Vector3::new(v[3], v[4], v[5]);
        let ang = match conv {
            RotationConvention::RotationVector => raw,
            RotationConvention::EulerXyz => {
                quat_to_rotvec(&EulerXyz::from_vector(&raw).to_quaternion())
            }
        };
        Self { lin, ang }
    }

    /// The rotation part as a unit quaternion.
    pub fn rotation(&self) -> UnitQuaternion<f64> {
        rotvec_to_quat(&self.ang)
    }
}

/// How the rotation part of a delta is written in a flat 6-vector.
///
/// Named in every dataset and model so that data recorded one way is never
/// read the other way.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RotationConvention {
    /// Rotation vector (axis · angle, rad). The default: no wrap, no gimbal
    /// lock, and exactly additive to first order.
    #[default]
    RotationVector,
    /// Extrinsic X-Y-Z Euler angles `[roll, pitch, yaw]` (rad), as DROID and
    /// the paper record: `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
    EulerXyz,
}

impl RotationConvention {
    /// The name written into datasets and checkpoints.
    pub fn name(self) -> &'static str {
        match self {
            RotationConvention::RotationVector => "rotation_vector",
            RotationConvention::EulerXyz => "euler_xyz",
        }
    }
}

/// Extrinsic X-Y-Z Euler angles (rad): rotate about the fixed base X by
/// `roll`, then fixed Y by `pitch`, then fixed Z by `yaw`, so
/// `R = Rz(yaw) · Ry(pitch) · Rx(roll)`.
///
/// Ranges after conversion from a rotation: `roll, yaw ∈ (−π, π]`,
/// `pitch ∈ [−π/2, π/2]`. At gimbal lock (`|pitch| = π/2`, where only
/// `yaw − roll` or `yaw + roll` is defined) the conversion sets `roll = 0` and
/// puts the whole rotation about Z into `yaw`; the matrix round trip stays exact.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EulerXyz {
    /// Rotation about the base X axis, applied first, rad.
    pub roll: f64,
    /// Rotation about the base Y axis, applied second, rad.
    pub pitch: f64,
    /// Rotation about the base Z axis, applied last, rad.
    pub yaw: f64,
}

impl EulerXyz {
    /// Angles (rad) in the order they are applied.
    pub fn new(roll: f64, pitch: f64, yaw: f64) -> Self {
        Self { roll, pitch, yaw }
    }

    /// `[roll, pitch, yaw]`.
    pub fn to_vector(self) -> Vector3<f64> {
        Vector3::new(self.roll, self.pitch, self.yaw)
    }

    /// From `[roll, pitch, yaw]`.
    pub fn from_vector(v: &Vector3<f64>) -> Self {
        Self::new(v.x, v.y, v.z)
    }

    /// The rotation matrix `Rz(yaw) · Ry(pitch) · Rx(roll)`.
    pub fn to_matrix(self) -> Matrix3<f64> {
        let (sr, cr) = self.roll.sin_cos();
        let (sp, cp) = self.pitch.sin_cos();
        let (sy, cy) = self.yaw.sin_cos();
        Matrix3::new(
            cy * cp,
            cy * sp * sr - sy * cr,
            cy * sp * cr + sy * sr,
            sy * cp,
            sy * sp * sr + cy * cr,
            sy * sp * cr - cy * sr,
            -sp,
            cp * sr,
            cp * cr,
        )
    }

    /// The rotation as a unit quaternion.
    pub fn to_quaternion(self) -> UnitQuaternion<f64> {
        let (sr, cr) = (0.5 * self.roll).sin_cos();
        let (sp, cp) = (0.5 * self.pitch).sin_cos();
        let (sy, cy) = (0.5 * self.yaw).sin_cos();
        // q = qz(yaw) * qy(pitch) * qx(roll)
        let q = Quaternion::new(
            cy * cp * cr + sy * sp * sr,
            cy * cp * sr - sy * sp * cr,
            cy * sp * cr + sy * cp * sr,
            sy * cp * cr - cy * sp * sr,
        );
        UnitQuaternion::new_normalize(q)
    }

    /// Angles from a rotation matrix (see the type's docs for ranges and the
    /// gimbal-lock rule).
    pub fn from_matrix(m: &Matrix3<f64>) -> Self {
        let s = (-m[(2, 0)]).clamp(-1.0, 1.0);
        // cos(pitch) from the other two entries of the first column, which is
        // better conditioned than sqrt(1 - s²) near the lock.
        let cp = m[(0, 0)].hypot(m[(1, 0)]);
        if cp > 1e-9 {
            Self {
                roll: m[(2, 1)].atan2(m[(2, 2)]),
                pitch: s.atan2(cp),
                yaw: m[(1, 0)].atan2(m[(0, 0)]),
            }
        } else {
            // Gimbal lock: roll := 0, all of the Z-rotation goes into yaw.
            Self {
                roll: 0.0,
                pitch: std::f64::consts::FRAC_PI_2.copysign(s),
                yaw: (-m[(0, 1)]).atan2(m[(1, 1)]),
            }
        }
    }

    /// Angles from a unit quaternion.
    pub fn from_quaternion(q: &UnitQuaternion<f64>) -> Self {
        Self::from_matrix(q.to_rotation_matrix().matrix())
    }
}

/// Rotation vector (axis · angle, angle in [0, π]) of a unit quaternion,
/// accurate down to identity (no NaN, no loss of tiny angles).
pub fn quat_to_rotvec(q: &UnitQuaternion<f64>) -> Vector3<f64> {
    let q = q.quaternion();
    // Pick the hemisphere with w ≥ 0 so the angle is in [0, π].
    let (w, v) = if q.w < 0.0 {
        (-q.w, -q.imag())
    } else {
        (q.w, q.imag())
    };
    let s = v.norm();
    if s < SMALL_ANGLE {
        // angle / sin(angle/2) → 2/w · (1 + s²/(3w²)) for small s.
        let k = 2.0 / w * (1.0 + s * s / (3.0 * w * w));
        v * k
    } else {
        let angle = 2.0 * s.atan2(w);
        v * (angle / s)
    }
}

/// Unit quaternion of a rotation vector (axis · angle, rad), accurate near zero.
pub fn rotvec_to_quat(r: &Vector3<f64>) -> UnitQuaternion<f64> {
    let theta2 = r.norm_squared();
    let theta = theta2.sqrt();
    let (w, k) = if theta < SMALL_ANGLE {
        // cos(θ/2) ≈ 1 − θ²/8, sin(θ/2)/θ ≈ 1/2 − θ²/48.
        (1.0 - theta2 / 8.0, 0.5 - theta2 / 48.0)
    } else {
        let (s, c) = (0.5 * theta).sin_cos();
        (c, s / theta)
    };
    UnitQuaternion::new_unchecked(Quaternion::new(w, r.x * k, r.y * k, r.z * k))
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;
    use std::f64::consts::{FRAC_PI_2, PI};

    fn arb_quat() -> impl Strategy<Value = UnitQuaternion<f64>> {
        (-1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0, -1.0f64..1.0)
            .prop_filter("non-degenerate", |(w, x, y, z)| {
                w * w + x * x + y * y + z * z > 1e-3
            })
            .prop_map(|(w, x, y, z)| UnitQuaternion::new_normalize(Quaternion::new(w, x, y, z)))
    }

    fn arb_pose() -> impl Strategy<Value = Pose> {
        (-2.0f64..2.0, -2.0f64..2.0, -2.0f64..2.0, arb_quat())
            .prop_map(|(x, y, z, q)| Pose::new(Vector3::new(x, y, z), q))
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(2000))]

        #[test]
        fn delta_round_trip(a in arb_pose(), b in arb_pose()) {
            let d = a.delta_to(&b);
            let b2 = a.apply_delta(&d);
            prop_assert!((b2.position - b.position).norm() < 1e-9);
            prop_assert!(b2.rotation.angle_to(&b.rotation) < 1e-9);
        }

        #[test]
        fn delta_round_trip_both_conventions(a in arb_pose(), b in arb_pose()) {
            for conv in [RotationConvention::RotationVector, RotationConvention::EulerXyz] {
                let v = a.delta_to(&b).to_vector(conv);
                let d = CartesianDelta::from_vector(&v, conv);
                let b2 = a.apply_delta(&d);
                prop_assert!(b2.distance(&b) < 1e-9, "{conv:?}: {}", b2.distance(&b));
            }
        }

        #[test]
        fn euler_matrix_quat_round_trip(
            roll in -3.1f64..3.1, pitch in -1.55f64..1.55, yaw in -3.1f64..3.1
        ) {
            let e = EulerXyz::new(roll, pitch, yaw);
            let m = e.to_matrix();
            let q = e.to_quaternion();
            // matrix and quaternion agree
            prop_assert!((q.to_rotation_matrix().matrix() - m).norm() < 1e-12);
            // matrix -> euler -> same angles (away from gimbal lock)
            let e2 = EulerXyz::from_matrix(&m);
            prop_assert!((e2.to_vector() - e.to_vector()).norm() < 1e-9);
            let e3 = EulerXyz::from_quaternion(&q);
            prop_assert!((e3.to_vector() - e.to_vector()).norm() < 1e-9);
            // agrees with nalgebra's extrinsic XYZ constructor
            let na = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
            prop_assert!(na.angle_to(&q) < 1e-12);
        }

        #[test]
        fn gimbal_lock_defined(r in -3.1f64..3.1, y in -3.1f64..3.1, sign in prop::bool::ANY) {
            let p = if sign { FRAC_PI_2 } else { -FRAC_PI_2 };
            let m = EulerXyz::new(r, p, y).to_matrix();
            let e = EulerXyz::from_matrix(&m);
            prop_assert_eq!(e.roll, 0.0);
            prop_assert!((e.pitch - p).abs() < 1e-12);
            prop_assert!((e.to_matrix() - m).norm() < 1e-9);
        }

        #[test]
        fn rotvec_quat_round_trip(q in arb_quat()) {
            let r = quat_to_rotvec(&q);
            prop_assert!(r.norm() <= PI + 1e-12);
            prop_assert!(rotvec_to_quat(&r).angle_to(&q) < 1e-9);
        }

        #[test]
        fn rotation_6d_round_trip(q in arb_quat()) {
            let p = Pose::new(Vector3::zeros(), q);
            prop_assert!(Pose::rotation_from_6d(&p.rotation_6d()).angle_to(&q) < 1e-9);
        }
    }

    #[test]
    fn near_identity_no_nan_and_exact() {
        for &angle in &[0.0, 1e-300, 1e-15, 1e-9, 1e-7, 1e-6, 1.0001e-6, 1e-3] {
            let axis = Vector3::new(1.0, -2.0, 0.5).normalize();
            let q = UnitQuaternion::from_axis_angle(&nalgebra::Unit::new_normalize(axis), angle);
            let r = quat_to_rotvec(&q);
            assert!(r.iter().all(|v| v.is_finite()), "angle {angle}");
            assert!(
                (r - axis * angle).norm() <= 1e-15 + 1e-9 * angle,
                "angle {angle}: {r}"
            );
            let back = rotvec_to_quat(&(axis * angle));
            assert!((back.quaternion() - q.quaternion()).norm() < 1e-15);
        }
    }

    #[test]
    fn wrap_at_pi() {
        // Two poses whose yaw differs across ±π: the delta is the short way round.
        let a = Pose::new(
            Vector3::zeros(),
            UnitQuaternion::from_euler_angles(0.0, 0.0, PI - 0.01),
        );
        let b = Pose::new(
            Vector3::zeros(),
            UnitQuaternion::from_euler_angles(0.0, 0.0, -PI + 0.01),
        );
        let d = a.delta_to(&b);
        assert!(
            (d.ang - Vector3::new(0.0, 0.0, 0.02)).norm() < 1e-12,
            "{}",
            d.ang
        );
        let e = d.to_vector(RotationConvention::EulerXyz);
        assert!((e[5] - 0.02).abs() < 1e-12);
        assert!(a.apply_delta(&d).distance(&b) < 1e-12);
        // An exact half turn has angle π.
        let h = Pose::identity().delta_to(&Pose::new(
            Vector3::zeros(),
            UnitQuaternion::from_euler_angles(PI, 0.0, 0.0),
        ));
        assert!((h.ang.norm() - PI).abs() < 1e-12);
    }

    #[test]
    fn delta_is_in_base_frame() {
        // Rotating a tilted pose about base Z: the delta's rotation vector is base Z.
        let tilt = UnitQuaternion::from_euler_angles(0.7, 0.2, 0.0);
        let a = Pose::new(Vector3::new(0.5, 0.0, 0.2), tilt);
        let rz = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.05);
        let b = Pose::new(a.position, rz * tilt);
        let d = a.delta_to(&b);
        assert!((d.ang - Vector3::new(0.0, 0.0, 0.05)).norm() < 1e-12);
    }
}
