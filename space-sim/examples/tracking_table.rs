//! The paper's replay table on task demonstrations (module
//! `space_sim::tasks::tracking`): FR3 unit 1 → unit 1 and → unit 2, UR5 →
//! FR3, by commands and by Δp + adapter, mean TCP position error in mm.
//!
//! `cargo run --release -p space-sim --example tracking_table -- [demos-per-task] [seed]`

use space_sim::robots::ArmSpec;
use space_sim::tasks::tracking::{record_demos, replay_demos, TrackingSetup};
use space_sim::{HardwareUnit, RobotKind};

fn main() -> space_sim::Result<()> {
    let mut args = std::env::args().skip(1);
    let per_task = args.next().and_then(|a| a.parse().ok()).unwrap_or(2);
    let seed = args.next().and_then(|a| a.parse().ok()).unwrap_or(0);
    let setup = TrackingSetup {
        episodes_per_task: per_task,
        seed,
        ..Default::default()
    };
    let t0 = std::time::Instant::now();
    let fr3 = record_demos(&setup, RobotKind::Fr3, &ArmSpec::default())?;
    let ur5 = record_demos(&setup, RobotKind::Ur5, &ArmSpec::default())?;
    let u1 = ArmSpec::default();
    let u2 = ArmSpec::default().with_unit(HardwareUnit::fr3_unit_2());
    println!("row                     commands mm   Δp+adapter mm   paper (commands / adapter)");
    for (name, demos, target, paper) in [
        ("FR3 unit 1 → unit 1", &fr3, &u1, "6.3 / –"),
        ("FR3 unit 1 → unit 2", &fr3, &u2, "32.6 / well below"),
        ("UR5 → FR3 unit 1", &ur5, &u1, "116–170 / 15–20"),
    ] {
        let row = replay_demos(&setup, RobotKind::Fr3, target, demos)?;
        println!(
            "{name:<22} {:>12.1} {:>15.1}   {paper}",
            row.commands_mm, row.adapter_mm
        );
        for (task, c, a) in &row.per_episode {
            eprintln!("  {task:<16} {c:>8.1} {a:>8.1}");
        }
    }
    eprintln!("{:.0} s", t0.elapsed().as_secs_f64());
    Ok(())
}
