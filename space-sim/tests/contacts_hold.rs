//! Contacts that hold: driven into the table (and a task's desk) at the
//! command clip, straight down and with lateral motion, gripper open and
//! closed, at 15 and 30 Hz and at Kp × 1 and × 1.5, no TCP and no arm,
//! hand or finger shape of either arm penetrates a fixed surface by more
//! than [`MAX_PENETRATION`]; and a box pounded and pushed at the clip never
//! leaves the world.
//!
//! Penetration is measured from the true physics three ways: the true TCP
//! (the plant's joint state through the model's kinematics) against the
//! surface tops, the exact geometric depth of every arm shape in the table
//! and the fixtures each control tick
//! ([`RapierPlant::fixed_penetration`](space_sim::rapier::RapierPlant::fixed_penetration)),
//! and the deepest of rapier's contact points after every 1 ms physics step
//! ([`RapierPlant::max_penetration`](space_sim::rapier::RapierPlant::max_penetration)).

use nalgebra::Vector3;
use space_core::{Arm, Vec6};
use space_sim::rapier::{BoxObject, RapierPlant, RapierPlantConfig};
use space_sim::robots::{self, ArmSpec};
use space_sim::tasks::{Task, TaskKind};

/// The bound on any penetration of a fixed surface, m.
const MAX_PENETRATION: f64 = 0.005;
/// Seconds of driving into the surface.
const SECONDS: f64 = 3.0;

/// How the arm is driven.
#[derive(Clone, Copy, Debug)]
struct Drive {
    hz: f64,
    kp_scale: f64,
    /// Gripper target (0 open, 1 closed).
    gripper: f64,
    /// Lateral motion besides the downward push.
    lateral: bool,
}

/// The deepest penetrations seen, m.
#[derive(Clone, Copy, Debug, Default)]
struct Depths {
    /// True TCP below the table top (inside the table's extent) or the
    /// desk top (inside the desk's extent).
    tcp: f64,
    /// Exact geometric depth of any arm shape in a fixed surface, per tick.
    shapes: f64,
    /// rapier's deepest arm contact point, every physics step.
    contacts: f64,
    /// Lowest point of the hand and finger shapes, base-frame z, m.
    hand_low: f64,
}

/// The `k`-th tick's command: the clip straight down, or the clip split
/// between down and a lateral sweep (0.4 of the clip, diagonal in x–y)
/// that turns around every 4 ticks (±12 cm at 0.075 m a tick).
fn command(lim: f64, k: usize, lateral: bool) -> Vec6 {
    let mut u = Vec6::zeros();
    if lateral {
        let s = if (k / 4).is_multiple_of(2) { 1.0 } else { -1.0 };
        let lat = lim * 0.4;
        u[0] = s * lat * 0.6;
        u[1] = s * lat * 0.8;
        u[2] = -lim * (1.0 - 0.4_f64 * 0.4).sqrt();
    } else {
        u[2] = -lim;
    }
    u
}

/// A surface top: z, and its x–y extent.
#[derive(Clone, Copy, Debug)]
struct Top {
    z: f64,
    x: [f64; 2],
    y: [f64; 2],
}

fn tops(scene: &RapierPlantConfig) -> Vec<Top> {
    let mut out = Vec::new();
    if let Some(t) = &scene.table {
        out.push(Top {
            z: t.top_height,
            x: [
                t.center_xy.x - t.size.x / 2.0,
                t.center_xy.x + t.size.x / 2.0,
            ],
            y: [
                t.center_xy.y - t.size.y / 2.0,
                t.center_xy.y + t.size.y / 2.0,
            ],
        });
    }
    for f in &scene.fixtures {
        let p = f.pose.position;
        out.push(Top {
            z: p.z + f.size.z / 2.0,
            x: [p.x - f.size.x / 2.0, p.x + f.size.x / 2.0],
            y: [p.y - f.size.y / 2.0, p.y + f.size.y / 2.0],
        });
    }
    out
}

/// Depth of point `p` below the tops it is over (0 above all of them).
fn depth_below(tops: &[Top], p: &Vector3<f64>) -> f64 {
    tops.iter()
        .filter(|t| (t.x[0]..=t.x[1]).contains(&p.x) && (t.y[0]..=t.y[1]).contains(&p.y))
        .map(|t| t.z - p.z)
        .fold(0.0, f64::max)
}

macro_rules! drive_arm {
    ($build:path, $scene:expr, $d:expr) => {
        drive_arm!($build, $scene, $d, None)
    };
    ($build:path, $scene:expr, $d:expr, $over:expr) => {{
        let over: Option<[f64; 2]> = $over;
        let d: Drive = $d;
        let scene: RapierPlantConfig = $scene;
        let tops = tops(&scene);
        let spec = ArmSpec {
            kp_scale: d.kp_scale,
            ..ArmSpec::default().with_rate_hz(d.hz)
        };
        let mut arm = $build(&spec, scene).unwrap();
        let lim = arm.limits().lin_max;
        let mut out = Depths {
            hand_low: f64::INFINITY,
            ..Depths::default()
        };
        if let Some([x, y]) = over {
            // First over the point (x, y), 25 cm up, at most half the clip
            // per tick.
            for _ in 0..(2.0 * d.hz) as usize {
                let p = arm.tcp_to_base().position;
                let mut u = Vec6::zeros();
                let e = Vector3::new(x - p.x, y - p.y, 0.25 - p.z);
                let n = e.norm().max(1e-9);
                let s = (0.5 * lim / n).min(1.0);
                u[0] = e.x * s;
                u[1] = e.y * s;
                u[2] = e.z * s;
                arm.step(&u, d.gripper).unwrap();
            }
        }
        let ticks = (SECONDS * d.hz).round() as usize;
        for k in 0..ticks {
            arm.step(&command(lim, k, d.lateral), d.gripper).unwrap();
            let tcp = arm.true_tcp().position;
            out.tcp = out.tcp.max(depth_below(&tops, &tcp));
            let plant: &RapierPlant<_> = arm.plant().rapier().unwrap();
            out.shapes = out.shapes.max(plant.fixed_penetration());
            out.hand_low = out.hand_low.min(plant.hand_lowest_z().unwrap());
        }
        out.contacts = arm.plant().rapier().unwrap().max_penetration();
        out
    }};
}

fn drives() -> Vec<Drive> {
    let mut out = Vec::new();
    for hz in [15.0, 30.0] {
        for kp_scale in [1.0, 1.5] {
            for gripper in [0.0, 1.0] {
                for lateral in [false, true] {
                    out.push(Drive {
                        hz,
                        kp_scale,
                        gripper,
                        lateral,
                    });
                }
            }
        }
    }
    out
}

fn check(arm: &str, scene_name: &str, d: &Drive, got: &Depths) {
    println!("{arm} {scene_name} {d:?}: {got:?}");
    let worst = got.tcp.max(got.shapes).max(got.contacts);
    assert!(
        worst <= MAX_PENETRATION,
        "{arm} in {scene_name}, {d:?}: penetration {got:?} > {MAX_PENETRATION} m"
    );
}

#[test]
fn fr3_driven_into_the_table_at_the_clip_penetrates_at_most_5_mm() {
    for d in drives() {
        let got = drive_arm!(robots::fr3_in, RapierPlantConfig::default(), d);
        check("fr3", "table", &d, &got);
    }
}

#[test]
fn ur5_driven_into_the_table_at_the_clip_penetrates_at_most_5_mm() {
    for d in drives() {
        let got = drive_arm!(robots::ur5_in, RapierPlantConfig::default(), d);
        check("ur5", "table", &d, &got);
    }
}

#[test]
fn both_arms_driven_into_the_pnp_desk_penetrate_at_most_5_mm() {
    let scene = Task::of(TaskKind::PnpBox).scene();
    for d in drives().into_iter().filter(|d| d.kp_scale > 1.0) {
        let over = Some([0.5, 0.2]);
        let got = drive_arm!(robots::fr3_in, scene.clone(), d, over);
        check("fr3", "pnp-box", &d, &got);
        let got = drive_arm!(robots::ur5_in, scene.clone(), d, over);
        check("ur5", "pnp-box", &d, &got);
    }
}

/// A 5 cm, 100 g box standing on the table at (0.45, 0).
fn box_scene() -> RapierPlantConfig {
    RapierPlantConfig {
        objects: vec![BoxObject::cube(
            "box",
            EDGE,
            0.1,
            Vector3::new(0.45, 0.0, 0.0),
        )],
        ..Default::default()
    }
}

/// Box edge, m.
const EDGE: f64 = 0.05;

/// What happened to the box: the lowest its bottom face went while over the
/// table (base-frame z, m), the lowest its centre went anywhere, and
/// whether its state stayed finite.
#[derive(Clone, Copy, Debug)]
struct BoxTrack {
    bottom_over_table: f64,
    centre: f64,
    grasped: bool,
    arm: Depths,
}

/// The lowest point of a box of edge [`EDGE`] at `pose` (its corners).
fn box_bottom(pose: &space_core::Pose) -> f64 {
    let h = EDGE / 2.0;
    let mut low = f64::INFINITY;
    for sx in [-h, h] {
        for sy in [-h, h] {
            for sz in [-h, h] {
                let p = pose.to_isometry() * nalgebra::Point3::new(sx, sy, sz);
                low = low.min(p.z);
            }
        }
    }
    low
}

/// Drives an arm on [`box_scene`]: over the box, down onto it, then `ticks`
/// of `phase(k)` (command, gripper), tracking the box and the arm.
macro_rules! box_run {
    ($build:path, $d:expr, $grasp:expr, $phase:expr) => {{
        let d: Drive = $d;
        let scene = box_scene();
        let tops = tops(&scene);
        let table = tops[0];
        let spec = ArmSpec {
            kp_scale: d.kp_scale,
            ..ArmSpec::default().with_rate_hz(d.hz)
        };
        let mut arm = $build(&spec, scene).unwrap();
        let lim = arm.limits().lin_max;
        let mut track = BoxTrack {
            bottom_over_table: f64::INFINITY,
            centre: f64::INFINITY,
            grasped: false,
            arm: Depths {
                hand_low: f64::INFINITY,
                ..Depths::default()
            },
        };
        let grasp: bool = $grasp;
        // Over the box, then down to grasp height (the TCP 1 mm above the
        // box centre) when grasping, or 15 cm above the table to pound.
        let goals = [(0.15, 0.0), (if grasp { 0.026 } else { 0.15 }, 0.0)];
        let mut k_all = 0usize;
        for (gz, g) in goals {
            for _ in 0..(2.0 * d.hz) as usize {
                let p = arm.tcp_to_base().position;
                let e = Vector3::new(0.45 - p.x, 0.0 - p.y, gz - p.z);
                let s = (0.3 * lim / e.norm().max(1e-9)).min(1.0);
                let mut u = Vec6::zeros();
                u[0] = e.x * s;
                u[1] = e.y * s;
                u[2] = e.z * s;
                arm.step(&u, g).unwrap();
            }
        }
        if grasp {
            for _ in 0..(1.0 * d.hz) as usize {
                arm.step(&Vec6::zeros(), 1.0).unwrap();
            }
            track.grasped = arm.plant().rapier().unwrap().grasped_object() == Some(0);
        }
        let phase = $phase;
        for k in 0..(SECONDS * d.hz).round() as usize {
            let (u, g): (Vec6, f64) = phase(lim, k);
            arm.step(&u, g).unwrap();
            k_all += 1;
            let plant: &RapierPlant<_> = arm.plant().rapier().unwrap();
            let pose = plant.object_pose(0).unwrap();
            assert!(pose.is_finite());
            let c = pose.position;
            if (table.x[0]..=table.x[1]).contains(&c.x) && (table.y[0]..=table.y[1]).contains(&c.y)
            {
                track.bottom_over_table = track.bottom_over_table.min(box_bottom(&pose));
            }
            track.centre = track.centre.min(c.z);
            track.arm.tcp = track
                .arm
                .tcp
                .max(depth_below(&tops, &arm.true_tcp().position));
            track.arm.shapes = track.arm.shapes.max(plant.fixed_penetration());
            track.arm.hand_low = track.arm.hand_low.min(plant.hand_lowest_z().unwrap());
        }
        assert!(k_all > 0);
        track.arm.contacts = arm.plant().rapier().unwrap().max_penetration();
        track
    }};
}

/// Pounding: down at the clip for 5 ticks, up for 3; every other cycle
/// also sideways (so the box is hit on its top, its edges and its sides).
fn pound(lim: f64, k: usize) -> (Vec6, f64) {
    let mut u = Vec6::zeros();
    let cycle = k / 8;
    if k % 8 < 5 {
        if cycle % 2 == 1 {
            let s = if cycle % 4 == 1 { 1.0 } else { -1.0 };
            u[1] = s * 0.5 * lim;
            u[2] = -lim * 0.75_f64.sqrt();
        } else {
            u[2] = -lim;
        }
    } else {
        u[2] = 0.6 * lim;
    }
    (u, 1.0)
}

/// Holding the grasped box, straight down at the clip with a lateral
/// sweep (as [`command`]), gripper closed.
fn press_held(lim: f64, k: usize) -> (Vec6, f64) {
    (command(lim, k, true), 1.0)
}

fn check_box(arm: &str, what: &str, d: &Drive, t: &BoxTrack) {
    println!("{arm} {what} {d:?}: {t:?}");
    assert!(
        t.bottom_over_table >= -MAX_PENETRATION,
        "{arm} {what} {d:?}: box {} m into the table",
        -t.bottom_over_table
    );
    // Never out of the world: above the floor (0.75 m under the top).
    let floor = -0.75;
    assert!(t.centre > floor, "{arm} {what} {d:?}: box at {}", t.centre);
    let worst = t.arm.tcp.max(t.arm.shapes).max(t.arm.contacts);
    assert!(
        worst <= MAX_PENETRATION,
        "{arm} {what} {d:?}: arm {:?}",
        t.arm
    );
}

fn box_drives() -> Vec<Drive> {
    drives()
        .into_iter()
        .filter(|d| d.gripper > 0.5 && !d.lateral)
        .collect()
}

#[test]
fn a_box_pounded_at_the_clip_stays_on_the_table_and_in_the_world() {
    for d in box_drives() {
        let t = box_run!(robots::fr3_in, d, false, pound);
        check_box("fr3", "pound", &d, &t);
        let t = box_run!(robots::ur5_in, d, false, pound);
        check_box("ur5", "pound", &d, &t);
    }
}

#[test]
fn a_held_box_pressed_into_the_table_at_the_clip_stays_above_it() {
    for d in box_drives() {
        let t = box_run!(robots::fr3_in, d, true, press_held);
        check_box("fr3", "press-held", &d, &t);
        assert!(t.grasped, "fr3 {d:?}: no grasp");
        let t = box_run!(robots::ur5_in, d, true, press_held);
        check_box("ur5", "press-held", &d, &t);
        assert!(t.grasped, "ur5 {d:?}: no grasp");
    }
}

#[test]
fn a_box_off_the_table_lands_on_the_floor_and_stays_in_the_world() {
    // Dropped from 20 cm beyond the table's far edge (x = 1.1 m).
    let mut scene = box_scene();
    scene.objects[0].pose.position = Vector3::new(1.3, 0.0, 0.2);
    let floor = scene.table.as_ref().unwrap().floor_height();
    assert!((floor + 0.75).abs() < 1e-12, "{floor}");
    let mut arm = robots::fr3_in(&ArmSpec::default(), scene).unwrap();
    for _ in 0..30 {
        arm.step(&Vec6::zeros(), 0.0).unwrap();
    }
    let plant = arm.plant().rapier().unwrap();
    let p = plant.object_pose(0).unwrap().position;
    // Resting on the floor: centre half an edge above it (1 mm), still.
    assert!((p.z - (floor + EDGE / 2.0)).abs() < 1e-3, "{p:?}");
    assert!(plant.object_velocity(0).unwrap().norm() < 1e-2);
}
