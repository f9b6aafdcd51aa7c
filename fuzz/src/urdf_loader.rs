//! The `urdf_loader` harness: bytes → UTF-8 (lossy) → [`RobotModel::from_urdf_str`]
//! with the FR3's, the UR5's or a generic chain spec (`base` → `l2` → `tcp`),
//! by the flange link the text names → for a model that loads, the nominal
//! model of its joint count and its kinematics and dynamics at two
//! configurations.
//!
//! Shared, by `#[path]`, between the fuzz target
//! (`fuzz/fuzz_targets/urdf_loader.rs`) and the stable regression test
//! (`space-sim/tests/fuzz_regressions.rs`), so both check the same things:
//!
//! - nothing panics: the loader returns a model or an error;
//! - an error names the input;
//! - a loaded model has at least one joint, consistent limits, and its
//!   nominal model (the one with the model's joint count) builds, while one
//!   with another joint count is refused;
//! - the nominal model's poses, Jacobians, mass matrix and gravity torque at
//!   the limits' midpoint (0 for unlimited joints) are finite.

use nalgebra::SVector;
use space_sim::model::{ChainSpec, GripperInertia, NominalModel, RobotModel};

/// The name the input is loaded under; every error must name it.
const NAME: &str = "fuzz-input.urdf";

/// Runs one input; returns whether a model loaded.
pub(crate) fn run(data: &[u8]) -> bool {
    let text = String::from_utf8_lossy(data);
    // One load per input (parsing dominates): the chain of the robot whose
    // flange the text names.
    let spec = if text.contains("fr3_link8") {
        ChainSpec::fr3()
    } else if text.contains("tool0") {
        ChainSpec::ur5()
    } else {
        ChainSpec::new("base", "l2", "tcp")
    };
    match RobotModel::from_urdf_str(&text, NAME, &spec) {
        Ok(model) => {
            check_model(&model);
            true
        }
        Err(e) => {
            let msg = e.to_string();
            assert!(msg.contains(NAME), "error does not name the input: {msg}");
            false
        }
    }
}

fn check_model(model: &RobotModel) {
    assert!(model.dof() >= 1);
    for j in &model.joints {
        let l = &j.limits;
        assert!(l.lower < l.upper, "joint {}: limits {l:?}", j.name);
        assert!(
            l.velocity > 0.0 && l.effort > 0.0,
            "joint {}: {l:?}",
            j.name
        );
    }
    for i in 0..model.gripper_joints.len() {
        let _ = model.gripper_reference_position(i);
        let _ = model.gripper_joint_pose_in_body(i);
        let _ = model.gripper_inertial(i);
    }
    for body in 0..=model.dof() {
        let _ = model.body_inertial(body, GripperInertia::Included);
        let _ = model.body_link(body);
    }
    for l in &model.links {
        assert!(model.link(&l.name).is_some());
        let _ = model.frame(&l.name);
    }
    match model.dof() {
        1 => nominal::<1>(model),
        2 => nominal::<2>(model),
        3 => nominal::<3>(model),
        4 => nominal::<4>(model),
        5 => nominal::<5>(model),
        6 => nominal::<6>(model),
        7 => nominal::<7>(model),
        8 => nominal::<8>(model),
        _ => {}
    }
    if model.dof() != 3 {
        assert!(model.nominal::<3>(GripperInertia::Included).is_err());
    }
}

fn nominal<const N: usize>(model: &RobotModel) {
    for gripper in [GripperInertia::Included, GripperInertia::Excluded] {
        let n: NominalModel<N> = match model.nominal::<N>(gripper) {
            Ok(n) => n,
            Err(e) => panic!("nominal model of a loaded {N}-joint model: {e}"),
        };
        let (lo, hi) = (n.lower_limits(), n.upper_limits());
        let mid = SVector::<f64, N>::from_fn(|i, _| {
            if lo[i].is_finite() && hi[i].is_finite() {
                0.5 * (lo[i] + hi[i])
            } else {
                0.0
            }
        });
        let qd = SVector::<f64, N>::repeat(0.1);
        for q in [SVector::<f64, N>::zeros(), mid] {
            let tcp = n.tcp_pose(&q);
            let finite = |v: &[f64]| v.iter().all(|x| x.is_finite());
            assert!(finite(tcp.position.as_slice()), "TCP position {tcp:?}");
            assert!(finite(n.flange_pose(&q).position.as_slice()));
            assert!(finite(n.tcp_jacobian(&q).as_slice()), "TCP Jacobian");
            assert!(finite(n.mass_matrix(&q).as_slice()), "mass matrix");
            assert!(finite(n.gravity_torque(&q).as_slice()), "gravity torque");
            let _ = n.coriolis(&q, &qd);
            let _ = n.kinetic_energy(&q, &qd);
            let _ = n.potential_energy(&q);
            let _ = n.link_poses(&q);
        }
        let _ = n.total_mass();
    }
}
