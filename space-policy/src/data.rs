//! Training sources and the per-step chunk samples built from them.
//!
//! A [`Source`] is a set of episodes from one embodiment (an FR3, a UR5, a
//! hand-held gripper) with three per-source choices: the action target
//! ([`ActionTarget::StateDelta`], the default, or [`ActionTarget::Command`]),
//! proprio masking, and its sampling weight in co-training.
//!
//! Every step `t` of an episode with at least one following step gives one
//! sample: the step's features ([`crate::features`]) and the chunk of the
//! `H` per-step actions from `t` (relabelled by
//! [`space_core::relabel::actions_from_poses`] or
//! [`space_core::relabel::actions_from_commands`], padded and masked past the
//! end by [`space_core::relabel::chunk_at`]). Each action is the 6-D part in
//! the model's rotation convention followed by the absolute gripper target;
//! with the [`GripperHead::Classifier`] head that target becomes a class
//! label (1 = closed when the target is > 0.5, else 0). Steps a recording
//! perturbed (`extra.perturbed_steps`, DART-style, see
//! `space_sim::tasks::record`) are masked out of every chunk, for either
//! target: their labels include the push.
//!
//! The samples hold the full feature vector until the input layout is fitted
//! (`fit_normalizers`); normalising then keeps only the network inputs.

use space_core::dataset::{Episode, SourceKind};
use space_core::relabel::{actions_from_commands, actions_from_poses, chunk_at};
use space_core::{Action, ActionTarget, CartesianDelta, RotationConvention, Vec6};

use crate::features::{
    fixed_alias, motion_channel, DropReason, DroppedFeature, FeatureSpec, InputLayout,
    CONSTANT_STD, TASK_OBS_START,
};
use crate::norm::{Moments, Normalizer};
use crate::policy::GripperHead;
use crate::train::ActionScale;
use crate::{Error, Result};

/// Width of one action: 6-D motion + gripper.
pub const ACTION_DIM: usize = 7;

/// One training source (see the module docs).
#[derive(Clone, Debug)]
pub struct Source {
    /// Name, used in logs, errors and the checkpoint metadata (e.g. `"fr3"`).
    pub name: String,
    /// The episodes.
    pub episodes: Vec<Episode>,
    /// What the policy learns from this source. Default
    /// [`ActionTarget::StateDelta`]; [`ActionTarget::Command`] needs recorded
    /// commands on every step but the last.
    pub target: ActionTarget,
    /// Zero the absolute TCP pose features (every copy:
    /// [`FeatureSpec::absolute_tcp`]) of this source's samples after normalisation (docs/conventions.md). Default false.
    pub proprio_mask: bool,
    /// Relative share of each batch (co-training). Weights are normalised
    /// over the sources; equal weights (the default, 1.0) give the paper's
    /// 50/50 balance for two sources regardless of their sizes.
    pub weight: f64,
}

impl Source {
    /// A source with the defaults: state-delta target, no masking, weight 1.
    pub fn new(name: impl Into<String>, episodes: Vec<Episode>) -> Self {
        Self {
            name: name.into(),
            episodes,
            target: ActionTarget::StateDelta,
            proprio_mask: false,
            weight: 1.0,
        }
    }

    /// Set the action target.
    #[must_use = "returns the changed source"]
    pub fn with_target(mut self, target: ActionTarget) -> Self {
        self.target = target;
        self
    }

    /// Set proprio masking.
    #[must_use = "returns the changed source"]
    pub fn with_proprio_mask(mut self, mask: bool) -> Self {
        self.proprio_mask = mask;
        self
    }

    /// Set the sampling weight.
    #[must_use = "returns the changed source"]
    pub fn with_weight(mut self, weight: f64) -> Self {
        self.weight = weight;
        self
    }

    pub(crate) fn err(&self, episode_id: Option<u64>, reason: impl Into<String>) -> Error {
        Error::Data {
            source_name: self.name.clone(),
            episode_id,
            reason: reason.into(),
        }
    }
}

/// The steps of `ep` a recording perturbed (its `extra.perturbed_steps`,
/// a JSON array of step indices; none when absent or unreadable).
pub(crate) fn perturbed_steps(ep: &Episode) -> Vec<usize> {
    ep.meta
        .extra
        .get("perturbed_steps")
        .and_then(|s| serde_json::from_str(s).ok())
        .unwrap_or_default()
}

/// The samples of one source in one split, row-major.
#[derive(Clone, Debug, Default)]
pub(crate) struct SampleSet {
    pub(crate) n: usize,
    /// `n × obs_dim` features (raw, full layout), then `n × input_dim`
    /// network inputs (normalised and masked).
    pub(crate) obs: Vec<f32>,
    /// `n × H × 7` actions (raw, then normalised in place).
    pub(crate) act: Vec<f32>,
    /// `n × H`: 1 for a real action, 0 for padding.
    pub(crate) mask: Vec<f32>,
    /// Real actions per sample.
    pub(crate) valid: Vec<u32>,
}

impl SampleSet {
    /// Build the samples of `episodes` (all from `source`).
    pub(crate) fn build(
        source: &Source,
        episodes: &[&Episode],
        spec: &FeatureSpec,
        horizon: usize,
        conv: RotationConvention,
    ) -> Result<Self> {
        let d = spec.dim();
        let mut set = SampleSet::default();
        let mut chunk = vec![Action::default(); horizon];
        let mut cmask = vec![false; horizon];
        let mut feat = vec![0.0f32; d];
        for ep in episodes {
            let id = Some(ep.meta.episode_id);
            let n = ep.steps.len();
            if n < 2 {
                continue;
            }
            let map = spec
                .task_obs_index_map(&ep.meta.task_obs_names)
                .map_err(|e| source.err(id, e.to_string()))?;
            let grippers: Vec<f64> = ep.gripper_targets().collect();
            let poses: Vec<_> = ep.poses().copied().collect();
            let (actions, valid) = match source.target {
                ActionTarget::StateDelta => actions_from_poses(&poses, &grippers, conv)?,
                ActionTarget::Command => {
                    if ep.meta.source == SourceKind::HandHeld {
                        return Err(source.err(
                            id,
                            "command targets asked for a hand-held episode, which has no commands \
                             (use the state-delta target for this source)",
                        ));
                    }
                    let mut cmds = Vec::with_capacity(n);
                    for (t, s) in ep.steps.iter().enumerate() {
                        match s.command {
                            Some(c) => cmds.push(convert(&c, ep.meta.rotation_convention, conv)),
                            None if t + 1 == n => cmds.push(Vec6::zeros()),
                            None => {
                                return Err(source.err(
                                    id,
                                    format!("step {t} has no recorded command (command target)"),
                                ))
                            }
                        }
                    }
                    actions_from_commands(&cmds, &grippers)?
                }
            };
            // Perturbed steps (DART-style recordings) carry no label: the
            // executed command and the motion it achieved include the push.
            let mut valid = valid;
            for t in perturbed_steps(ep) {
                if let Some(v) = valid.get_mut(t) {
                    *v = false;
                }
            }
            for (t, step) in ep.steps.iter().enumerate().take(n - 1) {
                if step.task_obs.len() != ep.meta.task_obs_names.len() {
                    return Err(source.err(
                        id,
                        format!(
                            "step {t} has {} task observations, the metadata names {}",
                            step.task_obs.len(),
                            ep.meta.task_obs_names.len()
                        ),
                    ));
                }
                spec.write_step_mapped(step, &map, &mut feat)
                    .map_err(|e| source.err(id, format!("step {t}: {e}")))?;
                if !feat.iter().all(|v| v.is_finite()) {
                    return Err(source.err(id, format!("step {t} has a non-finite observation")));
                }
                chunk_at(&actions, &valid, t, &mut chunk, &mut cmask)?;
                set.obs.extend_from_slice(&feat);
                let mut count = 0u32;
                for (a, &m) in chunk.iter().zip(&cmask) {
                    let start = set.act.len();
                    set.act.extend(a.motion.iter().map(|v| *v as f32));
                    set.act.push(a.gripper as f32);
                    if !set.act[start..].iter().all(|v| v.is_finite()) {
                        return Err(source.err(id, format!("step {t} has a non-finite action")));
                    }
                    set.mask.push(if m { 1.0 } else { 0.0 });
                    count += m as u32;
                }
                set.valid.push(count);
                set.n += 1;
            }
        }
        Ok(set)
    }

    /// Keep the network inputs of `layout`, normalise (and mask) in place;
    /// with the classifier head the gripper channel becomes its label.
    pub(crate) fn normalize(
        &mut self,
        layout: &InputLayout,
        obs: &Normalizer,
        act: &Normalizer,
        mask_proprio: bool,
        gripper: GripperHead,
    ) {
        let d_in = layout.dim();
        if let Some(d_raw) = self.obs.len().checked_div(self.n) {
            let mut x = vec![0.0f32; self.n * d_in];
            for (o, r) in x.chunks_exact_mut(d_in).zip(self.obs.chunks_exact(d_raw)) {
                layout.gather(r, o);
            }
            self.obs = x;
        }
        obs.normalize(&mut self.obs);
        if gripper == GripperHead::Classifier {
            for a in self.act.chunks_exact_mut(ACTION_DIM) {
                a[ACTION_DIM - 1] = gripper_label(a[ACTION_DIM - 1]);
            }
        }
        act.normalize(&mut self.act);
        if mask_proprio {
            for row in self.obs.chunks_exact_mut(d_in) {
                layout.mask(row);
            }
        }
    }
}

/// The class label of a gripper target: 1 (closed) when `target > 0.5`, else 0.
#[inline]
pub fn gripper_label(target: f32) -> f32 {
    if target > 0.5 {
        1.0
    } else {
        0.0
    }
}

fn convert(v: &Vec6, from: RotationConvention, to: RotationConvention) -> Vec6 {
    if from == to {
        *v
    } else {
        CartesianDelta::from_vector(v, from).to_vector(to)
    }
}

/// Fit the input layout and the normalisers on the training samples (full
/// feature rows):
///
/// - observation moments over every sample, except that the absolute-TCP
///   features ([`FeatureSpec::absolute_tcp`]) only count samples of unmasked
///   sources;
/// - a feature with std ≤ [`CONSTANT_STD`] is left out; so is a task
///   observation that repeats a fixed feature by name ([`fixed_alias`]) and
///   any feature equal bit for bit to an earlier kept one on every sample of
///   every source;
/// - the observation normaliser covers the kept features only; the action
///   normaliser is fitted over the real (unpadded) actions, its gripper
///   channel the identity for the classifier head (labels and logits are
///   not standardised).
pub(crate) fn fit_normalizers(
    sets: &[(&SampleSet, bool)],
    spec: &FeatureSpec,
    horizon: usize,
    obs_floor: f64,
    act_floor: f64,
    gripper: GripperHead,
    scale: ActionScale,
) -> Result<(InputLayout, Normalizer, Normalizer)> {
    let obs_dim = spec.dim();
    let abs_tcp = spec.absolute_tcp();
    let mut om = Moments::new(obs_dim);
    let mut am = Moments::new(ACTION_DIM);
    for (set, masked) in sets {
        for row in set.obs.chunks_exact(obs_dim) {
            for (i, v) in row.iter().enumerate() {
                if *masked && abs_tcp[i] {
                    continue;
                }
                om.push(i, *v as f64);
            }
        }
        for (chunk, m) in set
            .act
            .chunks_exact(horizon * ACTION_DIM)
            .zip(set.mask.chunks_exact(horizon))
        {
            for (a, mk) in chunk.chunks_exact(ACTION_DIM).zip(m) {
                if *mk > 0.0 {
                    for (i, v) in a.iter().enumerate() {
                        am.push(i, *v as f64);
                    }
                }
            }
        }
    }
    let names = spec.names();
    let same_column = |i: usize, k: usize| {
        sets.iter().all(|(set, _)| {
            set.obs
                .chunks_exact(obs_dim)
                .all(|r| r[i].to_bits() == r[k].to_bits())
        })
    };
    let mut indices: Vec<usize> = Vec::with_capacity(obs_dim);
    let mut dropped = Vec::new();
    for i in 0..obs_dim {
        let reason = if let Some((mean, _)) = om.stats(i).filter(|(_, s)| *s <= CONSTANT_STD) {
            Some(DropReason::Constant { value: mean as f32 })
        } else if let Some(j) = (i >= TASK_OBS_START)
            .then(|| fixed_alias(&spec.task_obs_names[i - TASK_OBS_START]))
            .flatten()
            .filter(|j| indices.contains(j))
        {
            Some(DropReason::Duplicate {
                of: names[j].clone(),
            })
        } else {
            indices
                .iter()
                .find(|&&k| same_column(i, k))
                .map(|&k| DropReason::Duplicate {
                    of: names[k].clone(),
                })
        };
        match reason {
            Some(reason) => dropped.push(DroppedFeature {
                name: names[i].clone(),
                reason,
            }),
            None => indices.push(i),
        }
    }
    if indices.is_empty() {
        return Err(Error::invalid(
            "sources",
            format!("{obs_dim} features"),
            "every observation feature is constant over the training set",
        ));
    }
    let masked = indices
        .iter()
        .enumerate()
        .filter(|(_, &i)| abs_tcp[i])
        .map(|(p, _)| p)
        .collect();
    let full = om.finish(obs_floor);
    let mut obs_norm = Normalizer {
        mean: indices.iter().map(|&i| full.mean[i]).collect(),
        std: indices.iter().map(|&i| full.std[i]).collect(),
    };
    scale_motion_inputs(&mut obs_norm, &indices, spec, &om, act_floor, scale);
    let mut act_norm = am.finish(act_floor);
    if let ActionScale::Physical { lever_arm } = scale {
        let sigma = (act_norm.std[..3]
            .iter()
            .map(|&s| f64::from(s) * f64::from(s))
            .sum::<f64>()
            / 3.0)
            .sqrt()
            .max(act_floor);
        act_norm.std[..3].fill(sigma as f32);
        act_norm.std[3..6].fill((sigma / lever_arm) as f32);
    }
    if gripper == GripperHead::Classifier {
        act_norm.mean[ACTION_DIM - 1] = 0.0;
        act_norm.std[ACTION_DIM - 1] = 1.0;
    }
    let layout = InputLayout {
        indices,
        masked,
        dropped,
    };
    Ok((layout, obs_norm, act_norm))
}

/// Scale the kept motion inputs ([`motion_channel`]: the last tick's
/// achieved delta, in the Δp's units) like the motion outputs rather than
/// one by one: with [`ActionScale::Physical`] the linear ones share the RMS
/// of their standard deviations σ and the angular ones get σ / lever arm;
/// with [`ActionScale::PerChannel`] each keeps its own. Either way the floor
/// is the action floor, not the observation floor (a per-tick motion is
/// millimetres, far below the observation floor).
fn scale_motion_inputs(
    norm: &mut Normalizer,
    indices: &[usize],
    spec: &FeatureSpec,
    om: &Moments,
    act_floor: f64,
    scale: ActionScale,
) {
    let channel = |i: usize| {
        i.checked_sub(TASK_OBS_START)
            .and_then(|k| spec.task_obs_names.get(k))
            .and_then(|n| motion_channel(n))
    };
    let kept: Vec<(usize, usize, f64)> = indices
        .iter()
        .enumerate()
        .filter_map(|(p, &i)| Some((p, channel(i)?, om.stats(i)?.1)))
        .collect();
    match scale {
        ActionScale::PerChannel => {
            for &(p, _, sd) in &kept {
                norm.std[p] = sd.max(act_floor) as f32;
            }
        }
        ActionScale::Physical { lever_arm } => {
            let rms = |lin: bool| {
                let v: Vec<f64> = kept
                    .iter()
                    .filter(|(_, c, _)| (*c < 3) == lin)
                    .map(|(_, _, sd)| sd * sd)
                    .collect();
                (!v.is_empty()).then(|| (v.iter().sum::<f64>() / v.len() as f64).sqrt())
            };
            // σ from the linear entries; from the angular ones at the lever
            // arm if every linear entry was left out
            let Some(sigma) = rms(true).or_else(|| rms(false).map(|a| a * lever_arm)) else {
                return;
            };
            let sigma = sigma.max(act_floor);
            for &(p, c, _) in &kept {
                norm.std[p] = if c < 3 { sigma } else { sigma / lever_arm } as f32;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::toy::{reach_episodes, ToyConfig};

    /// The last-delta inputs are scaled like the motion outputs: one RMS
    /// scale for the kept linear entries, that over the lever arm for the
    /// angular ones (however small their own spread), the action floor and
    /// not the observation floor; other features keep their own std.
    #[test]
    fn last_delta_inputs_are_scaled_like_the_motion_outputs() {
        let names = [
            "object.pos.x",
            "tcp.delta.lin.x",
            "tcp.delta.lin.y",
            "tcp.delta.lin.z",
            "tcp.delta.ang.x",
            "tcp.delta.ang.y",
            "tcp.delta.ang.z",
        ];
        let spec = FeatureSpec::new(names.iter().map(|n| n.to_string()).collect());
        // ±s gives a population std of exactly s (mean 0)
        let sd = [0.2, 3e-3, 4e-3, 0.0, 1e-7, 2e-4, 9e-3];
        let mut om = Moments::new(spec.dim());
        for sign in [1.0, -1.0] {
            for (k, s) in sd.iter().enumerate() {
                om.push(TASK_OBS_START + k, sign * s);
            }
        }
        // tcp.delta.lin.z is constant, so it is not a kept input
        let indices: Vec<usize> = [0, 1, 2, 4, 5, 6]
            .into_iter()
            .map(|k| TASK_OBS_START + k)
            .collect();
        let fresh = || Normalizer {
            mean: vec![0.0; indices.len()],
            std: vec![0.05; indices.len()],
        };
        let mut phys = fresh();
        let lever_arm = 0.5;
        scale_motion_inputs(
            &mut phys,
            &indices,
            &spec,
            &om,
            1e-5,
            ActionScale::Physical { lever_arm },
        );
        let sigma = ((3e-3f64.powi(2) + 4e-3f64.powi(2)) / 2.0).sqrt();
        let l = sigma / lever_arm;
        let want = [0.05, sigma, sigma, l, l, l];
        for (p, w) in want.iter().enumerate() {
            assert!(
                (phys.std[p] as f64 - w).abs() < 1e-7 * w,
                "{p}: {}",
                phys.std[p]
            );
        }
        let mut per = fresh();
        scale_motion_inputs(
            &mut per,
            &indices,
            &spec,
            &om,
            1e-5,
            ActionScale::PerChannel,
        );
        let want = [0.05, 3e-3, 4e-3, 1e-5, 2e-4, 9e-3];
        for (p, w) in want.iter().enumerate() {
            assert!(
                (per.std[p] as f64 - w).abs() < 1e-7 * w,
                "{p}: {}",
                per.std[p]
            );
        }
        assert_eq!(motion_channel("tcp.delta.ang.z"), Some(5));
        assert_eq!(motion_channel("tcp.delta.lin.w"), None);
        assert_eq!(motion_channel("tcp.vel.lin.x"), None);
    }

    #[test]
    fn perturbed_steps_are_masked_out_of_every_chunk_for_both_targets() {
        let mut eps = reach_episodes(&ToyConfig {
            episodes: 1,
            steps: 6,
            ..ToyConfig::default()
        });
        eps[0]
            .meta
            .extra
            .insert("perturbed_steps".into(), "[2]".into());
        let spec = FeatureSpec::from_meta(&eps[0].meta);
        let refs: Vec<&Episode> = eps.iter().collect();
        let h = 3;
        for target in [ActionTarget::StateDelta, ActionTarget::Command] {
            let src = Source::new("toy", eps.clone()).with_target(target);
            let set = SampleSet::build(&src, &refs, &spec, h, RotationConvention::RotationVector)
                .unwrap();
            // Sample t's chunk covers steps t..t+3: step 2 is masked wherever it
            // appears (sample 0 slot 2, sample 1 slot 1, sample 2 slot 0).
            assert_eq!(&set.mask[0..3], &[1.0, 1.0, 0.0], "{target:?}");
            assert_eq!(&set.mask[3..6], &[1.0, 0.0, 1.0], "{target:?}");
            assert_eq!(&set.mask[6..9], &[0.0, 1.0, 1.0], "{target:?}");
            assert_eq!(&set.mask[9..12], &[1.0, 1.0, 0.0], "{target:?}");
            // The recovery after it is ordinary data; the sample at the
            // perturbed step still trains on the steps after it.
            assert_eq!(set.valid, vec![2, 2, 2, 2, 1]);
        }
        assert_eq!(perturbed_steps(&eps[0]), vec![2]);
    }

    #[test]
    fn chunks_are_per_step_padded_and_masked() {
        let eps = reach_episodes(&ToyConfig {
            episodes: 1,
            steps: 5,
            ..ToyConfig::default()
        });
        let spec = FeatureSpec::from_meta(&eps[0].meta);
        let src = Source::new("toy", eps.clone());
        let refs: Vec<&Episode> = eps.iter().collect();
        let h = 4;
        let set =
            SampleSet::build(&src, &refs, &spec, h, RotationConvention::RotationVector).unwrap();
        assert_eq!(set.n, 4); // the last step has no successor
        assert_eq!(&set.mask[..4], &[1.0, 1.0, 1.0, 1.0]);
        assert_eq!(&set.mask[4..8], &[1.0, 1.0, 1.0, 0.0]);
        assert_eq!(&set.mask[12..16], &[1.0, 0.0, 0.0, 0.0]);
        assert_eq!(set.valid, vec![4, 3, 2, 1]);
        let o = h * ACTION_DIM;
        // sample 1, chunk step 0 is the delta of step 1 (per step, not cumulative)
        let steps = &eps[0].steps;
        let d1 = steps[1]
            .tcp_to_base
            .delta_to(&steps[2].tcp_to_base)
            .to_rotvec6();
        for j in 0..6 {
            assert!((set.act[o + j] as f64 - d1[j]).abs() < 1e-7);
        }
        // padding of the last sample: zero motion, gripper held
        let last = &set.act[3 * o..4 * o];
        for k in 1..h {
            assert!(last[k * 7..k * 7 + 6].iter().all(|v| *v == 0.0));
            assert_eq!(last[k * 7 + 6], steps[4].gripper_target as f32);
        }
        // command targets are the recorded commands
        let cmd = SampleSet::build(
            &src.clone().with_target(ActionTarget::Command),
            &refs,
            &spec,
            h,
            RotationConvention::RotationVector,
        )
        .unwrap();
        let c1 = steps[1].command.unwrap();
        for j in 0..6 {
            assert!((cmd.act[o + j] as f64 - c1[j]).abs() < 1e-7);
        }
        // Euler convention for the same deltas
        let eul = SampleSet::build(&src, &refs, &spec, h, RotationConvention::EulerXyz).unwrap();
        let e1 = steps[1]
            .tcp_to_base
            .delta_to(&steps[2].tcp_to_base)
            .to_vector(RotationConvention::EulerXyz);
        assert!((eul.act[o + 5] as f64 - e1[5]).abs() < 1e-7);
        // hand-held episodes have no commands
        let hand = reach_episodes(&ToyConfig {
            episodes: 1,
            steps: 5,
            source: space_core::dataset::SourceKind::HandHeld,
            ..ToyConfig::default()
        });
        let hrefs: Vec<&Episode> = hand.iter().collect();
        let err = SampleSet::build(
            &Source::new("hand", hand.clone()).with_target(ActionTarget::Command),
            &hrefs,
            &spec,
            h,
            RotationConvention::RotationVector,
        )
        .unwrap_err();
        assert!(
            err.to_string().contains("source `hand`, episode 0"),
            "{err}"
        );
    }
}
