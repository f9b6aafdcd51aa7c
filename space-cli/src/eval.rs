//! `space eval`: roll a trained policy out on a simulated robot/unit with one
//! of the executors; success rate with its 95 % interval, completion time,
//! per-rollout outcomes.

use crate::engine::{self, EvalOutcome, EvalSetting, ExecutorKind, Shard, SimPolicy};
use crate::flags::{self, typed};
use crate::output::spinner;
use crate::rundir::OutArgs;
use crate::sim::{adapter_setup, Robot, RobotArgs};
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use serde::{Deserialize, Serialize};
use space_core::adapter::{AdapterFile, SetupCheck};
use space_core::calib::{CalibParams, CalibPattern, ValidCalibParams};
use space_core::exec::ExecParams;
use space_core::range::WORKER_THREADS;
use space_core::{ActionTarget, Policy, RangeSpec, ValidAdapterParams};
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::tasks::rollout::{mean_tracking_error_mm, median_completion_s, SuccessRate};
use space_sim::tasks::{TaskConfig, TaskKind, TaskObs};
use space_sim::FaultPlan;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// Options of `space eval`.
#[derive(Debug, Args, Serialize)]
pub struct EvalArgs {
    /// Checkpoint folder written by `space train` (default: the newest
    /// dated `space train` run's).
    #[arg(long, default_value = "out/train/latest/model")]
    model: PathBuf,
    /// The deployed robot.
    #[command(flatten)]
    robot: RobotArgs,
    /// Task; default: the task the policy was trained on.
    #[arg(long, value_parser = typed::<TaskKind>(TaskKind::NAMES))]
    task: Option<TaskKind>,
    #[arg(long, help = flags::help(
        "Mass of the task's object, kg (e.g. 0.53 for the payload row); default: the task's",
        &TaskConfig::OBJECT_MASS_KG))]
    object_mass_kg: Option<f64>,
    /// Executor; default: adapter for a Δp policy, command for a command policy.
    #[arg(long, value_parser = typed::<ExecutorKind>(ExecutorKind::NAMES))]
    executor: Option<ExecutorKind>,
    #[arg(long, default_value_t = 20, help = flags::help(
        "Rollouts (rollout i: evaluation layout i mod 10, seed + i)", &ROLLOUTS))]
    rollouts: usize,
    /// Seed of rollout 0.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Actions executed from each chunk before re-planning (1 to the
    /// policy's chunk length). Default 4 of 16, the paper's protocol, which
    /// `space reproduce` follows.
    #[arg(long)]
    #[serde(serialize_with = "execute_or_default")]
    execute: Option<usize>,
    /// Temporal ensembling (ACT-style) instead of `--execute`: re-plan every
    /// tick and execute the average of every chunk's prediction for the
    /// tick, weighted exp(−D · i), i = 0 the oldest (ACT uses D = 0.01).
    /// Measured on six tasks in docs/learner.md. Default `off`.
    #[arg(long, value_name = "D|off", value_parser = parse_ensemble_decay)]
    #[serde(skip_serializing_if = "Option::is_none")]
    ensemble_decay: Option<Ensemble>,
    /// Calibration motion: random (the paper's), circle or square.
    #[arg(long, default_value_t = CalibPattern::Random,
          value_parser = typed::<CalibPattern>(CalibPattern::NAMES))]
    calib_pattern: CalibPattern,
    #[arg(long, default_value_t = CalibParams::default().trajectories,
          help = flags::help("Calibration trajectories M", &CalibParams::TRAJECTORIES))]
    calib_trajectories: usize,
    #[arg(long, default_value_t = CalibParams::default().steps,
          help = format!("{}; M × K in {}",
                         flags::help("Ticks per calibration trajectory K", &CalibParams::STEPS),
                         CalibParams::PAIRS))]
    calib_steps: usize,
    /// Seed of the calibration motion.
    #[arg(long, default_value_t = 0)]
    calib_seed: u64,
    /// Use this saved adapter (adapter.json from `space calibrate`, for the
    /// same robot, unit and settings) instead of calibrating before the
    /// rollouts. One calibrated on another robot model, controller or
    /// control rate is refused; on another unit, a warning.
    #[arg(long)]
    adapter: Option<PathBuf>,
    /// Use an --adapter calibrated on another robot model, controller or
    /// control rate anyway (with a warning).
    #[arg(long)]
    allow_adapter_mismatch: bool,
    /// Keep the adapter across rollouts instead of resetting it (the
    /// "online continuous" ablation; runs sequentially).
    #[arg(long)]
    continuous: bool,
    /// Record per tick in results.json: the adapter bias, the gripper target, and the TCP and object paths (base frame, m).
    #[arg(long)]
    trace: bool,
    /// Write rollouts.mcap beside results.json for the first N rollouts
    /// (index below N; a shard records its own of them): per tick the link and TCP
    /// frames (/tf), the table, objects, fixtures, fingers and TCP
    /// path (/scene) and each rollout's start and end (/annotations), as
    /// Foxglove messages (open it in Foxglove, 3D panel, fixed frame `base`).
    /// 0: none.
    #[arg(long, default_value_t = 0, value_name = "N")]
    #[serde(skip_serializing_if = "is_zero")]
    record: usize,
    /// Stream the rollouts to a Foxglove app while they run, served on
    /// HOST:PORT (default 127.0.0.1:8765; port 0: any free one): waits for
    /// the app to connect, then runs the rollouts one after another in
    /// real time (see --live-speed). The same messages as --record.
    #[arg(long, value_name = "HOST:PORT", num_args = 0..=1,
          default_missing_value = crate::live::DEFAULT_ADDR)]
    #[serde(skip)]
    live: Option<String>,
    /// With --live: simulated seconds per wall-clock second (1: real time).
    #[arg(long, default_value_t = 1.0, value_name = "X")]
    #[serde(skip)]
    live_speed: f64,
    /// Faults to inject into every rollout: none, standard (all of them),
    /// dropout, latency, torque, slip (one part of the standard mix), or a
    /// TOML file with a `FaultPlan` (see `space_sim::faults`).
    #[arg(long, default_value = "none", value_parser = FaultsParser)]
    faults: FaultsArg,
    #[arg(long, help = flags::help("Worker threads; default: all cores", &WORKER_THREADS))]
    threads: Option<usize>,
    /// Run only shard i of n (interleaved rollouts), e.g. `0/4`; combine with `space merge`.
    /// `auto` reads it from a Slurm job array (SLURM_ARRAY_TASK_ID, _MIN,
    /// _COUNT), `auto/N` from a Kubernetes Indexed Job (JOB_COMPLETION_INDEX,
    /// N its completions); see deploy/.
    #[arg(long)]
    shard: Option<String>,
    #[command(flatten)]
    #[serde(skip)]
    out: OutArgs,
    /// Print the results as JSON on stdout.
    #[arg(long)]
    json: bool,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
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
    /// Plot files beside results.json: `paths.svg`, the top and side views
    /// of every rollout's TCP and object paths coloured by outcome (absent
    /// in files written before 2026-12-17, and in a merge of untraced
    /// shards).
    #[serde(default)]
    pub(crate) plots: Vec<String>,
    /// Recordings beside results.json: `rollouts.mcap` with `--record N`
    /// (Foxglove's 3-D view of the first N rollouts); empty without.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub(crate) recordings: Vec<String>,
}

/// The file name of [`draw_paths`]' plot.
pub(crate) const PATHS_SVG: &str = "paths.svg";

/// Draw `out/paths.svg` from the path traces of `outcome`'s rollouts, if
/// they have any; the plot's file name, for [`EvalResults::plots`].
pub(crate) fn draw_paths(out: &Path, outcome: &EvalOutcome) -> Result<Vec<String>> {
    let rollouts = crate::plot::RolloutPath::of(&outcome.outcomes);
    if rollouts.is_empty() {
        return Ok(vec![]);
    }
    let s = &outcome.setting;
    let title = format!(
        "{} on {}, {}",
        s.task.kind.name(),
        s.arm
            .unit
            .as_ref()
            .map_or_else(|| format!("{:?}", s.robot), |u| u.name.clone()),
        s.executor
    );
    crate::plot::rollout_paths(&out.join(PATHS_SVG), &title, &rollouts)?;
    Ok(vec![PATHS_SVG.to_string()])
}

/// Valid numbers of rollouts per evaluation (`eval --rollouts`, and per
/// condition `reproduce --rollouts`).
pub(crate) const ROLLOUTS: RangeSpec<usize> = RangeSpec::new(1, 10_000);

/// The named fault plans of `--faults`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub(crate) enum FaultPreset {
    // (Plain comments: doc comments would become per-value help and turn
    // `eval --help` into its long layout.)
    // No faults.
    None,
    // All of them (`FaultPlan::standard`).
    #[value(alias = "all")]
    Standard,
    // Only the standard mix's sensor dropouts.
    Dropout,
    // Only its latency spikes.
    Latency,
    // Only its torque limit.
    Torque,
    // Only its grasp slip.
    Slip,
}

impl FaultPreset {
    /// The plan.
    pub(crate) fn plan(self) -> FaultPlan {
        let all = FaultPlan::standard();
        let none = FaultPlan::default();
        match self {
            Self::None => none,
            Self::Standard => all,
            Self::Dropout => FaultPlan {
                dropout_prob: all.dropout_prob,
                dropout: all.dropout,
                ..none
            },
            Self::Latency => FaultPlan {
                latency_spike: all.latency_spike,
                ..none
            },
            Self::Torque => FaultPlan {
                torque_limit: all.torque_limit,
                ..none
            },
            Self::Slip => FaultPlan {
                grasp_slip_after_s: all.grasp_slip_after_s,
                ..none
            },
        }
    }
}

/// `--faults`: a named plan or a TOML file (serialised as given).
#[derive(Clone, Debug, PartialEq)]
pub(crate) enum FaultsArg {
    /// A named plan.
    Preset(FaultPreset),
    /// A `.toml` file holding a `FaultPlan`.
    File(String),
}

impl std::fmt::Display for FaultsArg {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        use clap::ValueEnum;
        match self {
            Self::Preset(p) => match p.to_possible_value() {
                Some(v) => f.write_str(v.get_name()),
                None => Ok(()),
            },
            Self::File(path) => f.write_str(path),
        }
    }
}

impl Serialize for FaultsArg {
    fn serialize<S: serde::Serializer>(&self, s: S) -> std::result::Result<S::Ok, S::Error> {
        s.collect_str(self)
    }
}

/// Parses `--faults`: the preset names (listed in `--help`) or a `.toml` path.
#[derive(Clone, Copy, Debug)]
struct FaultsParser;

impl FaultsParser {
    fn values() -> impl Iterator<Item = clap::builder::PossibleValue> {
        use clap::ValueEnum;
        FaultPreset::value_variants()
            .iter()
            .filter_map(ValueEnum::to_possible_value)
            .chain([clap::builder::PossibleValue::new("FILE.toml")])
    }
}

impl clap::builder::TypedValueParser for FaultsParser {
    type Value = FaultsArg;

    fn parse_ref(
        &self,
        cmd: &clap::Command,
        arg: Option<&clap::Arg>,
        value: &std::ffi::OsStr,
    ) -> std::result::Result<FaultsArg, clap::Error> {
        use clap::ValueEnum;
        let text = value.to_string_lossy();
        if text.ends_with(".toml") {
            return Ok(FaultsArg::File(text.into_owned()));
        }
        match FaultPreset::from_str(&text, false) {
            Ok(p) => Ok(FaultsArg::Preset(p)),
            // clap's own "invalid value" error, listing the values.
            Err(_) => clap::builder::PossibleValuesParser::new(Self::values())
                .parse_ref(cmd, arg, value)
                .map(FaultsArg::File),
        }
    }

    fn possible_values(
        &self,
    ) -> Option<Box<dyn Iterator<Item = clap::builder::PossibleValue> + '_>> {
        Some(Box::new(Self::values()))
    }
}

/// `--faults`: the named plan or the plan in the TOML file, checked.
pub(crate) fn parse_faults(arg: &FaultsArg) -> Result<FaultPlan> {
    let plan = match arg {
        FaultsArg::Preset(p) => p.plan(),
        FaultsArg::File(path) => {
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
    };
    if let Err(e) = plan.check() {
        usage!("--faults: {e}");
    }
    Ok(plan)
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
        Some(n) => flags::check("--threads", &WORKER_THREADS, n)?,
        None => std::thread::available_parallelism()
            .map_or(2, |n| n.get())
            .min(WORKER_THREADS.max),
    };
    rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build()
        .context("cannot start the worker threads")
}

/// Run `space eval`: check the flags, load the policy and pick its executor,
/// build the setting, evaluate and write results.json.
pub fn run(args: &EvalArgs) -> Result<()> {
    let checked = check_flags(args)?;
    let shard = checked.shard;
    let (policy, kind) = load_policy(args)?;
    let executor = choose_executor(args, &policy)?;
    check_adapter_file(args, &checked)?;
    let setting = build_setting(args, checked, &policy, kind, executor)?;
    evaluate_and_write(args, &setting, &policy, shard)
}

/// What the flags alone give, checked.
struct CheckedFlags {
    faults: FaultPlan,
    shard: Shard,
    calib: ValidCalibParams,
    robot: Robot,
    arm: ArmSpec,
}

/// Checks that need nothing but the flags come first: a bad flag is
/// reported before any checkpoint is read.
fn check_flags(args: &EvalArgs) -> Result<CheckedFlags> {
    let faults = parse_faults(&args.faults)?;
    flags::check("--rollouts", &ROLLOUTS, args.rollouts)?;
    if let Some(n) = args.threads {
        flags::check("--threads", &WORKER_THREADS, n)?;
    }
    if args.execute == Some(0) {
        usage!("--execute must be at least 1");
    }
    if args.execute.is_some() && matches!(args.ensemble_decay, Some(Ensemble(Some(_)))) {
        usage!(
            "--execute sets how often to re-plan and temporal ensembling re-plans every tick: \
             give --execute or --ensemble-decay, not both"
        );
    }
    let shard = match &args.shard {
        Some(s) => match Shard::from_flag(s, &|k| std::env::var(k).ok()) {
            Ok(s) => s,
            Err(e) => usage!("{e}"),
        },
        None => Shard::default(),
    };
    if args.continuous && shard.count > 1 {
        usage!("--continuous runs the rollouts in sequence and cannot be sharded");
    }
    let calib = CalibParams {
        pattern: args.calib_pattern,
        trajectories: args.calib_trajectories,
        steps: args.calib_steps,
        ..Default::default()
    }
    .check()
    .map_err(|e| {
        flags::usage(
            e,
            &[
                ("trajectories", "--calib-trajectories"),
                ("steps", "--calib-steps"),
                ("pairs", "--calib-trajectories × --calib-steps"),
            ],
        )
    })?;
    TaskConfig {
        object_mass: args.object_mass_kg,
        ..Default::default()
    }
    .check()
    .map_err(|e| flags::usage(e, &[("object_mass", "--object-mass-kg")]))?;
    let (robot, arm) = args.robot.spec(args.seed)?;
    if arm.plant != PlantKind::Rapier {
        usage!("--plant nominal has no objects to manipulate: tasks need --plant rapier");
    }
    Ok(CheckedFlags {
        faults,
        shard,
        calib,
        robot,
        arm,
    })
}

/// The checkpoint of `--model` and the task to evaluate it on.
fn load_policy(args: &EvalArgs) -> Result<(SimPolicy, TaskKind)> {
    if !args.model.join("model.json").exists() {
        usage!(
            "no checkpoint at {} (train one with `space train`, or pass --model DIR)",
            args.model.display()
        );
    }
    let policy = SimPolicy::load(&args.model)?;
    let kind = match (args.task, trained_task(&policy)) {
        (Some(t), _) => t,
        (None, Some(t)) => match t.parse::<TaskKind>() {
            Ok(k) => k,
            Err(e) => usage!("--task: the policy's {e}"),
        },
        (None, None) => {
            usage!("the policy was trained on several tasks (or none is recorded): pass --task")
        }
    };
    Ok((policy, kind))
}

/// The setting `space eval FLAGS --task KIND` would evaluate `policy` in:
/// `flags` are `space eval` flags (e.g. `["--robot", "ur5", "--rollouts",
/// "10"]`), every other flag at its default, checked as `space eval`
/// checks them, the executor chosen as it chooses it. For a policy held in
/// memory (`space train --val-every` validates the weights being trained).
pub(crate) fn setting_for(
    flags: &[String],
    policy: &SimPolicy,
    kind: TaskKind,
) -> Result<EvalSetting> {
    #[derive(clap::Parser)]
    struct Eval {
        #[command(flatten)]
        args: EvalArgs,
    }
    let words = std::iter::once("eval").chain(flags.iter().map(String::as_str));
    let args = match <Eval as clap::Parser>::try_parse_from(words) {
        Ok(e) => e.args,
        Err(e) => usage!(
            "space eval {}: {}",
            flags.join(" "),
            e.to_string().lines().next().unwrap_or_default()
        ),
    };
    let checked = check_flags(&args)?;
    let executor = choose_executor(&args, policy)?;
    build_setting(&args, checked, policy, kind, executor)
}

/// The executor `space eval` runs a policy predicting `target` with when no
/// `--executor` is given: the adapter for a Δp policy, the commands as
/// predicted for a command policy.
pub(crate) fn default_executor(target: ActionTarget) -> ExecutorKind {
    match target {
        ActionTarget::Command => ExecutorKind::Command,
        _ => ExecutorKind::Adapter,
    }
}

/// The executor (`--executor` or the policy's default), checked against the
/// policy and the flags that need a particular one.
fn choose_executor(args: &EvalArgs, policy: &SimPolicy) -> Result<ExecutorKind> {
    let target = Policy::<TaskObs>::target(policy);
    let executor = args.executor.unwrap_or_else(|| default_executor(target));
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
        && !matches!(
            executor,
            ExecutorKind::Adapter | ExecutorKind::AdapterOnline | ExecutorKind::AdapterRls
        )
    {
        usage!("--continuous keeps the adapter across rollouts: use it with --executor adapter, adapter-online or adapter-rls");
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
    Ok(executor)
}

/// `--adapter`'s file against the deployed robot, unit, controller and
/// rate: another robot model, controller or rate is a usage error unless
/// `--allow-adapter-mismatch`; another unit, or a file without provenance
/// (format 1), a warning on stderr.
fn check_adapter_file(args: &EvalArgs, checked: &CheckedFlags) -> Result<()> {
    let Some(path) = &args.adapter else {
        return Ok(());
    };
    let file = AdapterFile::load(path)
        .with_context(|| format!("cannot load the adapter {}", path.display()))?;
    let name = path.display().to_string();
    match file.check_setup(&name, &adapter_setup(checked.robot, &checked.arm)) {
        Ok(SetupCheck::Matches) => {}
        Ok(SetupCheck::OtherUnit { recorded, deployed }) => eprintln!(
            "warning: {name} was calibrated on unit {recorded}; this run is {deployed} \
             (the online update adapts it)"
        ),
        Ok(SetupCheck::NoProvenance) => eprintln!(
            "warning: {name} is {} (format {}): its robot, controller and rate cannot be checked",
            file.origin(),
            file.format()
        ),
        Err(e @ space_core::Error::AdapterMismatch { .. }) => {
            if args.allow_adapter_mismatch {
                eprintln!("warning: {e} (--allow-adapter-mismatch: using it anyway)");
            } else {
                usage!("{e} (use --allow-adapter-mismatch to use it anyway)");
            }
        }
        Err(e) => return Err(e.into()),
    }
    Ok(())
}

/// `--execute` in `run.json` as the number of actions executed (4 when not
/// given), as before the flag became optional, so earlier runs still match.
fn execute_or_default<S: serde::Serializer>(
    execute: &Option<usize>,
    s: S,
) -> std::result::Result<S::Ok, S::Error> {
    s.serialize_u64(execute.unwrap_or(ExecParams::default().execute) as u64)
}

/// `--ensemble-decay`: the decay of temporal ensembling, or `None` (`off`;
/// `null` in `run.json`).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
#[serde(transparent)]
pub(crate) struct Ensemble(pub(crate) Option<f64>);

pub(crate) fn parse_ensemble_decay(s: &str) -> std::result::Result<Ensemble, String> {
    if s.eq_ignore_ascii_case("off") {
        return Ok(Ensemble(None));
    }
    match s.parse::<f64>() {
        Ok(d) if d.is_finite() && d >= 0.0 => Ok(Ensemble(Some(d))),
        _ => Err(format!(
            "`{s}` is neither `off` nor a decay >= 0 (ACT uses 0.01)"
        )),
    }
}

/// The evaluation setting, with `--execute` checked against the policy's
/// chunk length.
fn build_setting(
    args: &EvalArgs,
    checked: CheckedFlags,
    policy: &SimPolicy,
    kind: TaskKind,
    executor: ExecutorKind,
) -> Result<EvalSetting> {
    let horizon = Policy::<TaskObs>::horizon(policy);
    let exec = ExecParams {
        execute: args.execute.unwrap_or(ExecParams::default().execute),
        ensemble_decay: args.ensemble_decay.and_then(|e| e.0),
    };
    if let Err(e) = exec.check(horizon, executor.mode()) {
        let flag = match e {
            space_core::Error::InvalidParameter {
                name: "ensemble_decay",
                ..
            } => "--ensemble-decay",
            _ => "--execute",
        };
        usage!("{flag}: {e}");
    }
    Ok(EvalSetting {
        robot: checked.robot,
        arm: checked.arm,
        task: TaskConfig {
            object_mass: args.object_mass_kg,
            ..TaskConfig::new(kind)
        },
        executor,
        exec,
        calib: checked.calib,
        calib_seed: args.calib_seed,
        adapter: ValidAdapterParams::default(),
        rollouts: args.rollouts,
        seed: args.seed,
        continuous: args.continuous,
        trace: args.trace,
        adapter_file: args.adapter.clone(),
        faults: checked.faults,
        layouts: engine::LayoutSet::Evaluation,
        record: args.record,
    })
}

/// Evaluate this shard's rollouts behind a progress bar and write the results.
fn evaluate_and_write(
    args: &EvalArgs,
    setting: &EvalSetting,
    policy: &SimPolicy,
    shard: Shard,
) -> Result<()> {
    args.out
        .resolve("eval", args, &["json", "threads", "shard"])?;
    let pool = thread_pool(args.threads)?;
    let n = shard.indices(args.rollouts).len() as u64;
    let pb = spinner(n, "evaluating");
    // traced always, for paths.svg; the traces stay in results.json only
    // with --trace
    let traced = EvalSetting {
        trace: true,
        ..setting.clone()
    };
    let mut outcome = match &args.live {
        Some(addr) => {
            let mut live = pb.suspend(|| crate::live::Live::start(addr, args.live_speed))?;
            let o = pool.install(|| {
                engine::evaluate_watched(&traced, policy, shard, &|| pb.inc(1), Some(&mut live))
            })?;
            live.finish();
            o
        }
        None => pool.install(|| engine::evaluate(&traced, policy, shard, &|| pb.inc(1)))?,
    };
    pb.finish_and_clear();
    let plots = draw_paths(args.out.dir()?, &outcome)?;
    let recordings = if setting.record > 0 {
        let path = args.out.dir()?.join(crate::foxglove::ROLLOUTS_MCAP);
        crate::foxglove::write_rollouts(&path, &outcome)?;
        vec![crate::foxglove::ROLLOUTS_MCAP.to_string()]
    } else {
        vec![]
    };
    for o in &mut outcome.outcomes {
        o.scene_trace = None;
    }
    if !setting.trace {
        outcome.setting.trace = false;
        for o in &mut outcome.outcomes {
            o.bias_trace = Vec::new();
            o.gripper_trace = Vec::new();
            o.path_trace = Vec::new();
        }
    }
    let results = EvalResults {
        args: serde_json::to_value(args)?,
        shard,
        summary: EvalSummary::of(&outcome),
        eval: outcome,
        plots,
        recordings,
    };
    write_results(args.out.dir()?, &results, args.json)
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
