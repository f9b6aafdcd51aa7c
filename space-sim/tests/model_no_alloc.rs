//! The nominal model's FK, Jacobian, mass matrix, gravity, Coriolis and
//! inverse-dynamics calls do not allocate: the counting global allocator of
//! `space-testkit` (this test binary only) sees no allocation on the calling
//! thread during them.

use std::hint::black_box;

use nalgebra::SVector;
use space_sim::model::{GripperInertia, NominalModel, RobotModel};
use space_testkit::alloc::{allocations_during, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

fn exercise<const N: usize>(model: &NominalModel<N>, q: SVector<f64, N>) -> usize {
    let qd = SVector::<f64, N>::repeat(0.3);
    let qdd = SVector::<f64, N>::repeat(-0.2);
    let tcp = model.tcp();
    allocations_during(|| {
        for _ in 0..10 {
            black_box(model.tcp_pose(black_box(&q)));
            black_box(model.flange_pose(&q));
            black_box(model.link_poses(&q));
            black_box(model.frame_pose(&q, &tcp));
            black_box(model.tcp_jacobian(&q));
            black_box(model.flange_jacobian(&q));
            black_box(model.tcp_pose_and_jacobian(&q));
            black_box(model.mass_matrix(&q));
            black_box(model.gravity_torque(&q));
            black_box(model.coriolis(&q, &qd));
            black_box(model.inverse_dynamics(&q, &qd, &qdd));
            black_box(model.kinetic_energy(&q, &qd));
            black_box(model.potential_energy(&q));
        }
    })
}

#[test]
fn nominal_model_calls_do_not_allocate() {
    let fr3 = RobotModel::fr3()
        .unwrap()
        .nominal::<7>(GripperInertia::Included)
        .unwrap();
    let ur5 = RobotModel::ur5()
        .unwrap()
        .nominal::<6>(GripperInertia::Included)
        .unwrap();
    // The counter works.
    assert!(allocations_during(|| drop(black_box(vec![1u8; 16]))) > 0);
    assert_eq!(exercise(&fr3, SVector::repeat(0.1)), 0);
    assert_eq!(exercise(&ur5, SVector::repeat(-0.4)), 0);
}
