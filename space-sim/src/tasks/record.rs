//! Recording demonstrations and replaying them.
//!
//! [`record`] runs the scripted expert for `N` episodes of a task on a robot
//! (FR3 or UR5, any unit, controller, rate, Kp scale, payload), on a seeded
//! fleet of units ([`Fleet`], the DROID-like many-unit case), or with the
//! hand-held gripper, and returns the episodes in `space-core`'s format;
//! [`record_to_file`] writes them to MCAP. Each step holds everything both a
//! command policy and a Δp policy train from:
//!
//! | field | what |
//! |---|---|
//! | `tcp_to_base` | measured TCP pose `p_t` before the command, base frame (Δp = `p_{t+1} ⊖ p_t`) |
//! | `command` | the executed (post-clip) Cartesian delta command, rotation vector, base frame (`None` for hand-held data) |
//! | `gripper_target`, `gripper_width` | absolute target in [0, 1]; measured opening, m |
//! | `joint_positions` | measured joint angles, rad (empty for hand-held data) |
//! | `task_obs` | [`TaskObs`] in its flat layout, named by `meta.task_obs_names` |
//!
//! The last step repeats the final pose with a zero command. The metadata
//! names the robot, unit, controller and gains, rate, task, instruction,
//! seed, source, rotation convention and success; `extra` holds the layout
//! parameters (`layout`, JSON), the evaluation layout index, the completion
//! time, the time limit, the physics step and plant, and the payload.
//!
//! Recording is deterministic for a configuration: attempt `i` uses seed
//! `seed + i` (layout, start pose, sensor noise, run-to-run variation,
//! perturbations, expert speed) and, with a fleet, unit `i mod units`; the
//! result does not depend on the thread count.
//!
//! # Demonstrations that teach recovery
//!
//! A robot recording can be perturbed DART-style ([`Perturbations::dart`];
//! off by default, see below): now and then, for a few ticks, the executed
//! command is the expert's plus
//! a constant push off its path; the expert then recovers from where the arm
//! is. The perturbed steps are listed in `extra.perturbed_steps` (JSON array
//! of step indices) and training leaves their labels out of the loss (for
//! command and Δp targets alike, `space-policy`); the recoveries are ordinary
//! data. The expert's speed can vary per episode ([`RecordConfig::speed_spread`]);
//! starts always come from the shared start box ([`super::start`]).
//!
//! Both are off by default because each lowers the success of the policies
//! trained on the data. With the learner before the velocity observation
//! (pnp-box, 50 demos, FR3 unit 1, Δp policy through the adapter, 3 training
//! seeds × 30 rollouts): 88 % plain, 62 % with perturbations, 66 % with a
//! ±30 % speed spread, 41 % with both; command policy 39 % plain, 23 % with
//! both. With today's (seed 0, 30 rollouts): Δp 30/30 plain, 23/30 perturbed,
//! 22/30 with both; command 27/30, 23/30, 15/30. The cause is the expert: its
//! command follows a hidden hand position and integral term (see
//! [`super::expert`]), so the recovery after a push is not a function of what
//! a policy observes (the repository's `docs/learner.md`).

//!
//! [`replay_commands`] and [`replay_deltas`] replay a recorded episode on
//! another embodiment (the same layout, another noise seed) by its commands
//! open-loop, or by its state deltas through an adapter, and judge the task.

use std::path::Path;

use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use space_core::dataset::{write_episodes, Episode, EpisodeMeta, Step};
use space_core::range::WORKER_THREADS;
use space_core::{Arm, RangeSpec, RotationConvention, Vec6};

use super::expert::{Expert, ExpertParams};
use super::hand::HandParams;
use super::rollout::{SceneFrame, SceneTrace};
use super::{Embodiment, Task, TaskConfig, TaskEnv, TaskObs};
use crate::robots::ArmSpec;
use crate::{Error, HardwareUnit, Result};

/// How long a recording may run, as a multiple of the task's time limit.
pub const RECORD_TIME_FACTOR: f64 = 2.0;

/// DART-style perturbations of a robot recording (see the module docs).
/// The default is none ([`Perturbations::NONE`]); [`Perturbations::dart`]
/// is the tested plan.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Perturbations {
    /// Probability per tick that a perturbation segment starts (outside
    /// one). Default 0 ([`Perturbations::dart`]: 0.03, about four segments
    /// per demo).
    pub rate: f64,
    /// Length of a segment, ticks. Default 0 (dart: 3).
    pub ticks: u32,
    /// Size of the push added to the linear command per tick, m (a random
    /// direction per segment, held through it). Default 0 (dart: 0.012).
    pub lin: f64,
    /// Size of the push added to the angular command per tick, rad.
    /// Default 0 (dart: 0.03).
    pub ang: f64,
}

impl Default for Perturbations {
    fn default() -> Self {
        Self::NONE
    }
}

impl Perturbations {
    /// The tested plan: a segment starts with probability 0.03 per tick
    /// (about four per demo), lasts 3 ticks, and adds a 12 mm / 0.03 rad
    /// push per tick in a random direction.
    pub fn dart() -> Self {
        Self {
            rate: 0.03,
            ticks: 3,
            lin: 0.012,
            ang: 0.03,
        }
    }

    /// No perturbations.
    pub const NONE: Perturbations = Perturbations {
        rate: 0.0,
        ticks: 0,
        lin: 0.0,
        ang: 0.0,
    };
    /// Valid segment start probabilities per tick.
    pub const RATE: RangeSpec<f64> = RangeSpec::new(0.0, 0.5);

    /// Whether any perturbation happens.
    pub fn is_active(&self) -> bool {
        self.rate > 0.0 && self.ticks > 0 && (self.lin > 0.0 || self.ang > 0.0)
    }

    /// Check the ranges: rate in [`Perturbations::RATE`], at most 30 ticks,
    /// pushes in [0, 0.05] m and [0, 0.2] rad.
    pub fn check(&self) -> Result<()> {
        Self::RATE.check("perturb.rate", self.rate)?;
        RangeSpec::new(0u32, 30).check("perturb.ticks", self.ticks)?;
        RangeSpec::new(0.0, 0.05)
            .unit("m")
            .check("perturb.lin", self.lin)?;
        RangeSpec::new(0.0, 0.2)
            .unit("rad")
            .check("perturb.ang", self.ang)?;
        Ok(())
    }
}

/// The perturbation state of one recorded episode.
struct Perturber {
    plan: Perturbations,
    rng: rand_chacha::ChaCha8Rng,
    left: u32,
    push: Vec6,
}

impl Perturber {
    fn new(plan: Perturbations, seed: u64) -> Self {
        Self {
            plan,
            rng: rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xDA27_0000_0000_0014),
            left: 0,
            push: Vec6::zeros(),
        }
    }

    /// The push to add to this tick's command (zero outside a segment).
    fn next(&mut self) -> Option<Vec6> {
        use rand::Rng;
        if !self.plan.is_active() {
            return None;
        }
        if self.left == 0 && self.rng.random::<f64>() < self.plan.rate {
            self.left = self.plan.ticks;
            let dir = |scale: f64, rng: &mut rand_chacha::ChaCha8Rng| {
                let v = nalgebra::Vector3::from_fn(|_, _| rng.random_range(-1.0..=1.0));
                let n = v.norm();
                if n > 1e-9 {
                    v * (scale / n)
                } else {
                    nalgebra::Vector3::zeros()
                }
            };
            let lin = dir(self.plan.lin, &mut self.rng);
            let ang = dir(self.plan.ang, &mut self.rng);
            self.push = Vec6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z);
        }
        if self.left == 0 {
            return None;
        }
        self.left -= 1;
        Some(self.push)
    }
}

/// Run `expert` on `env` from its current reset state until the expert is
/// done (or twice the time limit) and record the episode.
pub fn rollout_expert<E: Embodiment>(
    env: &mut TaskEnv<E>,
    expert: &mut Expert,
    episode_id: u64,
) -> Result<Episode> {
    rollout_expert_perturbed(env, expert, episode_id, Perturbations::NONE)
}

/// [`rollout_expert`] with DART-style perturbations `plan` (drawn from the
/// layout's seed; robots only: a hand-held recording has no commands to
/// perturb, and `plan` is ignored there). The perturbed steps are listed in
/// the episode's `extra.perturbed_steps`.
pub fn rollout_expert_perturbed<E: Embodiment>(
    env: &mut TaskEnv<E>,
    expert: &mut Expert,
    episode_id: u64,
    plan: Perturbations,
) -> Result<Episode> {
    Ok(rollout_expert_scene(env, expert, episode_id, plan, false)?.0)
}

/// [`rollout_expert_perturbed`], with the scene at the reset and after
/// every tick when `scene` (for a viewer; only reads the state).
fn rollout_expert_scene<E: Embodiment>(
    env: &mut TaskEnv<E>,
    expert: &mut Expert,
    episode_id: u64,
    plan: Perturbations,
    scene: bool,
) -> Result<(Episode, Option<SceneTrace>)> {
    expert.reset();
    let mut trace = scene.then(|| SceneTrace::start(env));
    let mut perturber = Perturber::new(plan, env.layout().seed);
    let mut perturbed: Vec<usize> = Vec::new();
    let max_ticks = (env.time_limit_s() * RECORD_TIME_FACTOR * env.control_rate_hz()).ceil() as u64;
    let mut steps = Vec::new();
    let mut q = Vec::new();
    let mut t_ns = 0;
    let mut g = 0.0;
    let robot = env.embodiment().info().source == space_core::dataset::SourceKind::Robot;
    while env.ticks() < max_ticks && !expert.done() {
        let obs = env.obs();
        let (mut u, gt) = expert.act(&obs);
        if expert.done() {
            break;
        }
        if robot {
            if let Some(push) = perturber.next() {
                u += push;
                perturbed.push(steps.len());
            }
        }
        g = gt;
        env.embodiment().joint_positions(&mut q);
        let tick = env.step(&u, g)?;
        if let Some(t) = &mut trace {
            t.frames.push(SceneFrame::of(env));
        }
        steps.push(Step {
            timestamp_ns: t_ns,
            tcp_to_base: obs.tcp,
            gripper_width: obs.gripper_width,
            gripper_target: g,
            command: robot.then_some(tick.executed),
            joint_positions: q.clone(),
            task_obs: obs.to_vec(),
        });
        t_ns = tick.timestamp_ns;
    }
    let obs = env.obs();
    env.embodiment().joint_positions(&mut q);
    steps.push(Step {
        timestamp_ns: t_ns,
        tcp_to_base: obs.tcp,
        gripper_width: obs.gripper_width,
        gripper_target: g,
        command: robot.then(Vec6::zeros),
        joint_positions: q.clone(),
        task_obs: obs.to_vec(),
    });
    let info = env.embodiment().info();
    let task = env.task();
    let mut extra = info.extra;
    extra.insert(
        "layout".into(),
        serde_json::to_string(&env.layout().params).unwrap_or_default(),
    );
    if let Some(i) = env.layout().eval_index {
        extra.insert("eval_layout".into(), i.to_string());
    }
    // The start pose (base frame): derived from the layout and seed again
    // on replay (`layout_of`); recorded for readers of the file.
    let start = env.layout().start;
    extra.insert(
        "start_tcp_to_base".into(),
        serde_json::to_string(&(start.position.as_slice(), start.rotation.coords.as_slice()))
            .unwrap_or_default(),
    );
    if let Some(t) = env.completion_time_s() {
        extra.insert("completion_time_s".into(), format!("{t:.4}"));
    }
    if !perturbed.is_empty() {
        extra.insert(
            "perturbed_steps".into(),
            serde_json::to_string(&perturbed).unwrap_or_default(),
        );
    }
    extra.insert("time_limit_s".into(), task.time_limit_s().to_string());
    let meta = EpisodeMeta {
        episode_id,
        robot: info.robot,
        hardware_unit: info.hardware_unit,
        controller: info.controller,
        control_rate_hz: env.control_rate_hz(),
        task: task.kind().name().into(),
        instruction: task.kind().instruction().into(),
        seed: env.layout().seed,
        source: info.source,
        rotation_convention: RotationConvention::RotationVector,
        task_obs_names: TaskObs::names(),
        joint_names: info.joint_names,
        success: Some(env.success()),
        extra,
    };
    Ok((Episode::new(meta, steps), trace))
}

/// What a replay of a recorded episode achieved on an embodiment.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ReplayOutcome {
    /// Whether the task succeeded during the replay.
    pub success: bool,
    /// Time of the first success, s.
    pub completion_time_s: Option<f64>,
    /// Tracking error against the recorded trajectory.
    pub error: crate::replay::ReplayError,
}

/// The layout an episode was recorded at (from its metadata: `extra.layout`,
/// `extra.eval_layout`, `seed`).
pub fn layout_of(task: &super::Task, episode: &Episode) -> Result<super::Layout> {
    let params: [f64; 6] = episode
        .meta
        .extra
        .get("layout")
        .and_then(|s| serde_json::from_str(s).ok())
        .ok_or_else(|| crate::Error::InvalidParameter {
            name: "episode.meta.extra.layout",
            value: format!("{:?}", episode.meta.extra.get("layout")),
            reason: "needs the six layout parameters as JSON".into(),
        })?;
    let eval = episode
        .meta
        .extra
        .get("eval_layout")
        .and_then(|s| s.parse().ok());
    Ok(task.layout_from(params, eval, episode.meta.seed))
}

fn replay<E: Embodiment>(
    env: &mut TaskEnv<E>,
    episode: &Episode,
    seed: u64,
    mut command: impl FnMut(&mut TaskEnv<E>, usize) -> Result<Vec6>,
    mut observe: impl FnMut(&space_core::Pose, &space_core::ArmTick),
) -> Result<ReplayOutcome> {
    let mut layout = layout_of(env.task(), episode)?;
    layout.seed = seed;
    env.reset(layout)?;
    let mut poses = vec![env.tcp_to_base()];
    for t in 0..episode.steps.len().saturating_sub(1) {
        let u = command(env, t)?;
        let p = env.tcp_to_base();
        let tick = env.step(&u, episode.steps[t].gripper_target)?;
        observe(&p, &tick);
        poses.push(tick.tcp_to_base);
    }
    let recorded: Vec<space_core::Pose> = episode.poses().copied().collect();
    Ok(ReplayOutcome {
        success: env.success(),
        completion_time_s: env.completion_time_s(),
        error: crate::replay::tracking_error(&recorded, &poses),
    })
}

/// Replays `episode`'s recorded commands and gripper targets open-loop on
/// `env` (reset to the episode's layout first, sensor noise seeded with
/// `seed`: use a seed other than the recording's, so a replay on the
/// recording robot is not trivially exact), and judges the task.
pub fn replay_commands<E: Embodiment>(
    env: &mut TaskEnv<E>,
    episode: &Episode,
    seed: u64,
) -> Result<ReplayOutcome> {
    let conv = episode.meta.rotation_convention;
    replay(
        env,
        episode,
        seed,
        |_, t| {
            Ok(episode.steps[t]
                .command
                .map(|c| space_core::CartesianDelta::from_vector(&c, conv).to_rotvec6())
                .unwrap_or_else(Vec6::zeros))
        },
        |_, _| {},
    )
}

/// Replays `episode`'s recorded state deltas `p_{t+1} ⊖ p_t` through
/// `adapter` (reset first, online update after every tick) with the
/// recorded gripper targets on `env` (reset as in [`replay_commands`]),
/// and judges the task.
pub fn replay_deltas<E: Embodiment>(
    env: &mut TaskEnv<E>,
    episode: &Episode,
    adapter: &mut space_core::ActionAdapter,
    seed: u64,
) -> Result<ReplayOutcome> {
    adapter.reset();
    let adapter = std::cell::RefCell::new(adapter);
    replay(
        env,
        episode,
        seed,
        |_, t| {
            let d = episode.steps[t]
                .tcp_to_base
                .delta_to(&episode.steps[t + 1].tcp_to_base)
                .to_rotvec6();
            Ok(adapter.borrow_mut().command(&d))
        },
        |p, tick| {
            adapter
                .borrow_mut()
                .observe(&p.delta_to(&tick.tcp_to_base).to_rotvec6(), &tick.executed);
        },
    )
}

/// Which embodiment records.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Source {
    /// The simulated FR3 (rapier plant).
    #[default]
    Fr3,
    /// The simulated UR5 (rapier plant).
    Ur5,
    /// The hand-held gripper ([`super::hand`]).
    HandHeld,
}

impl Source {
    /// Parse `fr3`, `ur5` or `hand` (`hand-held`).
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "fr3" => Ok(Self::Fr3),
            "ur5" => Ok(Self::Ur5),
            "hand" | "hand-held" | "hand_held" => Ok(Self::HandHeld),
            other => Err(Error::UnknownPreset {
                kind: "source",
                name: other.into(),
                known: "fr3, ur5, hand",
            }),
        }
    }
}

/// Training (random) or evaluation layouts.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LayoutMode {
    /// [`Task::random_layout`] with the attempt's seed.
    #[default]
    Random,
    /// [`Task::eval_layout`] `i mod 10`, jittered by the attempt's seed.
    Eval,
}

impl LayoutMode {
    /// Every mode, in [`LayoutMode::NAMES`] order.
    pub const ALL: [LayoutMode; 2] = [Self::Random, Self::Eval];

    /// The modes' names (as serialised and on the command line).
    pub const NAMES: &'static [&'static str] = &["random", "eval"];

    /// The mode's name, e.g. `"eval"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }
}

impl std::fmt::Display for LayoutMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for LayoutMode {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|m| m.name() == s)
            .ok_or_else(|| Error::UnknownPreset {
                kind: "layout mode",
                name: s.into(),
                known: "random, eval",
            })
    }
}

/// A seeded fleet of hardware units around the robot's unit
/// ([`HardwareUnit::sample`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Fleet {
    /// Number of units. Default 20, range [`Fleet::UNITS`] = [1, 1000].
    pub units: usize,
    /// Spread passed to [`HardwareUnit::sample`]. Default
    /// [`crate::unit::FLEET_SPREAD`] (the documented unit-to-unit
    /// distribution, the one unit 2 is drawn from), range
    /// [`Fleet::SPREAD`] = [0, 1].
    pub spread: f64,
    /// Seed of the fleet. Default 0.
    pub seed: u64,
}

impl Default for Fleet {
    fn default() -> Self {
        Self {
            units: 20,
            spread: crate::unit::FLEET_SPREAD,
            seed: 0,
        }
    }
}

impl Fleet {
    /// Valid fleet sizes (the units are built up front).
    pub const UNITS: RangeSpec<usize> = RangeSpec::new(1, 1000);
    /// Valid unit-to-unit spreads.
    pub const SPREAD: RangeSpec<f64> = RangeSpec::new(0.0, 1.0);

    /// Check the ranges.
    pub fn check(&self) -> Result<()> {
        Self::UNITS.check("fleet.units", self.units)?;
        Self::SPREAD.check("fleet.spread", self.spread)?;
        Ok(())
    }

    /// The fleet's units around `base`, named `"{base}-fleet{seed}-{k}"`.
    pub fn units(&self, base: &HardwareUnit) -> Vec<HardwareUnit> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(self.seed);
        (0..self.units)
            .map(|k| {
                HardwareUnit::sample(
                    base,
                    format!("{}-fleet{}-{k}", base.name, self.seed),
                    self.spread,
                    &mut rng,
                )
            })
            .collect()
    }
}

/// What to record (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RecordConfig {
    /// The task.
    pub task: TaskConfig,
    /// Who records. Default FR3.
    pub source: Source,
    /// The robot setting (controller, unit, rate, Kp scale, payload;
    /// ignored for the hand-held source). Always on the rapier plant.
    pub arm: ArmSpec,
    /// The hand-held source's settings.
    pub hand: HandParams,
    /// The expert's settings.
    pub expert: ExpertParams,
    /// Episodes to keep. Default 10, range [`RecordConfig::EPISODES`] =
    /// [1, 10000] (they are held in memory until written).
    pub episodes: usize,
    /// Seed of attempt 0 (attempt `i` uses `seed + i`). Default 0.
    pub seed: u64,
    /// Layouts. Default random (training).
    pub layouts: LayoutMode,
    /// Record on a fleet of units instead of `arm.unit`. Default none.
    pub fleet: Option<Fleet>,
    /// Keep failed episodes (flagged `success: false`) instead of
    /// replacing them by further attempts. Default false.
    pub keep_failures: bool,
    /// Worker threads (1 = this thread). Default 1, range
    /// [`WORKER_THREADS`] = [1, 256].
    pub threads: usize,
    /// Id of the first kept episode. Default 0.
    pub first_episode_id: u64,
    /// DART-style perturbations of robot recordings (module docs). Default
    /// none; [`Perturbations::dart`] is the tested plan.
    pub perturb: Perturbations,
    /// Per-episode spread of the expert's speed: its transit and approach
    /// speeds are multiplied by a factor uniform in `[1 − s, 1 + s]` drawn
    /// from the attempt's seed. Default 0 (off, see the module docs), range
    /// [`RecordConfig::SPEED_SPREAD`] = [0, 0.6].
    pub speed_spread: f64,
}

impl Default for RecordConfig {
    fn default() -> Self {
        Self {
            task: TaskConfig::default(),
            source: Source::Fr3,
            arm: ArmSpec::default(),
            hand: HandParams::default(),
            expert: ExpertParams::default(),
            episodes: 10,
            seed: 0,
            layouts: LayoutMode::Random,
            fleet: None,
            keep_failures: false,
            threads: 1,
            first_episode_id: 0,
            perturb: Perturbations::NONE,
            speed_spread: 0.0,
        }
    }
}

impl RecordConfig {
    /// Valid numbers of episodes.
    pub const EPISODES: RangeSpec<usize> = RangeSpec::new(1, 10_000);
    /// Valid expert speed spreads.
    pub const SPEED_SPREAD: RangeSpec<f64> = RangeSpec::new(0.0, 0.6);
    /// Valid operator wrist speeds ([`ExpertParams::rot_speed`]), rad per
    /// tick: up to the interface's angular clip.
    pub const WRIST_SPEED: RangeSpec<f64> = RangeSpec::new(0.001, 0.15);

    /// Check every range: the task ([`TaskConfig::check`]), the arm
    /// ([`ArmSpec::check`]), the episode and thread counts, the expert's
    /// wrist speed, the fleet ([`Fleet::check`]). [`record`] does.
    pub fn check(&self) -> Result<()> {
        self.task.check()?;
        self.arm.check()?;
        Self::EPISODES.check("episodes", self.episodes)?;
        Self::SPEED_SPREAD.check("speed_spread", self.speed_spread)?;
        if let Some(w) = self.expert.rot_speed {
            Self::WRIST_SPEED.check("expert.rot_speed", w)?;
        }
        self.perturb.check()?;
        WORKER_THREADS.check("threads", self.threads)?;
        if let Some(f) = &self.fleet {
            f.check()?;
        }
        Ok(())
    }
}

/// Statistics of a recording.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct RecordStats {
    /// Episodes attempted.
    pub attempted: usize,
    /// Attempts that succeeded.
    pub succeeded: usize,
    /// Episodes returned.
    pub kept: usize,
    /// Steps in the returned episodes.
    pub steps: usize,
    /// Simulated time of all attempts, s.
    pub sim_time_s: f64,
    /// Wall-clock time, s.
    pub wall_time_s: f64,
    /// Completion times of the successful attempts, s (attempt order).
    pub completion_times_s: Vec<f64>,
}

impl RecordStats {
    /// Share of attempts that succeeded.
    pub fn success_rate(&self) -> f64 {
        if self.attempted == 0 {
            0.0
        } else {
            self.succeeded as f64 / self.attempted as f64
        }
    }

    /// Median completion time of the successful attempts, s (the mean of
    /// the middle pair for an even count, as every median here).
    pub fn median_completion_s(&self) -> Option<f64> {
        super::rollout::median(self.completion_times_s.clone())
    }
}

/// One attempt's result: its index, the episode, its simulated time.
type Attempt = (usize, Episode, f64, Option<SceneTrace>);

/// Attempts `range` with environments from `make(unit index)`, on
/// `threads` threads.
fn run_attempts<E, F>(
    config: &RecordConfig,
    range: std::ops::Range<usize>,
    units: Option<&[HardwareUnit]>,
    make: &F,
    scenes: bool,
    on_attempt: &(dyn Fn(bool) + Sync),
) -> Result<Vec<Attempt>>
where
    E: Embodiment,
    F: Fn(Option<&HardwareUnit>) -> Result<TaskEnv<E>> + Sync,
{
    let work = |slice: Vec<usize>| -> Result<Vec<Attempt>> {
        let mut out = Vec::with_capacity(slice.len());
        let mut env: Option<(Option<usize>, TaskEnv<E>)> = None;
        for i in slice {
            let unit = units.map(|u| i % u.len());
            if env.as_ref().map(|e| e.0) != Some(unit) {
                env = Some((unit, make(unit.and_then(|k| units.map(|u| &u[k])))?));
            }
            let Some((_, env)) = env.as_mut() else {
                continue;
            };
            let seed = config.seed.wrapping_add(i as u64);
            match config.layouts {
                LayoutMode::Random => env.reset_random(seed)?,
                LayoutMode::Eval => env.reset_eval(i, seed)?,
            }
            let mut expert = Expert::new(config.task.kind, expert_for(config, seed));
            let (ep, scene) =
                rollout_expert_scene(env, &mut expert, i as u64, config.perturb, scenes)?;
            on_attempt(ep.meta.success == Some(true));
            out.push((i, ep, env.elapsed_s(), scene));
        }
        Ok(out)
    };
    let threads = config.threads.max(1).min(range.len().max(1));
    if threads == 1 {
        return work(range.collect());
    }
    let slices: Vec<Vec<usize>> = (0..threads)
        .map(|t| range.clone().skip(t).step_by(threads).collect())
        .collect();
    let results: Vec<Result<Vec<Attempt>>> = std::thread::scope(|s| {
        let handles: Vec<_> = slices
            .into_iter()
            .map(|sl| s.spawn(move || work(sl)))
            .collect();
        handles
            .into_iter()
            .map(|h| {
                h.join().unwrap_or_else(|_| {
                    Err(Error::InvalidParameter {
                        name: "threads",
                        value: "a worker".into(),
                        reason: "a recording thread panicked".into(),
                    })
                })
            })
            .collect()
    });
    let mut all = Vec::new();
    for r in results {
        all.extend(r?);
    }
    all.sort_by_key(|a| a.0);
    Ok(all)
}

/// The expert's settings for the attempt with seed `seed`: its speeds
/// scaled by the episode's speed factor.
fn expert_for(config: &RecordConfig, seed: u64) -> ExpertParams {
    use rand::Rng;
    let s = config.speed_spread;
    if s <= 0.0 {
        return config.expert;
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5bee_d000_0000_0014);
    let f = rng.random_range(1.0 - s..=1.0 + s);
    ExpertParams {
        fast_step: config.expert.fast_step * f,
        slow_step: config.expert.slow_step * f,
        rot_speed: config.expert.rot_speed.map(|w| w * f),
        ..config.expert
    }
}

fn record_with<E, F>(
    config: &RecordConfig,
    units: Option<&[HardwareUnit]>,
    make: F,
    scenes: bool,
    on_attempt: &(dyn Fn(bool) + Sync),
) -> Result<Recorded>
where
    E: Embodiment,
    F: Fn(Option<&HardwareUnit>) -> Result<TaskEnv<E>> + Sync,
{
    let t0 = std::time::Instant::now();
    let mut stats = RecordStats::default();
    let mut kept = Vec::new();
    let mut kept_scenes = Vec::new();
    let limit = 3 * config.episodes + 10;
    let mut next = 0;
    while kept.len() < config.episodes && next < limit {
        let need = config.episodes - kept.len();
        let count = need.min(limit - next);
        let attempts = run_attempts(config, next..next + count, units, &make, scenes, on_attempt)?;
        next += count;
        for (_, ep, sim, scene) in attempts {
            stats.attempted += 1;
            stats.sim_time_s += sim;
            let ok = ep.meta.success == Some(true);
            if ok {
                stats.succeeded += 1;
                if let Some(t) = ep
                    .meta
                    .extra
                    .get("completion_time_s")
                    .and_then(|s| s.parse().ok())
                {
                    stats.completion_times_s.push(t);
                }
            }
            if (ok || config.keep_failures) && kept.len() < config.episodes {
                kept.push(ep);
                kept_scenes.extend(scene);
            }
        }
    }
    for (k, ep) in kept.iter_mut().enumerate() {
        ep.meta.episode_id = config.first_episode_id + k as u64;
    }
    stats.kept = kept.len();
    stats.steps = kept.iter().map(Episode::len).sum();
    stats.wall_time_s = t0.elapsed().as_secs_f64();
    Ok((kept, kept_scenes, stats))
}

/// Records `config.episodes` expert demonstrations (see the module docs).
/// Fewer come back only when the expert fails on over two thirds of
/// `3 N + 10` attempts.
pub fn record(config: &RecordConfig) -> Result<(Vec<Episode>, RecordStats)> {
    record_observed(config, &|_| {})
}

/// [`record`], calling `on_attempt` after every expert attempt (from the
/// worker thread that ran it) with whether it succeeded: what a progress
/// bar counts. Successes may pass `config.episodes` by up to a thread
/// count's worth (the last batch runs in parallel); only the first
/// `config.episodes` are kept.
pub fn record_observed(
    config: &RecordConfig,
    on_attempt: &(dyn Fn(bool) + Sync),
) -> Result<(Vec<Episode>, RecordStats)> {
    let (episodes, _, stats) = record_inner(config, false, on_attempt)?;
    Ok((episodes, stats))
}

/// [`record_observed`], also returning each kept episode's scene at the
/// reset and after every tick (in episode order), for a viewer. The
/// episodes are the same as without.
pub fn record_scenes(
    config: &RecordConfig,
    on_attempt: &(dyn Fn(bool) + Sync),
) -> Result<Recorded> {
    record_inner(config, true, on_attempt)
}

/// The kept episodes, their scenes (empty unless asked for) and the stats.
pub type Recorded = (Vec<Episode>, Vec<SceneTrace>, RecordStats);

fn record_inner(
    config: &RecordConfig,
    scenes: bool,
    on_attempt: &(dyn Fn(bool) + Sync),
) -> Result<Recorded> {
    config.check()?;
    let task = Task::new(config.task.clone())?;
    match config.source {
        Source::Fr3 => record_arm(
            config,
            &task,
            HardwareUnit::fr3_unit_1(),
            TaskEnv::fr3,
            scenes,
            on_attempt,
        ),
        Source::Ur5 => record_arm(
            config,
            &task,
            HardwareUnit::ur5_unit_1(),
            TaskEnv::ur5,
            scenes,
            on_attempt,
        ),
        Source::HandHeld => record_with(
            config,
            None,
            |_| TaskEnv::hand(task.clone(), config.hand),
            scenes,
            on_attempt,
        ),
    }
}

/// [`record_observed`] on a robot arm built by `make`: its fleet's units
/// drawn around the configured unit (`unit1` if none), each attempt on its
/// unit.
fn record_arm<E, M>(
    config: &RecordConfig,
    task: &Task,
    unit1: HardwareUnit,
    make: M,
    scenes: bool,
    on_attempt: &(dyn Fn(bool) + Sync),
) -> Result<Recorded>
where
    E: Embodiment,
    M: Fn(Task, &ArmSpec) -> Result<TaskEnv<E>> + Sync,
{
    let base = config.arm.unit.clone().unwrap_or(unit1);
    let units = config.fleet.map(|f| f.units(&base));
    record_with(
        config,
        units.as_deref(),
        |u| {
            let spec = ArmSpec {
                unit: u.cloned().or_else(|| config.arm.unit.clone()),
                ..config.arm.clone()
            };
            make(task.clone(), &spec)
        },
        scenes,
        on_attempt,
    )
}

/// [`record`], then writes the episodes to the MCAP file `path`.
pub fn record_to_file(config: &RecordConfig, path: impl AsRef<Path>) -> Result<RecordStats> {
    let (episodes, mut stats) = record(config)?;
    let t0 = std::time::Instant::now();
    write_episodes(path, &episodes)?;
    stats.wall_time_s += t0.elapsed().as_secs_f64();
    Ok(stats)
}

#[cfg(test)]
#[path = "record_tests.rs"]
mod tests;
