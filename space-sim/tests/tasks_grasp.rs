//! Grasping through a real joint: the fingers close on a box, a fixed joint
//! holds it through a lift with the finger contacts off, its mass loads the
//! arm (the DROID-controlled FR3 sags more with 530 g than with 90 g), and
//! opening releases it so it drops.

use nalgebra::Vector3;
use space_core::{Arm, CommandLimits, Pose, Vec6};
use space_sim::rapier::{BoxObject, Contactor, RapierPlantConfig};
use space_sim::robots::{self, ArmSpec, Fr3Arm};

fn arm_with_box(mass: f64) -> Fr3Arm {
    let scene = RapierPlantConfig {
        objects: vec![BoxObject::cube(
            "box",
            0.05,
            mass,
            Vector3::new(0.45, 0.0, 0.0),
        )],
        ..Default::default()
    };
    robots::fr3_in(&ArmSpec::default(), scene).unwrap()
}

/// Closed-loop proportional moves in command space towards `goal`.
fn move_to(arm: &mut Fr3Arm, goal: &Pose, gripper: f64, ticks: usize) {
    let lim = CommandLimits {
        lin_max: 0.03,
        ang_max: 0.1,
    };
    for _ in 0..ticks {
        let p = arm.tcp_to_base();
        let u: Vec6 = lim.clamp(&p.delta_to(goal).to_rotvec6());
        arm.step(&u, gripper).unwrap();
    }
}

struct Lift {
    tcp_z: f64,
    box_rel: Vector3<f64>,
    box_dropped_z: f64,
    held_width: f64,
    finger_contacts_while_held: usize,
}

fn lift(mass: f64) -> Lift {
    let mut arm = arm_with_box(mass);
    assert!((arm.gripper_width() - 0.08).abs() < 1e-9, "starts open");
    let rot = arm.tcp_to_base().rotation;
    move_to(
        &mut arm,
        &Pose::new(Vector3::new(0.45, 0.0, 0.12), rot),
        0.0,
        30,
    );
    let at = Pose::new(Vector3::new(0.45, 0.0, 0.026), rot);
    move_to(&mut arm, &at, 0.0, 30);
    assert_eq!(arm.plant().rapier().unwrap().grasped_object(), None);
    move_to(&mut arm, &at, 1.0, 10);
    let held_width = arm.gripper_width();
    let plant = arm.plant().rapier().unwrap();
    assert_eq!(
        plant.grasped_object(),
        Some(0),
        "the closed fingers hold the box"
    );
    assert_eq!(plant.grasp_count(), 1);
    // Lift 22 cm; the same closed-loop moves for both masses.
    let up = Pose::new(Vector3::new(0.45, 0.0, 0.25), rot);
    let mut finger_contacts = 0;
    for _ in 0..40 {
        move_to(&mut arm, &up, 1.0, 1);
        finger_contacts += arm
            .plant()
            .rapier()
            .unwrap()
            .touching()
            .iter()
            .filter(|p| **p == (Contactor::Arm(7), Contactor::Object(0)))
            .count();
    }
    let tcp = arm.true_tcp();
    let plant = arm.plant().rapier().unwrap();
    assert_eq!(plant.grasped_object(), Some(0), "still held after the lift");
    let obj = plant.object_pose(0).unwrap();
    // Open: the box drops to the table.
    move_to(&mut arm, &up, 0.0, 15);
    let plant = arm.plant().rapier().unwrap();
    assert_eq!(plant.grasped_object(), None);
    Lift {
        tcp_z: tcp.position.z,
        box_rel: obj.position - tcp.position,
        box_dropped_z: plant.object_pose(0).unwrap().position.z,
        held_width,
        finger_contacts_while_held: finger_contacts,
    }
}

#[test]
fn grasp_holds_a_530_g_box_loads_the_arm_and_releases() {
    let light = lift(0.09);
    let heavy = lift(0.53);
    let sag = light.tcp_z - heavy.tcp_z;
    eprintln!(
        "TCP z after the lift: {:.4} m (90 g), {:.4} m (530 g): sag {:.2} mm; \
         box offset from the TCP {:.2} / {:.2} mm; held width {:.4} m",
        light.tcp_z,
        heavy.tcp_z,
        sag * 1e3,
        light.box_rel.norm() * 1e3,
        heavy.box_rel.norm() * 1e3,
        heavy.held_width
    );
    // The reported width is the box's width between the pads.
    assert!((heavy.held_width - 0.05).abs() < 1e-3);
    // The 530 g box is lifted with the hand (no slip beyond 2 mm) and the
    // extra 0.44 kg sags the compliant arm by millimetres.
    assert!(heavy.box_rel.norm() < 0.002 && light.box_rel.norm() < 0.002);
    assert!(sag > 0.003 && sag < 0.03, "sag {sag}");
    assert_eq!(heavy.finger_contacts_while_held, 0);
    // Released, it fell onto the table.
    assert!((heavy.box_dropped_z - 0.025).abs() < 3e-3);
    assert!((light.box_dropped_z - 0.025).abs() < 3e-3);
}

#[test]
fn fingers_close_to_nothing_without_an_object() {
    let mut arm = arm_with_box(0.09);
    let rot = arm.tcp_to_base().rotation;
    // Close high above the box: no grasp, the fingers close fully.
    move_to(
        &mut arm,
        &Pose::new(Vector3::new(0.45, 0.0, 0.2), rot),
        1.0,
        20,
    );
    assert!(arm.gripper_width() < 1e-6);
    assert_eq!(arm.plant().rapier().unwrap().grasped_object(), None);
    // And open again at the commanded rate (0.15 m/s): 8 cm in under 1 s.
    move_to(
        &mut arm,
        &Pose::new(Vector3::new(0.45, 0.0, 0.2), rot),
        0.0,
        15,
    );
    assert!((arm.gripper_width() - 0.08).abs() < 1e-6);
}
