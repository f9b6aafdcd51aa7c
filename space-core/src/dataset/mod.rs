//! Episode datasets in MCAP.
//!
//! The episode types ([`Episode`], [`EpisodeMeta`], [`Step`], ...) are always
//! here; the MCAP reader and writer (and the schema constants) need the
//! `mcap` cargo feature, on by default (it pulls zstd and lz4, which are C).
//!
//! An [`Episode`] is its [`EpisodeMeta`] (robot, hardware unit, controller and
//! gains, control rate, task, instruction, seed, source kind) and a stream of
//! [`Step`]s (timestamp, TCP pose, gripper, optional executed command,
//! optional joint positions, task observations). Many episodes go in one file.
//!
//! # Layout
//!
//! Three channels, all with self-describing schemas in the file:
//!
//! | topic | schema (encoding) | messages | what |
//! |---|---|---|---|
//! | [`STEP_TOPIC`] `/step` | [`STEP_SCHEMA_NAME`] (`ros2msg`, text in [`STEP_SCHEMA`]) | `cdr` | one per step, typed |
//! | [`POSE_TOPIC`] `/tcp_pose` | [`POSE_SCHEMA_NAME`] (`ros2msg`) | `cdr` | the TCP pose again, Foxglove's `PoseInFrame`, frame `base` |
//! | [`EPISODE_TOPIC`] `/episode` | [`EPISODE_SCHEMA_NAME`] (`jsonschema`) | `json` | one per episode, after its steps |
//!
//! The steps are little-endian CDR, the ROS 2 wire format, so Foxglove Studio
//! and Python's `mcap` + `mcap-ros2-support` decode them without any code
//! from this crate, while this reader decodes over two million typed steps
//! per second on one core (see `benches/mcap_read.rs`). The pose channel uses
//! the schema name Foxglove recognises, so the trajectory shows in its 3-D
//! panel. The episode message
//! `{"format_version": 1, "step_count": N, "meta": {…}}` is the completion
//! marker: an episode counts only once that message, carrying the number of
//! steps written before it, has been read. The MCAP `sequence` of a step is
//! its index in the episode, and that of an episode message the episode's
//! index in the file, so a lost step or episode is noticed.
//!
//! Episodes are grouped by file order, and each step also carries its
//! `episode_id`. **The file has one timeline:** the first episode's log
//! times are its steps' timestamps, and each later episode starts
//! [`EPISODE_GAP_NS`] (1 s) after the previous one's last step, its steps
//! keeping their spacing. So 50 episodes play one after the other in a
//! viewer instead of stacking on one 12 s span. The step message's own
//! `timestamp_ns` stays the recording's clock (what [`read_episodes`]
//! returns); the pose channel's `timestamp` is the log time, so the 3-D
//! panel follows the timeline. Each episode's range is in its episode
//! message (`log_time_ns: [first, last]`) and in an MCAP metadata record
//! named `episode <id>` (`episode_id`, `log_time_start_ns`,
//! `log_time_end_ns`, `steps`, `robot`, `task`), which viewers list. Files
//! written before 2026-12-17 have the recording's clock as log time and no
//! ranges; they read the same.
//!
//! # Integrity
//!
//! Each episode ends its own MCAP chunk, and every chunk carries a CRC which
//! the reader checks before decoding it; the data section, summary and footer
//! CRCs are checked too. [`read_episodes`] fails on any damage with an
//! [`Error::Dataset`](crate::Error::Dataset) naming the file and what is
//! wrong; [`read_episodes_partial`] (or [`EpisodeReader`], which streams)
//! returns every complete episode before the damage as well. The reader reads
//! the file front to back and does not need the index at the end, which a
//! truncated file lacks.
//!
//! Writes are atomic: [`DatasetWriter`] writes a temporary file next to the
//! target and renames it over the target in [`DatasetWriter::finish`].
//!
//! ```
//! # #[cfg(feature = "mcap")] {
//! use space_core::dataset::{read_episodes, write_episodes, Episode, EpisodeMeta, Step};
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("demo.mcap");
//! let episode = Episode {
//!     meta: EpisodeMeta { episode_id: 7, robot: "fr3".into(), ..EpisodeMeta::default() },
//!     steps: vec![Step::default(); 3],
//! };
//! write_episodes(&path, std::slice::from_ref(&episode)).unwrap();
//! assert_eq!(read_episodes(&path).unwrap(), vec![episode]);
//! # }
//! ```

use std::collections::BTreeMap;

use serde::{Deserialize, Serialize};

use crate::{Pose, RotationConvention, Vec6};

#[cfg(feature = "mcap")]
mod chunk_guard;
#[cfg(feature = "mcap")]
mod format;
#[cfg(feature = "mcap")]
mod reader;
#[cfg(feature = "mcap")]
mod writer;

#[cfg(all(test, feature = "mcap"))]
mod tests;

#[cfg(feature = "mcap")]
pub use format::{
    BASE_FRAME_ID, EPISODE_SCHEMA_NAME, EPISODE_TOPIC, POSE_SCHEMA, POSE_SCHEMA_NAME, POSE_TOPIC,
    STEP_SCHEMA, STEP_SCHEMA_NAME, STEP_TOPIC,
};
#[cfg(feature = "mcap")]
pub use reader::{read_episodes, read_episodes_partial, EpisodeReader, PartialRead};
#[cfg(feature = "mcap")]
pub use writer::{write_episodes, ChunkCompression, DatasetWriter, WriterOptions, EPISODE_GAP_NS};

/// Where an episode's motion came from.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SourceKind {
    /// A robot arm executing commands (the step commands are recorded).
    #[default]
    Robot,
    /// A hand-held gripper (UMI-style): poses and gripper only, no commands.
    HandHeld,
}

/// The low-level controller that executed the commands, and its gains.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ControllerInfo {
    /// Controller name, e.g. `"droid_joint_impedance"` or `"osc"`.
    pub name: String,
    /// Gains by name, each a vector in the controller's own units, e.g.
    /// `"kq"`, `"kqd"` (joint stiffness N·m/rad, damping N·m·s/rad) and `"kx"`,
    /// `"kxd"` (Cartesian stiffness N/m | N·m/rad, damping) for DROID's joint
    /// impedance, or `"kp"`, `"kd"` for an operational-space controller.
    pub gains: BTreeMap<String, Vec<f64>>,
}

/// Everything about an episode that is not per step.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct EpisodeMeta {
    /// Identifier of the episode, unique within its dataset by convention.
    pub episode_id: u64,
    /// Robot model, e.g. `"fr3"`, `"ur5"`, `"hand_held_gripper"`.
    pub robot: String,
    /// Which unit of that model (a serial number or a simulated unit's name).
    pub hardware_unit: String,
    /// The controller that executed the commands, with its gains.
    pub controller: ControllerInfo,
    /// Policy step rate, Hz (one step per control tick); 0 when unknown.
    pub control_rate_hz: f64,
    /// Task name, e.g. `"pnp-box"`.
    pub task: String,
    /// Natural-language instruction given for the episode.
    pub instruction: String,
    /// Seed of the rollout (sensor noise, initial-state jitter), 0 when not seeded.
    pub seed: u64,
    /// Whether a robot or a hand-held gripper produced the motion.
    pub source: SourceKind,
    /// How the rotation part of [`Step::command`] (and of flat deltas derived
    /// from this episode) is written.
    pub rotation_convention: RotationConvention,
    /// Names of the entries of [`Step::task_obs`], in order.
    pub task_obs_names: Vec<String>,
    /// Names of the entries of [`Step::joint_positions`], in order.
    pub joint_names: Vec<String>,
    /// Whether the episode succeeded, if judged.
    pub success: Option<bool>,
    /// Free-form extra metadata.
    pub extra: BTreeMap<String, String>,
}

/// One control tick: the state sampled just before the command was issued
/// (docs/conventions.md), and the command executed.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Step {
    /// Time the pose was sampled, ns (the recording's clock).
    pub timestamp_ns: u64,
    /// TCP pose in the robot base frame (position m).
    pub tcp_to_base: Pose,
    /// Measured finger opening, m.
    pub gripper_width: f64,
    /// Commanded absolute gripper target in [0, 1]: 0 open, 1 closed.
    pub gripper_target: f64,
    /// Executed (post-clip) Cartesian delta command `[lin; ang]` in the base
    /// frame (m; rad, the rotation part in the episode's
    /// [`EpisodeMeta::rotation_convention`]). `None` for hand-held data.
    pub command: Option<Vec6>,
    /// Joint positions, rad, named by [`EpisodeMeta::joint_names`]; empty when absent.
    pub joint_positions: Vec<f64>,
    /// Task observations (object and goal poses …, SI units), named by
    /// [`EpisodeMeta::task_obs_names`].
    pub task_obs: Vec<f64>,
}

/// An episode: its metadata and its steps in time order.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Episode {
    /// Per-episode metadata.
    pub meta: EpisodeMeta,
    /// The steps, in time order.
    pub steps: Vec<Step>,
}

impl Episode {
    /// An episode from its metadata and steps.
    pub fn new(meta: EpisodeMeta, steps: Vec<Step>) -> Self {
        Self { meta, steps }
    }

    /// Number of steps.
    pub fn len(&self) -> usize {
        self.steps.len()
    }

    /// True when the episode has no steps.
    pub fn is_empty(&self) -> bool {
        self.steps.is_empty()
    }

    /// The TCP poses (base frame), one per step.
    pub fn poses(&self) -> impl ExactSizeIterator<Item = &Pose> + '_ {
        self.steps.iter().map(|s| &s.tcp_to_base)
    }

    /// The executed commands (base frame), one per step, `None` where absent.
    pub fn commands(&self) -> impl ExactSizeIterator<Item = Option<&Vec6>> + '_ {
        self.steps.iter().map(|s| s.command.as_ref())
    }

    /// The gripper targets in [0, 1], one per step.
    pub fn gripper_targets(&self) -> impl ExactSizeIterator<Item = f64> + '_ {
        self.steps.iter().map(|s| s.gripper_target)
    }
}
