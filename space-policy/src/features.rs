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
//! features that "proprio masking" zeroes (docs/conventions.md). The gripper width and the
//! task observations are never masked, so a masked policy still sees where
//! objects are relative to its hand.
//!
//! The features are raw (un-normalised); the policy normalises them with the
//! statistics stored in its checkpoint and then applies the mask.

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
        assert!(spec.write_step(&Step::default(), &mut out).is_err());
    }
}
