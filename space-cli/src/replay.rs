//! `space replay`: the replay tracking test. Record teleoperated episodes on
//! one robot/unit, then replay them on another by their commands and by their
//! state deltas through a freshly calibrated adapter.

use crate::calibrate::spinner;
use crate::flags;
use crate::sim::{with_arm, Robot, RobotArgs};
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use rand::SeedableRng;
use serde::Serialize;
use space_core::calib::CalibParams;
use space_core::dataset::{read_episodes, write_episodes, Episode, EpisodeMeta};
use space_core::{RangeSpec, ValidAdapterParams};
use space_sim::replay::{self, ReplayError, TeleopParams};
use space_sim::robots::ArmSpec;
use space_sim::unit::UnitPreset;
use space_sim::HardwareUnit;
use std::path::PathBuf;

/// Options of `space replay`.
#[derive(Debug, Args, Serialize)]
pub(crate) struct ReplayArgs {
    /// The deployed robot (replays run here).
    #[command(flatten)]
    robot: RobotArgs,
    /// Recording robot as `robot:unit` (robot fr3 or ur5, unit a hardware
    /// unit preset of it; e.g. `ur5:ur5-unit-1`), used unless --dataset is given.
    #[arg(long, default_value = "fr3:fr3-unit-1")]
    from: FromArg,
    /// Replay these recorded episodes (MCAP) instead of recording new ones.
    #[arg(long)]
    dataset: Option<PathBuf>,
    #[arg(long, default_value_t = 5, help = flags::help("Episodes to record", &EPISODES))]
    episodes: usize,
    #[arg(long, default_value_t = 5,
          help = flags::help("Waypoints per recorded episode", &WAYPOINTS))]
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

#[derive(Debug, Clone, Serialize, serde::Deserialize)]
pub(crate) struct EpisodeResult {
    pub(crate) episode_id: u64,
    pub(crate) steps: usize,
    pub(crate) commands: ReplayError,
    pub(crate) deltas_adapter: ReplayError,
}

#[derive(Debug, Serialize)]
struct ReplayResults<'a> {
    args: &'a ReplayArgs,
    mean_commands_mm: f64,
    mean_deltas_adapter_mm: f64,
    episodes: Vec<EpisodeResult>,
}

/// Valid numbers of recorded teleoperation episodes.
const EPISODES: RangeSpec<usize> = RangeSpec::new(1, 1000);
/// Valid numbers of waypoints per episode (drawn up front).
const WAYPOINTS: RangeSpec<usize> = RangeSpec::new(1, 1000);

/// `--from robot[:unit]`: the recording robot and unit (default: its unit 1).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) struct FromArg {
    robot: Robot,
    unit: Option<UnitPreset>,
}

impl std::str::FromStr for FromArg {
    type Err = String;
    fn from_str(s: &str) -> std::result::Result<Self, String> {
        let (robot, unit) = s.split_once(':').unwrap_or((s, ""));
        let robot: Robot = robot
            .parse()
            .map_err(|e| format!("{e} (use ROBOT[:UNIT], e.g. ur5:ur5-unit-1)"))?;
        let unit = if unit.is_empty() {
            None
        } else {
            let u: UnitPreset = unit.parse().map_err(|e| format!("{e}"))?;
            if !u.fits(robot) {
                return Err(format!("{u} is not a unit of the {robot}"));
            }
            Some(u)
        };
        Ok(Self { robot, unit })
    }
}

impl std::fmt::Display for FromArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self.unit {
            Some(u) => write!(f, "{}:{u}", self.robot),
            None => write!(f, "{}", self.robot),
        }
    }
}

impl Serialize for FromArg {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

impl FromArg {
    /// The robot and its unit.
    fn resolve(self) -> (Robot, HardwareUnit) {
        let unit = self.unit.unwrap_or(self.robot.default_unit());
        (self.robot, unit.unit())
    }
}

/// Record `n` teleoperated waypoint episodes on `robot` / `unit`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn record_teleop_episodes(
    robot: Robot,
    unit: &HardwareUnit,
    plant: space_sim::robots::PlantKind,
    n: usize,
    waypoints: usize,
    seed: u64,
    rng: &mut rand_chacha::ChaCha8Rng,
    progress: &dyn Fn(),
) -> Result<Vec<Episode>> {
    let src_spec = ArmSpec::default()
        .with_unit(unit.clone())
        .with_seed(seed.wrapping_add(1))
        .with_plant(plant);
    let mut eps = Vec::new();
    with_arm!(robot, &src_spec, |arm, home| {
        for i in 0..n {
            arm.reset(&home)?;
            let wps = replay::random_waypoints(waypoints, 0.1, rng);
            let meta = EpisodeMeta {
                episode_id: i as u64,
                robot: format!("{robot:?}").to_lowercase(),
                hardware_unit: unit.name.clone(),
                controller: space_sim::controller::Controller::info(arm.controller()),
                task: "teleop-waypoints".into(),
                seed,
                ..Default::default()
            };
            eps.push(replay::record_teleop(
                &mut arm,
                &wps,
                &TeleopParams::default(),
                meta,
            )?);
            progress();
        }
    });
    Ok(eps)
}

/// Calibrate `robot` (`spec`) with `calib`, then replay every episode by its
/// commands and by its state deltas through the adapter.
pub(crate) fn replay_on(
    robot: Robot,
    spec: &ArmSpec,
    episodes: &[Episode],
    calib: &CalibParams,
    rng: &mut rand_chacha::ChaCha8Rng,
    progress: &dyn Fn(),
) -> Result<(Vec<EpisodeResult>, space_core::ActionAdapter)> {
    let calib = calib.check()?;
    Ok(with_arm!(robot, spec, |arm, home| {
        let (mut adapter, _) = replay::calibrate(
            &mut arm,
            &calib,
            ValidAdapterParams::default(),
            rng,
            |a, _| {
                a.reset(&home).map_err(|e| space_core::Error::ArmFault {
                    reason: e.to_string(),
                })
            },
        )?;
        progress();
        let mut out = Vec::new();
        for ep in episodes {
            arm.reset(&home)?;
            let commands = replay::replay_commands(&mut arm, ep)?;
            arm.reset(&home)?;
            let deltas_adapter = replay::replay_deltas(&mut arm, ep, &mut adapter)?;
            out.push(EpisodeResult {
                episode_id: ep.meta.episode_id,
                steps: ep.steps.len(),
                commands,
                deltas_adapter,
            });
            progress();
        }
        (out, adapter)
    }))
}

pub(crate) fn run(args: &ReplayArgs) -> Result<()> {
    let (robot, spec) = args.robot.spec(args.seed)?;
    if args.dataset.is_none() {
        flags::check("--episodes", &EPISODES, args.episodes)?;
        flags::check("--waypoints", &WAYPOINTS, args.waypoints)?;
    }
    let from = args.from.resolve();
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(args.seed);
    let episodes: Vec<Episode> = match &args.dataset {
        Some(path) => read_episodes(path)?,
        None => {
            let (src_robot, src_unit) = from;
            let pb = spinner(args.episodes as u64, "recording");
            let eps = record_teleop_episodes(
                src_robot,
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
        robot,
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
    let json = serde_json::to_string_pretty(&report)?;
    let path = args.out.join("results.json");
    space_core::util::write_atomic(&path, json.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    if args.json {
        println!("{json}");
    } else {
        println!(
            "Replay of {} episode(s) from {} on {} ({}):",
            report.episodes.len(),
            args.dataset
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| args.from.to_string()),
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
