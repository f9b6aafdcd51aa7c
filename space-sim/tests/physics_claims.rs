//! What the physics must show (issue 3): the command→motion mismatch
//! emerges from dynamics and control. Each scenario runs on both arms where
//! it applies (`on_both_arms!`).

use nalgebra::{SVector, Vector3};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use space_core::calib::CalibParams;
use space_core::dataset::{Episode, EpisodeMeta};
use space_core::{AdapterParams, Arm, Vec6};
use space_sim::arm::{FR3_HOME, UR5_HOME};
use space_sim::controller::ControllerKind;
use space_sim::plant::Payload;
use space_sim::replay::{self, ReplayError, TeleopParams};
use space_sim::robots::{self, ArmSpec, Fr3Arm};
use space_sim::HardwareUnit;

/// Run a scenario body once for the FR3 and once for the UR5. The body sees
/// `$build: fn(&ArmSpec) -> arm` and `$home` (the arm's home joints).
macro_rules! on_both_arms {
    ($name:ident, |$build:ident, $home:ident, $robot:ident| $body:block) => {
        mod $name {
            use super::*;
            #[test]
            fn fr3() {
                let $build = |s: &ArmSpec| robots::fr3(s).unwrap();
                let $home = SVector::<f64, 7>::from(FR3_HOME);
                let $robot = "fr3";
                let _ = (&$home, $robot);
                $body
            }
            #[test]
            fn ur5() {
                let $build = |s: &ArmSpec| robots::ur5(s).unwrap();
                let $home = SVector::<f64, 6>::from(UR5_HOME);
                let $robot = "ur5";
                let _ = (&$home, $robot);
                $body
            }
        }
    };
}

/// Mean achieved / commanded x motion per tick over ticks 5..20 of a
/// constant 1 cm/tick command.
fn alpha<A: Arm>(arm: &mut A) -> f64 {
    let u = Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
    let mut sum = 0.0;
    for k in 0..20 {
        let p = arm.tcp_to_base();
        let t = arm.step(&u, 0.0).unwrap();
        if k >= 5 {
            sum += (t.tcp_to_base.position.x - p.position.x) / 0.01 / 15.0;
        }
    }
    sum
}

fn spec(controller: ControllerKind) -> ArmSpec {
    ArmSpec {
        controller: Some(controller),
        ..Default::default()
    }
}

#[test]
fn fr3_under_reaches_at_15_hz_with_both_controllers() {
    for c in [ControllerKind::Droid, ControllerKind::Osc] {
        let a = alpha(&mut robots::fr3(&spec(c)).unwrap());
        eprintln!("fr3 {c:?}: alpha = {a:.3}");
        assert!(a > 0.1 && a < 0.9, "{c:?}: alpha {a}");
    }
}

#[test]
fn ur5_position_servo_reaches_most_of_each_command() {
    // The CB3's stiff position servo is not compliant: it reaches (and
    // slightly overshoots) the command, which is why UR5 commands under-reach
    // when replayed on the FR3.
    let a = alpha(&mut robots::ur5(&Default::default()).unwrap());
    eprintln!("ur5: alpha = {a:.3}");
    assert!(a > 0.8 && a < 1.3, "alpha {a}");
}

#[test]
fn kp_scale_changes_motion_per_command_fr3() {
    for c in [ControllerKind::Droid, ControllerKind::Osc] {
        let at = |s: f64| {
            alpha(
                &mut robots::fr3(&ArmSpec {
                    kp_scale: s,
                    ..spec(c)
                })
                .unwrap(),
            )
        };
        let (lo, mid, hi) = (at(0.5), at(1.0), at(1.5));
        eprintln!("fr3 {c:?}: alpha at Kp x0.5 / x1 / x1.5 = {lo:.3} / {mid:.3} / {hi:.3}");
        assert!(lo < mid && mid < hi, "{c:?}: {lo} {mid} {hi}");
    }
}

on_both_arms!(faster_rate_moves_less_per_tick, |build, home, robot| {
    let a15 = alpha(&mut build(&ArmSpec::default()));
    let a30 = alpha(&mut build(&ArmSpec::default().with_rate_hz(30.0)));
    eprintln!("{robot}: alpha 15 Hz {a15:.3}, 30 Hz {a30:.3}");
    assert!(a30 < a15, "{a30} vs {a15}");
});

on_both_arms!(heavier_payload_sags_more, |build, home, robot| {
    let z_after = |mass: f64| {
        let mut arm = build(&ArmSpec {
            payload: Some(Payload::solid_box(mass, Vector3::new(0.05, 0.05, 0.05))),
            ..Default::default()
        });
        for _ in 0..30 {
            arm.step(&Vec6::zeros(), 1.0).unwrap();
        }
        arm.true_tcp().position.z
    };
    let (light, heavy) = (z_after(0.09), z_after(0.53));
    eprintln!(
        "{robot}: z after 2 s, 90 g {light:.4} m, 530 g {heavy:.4} m, sag {:.2} mm",
        (light - heavy) * 1e3
    );
    assert!(light - heavy > 1e-4, "{light} {heavy}");
});

on_both_arms!(
    same_seed_gives_bit_identical_trajectories,
    |build, home, robot| {
        let run = || {
            let mut arm = build(&ArmSpec::default().with_seed(42));
            let mut bits = Vec::new();
            for k in 0..20 {
                let u = Vec6::new(
                    0.005,
                    -0.003 * (k as f64 / 10.0).sin(),
                    0.002,
                    0.0,
                    0.0,
                    0.01,
                );
                let t = arm.step(&u, 0.0).unwrap();
                bits.extend(t.tcp_to_base.position.iter().map(|v| v.to_bits()));
                bits.extend(t.tcp_to_base.rotation.coords.iter().map(|v| v.to_bits()));
            }
            bits
        };
        assert_eq!(run(), run());
    }
);

/// A teleoperated episode on `arm` through five random waypoints within
/// 10 cm of its start.
fn teleop_episode<A: Arm>(arm: &mut A, rng: &mut ChaCha8Rng) -> Episode {
    let wps = replay::random_waypoints(5, 0.1, rng);
    replay::record_teleop(arm, &wps, &TeleopParams::default(), EpisodeMeta::default()).unwrap()
}

/// `ep` replayed on the FR3 `arm` from its home pose by its commands, then
/// by its deltas through an adapter calibrated there: (commands, deltas).
fn replay_both(arm: &mut Fr3Arm, ep: &Episode, rng: &mut ChaCha8Rng) -> (ReplayError, ReplayError) {
    let home = arm.home();
    let cmd = replay::replay_commands(arm, ep).unwrap();
    arm.reset(&home).unwrap();
    let (mut adapter, _) = replay::calibrate_at_home(
        arm,
        &CalibParams::default().check().unwrap(),
        AdapterParams::default().check().unwrap(),
        rng,
    )
    .unwrap();
    arm.reset(&home).unwrap();
    let dp = replay::replay_deltas(arm, ep, &mut adapter).unwrap();
    (cmd, dp)
}

fn unit_spec(unit: HardwareUnit, seed: u64) -> ArmSpec {
    ArmSpec::default().with_unit(unit).with_seed(seed)
}

/// The paper's replay table on task demonstrations (two expert demos per
/// task, seed 0, as `examples/tracking_table.rs`): each row inside
/// the paper's figure ×/÷ 1.5, and unit 1 → unit 2 by Δp + adapter well
/// below its command replay.
#[test]
fn replay_table_on_task_demos_sits_in_the_papers_bands() {
    use space_sim::tasks::tracking::{record_demos, replay_demos, TrackingSetup};
    use space_sim::RobotKind;
    let setup = TrackingSetup::default();
    let fr3 = record_demos(&setup, RobotKind::Fr3, &ArmSpec::default()).unwrap();
    let ur5 = record_demos(&setup, RobotKind::Ur5, &ArmSpec::default()).unwrap();
    let u2 = ArmSpec::default().with_unit(HardwareUnit::fr3_unit_2());
    let u1u1 = replay_demos(&setup, RobotKind::Fr3, &ArmSpec::default(), &fr3).unwrap();
    let u1u2 = replay_demos(&setup, RobotKind::Fr3, &u2, &fr3).unwrap();
    let ur5fr3 = replay_demos(&setup, RobotKind::Fr3, &ArmSpec::default(), &ur5).unwrap();
    eprintln!(
        "u1→u1 {:.1} mm, u1→u2 {:.1} / {:.1} mm, UR5→FR3 {:.1} / {:.1} mm",
        u1u1.commands_mm, u1u2.commands_mm, u1u2.adapter_mm, ur5fr3.commands_mm, ur5fr3.adapter_mm
    );
    let band = |name: &str, x: f64, paper: f64| {
        assert!(
            x >= paper / 1.5 && x <= paper * 1.5,
            "{name}: {x:.1} mm outside [{:.1}, {:.1}]",
            paper / 1.5,
            paper * 1.5
        );
    };
    band("unit 1 → unit 1, commands", u1u1.commands_mm, 6.3);
    band("unit 1 → unit 2, commands", u1u2.commands_mm, 32.6);
    assert!(
        ur5fr3.commands_mm >= 116.0 / 1.5 && ur5fr3.commands_mm <= 170.0 * 1.5,
        "UR5 → FR3 commands {:.1} mm",
        ur5fr3.commands_mm
    );
    assert!(
        ur5fr3.adapter_mm >= 15.0 / 1.5 && ur5fr3.adapter_mm <= 20.0 * 1.5,
        "UR5 → FR3 adapter {:.1} mm",
        ur5fr3.adapter_mm
    );
    assert!(
        u1u2.adapter_mm < 0.6 * u1u2.commands_mm,
        "unit 2 adapter {:.1} vs commands {:.1}",
        u1u2.adapter_mm,
        u1u2.commands_mm
    );
}

#[test]
fn replay_ur5_on_fr3_commands_under_reach_deltas_with_adapter_track() {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let mut ur5 = robots::ur5(&unit_spec(HardwareUnit::ur5_unit_1(), 1)).unwrap();
    let ep = teleop_episode(&mut ur5, &mut rng);
    let mut fr3 = robots::fr3(&unit_spec(HardwareUnit::fr3_unit_1(), 2)).unwrap();
    let (cmd, dp) = replay_both(&mut fr3, &ep, &mut rng);
    eprintln!(
        "UR5 -> FR3: commands {:.2} mm, deltas+adapter {:.2} mm",
        cmd.mean_pos_mm, dp.mean_pos_mm
    );
    // Measured: commands ≈ 35 mm vs deltas + adapter ≈ 18 mm (the paper:
    // 116–170 vs 15–20 mm on longer real trajectories). The adapter figure
    // matches; the command gap is smaller because these replays are short.
    assert!(
        cmd.mean_pos_mm > 1.5 * dp.mean_pos_mm,
        "{} vs {}",
        cmd.mean_pos_mm,
        dp.mean_pos_mm
    );
}

/// The same claims on the true plant (rapier multibody, contacts, armature).
mod on_rapier_plant {
    use super::*;
    use space_sim::robots::PlantKind;

    fn rapier(s: ArmSpec) -> ArmSpec {
        ArmSpec {
            plant: PlantKind::Rapier,
            ..s
        }
    }

    on_both_arms!(rate_and_payload, |build, home, robot| {
        let build_r = |s: ArmSpec| build(&rapier(s));
        let a15 = alpha(&mut build_r(ArmSpec::default()));
        let a30 = alpha(&mut build_r(ArmSpec::default().with_rate_hz(30.0)));
        eprintln!("{robot} (rapier): alpha 15 Hz {a15:.3}, 30 Hz {a30:.3}");
        assert!(a30 < a15);
        let z_after = |mass: f64| {
            let mut arm = build_r(ArmSpec {
                payload: Some(Payload::solid_box(mass, Vector3::new(0.05, 0.05, 0.05))),
                ..Default::default()
            });
            for _ in 0..15 {
                arm.step(&Vec6::zeros(), 1.0).unwrap();
            }
            arm.true_tcp().position.z
        };
        let (light, heavy) = (z_after(0.09), z_after(0.53));
        eprintln!(
            "{robot} (rapier): 1 s sag 530 g vs 90 g: {:.2} mm",
            (light - heavy) * 1e3
        );
        assert!(light - heavy > 1e-4);
    });

    #[test]
    fn fr3_under_reaches_and_kp_scale_orders_motion() {
        let at = |s: f64| {
            alpha(
                &mut robots::fr3(&rapier(ArmSpec {
                    kp_scale: s,
                    ..Default::default()
                }))
                .unwrap(),
            )
        };
        let (lo, mid, hi) = (at(0.5), at(1.0), at(1.5));
        eprintln!("fr3 (rapier): alpha at Kp x0.5 / x1 / x1.5 = {lo:.3} / {mid:.3} / {hi:.3}");
        assert!(mid < 0.9 && lo < mid && mid < hi);
    }

    on_both_arms!(bit_identical, |build, home, robot| {
        let run = || {
            let mut arm = build(&rapier(ArmSpec::default().with_seed(5)));
            (0..8)
                .flat_map(|_| {
                    let t = arm
                        .step(&Vec6::new(0.01, 0.0, -0.005, 0.0, 0.0, 0.02), 0.0)
                        .unwrap();
                    t.tcp_to_base
                        .position
                        .iter()
                        .map(|v| v.to_bits())
                        .collect::<Vec<_>>()
                })
                .collect::<Vec<_>>()
        };
        assert_eq!(run(), run());
    });
}
