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
use crate::features::FeatureSpec;
use crate::mlp::{Mlp, TensorInfo, Workspace};
use crate::norm::Normalizer;
use crate::optim::{sum_squares, AdamState, CHUNK};
use crate::policy::{MlpPolicy, PolicyMeta, SourceInfo, TrainingInfo};
use crate::{Error, Result};

use build::shuffle;
pub use config::{ModelConfig, TrainConfig};
use resume::SourceFingerprint;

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

/// Trains an [`MlpPolicy`] from one or more [`Source`](crate::Source)s (see the module docs).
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

impl Trainer {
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
