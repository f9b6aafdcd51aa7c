//! `space replay`: the replay tracking test. Record teleoperated episodes on
//! one robot/unit, then replay them on another by their commands and by their
//! state deltas through a freshly calibrated adapter.

use crate::output::{spinner, write_results};
use crate::sim::{Robot, RobotArgs};
use crate::teleop::{record_teleop_episodes, replay_on, EpisodeResult};
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use rand::SeedableRng;
use serde::Serialize;
use space_core::calib::CalibParams;
use space_core::dataset::{read_episodes, write_episodes, Episode};
use space_sim::HardwareUnit;
use std::path::PathBuf;

/// Options of `space replay`.
#[derive(Debug, Args, Serialize)]
pub struct ReplayArgs {
    /// The deployed robot (replays run here).
    #[command(flatten)]
    robot: RobotArgs,
    /// Recording robot as `robot:unit` (e.g. `ur5:ur5-unit-1`), used unless --dataset is given.
    #[arg(long, default_value = "fr3:fr3-unit-1")]
    from: String,
    /// Replay these recorded episodes (MCAP) instead of recording new ones.
    #[arg(long)]
    dataset: Option<PathBuf>,
    /// Episodes to record.
    #[arg(long, default_value_t = 5)]
    episodes: usize,
    /// Waypoints per recorded episode.
    #[arg(long, default_value_t = 5)]
    waypoints: usize,
    /// Seed (waypoints, calibration, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Output folder.
    #[arg(long, default_value = "out/replay")]
    out: PathBuf,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct ReplayResults<'a> {
    args: &'a ReplayArgs,
    mean_commands_mm: f64,
    mean_deltas_adapter_mm: f64,
    episodes: Vec<EpisodeResult>,
}

fn parse_from(from: &str) -> Result<(Robot, HardwareUnit)> {
    let (robot, unit) = from.split_once(':').unwrap_or((from, ""));
    let robot = match robot {
        "fr3" => Robot::Fr3,
        "ur5" => Robot::Ur5,
        other => usage!("--from: unknown robot `{other}`: use fr3:<unit> or ur5:<unit>"),
    };
    let unit = if unit.is_empty() {
        match robot {
            Robot::Fr3 => HardwareUnit::fr3_unit_1(),
            Robot::Ur5 => HardwareUnit::ur5_unit_1(),
        }
    } else {
        match HardwareUnit::preset(unit) {
            Ok(u) => u,
            Err(e) => usage!("--from: {e}"),
        }
    };
    Ok((robot, unit))
}

/// Run `space replay`.
pub fn run(args: &ReplayArgs) -> Result<()> {
    let (robot, spec) = args.robot.spec(args.seed)?;
    if args.dataset.is_none() && args.episodes == 0 {
        usage!("--episodes must be at least 1");
    }
    if args.dataset.is_none() && args.waypoints == 0 {
        usage!("--waypoints must be at least 1");
    }
    let from = parse_from(&args.from)?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let episodes: Vec<Episode> = match &args.dataset {
        Some(path) => read_episodes(path)?,
        None => {
            let (src_robot, src_unit) = from;
            let pb = spinner(args.episodes as u64, "recording");
            let eps = record_teleop_episodes(
                src_robot.into(),
                &src_unit,
                spec.plant,
                args.episodes,
                args.waypoints,
                args.seed,
                &mut rng,
                &|| pb.inc(1),
            )?;
            pb.finish_and_clear();
            write_episodes(args.out.join("recorded.mcap"), &eps)?;
            eps
        }
    };
    if episodes.is_empty() {
        usage!("the dataset holds no episodes");
    }
    let pb = spinner(episodes.len() as u64 + 1, "replaying");
    let (results, adapter) = replay_on(
        robot.into(),
        &spec,
        &episodes,
        &CalibParams::default(),
        &mut rng,
        &|| pb.inc(1),
    )?;
    adapter.save(&args.out.join("adapter.json"))?;
    pb.finish_and_clear();
    let n = results.len() as f64;
    let report = ReplayResults {
        args,
        mean_commands_mm: results.iter().map(|r| r.commands.mean_pos_mm).sum::<f64>() / n,
        mean_deltas_adapter_mm: results
            .iter()
            .map(|r| r.deltas_adapter.mean_pos_mm)
            .sum::<f64>()
            / n,
        episodes: results,
    };
    if write_results(&args.out, &report, args.json)?.is_some() {
        println!(
            "Replay of {} episode(s) from {} on {} ({}):",
            report.episodes.len(),
            args.dataset
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| args.from.clone()),
            args.robot.robot,
            spec.unit
                .as_ref()
                .map(|u| u.name.as_str())
                .unwrap_or("unit 1"),
        );
        println!("| episode | steps | commands: mean / max pos err (mm) | Δp + adapter: mean / max (mm) |");
        println!("|---|---|---|---|");
        for r in &report.episodes {
            println!(
                "| {} | {} | {:.1} / {:.1} | {:.1} / {:.1} |",
                r.episode_id,
                r.steps,
                r.commands.mean_pos_mm,
                r.commands.max_pos_mm,
                r.deltas_adapter.mean_pos_mm,
                r.deltas_adapter.max_pos_mm
            );
        }
        println!(
            "mean: commands {:.1} mm, Δp + adapter {:.1} mm. Wrote {}/results.json",
            report.mean_commands_mm,
            report.mean_deltas_adapter_mm,
            args.out.display()
        );
    }
    Ok(())
}
