//! Calibration, recording and replay on simulated robots.
//!
//! - [`calibrate`]: run the `space-core` calibration motion on any arm
//!   (resetting to its home pose before each trajectory) and fit the adapter;
//!   [`calibrate_at_home`] does it on a simulated arm, reset to
//!   [`SimArm::home`].
//! - [`record_teleop`]: a scripted teleoperator that closes the loop in
//!   *command* space through a list of waypoints, as a person would: on a
//!   compliant robot its recorded commands are larger than the motion.
//! - [`replay_commands`] / [`replay_deltas`]: replay a recorded episode on
//!   another robot or unit from its home pose, by the recorded commands or by
//!   the recorded state deltas through the adapter (with online update), and
//!   measure the tracking error against the recorded trajectory.
//!
//! Trajectories are compared *relative to their start* (position offset from
//! the start in the base frame, rotation relative to the start), so a replay
//! on another embodiment whose home pose differs is still comparable.

use nalgebra::Vector3;
use rand::Rng;
use serde::{Deserialize, Serialize};
use space_core::calib::{run_calibration, CalibrationData, ValidCalibParams};
use space_core::dataset::{Episode, EpisodeMeta, Step};
use space_core::{
    ActionAdapter, Arm, CartesianDelta, CommandLimits, Pose, RotationConvention,
    ValidAdapterParams, Vec6,
};

use crate::arm::SimArm;
use crate::controller::Controller;
use crate::plant::JointPlant;
use crate::Result;

/// Run the paper's calibration motion on `arm` and fit the adapter, with
/// parameters checked by [`CalibParams::check`](space_core::calib::CalibParams::check)
/// and [`AdapterParams::check`](space_core::AdapterParams::check).
/// `reset(arm, m)` must put the arm back at its home pose before trajectory `m`.
pub fn calibrate<A, R, F>(
    arm: &mut A,
    calib: &ValidCalibParams,
    adapter: ValidAdapterParams,
    rng: &mut R,
    reset: F,
) -> Result<(ActionAdapter, CalibrationData)>
where
    A: Arm,
    R: Rng + ?Sized,
    F: FnMut(&mut A, usize) -> space_core::Result<()>,
{
    let data = run_calibration(arm, calib, 0.0, rng, reset)?;
    let (a, _fit) = ActionAdapter::calibrate(data.pairs(), adapter)?;
    Ok((a, data))
}

/// [`calibrate`] on a simulated arm, reset to its home pose
/// ([`SimArm::home`]) at rest before each calibration trajectory (a failed
/// reset is an arm fault).
pub fn calibrate_at_home<const N: usize, P, C, R>(
    arm: &mut SimArm<N, P, C>,
    calib: &ValidCalibParams,
    adapter: ValidAdapterParams,
    rng: &mut R,
) -> Result<(ActionAdapter, CalibrationData)>
where
    P: JointPlant<N>,
    C: Controller<N>,
    R: Rng + ?Sized,
{
    let home = arm.home();
    calibrate(arm, calib, adapter, rng, |a, _| {
        a.reset(&home)
            .map_err(|e| space_core::Error::arm_fault("the reset to home", e))
    })
}

/// Waypoint-following teleoperator settings.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TeleopParams {
    /// Proportional gain on the remaining error per tick (dimensionless).
    /// Default 0.5.
    pub gain: f64,
    /// Largest command per tick, m / rad. Default 0.02 m, 0.05 rad.
    pub max_step: [f64; 2],
    /// A waypoint counts as reached within this distance, m. Default 0.005.
    pub tolerance: f64,
    /// Ticks spent at most per waypoint. Default 60.
    pub max_ticks_per_waypoint: usize,
}

impl Default for TeleopParams {
    fn default() -> Self {
        Self {
            gain: 0.5,
            max_step: [0.02, 0.05],
            tolerance: 0.005,
            max_ticks_per_waypoint: 60,
        }
    }
}

/// Random waypoint offsets (base frame) for a teleoperation episode: `n`
/// points within ±`reach` m of the start and ±0.3 rad about z.
pub fn random_waypoints<R: Rng + ?Sized>(n: usize, reach: f64, rng: &mut R) -> Vec<CartesianDelta> {
    (0..n)
        .map(|_| {
            CartesianDelta::new(
                Vector3::new(
                    rng.random_range(-reach..reach),
                    rng.random_range(-reach..reach),
                    rng.random_range(-reach * 0.5..reach * 0.5),
                ),
                Vector3::new(0.0, 0.0, rng.random_range(-0.3..0.3)),
            )
        })
        .collect()
}

/// Teleoperate `arm` through `waypoints` (offsets from the start pose) and
/// record the episode: the pose at every tick and the executed command.
pub fn record_teleop<A: Arm>(
    arm: &mut A,
    waypoints: &[CartesianDelta],
    params: &TeleopParams,
    meta: EpisodeMeta,
) -> Result<Episode> {
    let start = arm.tcp_to_base();
    let lim = CommandLimits {
        lin_max: params.max_step[0],
        ang_max: params.max_step[1],
    };
    let mut steps = Vec::new();
    let mut t_ns = 0;
    for wp in waypoints {
        let goal = start.apply_delta(wp);
        for _ in 0..params.max_ticks_per_waypoint {
            let p = arm.tcp_to_base();
            if (p.position - goal.position).norm() < params.tolerance {
                break;
            }
            let u = lim.clamp(&(p.delta_to(&goal).to_rotvec6() * params.gain));
            let tick = arm.step(&u, 0.0)?;
            steps.push(Step {
                timestamp_ns: t_ns,
                tcp_to_base: p,
                gripper_width: tick.gripper_width,
                gripper_target: 0.0,
                command: Some(tick.executed),
                joint_positions: Vec::new(),
                task_obs: Vec::new(),
            });
            t_ns = tick.timestamp_ns;
        }
    }
    // The final pose, with a zero command (nothing executed after it).
    steps.push(Step {
        timestamp_ns: t_ns,
        tcp_to_base: arm.tcp_to_base(),
        gripper_width: 0.0,
        gripper_target: 0.0,
        command: Some(Vec6::zeros()),
        joint_positions: Vec::new(),
        task_obs: Vec::new(),
    });
    let meta = EpisodeMeta {
        rotation_convention: RotationConvention::RotationVector,
        control_rate_hz: arm.control_rate_hz(),
        ..meta
    };
    Ok(Episode::new(meta, steps))
}

/// Tracking error of a replay against the recorded trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[must_use]
pub struct ReplayError {
    /// Mean position error over the steps, mm.
    pub mean_pos_mm: f64,
    /// Largest position error, mm.
    pub max_pos_mm: f64,
    /// Mean rotation error, degrees.
    pub mean_rot_deg: f64,
    /// Steps compared.
    pub steps: usize,
}

/// Compare trajectories relative to their starts.
pub fn tracking_error(recorded: &[Pose], replayed: &[Pose]) -> ReplayError {
    let n = recorded.len().min(replayed.len());
    if n == 0 {
        return ReplayError::default();
    }
    let (r0, p0) = (recorded[0], replayed[0]);
    let (mut sum, mut max, mut rot) = (0.0, 0.0f64, 0.0);
    for t in 0..n {
        let a = r0.delta_to(&recorded[t]);
        let b = p0.delta_to(&replayed[t]);
        let e = (a.lin - b.lin).norm();
        sum += e;
        max = max.max(e);
        rot += a.rotation().angle_to(&b.rotation());
    }
    ReplayError {
        mean_pos_mm: sum / n as f64 * 1e3,
        max_pos_mm: max * 1e3,
        mean_rot_deg: rot / n as f64 * 180.0 / std::f64::consts::PI,
        steps: n,
    }
}

fn commands_rotvec(ep: &Episode) -> impl Iterator<Item = Vec6> + '_ {
    let conv = ep.meta.rotation_convention;
    ep.steps.iter().map(move |s| {
        s.command
            .map(|c| CartesianDelta::from_vector(&c, conv).to_rotvec6())
            .unwrap_or_else(Vec6::zeros)
    })
}

/// Replay the recorded commands open-loop on `arm` (already at its start).
pub fn replay_commands<A: Arm>(arm: &mut A, ep: &Episode) -> Result<ReplayError> {
    let poses = replay_commands_poses(arm, ep)?;
    let recorded: Vec<Pose> = ep.poses().copied().collect();
    Ok(tracking_error(&recorded, &poses))
}

/// [`replay_commands`], returning the replayed TCP poses (start included).
pub fn replay_commands_poses<A: Arm>(arm: &mut A, ep: &Episode) -> Result<Vec<Pose>> {
    let mut poses = vec![arm.tcp_to_base()];
    for u in commands_rotvec(ep).take(ep.steps.len().saturating_sub(1)) {
        poses.push(arm.step(&u, 0.0)?.tcp_to_base);
    }
    Ok(poses)
}

/// Position error per step of `replayed` against `recorded`, both relative
/// to their starts, m.
pub fn tracking_error_trace(recorded: &[Pose], replayed: &[Pose]) -> Vec<f64> {
    let (Some(r0), Some(p0)) = (recorded.first(), replayed.first()) else {
        return Vec::new();
    };
    recorded
        .iter()
        .zip(replayed)
        .map(|(r, p)| (r0.delta_to(r).lin - p0.delta_to(p).lin).norm())
        .collect()
}

/// Replay the recorded state deltas through `adapter` (reset first, online
/// update after every tick) on `arm` (already at its start).
pub fn replay_deltas<A: Arm>(
    arm: &mut A,
    ep: &Episode,
    adapter: &mut ActionAdapter,
) -> Result<ReplayError> {
    let poses = replay_deltas_poses(arm, ep, adapter)?;
    let recorded: Vec<Pose> = ep.poses().copied().collect();
    Ok(tracking_error(&recorded, &poses))
}

/// [`replay_deltas`], returning the replayed TCP poses (start included).
pub fn replay_deltas_poses<A: Arm>(
    arm: &mut A,
    ep: &Episode,
    adapter: &mut ActionAdapter,
) -> Result<Vec<Pose>> {
    adapter.reset();
    let recorded: Vec<Pose> = ep.poses().copied().collect();
    let mut poses = vec![arm.tcp_to_base()];
    for w in recorded.windows(2) {
        let target = w[0].delta_to(&w[1]).to_rotvec6();
        let p = arm.tcp_to_base();
        let u = adapter.command(&target);
        let tick = arm.step(&u, 0.0)?;
        adapter.observe(&p.delta_to(&tick.tcp_to_base).to_rotvec6(), &tick.executed);
        poses.push(tick.tcp_to_base);
    }
    Ok(poses)
}
