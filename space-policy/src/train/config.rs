//! The training settings ([`TrainConfig`], [`ModelConfig`]) and their
//! valid ranges ([`TrainConfig::validate`]).

use serde::{Deserialize, Serialize};
use space_core::range::WORKER_THREADS;
use space_core::{ActionTarget, RangeSpec, RotationConvention};

use crate::mlp::Activation;
use crate::optim::OptimizerConfig;
use crate::policy::GripperHead;
use crate::{Error, Result};

/// The network's hidden layers (its input and output widths follow from the data).
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct ModelConfig {
    /// Hidden widths. Default `[256, 256, 256]`; at most
    /// [`TrainConfig::HIDDEN_LAYERS`] = 16 layers, each width in
    /// [`TrainConfig::HIDDEN_WIDTH`] = [1, 2048].
    pub hidden: Vec<usize>,
    /// Nonlinearity. Default ReLU.
    pub activation: Activation,
    /// LayerNorm in every hidden layer. Default false.
    pub layer_norm: bool,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            hidden: vec![256, 256, 256],
            activation: Activation::Relu,
            layer_norm: false,
        }
    }
}

/// How the six motion channels of the action are scaled before the
/// squared-error loss (the mean of each channel is removed either way).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case", tag = "kind")]
pub enum ActionScale {
    /// Each channel divided by its own standard deviation (z-scores): a
    /// channel that barely moves (the achieved roll and pitch, a wrist wobble
    /// of about 1 mrad per tick) weighs as much as the motion that matters.
    /// What the trainer did before 2026-12-17.
    PerChannel,
    /// A loss in physical units (the default): the three linear channels
    /// share one scale σ (the root-mean-square of their standard deviations,
    /// m), and the three angular channels are divided by σ / `lever_arm`,
    /// so a rotation error of θ rad weighs as the displacement θ ·
    /// `lever_arm` of a point that far from the TCP. The loss is then the
    /// squared tool-point error in units of σ².
    Physical {
        /// Lever arm, m. Default 1.0 (an error of 1 mrad weighs as one of
        /// 1 mm; chosen by the sweep in docs/learner.md, where 0.3 m did worse
        /// on `stack`); range [`TrainConfig::LEVER_ARM`] = (0, 10].
        lever_arm: f64,
    },
}

impl ActionScale {
    /// The default: [`ActionScale::Physical`] with a 1 m lever arm.
    pub const DEFAULT: Self = ActionScale::Physical { lever_arm: 1.0 };
}

impl Default for ActionScale {
    fn default() -> Self {
        Self::DEFAULT
    }
}

/// Training settings. Validate with [`TrainConfig::validate`] (the
/// [`Trainer`](super::Trainer) does). Every size has a range: the buffers are sized from
/// them up front.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct TrainConfig {
    /// Chunk length H. Default 16 (the executor runs the first 4), range
    /// [`TrainConfig::HORIZON`] = [1, 128].
    pub horizon: usize,
    /// Hidden layers.
    pub model: ModelConfig,
    /// Optimiser, schedule and clipping.
    pub optimizer: OptimizerConfig,
    /// Epochs. Default 100, range [`TrainConfig::EPOCHS`] = [1, 100000].
    pub epochs: usize,
    /// Samples per batch. Default 64 (256 until 2026-12-25; the sweep in
    /// docs/learner.md: with the same passes over the data, four times the
    /// optimiser steps lifted the command policies of `stack`, `sweep` and
    /// `marker-to-cup` by 8–15 points and left the Δp policies within 4
    /// points of where they were), range
    /// [`TrainConfig::BATCH_SIZE`] = [1, 16384].
    pub batch_size: usize,
    /// Optimiser steps per epoch; `None` (default) = ⌈training samples /
    /// batch⌉; a set value in [`TrainConfig::STEPS_PER_EPOCH`] = [1, 100000].
    pub steps_per_epoch: Option<usize>,
    /// Share of each source's episodes held out for validation (rounded,
    /// at least one episode when the source has two or more and the share is
    /// positive, never all of them). Default 0.1, range
    /// [`TrainConfig::VAL_FRACTION`] = [0, 1).
    pub val_fraction: f64,
    /// Seed of everything random (see the module docs). Default 0.
    pub seed: u64,
    /// Threads for the data-parallel shards of a batch. Default 1, range
    /// [`WORKER_THREADS`] = [1, 256], and at most `batch_size`.
    pub threads: usize,
    /// Floor of the observation std, in each feature's SI unit. Default
    /// 0.05: a feature that barely varies in the demonstrations (the
    /// expert's near-constant tool orientation, std ≈ 3e-3) is not blown up,
    /// so a deviation of a few mrad at deployment stays a small input
    /// change. With 1e-2, a Δp policy on `pnp-box` read 0.01 rad of adapter
    /// orientation drift as a phase cue, closed the gripper mid-air and
    /// failed every rollout; with 0.05 it succeeded in 14 of 20 (50 demos,
    /// 200 epochs, FR3 unit 1). Must be finite and > 0.
    pub obs_std_floor: f64,
    /// Floor of the action std (docs/conventions.md: well below the smallest real
    /// delta spread). Default 1e-5, range [`TrainConfig::ACTION_STD_FLOOR`]
    /// = (0, 1e-4].
    pub action_std_floor: f64,
    /// Rotation convention of the model's actions; `None` (default) = the
    /// one every episode's metadata names (they must agree).
    pub rotation_convention: Option<RotationConvention>,
    /// The target the policy reports; `None` (default) = command when any
    /// source uses command targets (the command baseline, which may mix hand
    /// deltas in), else state delta.
    pub policy_target: Option<ActionTarget>,
    /// Inference-time proprio masking; `None` (default) = on when every
    /// source is masked.
    pub mask_proprio_at_inference: Option<bool>,
    /// How the gripper channel is learnt. Default
    /// [`GripperHead::Classifier`] (binary cross-entropy on open/close
    /// labels, thresholded at execution); [`GripperHead::Regression`] is the
    /// earlier standardised MSE on the target.
    pub gripper_head: GripperHead,
    /// How the motion channels are scaled in the loss. Default
    /// [`ActionScale::Physical`] with a 1 m lever arm.
    pub action_scale: ActionScale,
    /// Standard deviation of Gaussian noise added to every network input of
    /// a training batch, in normalised units (each feature's training std;
    /// inputs zeroed by proprio masking stay zero): the policy learns to act
    /// from states a little off the demonstrations' path. Default 0.1
    /// (chosen by the sweep in docs/learner.md: on `stack`, 0.1 beat 0 and
    /// 0.2); range [`TrainConfig::OBS_NOISE`] = [0, 1].
    pub obs_noise: f64,
    /// Half-width, in m, of a uniform planar offset added to every absolute
    /// horizontal position input of a training sample (the TCP's and every
    /// object's and goal's `x` by one draw, their `y` by another), the
    /// TCP-relative poses and the targets unchanged: the scene moved as a
    /// whole across the table, the state-based counterpart of random-crop
    /// augmentation of images. Inputs zeroed by proprio masking stay zero.
    /// Default 0 (off; measured in docs/learner.md); range
    /// [`TrainConfig::SHIFT_AUGMENT`] = [0, 0.2]. Left out of the
    /// serialised configuration when 0, so configurations (and cache keys)
    /// written before it existed read back the same.
    #[serde(skip_serializing_if = "is_zero")]
    pub shift_augment: f64,
    /// Dropout probability after every hidden activation during training
    /// (inverted dropout: kept units are scaled by `1 / (1 − p)`, so
    /// inference runs the network as it is). Default 0 (off); range
    /// [`TrainConfig::DROPOUT`] = [0, 0.9]. Left out of the serialised
    /// configuration when 0, so configurations (and cache keys) written
    /// before it existed read back the same.
    #[serde(skip_serializing_if = "is_zero")]
    pub dropout: f64,
}

fn is_zero(v: &f64) -> bool {
    *v == 0.0
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            horizon: 16,
            model: ModelConfig::default(),
            optimizer: OptimizerConfig::default(),
            epochs: 100,
            batch_size: 64,
            steps_per_epoch: None,
            val_fraction: 0.1,
            seed: 0,
            threads: 1,
            obs_std_floor: 0.05,
            action_std_floor: 1e-5,
            rotation_convention: None,
            policy_target: None,
            mask_proprio_at_inference: None,
            gripper_head: GripperHead::Classifier,
            action_scale: ActionScale::default(),
            obs_noise: 0.1,
            shift_augment: 0.0,
            dropout: 0.0,
        }
    }
}

impl TrainConfig {
    /// Valid chunk lengths H.
    pub const HORIZON: RangeSpec<usize> = RangeSpec::new(1, 128);
    /// Valid epoch counts.
    pub const EPOCHS: RangeSpec<usize> = RangeSpec::new(1, 100_000);
    /// Valid batch sizes (the batch buffers are reserved up front).
    pub const BATCH_SIZE: RangeSpec<usize> = RangeSpec::new(1, 16_384);
    /// Valid optimiser steps per epoch, when set.
    pub const STEPS_PER_EPOCH: RangeSpec<usize> = RangeSpec::new(1, 100_000);
    /// Valid numbers of hidden layers.
    pub const HIDDEN_LAYERS: RangeSpec<usize> = RangeSpec::new(0, 16);
    /// Valid hidden-layer widths.
    pub const HIDDEN_WIDTH: RangeSpec<usize> = RangeSpec::new(1, 2048);
    /// Valid validation shares.
    pub const VAL_FRACTION: RangeSpec<f64> = RangeSpec::new(0.0, 1.0).open_above();
    /// Valid action-std floors.
    pub const ACTION_STD_FLOOR: RangeSpec<f64> = RangeSpec::new(0.0, 1e-4).open_below();
    /// Valid input-noise standard deviations (normalised units).
    pub const OBS_NOISE: RangeSpec<f64> = RangeSpec::new(0.0, 1.0);
    /// Valid planar-shift half-widths, m.
    pub const SHIFT_AUGMENT: RangeSpec<f64> = RangeSpec::new(0.0, 0.2);
    /// Valid dropout probabilities.
    pub const DROPOUT: RangeSpec<f64> = RangeSpec::new(0.0, 0.9);
    /// Valid lever arms of [`ActionScale::Physical`], m.
    pub const LEVER_ARM: RangeSpec<f64> = RangeSpec::new(0.0, 10.0).open_below();

    /// Check every field's range.
    pub fn validate(&self) -> Result<()> {
        Self::HORIZON.check("horizon", self.horizon)?;
        Self::EPOCHS.check("epochs", self.epochs)?;
        Self::BATCH_SIZE.check("batch_size", self.batch_size)?;
        WORKER_THREADS.check("threads", self.threads)?;
        if self.threads > self.batch_size {
            return Err(Error::invalid(
                "threads",
                self.threads,
                format!("must be at most batch_size = {}", self.batch_size),
            ));
        }
        if let Some(n) = self.steps_per_epoch {
            Self::STEPS_PER_EPOCH.check("steps_per_epoch", n)?;
        }
        Self::VAL_FRACTION.check("val_fraction", self.val_fraction)?;
        if !(self.obs_std_floor.is_finite() && self.obs_std_floor > 0.0) {
            return Err(Error::invalid(
                "obs_std_floor",
                self.obs_std_floor,
                "must be finite and > 0",
            ));
        }
        if !Self::ACTION_STD_FLOOR.contains(self.action_std_floor) {
            return Err(Error::invalid(
                "action_std_floor",
                self.action_std_floor,
                format!(
                    "must be in {}: well below the smallest real delta spread (docs/conventions.md)",
                    Self::ACTION_STD_FLOOR
                ),
            ));
        }
        Self::OBS_NOISE.check("obs_noise", self.obs_noise)?;
        Self::SHIFT_AUGMENT.check("shift_augment", self.shift_augment)?;
        Self::DROPOUT.check("dropout", self.dropout)?;
        if let ActionScale::Physical { lever_arm } = self.action_scale {
            Self::LEVER_ARM.check("action_scale.lever_arm", lever_arm)?;
        }
        Self::HIDDEN_LAYERS.check("model.hidden (layers)", self.model.hidden.len())?;
        for &w in &self.model.hidden {
            Self::HIDDEN_WIDTH.check("model.hidden", w)?;
        }
        self.optimizer.validate()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn out_of_range(c: &TrainConfig) -> &'static str {
        match c.validate() {
            Err(Error::Core {
                source: space_core::Error::OutOfRange { name, .. },
            }) => name,
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn every_size_has_a_range() {
        TrainConfig::default().validate().unwrap();
        let d = TrainConfig::default;
        for n in [0, 100_000_000, usize::MAX] {
            assert_eq!(out_of_range(&TrainConfig { epochs: n, ..d() }), "epochs");
            assert_eq!(
                out_of_range(&TrainConfig {
                    batch_size: n,
                    ..d()
                }),
                "batch_size"
            );
            assert_eq!(out_of_range(&TrainConfig { horizon: n, ..d() }), "horizon");
            assert_eq!(
                out_of_range(&TrainConfig {
                    steps_per_epoch: Some(n),
                    ..d()
                }),
                "steps_per_epoch"
            );
            assert_eq!(out_of_range(&TrainConfig { threads: n, ..d() }), "threads");
            let mut c = d();
            c.model.hidden = vec![256, n];
            assert_eq!(out_of_range(&c), "model.hidden");
        }
        let mut c = d();
        c.model.hidden = vec![8; 17];
        assert_eq!(out_of_range(&c), "model.hidden (layers)");
        c.model.hidden = vec![];
        c.validate().unwrap();
        for lever_arm in [0.0, -0.1, 10.5, f64::NAN] {
            assert_eq!(
                out_of_range(&TrainConfig {
                    action_scale: ActionScale::Physical { lever_arm },
                    ..d()
                }),
                "action_scale.lever_arm"
            );
        }
        assert_eq!(
            out_of_range(&TrainConfig {
                val_fraction: 1.0,
                ..d()
            }),
            "val_fraction"
        );
        // Largest sizes are accepted.
        TrainConfig {
            epochs: 100_000,
            batch_size: 16_384,
            horizon: 128,
            threads: 256,
            steps_per_epoch: Some(100_000),
            ..d()
        }
        .validate()
        .unwrap();
        // More threads than samples per batch is refused.
        assert!(TrainConfig {
            batch_size: 4,
            threads: 8,
            ..d()
        }
        .validate()
        .is_err());
    }
}
