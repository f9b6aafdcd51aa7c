//! Unit tests of the differential-IK QP: optimality against closed forms, bounds,
//! fallbacks, errors, determinism and a random stress test.

use super::*;
use crate::Error;
use nalgebra::{DMatrix, DVector, SMatrix, Vector6};

/// SplitMix64: tiny deterministic generator (no dev-dependency needed).
struct Rng(u64);
impl Rng {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [-1, 1).
    fn sym(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// Random Jacobian with arm-like scales (linear rows ~0.5 m, angular rows ~1) and
/// smallest singular value ≥ 0.15.
fn random_jacobian(rng: &mut Rng, n: usize) -> DMatrix<f64> {
    loop {
        let j = DMatrix::from_fn(6, n, |r, _| if r < 3 { 0.5 } else { 1.0 } * rng.sym());
        let sv = j.clone().svd(false, false).singular_values;
        if sv.min() >= 0.15 {
            return j;
        }
    }
}

fn ur5_like_limits(n: usize) -> DiffIkLimits {
    let two_pi = 2.0 * std::f64::consts::PI;
    DiffIkLimits::new(
        vec![-two_pi; n],
        vec![two_pi; n],
        vec![std::f64::consts::PI; n],
    )
    .unwrap()
}

fn wdiag(p: &DiffIkParams) -> DMatrix<f64> {
    let (a, b) = (p.position_weight, p.orientation_weight);
    DMatrix::from_diagonal(&DVector::from_vec(vec![a, a, a, b, b, b]))
}

fn dls_closed_form(j: &DMatrix<f64>, dx: &DVector<f64>, p: &DiffIkParams) -> DVector<f64> {
    let w = wdiag(p);
    let w2 = &w * &w;
    let n = j.ncols();
    let h = j.transpose() * &w2 * j + DMatrix::identity(n, n) * p.damping;
    h.cholesky().unwrap().solve(&(j.transpose() * &w2 * dx))
}

fn max_abs_diff(a: &[f64], b: &[f64]) -> f64 {
    a.iter()
        .zip(b)
        .fold(0.0, |m, (x, y)| f64::max(m, (x - y).abs()))
}

fn small_dx(rng: &mut Rng) -> DVector<f64> {
    // ~1 mm / ~2 mrad per tick: inside the velocity box for these Jacobians.
    DVector::from_fn(6, |r, _| if r < 3 { 1e-3 } else { 2e-3 } * rng.sym())
}

#[test]
fn diffik_unconstrained_matches_dls_closed_form() {
    let mut rng = Rng(1);
    let mut worst = [0.0_f64; 3];
    for &n in &[6usize, 7] {
        for _ in 0..20 {
            let j = random_jacobian(&mut rng, n);
            let dx = small_dx(&mut rng);
            let q = vec![0.1; n];
            let limits = ur5_like_limits(n);
            let p = DiffIkParams::default();
            let expect = dls_closed_form(&j, &dx, &p);
            assert!(expect
                .iter()
                .all(|v| v.abs() < std::f64::consts::PI * 0.008));
            let configs = [
                (true, true, DiffIkMethod::Unconstrained),
                (false, true, DiffIkMethod::QpPolished),
                (false, false, DiffIkMethod::Qp),
            ];
            for (k, (shortcut, polish, method)) in configs.into_iter().enumerate() {
                let params = DiffIkParams {
                    shortcut_unconstrained: shortcut,
                    polish,
                    ..p.clone()
                };
                let mut qp = DiffIkQp::new(n, params).unwrap();
                let sol = qp.solve(&j, &dx, &q, &limits).unwrap();
                assert_eq!(sol.status, DiffIkStatus::Solved);
                assert_eq!(sol.method, method);
                let err = max_abs_diff(sol.dq(), expect.as_slice());
                worst[k] = worst[k].max(err);
                assert!(err < 1e-6, "n={n} method={method:?} err={err:e}");
            }
        }
    }
    eprintln!(
        "max |dq - dq_dls| [rad]: shortcut {:.2e}, clarabel+polish {:.2e}, clarabel raw {:.2e}",
        worst[0], worst[1], worst[2]
    );
}

#[test]
fn diffik_redundant_7dof_reaches_dx() {
    let mut rng = Rng(2);
    let limits = ur5_like_limits(7);
    let mut worst = [0.0_f64; 2];
    for _ in 0..20 {
        let j = random_jacobian(&mut rng, 7);
        let dx = small_dx(&mut rng);
        for (k, damping) in [1e-9, 1e-4].into_iter().enumerate() {
            let params = DiffIkParams {
                damping,
                shortcut_unconstrained: false,
                ..DiffIkParams::default()
            };
            let mut qp = DiffIkQp::new(7, params).unwrap();
            let sol = qp.solve(&j, &dx, &[0.0; 7], &limits).unwrap();
            let dq = DVector::from_column_slice(sol.dq());
            let rel = (&j * dq - &dx).norm() / dx.norm();
            worst[k] = worst[k].max(rel);
        }
    }
    eprintln!(
        "7-DoF |J dq - dx| / |dx|: damping 1e-9 -> {:.2e}, damping 1e-4 -> {:.2e}",
        worst[0], worst[1]
    );
    assert!(worst[0] < 1e-6, "{worst:?}");
    assert!(worst[1] < 1e-2, "{worst:?}");
}

#[test]
fn diffik_joint_limit_bound_is_respected() {
    let mut rng = Rng(3);
    // Generous speed limits (20 rad/s -> 0.16 rad/tick) so that only the position
    // limit binds.
    let two_pi = 2.0 * std::f64::consts::PI;
    let limits = DiffIkLimits::new(vec![-two_pi; 7], vec![two_pi; 7], vec![20.0; 7]).unwrap();
    let params = DiffIkParams::default();
    let margin = params.limit_margin;
    let mut qp = DiffIkQp::new(7, params.clone()).unwrap();
    let (mut worst_rel, mut worst_diff) = (0.0_f64, 0.0_f64);
    for trial in 0..21 {
        let k = trial % 7;
        // A Jacobian whose other six columns are still well conditioned.
        let j = loop {
            let j = random_jacobian(&mut rng, 7);
            if j.clone()
                .remove_column(k)
                .svd(false, false)
                .singular_values
                .min()
                > 0.1
            {
                break j;
            }
        };
        // A motion that needs joint k to move up by 0.01 rad, the others a little.
        let mut u0 = DVector::from_fn(7, |_, _| 0.002 * rng.sym());
        u0[k] = 0.01;
        let dx = &j * &u0;
        let mut q = vec![0.3; 7];
        q[k] = limits.q_max[k] - margin; // exactly on the margined limit
        let free = dls_closed_form(&j, &dx, &params);
        assert!(
            free[k] > 0.0,
            "test setup: the free step would cross the limit"
        );
        let sol = qp.solve(&j, &dx, &q, &limits).unwrap();
        assert_eq!(sol.status, DiffIkStatus::Solved);
        assert_eq!(sol.method, DiffIkMethod::QpPolished);
        assert!(q[k] + sol.dq()[k] <= limits.q_max[k] - margin);
        assert_eq!(sol.dq()[k], 0.0);
        assert!(sol.active_bounds >= 1);
        // The other six joints take up the motion: they equal the DLS step of the
        // 6-column Jacobian without joint k.
        let others = dls_closed_form(&j.clone().remove_column(k), &dx, &params);
        let mut dq_o = sol.dq().to_vec();
        dq_o.remove(k);
        worst_diff = worst_diff.max(max_abs_diff(&dq_o, others.as_slice()));
        assert!(kkt_violation(&j, &dx, &q, &limits, &params, sol.dq()) < 1e-9);
        let dq = DVector::from_column_slice(sol.dq());
        worst_rel = worst_rel.max((&j * dq - &dx).norm() / dx.norm());
    }
    eprintln!(
        "joint pinned at its limit, 7-DoF: worst |J dq - dx|/|dx| = {worst_rel:.2e}, \
         max |dq_others - dls(J without k)| = {worst_diff:.2e} rad"
    );
    assert!(worst_rel < 1e-2);
    assert!(worst_diff < 1e-9);
}

#[test]
fn diffik_joint_beyond_limit_moves_back() {
    let mut rng = Rng(4);
    let limits = ur5_like_limits(6);
    let params = DiffIkParams::default();
    let v = std::f64::consts::PI * params.dt;
    let top = limits.q_max[1] - params.limit_margin;
    let mut qp = DiffIkQp::new(6, params).unwrap();
    let j = random_jacobian(&mut rng, 6);
    let dx = DVector::from_fn(6, |_, _| 0.003 * rng.sym());
    // Slightly beyond (within one tick): still a QP, joint must come back into range.
    let mut q = vec![0.0; 6];
    q[1] = top + 0.5 * v;
    let sol = qp.solve(&j, &dx, &q, &limits).unwrap();
    assert_eq!(sol.status, DiffIkStatus::Solved);
    assert!(q[1] + sol.dq()[1] <= top);
    // Far beyond: empty box, fallback, joint heads back at full speed.
    q[1] = top + 5.0 * v;
    let sol = qp.solve(&j, &dx, &q, &limits).unwrap();
    assert_eq!(sol.status, DiffIkStatus::Infeasible);
    assert!(sol.status.is_fallback());
    assert_eq!(sol.method, DiffIkMethod::ClippedDls);
    assert_eq!(sol.dq()[1], -v);
    assert!(sol.dq().iter().all(|d| d.is_finite() && d.abs() <= v));
}

/// Independent KKT check of the box QP (nalgebra normal equations, box from the
/// limits): free joints strictly inside with zero gradient, bound joints with the
/// gradient pointing outward. Returns the largest violation, scaled.
fn kkt_violation(
    j: &DMatrix<f64>,
    dx: &DVector<f64>,
    q: &[f64],
    limits: &DiffIkLimits,
    p: &DiffIkParams,
    dq: &[f64],
) -> f64 {
    let n = j.ncols();
    let w = wdiag(p);
    let w2 = &w * &w;
    let h = j.transpose() * &w2 * j + DMatrix::identity(n, n) * p.damping;
    let g = j.transpose() * &w2 * dx;
    let grad = &h * DVector::from_column_slice(dq) - &g;
    let scale = g.amax() + 1e-300;
    let mut worst = 0.0_f64;
    for i in 0..n {
        let v = limits.qd_max[i] * p.dt;
        let lo = (limits.q_min[i] + p.limit_margin - q[i]).max(-v);
        let hi = (limits.q_max[i] - p.limit_margin - q[i]).min(v);
        worst = worst.max((lo - dq[i]).max(dq[i] - hi).max(0.0) / v);
        let at_lo = dq[i] - lo <= 1e-12;
        let at_hi = hi - dq[i] <= 1e-12;
        let g_i = grad[i] / scale;
        worst = worst.max(match (at_lo, at_hi) {
            (true, _) => (-g_i).max(0.0),
            (_, true) => g_i.max(0.0),
            _ => g_i.abs(),
        });
    }
    worst
}

#[test]
fn diffik_velocity_bound_scales_motion() {
    let mut rng = Rng(5);
    let limits = ur5_like_limits(6);
    let params = DiffIkParams::default();
    let v = std::f64::consts::PI * params.dt;
    let mut qp = DiffIkQp::new(6, params.clone()).unwrap();
    let raw_params = DiffIkParams {
        polish: false,
        ..params.clone()
    };
    let mut qp_raw = DiffIkQp::new(6, raw_params).unwrap();
    let dir_params = DiffIkParams {
        preserve_direction: true,
        ..params.clone()
    };
    let mut qp_dir = DiffIkQp::new(6, dir_params).unwrap();
    let w = wdiag(&params);
    let cosine = |a: &DVector<f64>, b: &DVector<f64>| {
        (&w * a).dot(&(&w * b)) / ((&w * a).norm() * (&w * b).norm())
    };
    let (mut worst_cos, mut worst_kkt, mut worst_raw, mut worst_dir_cos) =
        (1.0_f64, 0.0_f64, 0.0_f64, 1.0_f64);
    let (mut sum_res, mut sum_res_dir) = (0.0, 0.0);
    for _ in 0..20 {
        let j = random_jacobian(&mut rng, 6);
        // 5 cm / 0.2 rad in one tick: far beyond what 25 mrad per joint can do.
        let dx = DVector::from_fn(6, |r, _| if r < 3 { 0.05 } else { 0.2 } * rng.sym());
        let q = [0.0; 6];
        let sol = qp.solve(&j, &dx, &q, &limits).unwrap();
        assert_eq!(sol.status, DiffIkStatus::Solved);
        assert_eq!(sol.method, DiffIkMethod::QpPolished);
        assert!(sol.dq().iter().all(|d| d.abs() <= v));
        assert!(sol.active_bounds >= 1);
        worst_kkt = worst_kkt.max(kkt_violation(&j, &dx, &q, &limits, &params, sol.dq()));
        let raw = qp_raw.solve(&j, &dx, &q, &limits).unwrap();
        assert_eq!(raw.method, DiffIkMethod::Qp);
        worst_raw = worst_raw.max(max_abs_diff(sol.dq(), raw.dq()));
        let dq = DVector::from_column_slice(sol.dq());
        let moved = &j * &dq;
        worst_cos = worst_cos.min(cosine(&moved, &dx));
        // The QP is at least as good as the direction-preserving uniform scaling of
        // the DLS step (which is feasible here)...
        let free = dls_closed_form(&j, &dx, &params);
        let s = free.iter().fold(1.0_f64, |m, d| m.min(v / d.abs()));
        let res_scaled = (&w * (&j * (&free * s) - &dx)).norm();
        assert!(sol.residual <= res_scaled + 1e-12);
        assert!(moved.norm() < (&j * &free).norm());
        // ...which is what `preserve_direction` returns.
        let dir = qp_dir.solve(&j, &dx, &q, &limits).unwrap();
        assert_eq!(dir.status, DiffIkStatus::Solved);
        assert!(max_abs_diff(dir.dq(), (&free * s).as_slice()) < 1e-15);
        let moved_dir = &j * DVector::from_column_slice(dir.dq());
        worst_dir_cos = worst_dir_cos.min(cosine(&moved_dir, &dx));
        sum_res += sol.residual / (&w * &dx).norm();
        sum_res_dir += dir.residual / (&w * &dx).norm();
    }
    eprintln!(
        "velocity-bound case (20 random, dx 10x over): QP worst cos(W J dq, W dx) = \
         {worst_cos:.3}, mean rel. residual {:.3}; preserve_direction worst cos = \
         {worst_dir_cos:.12}, mean rel. residual {:.3}; KKT violation {worst_kkt:.1e}; \
         |polished - clarabel raw| <= {worst_raw:.1e} rad",
        sum_res / 20.0,
        sum_res_dir / 20.0
    );
    assert!(worst_cos > 0.5);
    // Parallel up to the damping bias of the DLS step itself.
    assert!(worst_dir_cos > 1.0 - 1e-5);
    assert!(worst_kkt < 1e-9);
    assert!(worst_raw < 1e-6);
}

#[test]
fn diffik_singular_jacobian_gives_bounded_step() {
    let mut rng = Rng(6);
    let big = DiffIkLimits::new(
        vec![f64::NEG_INFINITY; 6],
        vec![f64::INFINITY; 6],
        vec![1e3; 6],
    )
    .unwrap();
    let params = DiffIkParams::default();
    let bound_factor = 1.0 / (2.0 * params.damping.sqrt());
    let mut qp = DiffIkQp::new(6, params).unwrap();
    for &s6 in &[0.0, 1e-9, 1e-4] {
        let base = random_jacobian(&mut rng, 6);
        let svd = base.svd(true, true);
        let mut s = svd.singular_values.clone();
        s[5] = s6;
        let j = svd.u.unwrap() * DMatrix::from_diagonal(&s) * svd.v_t.unwrap();
        let dx = DVector::from_fn(6, |_, _| 0.01 * rng.sym());
        let sol = qp.solve(&j, &dx, &[0.0; 6], &big).unwrap();
        assert_eq!(sol.status, DiffIkStatus::Solved);
        let norm = sol.dq().iter().map(|d| d * d).sum::<f64>().sqrt();
        // DLS bound |dq| <= |W dx| / (2 sqrt(λ)).
        assert!(
            norm.is_finite() && norm <= dx.norm() * bound_factor,
            "{norm}"
        );
        eprintln!(
            "rank-deficient J (s6 = {s6:e}): |dq| = {norm:.3e} rad, bound {:.3e}",
            dx.norm() * bound_factor
        );
        // And with the real velocity box it is clipped further.
        let sol = qp.solve(&j, &dx, &[0.0; 6], &ur5_like_limits(6)).unwrap();
        assert!(sol
            .dq()
            .iter()
            .all(|d| d.is_finite() && d.abs() <= std::f64::consts::PI * 0.008));
    }
}

#[test]
fn diffik_non_finite_input_is_error() {
    let mut rng = Rng(7);
    let limits = ur5_like_limits(6);
    let mut qp = DiffIkQp::new(6, DiffIkParams::default()).unwrap();
    let j = random_jacobian(&mut rng, 6);
    let dx = small_dx(&mut rng);
    let q = [0.0; 6];
    let mut bad_j = j.clone();
    bad_j[(2, 3)] = f64::NAN;
    assert!(matches!(
        qp.solve(&bad_j, &dx, &q, &limits),
        Err(Error::NonFinite {
            what: "jacobian",
            index
        }) if index == 3 * 6 + 2
    ));
    let mut bad_dx = dx.clone();
    bad_dx[4] = f64::INFINITY;
    assert!(matches!(
        qp.solve(&j, &bad_dx, &q, &limits),
        Err(Error::NonFinite {
            what: "dx",
            index: 4
        })
    ));
    let mut bad_q = q;
    bad_q[0] = f64::NAN;
    assert!(matches!(
        qp.solve(&j, &dx, &bad_q, &limits),
        Err(Error::NonFinite {
            what: "q",
            index: 0
        })
    ));
    let mut bad_limits = limits.clone();
    bad_limits.q_max[5] = f64::NAN;
    assert!(matches!(
        qp.solve(&j, &dx, &q, &bad_limits),
        Err(Error::InvalidJointLimits { joint: 5, .. })
    ));
    bad_limits = limits.clone();
    bad_limits.qd_max[2] = f64::NAN;
    assert!(matches!(
        qp.solve(&j, &dx, &q, &bad_limits),
        Err(Error::InvalidJointLimits { joint: 2, .. })
    ));
    let huge = DMatrix::from_element(6, 6, 1e200);
    assert!(matches!(
        qp.solve(&huge, &dx, &q, &limits),
        Err(Error::Overflow {
            what: "normal equations"
        })
    ));
    // The solver is still usable afterwards.
    assert_eq!(
        qp.solve(&j, &dx, &q, &limits).unwrap().status,
        DiffIkStatus::Solved
    );
}

#[test]
fn diffik_shape_and_param_errors() {
    assert!(matches!(
        DiffIkQp::new(0, DiffIkParams::default()),
        Err(Error::InvalidJointCount { count: 0 })
    ));
    assert!(matches!(
        DiffIkQp::new(8, DiffIkParams::default()),
        Err(Error::InvalidJointCount { count: 8 })
    ));
    let bad = DiffIkParams {
        damping: 0.0,
        ..DiffIkParams::default()
    };
    assert!(matches!(
        bad.check(),
        Err(Error::InvalidDiffIkParameter {
            field: "damping",
            ..
        })
    ));
    let bad = DiffIkParams {
        dt: f64::NAN,
        ..DiffIkParams::default()
    };
    assert!(matches!(
        DiffIkQp::new(6, bad),
        Err(Error::InvalidDiffIkParameter { field: "dt", .. })
    ));
    let bad = DiffIkParams {
        limit_margin: -1.0,
        ..DiffIkParams::default()
    };
    assert!(bad.check().is_err());
    let bad = DiffIkParams {
        tol_feas: 0.0,
        ..DiffIkParams::default()
    };
    assert!(bad.check().is_err());
    let bad = DiffIkParams {
        max_iter: 0,
        ..DiffIkParams::default()
    };
    assert!(bad.check().is_err());
    assert!(DiffIkParams::default().check().is_ok());
    assert!(DiffIkLimits::new(vec![0.0; 6], vec![1.0; 5], vec![1.0; 6]).is_err());
    assert!(DiffIkLimits::new(vec![1.0; 6], vec![0.0; 6], vec![1.0; 6]).is_err());
    assert!(DiffIkLimits::new(vec![0.0; 6], vec![1.0; 6], vec![0.0; 6]).is_err());
    // A margin wider than half the range is rejected at solve time.
    let narrow = DiffIkLimits::new(vec![0.0; 6], vec![0.015; 6], vec![1.0; 6]).unwrap();
    let mut qp = DiffIkQp::new(6, DiffIkParams::default()).unwrap();
    let j = DMatrix::<f64>::identity(6, 6);
    let dx = DVector::<f64>::zeros(6);
    assert!(matches!(
        qp.solve(&j, &dx, &[0.0; 6], &narrow),
        Err(Error::InvalidJointLimits { .. })
    ));
    let limits = ur5_like_limits(6);
    assert!(matches!(
        qp.solve(&DMatrix::<f64>::zeros(6, 7), &dx, &[0.0; 6], &limits),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        qp.solve(&DMatrix::<f64>::zeros(5, 6), &dx, &[0.0; 6], &limits),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        qp.solve(&j, &DVector::<f64>::zeros(5), &[0.0; 6], &limits),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        qp.solve(&j, &dx, &[0.0; 7], &limits),
        Err(Error::DimensionMismatch { .. })
    ));
    assert!(matches!(
        qp.solve(&j, &dx, &[0.0; 6], &ur5_like_limits(7)),
        Err(Error::DimensionMismatch { .. })
    ));
}

#[test]
fn diffik_solver_failure_falls_back() {
    let mut rng = Rng(8);
    let params = DiffIkParams {
        max_iter: 1,
        polish: false,
        shortcut_unconstrained: false,
        ..DiffIkParams::default()
    };
    let mut qp = DiffIkQp::new(6, params).unwrap();
    let j = random_jacobian(&mut rng, 6);
    let dx = DVector::from_fn(6, |_, _| 0.3 * rng.sym());
    let sol = qp.solve(&j, &dx, &[0.0; 6], &ur5_like_limits(6)).unwrap();
    assert_eq!(sol.status, DiffIkStatus::SolverFailed);
    assert_eq!(sol.method, DiffIkMethod::ClippedDls);
    assert!(sol
        .dq()
        .iter()
        .all(|d| d.is_finite() && d.abs() <= std::f64::consts::PI * 0.008));
}

#[test]
fn diffik_is_deterministic() {
    let mut rng = Rng(9);
    let limits = ur5_like_limits(7);
    let j = random_jacobian(&mut rng, 7);
    let dx = DVector::from_fn(6, |_, _| 0.03 * rng.sym()); // velocity bounds active
    let q = [0.1, -0.2, 0.3, -0.4, 0.5, -0.6, 0.7];
    let other_j = random_jacobian(&mut rng, 7);
    for polish in [true, false] {
        let params = DiffIkParams {
            polish,
            ..DiffIkParams::default()
        };
        let mut qp = DiffIkQp::new(7, params.clone()).unwrap();
        let first = qp.solve(&j, &dx, &q, &limits).unwrap();
        assert!(first.iterations > 0);
        let _ = qp
            .solve(&other_j, &(&dx * -0.5), &[0.0; 7], &limits)
            .unwrap();
        let again = qp.solve(&j, &dx, &q, &limits).unwrap();
        let fresh = DiffIkQp::new(7, params)
            .unwrap()
            .solve(&j, &dx, &q, &limits)
            .unwrap();
        let bits = |s: &DiffIkSolution| s.dq().iter().map(|v| v.to_bits()).collect::<Vec<_>>();
        assert_eq!(bits(&first), bits(&again));
        assert_eq!(bits(&first), bits(&fresh));
        assert_eq!(first, again);
    }
}

#[test]
fn diffik_random_stress_is_finite_feasible_and_optimal() {
    let mut rng = Rng(11);
    let mut counts = [0usize; 4]; // Unconstrained, QpPolished, Qp, ClippedDls
    let mut worst_kkt = 0.0_f64;
    let mut max_iters = 0;
    for case in 0..1500 {
        let n = 1 + case % MAX_JOINTS;
        let params = DiffIkParams {
            position_weight: 10f64.powf(rng.sym()),
            orientation_weight: 10f64.powf(rng.sym()),
            damping: 10f64.powf(-6.0 + 2.0 * rng.sym()),
            shortcut_unconstrained: rng.sym() > -0.5,
            ..DiffIkParams::default()
        };
        let mut qp = DiffIkQp::new(n, params.clone()).unwrap();
        // Jacobian with random column scales, some (near-)singular.
        let mut j = DMatrix::from_fn(6, n, |r, _| if r < 3 { 0.5 } else { 1.0 } * rng.sym());
        for c in 0..n {
            let t = rng.sym();
            if t > 0.8 {
                j.column_mut(c).fill(0.0);
            } else if t > 0.6 {
                j.column_mut(c).scale_mut(1e-8);
            }
        }
        let lim = 0.5 + 3.0 * (rng.sym() + 1.0);
        let limits = DiffIkLimits::new(
            vec![-lim; n],
            vec![lim; n],
            (0..n).map(|_| 0.5 + 2.0 * (rng.sym() + 1.0)).collect(),
        )
        .unwrap();
        // Joints anywhere in [-lim - 0.1, lim + 0.1]: some at, near or beyond limits.
        let q: Vec<f64> = (0..n).map(|_| (lim + 0.1) * rng.sym()).collect();
        let mag = 10f64.powf(-6.0 + 6.0 * (rng.sym() + 1.0) / 2.0);
        let dx = DVector::from_fn(6, |_, _| mag * rng.sym());
        let sol = qp.solve(&j, &dx, &q, &limits).unwrap();
        max_iters = max_iters.max(sol.iterations);
        counts[match sol.method {
            DiffIkMethod::Unconstrained => 0,
            DiffIkMethod::QpPolished => 1,
            DiffIkMethod::Qp => 2,
            DiffIkMethod::ClippedDls => 3,
        }] += 1;
        let mut box_empty = false;
        for i in 0..n {
            let d = sol.dq()[i];
            let v = limits.qd_max[i] * params.dt;
            assert!(d.is_finite() && d.abs() <= v, "case {case}: {sol:?}");
            let lo = limits.q_min[i] + params.limit_margin - q[i];
            let hi = limits.q_max[i] - params.limit_margin - q[i];
            if lo.max(-v) <= hi.min(v) {
                assert!(d >= lo.max(-v) && d <= hi.min(v), "case {case}: {sol:?}");
            } else {
                box_empty = true;
                // Out of range: the joint heads back toward its range.
                assert!(if lo > 0.0 { d > 0.0 } else { d < 0.0 });
            }
        }
        assert_eq!(box_empty, sol.status == DiffIkStatus::Infeasible);
        assert!(sol.residual.is_finite());
        if matches!(
            sol.method,
            DiffIkMethod::Unconstrained | DiffIkMethod::QpPolished
        ) {
            let kkt = kkt_violation(&j, &dx, &q, &limits, &params, sol.dq());
            worst_kkt = worst_kkt.max(kkt);
            assert!(kkt < 1e-8, "case {case}: kkt {kkt:e} {sol:?}");
        }
    }
    eprintln!(
        "stress (1500 random cases, n = 1..7): [shortcut, polished, qp, fallback] = \
         {counts:?}, worst KKT violation {worst_kkt:.1e}, max clarabel iterations \
         {max_iters}"
    );
    assert_eq!(counts[2], 0, "polish should verify every converged QP here");
}

#[test]
fn diffik_accepts_static_matrices_and_is_send() {
    fn assert_send<T: Send>() {}
    assert_send::<DiffIkQp>();
    let mut rng = Rng(10);
    let jd = random_jacobian(&mut rng, 6);
    let js = SMatrix::<f64, 6, 6>::from_iterator(jd.iter().copied());
    let dx = Vector6::new(1e-3, -1e-3, 5e-4, 0.0, 1e-3, 0.0);
    let dxd = DVector::from_column_slice(dx.as_slice());
    let limits = ur5_like_limits(6);
    let mut qp = DiffIkQp::new(6, DiffIkParams::default()).unwrap();
    let a = qp.solve(&js, &dx, &[0.0; 6], &limits).unwrap();
    let b = qp.solve(&jd, &dxd, &[0.0; 6], &limits).unwrap();
    assert_eq!(a, b);
    let c = qp
        .solve(&jd.columns(0, 6), &dx, &[0.0; 6], &limits)
        .unwrap();
    assert_eq!(a, c);
}
