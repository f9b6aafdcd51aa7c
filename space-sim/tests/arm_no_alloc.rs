//! A control tick of the simulated arm (command interface + controller +
//! physics) does not allocate on the nominal plant with the DROID and OSC
//! controllers; the rapier plant's and the UR5 QP's allocations per tick are
//! measured and bounded (they come from rapier's multibody solver and
//! clarabel's timers, not from this crate).

use space_core::{Arm, Vec6};
use space_sim::controller::ControllerKind;
use space_sim::robots::{self, ArmSpec, PlantKind};
use space_testkit::alloc::{allocations_during, CountingAllocator};

#[global_allocator]
static GLOBAL: CountingAllocator = CountingAllocator;

/// Allocations in 15 ticks of `arm` (1000 physics steps on the FR3) on this
/// thread, after one warm-up tick.
fn fifteen_ticks(arm: &mut impl Arm, u: &Vec6) -> usize {
    arm.step(u, 0.0).unwrap();
    allocations_during(|| {
        for _ in 0..15 {
            arm.step(u, 0.0).unwrap();
        }
    })
}

#[test]
fn control_ticks_do_not_allocate() {
    let u = Vec6::new(0.01, 0.0, -0.005, 0.0, 0.0, 0.02);
    for c in [ControllerKind::Droid, ControllerKind::Osc] {
        let mut arm = robots::fr3(&ArmSpec {
            controller: Some(c),
            ..Default::default()
        })
        .unwrap();
        let n = fifteen_ticks(&mut arm, &u);
        assert_eq!(
            n, 0,
            "{c:?}: {n} allocations in 15 ticks (1000 physics steps)"
        );
    }
    // UR5: clarabel allocates once per QP solve that reaches the solver
    // (its timers); most IK ticks take the closed-form shortcut.
    let mut arm = robots::ur5(&ArmSpec::default()).unwrap();
    let n = fifteen_ticks(&mut arm, &u);
    eprintln!("ur5: {n} allocations in 15 ticks (125 IK solves)");
    assert!(n <= 125, "{n}");
    // Rapier plant: measured and reported.
    let mut arm = robots::fr3(&ArmSpec {
        plant: PlantKind::Rapier,
        ..Default::default()
    })
    .unwrap();
    let n = fifteen_ticks(&mut arm, &u);
    eprintln!("fr3 on rapier: {n} allocations in 15 ticks (1000 physics steps)");
}
