//! `space record`: scripted-expert demonstrations of a task on a simulated
//! robot (any unit, controller, rate, Kp scale), on a seeded fleet of units,
//! or with the hand-held gripper, written to MCAP.

use crate::engine::Shard;
use crate::flags::{self, typed};
use crate::output::write_results;
use crate::rundir::OutArgs;
use crate::sim::{Robot, RobotArgs, RobotFlag, ARM_FLAGS};
use crate::usage;
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use space_core::dataset::{ChunkCompression, DatasetWriter, Episode, WriterOptions};
use space_core::range::WORKER_THREADS;
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::tasks::record::{
    record_observed, record_scenes, Fleet, LayoutMode, Perturbations, RecordConfig, RecordStats,
    Source,
};
use space_sim::tasks::rollout::SceneTrace;
use space_sim::tasks::{TaskConfig, TaskKind};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Options of `space record`.
#[derive(Debug, Args, Serialize)]
pub struct RecordArgs {
    /// Task.
    #[arg(long, default_value_t = TaskKind::PnpBox, value_parser = typed::<TaskKind>(TaskKind::NAMES))]
    task: TaskKind,
    /// The recording robot (`--robot hand` records with the hand-held gripper).
    #[command(flatten)]
    robot: RobotArgs,
    #[arg(long, help = flags::help("Mass of the task's object, kg; default: the task's",
                                   &TaskConfig::OBJECT_MASS_KG))]
    object_mass_kg: Option<f64>,
    #[arg(long, default_value_t = 10,
          help = flags::help("Successful episodes to keep", &RecordConfig::EPISODES))]
    episodes: usize,
    /// Seed of attempt 0 (attempt i uses seed + i: layout, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Layouts: random (training) or eval (the fixed evaluation layouts).
    #[arg(long, default_value_t = LayoutMode::Random, value_parser = typed::<LayoutMode>(LayoutMode::NAMES))]
    layouts: LayoutMode,
    #[arg(long, help = flags::help(
        "Record on a seeded fleet of this many units around --unit instead of one unit",
        &Fleet::UNITS))]
    fleet: Option<usize>,
    #[arg(long, default_value_t = Fleet::default().spread, help = flags::help(
        "Unit-to-unit spread of the fleet (see HardwareUnit::sample)", &Fleet::SPREAD))]
    fleet_spread: f64,
    /// Seed of the fleet.
    #[arg(long, default_value_t = 0)]
    fleet_seed: u64,
    /// Keep failed episodes (flagged success = false) instead of replacing them.
    #[arg(long)]
    keep_failures: bool,
    #[arg(long, default_value_t = 0.0, help = flags::help(
        "DART-style perturbation segments started per tick (robot sources; 0 = none, \
         0.03 the tested plan: 3-tick pushes of 12 mm / 0.03 rad per tick; perturbed \
         steps are left out of the training loss)", &Perturbations::RATE))]
    perturb_rate: f64,
    #[arg(long, default_value_t = RecordConfig::default().speed_spread, help = flags::help(
        "Per-episode spread of the expert's speed (factor uniform in [1 - s, 1 + s])",
        &RecordConfig::SPEED_SPREAD))]
    speed_spread: f64,
    #[arg(long, help = flags::help(
        "The operator's wrist speed, rad per tick (the expert's orientation turns towards each \
         phase's at most this fast); default: none, the wrist turns as fast as the arm follows \
         the angular command (docs/learner.md)",
        &RecordConfig::WRIST_SPEED))]
    wrist_speed: Option<f64>,
    #[arg(long, help = flags::help("Worker threads; default: all cores", &WORKER_THREADS))]
    threads: Option<usize>,
    /// Record only shard i of n of the episodes, e.g. `0/4`; combine with `space merge`.
    /// `auto` reads it from a Slurm job array (SLURM_ARRAY_TASK_ID, _MIN,
    /// _COUNT), `auto/N` from a Kubernetes Indexed Job (JOB_COMPLETION_INDEX,
    /// N its completions); see deploy/.
    #[arg(long)]
    shard: Option<String>,
    /// MCAP chunk compression: none (fastest to read), lz4 or zstd (smallest).
    #[arg(long, default_value_t = ChunkCompression::None,
          value_parser = typed::<ChunkCompression>(ChunkCompression::NAMES))]
    compression: ChunkCompression,
    /// Do not write demos.mcap, the demonstrations as Foxglove scenes (the
    /// arm's frames, the table, objects, fingers and TCP path, each episode
    /// on its own time range; open it in Foxglove, 3D panel, fixed frame
    /// `base`). About as large as episodes.mcap.
    #[arg(long)]
    no_view: bool,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

#[derive(Debug, Serialize)]
struct RecordResults<'a> {
    args: &'a RecordArgs,
    config: &'a RecordConfig,
    shard: Shard,
    dataset: PathBuf,
    /// demos.mcap, unless --no-view.
    #[serde(skip_serializing_if = "Option::is_none")]
    view: Option<PathBuf>,
    stats: &'a RecordStats,
    success_rate: f64,
    median_completion_s: Option<f64>,
}

/// The episode file inside an output folder, or the file itself.
pub(crate) fn dataset_path(p: &Path) -> PathBuf {
    if p.is_dir() {
        p.join("episodes.mcap")
    } else {
        p.to_path_buf()
    }
}

/// Run `space record`: validate the flags into a configuration, record with
/// a progress spinner, write the episodes and results.json.
pub fn run(args: &RecordArgs) -> Result<()> {
    let (source, arm) = recording_robot(args)?;
    let (config, shard) = record_config(args, source, arm)?;
    let (episodes, scenes, stats) = record_with_progress(args, &config)?;
    write_outputs(args, &config, shard, &episodes, &scenes, &stats)
}

/// The recording source and arm from the robot flags (`--robot hand` takes
/// none of the unit, controller, gains, payload or fleet flags).
fn recording_robot(args: &RecordArgs) -> Result<(Source, ArmSpec)> {
    let hand = args.robot.robot == RobotFlag::Hand;
    let mut robot_args = args.robot.clone();
    if hand {
        if robot_args.unit.is_some()
            || robot_args.controller.is_some()
            || robot_args.kp_scale != 1.0
            || robot_args.payload_kg != 0.0
            || args.fleet.is_some()
        {
            usage!(
                "--robot hand has no unit, controller, gains, payload or fleet: drop those flags"
            );
        }
        robot_args.robot = RobotFlag::Model(Robot::Fr3);
    }
    let (robot, mut arm) = robot_args.spec(args.seed)?;
    if arm.plant != PlantKind::Rapier {
        usage!("--plant nominal has no objects to manipulate: recording needs --plant rapier");
    }
    arm.plant = PlantKind::Rapier;
    let source = if hand {
        Source::HandHeld
    } else {
        match robot {
            Robot::Fr3 => Source::Fr3,
            Robot::Ur5 => Source::Ur5,
        }
    };
    Ok((source, arm))
}

/// The checked configuration of this shard's part of the recording.
fn record_config(args: &RecordArgs, source: Source, arm: ArmSpec) -> Result<(RecordConfig, Shard)> {
    // The spread is checked with or without --fleet.
    let fleet = Fleet {
        units: args.fleet.unwrap_or(Fleet::default().units),
        spread: args.fleet_spread,
        seed: args.fleet_seed,
    };
    let shard = match &args.shard {
        Some(s) => match Shard::from_flag(s, &|k| std::env::var(k).ok()) {
            Ok(s) => s,
            Err(e) => usage!("{e}"),
        },
        None => Shard::default(),
    };
    let threads = match args.threads {
        Some(n) => n,
        None => std::thread::available_parallelism()
            .map_or(2, |n| n.get())
            .min(WORKER_THREADS.max),
    };
    let flag_names = [
        ARM_FLAGS,
        &[
            ("object_mass", "--object-mass-kg"),
            ("episodes", "--episodes"),
            ("threads", "--threads"),
            ("fleet.units", "--fleet"),
            ("fleet.spread", "--fleet-spread"),
            ("perturb.rate", "--perturb-rate"),
            ("speed_spread", "--speed-spread"),
            ("expert.rot_speed", "--wrist-speed"),
        ],
    ]
    .concat();
    let mut config = RecordConfig {
        task: TaskConfig {
            object_mass: args.object_mass_kg,
            ..TaskConfig::new(args.task)
        },
        source,
        arm,
        episodes: args.episodes,
        seed: args.seed,
        layouts: args.layouts,
        fleet: Some(fleet),
        keep_failures: args.keep_failures,
        threads,
        perturb: if args.perturb_rate > 0.0 {
            Perturbations {
                rate: args.perturb_rate,
                ..Perturbations::dart()
            }
        } else {
            Perturbations::NONE
        },
        speed_spread: args.speed_spread,
        expert: space_sim::tasks::expert::ExpertParams {
            rot_speed: args.wrist_speed,
            ..Default::default()
        },
        ..Default::default()
    };
    // The hand-held source records at the policy rate asked for too.
    config.hand.control_rate_hz = config.arm.config.control_rate_hz;
    config.check().map_err(|e| flags::usage(e, &flag_names))?;
    config.fleet = args.fleet.map(|_| fleet);
    // Shard k keeps episodes [start, end) and draws its attempts from a
    // seed range no other shard touches (each recording needs at most
    // 3 N + 10 attempts). In u128: no shard count overflows.
    let part = |k: usize| (args.episodes as u128 * k as u128 / shard.count as u128) as usize;
    let (start, end) = (part(shard.index), part(shard.index + 1));
    if start == end {
        usage!(
            "--shard {}/{}: {} episodes leave this shard empty",
            shard.index,
            shard.count,
            args.episodes
        );
    }
    let span = (3 * args.episodes + 10) as u64;
    config.episodes = end - start;
    config.seed = args
        .seed
        .wrapping_add((shard.index as u64).wrapping_mul(span));
    config.first_episode_id = start as u64;
    Ok((config, shard))
}

/// Create the output folder and record behind a spinner; an error when the
/// expert kept fewer episodes than asked for.
fn record_with_progress(
    args: &RecordArgs,
    config: &RecordConfig,
) -> Result<space_sim::tasks::record::Recorded> {
    args.out
        .resolve("record", args, &["json", "threads", "shard"])?;
    // successful demos of the episodes asked for, with the attempts (the
    // expert's failures are retried) and the time left
    let pb = indicatif::ProgressBar::new(config.episodes as u64);
    pb.set_style(
        indicatif::ProgressStyle::with_template(
            "{msg} [{bar:30}] {pos}/{len} demos, {prefix} attempts ({elapsed}, ETA {eta})",
        )
        .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    pb.set_message(format!(
        "recording {} {}",
        if args.robot.robot == RobotFlag::Hand {
            "hand-held".to_string()
        } else {
            args.robot.robot.to_string()
        },
        args.task
    ));
    pb.set_prefix("0");
    pb.enable_steady_tick(Duration::from_millis(200));
    let attempts = std::sync::atomic::AtomicU64::new(0);
    let on_attempt = |ok| {
        let n = attempts.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
        pb.set_prefix(n.to_string());
        if ok && pb.position() < config.episodes as u64 {
            pb.inc(1);
        }
    };
    let (episodes, scenes, stats) = if args.no_view {
        let (e, s) = record_observed(config, &on_attempt)?;
        (e, vec![], s)
    } else {
        record_scenes(config, &on_attempt)?
    };
    pb.finish_and_clear();
    if episodes.len() < config.episodes {
        anyhow::bail!(
            "the expert succeeded on only {} of {} attempts; {} of {} episodes recorded \
             (pass --keep-failures to keep failed ones)",
            stats.succeeded,
            stats.attempted,
            episodes.len(),
            config.episodes
        );
    }
    Ok((episodes, scenes, stats))
}

/// Write episodes.mcap and results.json, and print the summary.
fn write_outputs(
    args: &RecordArgs,
    config: &RecordConfig,
    shard: Shard,
    episodes: &[Episode],
    scenes: &[SceneTrace],
    stats: &RecordStats,
) -> Result<()> {
    let kind = args.task;
    let dataset = args.out.dir()?.join("episodes.mcap");
    let mut writer = DatasetWriter::create_with(
        &dataset,
        WriterOptions {
            compression: args.compression,
        },
    )?;
    for e in episodes {
        writer.write_episode(e)?;
    }
    writer.finish()?;
    let view = if args.no_view {
        None
    } else {
        let path = args.out.dir()?.join(crate::foxglove::DEMOS_MCAP);
        crate::foxglove::write_view(&path, &crate::foxglove::demos_mcap(episodes, scenes)?)?;
        Some(path)
    };
    let results = RecordResults {
        args,
        config,
        shard,
        dataset: dataset.clone(),
        view: view.clone(),
        stats,
        success_rate: stats.success_rate(),
        median_completion_s: stats.median_completion_s(),
    };
    if let Some(path) = write_results(args.out.dir()?, &results, args.json)? {
        println!(
            "Recorded {} episodes ({} steps) of {kind}: expert success {}/{} attempts, median completion {}, {:.1} s wall.",
            stats.kept,
            stats.steps,
            stats.succeeded,
            stats.attempted,
            stats
                .median_completion_s()
                .map(|t| format!("{t:.1} s"))
                .unwrap_or_else(|| "-".into()),
            stats.wall_time_s
        );
        match &view {
            Some(v) => println!(
                "Wrote {}, {} (open in Foxglove) and {}",
                dataset.display(),
                v.display(),
                path.display()
            ),
            None => println!("Wrote {} and {}", dataset.display(), path.display()),
        }
    }
    Ok(())
}
