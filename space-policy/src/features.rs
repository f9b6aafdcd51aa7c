//! Observation features: the flat `f32` vector a policy reads.
//!
//! # Layout
//!
//! | index | name | what |
//! |---|---|---|
//! | 0, 1, 2 | `tcp_pos_x`, `tcp_pos_y`, `tcp_pos_z` | TCP position in the robot base frame, m |
//! | 3 … 8 | `tcp_rot6d_0` … `tcp_rot6d_5` | TCP orientation as [`Pose::rotation_6d`]: the first two columns of the rotation matrix, `[r00, r10, r20, r01, r11, r21]` |
//! | 9 | `gripper_width` | measured finger opening, m |
//! | 10 … | `task/<name>` | the step's `task_obs`, in the order of [`FeatureSpec::task_obs_names`] (SI units; object and goal poses relative to the TCP and to the base, as the recorder writes them) |
//!
//! Indices 0 … 8 ([`PROPRIO_RANGE`]) are the *absolute proprioception*: the
//! features that "proprio masking" zeroes, with every task-observation copy
//! of them and every absolute object or goal pose that, with its
//! TCP-relative counterpart, gives the TCP pose (docs/conventions.md). The
//! gripper width and the other task observations are never masked, so a
//! masked policy still sees where objects are relative to its hand.
//!
//! The features are raw (un-normalised); the policy normalises them with the
//! statistics stored in its checkpoint and then applies the mask.
//!
//! # Network input
//!
//! Callers always write the full layout above; the network reads a subset of
//! it, the [`InputLayout`] fitted by the trainer and stored in the
//! checkpoint (`input` in `model.json`, with the final names in
//! `feature_names`):
//!
//! - a feature that repeats another one is left out (the first copy is kept):
//!   the task observations `tcp.pos.*`, `tcp.rot6d.*` and `gripper.width`
//!   repeat features 0–9 ([`fixed_alias`]), and any feature whose values equal
//!   an earlier feature's bit for bit on every training sample is a copy too;
//! - a feature constant over the training set (std ≤ [`CONSTANT_STD`], e.g. the
//!   one-hot task id of a single-task dataset) is left out;
//! - proprio masking zeroes every network input that carries the absolute TCP
//!   pose ([`FeatureSpec::absolute_tcp`]: features 0–8, any task
//!   observation named as a TCP pose, and the absolute object and goal poses
//!   observed beside their TCP-relative ones, from which the TCP pose
//!   follows), so no copy leaks it;
//! - the last tick's achieved motion (task observations `tcp.delta.*`,
//!   [`motion_channel`]) is scaled like the motion outputs: one scale for
//!   its three linear entries, that scale over the lever arm for the
//!   angular ones, so the ≈ 1 mrad wrist wobble in roll and pitch stays as
//!   small to the network as it is to the arm.
//!
//! Checkpoints written before the input layout existed read every feature and
//! mask [`PROPRIO_RANGE`] ([`InputLayout::all`]).

use std::ops::Range;

use serde::{Deserialize, Serialize};
use space_core::dataset::{EpisodeMeta, Step};
use space_core::Pose;

use crate::{Error, Result};

/// Index range of the absolute TCP pose features (position and 6-D rotation),
/// the ones proprio masking zeroes.
pub const PROPRIO_RANGE: Range<usize> = 0..9;
/// Index of the gripper-width feature.
pub const GRIPPER_WIDTH_INDEX: usize = 9;
/// Index of the first task observation.
pub const TASK_OBS_START: usize = 10;
/// Names of the fixed (non-task) features, in order.
pub const FIXED_FEATURE_NAMES: [&str; TASK_OBS_START] = [
    "tcp_pos_x",
    "tcp_pos_y",
    "tcp_pos_z",
    "tcp_rot6d_0",
    "tcp_rot6d_1",
    "tcp_rot6d_2",
    "tcp_rot6d_3",
    "tcp_rot6d_4",
    "tcp_rot6d_5",
    "gripper_width",
];

/// The version of the rules that choose a checkpoint's network inputs
/// (which features are dropped, which proprio masking zeroes). It changes
/// whenever those rules do, so that a cache keyed by the training
/// configuration (`space reproduce`'s) does not reuse a checkpoint fitted
/// under other rules. 2: since 2026-12-25 masking also zeroes the absolute
/// object and goal poses ([`reveals_tcp_with_relative`]); 1: before.
pub const INPUT_RULES: u32 = 2;

/// Population std (in the feature's SI unit) at or below which a feature
/// counts as constant over the training set and is left out of the network
/// input.
pub const CONSTANT_STD: f64 = 1e-6;

/// Task-observation names that carry the absolute TCP pose (the simulator's
/// `TaskObs` layout spells them `tcp.pos.{x,y,z}` and `tcp.rot6d.{0..5}`):
/// the index of the fixed feature they repeat, or `None`. `gripper.width`
/// maps to [`GRIPPER_WIDTH_INDEX`].
pub fn fixed_alias(task_obs_name: &str) -> Option<usize> {
    let n = task_obs_name;
    let axis = |s: &str| match s {
        "x" => Some(0),
        "y" => Some(1),
        "z" => Some(2),
        _ => None,
    };
    if let Some(a) = n
        .strip_prefix("tcp.pos.")
        .or_else(|| n.strip_prefix("tcp_pos_"))
    {
        return axis(a);
    }
    if let Some(k) = n
        .strip_prefix("tcp.rot6d.")
        .or_else(|| n.strip_prefix("tcp_rot6d_"))
    {
        return match k.parse::<usize>() {
            Ok(k) if k < 6 => Some(3 + k),
            _ => None,
        };
    }
    match n {
        "gripper.width" | "gripper_width" => Some(GRIPPER_WIDTH_INDEX),
        _ => None,
    }
}

/// Whether task observation `name` is an absolute (base-frame) pose entry
/// of something other than the TCP (`<thing>.pos.{x,y,z}` or
/// `<thing>.rot6d.{0..5}`) whose TCP-relative counterpart
/// (`<thing>.rel.pos.*`, `<thing>.rel.rot6d.*`) is among `names` as well.
/// The two together give the TCP pose (position: absolute − relative;
/// rotation: `R_abs · R_relᵀ`), so proprio masking zeroes the absolute one
/// and leaves the relative one, which is what a masked policy acts on.
pub fn reveals_tcp_with_relative(name: &str, names: &[String]) -> bool {
    let Some((thing, rest)) = name.split_once('.') else {
        return false;
    };
    if thing == "tcp" || fixed_alias(name).is_some() {
        return false;
    }
    let entry_ok = match rest.split_once('.') {
        Some(("pos", a)) => matches!(a, "x" | "y" | "z"),
        Some(("rot6d", k)) => k.parse::<usize>().is_ok_and(|k| k < 6),
        _ => false,
    };
    entry_ok && {
        let relative = format!("{thing}.rel.{rest}");
        names.contains(&relative)
    }
}

/// The horizontal axis (0 = x, 1 = y) of a feature ([`FeatureSpec::names`]
/// spelling) that is an absolute, base-frame position: the TCP's fixed
/// `tcp_pos_x`/`tcp_pos_y`, or a task observation `task/<thing>.pos.x|y`
/// (the TCP's own included); `None` for everything else, the TCP-relative
/// poses (`<thing>.rel.pos.*`) among them. These are what
/// [`TrainConfig::shift_augment`](crate::TrainConfig::shift_augment) moves.
pub fn planar_axis(feature_name: &str) -> Option<usize> {
    let axis = |a: &str| match a {
        "x" => Some(0),
        "y" => Some(1),
        _ => None,
    };
    if let Some(a) = feature_name.strip_prefix("tcp_pos_") {
        return axis(a);
    }
    let task = feature_name.strip_prefix("task/")?;
    let (thing, rest) = task.split_once('.')?;
    if thing.is_empty() {
        return None;
    }
    axis(rest.strip_prefix("pos.")?)
}

/// Task-observation names that carry a motion per control tick in the
/// Δp's own units (the simulator's last delta, `tcp.delta.lin.{x,y,z}` in m
/// and `tcp.delta.ang.{x,y,z}` in rad): the motion channel they carry
/// (0–2 linear, 3–5 angular), or `None`. The trainer scales these inputs
/// like the motion outputs (see [`crate::ActionScale`]) instead of one by one.
pub fn motion_channel(task_obs_name: &str) -> Option<usize> {
    let n = task_obs_name;
    let (offset, axis) = if let Some(a) = n.strip_prefix("tcp.delta.lin.") {
        (0, a)
    } else {
        (3, n.strip_prefix("tcp.delta.ang.")?)
    };
    match axis {
        "x" => Some(offset),
        "y" => Some(offset + 1),
        "z" => Some(offset + 2),
        _ => None,
    }
}

/// Why a feature was left out of the network input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "reason")]
pub enum DropReason {
    /// The same quantity as an earlier, kept feature.
    Duplicate {
        /// The kept feature's name.
        of: String,
    },
    /// Constant over the training set (std ≤ [`CONSTANT_STD`]).
    Constant {
        /// Its value (the training-set mean).
        value: f32,
    },
}

/// A feature left out of the network input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DroppedFeature {
    /// Its name ([`FeatureSpec::names`]).
    pub name: String,
    /// Why.
    #[serde(flatten)]
    pub reason: DropReason,
}

/// Which of the features of a [`FeatureSpec`] enter the network, in which
/// order, and which of those proprio masking zeroes (see the module docs).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct InputLayout {
    /// Feature indices ([`FeatureSpec::names`] order) of the network inputs,
    /// in network-input order (increasing).
    pub indices: Vec<usize>,
    /// Network-input positions that carry the absolute TCP pose (zeroed by
    /// proprio masking).
    pub masked: Vec<usize>,
    /// The features left out, with why.
    pub dropped: Vec<DroppedFeature>,
}

impl InputLayout {
    /// Every feature of `spec`, masking [`PROPRIO_RANGE`]: the layout of
    /// checkpoints written before input layouts existed.
    pub fn all(spec: &FeatureSpec) -> Self {
        Self {
            indices: (0..spec.dim()).collect(),
            masked: PROPRIO_RANGE.collect(),
            dropped: Vec::new(),
        }
    }

    /// Number of network inputs.
    pub fn dim(&self) -> usize {
        self.indices.len()
    }

    /// The names of the network inputs, in order.
    pub fn names(&self, spec: &FeatureSpec) -> Vec<String> {
        let all = spec.names();
        self.indices
            .iter()
            .map(|&i| {
                all.get(i)
                    .cloned()
                    .unwrap_or_else(|| format!("feature {i}"))
            })
            .collect()
    }

    /// Check the layout against `spec`: indices increasing and in range,
    /// masked positions in range.
    pub fn validate(&self, spec: &FeatureSpec) -> Result<()> {
        let d = spec.dim();
        if self.indices.is_empty()
            || self.indices.windows(2).any(|w| w[0] >= w[1])
            || self.indices.last().is_some_and(|&i| i >= d)
        {
            return Err(Error::shape(
                "input layout indices",
                format!("increasing feature indices below {d}"),
                format!("{:?}", self.indices),
            ));
        }
        if self.masked.iter().any(|&m| m >= self.indices.len()) {
            return Err(Error::shape(
                "input layout masked positions",
                format!("positions below {}", self.indices.len()),
                format!("{:?}", self.masked),
            ));
        }
        Ok(())
    }

    /// Copy the network inputs out of a full feature vector `features`
    /// (length [`FeatureSpec::dim`]) into `out` (length [`InputLayout::dim`]).
    #[inline]
    pub fn gather(&self, features: &[f32], out: &mut [f32]) {
        for (o, &i) in out.iter_mut().zip(&self.indices) {
            *o = features[i];
        }
    }

    /// Zero the masked positions of a (normalised) network input.
    #[inline]
    pub fn mask(&self, input: &mut [f32]) {
        for &m in &self.masked {
            input[m] = 0.0;
        }
    }
}

/// The feature layout of a policy's observation vector (see the module docs):
/// the fixed TCP pose and gripper features followed by the named task
/// observations.
#[derive(Clone, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct FeatureSpec {
    /// Names of the task observations, in feature order (as in
    /// [`EpisodeMeta::task_obs_names`]).
    pub task_obs_names: Vec<String>,
}

impl FeatureSpec {
    /// A layout with these task observations.
    pub fn new(task_obs_names: Vec<String>) -> Self {
        Self { task_obs_names }
    }

    /// The layout an episode's steps are recorded in.
    pub fn from_meta(meta: &EpisodeMeta) -> Self {
        Self::new(meta.task_obs_names.clone())
    }

    /// Length of the feature vector: `10 + task_obs_names.len()`.
    pub fn dim(&self) -> usize {
        TASK_OBS_START + self.task_obs_names.len()
    }

    /// The name of every feature, in order (`task/` prefixed for task observations).
    pub fn names(&self) -> Vec<String> {
        FIXED_FEATURE_NAMES
            .iter()
            .map(|s| s.to_string())
            .chain(self.task_obs_names.iter().map(|n| format!("task/{n}")))
            .collect()
    }

    /// Whether each feature ([`FeatureSpec::names`] order) carries the
    /// absolute TCP pose, alone or together with another input: features
    /// 0–8 ([`PROPRIO_RANGE`]), every task observation whose name
    /// [`fixed_alias`] maps into that range, and every absolute object or
    /// goal pose entry observed beside its TCP-relative counterpart
    /// ([`reveals_tcp_with_relative`]). Proprio masking covers all of them.
    pub fn absolute_tcp(&self) -> Vec<bool> {
        PROPRIO_RANGE
            .map(|_| true)
            .chain([false])
            .chain(self.task_obs_names.iter().map(|n| {
                fixed_alias(n).is_some_and(|i| PROPRIO_RANGE.contains(&i))
                    || reveals_tcp_with_relative(n, &self.task_obs_names)
            }))
            .collect()
    }

    /// For each of this layout's task observations, its index in `names`
    /// (another recording's order). Fails naming the first missing one.
    pub fn task_obs_index_map(&self, names: &[String]) -> Result<Vec<usize>> {
        self.task_obs_names
            .iter()
            .map(|n| {
                names.iter().position(|m| m == n).ok_or_else(|| {
                    Error::shape(
                        "task observations",
                        format!("a task observation named `{n}`"),
                        format!("names {names:?}"),
                    )
                })
            })
            .collect()
    }

    /// Write the features of a TCP pose, a gripper width and task observations
    /// (in this layout's order) into `out` (length [`FeatureSpec::dim`]).
    /// Does not allocate on success: usable in a control loop.
    pub fn write_parts(
        &self,
        tcp_to_base: &Pose,
        gripper_width: f64,
        task_obs: &[f64],
        out: &mut [f32],
    ) -> Result<()> {
        if out.len() != self.dim() {
            return Err(Error::shape("feature buffer", self.dim(), out.len()));
        }
        if task_obs.len() != self.task_obs_names.len() {
            return Err(Error::shape(
                "task observations",
                self.task_obs_names.len(),
                task_obs.len(),
            ));
        }
        write_fixed(tcp_to_base, gripper_width, out);
        for (o, v) in out[TASK_OBS_START..].iter_mut().zip(task_obs) {
            *o = *v as f32;
        }
        Ok(())
    }

    /// Write the features of a recorded step whose `task_obs` follow this
    /// layout's order.
    pub fn write_step(&self, step: &Step, out: &mut [f32]) -> Result<()> {
        self.write_parts(&step.tcp_to_base, step.gripper_width, &step.task_obs, out)
    }

    /// Write the features of a step whose `task_obs` are in another order:
    /// `index_map` from [`FeatureSpec::task_obs_index_map`].
    pub fn write_step_mapped(
        &self,
        step: &Step,
        index_map: &[usize],
        out: &mut [f32],
    ) -> Result<()> {
        if out.len() != self.dim() || index_map.len() != self.task_obs_names.len() {
            return Err(Error::shape("feature buffer", self.dim(), out.len()));
        }
        write_fixed(&step.tcp_to_base, step.gripper_width, out);
        for (o, &i) in out[TASK_OBS_START..].iter_mut().zip(index_map) {
            *o = *step.task_obs.get(i).ok_or_else(|| {
                Error::shape(
                    "task observations",
                    format!("more than {i}"),
                    step.task_obs.len(),
                )
            })? as f32;
        }
        Ok(())
    }

    /// The features of a recorded step as an [`Observation`].
    pub fn observation(&self, step: &Step) -> Result<Observation> {
        let mut features = vec![0.0; self.dim()];
        self.write_step(step, &mut features)?;
        Ok(Observation { features })
    }
}

fn write_fixed(tcp: &Pose, gripper_width: f64, out: &mut [f32]) {
    out[0] = tcp.position.x as f32;
    out[1] = tcp.position.y as f32;
    out[2] = tcp.position.z as f32;
    for (o, v) in out[3..9].iter_mut().zip(tcp.rotation_6d()) {
        *o = v as f32;
    }
    out[GRIPPER_WIDTH_INDEX] = gripper_width as f32;
}

/// An observation for [`crate::MlpPolicy`]: raw features in a
/// [`FeatureSpec`]'s layout. Any `AsRef<[f32]>` (a `Vec<f32>`, an array)
/// works as well.
#[derive(Clone, Debug, Default, PartialEq)]
#[must_use]
pub struct Observation {
    /// The raw (un-normalised) feature vector.
    pub features: Vec<f32>,
}

impl AsRef<[f32]> for Observation {
    fn as_ref(&self) -> &[f32] {
        &self.features
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{UnitQuaternion, Vector3};

    #[test]
    fn planar_axis_finds_the_absolute_horizontal_positions_only() {
        let cases = [
            ("tcp_pos_x", Some(0)),
            ("tcp_pos_y", Some(1)),
            ("tcp_pos_z", None),
            ("tcp_rot6d_0", None),
            ("gripper_width", None),
            ("task/tcp.pos.x", Some(0)),
            ("task/object.pos.x", Some(0)),
            ("task/object.pos.y", Some(1)),
            ("task/goal.pos.y", Some(1)),
            ("task/object.pos.z", None),
            ("task/object.rel.pos.x", None),
            ("task/goal.rel.pos.y", None),
            ("task/object.rot6d.0", None),
            ("task/tcp.delta.lin.x", None),
            ("task/.pos.x", None),
            ("object.pos.x", None),
        ];
        for (name, want) in cases {
            assert_eq!(planar_axis(name), want, "{name}");
        }
    }

    #[test]
    fn layout_and_names() {
        let spec = FeatureSpec::new(vec!["obj_x".into(), "obj_y".into()]);
        assert_eq!(spec.dim(), 12);
        let names = spec.names();
        assert_eq!(names[0], "tcp_pos_x");
        assert_eq!(names[9], "gripper_width");
        assert_eq!(names[11], "task/obj_y");
        let step = Step {
            tcp_to_base: Pose::new(
                Vector3::new(0.4, -0.1, 0.3),
                UnitQuaternion::from_euler_angles(0.0, 0.0, 0.5),
            ),
            gripper_width: 0.04,
            task_obs: vec![1.0, 2.0],
            ..Step::default()
        };
        let obs = spec.observation(&step).unwrap();
        assert_eq!(&obs.features[..3], &[0.4, -0.1, 0.3]);
        assert!((obs.features[3] - 0.5f32.cos()).abs() < 1e-6);
        assert!((obs.features[4] - 0.5f32.sin()).abs() < 1e-6);
        assert_eq!(obs.features[9], 0.04);
        assert_eq!(&obs.features[10..], &[1.0, 2.0]);
        // reordered recording
        let map = spec
            .task_obs_index_map(&["obj_y".into(), "obj_x".into()])
            .unwrap();
        assert_eq!(map, vec![1, 0]);
        let mut out = vec![0.0; 12];
        let swapped = Step {
            task_obs: vec![2.0, 1.0],
            ..step.clone()
        };
        spec.write_step_mapped(&swapped, &map, &mut out).unwrap();
        assert_eq!(out, obs.features);
        assert!(spec.task_obs_index_map(&["obj_x".into()]).is_err());
        // copies of the fixed features among the task observations
        assert_eq!(fixed_alias("tcp.pos.z"), Some(2));
        assert_eq!(fixed_alias("tcp.rot6d.5"), Some(8));
        assert_eq!(fixed_alias("tcp.rot6d.6"), None);
        assert_eq!(fixed_alias("gripper.width"), Some(GRIPPER_WIDTH_INDEX));
        assert_eq!(fixed_alias("object.rel.pos.x"), None);
        let sim = FeatureSpec::new(vec![
            "tcp.pos.x".into(),
            "gripper.width".into(),
            "obj".into(),
        ]);
        let abs = sim.absolute_tcp();
        assert_eq!(abs.iter().filter(|a| **a).count(), 10);
        assert!(abs[10] && !abs[9] && !abs[11] && !abs[12]);
        // an absolute object pose beside its relative one gives the TCP pose
        let names: Vec<String> = [
            "object.pos.x",
            "object.rot6d.5",
            "object.rel.pos.x",
            "object.rel.rot6d.5",
            "goal.pos.y",
            "object.rot6d.6",
            "tcp.delta.lin.x",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect();
        let reveals: Vec<bool> = names
            .iter()
            .map(|n| reveals_tcp_with_relative(n, &names))
            .collect();
        // goal.pos.y has no relative counterpart here; rot6d.6 is no entry
        assert_eq!(reveals, [true, true, false, false, false, false, false]);
        let abs = FeatureSpec::new(names).absolute_tcp();
        assert_eq!(&abs[10..], &[true, true, false, false, false, false, false]);
        let all = InputLayout::all(&sim);
        assert_eq!(all.dim(), 13);
        all.validate(&sim).unwrap();
        let bad = InputLayout {
            indices: vec![3, 2],
            ..all.clone()
        };
        assert!(bad.validate(&sim).is_err());
        assert!(spec.write_step(&Step::default(), &mut out).is_err());
    }
}
