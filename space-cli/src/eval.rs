//! `space eval`: roll a trained policy out on a simulated robot/unit with one
//! of the executors; success rate with its 95 % interval, completion time,
//! per-rollout outcomes.

use crate::engine::{self, EvalOutcome, EvalSetting, ExecutorKind, Shard, SimPolicy};
use crate::output::spinner;
use crate::sim::RobotArgs;
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use space_core::calib::{CalibParams, CalibPattern};
use space_core::exec::ExecParams;
use space_core::{ActionTarget, AdapterParams, Policy};
use space_sim::robots::PlantKind;
use space_sim::tasks::rollout::{mean_tracking_error_mm, median_completion_s, SuccessRate};
use space_sim::tasks::{TaskConfig, TaskKind, TaskObs};
use space_sim::FaultPlan;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of `space eval`.
#[derive(Debug, Args, Serialize)]
pub struct EvalArgs {
    /// Checkpoint folder written by `space train`.
    #[arg(long, default_value = "out/train/model")]
    model: PathBuf,
    /// The deployed robot.
    #[command(flatten)]
    robot: RobotArgs,
    /// Task; default: the task the policy was trained on.
    #[arg(long)]
    task: Option<String>,
    /// Mass of the task's object, kg (e.g. 0.53 for the payload row); default: the task's.
    #[arg(long)]
    object_mass_kg: Option<f64>,
    /// Executor: command, adapter, adapter-offline, adapter-online, raw,
    /// accumulate or gain-tuned; default: adapter for a Δp policy, command
    /// for a command policy.
    #[arg(long)]
    executor: Option<String>,
    /// Rollouts (rollout i: evaluation layout i mod 10, seed + i).
    #[arg(long, default_value_t = 20)]
    rollouts: usize,
    /// Seed of rollout 0.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Actions executed from each chunk before re-planning.
    #[arg(long, default_value_t = 4)]
    execute: usize,
    /// Calibration motion: random (the paper's), circle or square.
    #[arg(long, default_value = "random")]
    calib_pattern: String,
    /// Calibration trajectories M.
    #[arg(long, default_value_t = 10)]
    calib_trajectories: usize,
    /// Ticks per calibration trajectory K.
    #[arg(long, default_value_t = 50)]
    calib_steps: usize,
    /// Seed of the calibration motion.
    #[arg(long, default_value_t = 0)]
    calib_seed: u64,
    /// Use this saved adapter (adapter.json from `space calibrate`, for the
    /// same robot, unit and settings) instead of calibrating before the rollouts.
    #[arg(long)]
    adapter: Option<PathBuf>,
    /// Keep the adapter across rollouts instead of resetting it (the
    /// "online continuous" ablation; runs sequentially).
    #[arg(long)]
    continuous: bool,
    /// Record the adapter bias per tick in results.json.
    #[arg(long)]
    trace: bool,
    /// Faults to inject into every rollout: none, standard (all of them),
    /// dropout, latency, torque, slip (one part of the standard mix), or a
    /// TOML file with a `FaultPlan` (see `space_sim::faults`).
    #[arg(long, default_value = "none")]
    faults: String,
    /// Worker threads; default: all cores.
    #[arg(long)]
    threads: Option<usize>,
    /// Run only shard i of n (interleaved rollouts), e.g. `0/4`; combine with `space merge`.
    #[arg(long)]
    shard: Option<String>,
    /// Output folder (results.json).
    #[arg(long, default_value = "out/eval")]
    out: PathBuf,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

/// The summary of an evaluation.
#[derive(Debug, Clone, Serialize, Deserialize)]
pub(crate) struct EvalSummary {
    pub(crate) task: String,
    pub(crate) robot: String,
    pub(crate) unit: String,
    pub(crate) executor: String,
    pub(crate) success: SuccessRate,
    pub(crate) median_completion_s: Option<f64>,
    /// Mean per-tick distance between target and achieved Δp, mm (Δp executors).
    #[serde(default)]
    pub(crate) tracking_error_mm: Option<f64>,
    pub(crate) faults: usize,
    /// Injected faults over all rollouts, by kind (`--faults`).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub(crate) injected: BTreeMap<String, usize>,
}

impl EvalSummary {
    pub(crate) fn of(o: &EvalOutcome) -> Self {
        let s = &o.setting;
        Self {
            task: s.task.kind.name().into(),
            robot: format!("{:?}", s.robot).to_lowercase(),
            unit: s
                .arm
                .unit
                .as_ref()
                .map(|u| u.name.clone())
                .unwrap_or_else(|| "unit 1".into()),
            executor: s.executor.name().into(),
            success: SuccessRate::of(&o.outcomes),
            median_completion_s: median_completion_s(&o.outcomes),
            tracking_error_mm: mean_tracking_error_mm(&o.outcomes),
            faults: o
                .outcomes
                .iter()
                .filter(|r| matches!(r.end, space_sim::tasks::rollout::RolloutEnd::Fault { .. }))
                .count(),
            injected: o.outcomes.iter().flat_map(|r| &r.faults).fold(
                BTreeMap::new(),
                |mut m, e| {
                    let name = serde_json::to_value(e.kind)
                        .ok()
                        .and_then(|v| v.as_str().map(String::from))
                        .unwrap_or_default();
                    *m.entry(name).or_insert(0) += 1;
                    m
                },
            ),
        }
    }

    pub(crate) fn line(&self) -> String {
        let r = &self.success;
        format!(
            "{} on {} ({}), {}: {}/{} = {:.0} % [95 % CI {:.0}–{:.0} %], median completion {}{}{}{}",
            self.task,
            self.robot,
            self.unit,
            self.executor,
            r.successes,
            r.trials,
            100.0 * r.rate,
            100.0 * r.ci_low,
            100.0 * r.ci_high,
            self.median_completion_s
                .map(|t| format!("{t:.1} s"))
                .unwrap_or_else(|| "-".into()),
            self.tracking_error_mm
                .map(|e| format!(", Δp tracking error {e:.2} mm/tick"))
                .unwrap_or_default(),
            if self.faults > 0 {
                format!(", {} faulted", self.faults)
            } else {
                String::new()
            },
            if self.injected.is_empty() {
                String::new()
            } else {
                let parts: Vec<String> = self
                    .injected
                    .iter()
                    .map(|(k, n)| format!("{n} {k}"))
                    .collect();
                format!("; injected: {}", parts.join(", "))
            }
        )
    }
}

/// What `space eval` writes to results.json (and `merge` reads back).
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct EvalResults {
    pub(crate) args: serde_json::Value,
    pub(crate) shard: Shard,
    pub(crate) summary: EvalSummary,
    pub(crate) eval: EvalOutcome,
}

/// `--faults`: a named plan or a TOML file.
pub(crate) fn parse_faults(s: &str) -> Result<FaultPlan> {
    let all = FaultPlan::standard();
    let none = FaultPlan::default();
    let plan = match s {
        "none" => none,
        "standard" | "all" => all,
        "dropout" => FaultPlan {
            dropout_prob: all.dropout_prob,
            dropout: all.dropout,
            ..none
        },
        "latency" => FaultPlan {
            latency_spike: all.latency_spike,
            ..none
        },
        "torque" => FaultPlan {
            torque_limit: all.torque_limit,
            ..none
        },
        "slip" => FaultPlan {
            grasp_slip_after_s: all.grasp_slip_after_s,
            ..none
        },
        path if path.ends_with(".toml") => {
            let text = match std::fs::read_to_string(path) {
                Ok(t) => t,
                Err(e) => usage!("--faults {path}: {e}"),
            };
            match toml::from_str::<FaultPlan>(&text) {
                Ok(p) => p,
                Err(e) => usage!(
                    "--faults {path}: not a fault plan: {}",
                    e.message().lines().next().unwrap_or("")
                ),
            }
        }
        other => usage!(
            "unknown --faults `{other}`: use none, standard, dropout, latency, torque, slip or a .toml file"
        ),
    };
    if let Err(e) = plan.check() {
        usage!("--faults: {e}");
    }
    Ok(plan)
}

pub(crate) fn parse_calib_pattern(s: &str) -> Result<CalibPattern> {
    Ok(match s {
        "random" => CalibPattern::Random,
        "circle" => CalibPattern::Circle,
        "square" => CalibPattern::Square,
        other => usage!("unknown calibration pattern `{other}`: use random, circle or square"),
    })
}

/// The task a policy was trained on, when its sources name exactly one.
fn trained_task(policy: &SimPolicy) -> Option<String> {
    let info = policy.inner().meta().training.as_ref()?;
    let mut tasks: Vec<&String> = info.sources.iter().flat_map(|s| &s.tasks).collect();
    tasks.sort();
    tasks.dedup();
    (tasks.len() == 1).then(|| tasks[0].clone())
}

pub(crate) fn thread_pool(threads: Option<usize>) -> Result<rayon::ThreadPool> {
    let n = match threads {
        Some(0) => usage!("--threads must be at least 1"),
        Some(n) => n,
        None => std::thread::available_parallelism().map_or(2, |n| n.get()),
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .context("cannot start the worker threads")
}

/// Run `space eval`.
pub fn run(args: &EvalArgs) -> Result<()> {
    // Checks that need nothing but the flags come first: a bad flag is
    // reported before any checkpoint is read.
    let faults = parse_faults(&args.faults)?;
    if args.rollouts == 0 {
        usage!("--rollouts must be at least 1");
    }
    if args.threads == Some(0) {
        usage!("--threads must be at least 1");
    }
    if args.execute == 0 {
        usage!("--execute must be at least 1");
    }
    let shard = match &args.shard {
        Some(s) => match Shard::parse(s) {
            Ok(s) => s,
            Err(e) => usage!("{e}"),
        },
        None => Shard::default(),
    };
    if args.continuous && shard.count > 1 {
        usage!("--continuous runs the rollouts in sequence and cannot be sharded");
    }
    let calib = CalibParams {
        pattern: parse_calib_pattern(&args.calib_pattern)?,
        trajectories: args.calib_trajectories,
        steps: args.calib_steps,
        ..Default::default()
    };
    if let Err(e) = calib.check() {
        usage!("calibration: {e}");
    }
    if let Some(m) = args.object_mass_kg {
        if !(m.is_finite() && m > 0.0 && m <= 5.0) {
            usage!("--object-mass-kg must be in (0, 5], got {m}");
        }
    }
    let executor_flag = match &args.executor {
        Some(e) => match ExecutorKind::parse(e) {
            Some(k) => Some(k),
            None => usage!("unknown --executor `{e}`: use {}", ExecutorKind::NAMES),
        },
        None => None,
    };
    let (robot, arm) = args.robot.spec(args.seed)?;
    if arm.plant != PlantKind::Rapier {
        usage!("--plant nominal has no objects to manipulate: tasks need --plant rapier");
    }
    if let Some(t) = &args.task {
        if let Err(e) = TaskKind::parse(t) {
            usage!("--task: {e}");
        }
    }
    if !args.model.join("model.json").exists() {
        usage!(
            "no checkpoint at {} (train one with `space train`, or pass --model DIR)",
            args.model.display()
        );
    }
    let policy = SimPolicy::load(&args.model)?;
    let task_name = match (&args.task, trained_task(&policy)) {
        (Some(t), _) => t.clone(),
        (None, Some(t)) => t,
        (None, None) => {
            usage!("the policy was trained on several tasks (or none is recorded): pass --task")
        }
    };
    let kind = match TaskKind::parse(&task_name) {
        Ok(k) => k,
        Err(e) => usage!("--task: {e}"),
    };
    let target = Policy::<TaskObs>::target(&policy);
    let executor = match executor_flag {
        Some(k) => k,
        None => match target {
            ActionTarget::Command => ExecutorKind::Command,
            _ => ExecutorKind::Adapter,
        },
    };
    if executor.mode().required_target() != target {
        usage!(
            "--executor {} needs a {} policy, but {} predicts {}",
            executor.name(),
            if executor == ExecutorKind::Command {
                "command"
            } else {
                "Δp"
            },
            args.model.display(),
            if target == ActionTarget::Command {
                "commands"
            } else {
                "state deltas (Δp)"
            }
        );
    }
    if args.continuous
        && executor != ExecutorKind::AdapterOnline
        && executor != ExecutorKind::Adapter
    {
        usage!("--continuous keeps the adapter across rollouts: use it with --executor adapter or adapter-online");
    }
    if let Some(p) = &args.adapter {
        if !matches!(
            executor,
            ExecutorKind::Adapter | ExecutorKind::AdapterOffline
        ) {
            usage!("--adapter is for --executor adapter or adapter-offline");
        }
        if !p.exists() {
            usage!(
                "--adapter {}: no such file (write one with `space calibrate`)",
                p.display()
            );
        }
    }
    let horizon = Policy::<TaskObs>::horizon(&policy);
    let exec = ExecParams {
        execute: args.execute,
        ..Default::default()
    };
    if let Err(e) = exec.check(horizon, executor.mode()) {
        usage!("--execute: {e}");
    }
    let setting = EvalSetting {
        robot: robot.into(),
        arm,
        task: TaskConfig {
            object_mass: args.object_mass_kg,
            ..TaskConfig::new(kind)
        },
        executor,
        exec,
        calib,
        calib_seed: args.calib_seed,
        adapter: AdapterParams::default(),
        rollouts: args.rollouts,
        seed: args.seed,
        continuous: args.continuous,
        trace: args.trace,
        adapter_file: args.adapter.clone(),
        faults,
    };
    std::fs::create_dir_all(&args.out)
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let pool = thread_pool(args.threads)?;
    let n = shard.indices(args.rollouts).len() as u64;
    let pb = spinner(n, "evaluating");
    let outcome = pool.install(|| engine::evaluate(&setting, &policy, shard, &|| pb.inc(1)))?;
    pb.finish_and_clear();
    let results = EvalResults {
        args: serde_json::to_value(args)?,
        shard,
        summary: EvalSummary::of(&outcome),
        eval: outcome,
    };
    write_results(&args.out, &results, args.json)
}

pub(crate) fn write_results(out: &Path, results: &EvalResults, json: bool) -> Result<()> {
    let text = serde_json::to_string_pretty(results)?;
    let path = out.join("results.json");
    space_core::util::write_atomic(&path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))?;
    if json {
        println!("{text}");
    } else {
        println!("{}", results.summary.line());
        if let Some(g) = results
            .eval
            .calibration
            .as_ref()
            .and_then(|c| c.chosen_gains)
        {
            println!("gain tuning chose Kp × {} and Kd × {}", g.0, g.1);
        }
        if results.shard.count > 1 {
            println!(
                "shard {}/{} of the rollouts; combine the shards with `space merge`",
                results.shard.index, results.shard.count
            );
        }
        println!("Wrote {}", path.display());
    }
    Ok(())
}
