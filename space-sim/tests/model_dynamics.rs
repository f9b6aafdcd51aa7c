//! The nominal model's dynamics against independent computations: the mass
//! matrix against RNEA columns and the kinetic energy, gravity against the
//! gradient of the potential energy, Coriolis against the Lagrangian form,
//! and the FR3 against the published MJCF test vectors.

mod common;

use common::*;
use nalgebra::{SMatrix, SVector, Vector3};
use space_sim::model::{Fr3Nominal, GripperInertia, NominalModel, RobotModel, Ur5Nominal};

const CONFIGS: usize = 100;

fn fr3(gripper: GripperInertia) -> (RobotModel, Fr3Nominal) {
    let m = RobotModel::fr3().unwrap();
    let n = m.nominal(gripper).unwrap();
    (m, n)
}

fn ur5(gripper: GripperInertia) -> (RobotModel, Ur5Nominal) {
    let m = RobotModel::ur5().unwrap();
    let n = m.nominal(gripper).unwrap();
    (m, n)
}

/// Mass matrix: symmetric, positive definite, equal to the RNEA columns
/// `τ(q, 0, e_i) − g(q)` and to the kinetic energy. Returns the max error.
fn check_mass_matrix<const N: usize>(
    model: &RobotModel,
    nominal: &NominalModel<N>,
    seed: u64,
) -> f64 {
    max_over_configs(model, seed, CONFIGS, |q, rng| {
        let m = nominal.mass_matrix(q);
        assert!((m - m.transpose()).amax() < 1e-14, "not symmetric");
        assert!(m.cholesky().is_some(), "not positive definite at {q:?}");
        let g = nominal.gravity_torque(q);
        let zero = SVector::<f64, N>::zeros();
        let mut max_err = 0.0_f64;
        for i in 0..N {
            let mut e = zero;
            e[i] = 1.0;
            let col = nominal.inverse_dynamics(q, &zero, &e) - g;
            max_err = max_err.max((col - m.column(i)).amax());
        }
        let qd = random_vec::<N>(rng, 2.0);
        let ke = nominal.kinetic_energy(q, &qd);
        let quad = 0.5 * (qd.transpose() * m * qd)[0];
        max_err.max((ke - quad).abs())
    })
}

#[test]
fn mass_matrix_is_spd_and_matches_rnea() {
    for gripper in [GripperInertia::Included, GripperInertia::Excluded] {
        let (m7, n7) = fr3(gripper);
        let e7 = check_mass_matrix(&m7, &n7, 10);
        let (m6, n6) = ur5(gripper);
        let e6 = check_mass_matrix(&m6, &n6, 11);
        println!("M(q) vs RNEA columns and kinetic energy ({gripper:?}): FR3 max {e7:.3e}, UR5 max {e6:.3e}");
        assert!(e7 < 1e-10 && e6 < 1e-10);
    }
}

/// Max |g(q) − ∂V/∂q| by central differences.
fn gravity_fd_error<const N: usize>(
    model: &RobotModel,
    nominal: &NominalModel<N>,
    seed: u64,
) -> f64 {
    const EPS: f64 = 1e-6;
    max_over_configs(model, seed, CONFIGS, |q, _| {
        let grad = central_gradient(q, EPS, |q| nominal.potential_energy(q));
        (grad - nominal.gravity_torque(q)).amax()
    })
}

#[test]
fn gravity_is_the_gradient_of_potential_energy() {
    let (m7, n7) = fr3(GripperInertia::Included);
    let (m6, n6) = ur5(GripperInertia::Included);
    let e7 = gravity_fd_error(&m7, &n7, 20);
    let e6 = gravity_fd_error(&m6, &n6, 21);
    println!(
        "g(q) vs dV/dq (central differences, eps 1e-6): FR3 max {e7:.3e} N m, UR5 max {e6:.3e} N m"
    );
    assert!(e7 < 1e-6 && e6 < 1e-6);
}

/// Max |C(q, q̇) q̇ − (Ṁ q̇ − ½ ∂(q̇ᵀ M q̇)/∂q)| with Ṁ and the gradient by
/// central differences of M; also checks `q̇ᵀ (Ṁ − 2C) q̇ = 0`.
fn coriolis_fd_error<const N: usize>(
    model: &RobotModel,
    nominal: &NominalModel<N>,
    seed: u64,
) -> f64 {
    const EPS: f64 = 1e-6;
    max_over_configs(model, seed, CONFIGS, |q, rng| {
        let q = *q;
        let qd = random_vec::<N>(rng, 1.5);
        let c = nominal.coriolis(&q, &qd);
        let m_dot: SMatrix<f64, N, N> = (nominal.mass_matrix(&(q + qd * EPS))
            - nominal.mass_matrix(&(q - qd * EPS)))
            / (2.0 * EPS);
        let grad = central_gradient(&q, EPS, |q| {
            (qd.transpose() * nominal.mass_matrix(q) * qd)[0]
        });
        let lagrange = m_dot * qd - 0.5 * grad;
        // Skew symmetry of Ṁ − 2C along q̇.
        let skew = (qd.transpose() * (m_dot * qd - 2.0 * c))[0];
        (c - lagrange).amax().max(skew.abs())
    })
}

#[test]
fn coriolis_matches_the_lagrangian_form() {
    let (m7, n7) = fr3(GripperInertia::Included);
    let (m6, n6) = ur5(GripperInertia::Included);
    let e7 = coriolis_fd_error(&m7, &n7, 30);
    let e6 = coriolis_fd_error(&m6, &n6, 31);
    println!("C(q,qd)qd vs Mdot qd - 1/2 d(qd'Mqd)/dq (central differences): FR3 max {e7:.3e} N m, UR5 max {e6:.3e} N m");
    assert!(e7 < 1e-6 && e6 < 1e-6);
}

#[test]
fn inverse_dynamics_is_m_qdd_plus_c_plus_g() {
    let (m7, n7) = fr3(GripperInertia::Included);
    let mut rng = rng(40);
    for _ in 0..CONFIGS {
        let q = random_q::<7>(&m7, &mut rng);
        let qd = random_vec::<7>(&mut rng, 1.5);
        let qdd = random_vec::<7>(&mut rng, 3.0);
        let zero = SVector::<f64, 7>::zeros();
        let g_rnea = n7.inverse_dynamics(&q, &zero, &zero);
        assert!((g_rnea - n7.gravity_torque(&q)).amax() < 1e-11);
        let tau = n7.inverse_dynamics(&q, &qd, &qdd);
        let sum = n7.mass_matrix(&q) * qdd + n7.coriolis(&q, &qd) + n7.gravity_torque(&q);
        assert!((tau - sum).amax() < 1e-10);
    }
}

#[test]
fn fr3_matches_published_mjcf_vectors() {
    // robot-params.md: bare arm (no hand), rigid body only.
    let (_, n7) = fr3(GripperInertia::Excluded);
    let home = SVector::<f64, 7>::from(FR3_HOME);
    let g = n7.gravity_torque(&home);
    let g_ref = [0.0, -25.9997, 0.0, 19.0332, 0.831244, 1.663, 0.0];
    let m = n7.mass_matrix(&home);
    let m_ref = [
        1.23327,
        2.52205,
        1.20056,
        0.841336,
        0.0274192,
        0.0319378,
        0.000119426,
    ];
    let mut g_err = 0.0_f64;
    let mut m_err = 0.0_f64;
    for i in 0..7 {
        g_err = g_err.max((g[i] - g_ref[i]).abs());
        m_err = m_err.max(((m[(i, i)] - m_ref[i]) / m_ref[i]).abs());
    }
    println!(
        "FR3 at home vs MJCF: gravity max {g_err:.3e} N m, mass-matrix diagonal max {:.3e} %",
        m_err * 100.0
    );
    assert!(g_err < 1e-3, "{g:?}");
    assert!(m_err < 1e-4, "{:?}", m.diagonal());
    assert!((n7.total_mass() - 15.495).abs() < 1e-3);
}

#[test]
fn gripper_option_and_masses() {
    let (_, with) = fr3(GripperInertia::Included);
    let (_, without) = fr3(GripperInertia::Excluded);
    let gripper_mass = with.total_mass() - without.total_mass();
    assert!((gripper_mass - 0.76).abs() < 1e-9, "{gripper_mass}");
    assert!(with
        .gravity_torque(&SVector::zeros())
        .iter()
        .all(|v| v.is_finite()));
    let home = SVector::<f64, 7>::from(FR3_HOME);
    // The hand adds load on the shoulder at home.
    assert!(with.gravity_torque(&home)[1] < without.gravity_torque(&home)[1] - 1.0);
    let (_, u_with) = ur5(GripperInertia::Included);
    let (_, u_without) = ur5(GripperInertia::Excluded);
    assert!((u_without.total_mass() - 16.9939).abs() < 1e-9);
    assert!((u_with.total_mass() - u_without.total_mass() - 0.925).abs() < 1e-9);
    // Gravity can be redirected; zero gravity gives zero g(q).
    let mut tilted = with.clone();
    tilted.set_gravity(Vector3::zeros());
    assert_eq!(tilted.gravity_torque(&home), SVector::<f64, 7>::zeros());
    // Limits are exposed.
    assert_eq!(with.effort_limits()[0], 87.0);
    assert_eq!(with.velocity_limits()[6], 5.26);
    assert!(with.lower_limits()[3] < with.upper_limits()[3]);
}

#[test]
fn dof_mismatch_is_an_error() {
    let model = RobotModel::ur5().unwrap();
    let err = model.nominal::<7>(GripperInertia::Included).unwrap_err();
    assert!(
        matches!(
            err,
            space_sim::Error::DofMismatch {
                expected: 7,
                found: 6,
                ..
            }
        ),
        "{err}"
    );
}
