//! `space reproduce`: every experiment of the paper in simulation (see
//! [`crate::experiments`]), a `report.md` with the paper's numbers beside
//! the simulated ones and a verdict per claim, SVG plots and `results.json`.
//! This module is the command: its flags, the preset they pick, which
//! experiments (and which shard of them) run, and the summary it prints.

use crate::engine::Shard;
use crate::experiments::{self, Runner};
use crate::output::spinner;
use crate::preset::Preset;
use crate::results::ReproduceResults;
use crate::rundir::OutArgs;
use crate::usage;
use anyhow::Result;
use clap::Args;
use serde::Serialize;
use std::path::Path;
use std::time::{Duration, Instant};

/// Options of `space reproduce`.
#[derive(Debug, Args, Serialize)]
pub struct ReproduceArgs {
    /// The quick preset (default): fewer demos and rollouts, one training
    /// seed; under 10 minutes on 2 cores.
    #[arg(long, conflicts_with = "full")]
    quick: bool,
    /// The paper's counts: 50 rollouts per condition (20 for ablations),
    /// 3 training seeds, the paper's demo counts.
    #[arg(long)]
    full: bool,
    /// A tiny preset for tests of the machinery (a few demos and rollouts);
    /// its numbers mean nothing.
    #[arg(long, hide = true, conflicts_with_all = ["full", "quick"])]
    smoke: bool,
    /// Run only these experiments (ids: replay, calib-traj, cotrain,
    /// zero-shot, hand, unit, many-units, rate, payload, kp, raw, ablation,
    /// alternatives); repeatable.
    #[arg(long = "only", value_parser = clap::builder::PossibleValuesParser::new(crate::experiments::ids()))]
    only: Vec<String>,
    #[arg(long, help = crate::flags::help("Override the rollouts per condition", &crate::eval::ROLLOUTS))]
    rollouts: Option<usize>,
    #[arg(long, help = crate::flags::help("Override the number of training seeds", &crate::train::TRAINING_SEEDS))]
    seeds: Option<usize>,
    /// Run every evaluation (but delta accumulation's) with temporal
    /// ensembling of decay D instead of the paper's 4-of-16 re-planning: a
    /// departure from the paper's protocol, to measure what the execution
    /// does to the claims. Default `off`.
    #[arg(long, value_name = "D|off", value_parser = crate::eval::parse_ensemble_decay)]
    #[serde(skip_serializing_if = "Option::is_none")]
    ensemble_decay: Option<crate::eval::Ensemble>,
    /// Base seed of everything.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, help = crate::flags::help("Worker threads; default: all cores", &space_core::range::WORKER_THREADS))]
    threads: Option<usize>,
    /// Run only shard i of n of the experiments, e.g. `0/4`; combine the
    /// output folders with `space merge`.
    /// `auto` reads it from a Slurm job array (SLURM_ARRAY_TASK_ID, _MIN,
    /// _COUNT), `auto/N` from a Kubernetes Indexed Job (JOB_COMPLETION_INDEX,
    /// N its completions); see deploy/.
    #[arg(long)]
    shard: Option<String>,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print results.json on stdout.
    #[arg(long)]
    json: bool,
}

fn machine() -> String {
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .and_then(|l| l.split(':').nth(1))
                .map(|s| s.trim().to_string())
        })
        .unwrap_or_else(|| std::env::consts::ARCH.into());
    let cores = std::thread::available_parallelism().map_or(0, |n| n.get());
    format!("{cpu}, {cores} cores, {}", std::env::consts::OS)
}

fn today() -> String {
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let (y, m, d) = crate::rundir::civil(secs.div_euclid(86_400));
    format!("{y:04}-{m:02}-{d:02}")
}

/// Run `space reproduce`.
pub fn run(args: &ReproduceArgs) -> Result<()> {
    let mut preset = if args.full {
        Preset::full()
    } else if args.smoke {
        Preset::smoke()
    } else {
        Preset::quick()
    };
    if let Some(r) = args.rollouts {
        crate::flags::check("--rollouts", &crate::eval::ROLLOUTS, r)?;
        preset = preset.with_rollouts(r);
    }
    if let Some(s) = args.seeds {
        crate::flags::check("--seeds", &crate::train::TRAINING_SEEDS, s)?;
        preset.seeds = s;
    }
    preset.ensemble_decay = args.ensemble_decay.and_then(|e| e.0);
    for o in &args.only {
        if experiments::by_id(o).is_none() {
            usage!(
                "unknown experiment `{o}` in --only: use {}",
                experiments::ids().collect::<Vec<_>>().join(", ")
            );
        }
    }
    let shard = match &args.shard {
        Some(s) => match Shard::from_flag(s, &|k| std::env::var(k).ok()) {
            Ok(s) => s,
            Err(e) => usage!("{e}"),
        },
        None => Shard::default(),
    };
    let selected: Vec<&str> = experiments::ids()
        .filter(|id| args.only.is_empty() || args.only.iter().any(|o| o == id))
        .collect();
    let mine: Vec<&str> = shard
        .indices(selected.len())
        .into_iter()
        .map(|i| selected[i])
        .collect();
    if mine.is_empty() {
        usage!(
            "--shard {}/{} selects no experiment",
            shard.index,
            shard.count
        );
    }
    if let Some(t) = args.threads {
        // before a dated folder is made for a run that cannot start
        crate::flags::check("--threads", &space_core::range::WORKER_THREADS, t)?;
    }
    let out = args
        .out
        .resolve("reproduce", args, &["json", "threads", "only", "shard"])?;
    let mut runner = Runner::new(&out, preset.clone(), args.seed, args.threads)?;
    if args.out.is_dated() {
        // dated runs share one cache beside them, so a new run re-renders
        // what an earlier one computed instead of computing it again
        runner = runner.with_cache_dir(out.parent().unwrap_or(&out).join("cache"));
    }
    let pb = spinner(mine.len() as u64, "reproducing");
    pb.enable_steady_tick(Duration::from_millis(250));
    runner = runner.with_progress(pb);
    let t0 = Instant::now();
    let mut done = Vec::new();
    for id in &mine {
        done.push(runner.run(id)?);
        runner.progress().inc(1);
    }
    runner.progress().finish_and_clear();
    let results = ReproduceResults {
        preset,
        seed: args.seed,
        shard,
        machine: machine(),
        date: today(),
        wall_s: t0.elapsed().as_secs_f64(),
        experiments: done,
    };
    finish(args.out.dir()?, &results, args.json)
}

/// Write results.json and report.md for `results`, and say so (or print
/// results.json with `json`).
pub(crate) fn finish(out: &Path, results: &ReproduceResults, json: bool) -> Result<()> {
    experiments::write_outputs(out, results)?;
    if json {
        println!("{}", serde_json::to_string_pretty(results)?);
    } else {
        println!(
            "{} experiments, claims: {}, {:.0} s. Wrote {}/report.md",
            results.experiments.len(),
            crate::results::show_tally(results.claims()),
            results.wall_s,
            out.display()
        );
    }
    Ok(())
}
