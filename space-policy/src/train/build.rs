//! Preparing a fresh [`Trainer`]: check the sources, split them by episode,
//! apportion the batch, fit and apply the normalisers, initialise the network,
//! the optimiser and the sampler.
//!
//! [`Trainer::new`] runs these steps in a fixed order; the RNG streams each
//! step draws from are independent, so the order only matters for which
//! error is reported first.

use std::collections::HashSet;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::{History, Shard, SourceFingerprint, TrainConfig, Trainer};
use crate::checkpoint;
use crate::data::{fit_normalizers, SampleSet, Source, ACTION_DIM};
use crate::exec::Exec;
use crate::features::{FeatureSpec, InputLayout};
use crate::mlp::{Mlp, MlpConfig};
use crate::norm::Normalizer;
use crate::optim::AdamState;
use crate::policy::SourceInfo;
use crate::{Error, Result};
use space_core::{ActionTarget, RotationConvention};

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

pub(super) fn shuffle(rng: &mut ChaCha8Rng, v: &mut [u32]) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// Each source's train and validation sets, with what is known about them.
struct Split {
    train: Vec<SampleSet>,
    val: Vec<SampleSet>,
    infos: Vec<SourceInfo>,
}

/// The fitted input layout and normalisers and the fingerprint of the
/// normalised data.
struct Normalised {
    layout: InputLayout,
    obs_norm: Normalizer,
    act_norm: Normalizer,
    fingerprint: Vec<SourceFingerprint>,
}

/// The shuffled sample order per source and the epoch length.
struct Sampler {
    rng: ChaCha8Rng,
    perms: Vec<Vec<u32>>,
    steps_per_epoch: usize,
}

impl Trainer {
    /// Prepare training: validate, split each source's episodes into train
    /// and validation, build the chunk samples, fit and apply the
    /// normalisers, initialise the network and the optimiser.
    pub fn new(config: TrainConfig, sources: Vec<Source>) -> Result<Self> {
        let (spec, conv) = check_sources(&config, &sources)?;
        let Split {
            mut train,
            mut val,
            mut infos,
        } = split_sources(&config, &sources, &spec, conv)?;
        let batch_counts = apportion_batch(&config, &sources, &mut infos)?;
        let Normalised {
            layout,
            obs_norm,
            act_norm,
            fingerprint,
        } = normalise(&config, &sources, &spec, &mut train, &mut val)?;
        let target = config.policy_target.unwrap_or(
            if sources.iter().any(|s| s.target == ActionTarget::Command) {
                ActionTarget::Command
            } else {
                ActionTarget::StateDelta
            },
        );
        let mask_at_inference = config
            .mask_proprio_at_inference
            .unwrap_or(sources.iter().all(|s| s.proprio_mask));
        let shift_columns = layout
            .names(&spec)
            .iter()
            .zip(&obs_norm.std)
            .enumerate()
            .filter_map(|(c, (name, &std))| {
                crate::features::planar_axis(name).map(|axis| (c, axis, 1.0 / std))
            })
            .collect();
        let mlp = build_network(&config, layout.dim())?;
        let tensors = mlp.tensors().to_vec();
        let adam = AdamState::new(mlp.num_params());
        let Sampler {
            rng,
            perms,
            steps_per_epoch,
        } = build_sampler(&config, &train);
        let exec = build_exec(&config)?;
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
            layout,
            shift_columns,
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
            exec,
            step: 0,
            epoch: 0,
            steps_per_epoch,
            fingerprint,
        })
    }

    /// Runs the [`TrainConfig::threads`] shards of every batch as tasks of
    /// the rayon pool the caller runs in (the global pool outside any),
    /// instead of a pool of the trainer's own, so several trainers started
    /// inside one pool share its threads. The result is the same bits:
    /// the shard count, not the cores that run the shards, fixes the
    /// arithmetic.
    ///
    /// ```
    /// # use space_policy::{toy, Source, TrainConfig, Trainer};
    /// let eps = toy::reach_episodes(&toy::ToyConfig::default());
    /// let config = TrainConfig { epochs: 1, threads: 2, ..TrainConfig::default() };
    /// let pool = rayon::ThreadPoolBuilder::new().num_threads(1).build().unwrap();
    /// let mut trainer = Trainer::new(config, vec![Source::new("arm", eps)])?
    ///     .on_caller_pool();
    /// pool.install(|| trainer.train())?;
    /// # Ok::<(), space_policy::Error>(())
    /// ```
    #[must_use]
    pub fn on_caller_pool(mut self) -> Self {
        if self.config.threads > 1 {
            self.exec = Exec::Caller;
        }
        self
    }
}

/// Validate the configuration and the sources (names unique, weights finite
/// and >= 0, some episode with steps), and find the observation layout and
/// the rotation convention to train in.
fn check_sources(
    config: &TrainConfig,
    sources: &[Source],
) -> Result<(FeatureSpec, RotationConvention)> {
    config.validate()?;
    if sources.is_empty() {
        return Err(Error::invalid(
            "sources",
            "[]",
            "at least one training source is needed",
        ));
    }
    let mut names = HashSet::new();
    for s in sources {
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
            for s in sources {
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
    Ok((spec, conv))
}

/// Split each source by episode (ChaCha8 stream 1) into train and
/// validation, and build their chunk samples.
fn split_sources(
    config: &TrainConfig,
    sources: &[Source],
    spec: &FeatureSpec,
    conv: RotationConvention,
) -> Result<Split> {
    let mut split_rng = ChaCha8Rng::seed_from_u64(config.seed);
    split_rng.set_stream(1);
    let h = config.horizon;
    let mut train = Vec::new();
    let mut val = Vec::new();
    let mut infos = Vec::new();
    for s in sources {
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
        let tr = SampleSet::build(s, &tr_eps, spec, h, conv)?;
        let va = SampleSet::build(s, &va_eps, spec, h, conv)?;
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
                let mut t: Vec<String> = s.episodes.iter().map(|e| e.meta.task.clone()).collect();
                t.sort();
                t.dedup();
                t
            },
        });
        train.push(tr);
        val.push(va);
    }
    Ok(Split { train, val, infos })
}

/// Normalise the source weights and apportion the batch between the sources
/// (recorded in `infos`).
fn apportion_batch(
    config: &TrainConfig,
    sources: &[Source],
    infos: &mut [SourceInfo],
) -> Result<Vec<usize>> {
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
    Ok(batch_counts)
}

/// Fit the input layout and the normalisers on the training sets, keep the
/// network inputs of every set and normalise it in place, and fingerprint
/// the normalised data.
fn normalise(
    config: &TrainConfig,
    sources: &[Source],
    spec: &FeatureSpec,
    train: &mut [SampleSet],
    val: &mut [SampleSet],
) -> Result<Normalised> {
    let h = config.horizon;
    let masked: Vec<bool> = sources.iter().map(|s| s.proprio_mask).collect();
    let pairs: Vec<(&SampleSet, bool)> = train.iter().zip(masked.iter().copied()).collect();
    let g = config.gripper_head;
    let (layout, obs_norm, act_norm) = fit_normalizers(
        &pairs,
        spec,
        h,
        config.obs_std_floor,
        config.action_std_floor,
        g,
        config.action_scale,
    )?;
    let mut fingerprint = Vec::new();
    for (i, s) in sources.iter().enumerate() {
        train[i].normalize(&layout, &obs_norm, &act_norm, masked[i], g);
        val[i].normalize(&layout, &obs_norm, &act_norm, masked[i], g);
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
    Ok(Normalised {
        layout,
        obs_norm,
        act_norm,
        fingerprint,
    })
}

/// Initialise the network of `d` inputs (ChaCha8 stream 0 of the seed).
fn build_network(config: &TrainConfig, d: usize) -> Result<Mlp> {
    let h = config.horizon;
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
    Ok(mlp)
}

/// Shuffle each source's training samples (ChaCha8 stream 2) and work out
/// the epoch length.
fn build_sampler(config: &TrainConfig, train: &[SampleSet]) -> Sampler {
    let mut rng = ChaCha8Rng::seed_from_u64(config.seed);
    rng.set_stream(2);
    let mut perms = Vec::new();
    for t in train {
        let mut p: Vec<u32> = (0..t.n as u32).collect();
        shuffle(&mut rng, &mut p);
        perms.push(p);
    }
    let n_train: usize = train.iter().map(|t| t.n).sum();
    let steps_per_epoch = config
        .steps_per_epoch
        .unwrap_or_else(|| n_train.div_ceil(config.batch_size));
    Sampler {
        rng,
        perms,
        steps_per_epoch,
    }
}

/// The trainer's own worker pool, when more than one thread is asked for.
fn build_exec(config: &TrainConfig) -> Result<Exec> {
    if config.threads <= 1 {
        return Ok(Exec::Serial);
    }
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(config.threads)
        .build()
        .map_err(|e| Error::invalid("threads", config.threads, format!("thread pool: {e}")))?;
    Ok(Exec::Own(std::sync::Arc::new(pool)))
}
