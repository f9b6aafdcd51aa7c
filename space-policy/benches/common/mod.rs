//! What the policy benchmarks share: the benchmarked network and its data.

use space_core::dataset::{Episode, SourceKind};
use space_policy::toy::{reach_episodes, ToyConfig};
use space_policy::{Activation, ModelConfig};

/// Toy reach episodes with 32 input features: 10 fixed + 8 goal + 14
/// distractors.
pub(crate) fn reach_32(episodes: usize, steps: usize) -> Vec<Episode> {
    reach_episodes(&ToyConfig {
        episodes,
        steps,
        extra_obs: 14,
        source: SourceKind::Robot,
        ..ToyConfig::default()
    })
}

/// The benchmarked network: 3 × 256 ReLU, no LayerNorm (spelled out, so the
/// figures do not drift with the defaults).
pub(crate) fn model_3x256() -> ModelConfig {
    ModelConfig {
        hidden: vec![256, 256, 256],
        activation: Activation::Relu,
        layer_norm: false,
    }
}
