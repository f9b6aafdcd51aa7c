#![allow(clippy::type_complexity)] // test helpers return tuples of per-unit results
//! The effect the paper builds on, judged by task success: an FR3 unit 1
//! expert's recorded commands replayed open-loop drift on unit 1 by the
//! run-to-run variation alone (another run seed), track worse on unit 2 and
//! fail at 30 Hz, while its recorded state deltas through an adapter
//! calibrated on the target still succeed everywhere.

use std::sync::OnceLock;

use rand::SeedableRng;
use space_core::calib::CalibParams;
use space_core::dataset::Episode;
use space_core::{ActionAdapter, AdapterParams};
use space_sim::replay::calibrate_at_home;
use space_sim::robots::{ArmSpec, Fr3Arm};
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::record::{replay_commands, replay_deltas, rollout_expert};
use space_sim::tasks::{Task, TaskEnv, TaskKind};
use space_sim::HardwareUnit;

const N: u64 = 3;

fn calibrate(env: &mut TaskEnv<Fr3Arm>) -> ActionAdapter {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let calib = CalibParams::default().check().unwrap();
    let params = AdapterParams::default().check().unwrap();
    let (adapter, _) = calibrate_at_home(env.embodiment_mut(), &calib, params, &mut rng).unwrap();
    adapter
}

/// (command successes, delta successes, mean command error mm, mean delta error mm)
type Replays = (u32, u32, f64, f64);

fn replay_on(task: &Task, eps: &[Episode], spec: &ArmSpec) -> Replays {
    let mut env = TaskEnv::fr3(task.clone(), spec).unwrap();
    let mut adapter = calibrate(&mut env);
    let (mut c, mut d, mut ce, mut de) = (0, 0, 0.0, 0.0);
    for ep in eps {
        let seed = ep.meta.seed + 1000;
        let rc = replay_commands(&mut env, ep, seed).unwrap();
        let rd = replay_deltas(&mut env, ep, &mut adapter, seed).unwrap();
        c += u32::from(rc.success);
        d += u32::from(rd.success);
        ce += rc.error.mean_pos_mm / eps.len() as f64;
        de += rd.error.mean_pos_mm / eps.len() as f64;
    }
    (c, d, ce, de)
}

/// The recorded episodes (once per test binary) and the unit-1 replay.
fn recorded() -> &'static (Vec<Episode>, Replays) {
    static CELL: OnceLock<(Vec<Episode>, Replays)> = OnceLock::new();
    CELL.get_or_init(|| {
        let kind = TaskKind::PnpBox;
        let task = Task::of(kind);
        let mut rec = TaskEnv::fr3(task.clone(), &ArmSpec::default()).unwrap();
        let mut expert = Expert::new(kind, ExpertParams::default());
        let eps: Vec<Episode> = (0..N)
            .map(|s| {
                rec.reset_random(s).unwrap();
                let ep = rollout_expert(&mut rec, &mut expert, s).unwrap();
                assert_eq!(ep.meta.success, Some(true));
                ep
            })
            .collect();
        let unit1 = replay_on(&task, &eps, &ArmSpec::default());
        report("unit 1", unit1);
        (eps, unit1)
    })
}

fn report(name: &str, r: Replays) {
    eprintln!(
        "pnp-box replayed on {name}: commands {}/{N} ({:.1} mm), Δp + adapter {}/{N} ({:.1} mm)",
        r.0, r.2, r.1, r.3
    );
}

/// On `spec`, the commands track worse than on the recording unit (and,
/// `fail`, succeed noticeably less often and err over 3× as much), while
/// the deltas through the target's adapter still succeed and err less than
/// half the commands.
fn check_elsewhere(name: &str, spec: &ArmSpec, fail: bool) {
    let (eps, unit1) = recorded();
    let n = N as u32;
    // On the recording robot the deltas succeed; the commands drift by the
    // run-to-run variation (measured 2/3 succeed, 21 mm).
    assert!(unit1.1 >= n - 1, "{unit1:?}");
    let other = replay_on(&Task::of(TaskKind::PnpBox), eps, spec);
    report(name, other);
    assert!(
        other.2 > unit1.2,
        "commands {} mm vs {} mm",
        other.2,
        unit1.2
    );
    if fail {
        assert!(
            other.0 + 2 <= unit1.0.max(2),
            "commands {} vs {}",
            other.0,
            unit1.0
        );
        assert!(other.2 > 3.0 * unit1.2.max(5.0));
    }
    assert!(other.1 >= n - 1, "deltas {}", other.1);
    assert!(
        other.3 < 0.5 * other.2,
        "deltas {} mm vs commands {} mm",
        other.3,
        other.2
    );
}

#[test]
fn on_unit_2_commands_track_worse_and_deltas_through_the_adapter_succeed() {
    check_elsewhere(
        "unit 2",
        &ArmSpec {
            unit: Some(HardwareUnit::fr3_unit_2()),
            ..Default::default()
        },
        false,
    );
}

#[test]
fn at_30_hz_commands_fail_and_deltas_through_the_adapter_do_not() {
    check_elsewhere("30 Hz", &ArmSpec::default().with_rate_hz(30.0), true);
}
