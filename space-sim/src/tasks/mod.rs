//! Manipulation tasks on the simulated arms: scenes, layouts, success
//! predicates, task observations, an [`Arm`](space_core::Arm)-like task
//! environment, scripted experts and demonstration recording.
//!
//! The six tasks stand in for the paper's real-robot tasks (docs/experiments.md):
//!
//! | task | what | paper analogue | time limit |
//! |---|---|---|---|
//! | [`TaskKind::PnpBox`] `pnp-box` | pick a 5 cm box (90 g; 530 g in the payload row) from the low area, place it on the 10 cm desk | PnP box | 14.5 s |
//! | [`TaskKind::Stack`] `stack` | pick a 4.5 cm cube, stack it on a 6 cm cube | cup stacking | 13.5 s |
//! | [`TaskKind::Sweep`] `sweep` | push a flat, slippery 10 cm slab into a 12 cm target square, open gripper, no grasp | cloth sweep | 14.5 s |
//! | [`TaskKind::MarkerToCup`] `marker-to-cup` | pick an upright 12 cm marker, drop it into a cup | bottle into pot | 14.5 s |
//! | [`TaskKind::MarkerFromCup`] `marker-from-cup` | take the marker out of the cup, put it on a tray | marker from cup | 15 s |
//! | [`TaskKind::PnpBowl`] `pnp-bowl` | move a soft, limp box from one bowl to another | doll bowl to bowl | 14 s |
//!
//! Time limits are about 1.5 × the expert's median completion time on FR3
//! unit 1 with the DROID controller at 15 Hz, measured over 40 random
//! layouts (medians 9.7, 8.9, 9.7, 9.6, 9.9, 9.5 s; example
//! `task_success`).

//! # Frames and scene
//!
//! Everything is in the robot's base frame (x forward, y left, z up; the
//! table top at z = 0, the base on it), on both arms. The start area is at
//! y < 0 in front of the robot, the goal area at y > 0. Each task's module
//! documents its objects, fixtures (fixed boxes: desk, cup, tray, bowls),
//! layout parameters, evaluation layouts and success predicate.
//!
//! # Layouts
//!
//! A layout is six numbers `[ox, oy, oyaw, gx, gy, gyaw]` (m, m, rad): where
//! the manipulated object (or its start container) stands and where its goal
//! site is (the place point, the second cube, the target square, the cup,
//! the tray, the second bowl). Training layouts are drawn uniformly from the
//! task's ranges ([`Task::random_layout`]); each task has ten fixed
//! evaluation layouts ([`Task::eval_layout`]), jittered per rollout by the
//! rollout's seed (±5 mm, ±0.05 rad, uniform) as the paper fixes object
//! locations.
//!
//! Model selection during training (`space train --val-every`) rolls out
//! on *validation* layouts ([`Task::validation_layout`]): drawn from the
//! training ranges like a training layout, but on a generator stream no
//! training or evaluation draw uses, and never within twice the evaluation
//! jitter of an evaluation layout in every parameter, so no validation
//! layout is (or is a jittered copy of) an evaluation layout.
//!
//! # Start
//!
//! Every embodiment starts an episode with its TCP at [`Layout::start`]:
//! one shared box of start poses and one TCP-frame convention for the FR3,
//! the UR5 and the hand-held gripper (module [`start`]).
//!
//! # Success
//!
//! Judged from the physics state after every tick by [`TaskEnv`], never from
//! a policy's belief; the first tick it holds is the completion time. Every
//! predicate requires the object to be released (not held by the gripper)
//! and at rest (speed below 5 cm/s).
//!
//! # Observations
//!
//! [`TaskObs`]: TCP pose (position, 6-D rotation), finger opening, object and
//! goal poses relative to the base and to the TCP, task id; its flat layout
//! is [`TaskObs::NAMES`] (stable; recorded as `task_obs` with
//! `task_obs_names`).

mod env;
pub mod expert;
pub mod hand;
mod marker;
mod obs;
mod pnp_bowl;
mod pnp_box;
pub mod record;
pub mod rollout;
mod scene;
mod stack;
pub mod start;
mod sweep;
pub mod tracking;

pub use env::{Embodiment, EmbodimentInfo, Fr3TaskEnv, Scene, TaskEnv, Ur5TaskEnv};
pub use obs::TaskObs;

use nalgebra::{UnitQuaternion, Vector3};
use rand::Rng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use space_core::{Pose, RangeSpec};

use crate::rapier::{BoxObject, Fixture, RapierPlantConfig};
use crate::{Error, Result};

/// The six tasks (see the [module docs](self)).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum TaskKind {
    /// Pick a box from the low area and place it on the desk.
    PnpBox,
    /// Stack a cube on another.
    Stack,
    /// Push a slab into a target region without grasping.
    Sweep,
    /// Drop a marker into a cup.
    MarkerToCup,
    /// Take a marker out of a cup and lay it on a tray.
    MarkerFromCup,
    /// Move a soft object from one bowl to another.
    PnpBowl,
}

impl TaskKind {
    /// All tasks, in task-id order.
    pub const ALL: [TaskKind; 6] = [
        TaskKind::PnpBox,
        TaskKind::Stack,
        TaskKind::Sweep,
        TaskKind::MarkerToCup,
        TaskKind::MarkerFromCup,
        TaskKind::PnpBowl,
    ];

    /// The tasks' names, in [`TaskKind::ALL`] order (as serialised and on
    /// the command line).
    pub const NAMES: &'static [&'static str] = &[
        "pnp-box",
        "stack",
        "sweep",
        "marker-to-cup",
        "marker-from-cup",
        "pnp-bowl",
    ];

    /// The task's name, e.g. `"pnp-box"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self.id()]
    }

    /// Parse a task name ([`TaskKind::name`]).
    pub fn parse(name: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|k| k.name() == name)
            .ok_or_else(|| Error::UnknownPreset {
                kind: "task",
                name: name.into(),
                known: "pnp-box, stack, sweep, marker-to-cup, marker-from-cup, pnp-bowl",
            })
    }

    /// The task id: the index in [`TaskKind::ALL`] (the one-hot entry of
    /// [`TaskObs`]).
    pub fn id(self) -> usize {
        self as usize
    }

    /// The natural-language instruction recorded with the task's episodes.
    pub fn instruction(self) -> &'static str {
        match self {
            TaskKind::PnpBox => "pick up the box and place it on the desk",
            TaskKind::Stack => "stack the small cube on the large cube",
            TaskKind::Sweep => "push the slab into the target square",
            TaskKind::MarkerToCup => "put the marker into the cup",
            TaskKind::MarkerFromCup => "take the marker out of the cup and put it on the tray",
            TaskKind::PnpBowl => "move the toy from one bowl to the other",
        }
    }

    /// Time limit of an evaluation rollout, s: about 1.5 × the expert's
    /// median completion time on FR3 unit 1 (DROID controller, 15 Hz; see
    /// the module docs).
    pub fn time_limit_s(self) -> f64 {
        match self {
            TaskKind::PnpBox => 14.5,
            TaskKind::Stack => 13.5,
            TaskKind::Sweep => 14.5,
            TaskKind::MarkerToCup => 14.5,
            TaskKind::MarkerFromCup => 15.0,
            TaskKind::PnpBowl => 14.0,
        }
    }
}

impl std::fmt::Display for TaskKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for TaskKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::parse(s)
    }
}

/// Which task, with its variant settings.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TaskConfig {
    /// The task. Default `pnp-box`.
    pub kind: TaskKind,
    /// Mass of the manipulated object, kg; `None` (default) = the task's
    /// own (90 g for `pnp-box`; 0.53 for the payload experiment). Range
    /// [`TaskConfig::OBJECT_MASS_KG`] = (0, 5] kg.
    pub object_mass: Option<f64>,
    /// Time limit, s; `None` (default) = [`TaskKind::time_limit_s`].
    pub time_limit_s: Option<f64>,
}

impl Default for TaskConfig {
    fn default() -> Self {
        Self {
            kind: TaskKind::PnpBox,
            object_mass: None,
            time_limit_s: None,
        }
    }
}

impl TaskConfig {
    /// Valid object masses, kg.
    pub const OBJECT_MASS_KG: RangeSpec<f64> = RangeSpec::new(0.0, 5.0).open_below().unit("kg");

    /// Check the ranges: the object mass in [`TaskConfig::OBJECT_MASS_KG`],
    /// a finite positive time limit.
    pub fn check(&self) -> Result<()> {
        if let Some(m) = self.object_mass {
            Self::OBJECT_MASS_KG.check("object_mass", m)?;
        }
        if let Some(t) = self.time_limit_s {
            if !(t.is_finite() && t > 0.0) {
                return Err(Error::InvalidParameter {
                    name: "time_limit_s",
                    value: t.to_string(),
                    reason: "must be finite and > 0".into(),
                });
            }
        }
        Ok(())
    }

    /// The task `kind` with its defaults.
    pub fn new(kind: TaskKind) -> Self {
        Self {
            kind,
            ..Default::default()
        }
    }
}

/// Where the task's objects and fixtures start and where the goal is, for
/// one rollout (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Layout {
    /// `[ox, oy, oyaw, gx, gy, gyaw]`: object (or start container) and goal
    /// site, base frame, m and rad, jitter included.
    pub params: [f64; 6],
    /// The evaluation layout this was jittered from, if any.
    pub eval_index: Option<usize>,
    /// The rollout seed that drew or jittered it.
    pub seed: u64,
    /// Start pose of each object's centre, base frame.
    pub objects: Vec<Pose>,
    /// Pose of each fixture's centre, base frame.
    pub fixtures: Vec<Pose>,
    /// The goal pose, base frame: where the object's centre should end up
    /// (for `stack` the top of the second cube at the start; the live goal is
    /// [`Task::goal`]).
    pub goal: Pose,
    /// Where the TCP starts, base frame: drawn from the shared start box
    /// by the seed for a training layout, fixed per evaluation layout
    /// ([`start`]).
    #[serde(default = "start::nominal_start")]
    pub start: Pose,
}

/// Rotation about the base z axis by `yaw` (rad).
pub(crate) fn yaw_rot(yaw: f64) -> UnitQuaternion<f64> {
    UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
}

/// A pose at `(x, y, z)` (m) turned `yaw` (rad) about z.
pub(crate) fn pose_xyz_yaw(x: f64, y: f64, z: f64, yaw: f64) -> Pose {
    Pose::new(Vector3::new(x, y, z), yaw_rot(yaw))
}

/// Largest speed of an object at rest, m/s.
pub(crate) const REST_SPEED: f64 = 0.05;

/// Half range of the evaluation layouts' jitter on the positions
/// (`ox, oy, gx, gy`), m.
pub const EVAL_JITTER_M: f64 = 0.005;
/// Half range of the evaluation layouts' jitter on the yaws (`oyaw, gyaw`), rad.
pub const EVAL_JITTER_RAD: f64 = 0.05;

/// The evaluation jitter of layout parameter `k` (m or rad).
fn eval_jitter(k: usize) -> f64 {
    if k % 3 == 2 {
        EVAL_JITTER_RAD
    } else {
        EVAL_JITTER_M
    }
}

/// The ChaCha8 stream of the validation layouts' draws
/// ([`Task::validation_layout`]); training layouts, training starts and the
/// evaluation jitter use stream 0.
pub const VALIDATION_STREAM: u64 = 0x7a11;

/// Salt of the validation layouts' seeds.
const VALIDATION_SALT: u64 = 0x7a11_da7e_0000_0001;

/// A task: its scene, layouts, success predicate and time limit.
#[derive(Clone, Debug, PartialEq)]
pub struct Task {
    config: TaskConfig,
    objects: Vec<BoxObject>,
    fixtures: Vec<Fixture>,
}

impl Task {
    /// The task for `config`.
    pub fn new(config: TaskConfig) -> Result<Self> {
        config.check()?;
        let (mut objects, fixtures) = match config.kind {
            TaskKind::PnpBox => pnp_box::scene(),
            TaskKind::Stack => stack::scene(),
            TaskKind::Sweep => sweep::scene(),
            TaskKind::MarkerToCup => marker::scene_to_cup(),
            TaskKind::MarkerFromCup => marker::scene_from_cup(),
            TaskKind::PnpBowl => pnp_bowl::scene(),
        };
        if let Some(m) = config.object_mass {
            objects[0].mass = m;
        }
        let mut task = Self {
            config,
            objects,
            fixtures,
        };
        // Default poses: the first evaluation layout, unjittered.
        let layout = task.layout_from(task.eval_params()[0], Some(0), 0);
        for (o, p) in task.objects.iter_mut().zip(&layout.objects) {
            o.pose = *p;
        }
        for (f, p) in task.fixtures.iter_mut().zip(&layout.fixtures) {
            f.pose = *p;
        }
        Ok(task)
    }

    /// The task `kind` with its defaults.
    pub fn of(kind: TaskKind) -> Self {
        // The defaults are valid by construction.
        match Self::new(TaskConfig::new(kind)) {
            Ok(t) => t,
            Err(_) => unreachable!("default task configs are valid"),
        }
    }

    /// Which task.
    pub fn kind(&self) -> TaskKind {
        self.config.kind
    }

    /// The settings.
    pub fn config(&self) -> &TaskConfig {
        &self.config
    }

    /// The time limit, s.
    pub fn time_limit_s(&self) -> f64 {
        self.config
            .time_limit_s
            .unwrap_or_else(|| self.config.kind.time_limit_s())
    }

    /// The free objects (object 0 is the one manipulated), at the first
    /// evaluation layout's poses.
    pub fn objects(&self) -> &[BoxObject] {
        &self.objects
    }

    /// The fixed boxes, at the first evaluation layout's poses.
    pub fn fixtures(&self) -> &[Fixture] {
        &self.fixtures
    }

    /// The rapier scene of the task: default table, its fixtures and
    /// objects, default gripper.
    pub fn scene(&self) -> RapierPlantConfig {
        RapierPlantConfig {
            objects: self.objects.clone(),
            fixtures: self.fixtures.clone(),
            ..Default::default()
        }
    }

    /// The ten evaluation layouts' parameters `[ox, oy, oyaw, gx, gy, gyaw]`
    /// (see each task's docs).
    pub fn eval_params(&self) -> &'static [[f64; 6]] {
        match self.config.kind {
            TaskKind::PnpBox => &pnp_box::EVAL,
            TaskKind::Stack => &stack::EVAL,
            TaskKind::Sweep => &sweep::EVAL,
            TaskKind::MarkerToCup => &marker::EVAL_TO_CUP,
            TaskKind::MarkerFromCup => &marker::EVAL_FROM_CUP,
            TaskKind::PnpBowl => &pnp_bowl::EVAL,
        }
    }

    /// Ranges `[lo, hi]` of the training layouts' parameters.
    pub fn ranges(&self) -> &'static [[f64; 2]; 6] {
        match self.config.kind {
            TaskKind::PnpBox => &pnp_box::RANGES,
            TaskKind::Stack => &stack::RANGES,
            TaskKind::Sweep => &sweep::RANGES,
            TaskKind::MarkerToCup => &marker::RANGES_TO_CUP,
            TaskKind::MarkerFromCup => &marker::RANGES_FROM_CUP,
            TaskKind::PnpBowl => &pnp_bowl::RANGES,
        }
    }

    /// Number of evaluation layouts.
    pub fn num_eval_layouts(&self) -> usize {
        self.eval_params().len()
    }

    /// Evaluation layout `index` (modulo the number of layouts), jittered by
    /// `seed` (±[`EVAL_JITTER_M`] on positions, ±[`EVAL_JITTER_RAD`] on
    /// yaws, uniform).
    pub fn eval_layout(&self, index: usize, seed: u64) -> Layout {
        let eval = self.eval_params();
        let i = index % eval.len();
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed);
        let mut p = eval[i];
        for (k, v) in p.iter_mut().enumerate() {
            let j = eval_jitter(k);
            *v += rng.random_range(-j..=j);
        }
        self.layout_from(p, Some(i), seed)
    }

    /// Whether the parameters `p` lie within twice the evaluation jitter of
    /// some evaluation layout in every parameter (a jittered evaluation
    /// layout always does: within once the jitter).
    pub fn near_eval_layout(&self, p: &[f64; 6]) -> bool {
        self.eval_params()
            .iter()
            .any(|e| (0..6).all(|k| (p[k] - e[k]).abs() <= 2.0 * eval_jitter(k)))
    }

    /// Validation layout `index` (any `usize`; a fixed layout per index),
    /// for the rollout seed `seed` (its sensor noise; the layout itself
    /// does not depend on it), for model selection while training.
    ///
    /// The parameters are drawn uniformly from [`Task::ranges`] and the
    /// start uniformly from the start box ([`start::validation_start`]),
    /// both on ChaCha8 stream [`VALIDATION_STREAM`] of a generator seeded
    /// from `index`: every training layout ([`Task::random_layout`]),
    /// training start and evaluation jitter is drawn on stream 0, so no
    /// validation draw shares its generator with any of them, whatever the
    /// seed `space record` used. A draw within twice the evaluation jitter
    /// of an evaluation layout in every parameter
    /// ([`Task::near_eval_layout`]) is rejected and drawn again, so a
    /// validation layout is never an evaluation layout, jittered or not.
    /// [`Layout::eval_index`] is `None`.
    pub fn validation_layout(&self, index: usize, seed: u64) -> Layout {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(
            (index as u64).wrapping_mul(0x9e37_79b9_7f4a_7c15) ^ VALIDATION_SALT,
        );
        rng.set_stream(VALIDATION_STREAM);
        let r = self.ranges();
        // Terminates: every task's ranges are far wider than the rejected
        // neighbourhoods (test `validation_layouts_are_never_evaluation_layouts`),
        // so a draw is rejected with a probability far below 1 %.
        let p = loop {
            let p: [f64; 6] = std::array::from_fn(|k| rng.random_range(r[k][0]..=r[k][1]));
            if !self.near_eval_layout(&p) {
                break p;
            }
        };
        let mut layout = self.layout_from(p, None, seed);
        layout.start = start::validation_start(index);
        layout
    }

    /// A random training layout drawn uniformly from [`Task::ranges`] by `seed`.
    pub fn random_layout(&self, seed: u64) -> Layout {
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::seed_from_u64(seed ^ 0x5eed_1a70);
        let r = self.ranges();
        let p = std::array::from_fn(|k| rng.random_range(r[k][0]..=r[k][1]));
        self.layout_from(p, None, seed)
    }

    /// The layout for parameters `p` (no jitter added).
    pub fn layout_from(&self, p: [f64; 6], eval_index: Option<usize>, seed: u64) -> Layout {
        let (objects, fixtures, goal) = match self.config.kind {
            TaskKind::PnpBox => pnp_box::place(&p),
            TaskKind::Stack => stack::place(&p),
            TaskKind::Sweep => sweep::place(&p),
            TaskKind::MarkerToCup => marker::place_to_cup(&p),
            TaskKind::MarkerFromCup => marker::place_from_cup(&p),
            TaskKind::PnpBowl => pnp_bowl::place(&p),
        };
        let start = match eval_index {
            Some(i) => start::eval_start(i),
            None => start::training_start(seed),
        };
        Layout {
            params: p,
            eval_index,
            seed,
            objects,
            fixtures,
            goal,
            start,
        }
    }

    /// The goal pose now (base frame): the layout's, except for `stack`,
    /// whose goal is the top of the second cube where it is now.
    pub fn goal(&self, layout: &Layout, scene: &dyn Scene) -> Pose {
        match self.config.kind {
            TaskKind::Stack => stack::goal(scene).unwrap_or(layout.goal),
            _ => layout.goal,
        }
    }

    /// Whether the task is accomplished in the physics state `scene`.
    pub fn success(&self, layout: &Layout, scene: &dyn Scene) -> bool {
        let held = scene.grasped_object().is_some();
        let at_rest = scene
            .object_velocity(0)
            .is_some_and(|v| v.norm() < REST_SPEED);
        let Some(obj) = scene.object_pose(0) else {
            return false;
        };
        if held || !at_rest {
            return false;
        }
        match self.config.kind {
            TaskKind::PnpBox => pnp_box::success(&obj),
            TaskKind::Stack => stack::success(&obj, scene),
            TaskKind::Sweep => sweep::success(&obj, layout, scene),
            TaskKind::MarkerToCup => marker::success_to_cup(&obj, layout),
            TaskKind::MarkerFromCup => marker::success_from_cup(&obj, layout),
            TaskKind::PnpBowl => pnp_bowl::success(&obj, layout),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::str::FromStr;

    #[test]
    fn task_names_round_trip() {
        assert_eq!(TaskKind::ALL.len(), TaskKind::NAMES.len());
        for (k, name) in TaskKind::ALL.into_iter().zip(TaskKind::NAMES) {
            assert_eq!(k.to_string(), *name);
            assert_eq!(TaskKind::from_str(name).unwrap(), k);
            assert_eq!(serde_json::to_value(k).unwrap(), *name);
        }
        assert!(TaskKind::from_str("juggle").is_err());
    }

    #[test]
    fn validation_layouts_are_never_evaluation_layouts() {
        for kind in TaskKind::ALL {
            let task = Task::of(kind);
            let r = task.ranges();
            // The rejection test catches every jittered evaluation layout.
            for i in 0..task.num_eval_layouts() {
                assert!(task.near_eval_layout(&task.eval_params()[i]));
                for seed in 0..50 {
                    assert!(task.near_eval_layout(&task.eval_layout(i, seed).params));
                }
            }
            let mut seen = Vec::new();
            for index in 0..2000 {
                let v = task.validation_layout(index, 7);
                assert!(!task.near_eval_layout(&v.params), "{kind} {index}: {v:?}");
                for (e, eval) in task.eval_params().iter().enumerate() {
                    assert_ne!(&v.params, eval);
                    assert_ne!(v.start, task.eval_layout(e, index as u64).start);
                }
                for (k, p) in v.params.iter().enumerate() {
                    assert!((r[k][0]..=r[k][1]).contains(p), "{kind} {index}: {p}");
                }
                assert!(start::in_start_box(&v.start, 1e-12, 1e-9));
                assert_eq!(v.eval_index, None);
                // A fixed layout per index; the seed is the rollout's.
                let again = task.validation_layout(index, 8);
                assert_eq!((again.params, again.start), (v.params, v.start));
                assert_eq!((v.seed, again.seed), (7, 8));
                seen.push(v.params);
            }
            // Not the training layouts `space record` draws from its seeds.
            for seed in 0..2000 {
                let t = task.random_layout(seed);
                assert!(!seen.contains(&t.params), "{kind}: seed {seed}");
            }
            seen.sort_by(|a, b| a.partial_cmp(b).unwrap());
            seen.dedup();
            assert_eq!(seen.len(), 2000, "{kind}: validation layouts repeat");
            // The rejected neighbourhoods are a small share of the ranges,
            // so the rejection loop ends after a draw or two.
            let near = (0..20_000)
                .filter(|&s| task.near_eval_layout(&task.random_layout(s).params))
                .count();
            assert!(near < 200, "{kind}: {near} of 20000 uniform draws rejected");
        }
    }

    #[test]
    fn object_mass_range() {
        let with = |m| TaskConfig {
            object_mass: Some(m),
            ..Default::default()
        };
        assert!(with(0.53).check().is_ok() && with(5.0).check().is_ok());
        for m in [0.0, -0.1, 5.01, f64::NAN, f64::INFINITY] {
            match with(m).check() {
                Err(Error::Core(space_core::Error::OutOfRange { name, range, .. })) => {
                    assert_eq!(name, "object_mass");
                    assert_eq!(range, "(0, 5] kg");
                }
                other => panic!("{m}: {other:?}"),
            }
            assert!(Task::new(with(m)).is_err());
        }
    }
}
