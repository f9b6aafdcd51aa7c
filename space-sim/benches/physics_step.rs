//! One physics step of the rapier true plant: FR3 (unit 1: joint friction,
//! Menagerie armature) + table + one 5 cm, 0.1 kg box resting on the table,
//! arm held at its home pose by gravity compensation, 1 kHz.
//!
//! Cases (criterion group `physics_step`), named `KxI` for `K` solver
//! substeps (`RapierPlantConfig::solver_substeps`, rapier's
//! `num_solver_iterations`) and `I` Gauss–Seidel iterations per substep
//! (`RapierPlantConfig::solver_iterations`); `1x4` is the default:
//! - `step/KxI`: `RapierPlant::step` alone, with a constant torque (the
//!   nominal `g(q_home)`, computed outside the timed part);
//! - `step+g/1x4`: the same plus a nominal `gravity_torque(q)` call per step
//!   (what a gravity-compensating controller adds);
//! - `step/1x4,ccd`: the default with CCD on.
//!
//! Before criterion runs, a counting allocator reports heap allocations per
//! step and a plain loop reports the CPU time of one simulated second (1000
//! steps, median of 5) per case. MuJoCo on the same scene (built from the same
//! URDF) is measured in the same run by `bench/anchors.sh`; the comparison is
//! in BENCHMARKS.md.

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{SVector, Vector3};
use space_sim::arm::FR3_HOME;
use space_sim::model::{GripperInertia, NominalModel, RobotModel};
use space_sim::plant::JointPlant;
use space_sim::rapier::{BoxObject, RapierPlant, RapierPlantConfig};
use space_sim::HardwareUnit;

mod common;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

struct Scene {
    plant: RapierPlant<7>,
    nominal: NominalModel<7>,
    tau: SVector<f64, 7>,
}

fn scene(substeps: usize, iterations: usize, ccd: bool) -> Scene {
    let model = RobotModel::fr3().expect("fr3");
    let nominal = model
        .nominal::<7>(GripperInertia::Included)
        .expect("nominal");
    let config = RapierPlantConfig {
        solver_substeps: substeps,
        solver_iterations: iterations,
        ccd,
        objects: vec![BoxObject::cube(
            "box",
            0.05,
            0.1,
            Vector3::new(0.5, 0.0, 0.0),
        )],
        ..Default::default()
    };
    let mut plant =
        RapierPlant::<7>::new(&model, HardwareUnit::fr3_unit_1(), config).expect("plant");
    let home = SVector::from(FR3_HOME);
    plant.reset(&home).expect("reset");
    let tau = nominal.gravity_torque(&home);
    // Let the box settle into resting contact.
    for _ in 0..200 {
        plant.step(&tau).expect("step");
    }
    Scene {
        plant,
        nominal,
        tau,
    }
}

/// (name, substeps, iterations, ccd, with a `gravity_torque` call).
fn cases() -> Vec<(String, usize, usize, bool, bool)> {
    let mut out = Vec::new();
    for (k, i) in [(1usize, 4usize), (1, 1), (1, 8), (2, 4), (4, 4)] {
        out.push((format!("step/{k}x{i}"), k, i, false, false));
    }
    out.push(("step+g/1x4".to_string(), 1, 4, false, true));
    out.push(("step/1x4,ccd".to_string(), 1, 4, true, false));
    out
}

fn one_step(s: &mut Scene, with_g: bool) {
    let tau = if with_g {
        s.nominal.gravity_torque(&s.plant.q())
    } else {
        s.tau
    };
    s.plant.step(black_box(&tau)).expect("step");
}

fn report_sim_second() {
    for (name, k, i, ccd, with_g) in cases() {
        let mut s = scene(k, i, ccd);
        let seconds = 5;
        let (a0, b0) = common::counts();
        let mut per_second = Vec::new();
        for _ in 0..seconds {
            let t = Instant::now();
            for _ in 0..1000 {
                one_step(&mut s, with_g);
            }
            per_second.push(t.elapsed().as_secs_f64() * 1e3);
        }
        let (a1, b1) = common::counts();
        per_second.sort_by(f64::total_cmp);
        let median = per_second[per_second.len() / 2];
        let steps = (seconds * 1000) as f64;
        eprintln!(
            "physics_step {name:>20}: {median:.2} ms CPU per simulated second (median of \
             {seconds}; min {:.2}); \
             {:.1} heap allocs ({:.0} B) per step; {} contact points; box z {:.4} m",
            per_second[0],
            (a1 - a0) as f64 / steps,
            (b1 - b0) as f64 / steps,
            s.plant.contact_count(),
            s.plant.object_pose(0).map_or(f64::NAN, |p| p.position.z),
        );
    }
}

fn bench_step(c: &mut Criterion) {
    report_sim_second();
    let mut group = c.benchmark_group("physics_step");
    for (name, k, i, ccd, with_g) in cases() {
        let mut s = scene(k, i, ccd);
        group.bench_function(BenchmarkId::from_parameter(&name), |b| {
            b.iter(|| one_step(&mut s, with_g))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_step);
criterion_main!(benches);
