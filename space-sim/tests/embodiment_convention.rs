//! One embodiment convention and physical units (issue 13): every source
//! starts at the layout's start pose in the same TCP frame; the UR5 tracks
//! 1 cm and 4 cm steps; unit 2 does not sag under gravity; runs on one unit
//! differ (seeded) and the same seed gives the same bits.

use nalgebra::Vector3;
use space_core::{Arm, Pose, Vec6};
use space_sim::arm::tool_down;
use space_sim::robots::{self, ArmSpec, PlantKind};
use space_sim::tasks::hand::HandParams;
use space_sim::tasks::start::{eval_start, in_start_box, nominal_start};
use space_sim::tasks::{Task, TaskEnv, TaskKind};
use space_sim::{AnyTaskEnv, HardwareUnit, RobotKind};

/// Position (m) and rotation (rad) distance of two poses.
fn dist(a: &Pose, b: &Pose) -> (f64, f64) {
    (
        (a.position - b.position).norm(),
        a.rotation.angle_to(&b.rotation),
    )
}

#[test]
fn every_embodiment_starts_at_the_layouts_start_in_one_tcp_frame() {
    for kind in [TaskKind::PnpBox, TaskKind::Sweep] {
        let task = Task::of(kind);
        for robot in RobotKind::ALL {
            let mut env = AnyTaskEnv::on(robot, task.clone(), &ArmSpec::default()).unwrap();
            for i in 0..3 {
                env.reset_eval(i, 100 + i as u64).unwrap();
                let start = env.layout().start;
                assert_eq!(start, eval_start(i), "fixed per evaluation layout");
                // Measured TCP: sensor noise 0.05 mm, joint offsets none on unit 1.
                let (dp, dr) = dist(&env.tcp_to_base(), &start);
                assert!(
                    dp < 5e-4 && dr < 2e-3,
                    "{robot} {kind} {i}: {dp} m {dr} rad"
                );
            }
            env.reset_random(7).unwrap();
            let start = env.layout().start;
            assert!(in_start_box(&start, 1e-12, 1e-9));
            let (dp, _) = dist(&env.tcp_to_base(), &start);
            assert!(dp < 5e-4, "{robot} training start: {dp} m");
        }
        let mut hand = TaskEnv::hand(task.clone(), HandParams::default()).unwrap();
        hand.reset_eval(2, 5).unwrap();
        let (dp, dr) = dist(&hand.tcp_to_base(), &eval_start(2));
        // The person's placement jitter (±5 mm per axis) and tracking noise.
        assert!(dp < 0.012 && dr < 0.03, "hand: {dp} m {dr} rad");
    }
    // Training starts differ from episode to episode.
    let task = Task::of(TaskKind::Stack);
    assert_ne!(task.random_layout(1).start, task.random_layout(2).start);
}

#[test]
fn both_arms_share_the_tcp_frame_at_the_nominal_start() {
    let spec = ArmSpec::default().with_plant(PlantKind::Rapier);
    let mut fr3 = robots::fr3(&spec).unwrap();
    let mut ur5 = robots::ur5(&spec).unwrap();
    fr3.reset_to(&nominal_start()).unwrap();
    ur5.reset_to(&nominal_start()).unwrap();
    for (name, p) in [("fr3", fr3.tcp_to_base()), ("ur5", ur5.tcp_to_base())] {
        let x = p.rotation * Vector3::x();
        let z = p.rotation * Vector3::z();
        // z out of the fingers (down), x forward (base +x).
        assert!(z.z < -0.999 && x.x > 0.999, "{name}: x {x:?} z {z:?}");
        assert!(p.rotation.angle_to(&tool_down()) < 2e-3, "{name}");
    }
    // Both homes already have that frame (only positions differ).
    let f = robots::fr3(&spec).unwrap().tcp_to_base();
    let u = robots::ur5(&spec).unwrap().tcp_to_base();
    assert!(f.rotation.angle_to(&u.rotation) < 2e-3);
}

/// α: achieved / commanded motion along the commanded axis over ticks 3–6
/// of a constant command of `step` m/tick from the nominal start.
fn alpha_ur5(step: f64, axis: usize) -> f64 {
    let spec = ArmSpec::default().with_plant(PlantKind::Rapier);
    let mut arm = robots::ur5(&spec).unwrap();
    arm.reset_to(&nominal_start()).unwrap();
    let mut u = Vec6::zeros();
    u[axis] = if axis == 2 { -step } else { step };
    let mut sum = 0.0;
    for k in 0..6 {
        let p = arm.tcp_to_base();
        let t = arm.step(&u, 0.0).unwrap();
        if k >= 2 {
            sum += (t.tcp_to_base.position[axis] - p.position[axis]) / u[axis];
        }
    }
    sum / 4.0
}

#[test]
fn the_ur5_tracks_1_cm_and_4_cm_steps_per_tick() {
    for step in [0.01, 0.04] {
        for axis in 0..3 {
            let a = alpha_ur5(step, axis);
            // Measured 0.96–1.08 (servoj-style streaming overshoots a little).
            assert!(
                (0.85..=1.15).contains(&a),
                "step {step} axis {axis}: α {a:.3}"
            );
        }
    }
}

#[test]
fn unit_2_holds_still_under_gravity() {
    // Gravity compensation is served as computed: after settling (1 s) a
    // zero command drifts less than 1 mm/s (the unit's heavier links sag
    // the compliant arm to a new equilibrium, then it stays).
    let spec = ArmSpec::default()
        .with_plant(PlantKind::Rapier)
        .with_unit(HardwareUnit::fr3_unit_2());
    let mut arm = robots::fr3(&spec).unwrap();
    arm.reset_to(&nominal_start()).unwrap();
    let p0 = arm.true_tcp().position;
    for _ in 0..15 {
        arm.step(&Vec6::zeros(), 0.0).unwrap();
    }
    let p1 = arm.true_tcp().position;
    let sag = (p1 - p0).norm();
    assert!(
        sag < 5e-3,
        "unit 2 sags {:.2} mm in the first second",
        sag * 1e3
    );
    for _ in 0..15 {
        arm.step(&Vec6::zeros(), 0.0).unwrap();
    }
    let drift = (arm.true_tcp().position - p1).norm();
    assert!(drift < 1e-3, "unit 2 drifts {:.2} mm/s", drift * 1e3);
}

/// The TCP positions of 30 ticks of a fixed command sequence from the
/// nominal start on FR3 unit 1, with run seed `seed`.
fn run(seed: u64) -> Vec<Vector3<f64>> {
    let spec = ArmSpec::default().with_plant(PlantKind::Rapier);
    let mut arm = robots::fr3(&spec).unwrap();
    arm.reseed(seed);
    arm.reset_to(&nominal_start()).unwrap();
    (0..30)
        .map(|k| {
            let mut u = Vec6::zeros();
            u[k % 3] = if k % 2 == 0 { 0.02 } else { -0.015 };
            arm.step(&u, 0.0).unwrap().tcp_to_base.position
        })
        .collect()
}

#[test]
fn runs_on_one_unit_differ_by_seed_and_repeat_bit_for_bit() {
    let a = run(1);
    let b = run(1);
    let bits = |v: &[Vector3<f64>]| -> Vec<u64> {
        v.iter()
            .flat_map(|p| p.iter().map(|x| x.to_bits()))
            .collect()
    };
    assert_eq!(bits(&a), bits(&b));
    let c = run(2);
    let spread = a
        .iter()
        .zip(&c)
        .map(|(x, y)| (x - y).norm())
        .fold(0.0, f64::max);
    // Sensor noise alone is 0.05 mm; friction, tick jitter and posture
    // make runs differ by about a millimetre, not by centimetres.
    assert!(
        spread > 2e-4 && spread < 0.02,
        "run-to-run spread {spread} m"
    );
    // The ideal unit has no run-to-run variation beyond (zero) noise.
    let ideal = |seed| {
        let spec = ArmSpec::default()
            .with_plant(PlantKind::Rapier)
            .with_unit(HardwareUnit::ideal());
        let mut arm = robots::fr3(&spec).unwrap();
        arm.reseed(seed);
        arm.reset_to(&nominal_start()).unwrap();
        arm.step(&Vec6::from_element(0.01), 0.0)
            .unwrap()
            .tcp_to_base
            .position
    };
    assert_eq!(ideal(1), ideal(2));
}
