//! The rapier true plant against the nominal model and against itself:
//! rest, gravity compensation, joint-space dynamics (q̈ for a known τ),
//! forward kinematics, payload sag, determinism, divergence handling,
//! joint limits, friction and contacts. Every scenario runs on the FR3
//! (N = 7) and the UR5 (N = 6).
//!
//! Measured numbers are printed (`cargo test -- --nocapture`).

use nalgebra::{SVector, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use space_sim::model::{GripperInertia, NominalModel, RobotModel};
use space_sim::plant::{JointPlant, Payload};
use space_sim::rapier::{BoxObject, RapierPlant, RapierPlantConfig};
use space_sim::{Error, HardwareUnit};

use std::f64::consts::{FRAC_PI_2, FRAC_PI_4};

/// One arm: its model, its nominal model (gripper included) and a home pose
/// well above the table.
struct Arm<const N: usize> {
    model: RobotModel,
    nominal: NominalModel<N>,
    home: SVector<f64, N>,
}

fn fr3() -> Arm<7> {
    let model = RobotModel::fr3().unwrap();
    let nominal = model.nominal(GripperInertia::Included).unwrap();
    let home = SVector::from([
        0.0,
        -FRAC_PI_4,
        0.0,
        -3.0 * FRAC_PI_4,
        0.0,
        FRAC_PI_2,
        FRAC_PI_4,
    ]);
    Arm {
        model,
        nominal,
        home,
    }
}

fn ur5() -> Arm<6> {
    let model = RobotModel::ur5().unwrap();
    let nominal = model.nominal(GripperInertia::Included).unwrap();
    let home = SVector::from([0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0]);
    Arm {
        model,
        nominal,
        home,
    }
}

/// Runs `scenario` on both arms, one test each.
macro_rules! on_both_arms {
    ($($scenario:ident),* $(,)?) => {
        $(
            mod $scenario {
                #[test]
                fn fr3() {
                    super::$scenario(&super::fr3());
                }
                #[test]
                fn ur5() {
                    super::$scenario(&super::ur5());
                }
            }
        )*
    };
}

on_both_arms!(
    rest_without_gravity,
    gravity_compensation_holds,
    joint_space_dynamics_match_nominal,
    payload_makes_the_arm_sag,
    same_input_same_bits,
    non_finite_input_is_an_error,
    joint_limits_hold,
    coulomb_friction_holds_small_torques,
    torque_limit_and_gain,
    box_rests_on_table,
);

fn plant<const N: usize>(
    arm: &Arm<N>,
    unit: HardwareUnit,
    config: RapierPlantConfig,
) -> RapierPlant<N> {
    let mut p = RapierPlant::<N>::new(&arm.model, unit, config).unwrap();
    p.reset(&arm.home).unwrap();
    p
}

fn max_abs<const N: usize>(v: &SVector<f64, N>) -> f64 {
    v.amax()
}

/// Check 1: No gravity, no torque: the arm at rest stays at rest.
fn rest_without_gravity<const N: usize>(arm: &Arm<N>) {
    let config = RapierPlantConfig {
        gravity: Vector3::zeros(),
        ..Default::default()
    };
    let mut p = plant(arm, HardwareUnit::ideal(), config);
    let q0 = p.q();
    let zero = SVector::<f64, N>::zeros();
    for _ in 0..500 {
        p.step(&zero).unwrap();
    }
    let dq = max_abs(&(p.q() - q0));
    eprintln!(
        "{}: |Δq| over 0.5 s at rest without gravity = {dq:.3e} rad",
        arm.model.name
    );
    assert!(dq < 1e-9, "drift {dq:e}");
    assert!((p.time() - 0.5).abs() < 1e-9);
}

/// Check 2: Feed-forward gravity compensation from the nominal model holds the arm
/// (ideal unit: no friction to hide a mismatch). Pure feed-forward, and
/// with a weak joint PD.
fn gravity_compensation_holds<const N: usize>(arm: &Arm<N>) {
    for (kp, kd) in [(0.0, 0.0), (10.0, 1.0)] {
        let mut p = plant(arm, HardwareUnit::ideal(), RapierPlantConfig::default());
        let q0 = p.q();
        let tcp0 = p.tcp_pose().position;
        let mut max_dq = 0.0_f64;
        let mut max_dtcp = 0.0_f64;
        for _ in 0..2000 {
            let q = p.q();
            let tau = arm.nominal.gravity_torque(&q) + (q0 - q) * kp - p.qd() * kd;
            p.step(&tau).unwrap();
            max_dq = max_dq.max(max_abs(&(p.q() - q0)));
            max_dtcp = max_dtcp.max((p.tcp_pose().position - tcp0).norm());
        }
        eprintln!(
            "{}: gravity compensation (Kp {kp}, Kd {kd}), 2 s: max |Δq| = {max_dq:.3e} rad, \
             max TCP drift = {max_dtcp:.3e} m, contacts = {}",
            arm.model.name,
            p.contact_count()
        );
        assert!(max_dq < 1e-6, "joint drift {max_dq:e}");
        assert!(max_dtcp < 1e-6, "TCP drift {max_dtcp:e}");
    }
}

/// Check 3: τ = g(q) + M(q)·a from rest gives q̈ = a (armature 0, no
/// friction), and the simulated link poses equal the nominal forward
/// kinematics.
///
/// With one solver substep (the default) rapier's step is one
/// semi-implicit Euler step of the same `M q̈ = τ − g`, so q̈ = a to rounding.
/// With substeps the configuration moves within the step and `g(q)`,
/// `M(q)` are re-evaluated, so the mean q̈ over the step differs from `a` by
/// O(dt²) — an integrator property, not a model mismatch.
fn joint_space_dynamics_match_nominal<const N: usize>(arm: &Arm<N>) {
    for substeps in [1, 4] {
        let config = RapierPlantConfig {
            armature: vec![0.0; N],
            table: None,
            solver_substeps: substeps,
            ..Default::default()
        };
        let mut p = RapierPlant::<N>::new(&arm.model, HardwareUnit::ideal(), config).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let mut max_acc_err = 0.0_f64;
        let mut max_rel_err = 0.0_f64;
        let mut max_pos_err = 0.0_f64;
        let mut max_rot_err = 0.0_f64;
        for _ in 0..20 {
            let q = SVector::<f64, N>::from_fn(|i, _| {
                let l = arm.model.joints[i].limits;
                rng.random_range(l.lower.max(-3.0) + 0.1..l.upper.min(3.0) - 0.1)
            });
            let a = SVector::<f64, N>::from_fn(|_, _| rng.random_range(-1.0..1.0));
            p.reset(&q).unwrap();
            // FK after reset.
            let fk = arm.nominal.link_poses(&q);
            for (sim, nom) in p.link_poses().iter().zip(fk.iter()) {
                max_pos_err = max_pos_err.max((sim.position - nom.position).norm());
                max_rot_err = max_rot_err.max(sim.rotation.angle_to(&nom.rotation));
            }
            let tcp_err = (p.tcp_pose().position - arm.nominal.tcp_pose(&q).position).norm();
            max_pos_err = max_pos_err.max(tcp_err);
            let tau = arm.nominal.gravity_torque(&q) + arm.nominal.mass_matrix(&q) * a;
            p.step(&tau).unwrap();
            let qdd = p.qd() / p.dt();
            let err = max_abs(&(qdd - a));
            max_acc_err = max_acc_err.max(err);
            max_rel_err = max_rel_err.max(err / max_abs(&a));
            // FK after the step, at the simulated q.
            let fk = arm.nominal.link_poses(&p.q());
            for (sim, nom) in p.link_poses().iter().zip(fk.iter()) {
                max_pos_err = max_pos_err.max((sim.position - nom.position).norm());
                max_rot_err = max_rot_err.max(sim.rotation.angle_to(&nom.rotation));
            }
        }
        eprintln!(
            "{} ({substeps} substep(s)): q̈ vs a over 20 configurations: max |q̈ − a| = \
             {max_acc_err:.3e} rad/s² (relative {max_rel_err:.3e}); FK: max position error \
             {max_pos_err:.3e} m, rotation {max_rot_err:.3e} rad",
            arm.model.name
        );
        let tolerance = if substeps == 1 { 1e-9 } else { 1e-3 };
        assert!(max_rel_err < tolerance, "q̈ relative error {max_rel_err:e}");
        assert!(max_pos_err < 1e-9, "FK position error {max_pos_err:e}");
        assert!(max_rot_err < 1e-9, "FK rotation error {max_rot_err:e}");
    }
}

/// Check 4: A 0.53 kg payload at the TCP makes the gravity-compensated arm (nominal
/// g without payload, weak joint PD) sag relative to 0.09 kg.
fn payload_makes_the_arm_sag<const N: usize>(arm: &Arm<N>) {
    let run = |mass: f64| {
        let mut p = plant(arm, HardwareUnit::ideal(), RapierPlantConfig::default());
        p.set_payload(Some(Payload::solid_box(mass, Vector3::repeat(0.05))))
            .unwrap();
        let q0 = arm.home;
        for _ in 0..1000 {
            let q = p.q();
            let tau = arm.nominal.gravity_torque(&q) + (q0 - q) * 100.0 - p.qd() * 10.0;
            p.step(&tau).unwrap();
        }
        p.tcp_pose().position.z
    };
    let z0 = arm.nominal.tcp_pose(&arm.home).position.z;
    let light = run(0.09);
    let heavy = run(0.53);
    eprintln!(
        "{}: TCP z after 1 s (joint PD Kp 100, Kd 10): 0.09 kg {:.2} mm, 0.53 kg {:.2} mm below \
         home; sag (0.53 − 0.09 kg) = {:.2} mm",
        arm.model.name,
        (z0 - light) * 1e3,
        (z0 - heavy) * 1e3,
        (light - heavy) * 1e3
    );
    assert!(light < z0, "a payload must pull the TCP down");
    assert!(
        heavy < light - 1e-3,
        "0.53 kg sags {:.3e} m vs 0.09 kg",
        light - heavy
    );
}

/// Check 5: Same input, two fresh plants (and one reset plant): bit-identical
/// joint and object trajectories.
fn same_input_same_bits<const N: usize>(arm: &Arm<N>) {
    let unit = if N == 7 {
        HardwareUnit::fr3_unit_1()
    } else {
        HardwareUnit::ur5_unit_1()
    };
    let tip = arm.nominal.tcp_pose(&arm.home).position;
    let config = RapierPlantConfig {
        objects: vec![BoxObject::cube(
            "box",
            0.05,
            0.1,
            Vector3::new(tip.x, tip.y + 0.2, 0.01),
        )],
        ..Default::default()
    };
    let run = |p: &mut RapierPlant<N>| {
        let mut bits = Vec::new();
        for k in 0..200 {
            let q = p.q();
            let mut target = arm.home;
            target[0] += 0.2 * (k as f64 * 0.03).sin();
            let tau = arm.nominal.gravity_torque(&q) + (target - q) * 80.0 - p.qd() * 8.0;
            p.step(&tau).unwrap();
            bits.extend(p.q().iter().chain(p.qd().iter()).map(|v| v.to_bits()));
            let o = p.object_pose(0).unwrap();
            bits.extend(o.position.iter().map(|v| v.to_bits()));
        }
        bits
    };
    let mut a = plant(arm, unit.clone(), config.clone());
    let mut b = plant(arm, unit, config);
    let ra = run(&mut a);
    let rb = run(&mut b);
    assert_eq!(ra, rb, "two fresh plants differ");
    a.reset(&arm.home).unwrap();
    let rc = run(&mut a);
    assert_eq!(ra, rc, "a reset plant differs from a fresh one");
}

/// Check 6: A NaN torque is an `Error::Diverged`, not a panic, and leaves the plant
/// usable; a NaN or out-of-limits reset is rejected.
fn non_finite_input_is_an_error<const N: usize>(arm: &Arm<N>) {
    let mut p = plant(arm, HardwareUnit::ideal(), RapierPlantConfig::default());
    let mut tau = arm.nominal.gravity_torque(&p.q());
    tau[1] = f64::NAN;
    match p.step(&tau) {
        Err(Error::Diverged { .. }) => {}
        other => panic!("expected Diverged, got {other:?}"),
    }
    tau[1] = f64::INFINITY;
    assert!(matches!(p.step(&tau), Err(Error::Diverged { .. })));
    let g = arm.nominal.gravity_torque(&p.q());
    p.step(&g).unwrap();
    assert!(p.q().iter().all(|v| v.is_finite()));
    let mut q = arm.home;
    q[0] = f64::NAN;
    assert!(p.reset(&q).is_err());
    q[0] = arm.model.joints[0].limits.upper + 0.1;
    assert!(p.reset(&q).is_err());
    p.set_payload(Some(Payload::solid_box(f64::NAN, Vector3::repeat(0.05))))
        .unwrap_err();
}

/// Joint position limits: the last joint, pushed into its upper limit, stays
/// (softly) there.
fn joint_limits_hold<const N: usize>(arm: &Arm<N>) {
    let mut p =
        RapierPlant::<N>::new(&arm.model, HardwareUnit::ideal(), Default::default()).unwrap();
    let k = N - 1;
    let upper = arm.model.joints[k].limits.upper;
    let mut q0 = arm.home;
    q0[k] = upper - 0.1;
    p.reset(&q0).unwrap();
    let mut max_over = f64::NEG_INFINITY;
    for _ in 0..300 {
        let q = p.q();
        let mut tau = arm.nominal.gravity_torque(&q) + (q0 - q) * 100.0 - p.qd() * 10.0;
        tau[k] = 3.0;
        p.step(&tau).unwrap();
        max_over = max_over.max(p.q()[k] - upper);
    }
    let final_over = p.q()[k] - upper;
    eprintln!(
        "{}: joint {} pushed with 3 N·m into its limit: max overshoot {max_over:.3e} rad, \
         after 0.3 s {final_over:.3e} rad",
        arm.model.name,
        k + 1
    );
    assert!(max_over > -0.01, "the joint never reached its limit");
    assert!(max_over < 0.05, "overshoot {max_over}");
    assert!(final_over.abs() < 0.01, "final {final_over}");
}

/// Coulomb friction (the unit's, as rapier's per-DoF dry friction) holds a
/// joint against a smaller torque and yields to a larger one.
fn coulomb_friction_holds_small_torques<const N: usize>(arm: &Arm<N>) {
    let unit = HardwareUnit {
        coulomb_friction: vec![1.0; N],
        ..HardwareUnit::ideal()
    };
    let config = RapierPlantConfig {
        gravity: Vector3::zeros(),
        ..Default::default()
    };
    let mut moved = [0.0; 2];
    for (slot, torque) in [0.8, 1.5].into_iter().enumerate() {
        let mut p = plant(arm, unit.clone(), config.clone());
        let q0 = p.q();
        let mut tau = SVector::<f64, N>::zeros();
        tau[0] = torque;
        for _ in 0..200 {
            p.step(&tau).unwrap();
        }
        moved[slot] = (p.q()[0] - q0[0]).abs();
    }
    eprintln!(
        "{}: joint 1 with 1 N·m Coulomb friction, 0.2 s: 0.8 N·m moves it {:.3e} rad, \
         1.5 N·m {:.3e} rad",
        arm.model.name, moved[0], moved[1]
    );
    assert!(moved[0] < 1e-4, "friction did not hold: {}", moved[0]);
    assert!(moved[1] > 1e-3, "friction did not yield: {}", moved[1]);
}

/// Commands are clipped to the effort limits and served as asked: a unit's
/// feedback-gain tolerance never scales the plant's torque (it acts on the
/// controller's feedback in `SimArm`).
fn torque_limit_and_gain<const N: usize>(arm: &Arm<N>) {
    let unit = HardwareUnit {
        feedback_gain: (0..N).map(|i| 0.9 + 0.01 * i as f64).collect(),
        ..HardwareUnit::ideal()
    };
    let mut p = plant(arm, unit.clone(), RapierPlantConfig::default());
    let tau = SVector::<f64, N>::from_fn(|i, _| if i % 2 == 0 { 1e4 } else { -0.5 });
    p.step(&tau).unwrap();
    for i in 0..N {
        let effort = arm.model.joints[i].limits.effort;
        let expect = tau[i].clamp(-effort, effort);
        assert!((p.applied_torque()[i] - expect).abs() < 1e-12, "joint {i}");
    }
}

/// A box dropped on the table comes to rest on it (contacts counted), and
/// reset puts it back.
fn box_rests_on_table<const N: usize>(arm: &Arm<N>) {
    let start = BoxObject::cube("box", 0.05, 0.2, Vector3::new(0.5, -0.3, 0.02));
    let config = RapierPlantConfig {
        objects: vec![start.clone()],
        ..Default::default()
    };
    let mut p = plant(arm, HardwareUnit::ideal(), config);
    assert_eq!(p.num_objects(), 1);
    assert_eq!(p.object_name(0), Some("box"));
    for _ in 0..400 {
        let tau = arm.nominal.gravity_torque(&p.q());
        p.step(&tau).unwrap();
    }
    let pose = p.object_pose(0).unwrap();
    let v = p.object_velocity(0).unwrap().norm();
    eprintln!(
        "{}: box after 0.4 s: z = {:.5} m (expected 0.025), |v| = {v:.2e} m/s, {} contact points",
        arm.model.name,
        pose.position.z,
        p.contact_count()
    );
    assert!(
        (pose.position.z - 0.025).abs() < 2e-3,
        "box z {}",
        pose.position.z
    );
    assert!(v < 1e-2);
    assert!(p.contact_count() >= 1);
    p.reset(&arm.home).unwrap();
    assert_eq!(p.object_pose(0).unwrap(), start.pose);
    assert_eq!(p.time(), 0.0);
}

#[test]
fn fr3_link1_is_kept_off_the_table() {
    let arm = fr3();
    let p =
        RapierPlant::<7>::new(&arm.model, HardwareUnit::fr3_unit_1(), Default::default()).unwrap();
    assert_eq!(p.table_excluded_bodies(), &[1]);
    assert_eq!(p.skipped_meshes(), 0);
    let p = RapierPlant::<6>::new(&ur5().model, HardwareUnit::ur5_unit_1(), Default::default())
        .unwrap();
    assert!(p.table_excluded_bodies().is_empty());
}

#[test]
fn wrong_dof_and_bad_config_are_errors() {
    let arm = fr3();
    assert!(RapierPlant::<6>::new(&arm.model, HardwareUnit::ideal(), Default::default()).is_err());
    let bad = RapierPlantConfig {
        dt: 0.0,
        ..Default::default()
    };
    assert!(RapierPlant::<7>::new(&arm.model, HardwareUnit::ideal(), bad).is_err());
    let bad = RapierPlantConfig {
        armature: vec![0.1; 3],
        ..Default::default()
    };
    assert!(RapierPlant::<7>::new(&arm.model, HardwareUnit::ideal(), bad).is_err());
    assert!(
        RapierPlant::<7>::new(&arm.model, HardwareUnit::ur5_unit_1(), Default::default()).is_err()
    );
}

#[test]
fn config_round_trips_through_json() {
    let config = RapierPlantConfig {
        objects: vec![BoxObject::default()],
        ..Default::default()
    };
    let text = serde_json::to_string(&config).unwrap();
    let back: RapierPlantConfig = serde_json::from_str(&text).unwrap();
    assert_eq!(back, config);
    let partial: RapierPlantConfig = serde_json::from_str(r#"{"dt": 0.002}"#).unwrap();
    assert_eq!(partial.dt, 0.002);
    assert_eq!(
        partial.solver_iterations,
        RapierPlantConfig::default().solver_iterations
    );
    assert_eq!(
        RapierPlantConfig::default().armature_for(7),
        vec![0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074]
    );
    assert_eq!(
        RapierPlantConfig::default().armature_for(6),
        vec![0.1, 0.1, 0.1, 0.05, 0.05, 0.05]
    );
}
