//! `space merge`: combine the output folders of sharded `record`, `eval` or
//! `reproduce` runs (`--shard i/n`) into one.

use crate::engine::{merge_outcomes, Shard};
use crate::eval::{EvalResults, EvalSummary};
use crate::results::{Experiment, ReproduceResults};
use crate::rundir::OutArgs;
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::Serialize;
use std::path::{Path, PathBuf};

/// Options of `space merge`.
#[derive(Debug, Args, Serialize)]
pub struct MergeArgs {
    /// The shards' output folders (all from `record`, all from `eval`, or all from `reproduce`).
    #[arg(required = true)]
    inputs: Vec<PathBuf>,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print the merged results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

enum Kind {
    Record,
    Eval,
    Reproduce,
}

/// What `dir` holds, and the shard its results.json records (if any).
fn kind_of(dir: &Path) -> Result<(Kind, Option<Shard>)> {
    let results = dir.join("results.json");
    let shard_of = |v: &serde_json::Value| -> Result<Option<Shard>> {
        v.get("shard")
            .map(|s| {
                serde_json::from_value(s.clone())
                    .with_context(|| format!("{}: unreadable shard", results.display()))
            })
            .transpose()
    };
    if dir.join("episodes.mcap").exists() {
        let shard = match read::<serde_json::Value>(dir) {
            Ok(v) => shard_of(&v)?,
            Err(_) => None,
        };
        return Ok((Kind::Record, shard));
    }
    let text = std::fs::read_to_string(&results).with_context(|| {
        format!(
            "{} holds neither episodes.mcap nor results.json: is it a shard's output folder?",
            dir.display()
        )
    })?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("{} is not valid JSON", results.display()))?;
    let kind = if v.get("experiments").is_some() {
        Kind::Reproduce
    } else if v.get("eval").is_some() {
        Kind::Eval
    } else {
        anyhow::bail!(
            "{} is not the results of record, eval or reproduce",
            results.display()
        )
    };
    Ok((kind, shard_of(&v)?))
}

fn read<T: serde::de::DeserializeOwned>(dir: &Path) -> Result<T> {
    let p = dir.join("results.json");
    let text =
        std::fs::read_to_string(&p).with_context(|| format!("cannot read {}", p.display()))?;
    serde_json::from_str(&text).with_context(|| format!("cannot parse {}", p.display()))
}

/// Check that the folders `inputs`, whose results.json recorded `shards`,
/// hold every shard of one cut exactly once (folders without a recorded
/// shard are not checked).
fn check_shards(inputs: &[PathBuf], shards: &[Option<Shard>]) -> Result<()> {
    let shards: Vec<(Shard, &PathBuf)> = shards
        .iter()
        .zip(inputs)
        .filter_map(|(s, d)| s.map(|s| (s, d)))
        .collect();
    let Some(&(first, _)) = shards.first() else {
        return Ok(());
    };
    if shards.len() < inputs.len() || first.count == 1 {
        return Ok(());
    }
    if let Some((s, d)) = shards.iter().find(|(s, _)| s.count != first.count) {
        usage!(
            "{} is shard {}/{} but {} is shard {}/{}: merge the shards of one run",
            d.display(),
            s.index,
            s.count,
            shards[0].1.display(),
            first.index,
            first.count
        );
    }
    for i in 0..first.count {
        match shards.iter().filter(|(s, _)| s.index == i).count() {
            0 => usage!(
                "shard {i}/{} is missing: merge every shard of the run",
                first.count
            ),
            1 => {}
            _ => usage!("shard {i}/{} is given twice", first.count),
        }
    }
    Ok(())
}

/// Run `space merge`.
pub fn run(args: &MergeArgs) -> Result<()> {
    let (kinds, shards): (Vec<Kind>, Vec<Option<Shard>>) = args
        .inputs
        .iter()
        .map(|d| kind_of(d))
        .collect::<Result<Vec<_>>>()?
        .into_iter()
        .unzip();
    check_shards(&args.inputs, &shards)?;
    args.out.resolve("merge", args, &["json"])?;
    match kinds[0] {
        Kind::Record => merge_record(args, &kinds),
        Kind::Eval => merge_eval(args, &kinds),
        Kind::Reproduce => merge_reproduce(args, &kinds),
    }
}

/// Merge `space record` shards: their episodes, in episode-id order.
fn merge_record(args: &MergeArgs, kinds: &[Kind]) -> Result<()> {
    if !kinds.iter().all(|k| matches!(k, Kind::Record)) {
        usage!("merge shards of one kind: these folders mix record output with others");
    }
    let mut all = Vec::new();
    for d in &args.inputs {
        all.extend(space_core::dataset::read_episodes(d.join("episodes.mcap"))?);
    }
    all.sort_by_key(|e| e.meta.episode_id);
    if let Some(w) = all
        .windows(2)
        .find(|w| w[0].meta.episode_id == w[1].meta.episode_id)
    {
        anyhow::bail!(
            "episode id {} appears twice: a shard was given twice, or the shards come from different runs",
            w[0].meta.episode_id
        );
    }
    let file = args.out.dir()?.join("episodes.mcap");
    space_core::dataset::write_episodes(&file, &all)?;
    let view = join_views(args, crate::foxglove::DEMOS_MCAP)?;
    let mut summary = serde_json::json!({
        "merged_from": args.inputs,
        "episodes": all.len(),
        "steps": all.iter().map(|e| e.len()).sum::<usize>(),
    });
    if let Some(v) = view {
        summary["view"] = serde_json::json!(v);
    }
    let text = serde_json::to_string_pretty(&summary)?;
    space_core::util::write_atomic(&args.out.dir()?.join("results.json"), text.as_bytes())?;
    if args.json {
        println!("{text}");
    } else {
        println!("Merged {} episodes into {}", all.len(), file.display());
    }
    Ok(())
}

/// Merge `space eval` shards: their rollouts into one evaluation.
fn merge_eval(args: &MergeArgs, kinds: &[Kind]) -> Result<()> {
    if !kinds.iter().all(|k| matches!(k, Kind::Eval)) {
        usage!("merge shards of one kind: these folders mix eval output with others");
    }
    let parts: Vec<EvalResults> = args.inputs.iter().map(|d| read(d)).collect::<Result<_>>()?;
    let args_json = parts[0].args.clone();
    let merged = merge_outcomes(parts.into_iter().map(|p| p.eval).collect())?;
    let plots = crate::eval::draw_paths(args.out.dir()?, &merged)?;
    let results = EvalResults {
        args: args_json,
        shard: Shard::default(),
        summary: EvalSummary::of(&merged),
        eval: merged,
        plots,
        recordings: join_views(args, crate::foxglove::ROLLOUTS_MCAP)?
            .map(|_| crate::foxglove::ROLLOUTS_MCAP.to_string())
            .into_iter()
            .collect(),
    };
    crate::eval::write_results(args.out.dir()?, &results, args.json)
}

/// Join the shards' Foxglove files called `name` into one in the output
/// folder ([`crate::foxglove::join_views`]); `None` when no shard has one.
/// A shard without one, while others have it, is refused.
fn join_views(args: &MergeArgs, name: &str) -> Result<Option<PathBuf>> {
    let have: Vec<bool> = args.inputs.iter().map(|d| d.join(name).exists()).collect();
    if !have.iter().any(|&h| h) {
        return Ok(None);
    }
    if let Some(i) = have.iter().position(|&h| !h) {
        anyhow::bail!(
            "{} has no {name} while other shards have one: run every shard with the same flags",
            args.inputs[i].display()
        );
    }
    let files = args
        .inputs
        .iter()
        .map(|d| {
            let p = d.join(name);
            std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))
        })
        .collect::<Result<Vec<_>>>()?;
    let out = args.out.dir()?.join(name);
    crate::foxglove::write_view(&out, &crate::foxglove::join_views(&files)?)?;
    Ok(Some(out))
}

/// Merge `space reproduce` shards: their experiments and plots.
fn merge_reproduce(args: &MergeArgs, kinds: &[Kind]) -> Result<()> {
    if !kinds.iter().all(|k| matches!(k, Kind::Reproduce)) {
        usage!("merge shards of one kind: these folders mix reproduce output with others");
    }
    let parts: Vec<ReproduceResults> =
        args.inputs.iter().map(|d| read(d)).collect::<Result<_>>()?;
    let preset = serde_json::to_string(&parts[0].preset)?;
    let mut experiments = Vec::new();
    let mut wall = 0.0f64;
    for (p, dir) in parts.iter().zip(&args.inputs) {
        if serde_json::to_string(&p.preset)? != preset || p.seed != parts[0].seed {
            anyhow::bail!("the shards ran different presets or seeds; merge shards of one run");
        }
        wall = wall.max(p.wall_s);
        for e in &p.experiments {
            if experiments.iter().any(|x: &Experiment| x.id == e.id) {
                anyhow::bail!("experiment {} appears in two shards", e.id);
            }
            for plot in &e.plots {
                let to = args.out.dir()?.join(plot);
                if let Some(parent) = to.parent() {
                    std::fs::create_dir_all(parent)?;
                }
                std::fs::copy(dir.join(plot), &to)
                    .with_context(|| format!("cannot copy {}", dir.join(plot).display()))?;
            }
            experiments.push(e.clone());
        }
    }
    experiments.sort_by_key(|e| crate::experiments::ids().position(|x| x == e.id));
    let first = &parts[0];
    let results = ReproduceResults {
        preset: first.preset.clone(),
        seed: first.seed,
        shard: Shard::default(),
        machine: first.machine.clone(),
        date: first.date.clone(),
        wall_s: wall,
        experiments,
    };
    crate::reproduce::finish(args.out.dir()?, &results, args.json)
}
