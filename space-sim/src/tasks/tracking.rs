//! The tracking test of the paper's replay table, on task demonstrations:
//! expert demos recorded on a source robot are replayed on a target robot
//! from the episode's start pose, once by their recorded commands (open
//! loop) and once by their achieved state deltas through an action adapter
//! calibrated on the target (online LMS on). The error is the mean TCP
//! position error relative to the start
//! ([`crate::replay::tracking_error`]), in mm.
//!
//! This is the one measurement in the paper that is physics and not policy,
//! and the simulator's run-to-run and unit-to-unit variation are calibrated
//! against it (space-sim README, "Physics calibration").
//!
//! ```no_run
//! use space_sim::tasks::tracking::{record_demos, replay_demos, TrackingSetup};
//! use space_sim::{robots::ArmSpec, HardwareUnit, RobotKind};
//! let setup = TrackingSetup::default();
//! let demos = record_demos(&setup, RobotKind::Fr3, &ArmSpec::default())?;
//! let target = ArmSpec::default().with_unit(HardwareUnit::fr3_unit_2());
//! let row = replay_demos(&setup, RobotKind::Fr3, &target, &demos)?;
//! println!("unit 1 → unit 2: {:.1} mm by commands, {:.1} mm by Δp + adapter",
//!          row.commands_mm, row.adapter_mm);
//! # Ok::<(), space_sim::Error>(())
//! ```

use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use space_core::calib::CalibParams;
use space_core::dataset::Episode;
use space_core::{RangeSpec, ValidAdapterParams};

use super::record::{record, replay_commands, replay_deltas, LayoutMode, RecordConfig, Source};
use super::{Task, TaskConfig, TaskKind};
use crate::robots::ArmSpec;
use crate::{AnyTaskEnv, Result, RobotKind};

/// What the tracking test records and replays.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrackingSetup {
    /// The tasks whose demos are replayed, in turn. Default all six.
    pub tasks: Vec<TaskKind>,
    /// Demos per task. Default 2, range [`TrackingSetup::EPISODES`] = [1, 100].
    pub episodes_per_task: usize,
    /// Seed of the recordings (training layouts and starts) and of the
    /// target's calibration; the replays use seed + 1 000 003 so a replay
    /// on the recording unit is a different run. Default 0.
    pub seed: u64,
    /// The target's calibration (default M × K = 10 × 50).
    pub calib: CalibParams,
}

impl Default for TrackingSetup {
    fn default() -> Self {
        Self {
            tasks: TaskKind::ALL.to_vec(),
            episodes_per_task: 2,
            seed: 0,
            calib: CalibParams::default(),
        }
    }
}

impl TrackingSetup {
    /// Valid demos per task.
    pub const EPISODES: RangeSpec<usize> = RangeSpec::new(1, 100);
    /// Offset of the replay seeds from the recording seeds.
    pub const REPLAY_SEED_OFFSET: u64 = 1_000_003;
}

/// One source → target row.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrackingRow {
    /// Mean over demos of the mean TCP position error replaying by
    /// commands, mm.
    pub commands_mm: f64,
    /// The same replaying by Δp through the target's adapter, mm.
    pub adapter_mm: f64,
    /// Per demo: (task, commands mm, adapter mm).
    pub per_episode: Vec<(TaskKind, f64, f64)>,
}

/// Expert demos of every task of `setup` on `robot` with `spec` (training
/// layouts: starts drawn from the shared start box), with unique episode
/// ids in task order.
pub fn record_demos(
    setup: &TrackingSetup,
    robot: RobotKind,
    spec: &ArmSpec,
) -> Result<Vec<Episode>> {
    TrackingSetup::EPISODES.check("episodes_per_task", setup.episodes_per_task)?;
    let mut all = Vec::new();
    for (k, task) in setup.tasks.iter().enumerate() {
        let config = RecordConfig {
            task: TaskConfig::new(*task),
            source: match robot {
                RobotKind::Fr3 => Source::Fr3,
                RobotKind::Ur5 => Source::Ur5,
            },
            arm: spec.clone(),
            episodes: setup.episodes_per_task,
            seed: setup.seed.wrapping_add(1000 * k as u64),
            layouts: LayoutMode::Random,
            first_episode_id: all.len() as u64,
            // The paper replays ordinary demos: no DART perturbations, the
            // expert at its nominal speed.
            perturb: super::record::Perturbations::NONE,
            speed_spread: 0.0,
            ..Default::default()
        };
        all.extend(record(&config)?.0);
    }
    Ok(all)
}

/// Replays `demos` (from [`record_demos`]) on `robot` with `spec`, by
/// commands and by Δp through an adapter calibrated on it per task.
pub fn replay_demos(
    setup: &TrackingSetup,
    robot: RobotKind,
    spec: &ArmSpec,
    demos: &[Episode],
) -> Result<TrackingRow> {
    let calib = setup.calib.check()?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(setup.seed ^ 0x7ac4_1a9e);
    let mut row = TrackingRow::default();
    let mut envs: Vec<(TaskKind, AnyTaskEnv, space_core::ActionAdapter)> = Vec::new();
    for ep in demos {
        let kind = TaskKind::parse(&ep.meta.task)?;
        let i = match envs.iter().position(|(k, _, _)| *k == kind) {
            Some(i) => i,
            None => {
                let mut env = AnyTaskEnv::on(robot, Task::of(kind), spec)?;
                let (adapter, _) =
                    env.calibrate(&calib, ValidAdapterParams::default(), &mut rng)?;
                envs.push((kind, env, adapter));
                envs.len() - 1
            }
        };
        let (_, env, adapter) = &mut envs[i];
        let seed = ep.meta.seed.wrapping_add(TrackingSetup::REPLAY_SEED_OFFSET);
        let c = replay_commands(env, ep, seed)?.error.mean_pos_mm;
        let a = replay_deltas(env, ep, adapter, seed)?.error.mean_pos_mm;
        row.per_episode.push((kind, c, a));
    }
    let n = row.per_episode.len().max(1) as f64;
    row.commands_mm = row.per_episode.iter().map(|e| e.1).sum::<f64>() / n;
    row.adapter_mm = row.per_episode.iter().map(|e| e.2).sum::<f64>() / n;
    Ok(row)
}
