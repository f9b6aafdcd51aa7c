//! The tracking tests: teleop episodes replayed by their commands and by
//! their state deltas through the adapter (`replay`), and the calibration
//! motions compared (`calib-traj`).

use super::{ExperimentSpec, Measured, Runner};
use crate::results::mean;
use crate::teleop::{record_teleop_episodes, replay_on, EpisodeResult};
use anyhow::Result;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use space_core::calib::{CalibParams, CalibPattern};
use space_core::Pose;
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::tasks::tracking::{record_demos, replay_demos, TrackingSetup};
use space_sim::tasks::TaskKind;
use space_sim::{AnyArm, HardwareUnit, RobotKind};

/// `n` teleop episodes from the unit-1 preset of `robot`, 5 waypoints each.
fn teleop(
    r: &Runner,
    robot: RobotKind,
    n: usize,
    rng: &mut rand_chacha::ChaCha8Rng,
) -> Result<Vec<space_core::dataset::Episode>> {
    record_teleop_episodes(
        robot,
        &robot.unit_1(),
        PlantKind::Rapier,
        n,
        5,
        r.seed(),
        rng,
        &|| {},
    )
}

/// The replay target: FR3 `unit` on the rapier plant, sensor seed + 9.
fn target(r: &Runner, unit: HardwareUnit) -> ArmSpec {
    ArmSpec {
        unit: Some(unit),
        plant: PlantKind::Rapier,
        config: space_sim::arm::SimArmConfig::seeded(r.seed().wrapping_add(9)),
        ..Default::default()
    }
}

/// The per-episode Δp + adapter errors, mm.
fn adapter_errors(res: &[EpisodeResult]) -> Vec<f64> {
    res.iter().map(|r| r.deltas_adapter.mean_pos_mm).collect()
}

/// One replay's per-episode errors, mm: by commands and by Δp + adapter.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
struct PerEpisode {
    commands: Vec<f64>,
    adapter: Vec<f64>,
}

impl PerEpisode {
    /// (commands, Δp + adapter) mean errors, mm.
    fn means(&self) -> (f64, f64) {
        (
            mean(self.commands.iter().copied()),
            mean(self.adapter.iter().copied()),
        )
    }
}

/// The cached replay errors per episode, mm.
#[derive(Serialize, Deserialize)]
struct Replays {
    n: usize,
    seed: u64,
    ur5_on_fr3: PerEpisode,
    u1_on_u1: PerEpisode,
    u1_on_u2: PerEpisode,
}

/// Demos per task for `n` replay episodes in all (at least one per task).
fn per_task(n: usize) -> usize {
    n.div_ceil(TaskKind::ALL.len()).max(1)
}

fn replays(r: &Runner, n: usize) -> Result<Replays> {
    let cached = r
        .cache()
        .load::<Replays>("replay-tasks.json")
        .filter(|c| c.n == n && c.seed == r.seed());
    if let Some(c) = cached {
        return Ok(c);
    }
    r.status("recording task demos and replaying them");
    let setup = TrackingSetup {
        episodes_per_task: per_task(n),
        seed: r.seed(),
        ..Default::default()
    };
    // The two recordings, then the three replays, side by side on the
    // runner's workers: each is deterministic on its own.
    let (ur5, fr3) = r.pool.install(|| {
        rayon::join(
            || record_demos(&setup, RobotKind::Ur5, &ArmSpec::default()),
            || record_demos(&setup, RobotKind::Fr3, &ArmSpec::default()),
        )
    });
    let (ur5, fr3) = (ur5?, fr3?);
    let on = |unit: HardwareUnit, eps: &[_]| -> Result<PerEpisode> {
        let row = replay_demos(&setup, RobotKind::Fr3, &target(r, unit), eps)?;
        Ok(PerEpisode {
            commands: row.per_episode.iter().map(|e| e.1).collect(),
            adapter: row.per_episode.iter().map(|e| e.2).collect(),
        })
    };
    let ((ur5_on_fr3, u1_on_u1), u1_on_u2) = r.pool.install(|| {
        rayon::join(
            || {
                rayon::join(
                    || on(HardwareUnit::fr3_unit_1(), &ur5),
                    || on(HardwareUnit::fr3_unit_1(), &fr3),
                )
            },
            || on(HardwareUnit::fr3_unit_2(), &fr3),
        )
    });
    let c = Replays {
        n,
        seed: r.seed(),
        ur5_on_fr3: ur5_on_fr3?,
        u1_on_u1: u1_on_u1?,
        u1_on_u2: u1_on_u2?,
    };
    r.cache().store("replay-tasks.json", &c)?;
    Ok(c)
}

pub(super) fn replay(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let n = r.preset().replay_episodes;
    let mut m = Measured::new(format!(
        "{} expert task demos per source ({} per task, training layouts), replayed on the \
         target from each episode's start pose by their commands (open loop) and by their \
         state deltas through an adapter calibrated on the target (M × K = 10 × 50, LMS \
         μ = 0.2). Error: mean TCP position error relative to the start.",
        per_task(n) * TaskKind::ALL.len(),
        per_task(n)
    ));
    let c = replays(r, n)?;
    m.set_samples("ur5_on_fr3_commands", c.ur5_on_fr3.commands.clone());
    m.set_samples("ur5_on_fr3_adapter", c.ur5_on_fr3.adapter.clone());
    m.set_samples("unit1_on_unit1_commands", c.u1_on_u1.commands.clone());
    m.set_samples("unit1_on_unit2_commands", c.u1_on_u2.commands.clone());
    m.set_samples("unit1_on_unit2_adapter", c.u1_on_u2.adapter.clone());
    m.number("ur5_on_fr3_mm", c.ur5_on_fr3.means());
    m.number("unit1_on_unit1_mm", c.u1_on_u1.means());
    m.number("unit1_on_unit2_mm", c.u1_on_u2.means());
    m.number("ur5_on_fr3_per_episode_mm", &c.ur5_on_fr3);
    m.number("unit1_on_unit1_per_episode_mm", &c.u1_on_u1);
    m.number("unit1_on_unit2_per_episode_mm", &c.u1_on_u2);
    let plot = "plots/replay.svg";
    crate::plot::bars(
        &r.out().join(plot),
        "Replay tracking error (mean TCP position error)",
        "mm",
        (c.ur5_on_fr3.means().0.max(c.u1_on_u2.means().0) * 1.15).max(1.0),
        &r.bars(spec, &m)?,
    )?;
    m.plots.push(plot.into());
    let trace = replay_trace(r)?;
    let plot = "plots/replay-trace.svg";
    // One entry per tick of the target arm the trace was replayed on.
    let hz = target(r, HardwareUnit::fr3_unit_1()).config.control_rate_hz;
    let series = |k: usize| -> Vec<(f64, f64)> {
        trace[k]
            .iter()
            .enumerate()
            .map(|(t, v)| (t as f64 / hz, v * 1e3))
            .collect()
    };
    crate::plot::lines(
        &r.out().join(plot),
        "A UR5 teleop episode replayed on the FR3: position error over time",
        "time, s",
        "TCP position error, mm",
        &[
            ("Δp + adapter".into(), series(1)),
            ("commands".into(), series(0)),
        ],
    )?;
    m.plots.push(plot.into());
    Ok(m)
}

/// Per-step position error of one UR5 teleop episode replayed on FR3 unit 1
/// by its commands and by Δp + adapter (cached).
fn replay_trace(r: &Runner) -> Result<[Vec<f64>; 2]> {
    let name = "replay-trace.json";
    if let Some((seed, t)) = r.cache().load::<(u64, [Vec<f64>; 2])>(name) {
        if seed == r.seed() {
            return Ok(t);
        }
    }
    r.status("tracking trace");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(r.seed().wrapping_add(3));
    let eps = teleop(r, RobotKind::Ur5, 1, &mut rng)?;
    let spec = target(r, HardwareUnit::fr3_unit_1());
    let calib = CalibParams::default();
    let (_, mut adapter, _) =
        replay_on(RobotKind::Fr3, &spec, &eps[..0], &calib, &mut rng, &|| {})?;
    let mut arm = AnyArm::new(RobotKind::Fr3, &spec)?;
    let recorded: Vec<Pose> = eps[0].poses().copied().collect();
    arm.reset_home()?;
    let c = space_sim::replay::replay_commands_poses(&mut arm, &eps[0])?;
    arm.reset_home()?;
    let d = space_sim::replay::replay_deltas_poses(&mut arm, &eps[0], &mut adapter)?;
    let t = [
        space_sim::replay::tracking_error_trace(&recorded, &c),
        space_sim::replay::tracking_error_trace(&recorded, &d),
    ];
    r.cache().store(name, &(r.seed(), &t))?;
    Ok(t)
}

pub(super) fn calib_traj(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    let n = r.preset().replay_episodes;
    let mut m = Measured::new(format!(
        "{n} teleop episodes from FR3 unit 1 replayed as Δp + adapter on unit 2, the adapter \
         calibrated with the random (appendix B), circle or square motion (10 × 50 ticks each; \
         the circle and square in the base's horizontal plane, orientation held, scaled by a \
         factor from U[0.2, 4.0])."
    ));
    // Renamed when the circle and square moved into the base's horizontal
    // plane (issue 15): the key is (episodes, seed) only, so a cache of the
    // earlier shapes must not be reused.
    let name = "calib-traj-planar.json";
    let cached = r
        .cache()
        .load::<(usize, u64, Vec<Vec<f64>>)>(name)
        .filter(|c| c.0 == n && c.1 == r.seed());
    let errs = match cached {
        Some(c) => c.2,
        None => {
            r.status("calibration-trajectory ablation");
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(r.seed().wrapping_add(1));
            let fr3 = teleop(r, RobotKind::Fr3, n, &mut rng)?;
            let spec = target(r, HardwareUnit::fr3_unit_2());
            let mut out = Vec::new();
            for pattern in [
                CalibPattern::Random,
                CalibPattern::Circle,
                CalibPattern::Square,
            ] {
                let calib = CalibParams {
                    pattern,
                    ..Default::default()
                };
                let (res, _, _) = replay_on(RobotKind::Fr3, &spec, &fr3, &calib, &mut rng, &|| {})?;
                out.push(adapter_errors(&res));
            }
            r.cache().store(name, &(n, r.seed(), &out))?;
            out
        }
    };
    let means: Vec<f64> = errs.iter().map(|e| mean(e.iter().copied())).collect();
    for (id, v) in ["random", "circle", "square"].iter().zip(&errs) {
        m.set_samples(id, v.clone());
    }
    m.number("replay_error_mm_random_circle_square", &means);
    m.number("replay_error_per_episode_mm_random_circle_square", &errs);
    let plot = "plots/calib-traj.svg";
    crate::plot::bars(
        &r.out().join(plot),
        "Replay error on unit 2 by calibration motion",
        "mm",
        (means.iter().cloned().fold(0.0, f64::max) * 1.15).max(1.0),
        &r.bars(spec, &m)?,
    )?;
    m.plots.push(plot.into());
    Ok(m)
}
