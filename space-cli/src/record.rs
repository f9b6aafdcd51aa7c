//! `space record`: scripted-expert demonstrations of a task on a simulated
//! robot (any unit, controller, rate, Kp scale), on a seeded fleet of units,
//! or with the hand-held gripper, written to MCAP.

use crate::engine::Shard;
use crate::output::write_results;
use crate::sim::RobotArgs;
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use space_core::dataset::{ChunkCompression, DatasetWriter, WriterOptions};
use space_sim::robots::PlantKind;
use space_sim::tasks::record::{record, Fleet, LayoutMode, RecordConfig, RecordStats, Source};
use space_sim::tasks::{TaskConfig, TaskKind};
use std::path::{Path, PathBuf};
use std::time::Duration;

/// Options of `space record`.
#[derive(Debug, Args, Serialize)]
pub struct RecordArgs {
    /// Task: pnp-box, stack, sweep, marker-to-cup, marker-from-cup, pnp-bowl.
    #[arg(long, default_value = "pnp-box")]
    task: String,
    /// The recording robot (`--robot hand` records with the hand-held gripper).
    #[command(flatten)]
    robot: RobotArgs,
    /// Mass of the task's object, kg; default: the task's.
    #[arg(long)]
    object_mass_kg: Option<f64>,
    /// Successful episodes to keep.
    #[arg(long, default_value_t = 10)]
    episodes: usize,
    /// Seed of attempt 0 (attempt i uses seed + i: layout, sensor noise).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Layouts: random (training) or eval (the fixed evaluation layouts).
    #[arg(long, default_value = "random")]
    layouts: String,
    /// Record on a seeded fleet of this many units around --unit instead of one unit.
    #[arg(long)]
    fleet: Option<usize>,
    /// Unit-to-unit spread of the fleet (see HardwareUnit::sample).
    #[arg(long, default_value_t = 0.3)]
    fleet_spread: f64,
    /// Seed of the fleet.
    #[arg(long, default_value_t = 0)]
    fleet_seed: u64,
    /// Keep failed episodes (flagged success = false) instead of replacing them.
    #[arg(long)]
    keep_failures: bool,
    /// Worker threads; default: all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Record only shard i of n of the episodes, e.g. `0/4`; combine with `space merge`.
    #[arg(long)]
    shard: Option<String>,
    /// MCAP chunk compression: none (fastest to read), lz4 or zstd (smallest).
    #[arg(long, default_value = "none")]
    compression: String,
    /// Output folder: episodes.mcap and results.json.
    #[arg(long, default_value = "out/record")]
    out: PathBuf,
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

/// Run `space record`.
pub fn run(args: &RecordArgs) -> Result<()> {
    let kind = match TaskKind::parse(&args.task) {
        Ok(k) => k,
        Err(e) => usage!("--task: {e}"),
    };
    let hand = args.robot.robot == "hand";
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
        robot_args.robot = "fr3".into();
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
            crate::sim::Robot::Fr3 => Source::Fr3,
            crate::sim::Robot::Ur5 => Source::Ur5,
        }
    };
    let layouts = match args.layouts.as_str() {
        "random" => LayoutMode::Random,
        "eval" => LayoutMode::Eval,
        other => usage!("unknown --layouts `{other}`: use random or eval"),
    };
    if args.episodes == 0 {
        usage!("--episodes must be at least 1");
    }
    let compression = match args.compression.as_str() {
        "none" => ChunkCompression::None,
        "lz4" => ChunkCompression::Lz4,
        "zstd" => ChunkCompression::Zstd,
        other => usage!("unknown --compression `{other}`: use none, lz4 or zstd"),
    };
    if let Some(m) = args.object_mass_kg {
        if !(m.is_finite() && m > 0.0 && m <= 5.0) {
            usage!("--object-mass-kg must be in (0, 5], got {m}");
        }
    }
    if !(args.fleet_spread.is_finite() && (0.0..=1.0).contains(&args.fleet_spread)) {
        usage!(
            "--fleet-spread must be in [0, 1], got {}",
            args.fleet_spread
        );
    }
    let fleet = match args.fleet {
        Some(0) => usage!("--fleet needs at least one unit"),
        Some(units) => Some(Fleet {
            units,
            spread: args.fleet_spread,
            seed: args.fleet_seed,
        }),
        None => None,
    };
    let shard = match &args.shard {
        Some(s) => match Shard::parse(s) {
            Ok(s) => s,
            Err(e) => usage!("{e}"),
        },
        None => Shard::default(),
    };
    let threads = match args.threads {
        Some(0) => usage!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(2, |n| n.get()),
    };
    // Shard k keeps episodes [start, end) and draws its attempts from a
    // seed range no other shard touches (each recording needs at most
    // 3 N + 10 attempts).
    let start = args.episodes * shard.index / shard.count;
    let end = args.episodes * (shard.index + 1) / shard.count;
    if start == end {
        usage!(
            "--shard {}/{}: {} episodes leave this shard empty",
            shard.index,
            shard.count,
            args.episodes
        );
    }
    let span = (3 * args.episodes + 10) as u64;
    let config = RecordConfig {
        task: TaskConfig {
            object_mass: args.object_mass_kg,
            ..TaskConfig::new(kind)
        },
        source,
        arm,
        episodes: end - start,
        seed: args.seed.wrapping_add(shard.index as u64 * span),
        layouts,
        fleet,
        keep_failures: args.keep_failures,
        threads,
        first_episode_id: start as u64,
        ..Default::default()
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let pb = indicatif::ProgressBar::new_spinner();
    pb.set_message(format!(
        "recording {} {} episodes of {}",
        end - start,
        if hand {
            "hand-held"
        } else {
            args.robot.robot.as_str()
        },
        kind
    ));
    pb.enable_steady_tick(Duration::from_millis(200));
    let (episodes, stats) = record(&config)?;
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
    let dataset = args.out.join("episodes.mcap");
    let mut writer = DatasetWriter::create_with(&dataset, WriterOptions { compression })?;
    for e in &episodes {
        writer.write_episode(e)?;
    }
    writer.finish()?;
    let results = RecordResults {
        args,
        config: &config,
        shard,
        dataset: dataset.clone(),
        stats: &stats,
        success_rate: stats.success_rate(),
        median_completion_s: stats.median_completion_s(),
    };
    if let Some(path) = write_results(&args.out, &results, args.json)? {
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
        println!("Wrote {} and {}", dataset.display(), path.display());
    }
    Ok(())
}
