//! Record expert demos of a task on FR3 unit 1, then replay them on other
//! settings (unit 1 with another noise seed, unit 2, 30 Hz, Kp × 0.5 and
//! × 1.5, the UR5) by their commands open-loop and by their Δp through an
//! adapter calibrated on the target, and report task success and tracking
//! error.
//!
//! `cargo run --release -p space-sim --example replay_tasks -- [task] [N]`
use rand::SeedableRng;
use space_core::calib::CalibParams;
use space_core::dataset::Episode;
use space_core::AdapterParams;
use space_sim::arm::SimArm;
use space_sim::controller::AnyController;
use space_sim::replay::calibrate_at_home;
use space_sim::robots::{AnyPlant, ArmSpec};
use space_sim::tasks::expert::{Expert, ExpertParams};
use space_sim::tasks::record::{replay_commands, replay_deltas, rollout_expert};
use space_sim::tasks::{Task, TaskEnv, TaskKind};
use space_sim::HardwareUnit;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let kind = TaskKind::parse(args.get(1).map(String::as_str).unwrap_or("pnp-box")).unwrap();
    let n: u64 = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(6);
    let task = Task::of(kind);
    let mut rec = TaskEnv::fr3(task.clone(), &ArmSpec::default()).unwrap();
    let mut ex = Expert::new(kind, ExpertParams::default());
    let mut eps = Vec::new();
    for s in 0..n {
        rec.reset_random(s).unwrap();
        eps.push(rollout_expert(&mut rec, &mut ex, s).unwrap());
    }
    let targets: Vec<(&str, ArmSpec, bool)> = vec![
        ("fr3-unit-1", ArmSpec::default(), false),
        (
            "fr3-unit-2",
            ArmSpec {
                unit: Some(HardwareUnit::fr3_unit_2()),
                ..Default::default()
            },
            false,
        ),
        ("fr3-30hz", ArmSpec::default().with_rate_hz(30.0), false),
        (
            "fr3-kp0.5",
            ArmSpec {
                kp_scale: 0.5,
                ..Default::default()
            },
            false,
        ),
        (
            "fr3-kp1.5",
            ArmSpec {
                kp_scale: 1.5,
                ..Default::default()
            },
            false,
        ),
        ("ur5", ArmSpec::default(), true),
    ];
    for (name, spec, ur5) in targets {
        let t0 = std::time::Instant::now();
        let (c_ok, d_ok, c_err, d_err) = if ur5 {
            replay_all(&mut TaskEnv::ur5(task.clone(), &spec).unwrap(), &eps)
        } else {
            replay_all(&mut TaskEnv::fr3(task.clone(), &spec).unwrap(), &eps)
        };
        println!(
            "{kind} on {name}: commands {c_ok}/{n} ({:.1} mm), deltas+adapter {d_ok}/{n} ({:.1} mm)  [{:.1} s]",
            c_err / n as f64,
            d_err / n as f64,
            t0.elapsed().as_secs_f64()
        );
    }
}

/// `eps` replayed on `env` by their commands open-loop and by their Δp
/// through an adapter calibrated on its arm (from its home pose): successes
/// by commands and by Δp, and the summed mean position errors (mm) of each.
fn replay_all<const N: usize>(
    env: &mut TaskEnv<SimArm<N, AnyPlant<N>, AnyController<N>>>,
    eps: &[Episode],
) -> (u32, u32, f64, f64) {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
    let calib = CalibParams::default().check().unwrap();
    let params = AdapterParams::default().check().unwrap();
    let (mut adapter, _) =
        calibrate_at_home(env.embodiment_mut(), &calib, params, &mut rng).unwrap();
    let (mut c_ok, mut d_ok, mut c_err, mut d_err) = (0, 0, 0.0, 0.0);
    for ep in eps {
        let c = replay_commands(env, ep, ep.meta.seed + 1000).unwrap();
        let d = replay_deltas(env, ep, &mut adapter, ep.meta.seed + 1000).unwrap();
        c_ok += c.success as u32;
        d_ok += d.success as u32;
        c_err += c.error.mean_pos_mm;
        d_err += d.error.mean_pos_mm;
    }
    (c_ok, d_ok, c_err, d_err)
}
