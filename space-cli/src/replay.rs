//! `space replay`: the replay tracking test. Record expert task demos (the
//! paper's protocol, default) or teleoperated waypoint episodes on one
//! robot/unit, then replay them on another from each episode's start pose by
//! their commands and by their state deltas through a freshly calibrated
//! adapter (`space_sim::tasks::tracking`).

use crate::flags;
use crate::output::{spinner, write_results};
use crate::rundir::OutArgs;
use crate::sim::{adapter_setup, Robot, RobotArgs};
use crate::teleop::{record_teleop_episodes, replay_on, EpisodeResult};
use crate::usage;
use anyhow::Result;
use clap::Args;
use rand::SeedableRng;
use serde::Serialize;
use space_core::adapter::{AdapterFile, AdapterProvenance, CalibrationRecord, FitRecord};
use space_core::calib::CalibParams;
use space_core::dataset::{read_episodes, write_episodes, Episode};
use space_core::RangeSpec;
use space_sim::unit::UnitPreset;
use space_sim::HardwareUnit;
use std::path::PathBuf;

/// Options of `space replay`.
#[derive(Debug, Args, Serialize)]
pub struct ReplayArgs {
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
    /// What to record: `tasks` (expert demos of every task from the shared
    /// start box; --episodes per task) or `teleop` (random waypoints from home).
    #[arg(long, default_value = "tasks", value_parser = ["tasks", "teleop"])]
    source: String,
    #[arg(long, default_value_t = 2,
          help = flags::help("Episodes to record (per task with --source tasks)", &EPISODES))]
    episodes: usize,
    #[arg(long, default_value_t = 5,
          help = flags::help("Waypoints per recorded episode (--source teleop)", &WAYPOINTS))]
    waypoints: usize,
    /// Seed (waypoints, calibration, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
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

/// Valid numbers of recorded teleoperation episodes.
const EPISODES: RangeSpec<usize> = RangeSpec::new(1, 100);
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

/// `space replay --source tasks`: task demos recorded (or read) and
/// replayed through `space_sim::tasks::tracking`.
fn run_tasks(args: &ReplayArgs, robot: Robot, spec: &space_sim::robots::ArmSpec) -> Result<()> {
    use space_sim::tasks::tracking::{record_demos, replay_demos, TrackingSetup};
    let setup = TrackingSetup {
        episodes_per_task: args.episodes,
        seed: args.seed,
        ..Default::default()
    };
    let demos = match &args.dataset {
        Some(path) => read_episodes(path)?,
        None => {
            let (src_robot, src_unit) = args.from.resolve();
            let pb = spinner(0, "recording task demos");
            let src = space_sim::robots::ArmSpec {
                plant: space_sim::robots::PlantKind::Rapier,
                ..Default::default()
            }
            .with_unit(src_unit);
            let eps = record_demos(&setup, src_robot, &src)?;
            pb.finish_and_clear();
            write_episodes(args.out.dir()?.join("recorded.mcap"), &eps)?;
            eps
        }
    };
    if demos.is_empty() {
        usage!("the dataset holds no episodes");
    }
    let pb = spinner(0, "calibrating and replaying");
    let row = replay_demos(&setup, robot, spec, &demos)?;
    pb.finish_and_clear();
    #[derive(Serialize)]
    struct TaskReplay<'a> {
        args: &'a ReplayArgs,
        mean_commands_mm: f64,
        mean_deltas_adapter_mm: f64,
        episodes: &'a [(space_sim::tasks::TaskKind, f64, f64)],
    }
    let report = TaskReplay {
        args,
        mean_commands_mm: row.commands_mm,
        mean_deltas_adapter_mm: row.adapter_mm,
        episodes: &row.per_episode,
    };
    if write_results(args.out.dir()?, &report, args.json)?.is_some() {
        println!(
            "Replay of {} task demo(s) from {} on {}:",
            row.per_episode.len(),
            args.recorded_from(),
            args.robot.robot,
        );
        println!("| task | commands: mean pos err (mm) | Δp + adapter (mm) |");
        println!("|---|---|---|");
        for (task, c, a) in &row.per_episode {
            println!("| {task} | {c:.1} | {a:.1} |");
        }
        println!(
            "mean: commands {:.1} mm, Δp + adapter {:.1} mm. Wrote {}/results.json",
            row.commands_mm,
            row.adapter_mm,
            args.out.dir()?.display()
        );
    }
    Ok(())
}

impl ReplayArgs {
    /// Where the replayed episodes come from: the dataset or the recording robot.
    fn recorded_from(&self) -> String {
        self.dataset
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_else(|| self.from.to_string())
    }
}

/// Run `space replay`.
pub fn run(args: &ReplayArgs) -> Result<()> {
    let (robot, spec) = args.robot.spec(args.seed)?;
    match &args.dataset {
        None => {
            flags::check("--episodes", &EPISODES, args.episodes)?;
            flags::check("--waypoints", &WAYPOINTS, args.waypoints)?;
        }
        // a dataset that cannot be opened fails before a run folder is made
        Some(path) => drop(
            std::fs::File::open(path).map_err(|e| space_core::Error::Io {
                path: path.clone(),
                source: e,
            })?,
        ),
    }
    if args.source == "tasks" {
        args.out.resolve("replay", args, &["json"])?;
        let spec = space_sim::robots::ArmSpec {
            plant: space_sim::robots::PlantKind::Rapier,
            ..spec
        };
        return run_tasks(args, robot, &spec);
    }
    let from = args.from.resolve();
    args.out.resolve("replay", args, &["json"])?;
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
            write_episodes(args.out.dir()?.join("recorded.mcap"), &eps)?;
            eps
        }
    };
    if episodes.is_empty() {
        usage!("the dataset holds no episodes");
    }
    let pb = spinner(episodes.len() as u64 + 1, "replaying");
    let calib = CalibParams::default();
    let (results, adapter, fit) =
        replay_on(robot, &spec, &episodes, &calib, &mut rng, &|| pb.inc(1))?;
    let provenance = AdapterProvenance {
        calibrated_on: adapter_setup(robot, &spec),
        calibration: CalibrationRecord {
            pattern: calib.pattern,
            trajectories: calib.trajectories,
            steps: calib.steps,
            seed: args.seed,
        },
        fit: FitRecord::of(&fit),
    };
    AdapterFile::new(adapter, Some(provenance)).save(&args.out.dir()?.join("adapter.json"))?;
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
    if write_results(args.out.dir()?, &report, args.json)?.is_some() {
        println!(
            "Replay of {} episode(s) from {} on {} ({}):",
            report.episodes.len(),
            args.recorded_from(),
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
            args.out.dir()?.display()
        );
    }
    Ok(())
}
