//! The replay tracking test on either arm: record teleoperated waypoint
//! episodes on one robot/unit ([`record_teleop_episodes`]) and replay them on
//! another by their commands and by their state deltas through a freshly
//! calibrated adapter ([`replay_on`]). Used by `space replay` and by the
//! `replay`, `calib-traj` and `alternatives` experiments.

use anyhow::Result;
use serde::{Deserialize, Serialize};
use space_core::calib::{run_calibration, CalibParams};
use space_core::dataset::{Episode, EpisodeMeta};
use space_core::{ActionAdapter, CalibrationFit, ValidAdapterParams};
use space_sim::replay::{self, ReplayError, TeleopParams};
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::{AnyArm, HardwareUnit, RobotKind};

/// One episode replayed both ways.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct EpisodeResult {
    /// The recorded episode's id.
    pub episode_id: u64,
    /// Its length, ticks.
    pub steps: usize,
    /// Tracking error replayed by its commands.
    pub commands: ReplayError,
    /// Tracking error replayed by its state deltas through the adapter.
    pub deltas_adapter: ReplayError,
}

/// Record `n` teleoperated episodes of `waypoints` random waypoints each on
/// `robot` / `unit` (sensor seed `seed + 1`), each from the home pose;
/// `progress` is called after each.
#[allow(clippy::too_many_arguments)]
pub fn record_teleop_episodes(
    robot: RobotKind,
    unit: &HardwareUnit,
    plant: PlantKind,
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
    let mut arm = AnyArm::new(robot, &src_spec)?;
    let mut eps = Vec::new();
    for i in 0..n {
        arm.reset_home()?;
        let wps = replay::random_waypoints(waypoints, 0.1, rng);
        let meta = EpisodeMeta {
            episode_id: i as u64,
            robot: robot.name().into(),
            hardware_unit: unit.name.clone(),
            controller: arm.controller_info(),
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
    Ok(eps)
}

/// Calibrate `robot` (`spec`) with `calib`, then replay every episode from
/// the home pose by its commands and by its state deltas through the
/// adapter (which keeps learning online across the episodes). Returns the
/// per-episode errors, the adapter as it ends and its calibration fit.
pub fn replay_on(
    robot: RobotKind,
    spec: &ArmSpec,
    episodes: &[Episode],
    calib: &CalibParams,
    rng: &mut rand_chacha::ChaCha8Rng,
    progress: &dyn Fn(),
) -> Result<(Vec<EpisodeResult>, ActionAdapter, CalibrationFit)> {
    let calib = calib.check()?;
    let mut arm = AnyArm::new(robot, spec)?;
    // `space_sim::replay::calibrate`, keeping the fit.
    let data = run_calibration(&mut arm, &calib, 0.0, rng, |a, _| {
        a.reset_home()
            .map_err(|e| space_core::Error::arm_fault("the reset to home", e))
    })?;
    let (mut adapter, fit) = ActionAdapter::calibrate(data.pairs(), ValidAdapterParams::default())?;
    progress();
    let mut out = Vec::new();
    for ep in episodes {
        arm.reset_home()?;
        let commands = replay::replay_commands(&mut arm, ep)?;
        arm.reset_home()?;
        let deltas_adapter = replay::replay_deltas(&mut arm, ep, &mut adapter)?;
        out.push(EpisodeResult {
            episode_id: ep.meta.episode_id,
            steps: ep.steps.len(),
            commands,
            deltas_adapter,
        });
        progress();
    }
    Ok((out, adapter, fit))
}
