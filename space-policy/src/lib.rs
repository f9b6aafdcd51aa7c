//! Behaviour-cloning MLP policies with action chunking for SPACE.
//!
//! The policy maps an observation vector ([`features`]) to a chunk of `H`
//! per-step actions (default 16; the `space-core`
//! [`Executor`](space_core::exec::Executor) runs the first 4 and re-plans).
//! Each action is 6-D — a Cartesian state delta `p_{t+1} ⊖ p_t` (SPACE, the
//! default) or the recorded controller command (the baseline), chosen per
//! training [`Source`] — plus a gripper target: by default an open/close
//! decision (a logit trained with binary cross-entropy, acted on as exactly
//! 0.0 or 1.0; [`GripperHead`]).
//!
//! - [`Trainer`]: splits each source by episode into train and validation,
//!   builds the chunk samples (padded and masked past the end of an
//!   episode), fits mean/std normalisers, and trains with Adam/AdamW,
//!   warm-up + cosine decay, gradient clipping and balanced per-batch
//!   co-training over several sources (equal shares by default), with
//!   per-source proprio masking. Same seed and thread count → bit-identical
//!   weights: the thread count is the number of shards a batch is cut into,
//!   and the bits depend on it, not on how many cores run the shards
//!   ([`Trainer::on_caller_pool`] runs them on the caller's rayon pool, so
//!   several trainers share one pool's threads). The motion loss is in physical units by default
//!   ([`ActionScale::Physical`]: one scale for the linear channels, rotation
//!   weighed at a 1 m lever arm), training inputs get Gaussian noise of 0.1
//!   standard deviations ([`TrainConfig::obs_noise`]), and
//!   [`Trainer::validation_unexplained_variance`] gives the held-out 1 − R²
//!   in mm and mrad (the repository's `docs/learner.md` has the sweep that
//!   chose these defaults and the success they reach).
//! - [`MlpPolicy`]: the trained network with its normalisers and feature
//!   layout; implements [`space_core::Policy`] for any `AsRef<[f32]>`
//!   observation without allocating.
//! - [`checkpoint`]: safetensors weights (PyTorch-compatible names) plus
//!   JSON metadata, atomic writes, exact resume.
//!
//! # Example
//!
//! ```
//! use space_core::{Action, Policy};
//! use space_policy::toy::{reach_episodes, ToyConfig};
//! use space_policy::{MlpPolicy, ModelConfig, Source, TrainConfig, Trainer};
//!
//! # fn main() -> space_policy::Result<()> {
//! let episodes = reach_episodes(&ToyConfig { episodes: 6, steps: 20, ..ToyConfig::default() });
//! let config = TrainConfig {
//!     model: ModelConfig { hidden: vec![64, 64], ..ModelConfig::default() },
//!     epochs: 3,
//!     batch_size: 32,
//!     seed: 7,
//!     ..TrainConfig::default()
//! };
//! let mut trainer = Trainer::new(config, vec![Source::new("toy_arm", episodes.clone())])?;
//! let history = trainer.train()?;
//! assert_eq!(history.epochs.len(), 3);
//! println!("validation loss {:?}", history.last_val_loss());
//!
//! let dir = tempfile::tempdir().unwrap();
//! trainer.policy().save(dir.path())?;
//! let mut policy = MlpPolicy::load(dir.path())?;
//! let obs = policy.feature_spec().observation(&episodes[0].steps[0])?;
//! let mut chunk = vec![Action::default(); policy.horizon()];
//! policy.act(&obs, &mut chunk)?;
//! assert!(chunk.iter().all(|a| (0.0..=1.0).contains(&a.gripper)));
//! # Ok(())
//! # }
//! ```
//!
//! # Numbers
//!
//! All network arithmetic is `f32`. Training GEMMs run a hand-written
//! kernel (AVX-512, AVX2/FMA or scalar, picked at run time) whose every sum
//! runs in one fixed order, so the three builds give the same bits;
//! single-observation inference uses a hand-written GEMV that sums in
//! another order (with AVX-512 over weights packed in tiles of sixteen
//! rows, [`mlp::PackedMlp`]; with AVX2/FMA over the row-major weights; the
//! two give the same bits), so [`MlpPolicy::predict`] agrees with the
//! batched training forward pass to about 1e-6 relative, not bit for bit.
//! Save/load is exact.
//!
//! # Limitations
//!
//! - State-based only: no images, no language conditioning, no
//!   observation history; the feature layout is fixed ([`features`]; the
//!   trainer leaves duplicated and constant features out of the network), and
//!   anything scene-specific must come through the step's `task_obs`.
//! - One MLP family (Linear → optional LayerNorm → ReLU/GELU(tanh)/tanh,
//!   optional dropout in training); no diffusion or transformer heads; GELU
//!   is the tanh approximation.
//! - The motion loss is masked MSE in normalised units with one action normaliser
//!   shared by every chunk step and source (a command source and a delta
//!   source of very different scales share its statistics).
//! - Training data lives in memory (every sample's features and chunk).
//! - Bit-identical training needs the same shard count, not the same thread
//!   count; the GEMM and Adam give the same bits in every build, while the
//!   input noise's `sin`, `cos` and `ln` come from the platform's libm.
//!   Inference on a CPU without FMA multiplies and adds separately, so its
//!   policies act on other bits there.
//! - Resume needs the same sources (checked by a fingerprint of the
//!   normalised samples) and keeps the original epoch count and schedule.
//! - Temporal ensembling and re-planning are the executor's job
//!   (`space_core::exec`), not the policy's.

mod error;
mod exec;

pub mod checkpoint;
pub mod data;
pub mod features;
mod linalg;
pub mod mlp;
pub mod norm;
pub mod optim;
pub mod policy;
pub mod toy;
pub mod train;

pub use data::{Source, ACTION_DIM};
pub use error::{Error, Result};
pub use features::{
    DropReason, DroppedFeature, FeatureSpec, InputLayout, Observation, PROPRIO_RANGE,
};
pub use mlp::{Activation, Mlp, MlpConfig};
pub use norm::Normalizer;
pub use optim::{OptimizerConfig, OptimizerKind};
pub use policy::{GripperHead, MlpPolicy, PolicyMeta, SourceInfo, TrainingInfo};
pub use train::{
    ActionScale, EpochRecord, History, ModelConfig, StepStats, TrainConfig, Trainer, ValSuccess,
};
