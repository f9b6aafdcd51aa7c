//! The task observation and its flat, named layout.

use nalgebra::Vector3;
use space_core::Pose;

use super::TaskKind;
use crate::{Error, Result};

/// What a state-based policy observes at a tick (docs/conventions.md).
///
/// The flat layout ([`TaskObs::NAMES`], [`TaskObs::DIM`] = 58 entries) is
/// stable (entries are only ever appended); datasets record it as `task_obs`
/// with `task_obs_names`, and readers match entries by name, so a recording
/// made before an entry existed still loads (it lacks that entry):
///
/// | index | names | what |
/// |---|---|---|
/// | 0–2 | `tcp.pos.{x,y,z}` | measured TCP position, base frame, m |
/// | 3–8 | `tcp.rot6d.{0..5}` | TCP rotation, base frame, 6-D (first two matrix columns) |
/// | 9 | `gripper.width` | measured finger opening, m |
/// | 10–12 | `object.pos.{x,y,z}` | object centre, base frame, m |
/// | 13–18 | `object.rot6d.{0..5}` | object rotation, base frame, 6-D |
/// | 19–21 | `object.rel.pos.{x,y,z}` | object centre − TCP position, base axes, m |
/// | 22–27 | `object.rel.rot6d.{0..5}` | object rotation in the TCP frame (`R_tcpᵀ R_obj`), 6-D |
/// | 28–30 | `goal.pos.{x,y,z}` | goal pose position, base frame, m |
/// | 31–36 | `goal.rot6d.{0..5}` | goal rotation, base frame, 6-D |
/// | 37–39 | `goal.rel.pos.{x,y,z}` | goal − TCP position, base axes, m |
/// | 40–45 | `goal.rel.rot6d.{0..5}` | goal rotation in the TCP frame, 6-D |
/// | 46–51 | `task.{pnp-box,…,pnp-bowl}` | one-hot task id ([`TaskKind::id`]) |
/// | 52–54 | `tcp.delta.lin.{x,y,z}` | TCP motion over the last control tick, base frame, m: measured position now − measured position one tick ago |
/// | 55–57 | `tcp.delta.ang.{x,y,z}` | TCP rotation over the last tick, base frame, rad: rotation vector of `R_now R_prevᵀ` |
///
/// The last delta is what the arm achieved, not what it was commanded: the
/// hand-held source has it as well, and it is zero at the first tick of a
/// rollout. It tells a state-based policy where the hand is going (the
/// controller's lag that a pose alone does not show) and is not absolute
/// pose, so proprio masking leaves it. It is per tick, not per second, like
/// the Δp a policy predicts: a policy run at another control rate reads the
/// same deltas it acts in.
///
/// The relative positions are offsets in base axes (what a base-frame Δp
/// policy acts along); the relative rotations are in the TCP frame.
/// "Proprio masking" zeroes entries 0–8 ([`TaskObs::PROPRIO`]) and the
/// absolute object and goal poses (10–18, 28–36: with the relative ones they
/// give the TCP pose; `space-policy` finds them by name), so a masked policy
/// still sees where the object and goal are relative to its hand. Object and goal poses are the simulator's true state; the TCP pose
/// is the arm's measurement (with the unit's sensor noise).
#[derive(Clone, Copy, Debug, PartialEq)]
#[must_use]
pub struct TaskObs {
    /// The task.
    pub task: TaskKind,
    /// Measured TCP pose, base frame.
    pub tcp: Pose,
    /// Measured finger opening, m.
    pub gripper_width: f64,
    /// The manipulated object's pose (its centre), base frame.
    pub object: Pose,
    /// The goal pose, base frame.
    pub goal: Pose,
    /// Measured TCP motion over the last control tick, base frame: linear
    /// m (`lin`, entries 0–2) then angular rad (`ang`, entries 3–5,
    /// rotation vector); zero at a rollout's first tick.
    pub tcp_delta: space_core::Vec6,
}

macro_rules! names {
    ($($s:literal),* $(,)?) => { [$($s),*] };
}

impl TaskObs {
    /// Length of the flat layout.
    pub const DIM: usize = 58;

    /// Indices of the absolute TCP pose (zeroed by proprio masking).
    pub const PROPRIO: std::ops::Range<usize> = 0..9;

    /// Names of the flat layout's entries, in order.
    pub const NAMES: [&'static str; 58] = names![
        "tcp.pos.x",
        "tcp.pos.y",
        "tcp.pos.z",
        "tcp.rot6d.0",
        "tcp.rot6d.1",
        "tcp.rot6d.2",
        "tcp.rot6d.3",
        "tcp.rot6d.4",
        "tcp.rot6d.5",
        "gripper.width",
        "object.pos.x",
        "object.pos.y",
        "object.pos.z",
        "object.rot6d.0",
        "object.rot6d.1",
        "object.rot6d.2",
        "object.rot6d.3",
        "object.rot6d.4",
        "object.rot6d.5",
        "object.rel.pos.x",
        "object.rel.pos.y",
        "object.rel.pos.z",
        "object.rel.rot6d.0",
        "object.rel.rot6d.1",
        "object.rel.rot6d.2",
        "object.rel.rot6d.3",
        "object.rel.rot6d.4",
        "object.rel.rot6d.5",
        "goal.pos.x",
        "goal.pos.y",
        "goal.pos.z",
        "goal.rot6d.0",
        "goal.rot6d.1",
        "goal.rot6d.2",
        "goal.rot6d.3",
        "goal.rot6d.4",
        "goal.rot6d.5",
        "goal.rel.pos.x",
        "goal.rel.pos.y",
        "goal.rel.pos.z",
        "goal.rel.rot6d.0",
        "goal.rel.rot6d.1",
        "goal.rel.rot6d.2",
        "goal.rel.rot6d.3",
        "goal.rel.rot6d.4",
        "goal.rel.rot6d.5",
        "task.pnp-box",
        "task.stack",
        "task.sweep",
        "task.marker-to-cup",
        "task.marker-from-cup",
        "task.pnp-bowl",
        "tcp.delta.lin.x",
        "tcp.delta.lin.y",
        "tcp.delta.lin.z",
        "tcp.delta.ang.x",
        "tcp.delta.ang.y",
        "tcp.delta.ang.z",
    ];

    /// Entries of the layout before the last delta was appended (recordings
    /// made before 2026-12-17 have only these).
    pub const DIM_WITHOUT_DELTA: usize = 52;

    /// The last-delta entries (`tcp.delta.lin.x` … `tcp.delta.ang.z`).
    pub const DELTA: std::ops::Range<usize> = 52..58;

    /// The names as owned strings (for [`EpisodeMeta::task_obs_names`](space_core::dataset::EpisodeMeta::task_obs_names)).
    pub fn names() -> Vec<String> {
        Self::NAMES.iter().map(|s| s.to_string()).collect()
    }

    /// Writes the flat layout into `out`.
    pub fn write(&self, out: &mut [f64; Self::DIM]) {
        let put3 = |o: &mut [f64], v: &Vector3<f64>| o.copy_from_slice(v.as_slice());
        put3(&mut out[0..3], &self.tcp.position);
        out[3..9].copy_from_slice(&self.tcp.rotation_6d());
        out[9] = self.gripper_width;
        let inv = self.tcp.rotation.inverse();
        for (base, pose) in [(10, &self.object), (28, &self.goal)] {
            put3(&mut out[base..base + 3], &pose.position);
            out[base + 3..base + 9].copy_from_slice(&pose.rotation_6d());
            put3(
                &mut out[base + 9..base + 12],
                &(pose.position - self.tcp.position),
            );
            let rel = Pose::new(Vector3::zeros(), inv * pose.rotation);
            out[base + 12..base + 18].copy_from_slice(&rel.rotation_6d());
        }
        for (i, v) in out[46..52].iter_mut().enumerate() {
            *v = if i == self.task.id() { 1.0 } else { 0.0 };
        }
        out[Self::DELTA].copy_from_slice(self.tcp_delta.as_slice());
    }

    /// The last-delta entries from two measured TCP poses one control tick
    /// apart: see [`TaskObs::tcp_delta`].
    pub fn delta(prev_to_base: &Pose, now_to_base: &Pose) -> space_core::Vec6 {
        let lin = now_to_base.position - prev_to_base.position;
        let ang = (now_to_base.rotation * prev_to_base.rotation.inverse()).scaled_axis();
        space_core::Vec6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z)
    }

    /// The flat layout as a vector.
    pub fn to_vec(&self) -> Vec<f64> {
        let mut out = [0.0; Self::DIM];
        self.write(&mut out);
        out.to_vec()
    }

    /// The observation from its flat layout (the inverse of
    /// [`TaskObs::write`]; the relative entries are not read). A layout of
    /// [`TaskObs::DIM_WITHOUT_DELTA`] entries (an older recording) reads
    /// as a zero last delta.
    pub fn from_slice(v: &[f64]) -> Result<Self> {
        if (v.len() != Self::DIM && v.len() != Self::DIM_WITHOUT_DELTA)
            || !v.iter().all(|x| x.is_finite())
        {
            return Err(Error::InvalidParameter {
                name: "task_obs",
                value: format!("{} entries", v.len()),
                reason: format!(
                    "needs {} finite entries ({} in recordings without the last delta)",
                    Self::DIM,
                    Self::DIM_WITHOUT_DELTA
                ),
            });
        }
        let pose = |p: usize| {
            let r: [f64; 6] = std::array::from_fn(|k| v[p + 3 + k]);
            Pose::new(
                Vector3::new(v[p], v[p + 1], v[p + 2]),
                Pose::rotation_from_6d(&r),
            )
        };
        let task = (0..6)
            .max_by(|&a, &b| v[46 + a].total_cmp(&v[46 + b]))
            .map(|i| TaskKind::ALL[i])
            .unwrap_or(TaskKind::PnpBox);
        Ok(Self {
            task,
            tcp: pose(0),
            gripper_width: v[9],
            object: pose(10),
            goal: pose(28),
            tcp_delta: match v.get(Self::DELTA) {
                Some(w) => space_core::Vec6::from_column_slice(w),
                None => space_core::Vec6::zeros(),
            },
        })
    }
}
