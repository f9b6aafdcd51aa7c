//! `space train`: behaviour cloning from MCAP datasets (Δp or command
//! targets, co-training several sources).

use crate::eval::ROLLOUTS;
use crate::flags;
use crate::output::spinner;
use crate::plot::SuccessPoint;
use crate::rundir::OutArgs;
use crate::selection::{Best, BestKeeper, ValidationInfo, Validator, SELECTION_RULE};
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use space_core::dataset::read_episodes;
use space_core::range::WORKER_THREADS;
use space_core::{ActionTarget, RangeSpec};
use space_policy::{Activation, ModelConfig, OptimizerConfig, Source, TrainConfig, Trainer};
use std::path::PathBuf;

/// Options of `space train`.
#[derive(Debug, Args, Serialize)]
pub struct TrainArgs {
    /// A training source: `PATH[:TARGET][:mask]` with PATH an MCAP file or a
    /// folder holding episodes.mcap, TARGET `delta` (default) or `command`,
    /// and `mask` to zero its absolute TCP pose (proprio masking). Repeat for
    /// co-training; sources are balanced per batch.
    #[arg(long = "source", default_value = "datasets-sample/fr3-pnp-box")]
    sources: Vec<String>,
    #[arg(long, default_value_t = TrainConfig::default().epochs,
          help = flags::help("Epochs", &TrainConfig::EPOCHS))]
    epochs: usize,
    #[arg(long, default_value_t = 0, help = format!(
        "Optimiser steps per epoch (0, the default, as `reproduce` trains: one pass over \
         the training samples; else range {}, a budget that does not grow with the dataset)",
        TrainConfig::STEPS_PER_EPOCH))]
    steps_per_epoch: usize,
    #[arg(long, default_value_t = TrainConfig::default().horizon,
          help = flags::help("Chunk length H: actions per network output (`space eval` runs the \
                              first 4 of each chunk, then re-plans)", &TrainConfig::HORIZON))]
    horizon: usize,
    #[arg(long, default_value_t = TrainConfig::default().val_fraction,
          help = flags::help("Share of each source's episodes held out for the validation loss and \
                              the held-out 1 − R² (at least one episode where the share is positive); \
                              0: train on every episode", &TrainConfig::VAL_FRACTION))]
    val_fraction: f64,
    #[arg(long, default_value_t = TrainConfig::default().batch_size,
          help = flags::help("Batch size", &TrainConfig::BATCH_SIZE))]
    batch: usize,
    /// Training seed (initialisation, shuffling, split).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Floor of the observation standard deviation used for normalisation
    /// (SI units of each feature).
    #[arg(long, default_value_t = TrainConfig::default().obs_std_floor)]
    obs_std_floor: f64,
    /// How the motion channels are scaled in the loss: `physical` (one
    /// scale in metres for the linear channels, the angular ones weighed at
    /// --lever-arm) or `per-channel` (z-scores, the trainer before 2026-12-17).
    #[arg(long, default_value = "physical")]
    action_scale: ActionScaleArg,
    #[arg(long, value_delimiter = ',', default_values_t = ModelConfig::default().hidden,
          help = flags::help(
              "Hidden layer widths, comma-separated (e.g. 512,512,512; at most 16 layers)",
              &TrainConfig::HIDDEN_WIDTH))]
    hidden: Vec<usize>,
    /// LayerNorm in every hidden layer.
    #[arg(long)]
    layer_norm: bool,
    /// The hidden layers' nonlinearity.
    #[arg(long, default_value = "relu")]
    activation: ActivationArg,
    /// AdamW's weight decay on the linear layers' weights (finite, >= 0).
    #[arg(long, default_value_t = OptimizerConfig::default().weight_decay)]
    weight_decay: f64,
    #[arg(long, default_value_t = OptimizerConfig::default().lr,
          help = flags::help("AdamW's peak learning rate, reached after the warm-up, then cosine-decayed to 1e-5", &LR))]
    lr: f64,
    #[arg(long, default_value_t = TrainConfig::default().obs_noise,
          help = flags::help("Std of the Gaussian noise added to the normalised network inputs of each training batch", &TrainConfig::OBS_NOISE))]
    obs_noise: f64,
    #[arg(long, default_value_t = TrainConfig::default().shift_augment,
          help = flags::help("Half-width, m, of a uniform planar offset added to every absolute horizontal \
                              position input of a training sample (the scene moved as a whole; relative \
                              poses unchanged); 0: off", &TrainConfig::SHIFT_AUGMENT))]
    shift_augment: f64,
    #[arg(long, default_value_t = TrainConfig::default().dropout,
          help = flags::help("Dropout probability after every hidden activation during training; 0: off",
                             &TrainConfig::DROPOUT))]
    dropout: f64,
    /// Lever arm of the physical action scale, m: a rotation error of θ rad
    /// weighs as θ × lever arm of displacement (range (0, 10] m).
    #[arg(long, default_value_t = DEFAULT_LEVER_ARM)]
    lever_arm: f64,
    #[arg(long, help = flags::help(
        "Shards each batch is cut into, one worker thread each: the count fixes the \
         arithmetic (the same weights on any number of cores); default: 2, as \
         `reproduce` trains (--batch if smaller); at most --batch",
        &WORKER_THREADS))]
    threads: Option<usize>,
    /// Save the checkpoint (with the optimiser and sampler state) every this
    /// many epochs, so a killed run resumes where it stopped (0 = only at the
    /// end; any count).
    #[arg(long, default_value_t = 10)]
    checkpoint_every: usize,
    #[arg(long, default_value_t = 0, help = flags::help(
        "Closed-loop model selection: every this many epochs, and after the last, roll the \
         weights out on the task's validation layouts (never an evaluation layout; robot, \
         unit, controller and rate from the first source's metadata, executor as `space eval` \
         chooses it), log the success rate beside the losses and keep the best checkpoint in \
         OUT/model-best (highest success; ties: lower validation loss, then the later epoch). \
         0 = off",
        &VAL_EVERY))]
    val_every: usize,
    #[arg(long, default_value_t = 10, help = flags::help(
        "Rollouts per validation (rollout i: validation layout i, seed i; on every core)",
        &ROLLOUTS))]
    val_rollouts: usize,
    /// Start from scratch even when OUT/model holds a resumable checkpoint
    /// of the same configuration.
    #[arg(long)]
    restart: bool,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The default of `--lever-arm`: [`space_policy::ActionScale::default`]'s.
const DEFAULT_LEVER_ARM: f64 = match space_policy::ActionScale::DEFAULT {
    space_policy::ActionScale::Physical { lever_arm } => lever_arm,
    space_policy::ActionScale::PerChannel => 1.0,
};

/// `--activation` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
enum ActivationArg {
    /// `max(x, 0)` (the default).
    Relu,
    /// GELU, tanh approximation (PyTorch's `GELU(approximate="tanh")`).
    Gelu,
    /// `tanh(x)`.
    Tanh,
}

/// `--action-scale` values.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum, Serialize)]
#[serde(rename_all = "kebab-case")]
enum ActionScaleArg {
    /// One scale for the linear channels, the angular ones weighed at the lever arm.
    Physical,
    /// Each channel standardised on its own.
    PerChannel,
}

/// The options after a `--source` path.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
enum SourceOption {
    /// Δp targets (the default).
    Delta,
    /// Command targets.
    Command,
    /// Proprio masking.
    Mask,
}

fn parse_source(spec: &str) -> Result<Source> {
    use clap::ValueEnum;
    let mut parts = spec.split(':');
    let path = parts.next().unwrap_or_default();
    let mut target = ActionTarget::StateDelta;
    let mut mask = false;
    for p in parts {
        let Ok(option) = SourceOption::from_str(p, false) else {
            let names: Vec<String> = SourceOption::value_variants()
                .iter()
                .filter_map(|v| v.to_possible_value().map(|p| p.get_name().to_string()))
                .collect();
            usage!(
                "--source {spec}: unknown option `{p}` (use {})",
                names.join(", ")
            );
        };
        match option {
            SourceOption::Delta => target = ActionTarget::StateDelta,
            SourceOption::Command => target = ActionTarget::Command,
            SourceOption::Mask => mask = true,
        }
    }
    let file = crate::record::dataset_path(std::path::Path::new(path));
    if !file.exists() {
        usage!(
            "--source {path}: no such dataset (record one with `space record`, or run from the repository root for datasets-sample/)"
        );
    }
    let episodes = read_episodes(&file)?;
    if episodes.is_empty() {
        usage!("--source {path}: the file holds no episodes");
    }
    Ok(Source::new(path, episodes)
        .with_target(target)
        .with_proprio_mask(mask))
}

/// `Some` when `dir` holds a trainer checkpoint written with `config`
/// (same data is checked by `Trainer::resume` itself).
fn resumable(dir: &std::path::Path, config: &TrainConfig, restart: bool) -> Option<()> {
    if restart {
        return None;
    }
    let text = std::fs::read_to_string(dir.join(space_policy::checkpoint::TRAINER_JSON)).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    (v.get("config")? == &serde_json::to_value(config).ok()?).then_some(())
}

/// Valid numbers of training seeds per model (`reproduce --seeds`).
pub(crate) const TRAINING_SEEDS: RangeSpec<usize> = RangeSpec::new(1, 100);

/// Valid validation periods, epochs (`train --val-every`; 0 = off).
pub(crate) const VAL_EVERY: RangeSpec<usize> = RangeSpec::new(0, 100_000);
/// `--lr`: at least the schedule's floor (`OptimizerConfig::min_lr`).
const LR: RangeSpec<f64> = RangeSpec::new(1e-5, 1.0);

/// The loss and validation curves, inside `--out`.
pub const CURVES_SVG: &str = "curves.svg";

/// The [`TrainConfig`] fields the flags set.
const TRAIN_FLAGS: &[(&str, &str)] = &[
    ("obs_std_floor", "--obs-std-floor"),
    ("batch_size", "--batch"),
    ("epochs", "--epochs"),
    ("threads", "--threads"),
    ("steps_per_epoch", "--steps-per-epoch"),
    ("action_scale.lever_arm", "--lever-arm"),
    ("obs_noise", "--obs-noise"),
    ("shift_augment", "--shift-augment"),
    ("dropout", "--dropout"),
    ("model.hidden", "--hidden"),
    ("model.hidden (layers)", "--hidden"),
    ("weight_decay", "--weight-decay"),
    ("lr", "--lr"),
    ("horizon", "--horizon"),
    ("val_fraction", "--val-fraction"),
];

/// The [`TrainConfig`] the flags give (not yet validated).
fn train_config(args: &TrainArgs) -> TrainConfig {
    TrainConfig {
        epochs: args.epochs,
        horizon: args.horizon,
        val_fraction: args.val_fraction,
        batch_size: args.batch,
        seed: args.seed,
        threads: args
            .threads
            .unwrap_or(crate::preset::Preset::TRAIN_SHARDS.min(args.batch.max(1))),
        obs_std_floor: args.obs_std_floor,
        steps_per_epoch: (args.steps_per_epoch > 0).then_some(args.steps_per_epoch),
        obs_noise: args.obs_noise,
        shift_augment: args.shift_augment,
        dropout: args.dropout,
        model: ModelConfig {
            hidden: args.hidden.clone(),
            layer_norm: args.layer_norm,
            activation: match args.activation {
                ActivationArg::Relu => Activation::Relu,
                ActivationArg::Gelu => Activation::Gelu,
                ActivationArg::Tanh => Activation::Tanh,
            },
        },
        optimizer: OptimizerConfig {
            weight_decay: args.weight_decay,
            lr: args.lr,
            ..OptimizerConfig::default()
        },
        action_scale: match args.action_scale {
            ActionScaleArg::Physical => space_policy::ActionScale::Physical {
                lever_arm: args.lever_arm,
            },
            ActionScaleArg::PerChannel => space_policy::ActionScale::PerChannel,
        },
        ..Default::default()
    }
}

/// Run `space train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    flags::check("--lr", &LR, args.lr)?;
    let config = train_config(args);
    config
        .validate()
        .map_err(|e| flags::usage(e, TRAIN_FLAGS))?;
    flags::check("--val-every", &VAL_EVERY, args.val_every)?;
    flags::check("--val-rollouts", &ROLLOUTS, args.val_rollouts)?;
    let sources = args
        .sources
        .iter()
        .map(|s| parse_source(s))
        .collect::<Result<Vec<_>>>()?;
    // Where validation rollouts run (parse_source refuses a source without episodes).
    let first_meta = sources
        .first()
        .and_then(|s| s.episodes.first())
        .map(|e| e.meta.clone());
    args.out
        .resolve("train", args, &["json", "restart", "checkpoint_every"])?;
    let model_dir = args.out.dir()?.join("model");
    let (mut trainer, resumed) = match resumable(&model_dir, &config, args.restart) {
        Some(()) => match Trainer::resume(&model_dir, sources.clone()) {
            Ok(t) => {
                eprintln!(
                    "resuming from the checkpoint in {} (epoch {} of {}); --restart starts over",
                    model_dir.display(),
                    t.epoch(),
                    args.epochs
                );
                (t, true)
            }
            Err(e) => {
                eprintln!(
                    "the checkpoint in {} cannot be resumed ({}); training from scratch",
                    model_dir.display(),
                    space_core::ErrorChain(&e)
                );
                (Trainer::new(config, sources)?, false)
            }
        },
        None => (Trainer::new(config, sources)?, false),
    };
    let mut validator = match (args.val_every, &first_meta) {
        (0, _) | (_, None) => None,
        (every, Some(meta)) => Some(Validator::new(
            meta,
            trainer.policy(),
            every,
            args.val_rollouts,
        )?),
    };
    let mut keeper = if resumed {
        BestKeeper::resumed(args.out.dir()?, &trainer)?
    } else {
        BestKeeper::fresh(args.out.dir()?)?
    };
    let pb = spinner(args.epochs as u64, "training");
    pb.set_position(trainer.epoch() as u64);
    let every = args.checkpoint_every;
    let save = |trainer: &Trainer| {
        trainer
            .save_checkpoint(&model_dir)
            .context("cannot save the checkpoint")
    };
    let mut saved_at = None;
    while trainer.epoch() < args.epochs {
        let rec = trainer.train_epoch()?;
        let done = trainer.epoch();
        pb.set_position(done as u64);
        pb.set_message(format!(
            "training (loss {:.4}, val {})",
            rec.train_loss,
            rec.val_loss
                .map(|v| format!("{v:.4}"))
                .unwrap_or_else(|| "-".into())
        ));
        match &mut validator {
            Some(v) if done % args.val_every == 0 || done == args.epochs => {
                pb.set_message(format!("validating ({} rollouts)", args.val_rollouts));
                let score = v.run(trainer.policy())?;
                trainer.set_val_success(score)?;
                // The checkpoint first: its history then names the best epoch.
                save(&trainer)?;
                saved_at = Some(done);
                let is_best = keeper.offer(&trainer)?;
                pb.suspend(|| {
                    eprintln!(
                        "epoch {done}: validation success {}/{} ({:.0} %, 95 % CI {:.0}–{:.0} %), validation loss {}{}",
                        score.successes,
                        score.trials,
                        100.0 * score.rate,
                        100.0 * score.ci_low,
                        100.0 * score.ci_high,
                        rec.val_loss
                            .map(|v| format!("{v:.4}"))
                            .unwrap_or_else(|| "-".into()),
                        if is_best { ", the best so far" } else { "" }
                    )
                });
            }
            _ => {
                if every > 0 && done % every == 0 && done < args.epochs {
                    save(&trainer)?;
                    saved_at = Some(done);
                }
            }
        }
    }
    let history = trainer.history().clone();
    let unexplained = trainer.validation_unexplained_variance();
    pb.finish_and_clear();
    if saved_at != Some(trainer.epoch()) {
        save(&trainer)?;
    }
    let plot = args.out.dir()?.join(CURVES_SVG);
    write_curves(&plot, &history)?;
    let best = keeper.best().cloned();
    #[derive(Serialize)]
    struct Results<'a> {
        args: &'a TrainArgs,
        config: &'a TrainConfig,
        model: PathBuf,
        /// The best validated checkpoint (`None` without validation).
        model_best: Option<PathBuf>,
        best: Option<Best>,
        selection_rule: &'static str,
        validation: Option<&'a ValidationInfo>,
        plot: &'static str,
        /// 1 − R² of the motion target on the validation episodes (six
        /// channels pooled in mm and mrad), at the last epoch.
        val_unexplained_variance: Option<f64>,
        history: &'a space_policy::History,
    }
    let json = serde_json::to_string_pretty(&Results {
        args,
        config: trainer.config(),
        model: model_dir.clone(),
        model_best: best.as_ref().map(|_| keeper.dir().to_path_buf()),
        best: best.clone(),
        selection_rule: SELECTION_RULE,
        validation: validator.as_ref().map(Validator::info),
        plot: CURVES_SVG,
        val_unexplained_variance: unexplained,
        history: &history,
    })?;
    let path = args.out.dir()?.join("results.json");
    space_core::util::write_atomic(&path, json.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    if args.json {
        println!("{json}");
    } else if let Some(last) = history.epochs.last() {
        println!(
            "Trained {} epochs: train loss {:.5}, validation loss {}, validation 1 − R² {}. Checkpoint in {}",
            history.epochs.len(),
            last.train_loss,
            last.val_loss
                .map(|v| format!("{v:.5}"))
                .unwrap_or_else(|| "n/a".into()),
            unexplained
                .map(|v| format!("{v:.4}"))
                .unwrap_or_else(|| "n/a".into()),
            model_dir.display()
        );
        if let Some(b) = &best {
            println!(
                "Best validated checkpoint: after {} epochs, success {}/{}, in {}",
                b.epochs_trained,
                b.val_success.successes,
                b.val_success.trials,
                keeper.dir().display()
            );
        }
        println!("Curves in {}", plot.display());
    }
    Ok(())
}

/// The training and validation loss per epoch and, where measured, the
/// validation success, as an SVG.
fn write_curves(path: &std::path::Path, history: &space_policy::History) -> Result<()> {
    let x = |e: &space_policy::EpochRecord| (e.epoch + 1) as f64;
    let train: Vec<(f64, f64)> = history
        .epochs
        .iter()
        .map(|e| (x(e), e.train_loss))
        .collect();
    let val: Vec<(f64, f64)> = history
        .epochs
        .iter()
        .filter_map(|e| Some((x(e), e.val_loss?)))
        .collect();
    let success: Vec<SuccessPoint> = history
        .epochs
        .iter()
        .filter_map(|e| {
            let s = e.val_success?;
            Some(SuccessPoint {
                epochs: x(e),
                rate: s.rate,
                interval: (s.ci_low, s.ci_high),
            })
        })
        .collect();
    crate::plot::training_curves(path, "space train: loss per epoch", &train, &val, &success)
        .with_context(|| format!("cannot write {}", path.display()))
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::Parser;

    #[derive(Parser)]
    struct Cli {
        #[command(flatten)]
        train: TrainArgs,
    }

    /// One training configuration: `space train` with no flag but the seed
    /// trains exactly as every `reproduce` experiment does (same shards,
    /// so the same bits), and a batch smaller than the shard count gets
    /// one shard per sample instead of an error.
    #[test]
    fn no_flags_train_as_reproduce_does() {
        for seed in [0u64, 7] {
            let cli = Cli::parse_from(["train", "--seed", &seed.to_string()]);
            let want = crate::preset::Preset::quick().train_config(seed);
            assert_eq!(train_config(&cli.train), want);
            assert_eq!(crate::preset::Preset::full().train_config(seed), want);
        }
        let one = Cli::parse_from(["train", "--batch", "1"]);
        assert_eq!(train_config(&one.train).threads, 1);
        let three = Cli::parse_from(["train", "--threads", "3"]);
        assert_eq!(train_config(&three.train).threads, 3);
        let net = Cli::parse_from([
            "train",
            "--hidden",
            "512,128",
            "--layer-norm",
            "--weight-decay",
            "0.01",
            "--shift-augment",
            "0.03",
            "--dropout",
            "0.1",
            "--lr",
            "3e-4",
            "--horizon",
            "8",
            "--val-fraction",
            "0",
            "--activation",
            "gelu",
        ]);
        let c = train_config(&net.train);
        assert_eq!(c.model.hidden, [512, 128]);
        assert!(c.model.layer_norm);
        assert_eq!(c.optimizer.weight_decay, 0.01);
        assert_eq!(c.shift_augment, 0.03);
        assert_eq!(c.dropout, 0.1);
        assert_eq!(c.optimizer.lr, 3e-4);
        assert_eq!(c.horizon, 8);
        assert_eq!(c.val_fraction, 0.0);
        assert_eq!(c.model.activation, Activation::Gelu);
        assert_eq!(c.optimizer.min_lr, OptimizerConfig::default().min_lr);
    }
}
