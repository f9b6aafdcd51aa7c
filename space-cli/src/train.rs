//! `space train`: behaviour cloning from MCAP datasets (Δp or command
//! targets, co-training several sources).

use crate::output::spinner;
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use space_core::dataset::read_episodes;
use space_core::ActionTarget;
use space_policy::{Source, TrainConfig, Trainer};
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
    /// Epochs.
    #[arg(long, default_value_t = 100)]
    epochs: usize,
    /// Optimiser steps per epoch (0 = one pass over the training samples),
    /// so the training budget does not grow with the dataset.
    #[arg(long, default_value_t = 32)]
    steps_per_epoch: usize,
    /// Batch size.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Training seed (initialisation, shuffling, split).
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Floor of the observation standard deviation used for normalisation
    /// (SI units of each feature).
    #[arg(long, default_value_t = TrainConfig::default().obs_std_floor)]
    obs_std_floor: f64,
    /// Worker threads (results are bit-identical for a given count).
    #[arg(long, default_value_t = 1)]
    threads: usize,
    /// Save the checkpoint (with the optimiser and sampler state) every this
    /// many epochs, so a killed run resumes where it stopped (0 = only at the end).
    #[arg(long, default_value_t = 10)]
    checkpoint_every: usize,
    /// Start from scratch even when OUT/model holds a resumable checkpoint
    /// of the same configuration.
    #[arg(long)]
    restart: bool,
    /// Output folder: the checkpoint goes to OUT/model, results to OUT/results.json.
    #[arg(long, default_value = "out/train")]
    out: PathBuf,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn parse_source(spec: &str) -> Result<Source> {
    let mut parts = spec.split(':');
    let path = parts.next().unwrap_or_default();
    let mut target = ActionTarget::StateDelta;
    let mut mask = false;
    for p in parts {
        match p {
            "delta" => target = ActionTarget::StateDelta,
            "command" => target = ActionTarget::Command,
            "mask" => mask = true,
            other => usage!("--source {spec}: unknown option `{other}` (use delta, command, mask)"),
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

/// A training-parameter error in the command line's words: `obs_std_floor`
/// reads `--obs-std-floor`.
fn flag_error(msg: &str) -> String {
    let mut out = msg.to_string();
    for (field, flag) in [
        ("`obs_std_floor`", "--obs-std-floor"),
        ("`batch_size`", "--batch"),
        ("`epochs`", "--epochs"),
        ("`threads`", "--threads"),
        ("`steps_per_epoch`", "--steps-per-epoch"),
    ] {
        out = out.replace(field, flag);
    }
    out
}

/// Run `space train`.
pub fn run(args: &TrainArgs) -> Result<()> {
    if args.epochs == 0 || args.batch == 0 || args.threads == 0 {
        usage!("--epochs, --batch and --threads must be at least 1");
    }
    let config = TrainConfig {
        epochs: args.epochs,
        batch_size: args.batch,
        seed: args.seed,
        threads: args.threads,
        obs_std_floor: args.obs_std_floor,
        steps_per_epoch: (args.steps_per_epoch > 0).then_some(args.steps_per_epoch),
        ..Default::default()
    };
    if let Err(e) = config.validate() {
        usage!("{}", flag_error(&e.to_string()));
    }
    let sources = args
        .sources
        .iter()
        .map(|s| parse_source(s))
        .collect::<Result<Vec<_>>>()?;
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let model_dir = args.out.join("model");
    let mut trainer = match resumable(&model_dir, &config, args.restart) {
        Some(()) => match Trainer::resume(&model_dir, sources.clone()) {
            Ok(t) => {
                eprintln!(
                    "resuming from the checkpoint in {} (epoch {} of {}); --restart starts over",
                    model_dir.display(),
                    t.epoch(),
                    args.epochs
                );
                t
            }
            Err(e) => {
                eprintln!(
                    "the checkpoint in {} cannot be resumed ({}); training from scratch",
                    model_dir.display(),
                    space_core::ErrorChain(&e)
                );
                Trainer::new(config, sources)?
            }
        },
        None => Trainer::new(config, sources)?,
    };
    let pb = spinner(args.epochs as u64, "training");
    pb.set_position(trainer.epoch() as u64);
    let mut save_error = None;
    let every = args.checkpoint_every;
    while trainer.epoch() < args.epochs {
        let rec = trainer.train_epoch()?;
        pb.set_position(rec.epoch as u64 + 1);
        pb.set_message(format!(
            "training (loss {:.4}, val {})",
            rec.train_loss,
            rec.val_loss
                .map(|v| format!("{v:.4}"))
                .unwrap_or_else(|| "-".into())
        ));
        if every > 0 && trainer.epoch() % every == 0 && trainer.epoch() < args.epochs {
            if let Err(e) = trainer.save_checkpoint(&model_dir) {
                save_error = Some(e);
                break;
            }
        }
    }
    if let Some(e) = save_error {
        return Err(e).context("cannot save the checkpoint");
    }
    let history = trainer.history().clone();
    pb.finish_and_clear();
    trainer.save_checkpoint(&model_dir)?;
    #[derive(Serialize)]
    struct Results<'a> {
        args: &'a TrainArgs,
        model: PathBuf,
        history: &'a space_policy::History,
    }
    let json = serde_json::to_string_pretty(&Results {
        args,
        model: model_dir.clone(),
        history: &history,
    })?;
    let path = args.out.join("results.json");
    space_core::util::write_atomic(&path, json.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    if args.json {
        println!("{json}");
    } else if let Some(last) = history.epochs.last() {
        println!(
            "Trained {} epochs: train loss {:.5}, validation loss {}. Checkpoint in {}",
            history.epochs.len(),
            last.train_loss,
            last.val_loss
                .map(|v| format!("{v:.5}"))
                .unwrap_or_else(|| "n/a".into()),
            model_dir.display()
        );
    }
    Ok(())
}
