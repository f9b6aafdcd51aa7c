//! The trainer: split, normalise, balanced co-training batches, masked MSE,
//! Adam/AdamW with warm-up + cosine decay and clipping, validation,
//! checkpoints and resume.
//!
//! # Determinism
//!
//! All randomness comes from [`TrainConfig::seed`]: ChaCha8 stream 0
//! initialises the network, stream 1 splits episodes into train and
//! validation, stream 2 shuffles the samples. With `threads = T` every batch
//! is cut into `T` fixed contiguous shards whose gradients are summed in shard
//! order, and the elementwise steps (gradient sum, norm, Adam) use fixed
//! chunks, so the same seed, data and thread count give bit-identical
//! weights whatever the scheduling. Different thread counts give slightly
//! different (equally valid) results.

use std::collections::HashSet;
use std::path::Path;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};
use space_core::range::WORKER_THREADS;
use space_core::{ActionTarget, RangeSpec, RotationConvention};

use crate::checkpoint::{self, Tensor, TRAINER_JSON, TRAINER_STATE};
use crate::data::{fit_normalizers, SampleSet, Source, ACTION_DIM};
use crate::features::FeatureSpec;
use crate::mlp::{Activation, Mlp, MlpConfig, TensorInfo, Workspace};
use crate::norm::Normalizer;
use crate::optim::{sum_squares, AdamState, OptimizerConfig, CHUNK};
use crate::policy::{MlpPolicy, PolicyMeta, SourceInfo, TrainingInfo};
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

/// Training settings. Validate with [`TrainConfig::validate`] (the
/// [`Trainer`] does). Every size has a range: the buffers are sized from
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
    /// Samples per batch. Default 256, range [`TrainConfig::BATCH_SIZE`] =
    /// [1, 16384].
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
    /// Floor of the action std (SPEC §5: well below the smallest real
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
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            horizon: 16,
            model: ModelConfig::default(),
            optimizer: OptimizerConfig::default(),
            epochs: 100,
            batch_size: 256,
            steps_per_epoch: None,
            val_fraction: 0.1,
            seed: 0,
            threads: 1,
            obs_std_floor: 0.05,
            action_std_floor: 1e-5,
            rotation_convention: None,
            policy_target: None,
            mask_proprio_at_inference: None,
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
                    "must be in {}: well below the smallest real delta spread (SPEC §5)",
                    Self::ACTION_STD_FLOOR
                ),
            ));
        }
        Self::HIDDEN_LAYERS.check("model.hidden (layers)", self.model.hidden.len())?;
        for &w in &self.model.hidden {
            Self::HIDDEN_WIDTH.check("model.hidden", w)?;
        }
        self.optimizer.validate()
    }
}

/// What one optimiser step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStats {
    /// Masked MSE of the batch (normalised units), before the update.
    pub loss: f64,
    /// Global gradient L2 norm before clipping.
    pub grad_norm: f64,
    /// Learning rate used.
    pub lr: f64,
}

/// One epoch of the history.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EpochRecord {
    /// Epoch index (0-based).
    pub epoch: usize,
    /// Optimiser steps done at its end.
    pub step: u64,
    /// Learning rate of its last step.
    pub lr: f64,
    /// Mean batch loss over the epoch (masked MSE, normalised units).
    pub train_loss: f64,
    /// Mean gradient norm before clipping.
    pub grad_norm: f64,
    /// Masked MSE over every validation sample, `None` without validation data.
    pub val_loss: Option<f64>,
    /// Validation loss per source (in [`History::sources`] order).
    pub val_loss_per_source: Vec<Option<f64>>,
    /// Wall time of the epoch, s (not deterministic; ignored by equality of weights).
    pub seconds: f64,
}

/// The per-epoch training history.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct History {
    /// Source names, in training order.
    pub sources: Vec<String>,
    /// One record per finished epoch.
    pub epochs: Vec<EpochRecord>,
}

impl History {
    /// The last epoch's validation loss.
    pub fn last_val_loss(&self) -> Option<f64> {
        self.epochs.last().and_then(|e| e.val_loss)
    }

    /// The last epoch's training loss.
    pub fn last_train_loss(&self) -> Option<f64> {
        self.epochs.last().map(|e| e.train_loss)
    }
}

#[derive(Clone, Debug, Default)]
struct Shard {
    ws: Workspace,
    x: Vec<f32>,
    t: Vec<f32>,
    m: Vec<f32>,
    dy: Vec<f32>,
    grad: Vec<f32>,
    sse: f64,
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct RngState {
    seed_hex: String,
    stream: u64,
    word_pos: String,
}

impl RngState {
    fn of(rng: &ChaCha8Rng) -> Self {
        Self {
            seed_hex: rng.get_seed().iter().map(|b| format!("{b:02x}")).collect(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos().to_string(),
        }
    }

    fn restore(&self) -> Option<ChaCha8Rng> {
        if self.seed_hex.len() != 64 {
            return None;
        }
        let mut seed = [0u8; 32];
        for (i, b) in seed.iter_mut().enumerate() {
            *b = u8::from_str_radix(self.seed_hex.get(2 * i..2 * i + 2)?, 16).ok()?;
        }
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos.parse().ok()?);
        Some(rng)
    }
}

#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
struct SourceFingerprint {
    name: String,
    train_samples: usize,
    val_samples: usize,
    data_fnv1a64: String,
}

#[derive(Serialize, Deserialize)]
struct TrainerFile {
    format: String,
    format_version: u32,
    config: TrainConfig,
    step: u64,
    epoch: usize,
    adam_step: u64,
    rng: RngState,
    cursors: Vec<usize>,
    history: History,
    data: Vec<SourceFingerprint>,
    model_weights_fnv1a64: String,
    state_fnv1a64: String,
}

const TRAINER_FORMAT: &str = "space-policy-trainer";

/// Trains an [`MlpPolicy`] from one or more [`Source`]s (see the module docs).
pub struct Trainer {
    config: TrainConfig,
    spec: FeatureSpec,
    conv: RotationConvention,
    target: ActionTarget,
    mask_at_inference: bool,
    infos: Vec<SourceInfo>,
    train: Vec<SampleSet>,
    val: Vec<SampleSet>,
    obs_norm: Normalizer,
    act_norm: Normalizer,
    mlp: Mlp,
    tensors: Vec<TensorInfo>,
    adam: AdamState,
    rng: ChaCha8Rng,
    perms: Vec<Vec<u32>>,
    cursors: Vec<usize>,
    batch_counts: Vec<usize>,
    batch: Vec<(u32, u32)>,
    shards: Vec<Shard>,
    pool: Option<rayon::ThreadPool>,
    step: u64,
    epoch: usize,
    steps_per_epoch: usize,
    history: History,
    fingerprint: Vec<SourceFingerprint>,
}

impl std::fmt::Debug for Trainer {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Trainer")
            .field("sources", &self.infos)
            .field("step", &self.step)
            .field("epoch", &self.epoch)
            .finish_non_exhaustive()
    }
}

/// Largest-remainder split of `total` by `weights` (ties to the lower index).
fn apportion(total: usize, weights: &[f64]) -> Vec<usize> {
    let sum: f64 = weights.iter().sum();
    let exact: Vec<f64> = weights.iter().map(|w| total as f64 * w / sum).collect();
    let mut counts: Vec<usize> = exact.iter().map(|e| e.floor() as usize).collect();
    let mut left = total - counts.iter().sum::<usize>();
    let mut order: Vec<usize> = (0..weights.len()).collect();
    order.sort_by(|&a, &b| {
        let ra = exact[a] - exact[a].floor();
        let rb = exact[b] - exact[b].floor();
        rb.partial_cmp(&ra)
            .unwrap_or(std::cmp::Ordering::Equal)
            .then(a.cmp(&b))
    });
    for &i in order.iter().cycle() {
        if left == 0 {
            break;
        }
        if weights[i] > 0.0 {
            counts[i] += 1;
            left -= 1;
        }
    }
    counts
}

fn shuffle(rng: &mut ChaCha8Rng, v: &mut [u32]) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

impl Trainer {
    /// Prepare training: validate, split each source's episodes into train
    /// and validation, build the chunk samples, fit and apply the
    /// normalisers, initialise the network and the optimiser.
    pub fn new(config: TrainConfig, sources: Vec<Source>) -> Result<Self> {
        config.validate()?;
        if sources.is_empty() {
            return Err(Error::invalid(
                "sources",
                "[]",
                "at least one training source is needed",
            ));
        }
        let mut names = HashSet::new();
        for s in &sources {
            if !names.insert(s.name.clone()) {
                return Err(s.err(None, "two sources have this name"));
            }
            if !(s.weight.is_finite() && s.weight >= 0.0) {
                return Err(Error::invalid(
                    "weight",
                    s.weight,
                    format!("source `{}`: must be finite and >= 0", s.name),
                ));
            }
        }
        let first = sources
            .iter()
            .flat_map(|s| s.episodes.iter())
            .find(|e| !e.is_empty())
            .ok_or_else(|| sources[0].err(None, "no source has an episode with steps"))?;
        let spec = FeatureSpec::from_meta(&first.meta);
        let conv = match config.rotation_convention {
            Some(c) => c,
            None => {
                let c = first.meta.rotation_convention;
                for s in &sources {
                    for e in &s.episodes {
                        if e.meta.rotation_convention != c {
                            return Err(s.err(
                                Some(e.meta.episode_id),
                                format!(
                                    "rotation convention {} differs from {} (set TrainConfig::rotation_convention to convert)",
                                    e.meta.rotation_convention.name(),
                                    c.name()
                                ),
                            ));
                        }
                    }
                }
                c
            }
        };
        // Split by episode.
        let mut split_rng = ChaCha8Rng::seed_from_u64(config.seed);
        split_rng.set_stream(1);
        let h = config.horizon;
        let mut train = Vec::new();
        let mut val = Vec::new();
        let mut infos = Vec::new();
        for s in &sources {
            let n = s.episodes.len();
            let mut idx: Vec<u32> = (0..n as u32).collect();
            shuffle(&mut split_rng, &mut idx);
            let mut n_val = (n as f64 * config.val_fraction).round() as usize;
            if config.val_fraction > 0.0 && n >= 2 {
                n_val = n_val.clamp(1, n - 1);
            } else {
                n_val = n_val.min(n.saturating_sub(1));
            }
            let mut vi: Vec<u32> = idx[..n_val].to_vec();
            let mut ti: Vec<u32> = idx[n_val..].to_vec();
            vi.sort_unstable();
            ti.sort_unstable();
            let tr_eps: Vec<_> = ti.iter().map(|&i| &s.episodes[i as usize]).collect();
            let va_eps: Vec<_> = vi.iter().map(|&i| &s.episodes[i as usize]).collect();
            let tr = SampleSet::build(s, &tr_eps, &spec, h, conv)?;
            let va = SampleSet::build(s, &va_eps, &spec, h, conv)?;
            if tr.n == 0 {
                return Err(s.err(
                    None,
                    "no training sample (every training episode has fewer than 2 steps)",
                ));
            }
            infos.push(SourceInfo {
                name: s.name.clone(),
                target: s.target,
                proprio_mask: s.proprio_mask,
                weight: s.weight,
                batch_count: 0,
                train_episodes: tr_eps.len(),
                val_episodes: va_eps.len(),
                train_samples: tr.n,
                val_samples: va.n,
                val_episode_ids: va_eps.iter().map(|e| e.meta.episode_id).collect(),
                tasks: {
                    let mut t: Vec<String> =
                        s.episodes.iter().map(|e| e.meta.task.clone()).collect();
                    t.sort();
                    t.dedup();
                    t
                },
            });
            train.push(tr);
            val.push(va);
        }
        let wsum: f64 = sources.iter().map(|s| s.weight).sum();
        if wsum <= 0.0 {
            return Err(Error::invalid(
                "weight",
                0,
                "at least one source needs a weight > 0",
            ));
        }
        let weights: Vec<f64> = sources.iter().map(|s| s.weight / wsum).collect();
        let batch_counts = apportion(config.batch_size, &weights);
        for ((info, w), c) in infos.iter_mut().zip(&weights).zip(&batch_counts) {
            info.weight = *w;
            info.batch_count = *c;
        }
        let masked: Vec<bool> = sources.iter().map(|s| s.proprio_mask).collect();
        let d = spec.dim();
        let pairs: Vec<(&SampleSet, bool)> = train.iter().zip(masked.iter().copied()).collect();
        let (obs_norm, act_norm) =
            fit_normalizers(&pairs, d, h, config.obs_std_floor, config.action_std_floor);
        let mut fingerprint = Vec::new();
        for (i, s) in sources.iter().enumerate() {
            train[i].normalize(&obs_norm, &act_norm, masked[i]);
            val[i].normalize(&obs_norm, &act_norm, masked[i]);
            let mut bytes = checkpoint::f32_bytes(&train[i].obs);
            bytes.extend(checkpoint::f32_bytes(&train[i].act));
            bytes.extend(checkpoint::f32_bytes(&val[i].obs));
            bytes.extend(checkpoint::f32_bytes(&val[i].act));
            fingerprint.push(SourceFingerprint {
                name: s.name.clone(),
                train_samples: train[i].n,
                val_samples: val[i].n,
                data_fnv1a64: checkpoint::fnv1a64(&bytes),
            });
        }
        let target = config.policy_target.unwrap_or(
            if sources.iter().any(|s| s.target == ActionTarget::Command) {
                ActionTarget::Command
            } else {
                ActionTarget::StateDelta
            },
        );
        let mask_at_inference = config
            .mask_proprio_at_inference
            .unwrap_or(masked.iter().all(|m| *m));
        let mlp = Mlp::new(
            MlpConfig {
                input_dim: d,
                hidden: config.model.hidden.clone(),
                output_dim: h * ACTION_DIM,
                activation: config.model.activation,
                layer_norm: config.model.layer_norm,
            },
            config.seed,
        )?;
        let tensors = mlp.tensors().to_vec();
        let adam = AdamState::new(mlp.num_params());
        let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
        rng.set_stream(2);
        let mut perms = Vec::new();
        for t in &train {
            let mut p: Vec<u32> = (0..t.n as u32).collect();
            shuffle(&mut rng, &mut p);
            perms.push(p);
        }
        let n_train: usize = train.iter().map(|t| t.n).sum();
        let steps_per_epoch = config
            .steps_per_epoch
            .unwrap_or_else(|| n_train.div_ceil(config.batch_size));
        let pool = if config.threads > 1 {
            Some(
                rayon::ThreadPoolBuilder::new()
                    .num_threads(config.threads)
                    .build()
                    .map_err(|e| {
                        Error::invalid("threads", config.threads, format!("thread pool: {e}"))
                    })?,
            )
        } else {
            None
        };
        let shards = (0..config.threads)
            .map(|_| Shard {
                grad: vec![0.0; mlp.num_params()],
                ..Shard::default()
            })
            .collect();
        Ok(Self {
            history: History {
                sources: sources.iter().map(|s| s.name.clone()).collect(),
                epochs: Vec::new(),
            },
            cursors: vec![0; sources.len()],
            batch: Vec::with_capacity(config.batch_size),
            config,
            spec,
            conv,
            target,
            mask_at_inference,
            infos,
            train,
            val,
            obs_norm,
            act_norm,
            mlp,
            tensors,
            adam,
            rng,
            perms,
            batch_counts,
            shards,
            pool,
            step: 0,
            epoch: 0,
            steps_per_epoch,
            fingerprint,
        })
    }

    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The observation layout of the data (and of the trained policy).
    pub fn feature_spec(&self) -> &FeatureSpec {
        &self.spec
    }

    /// What each source contributes (sizes, batch share, validation episodes).
    pub fn sources(&self) -> &[SourceInfo] {
        &self.infos
    }

    /// The network being trained.
    pub fn mlp(&self) -> &Mlp {
        &self.mlp
    }

    /// Optimiser steps done.
    pub fn step(&self) -> u64 {
        self.step
    }

    /// Epochs done.
    pub fn epoch(&self) -> usize {
        self.epoch
    }

    /// Optimiser steps per epoch.
    pub fn steps_per_epoch(&self) -> usize {
        self.steps_per_epoch
    }

    /// Total optimiser steps of the run (`epochs × steps_per_epoch`), the
    /// length of the cosine schedule.
    pub fn total_steps(&self) -> u64 {
        (self.config.epochs * self.steps_per_epoch) as u64
    }

    /// The history so far.
    pub fn history(&self) -> &History {
        &self.history
    }

    /// The observation and action normalisers fitted on the training split.
    pub fn normalizers(&self) -> (&Normalizer, &Normalizer) {
        (&self.obs_norm, &self.act_norm)
    }

    fn draw_batch(&mut self) {
        self.batch.clear();
        for (s, &count) in self.batch_counts.iter().enumerate() {
            for _ in 0..count {
                if self.cursors[s] == self.perms[s].len() {
                    shuffle(&mut self.rng, &mut self.perms[s]);
                    self.cursors[s] = 0;
                }
                self.batch.push((s as u32, self.perms[s][self.cursors[s]]));
                self.cursors[s] += 1;
            }
        }
    }

    /// One optimiser step on a freshly drawn balanced batch.
    pub fn train_step(&mut self) -> Result<StepStats> {
        let lr = self.config.optimizer.lr_at(self.step, self.total_steps());
        self.draw_batch();
        let h = self.config.horizon;
        let d = self.spec.dim();
        let valid: u64 = self
            .batch
            .iter()
            .map(|&(s, i)| self.train[s as usize].valid[i as usize] as u64)
            .sum();
        let count = (valid.max(1) * ACTION_DIM as u64) as f64;
        let inv_count = (1.0 / count) as f32;
        let t = self.shards.len();
        let b = self.batch.len();
        {
            let mlp = &self.mlp;
            let sets = &self.train;
            let batch = &self.batch;
            let job = |(k, shard): (usize, &mut Shard)| {
                let lo = k * b / t;
                let hi = (k + 1) * b / t;
                run_shard(shard, mlp, sets, &batch[lo..hi], d, h, inv_count, true);
            };
            match &self.pool {
                Some(pool) => {
                    use rayon::prelude::*;
                    pool.install(|| self.shards.par_iter_mut().enumerate().for_each(job));
                }
                None => self.shards.iter_mut().enumerate().for_each(job),
            }
        }
        let sse: f64 = self.shards.iter().map(|s| s.sse).sum();
        let loss = sse / count;
        if !loss.is_finite() {
            return Err(Error::NonFinite {
                what: "loss",
                step: self.step,
            });
        }
        // Sum the shard gradients into shard 0, in shard order.
        let (first, rest) = self.shards.split_at_mut(1);
        let grad = &mut first[0].grad;
        if !rest.is_empty() {
            let add = |(c, g): (usize, &mut [f32])| {
                let lo = c * CHUNK;
                let len = g.len();
                for r in rest.iter() {
                    for (a, o) in g.iter_mut().zip(&r.grad[lo..lo + len]) {
                        *a += o;
                    }
                }
            };
            match &self.pool {
                Some(pool) => {
                    use rayon::prelude::*;
                    pool.install(|| grad.par_chunks_mut(CHUNK).enumerate().for_each(add));
                }
                None => grad.chunks_mut(CHUNK).enumerate().for_each(add),
            }
        }
        let grad_norm = sum_squares(grad, self.pool.as_ref()).sqrt();
        if !grad_norm.is_finite() {
            return Err(Error::NonFinite {
                what: "gradient norm",
                step: self.step,
            });
        }
        let scale = match self.config.optimizer.max_grad_norm {
            Some(max) if grad_norm > max => (max / (grad_norm + 1e-6)) as f32,
            _ => 1.0,
        };
        self.adam.update(
            &self.config.optimizer,
            &self.tensors,
            self.mlp.params_mut(),
            grad,
            scale,
            lr,
            self.pool.as_ref(),
        );
        self.step += 1;
        Ok(StepStats {
            loss,
            grad_norm,
            lr,
        })
    }

    /// Masked MSE over every validation sample: overall and per source
    /// (`None` where there is no validation sample).
    pub fn validation_loss(&mut self) -> (Option<f64>, Vec<Option<f64>>) {
        let (sse, cnt, per) = self.evaluate(false);
        (if cnt > 0.0 { Some(sse / cnt) } else { None }, per)
    }

    /// Masked MSE over every training sample (no update).
    pub fn training_set_loss(&mut self) -> f64 {
        let (sse, cnt, _) = self.evaluate(true);
        sse / cnt.max(1.0)
    }

    fn evaluate(&mut self, training_set: bool) -> (f64, f64, Vec<Option<f64>>) {
        const ROWS: usize = 512;
        let h = self.config.horizon;
        let d = self.spec.dim();
        let sets = if training_set { &self.train } else { &self.val };
        let shard = &mut self.shards[0];
        let mut per = Vec::new();
        let (mut sse_all, mut cnt_all) = (0.0, 0.0);
        let mut idx = Vec::with_capacity(ROWS);
        for (s, set) in sets.iter().enumerate() {
            let (mut sse, mut cnt) = (0.0, 0.0);
            let mut start = 0;
            while start < set.n {
                let end = (start + ROWS).min(set.n);
                idx.clear();
                idx.extend((start..end).map(|i| (s as u32, i as u32)));
                run_shard(shard, &self.mlp, sets, &idx, d, h, 1.0, false);
                sse += shard.sse;
                cnt += set.valid[start..end].iter().map(|v| *v as f64).sum::<f64>()
                    * ACTION_DIM as f64;
                start = end;
            }
            per.push(if cnt > 0.0 { Some(sse / cnt) } else { None });
            sse_all += sse;
            cnt_all += cnt;
        }
        (sse_all, cnt_all, per)
    }

    /// Run one epoch ([`Trainer::steps_per_epoch`] steps), then validate;
    /// appends to and returns the record.
    pub fn train_epoch(&mut self) -> Result<EpochRecord> {
        let start = Instant::now();
        let n = self.steps_per_epoch;
        let (mut loss, mut gn, mut lr) = (0.0, 0.0, 0.0);
        for _ in 0..n {
            let s = self.train_step()?;
            loss += s.loss;
            gn += s.grad_norm;
            lr = s.lr;
        }
        let (val_loss, val_loss_per_source) = self.validation_loss();
        let rec = EpochRecord {
            epoch: self.epoch,
            step: self.step,
            lr,
            train_loss: loss / n as f64,
            grad_norm: gn / n as f64,
            val_loss,
            val_loss_per_source,
            seconds: start.elapsed().as_secs_f64(),
        };
        self.epoch += 1;
        self.history.epochs.push(rec.clone());
        Ok(rec)
    }

    /// Train the remaining epochs; returns the whole history.
    pub fn train(&mut self) -> Result<History> {
        self.train_with(|_| {})
    }

    /// [`Trainer::train`], calling `on_epoch` after every epoch (for logging).
    pub fn train_with(&mut self, mut on_epoch: impl FnMut(&EpochRecord)) -> Result<History> {
        while self.epoch < self.config.epochs {
            let rec = self.train_epoch()?;
            on_epoch(&rec);
        }
        Ok(self.history.clone())
    }

    fn policy_meta(&self) -> PolicyMeta {
        PolicyMeta {
            mlp: self.mlp.config().clone(),
            horizon: self.config.horizon,
            target: self.target,
            rotation_convention: self.conv,
            features: self.spec.clone(),
            obs_normalizer: self.obs_norm.clone(),
            action_normalizer: self.act_norm.clone(),
            mask_proprio: self.mask_at_inference,
            training: Some(TrainingInfo {
                sources: self.infos.clone(),
                seed: self.config.seed,
                threads: self.config.threads,
                epochs: self.epoch,
                steps: self.step,
                train_loss: self.history.last_train_loss(),
                val_loss: self.history.last_val_loss(),
                crate_version: env!("CARGO_PKG_VERSION").to_string(),
            }),
        }
    }

    /// The policy with the current weights.
    pub fn policy(&self) -> MlpPolicy {
        MlpPolicy::new(self.policy_meta(), self.mlp.clone())
            .expect("the trainer builds consistent policies")
    }

    /// Write a resumable checkpoint into `dir`: the model files (loadable
    /// with [`MlpPolicy::load`]) and the trainer state (see [`crate::checkpoint`]).
    pub fn save_checkpoint(&self, dir: impl AsRef<Path>) -> Result<()> {
        let dir = dir.as_ref();
        let model_hash = checkpoint::save_model(dir, &self.policy_meta(), &self.mlp)?;
        let spath = dir.join(TRAINER_STATE);
        let n = self.mlp.num_params();
        let mut tensors = vec![
            ("adam.m".to_string(), vec![n], Tensor::F32(&self.adam.m)),
            ("adam.v".to_string(), vec![n], Tensor::F32(&self.adam.v)),
        ];
        for (i, p) in self.perms.iter().enumerate() {
            tensors.push((format!("sampler.perm.{i}"), vec![p.len()], Tensor::U32(p)));
        }
        let mut md = std::collections::HashMap::new();
        md.insert(
            "space_policy_format".to_string(),
            TRAINER_FORMAT.to_string(),
        );
        let (bytes, state_hash) = checkpoint::to_safetensors(&tensors, md, &spath)?;
        checkpoint::write_atomic(&spath, &bytes)?;
        let file = TrainerFile {
            format: TRAINER_FORMAT.into(),
            format_version: checkpoint::FORMAT_VERSION,
            config: self.config.clone(),
            step: self.step,
            epoch: self.epoch,
            adam_step: self.adam.t,
            rng: RngState::of(&self.rng),
            cursors: self.cursors.clone(),
            history: self.history.clone(),
            data: self.fingerprint.clone(),
            model_weights_fnv1a64: model_hash,
            state_fnv1a64: state_hash,
        };
        let jpath = dir.join(TRAINER_JSON);
        let json = serde_json::to_vec_pretty(&file)
            .map_err(|e| checkpoint::corrupt(&jpath, e.to_string()))?;
        checkpoint::write_atomic(&jpath, &json)
    }

    /// Resume from a checkpoint written by [`Trainer::save_checkpoint`],
    /// with the same `sources` as the original run (checked against the
    /// recorded data fingerprint). Training then continues exactly as the
    /// uninterrupted run would have (bit-identical with the same thread count).
    pub fn resume(dir: impl AsRef<Path>, sources: Vec<Source>) -> Result<Self> {
        let dir = dir.as_ref();
        let jpath = dir.join(TRAINER_JSON);
        let spath = dir.join(TRAINER_STATE);
        let jbytes = checkpoint::read(&jpath)?;
        let value: serde_json::Value = serde_json::from_slice(&jbytes)
            .map_err(|e| checkpoint::corrupt(&jpath, format!("not valid JSON: {e}")))?;
        let format = value
            .get("format")
            .and_then(|v| v.as_str())
            .unwrap_or("<none>");
        if format != TRAINER_FORMAT {
            return Err(checkpoint::mismatch(
                &jpath,
                "format",
                TRAINER_FORMAT,
                format,
            ));
        }
        let version = value
            .get("format_version")
            .and_then(|v| v.as_u64())
            .unwrap_or(0);
        if version != checkpoint::FORMAT_VERSION as u64 {
            return Err(checkpoint::mismatch(
                &jpath,
                "format_version",
                checkpoint::FORMAT_VERSION,
                version,
            ));
        }
        let file: TrainerFile = serde_json::from_value(value)
            .map_err(|e| checkpoint::corrupt(&jpath, format!("bad trainer metadata: {e}")))?;
        let mut tr = Trainer::new(file.config.clone(), sources)?;
        if tr.fingerprint.len() != file.data.len() {
            return Err(checkpoint::mismatch(
                &jpath,
                "number of sources",
                file.data.len(),
                tr.fingerprint.len(),
            ));
        }
        for (now, then) in tr.fingerprint.iter().zip(&file.data) {
            if now != then {
                return Err(checkpoint::mismatch(
                    &jpath,
                    format!("training data of source `{}`", then.name),
                    format!("{then:?}"),
                    format!("{now:?}"),
                ));
            }
        }
        let (meta, mlp, hash) = checkpoint::load_model_with_hash(dir)?;
        let wpath = dir.join(checkpoint::MODEL_WEIGHTS);
        if hash != file.model_weights_fnv1a64 {
            return Err(checkpoint::mismatch(
                &wpath,
                format!("weights checksum recorded in {}", jpath.display()),
                &file.model_weights_fnv1a64,
                hash,
            ));
        }
        if mlp.config() != tr.mlp.config() {
            return Err(checkpoint::mismatch(
                &wpath,
                "network shape",
                format!("{:?}", tr.mlp.config()),
                format!("{:?}", mlp.config()),
            ));
        }
        if meta.obs_normalizer != tr.obs_norm || meta.action_normalizer != tr.act_norm {
            return Err(checkpoint::mismatch(
                &dir.join(checkpoint::MODEL_JSON),
                "normalisers",
                "those fitted on the given sources",
                "different statistics",
            ));
        }
        let sbytes = checkpoint::read(&spath)?;
        let st = safetensors::SafeTensors::deserialize(&sbytes).map_err(|e| {
            checkpoint::corrupt(&spath, format!("not a valid safetensors file: {e}"))
        })?;
        let n = mlp.num_params();
        let mut all = Vec::new();
        let m = checkpoint::tensor_data(&st, &spath, "adam.m", safetensors::Dtype::F32, &[n])?;
        let v = checkpoint::tensor_data(&st, &spath, "adam.v", safetensors::Dtype::F32, &[n])?;
        all.extend_from_slice(m);
        all.extend_from_slice(v);
        checkpoint::read_f32(m, &mut tr.adam.m);
        checkpoint::read_f32(v, &mut tr.adam.v);
        for (i, p) in tr.perms.iter_mut().enumerate() {
            let d = checkpoint::tensor_data(
                &st,
                &spath,
                &format!("sampler.perm.{i}"),
                safetensors::Dtype::U32,
                &[p.len()],
            )?;
            all.extend_from_slice(d);
            let q = checkpoint::read_u32(d);
            if q.iter().any(|&x| x as usize >= q.len()) {
                return Err(checkpoint::corrupt(
                    &spath,
                    format!("sampler.perm.{i} is not a permutation"),
                ));
            }
            *p = q;
        }
        let state_hash = checkpoint::fnv1a64(&all);
        if state_hash != file.state_fnv1a64 {
            return Err(checkpoint::mismatch(
                &spath,
                format!("state checksum recorded in {}", jpath.display()),
                &file.state_fnv1a64,
                state_hash,
            ));
        }
        if file.cursors.len() != tr.cursors.len()
            || file
                .cursors
                .iter()
                .zip(&tr.perms)
                .any(|(c, p)| *c > p.len())
        {
            return Err(checkpoint::corrupt(&jpath, "sampler cursors out of range"));
        }
        tr.rng = file
            .rng
            .restore()
            .ok_or_else(|| checkpoint::corrupt(&jpath, "bad sampler RNG state"))?;
        tr.mlp = mlp;
        tr.adam.t = file.adam_step;
        tr.cursors = file.cursors;
        tr.step = file.step;
        tr.epoch = file.epoch;
        tr.history = file.history;
        Ok(tr)
    }
}

/// Gather the rows of `idx`, run the forward pass, accumulate the masked
/// squared error into `shard.sse` and (if `backward`) the gradient into
/// `shard.grad`, with `dL/dy = 2 · mask · (y − t) · inv_count`.
#[allow(clippy::too_many_arguments)]
fn run_shard(
    shard: &mut Shard,
    mlp: &Mlp,
    sets: &[SampleSet],
    idx: &[(u32, u32)],
    d: usize,
    h: usize,
    inv_count: f32,
    backward: bool,
) {
    let rows = idx.len();
    let o = h * ACTION_DIM;
    shard.sse = 0.0;
    if rows == 0 {
        if backward {
            shard.grad.fill(0.0);
        }
        return;
    }
    shard.x.resize(rows * d, 0.0);
    shard.t.resize(rows * o, 0.0);
    shard.m.resize(rows * h, 0.0);
    shard.dy.resize(rows * o, 0.0);
    for (r, &(s, i)) in idx.iter().enumerate() {
        let set = &sets[s as usize];
        let i = i as usize;
        shard.x[r * d..(r + 1) * d].copy_from_slice(&set.obs[i * d..(i + 1) * d]);
        shard.t[r * o..(r + 1) * o].copy_from_slice(&set.act[i * o..(i + 1) * o]);
        shard.m[r * h..(r + 1) * h].copy_from_slice(&set.mask[i * h..(i + 1) * h]);
    }
    let y = mlp.forward(&shard.x, rows, &mut shard.ws);
    let mut sse = 0.0f64;
    for (((yr, tr), mr), dr) in y
        .chunks_exact(ACTION_DIM)
        .zip(shard.t.chunks_exact(ACTION_DIM))
        .zip(shard.m.iter())
        .zip(shard.dy.chunks_exact_mut(ACTION_DIM))
    {
        let mut s = 0.0f32;
        for j in 0..ACTION_DIM {
            let e = (yr[j] - tr[j]) * mr;
            s += e * e;
            dr[j] = 2.0 * e * inv_count;
        }
        sse += s as f64;
    }
    shard.sse = sse;
    if backward {
        mlp.backward(&shard.x, rows, &shard.dy, &mut shard.ws, &mut shard.grad);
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
