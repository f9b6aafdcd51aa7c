//! The trained policy: network, normalisers, feature layout and action
//! semantics, implementing [`space_core::Policy`].

use serde::{Deserialize, Serialize};
use space_core::{Action, ActionTarget, Policy, RotationConvention, Vec6};

use crate::data::ACTION_DIM;
use crate::features::{FeatureSpec, PROPRIO_RANGE};
use crate::mlp::{InferenceScratch, Mlp, MlpConfig};
use crate::norm::Normalizer;
use crate::{Error, Result};

/// Everything about a policy besides its weights (stored in `model.json`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PolicyMeta {
    /// The network's shape (`input_dim = features.dim()`, `output_dim = horizon × 7`).
    pub mlp: MlpConfig,
    /// Chunk length H.
    pub horizon: usize,
    /// What the 6-D part of each action means.
    pub target: ActionTarget,
    /// How the rotation part of each action is written.
    pub rotation_convention: RotationConvention,
    /// The observation layout.
    pub features: FeatureSpec,
    /// Observation normaliser (`features.dim()` entries).
    pub obs_normalizer: Normalizer,
    /// Action normaliser (7 entries: 6-D motion and gripper), shared by every chunk step.
    pub action_normalizer: Normalizer,
    /// Zero the absolute TCP pose features after normalisation at inference
    /// (true when every training source was proprio-masked).
    pub mask_proprio: bool,
    /// How the policy was trained, when it was.
    pub training: Option<TrainingInfo>,
}

impl PolicyMeta {
    /// Check that the parts fit together.
    pub fn validate(&self) -> Result<()> {
        self.mlp.validate()?;
        let d = self.features.dim();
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
        self.action_normalizer.validate()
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
    mlp: Mlp,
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
        Ok(Self {
            scratch: InferenceScratch::for_mlp(&mlp),
            x: vec![0.0; meta.features.dim()],
            y: vec![0.0; meta.mlp.output_dim],
            meta,
            mlp,
        })
    }

    /// The metadata.
    pub fn meta(&self) -> &PolicyMeta {
        &self.meta
    }

    /// The network.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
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

    /// Turn inference-time proprio masking on or off (e.g. off when
    /// deploying on the unmasked embodiment of a co-trained policy, which is
    /// the default that training picks).
    pub fn set_mask_proprio(&mut self, mask: bool) {
        self.meta.mask_proprio = mask;
    }

    /// The raw (denormalised) chunk for raw features `features`: `H × 7`
    /// values into `out`, each row `[motion (6); gripper]`. Does not allocate.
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
        Ok(())
    }

    /// Normalise, mask, forward and denormalise into `self.y`.
    fn run(&mut self, features: &[f32]) -> Result<()> {
        let Self {
            meta,
            mlp,
            scratch,
            x,
            y,
        } = self;
        if features.len() != x.len() {
            return Err(Error::shape(
                "observation features",
                x.len(),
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
        x.copy_from_slice(features);
        meta.obs_normalizer.normalize(x);
        if meta.mask_proprio {
            x[PROPRIO_RANGE].fill(0.0);
        }
        mlp.forward_one(x, scratch, y)?;
        meta.action_normalizer.denormalize(y);
        Ok(())
    }

    /// Save as `dir/model.safetensors` + `dir/model.json` (atomic writes;
    /// `dir` is created if missing).
    pub fn save(&self, dir: impl AsRef<std::path::Path>) -> Result<()> {
        crate::checkpoint::save_model(dir.as_ref(), &self.meta, &self.mlp).map(|_| ())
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
        for (a, row) in chunk.iter_mut().zip(self.y.chunks_exact(ACTION_DIM)) {
            a.motion = Vec6::from_fn(|i, _| row[i] as f64);
            a.gripper = (row[6] as f64).clamp(0.0, 1.0);
        }
        Ok(())
    }
}
