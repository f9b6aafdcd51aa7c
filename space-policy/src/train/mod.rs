//! The trainer: split, normalise, balanced co-training batches, masked MSE
//! on the motion channels and binary cross-entropy on the gripper logit
//! (or MSE on a regressed gripper, [`GripperHead`]),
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

//!
//! The code is split by step: `config` holds the settings and their
//! ranges, `build` prepares a fresh trainer ([`Trainer::new`]), `resume`
//! writes and reads resumable checkpoints, and this file holds the trainer
//! itself and its optimiser step.

mod build;
mod config;
mod resume;

use std::time::Instant;

use serde::{Deserialize, Serialize};

use rand_chacha::ChaCha8Rng;
use space_core::{ActionTarget, RotationConvention};

use crate::data::{SampleSet, ACTION_DIM};
use crate::exec::Exec;
use crate::features::{FeatureSpec, InputLayout};
use crate::mlp::{Dropout, Mlp, TensorInfo, Workspace};
use crate::norm::Normalizer;
use crate::optim::{chunk_sum, sum_squares, AdamState, CHUNK};
use crate::policy::{sigmoid, GripperHead, MlpPolicy, PolicyMeta, SourceInfo, TrainingInfo};
use crate::{Error, Result};

use build::shuffle;
pub use config::{ActionScale, ModelConfig, TrainConfig};
use resume::SourceFingerprint;

/// What one optimiser step did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StepStats {
    /// Mean masked loss of the batch per action channel, before the update:
    /// squared error in normalised units on the motion channels, binary
    /// cross-entropy (nats) on a classifier gripper.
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
    /// Mean batch loss over the epoch (as [`StepStats::loss`]).
    pub train_loss: f64,
    /// Mean gradient norm before clipping.
    pub grad_norm: f64,
    /// Loss over every validation sample (as [`StepStats::loss`]), `None` without validation data.
    pub val_loss: Option<f64>,
    /// Validation loss per source (in [`History::sources`] order).
    pub val_loss_per_source: Vec<Option<f64>>,
    /// Wall time of the epoch, s (not deterministic; ignored by equality of weights).
    pub seconds: f64,
    /// Closed-loop success of the weights at the end of this epoch, where
    /// the caller measured it ([`Trainer::set_val_success`]; `space train
    /// --val-every` rolls out on validation layouts); `None` elsewhere and
    /// in histories written before the field existed.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub val_success: Option<ValSuccess>,
}

/// A closed-loop success rate measured by rollouts of one epoch's weights
/// (the trainer runs no rollouts: the caller measures it and records it with
/// [`Trainer::set_val_success`]). `space train` fills it from
/// `space_sim`'s `SuccessRate` (Wilson 95 % interval).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct ValSuccess {
    /// Successful rollouts.
    pub successes: usize,
    /// Rollouts.
    pub trials: usize,
    /// `successes / trials`.
    pub rate: f64,
    /// Lower end of the 95 % interval of the rate.
    pub ci_low: f64,
    /// Upper end of the 95 % interval of the rate.
    pub ci_high: f64,
    /// Wall time of the rollouts, s (not deterministic).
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

/// Trains an [`MlpPolicy`] from one or more [`Source`](crate::Source)s (see the module docs).
pub struct Trainer {
    config: TrainConfig,
    spec: FeatureSpec,
    layout: InputLayout,
    /// The network-input columns [`TrainConfig::shift_augment`] moves: (column,
    /// axis 0 = x / 1 = y, 1 / the column's normaliser std in 1/m).
    shift_columns: Vec<(usize, usize, f32)>,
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
    exec: Exec,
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

impl Trainer {
    /// The configuration.
    pub fn config(&self) -> &TrainConfig {
        &self.config
    }

    /// The observation layout of the data (and of the trained policy).
    pub fn feature_spec(&self) -> &FeatureSpec {
        &self.spec
    }

    /// Which features enter the network (fitted on the training split).
    pub fn input_layout(&self) -> &InputLayout {
        &self.layout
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

    /// The observation normaliser (one entry per network input) and the
    /// action normaliser fitted on the training split.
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
        Exec::enter(self.exec.own_pool(), self, Self::step_in_place)
    }

    /// [`Trainer::train_step`], on whichever thread calls it.
    fn step_in_place(&mut self) -> Result<StepStats> {
        let lr = self.config.optimizer.lr_at(self.step, self.total_steps());
        self.draw_batch();
        let h = self.config.horizon;
        let d = self.layout.dim();
        let head = self.config.gripper_head;
        let valid: u64 = self
            .batch
            .iter()
            .map(|&(s, i)| self.train[s as usize].valid[i as usize] as u64)
            .sum();
        let count = (valid.max(1) * ACTION_DIM as u64) as f64;
        let inv_count = (1.0 / count) as f32;
        let t = self.shards.len();
        let b = self.batch.len();
        let masked_sources: Vec<bool> = self.infos.iter().map(|i| i.proprio_mask).collect();
        {
            let mlp = &self.mlp;
            let sets = &self.train;
            let batch = &self.batch;
            let augment = self.config.obs_noise > 0.0 || self.config.shift_augment > 0.0;
            let noise = augment.then(|| InputNoise {
                std: self.config.obs_noise as f32,
                shift: self.config.shift_augment as f32,
                shift_columns: &self.shift_columns,
                seed: self.config.seed,
                step: self.step,
                masked_sources: &masked_sources,
                masked_columns: &self.layout.masked,
            });
            // one dropout key per optimiser step, on a stream of its own
            let dropout = (self.config.dropout > 0.0).then(|| {
                let key = step_key(self.config.seed, self.step) ^ DROPOUT_SALT;
                (self.config.dropout as f32, key)
            });
            let job = |(k, shard): (usize, &mut Shard)| {
                let lo = k * b / t;
                let hi = (k + 1) * b / t;
                let rows = &batch[lo..hi];
                let noise = noise.as_ref().map(|n| (n, lo));
                let dropout = dropout.map(|(p, key)| Dropout {
                    p,
                    key,
                    first_row: lo,
                });
                run_shard(
                    shard,
                    mlp,
                    sets,
                    rows,
                    (d, h, head),
                    inv_count,
                    Pass::Train { noise, dropout },
                );
            };
            let shards = &mut self.shards;
            self.exec.run(|par| {
                use rayon::prelude::*;
                if par {
                    shards.par_iter_mut().enumerate().for_each(job)
                } else {
                    shards.iter_mut().enumerate().for_each(job)
                }
            });
        }
        let sse: f64 = self.shards.iter().map(|s| s.sse).sum();
        let loss = sse / count;
        if !loss.is_finite() {
            return Err(Error::NonFinite {
                what: "loss",
                step: self.step,
            });
        }
        // Sum the shard gradients into shard 0, in shard order, and take
        // the squared norm of each summed chunk in the same pass (the chunk
        // partials are added in order, as `sum_squares` does).
        let (first, rest) = self.shards.split_at_mut(1);
        let grad = &mut first[0].grad;
        let grad_norm = if rest.is_empty() {
            sum_squares(grad, &self.exec)
        } else {
            let add = |(c, g): (usize, &mut [f32])| {
                let lo = c * CHUNK;
                let len = g.len();
                for r in rest.iter() {
                    for (a, o) in g.iter_mut().zip(&r.grad[lo..lo + len]) {
                        *a += o;
                    }
                }
                chunk_sum(g)
            };
            let partial: Vec<f64> = self.exec.run(|par| {
                use rayon::prelude::*;
                if par {
                    grad.par_chunks_mut(CHUNK).enumerate().map(add).collect()
                } else {
                    grad.chunks_mut(CHUNK).enumerate().map(add).collect()
                }
            });
            partial.iter().sum::<f64>()
        }
        .sqrt();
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
            &self.exec,
        );
        self.step += 1;
        Ok(StepStats {
            loss,
            grad_norm,
            lr,
        })
    }

    /// Mean masked loss (as [`StepStats::loss`]) over every validation sample: overall and per source
    /// (`None` where there is no validation sample).
    pub fn validation_loss(&mut self) -> (Option<f64>, Vec<Option<f64>>) {
        let (sse, cnt, per) = self.evaluate(false);
        (if cnt > 0.0 { Some(sse / cnt) } else { None }, per)
    }

    /// Mean masked loss (as [`StepStats::loss`]) over every training sample (no update).
    pub fn training_set_loss(&mut self) -> f64 {
        let (sse, cnt, _) = self.evaluate(true);
        sse / cnt.max(1.0)
    }

    fn evaluate(&mut self, training_set: bool) -> (f64, f64, Vec<Option<f64>>) {
        const ROWS: usize = 512;
        let h = self.config.horizon;
        let d = self.layout.dim();
        let head = self.config.gripper_head;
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
                run_shard(shard, &self.mlp, sets, &idx, (d, h, head), 1.0, Pass::Eval);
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

    /// The share of the motion target's variance that the network leaves
    /// unexplained on the held-out (validation) episodes: `1 − R²` with the
    /// six motion channels pooled in physical units (mm and mrad; every real
    /// chunk step counts), i.e. Σ (prediction − target)² / Σ (target −
    /// channel mean)². Independent of [`ActionScale`], so policies trained
    /// with different targets or scales compare on one footing. `None`
    /// without validation data.
    pub fn validation_unexplained_variance(&mut self) -> Option<f64> {
        const ROWS: usize = 512;
        const MOTION: usize = ACTION_DIM - 1;
        let h = self.config.horizon;
        let d = self.layout.dim();
        let o = h * ACTION_DIM;
        let std = &self.act_norm.std;
        // First pass: channel means of the targets (normalised units).
        let (mut sum, mut cnt) = ([0.0f64; MOTION], 0.0f64);
        for set in &self.val {
            for (chunk, m) in set.act.chunks_exact(o).zip(set.mask.chunks_exact(h)) {
                for (a, &mk) in chunk.chunks_exact(ACTION_DIM).zip(m) {
                    if mk > 0.0 {
                        for j in 0..MOTION {
                            sum[j] += a[j] as f64;
                        }
                        cnt += 1.0;
                    }
                }
            }
        }
        if cnt == 0.0 {
            return None;
        }
        let mean = sum.map(|v| v / cnt);
        let (mut sse, mut sst) = (0.0f64, 0.0f64);
        let shard = &mut self.shards[0];
        for set in &self.val {
            let mut start = 0;
            while start < set.n {
                let end = (start + ROWS).min(set.n);
                let y = self
                    .mlp
                    .forward(&set.obs[start * d..end * d], end - start, &mut shard.ws);
                for (r, i) in (start..end).enumerate() {
                    let t = &set.act[i * o..(i + 1) * o];
                    let p = &y[r * o..(r + 1) * o];
                    for k in 0..h {
                        if set.mask[i * h + k] == 0.0 {
                            continue;
                        }
                        for j in 0..MOTION {
                            let s = std[j] as f64 * 1e3;
                            let tj = t[k * ACTION_DIM + j] as f64;
                            sse += ((p[k * ACTION_DIM + j] as f64 - tj) * s).powi(2);
                            sst += ((tj - mean[j]) * s).powi(2);
                        }
                    }
                }
                start = end;
            }
        }
        (sst > 0.0).then(|| sse / sst)
    }

    /// Run one epoch ([`Trainer::steps_per_epoch`] steps), then validate;
    /// appends to and returns the record.
    pub fn train_epoch(&mut self) -> Result<EpochRecord> {
        Exec::enter(self.exec.own_pool(), self, Self::epoch_in_place)
    }

    /// [`Trainer::train_epoch`], on whichever thread calls it.
    fn epoch_in_place(&mut self) -> Result<EpochRecord> {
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
            val_success: None,
        };
        self.epoch += 1;
        self.history.epochs.push(rec.clone());
        Ok(rec)
    }

    /// Record the closed-loop success of the current weights on the last
    /// epoch's record (it is saved with the history in the next
    /// checkpoint). Fails before the first epoch, or for a success count
    /// above its trials.
    pub fn set_val_success(&mut self, success: ValSuccess) -> Result<()> {
        if success.successes > success.trials || !success.rate.is_finite() {
            return Err(Error::invalid(
                "val_success",
                format!("{}/{}", success.successes, success.trials),
                "needs successes <= trials and a finite rate",
            ));
        }
        let Some(last) = self.history.epochs.last_mut() else {
            return Err(Error::invalid(
                "val_success",
                format!("{}/{}", success.successes, success.trials),
                "no epoch has been trained yet",
            ));
        };
        last.val_success = Some(success);
        Ok(())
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
            input: Some(self.layout.clone()),
            obs_normalizer: self.obs_norm.clone(),
            action_normalizer: self.act_norm.clone(),
            gripper_head: self.config.gripper_head,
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
}

/// The binary cross-entropy of logit `z` against label `t` (0 or 1) and its
/// derivative in `z`: `softplus(z) − t z` (= `−t ln σ(z) − (1 − t) ln(1 − σ(z))`),
/// written `max(z, 0) − t z + ln(1 + e^(−|z|))` so that no exponential
/// overflows, and `σ(z) − t`.
#[inline]
pub(crate) fn bce_with_logit(z: f32, t: f32) -> (f32, f32) {
    let loss = z.max(0.0) - t * z + (-z.abs()).exp().ln_1p();
    (loss, sigmoid(z) - t)
}

/// Gaussian noise added to the network inputs of a training batch
/// ([`TrainConfig::obs_noise`]): the draw of batch row `r` at optimiser step
/// `step` depends on (seed, step, r) only, so the result does not depend on
/// how the batch is split across threads.
struct InputNoise<'a> {
    std: f32,
    /// [`TrainConfig::shift_augment`], m (0: none), drawn per row on a
    /// stream of its own, so the Gaussian noise is the same bits with or
    /// without it.
    shift: f32,
    /// The columns the shift moves (see [`Trainer`]'s `shift_columns`).
    shift_columns: &'a [(usize, usize, f32)],
    seed: u64,
    step: u64,
    /// Per source: whether it is proprio-masked (its masked inputs stay zero).
    masked_sources: &'a [bool],
    /// The network-input columns proprio masking zeroes.
    masked_columns: &'a [usize],
}

impl InputNoise<'_> {
    /// Perturb `x` (`idx.len()` rows of width `d`), whose first row is row
    /// `first_row` of the batch.
    fn apply(&self, x: &mut [f32], d: usize, idx: &[(u32, u32)], first_row: usize) {
        use rand::{Rng, SeedableRng};
        for (r, (row, &(s, _))) in x.chunks_exact_mut(d).zip(idx).enumerate() {
            let key = step_key(self.seed, self.step).wrapping_add((first_row + r) as u64);
            if self.shift > 0.0 {
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(key ^ SHIFT_SALT);
                let offset: [f32; 2] =
                    std::array::from_fn(|_| rng.random_range(-self.shift..=self.shift));
                for &(c, axis, inv_std) in self.shift_columns {
                    row[c] += offset[axis] * inv_std;
                }
            }
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(key ^ NOISE_SALT);
            let masked = self
                .masked_sources
                .get(s as usize)
                .copied()
                .unwrap_or(false);
            let mut k = if self.std > 0.0 { 0 } else { d };
            while k < d {
                // Box–Muller: two standard normals per pair of uniforms.
                let u1: f32 = rng.random::<f32>().max(f32::MIN_POSITIVE);
                let u2: f32 = rng.random::<f32>();
                let rad = (-2.0 * u1.ln()).sqrt() * self.std;
                let (sn, cs) = (std::f32::consts::TAU * u2).sin_cos();
                row[k] += rad * cs;
                if k + 1 < d {
                    row[k + 1] += rad * sn;
                }
                k += 2;
            }
            if masked {
                for &c in self.masked_columns {
                    row[c] = 0.0;
                }
            }
        }
    }
}

/// The key of optimiser step `step` of a training seeded `seed`, from which
/// the step's input noise (per batch row) and dropout masks are drawn.
fn step_key(seed: u64, step: u64) -> u64 {
    seed.wrapping_mul(0x9E37_79B9_7F4A_7C15)
        .wrapping_add(step.wrapping_mul(0xD1B5_4A32_D192_ED03))
}

/// Salt of the input-noise streams (apart from the other seeded streams).
const NOISE_SALT: u64 = 0x6E6F_6973_655F_7631;
/// Salt of the planar-shift streams.
const SHIFT_SALT: u64 = 0x7368_6966_745F_7631;
/// Salt of the dropout masks.
const DROPOUT_SALT: u64 = 0x6472_6F70_5F76_3031;

/// What [`run_shard`] does besides the loss.
#[derive(Clone, Copy)]
enum Pass<'a> {
    /// Loss only, on the inputs as they are (validation).
    Eval,
    /// Loss and gradient, with the batch's input noise (and the batch row
    /// of this shard's first row) and dropout.
    Train {
        noise: Option<(&'a InputNoise<'a>, usize)>,
        dropout: Option<Dropout>,
    },
}

/// Gather the rows of `idx`, run the forward pass, accumulate the masked
/// loss into `shard.sse` and (if `backward`) the gradient into `shard.grad`:
/// on each motion channel the squared error, `dL/dy = 2 · mask · (y − t) ·
/// inv_count`; on a classifier gripper channel the binary cross-entropy of
/// the logit, `dL/dy = mask · (σ(y) − t) · inv_count` (a regressed gripper
/// is a motion-like channel). `dims` = (input width, horizon, gripper head).
fn run_shard(
    shard: &mut Shard,
    mlp: &Mlp,
    sets: &[SampleSet],
    idx: &[(u32, u32)],
    dims: (usize, usize, GripperHead),
    inv_count: f32,
    pass: Pass<'_>,
) {
    let (backward, noise, dropout) = match pass {
        Pass::Eval => (false, None, None),
        Pass::Train { noise, dropout } => (true, noise, dropout),
    };
    let (d, h, head) = dims;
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
    if let Some((n, first_row)) = noise {
        n.apply(&mut shard.x[..rows * d], d, idx, first_row);
    }
    let y = mlp.forward_train(&shard.x, rows, &mut shard.ws, dropout);
    let classifier = head == GripperHead::Classifier;
    let motion = if classifier {
        ACTION_DIM - 1
    } else {
        ACTION_DIM
    };
    let mut sse = 0.0f64;
    for (((yr, tr), mr), dr) in y
        .chunks_exact(ACTION_DIM)
        .zip(shard.t.chunks_exact(ACTION_DIM))
        .zip(shard.m.iter())
        .zip(shard.dy.chunks_exact_mut(ACTION_DIM))
    {
        let mut s = 0.0f32;
        for j in 0..motion {
            let e = (yr[j] - tr[j]) * mr;
            s += e * e;
            dr[j] = 2.0 * e * inv_count;
        }
        if classifier {
            let g = ACTION_DIM - 1;
            let (l, dl) = bce_with_logit(yr[g], tr[g]);
            s += mr * l;
            dr[g] = mr * dl * inv_count;
        }
        sse += s as f64;
    }
    shard.sse = sse;
    if backward {
        mlp.backward(&shard.x, rows, &shard.dy, &mut shard.ws, &mut shard.grad);
    }
}

#[cfg(test)]
mod tests;
