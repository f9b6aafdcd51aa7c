//! The trained policy: network, normalisers, feature layout and action
//! semantics, implementing [`space_core::Policy`].

use serde::{Deserialize, Serialize};
use space_core::{Action, ActionTarget, Policy, RotationConvention, Vec6};

use crate::data::ACTION_DIM;
use crate::features::{FeatureSpec, InputLayout};
use crate::mlp::{InferenceScratch, Mlp, MlpConfig, PackedMlp};
use crate::norm::Normalizer;
use crate::{Error, Result};

/// What the gripper channel of each action is and how it is trained.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GripperHead {
    /// An open/close classifier (the trainer's default): the target of every
    /// chunk step becomes a label (closed when the target is > 0.5), the
    /// network's gripper output is a logit trained with binary cross-entropy,
    /// and the policy acts with exactly 0.0 (open) or 1.0 (closed):
    /// closed when `sigmoid(logit) > 0.5`.
    Classifier,
    /// The absolute target in [0, 1] regressed with the motion (standardised,
    /// MSE) and clamped into [0, 1] at execution: checkpoints written before
    /// the head was recorded.
    Regression,
}

impl GripperHead {
    /// The head of a checkpoint that does not name one (regression).
    pub fn legacy() -> Self {
        GripperHead::Regression
    }

    /// The name as written in `model.json`.
    pub fn name(self) -> &'static str {
        match self {
            GripperHead::Classifier => "classifier",
            GripperHead::Regression => "regression",
        }
    }
}

/// Everything about a policy besides its weights (stored in `model.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// The network's shape (`input_dim` = the input layout's width,
    /// `output_dim = horizon × 7`).
    pub mlp: MlpConfig,
    /// Chunk length H.
    pub horizon: usize,
    /// What the 6-D part of each action means.
    pub target: ActionTarget,
    /// How the rotation part of each action is written.
    pub rotation_convention: RotationConvention,
    /// The observation layout (what callers write).
    pub features: FeatureSpec,
    /// Which features enter the network and which of them masking zeroes;
    /// `None` (checkpoints written before it was recorded): every feature,
    /// masking [`crate::PROPRIO_RANGE`] ([`InputLayout::all`]).
    #[serde(default)]
    pub input: Option<InputLayout>,
    /// Observation normaliser (one entry per network input).
    pub obs_normalizer: Normalizer,
    /// Action normaliser (7 entries: 6-D motion and gripper), shared by every
    /// chunk step; the identity on the gripper channel for the classifier head.
    pub action_normalizer: Normalizer,
    /// What the gripper channel is; checkpoints that do not name it
    /// regressed it ([`GripperHead::legacy`]).
    #[serde(default = "GripperHead::legacy")]
    pub gripper_head: GripperHead,
    /// Zero the absolute TCP pose inputs after normalisation at inference
    /// (true when every training source was proprio-masked).
    pub mask_proprio: bool,
    /// How the policy was trained, when it was.
    pub training: Option<TrainingInfo>,
}

impl PolicyMeta {
    /// The input layout ([`PolicyMeta::input`], or every feature when it is `None`).
    pub fn input_layout(&self) -> InputLayout {
        self.input
            .clone()
            .unwrap_or_else(|| InputLayout::all(&self.features))
    }

    /// The names of the network inputs, in order.
    pub fn input_names(&self) -> Vec<String> {
        self.input_layout().names(&self.features)
    }

    /// Check that the parts fit together.
    pub fn validate(&self) -> Result<()> {
        self.mlp.validate()?;
        let layout = self.input_layout();
        layout.validate(&self.features)?;
        let d = layout.dim();
        if self.mlp.input_dim != d {
            return Err(Error::shape(
                "network input (feature count)",
                d,
                self.mlp.input_dim,
            ));
        }
        if self.horizon == 0 || self.mlp.output_dim != self.horizon * ACTION_DIM {
            return Err(Error::shape(
                "network output (horizon × 7)",
                self.horizon * ACTION_DIM,
                self.mlp.output_dim,
            ));
        }
        if self.obs_normalizer.dim() != d {
            return Err(Error::shape(
                "observation normaliser",
                d,
                self.obs_normalizer.dim(),
            ));
        }
        if self.action_normalizer.dim() != ACTION_DIM {
            return Err(Error::shape(
                "action normaliser",
                ACTION_DIM,
                self.action_normalizer.dim(),
            ));
        }
        self.obs_normalizer.validate()?;
        self.action_normalizer.validate()?;
        let g = ACTION_DIM - 1;
        if self.gripper_head == GripperHead::Classifier
            && (self.action_normalizer.mean[g] != 0.0 || self.action_normalizer.std[g] != 1.0)
        {
            return Err(Error::invalid(
                "action_normalizer",
                format!(
                    "gripper mean {} std {}",
                    self.action_normalizer.mean[g], self.action_normalizer.std[g]
                ),
                "the classifier gripper head needs mean 0, std 1 on the gripper channel (its output is a logit)",
            ));
        }
        Ok(())
    }
}

/// How a policy was trained (metadata in `model.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainingInfo {
    /// The sources, in training order.
    pub sources: Vec<SourceInfo>,
    /// The training seed.
    pub seed: u64,
    /// Trainer threads (bit-identical results need the same count).
    pub threads: usize,
    /// Epochs done.
    pub epochs: usize,
    /// Optimiser steps done.
    pub steps: u64,
    /// Mean training loss of the last epoch (normalised units).
    pub train_loss: Option<f64>,
    /// Validation loss after the last epoch (normalised units).
    pub val_loss: Option<f64>,
    /// `space-policy` version that trained it.
    pub crate_version: String,
}

/// One training source as recorded in the metadata.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SourceInfo {
    /// Source name.
    pub name: String,
    /// Action target used for it.
    pub target: ActionTarget,
    /// Whether its absolute proprioception was masked.
    pub proprio_mask: bool,
    /// Its share of each batch (weights normalised to sum 1).
    pub weight: f64,
    /// Samples of it in each batch.
    pub batch_count: usize,
    /// Training episodes.
    pub train_episodes: usize,
    /// Validation episodes.
    pub val_episodes: usize,
    /// Training samples (one per step with a successor).
    pub train_samples: usize,
    /// Validation samples.
    pub val_samples: usize,
    /// Ids of the validation episodes.
    pub val_episode_ids: Vec<u64>,
    /// The tasks its episodes name (sorted, unique).
    #[serde(default)]
    pub tasks: Vec<String>,
}

/// A trained MLP chunking policy.
///
/// Implements [`Policy<O>`] for any `O: AsRef<[f32]>` (an [`crate::Observation`],
/// a `Vec<f32>`, an array) holding raw features in [`MlpPolicy::feature_spec`]'s
/// layout; [`Policy::act`] does not allocate.
#[derive(Clone, Debug)]
pub struct MlpPolicy {
    meta: PolicyMeta,
    layout: InputLayout,
    mlp: PackedMlp,
    scratch: InferenceScratch,
    x: Vec<f32>,
    y: Vec<f32>,
}

impl MlpPolicy {
    /// A policy from its metadata and network (shapes must agree).
    pub fn new(meta: PolicyMeta, mlp: Mlp) -> Result<Self> {
        meta.validate()?;
        if mlp.config() != &meta.mlp {
            return Err(Error::shape(
                "network",
                format!("{:?}", meta.mlp),
                format!("{:?}", mlp.config()),
            ));
        }
        let layout = meta.input_layout();
        Ok(Self {
            scratch: InferenceScratch::for_mlp(&mlp),
            x: vec![0.0; layout.dim()],
            y: vec![0.0; meta.mlp.output_dim],
            layout,
            meta,
            mlp: PackedMlp::new(mlp),
        })
    }

    /// The metadata.
    pub fn meta(&self) -> &PolicyMeta {
        &self.meta
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        self.mlp.mlp()
    }

    /// Chunk length H (also [`Policy::horizon`]; inherent so that callers
    /// need not name the observation type).
    pub fn horizon(&self) -> usize {
        self.meta.horizon
    }

    /// The observation layout [`Policy::act`] expects.
    pub fn feature_spec(&self) -> &FeatureSpec {
        &self.meta.features
    }

    /// Which features enter the network (see [`crate::features`]).
    pub fn input_layout(&self) -> &InputLayout {
        &self.layout
    }

    /// The network input for raw features `features`: the input layout's
    /// features, normalised and (when masking is on) masked, into `out`
    /// ([`InputLayout::dim`] long). Does not allocate.
    pub fn network_input(&mut self, features: &[f32], out: &mut [f32]) -> Result<()> {
        if out.len() != self.x.len() {
            return Err(Error::shape(
                "network input buffer",
                self.x.len(),
                out.len(),
            ));
        }
        self.prepare(features)?;
        out.copy_from_slice(&self.x);
        Ok(())
    }

    /// Turn inference-time proprio masking on or off (e.g. off when
    /// deploying on the unmasked embodiment of a co-trained policy, which is
    /// the default that training picks).
    pub fn set_mask_proprio(&mut self, mask: bool) {
        self.meta.mask_proprio = mask;
    }

    /// The raw (denormalised) chunk for raw features `features`: `H × 7`
    /// values into `out`, each row `[motion (6); gripper]`. The gripper value
    /// is the regressed target (unclamped) for [`GripperHead::Regression`]
    /// and the probability of "closed", `sigmoid(logit)`, for
    /// [`GripperHead::Classifier`] ([`Policy::act`] thresholds it at 0.5).
    /// Does not allocate.
    pub fn predict(&mut self, features: &[f32], out: &mut [f32]) -> Result<()> {
        if out.len() != self.y.len() {
            return Err(Error::shape(
                "chunk buffer (horizon × 7)",
                self.y.len(),
                out.len(),
            ));
        }
        self.run(features)?;
        out.copy_from_slice(&self.y);
        if self.meta.gripper_head == GripperHead::Classifier {
            for row in out.chunks_exact_mut(ACTION_DIM) {
                row[ACTION_DIM - 1] = sigmoid(row[ACTION_DIM - 1]);
            }
        }
        Ok(())
    }

    /// Normalise, mask, forward and denormalise into `self.y`.
    fn run(&mut self, features: &[f32]) -> Result<()> {
        self.prepare(features)?;
        let Self {
            meta,
            mlp,
            scratch,
            x,
            y,
            ..
        } = self;
        mlp.forward_one(x, scratch, y)?;
        meta.action_normalizer.denormalize(y);
        Ok(())
    }

    /// Check the raw features, gather the network inputs, normalise and mask
    /// them into `self.x`.
    fn prepare(&mut self, features: &[f32]) -> Result<()> {
        let Self {
            meta, layout, x, ..
        } = self;
        if features.len() != meta.features.dim() {
            return Err(Error::shape(
                "observation features",
                meta.features.dim(),
                features.len(),
            ));
        }
        if let Some(i) = features.iter().position(|v| !v.is_finite()) {
            let name = meta.features.names().get(i).map_or_else(
                || format!("feature {i}"),
                |n| format!("feature {i} (`{n}`)"),
            );
            return Err(Error::InvalidParameter {
                name: "observation",
                value: format!("{name} = {}", features[i]),
                reason: "non-finite input: the policy does not act on it".into(),
            });
        }
        layout.gather(features, x);
        meta.obs_normalizer.normalize(x);
        if meta.mask_proprio {
            layout.mask(x);
        }
        Ok(())
    }

    /// Save as `dir/model.safetensors` + `dir/model.json` (atomic writes;
    /// `dir` is created if missing).
    pub fn save(&self, dir: impl AsRef<std::path::Path>) -> Result<()> {
        crate::checkpoint::save_model(dir.as_ref(), &self.meta, self.mlp.mlp()).map(|_| ())
    }

    /// Load what [`MlpPolicy::save`] wrote.
    pub fn load(dir: impl AsRef<std::path::Path>) -> Result<Self> {
        let (meta, mlp) = crate::checkpoint::load_model(dir.as_ref())?;
        Self::new(meta, mlp)
    }
}

impl<O: AsRef<[f32]>> Policy<O> for MlpPolicy {
    fn horizon(&self) -> usize {
        self.meta.horizon
    }

    fn target(&self) -> ActionTarget {
        self.meta.target
    }

    fn rotation_convention(&self) -> RotationConvention {
        self.meta.rotation_convention
    }

    fn act(&mut self, obs: &O, chunk: &mut [Action]) -> space_core::Result<()> {
        if chunk.len() != self.meta.horizon {
            return Err(space_core::Error::ShapeMismatch {
                expected: format!("a chunk of {} actions", self.meta.horizon),
                got: chunk.len().to_string(),
            });
        }
        if let Err(e) = self.run(obs.as_ref()) {
            return Err(match e {
                Error::ShapeMismatch {
                    expected,
                    got,
                    what,
                } => space_core::Error::ShapeMismatch {
                    expected: format!("{expected} ({what})"),
                    got,
                },
                other => space_core::Error::PolicyFault {
                    reason: other.to_string(),
                },
            });
        }
        let head = self.meta.gripper_head;
        for (a, row) in chunk.iter_mut().zip(self.y.chunks_exact(ACTION_DIM)) {
            a.motion = Vec6::from_fn(|i, _| row[i] as f64);
            a.gripper = gripper_target(head, row[ACTION_DIM - 1]);
        }
        Ok(())
    }
}

/// The logistic function `1 / (1 + e^(−z))`, without overflow for large |z|.
#[inline]
pub fn sigmoid(z: f32) -> f32 {
    if z >= 0.0 {
        1.0 / (1.0 + (-z).exp())
    } else {
        let e = z.exp();
        e / (1.0 + e)
    }
}

/// The gripper target a policy acts with for the network's (denormalised)
/// gripper output `y`: for the classifier (`y` a logit), exactly 1.0
/// (closed) when `sigmoid(y) > 0.5`, else 0.0 (open); for regression, `y`
/// clamped into [0, 1].
#[inline]
pub fn gripper_target(head: GripperHead, y: f32) -> f64 {
    match head {
        GripperHead::Classifier => {
            if sigmoid(y) > 0.5 {
                1.0
            } else {
                0.0
            }
        }
        GripperHead::Regression => (y as f64).clamp(0.0, 1.0),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::mlp::Activation;

    /// A linear policy over 10 features whose outputs are the biases only:
    /// zero motion, the given gripper output on every chunk step.
    fn constant_policy(head: GripperHead, gripper_out: f32) -> MlpPolicy {
        let h = 4;
        let features = FeatureSpec::new(vec![]);
        let mlp_cfg = MlpConfig {
            input_dim: features.dim(),
            hidden: vec![],
            output_dim: h * ACTION_DIM,
            activation: Activation::Relu,
            layer_norm: false,
        };
        let mut mlp = Mlp::zeros(mlp_cfg.clone()).unwrap();
        let bias = mlp.tensors().last().unwrap().range();
        for (k, v) in mlp.params_mut()[bias].iter_mut().enumerate() {
            *v = if k % ACTION_DIM == ACTION_DIM - 1 {
                gripper_out
            } else {
                0.0
            };
        }
        let meta = PolicyMeta {
            mlp: mlp_cfg,
            horizon: h,
            target: ActionTarget::StateDelta,
            rotation_convention: RotationConvention::RotationVector,
            obs_normalizer: Normalizer::identity(features.dim()),
            features,
            input: None,
            action_normalizer: Normalizer::identity(ACTION_DIM),
            gripper_head: head,
            mask_proprio: false,
            training: None,
        };
        MlpPolicy::new(meta, mlp).unwrap()
    }

    fn act(p: &mut MlpPolicy) -> Vec<f64> {
        let mut chunk = vec![Action::default(); p.horizon()];
        p.act(&vec![0.3f32; 10], &mut chunk).unwrap();
        chunk.iter().map(|a| a.gripper).collect()
    }

    /// A gripper probability of 0.26 during the approach opens the fingers
    /// fully (0.0), where the regressed head would have commanded a
    /// partial close of 0.26; above 0.5 the fingers close fully.
    #[test]
    fn a_classifier_gripper_acts_open_or_closed_never_in_between() {
        let logit = |p: f32| (p / (1.0 - p)).ln();
        let mut p = constant_policy(GripperHead::Classifier, logit(0.26));
        let mut raw = vec![0.0f32; p.horizon() * ACTION_DIM];
        p.predict(&[0.3; 10], &mut raw).unwrap();
        assert!((raw[6] - 0.26).abs() < 1e-6, "probability {}", raw[6]);
        assert_eq!(act(&mut p), vec![0.0; 4]);
        for (prob, want) in [(0.49, 0.0), (0.51, 1.0), (0.97, 1.0), (0.01, 0.0)] {
            let mut p = constant_policy(GripperHead::Classifier, logit(prob));
            assert_eq!(act(&mut p), vec![want; 4], "probability {prob}");
        }
        assert_eq!(gripper_target(GripperHead::Classifier, 80.0), 1.0);
        assert_eq!(gripper_target(GripperHead::Classifier, -80.0), 0.0);
        assert_eq!(sigmoid(-200.0), 0.0);
        assert_eq!(sigmoid(200.0), 1.0);
        // the regressed head (old checkpoints) still acts with its clamped value
        let mut p = constant_policy(GripperHead::Regression, 0.26);
        assert_eq!(act(&mut p), vec![0.26f32 as f64; 4]);
        let mut p = constant_policy(GripperHead::Regression, 1.3);
        assert_eq!(act(&mut p), vec![1.0; 4]);
        // a classifier needs an identity gripper normaliser (its output is a logit)
        let mut meta = constant_policy(GripperHead::Classifier, 0.0).meta().clone();
        meta.action_normalizer.std[6] = 0.5;
        assert!(meta.validate().is_err());
    }
}
