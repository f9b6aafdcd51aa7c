//! Helpers shared by the model tests: seeded random configurations,
//! central differences and frame-error metrics.
#![allow(dead_code, unreachable_pub)]

use nalgebra::{Isometry3, Matrix3, Matrix4, SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use space_sim::model::RobotModel;

/// A seeded generator.
pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// A configuration drawn uniformly within the joint limits (continuous
/// joints and limits wider than ±π drawn in [−π, π]).
pub fn random_q<const N: usize>(model: &RobotModel, rng: &mut ChaCha8Rng) -> SVector<f64, N> {
    SVector::<f64, N>::from_fn(|i, _| {
        let l = model.joints[i].limits;
        let lo = l.lower.max(-std::f64::consts::PI);
        let hi = l.upper.min(std::f64::consts::PI);
        rng.random_range(lo..hi)
    })
}

/// A vector with entries uniform in [−scale, scale].
pub fn random_vec<const N: usize>(rng: &mut ChaCha8Rng, scale: f64) -> SVector<f64, N> {
    SVector::<f64, N>::from_fn(|_, _| rng.random_range(-scale..scale))
}

/// The largest `err(q, rng)` over `configs` configurations `q` drawn by
/// [`random_q`] from a generator seeded with `seed` (`err` may draw more
/// from it).
pub fn max_over_configs<const N: usize>(
    model: &RobotModel,
    seed: u64,
    configs: usize,
    mut err: impl FnMut(&SVector<f64, N>, &mut ChaCha8Rng) -> f64,
) -> f64 {
    let mut rng = rng(seed);
    let mut max_err = 0.0_f64;
    for _ in 0..configs {
        let q = random_q::<N>(model, &mut rng);
        max_err = max_err.max(err(&q, &mut rng));
    }
    max_err
}

/// The central-difference gradient of `f` at `q`: entry `i` is
/// `(f(q + eps eᵢ) − f(q − eps eᵢ)) / (2 eps)`.
pub fn central_gradient<const N: usize>(
    q: &SVector<f64, N>,
    eps: f64,
    f: impl Fn(&SVector<f64, N>) -> f64,
) -> SVector<f64, N> {
    SVector::<f64, N>::from_fn(|i, _| {
        let mut qp = *q;
        let mut qm = *q;
        qp[i] += eps;
        qm[i] -= eps;
        (f(&qp) - f(&qm)) / (2.0 * eps)
    })
}

/// The vee of the skew part of `m`: for a rotation R = exp([θ k]×),
/// `sin θ · k`.
pub fn vee_skew(m: &Matrix3<f64>) -> Vector3<f64> {
    0.5 * Vector3::new(
        m[(2, 1)] - m[(1, 2)],
        m[(0, 2)] - m[(2, 0)],
        m[(1, 0)] - m[(0, 1)],
    )
}

/// The angle (rad) between two rotations, accurate near zero.
pub fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let e = a * b.transpose();
    let s = vee_skew(&e).norm();
    let c = 0.5 * (e.trace() - 1.0);
    s.atan2(c)
}

/// Rotation and translation parts of a homogeneous matrix.
pub fn split(t: &Matrix4<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        t.fixed_view::<3, 3>(0, 0).into_owned(),
        t.fixed_view::<3, 1>(0, 3).into_owned(),
    )
}

/// The rotation matrix and translation of an isometry.
pub fn iso_parts(t: &Isometry3<f64>) -> (Matrix3<f64>, Vector3<f64>) {
    (
        *t.rotation.to_rotation_matrix().matrix(),
        t.translation.vector,
    )
}

/// Homogeneous rotation about x.
pub fn rot_x(a: f64) -> Matrix4<f64> {
    let (s, c) = a.sin_cos();
    #[rustfmt::skip]
    let m = Matrix4::new(
        1.0, 0.0, 0.0, 0.0,
        0.0, c, -s, 0.0,
        0.0, s, c, 0.0,
        0.0, 0.0, 0.0, 1.0,
    );
    m
}

/// Homogeneous rotation about z.
pub fn rot_z(a: f64) -> Matrix4<f64> {
    let (s, c) = a.sin_cos();
    #[rustfmt::skip]
    let m = Matrix4::new(
        c, -s, 0.0, 0.0,
        s, c, 0.0, 0.0,
        0.0, 0.0, 1.0, 0.0,
        0.0, 0.0, 0.0, 1.0,
    );
    m
}

/// Homogeneous translation.
pub fn trans(x: f64, y: f64, z: f64) -> Matrix4<f64> {
    let mut m = Matrix4::identity();
    m[(0, 3)] = x;
    m[(1, 3)] = y;
    m[(2, 3)] = z;
    m
}

/// The FR3 "home" of robot-params.md's test vectors, digits as published.
#[allow(clippy::approx_constant)]
pub const FR3_HOME: [f64; 7] = [0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853];
