//! `space train`: behaviour cloning from MCAP datasets (Δp or command
//! targets, co-training several sources).

use crate::calibrate::spinner;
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
pub(crate) struct TrainArgs {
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

pub(crate) fn run(args: &TrainArgs) -> Result<()> {
    if args.epochs == 0 || args.batch == 0 || args.threads == 0 {
        usage!("--epochs, --batch and --threads must be at least 1");
    }
    let sources = args
        .sources
        .iter()
        .map(|s| parse_source(s))
        .collect::<Result<Vec<_>>>()?;
    let config = TrainConfig {
        epochs: args.epochs,
        batch_size: args.batch,
        seed: args.seed,
        threads: args.threads,
        obs_std_floor: args.obs_std_floor,
        steps_per_epoch: (args.steps_per_epoch > 0).then_some(args.steps_per_epoch),
        ..Default::default()
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let mut trainer = Trainer::new(config, sources)?;
    let pb = spinner(args.epochs as u64, "training");
    let history = trainer.train_with(|rec| {
        pb.set_position(rec.epoch as u64 + 1);
        pb.set_message(format!(
            "training (loss {:.4}, val {})",
            rec.train_loss,
            rec.val_loss
                .map(|v| format!("{v:.4}"))
                .unwrap_or_else(|| "-".into())
        ));
    })?;
    pb.finish_and_clear();
    let model_dir = args.out.join("model");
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
    std::fs::write(&path, &json).with_context(|| format!("cannot write {}", path.display()))?;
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
