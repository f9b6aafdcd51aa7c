//! `space reproduce`: every row of SPEC §4 in simulation with the protocol of
//! SPEC §6, a `report.md` with the paper's numbers beside the simulated ones
//! and a verdict per claim, SVG plots and `results.json`.
//!
//! Every intermediate product (dataset, checkpoint, evaluation, replay) is
//! cached under the output folder with the configuration that made it, so a
//! killed run resumes where it stopped and a finished one re-renders the
//! report in seconds. Files are written atomically.

use crate::exp::{self, EvalOutcome, EvalSetting, ExecutorKind, Shard, SimPolicy};
use crate::replay::{record_teleop_episodes, replay_on};
use crate::sim::Robot;
use crate::usage;
use anyhow::{Context, Result};
use clap::Args;
use indicatif::ProgressBar;
use rand::SeedableRng;
use serde::{de::DeserializeOwned, Deserialize, Serialize};
use space_core::calib::{CalibParams, CalibPattern};
use space_core::dataset::{read_episodes, Episode};
use space_core::exec::ExecParams;
use space_core::{ActionTarget, Arm, CartesianDelta, Pose, Vec6};
use space_policy::{Source as TrainSource, TrainConfig, Trainer};
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::tasks::record::{record, Fleet, RecordConfig, Source};
use space_sim::tasks::rollout::SuccessRate;
use space_sim::tasks::{TaskConfig, TaskKind};
use space_sim::FaultPlan;
use space_sim::HardwareUnit;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

/// Options of `space reproduce`.
#[derive(Debug, Args, Serialize)]
pub(crate) struct ReproduceArgs {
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
    #[arg(long = "only", value_parser = clap::builder::PossibleValuesParser::new(EXPERIMENTS))]
    only: Vec<String>,
    #[arg(long, help = crate::flags::help("Override the rollouts per condition", &crate::eval::ROLLOUTS))]
    rollouts: Option<usize>,
    #[arg(long, help = crate::flags::help("Override the number of training seeds", &crate::train::TRAINING_SEEDS))]
    seeds: Option<usize>,
    /// Base seed of everything.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    #[arg(long, help = crate::flags::help("Worker threads; default: all cores", &space_core::range::WORKER_THREADS))]
    threads: Option<usize>,
    /// Run only shard i of n of the experiments, e.g. `0/4`; combine the
    /// output folders with `space merge`.
    #[arg(long)]
    shard: Option<String>,
    /// Output folder (report.md, results.json, plots/, cache/).
    #[arg(long, default_value = "out/reproduce")]
    out: PathBuf,
    /// Print results.json on stdout.
    #[arg(long)]
    json: bool,
}

/// Counts and budgets of a preset.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Preset {
    pub(crate) name: String,
    pub(crate) rollouts: usize,
    pub(crate) ablation_rollouts: usize,
    pub(crate) seeds: usize,
    pub(crate) epochs: usize,
    pub(crate) steps_per_epoch: usize,
    pub(crate) unit_demos: usize,
    pub(crate) cotrain_fr3: usize,
    pub(crate) cotrain_ur5: usize,
    pub(crate) cotrain_tasks: Vec<TaskKind>,
    pub(crate) zero_shot_ur5: usize,
    pub(crate) hand: usize,
    pub(crate) hand_fr3: usize,
    pub(crate) fleet_units: usize,
    pub(crate) fleet_demos: usize,
    pub(crate) many_tasks: Vec<TaskKind>,
    pub(crate) replay_episodes: usize,
}

impl Preset {
    pub(crate) fn quick() -> Self {
        Self {
            name: "quick".into(),
            rollouts: 20,
            ablation_rollouts: 20,
            seeds: 1,
            epochs: 100,
            steps_per_epoch: 32,
            unit_demos: 50,
            cotrain_fr3: 20,
            cotrain_ur5: 100,
            cotrain_tasks: vec![TaskKind::Stack],
            zero_shot_ur5: 100,
            hand: 150,
            hand_fr3: 10,
            fleet_units: 10,
            fleet_demos: 60,
            many_tasks: vec![TaskKind::MarkerToCup],
            replay_episodes: 5,
        }
    }

    pub(crate) fn smoke() -> Self {
        Self {
            name: "smoke".into(),
            rollouts: 2,
            ablation_rollouts: 2,
            seeds: 1,
            epochs: 2,
            steps_per_epoch: 2,
            unit_demos: 3,
            cotrain_fr3: 2,
            cotrain_ur5: 2,
            cotrain_tasks: vec![TaskKind::Stack],
            zero_shot_ur5: 2,
            hand: 2,
            hand_fr3: 2,
            fleet_units: 2,
            fleet_demos: 2,
            many_tasks: vec![TaskKind::MarkerToCup],
            replay_episodes: 1,
        }
    }

    pub(crate) fn full() -> Self {
        Self {
            name: "full".into(),
            rollouts: 50,
            ablation_rollouts: 20,
            seeds: 3,
            epochs: 200,
            steps_per_epoch: 32,
            unit_demos: 50,
            cotrain_fr3: 20,
            cotrain_ur5: 250,
            cotrain_tasks: vec![TaskKind::Stack, TaskKind::MarkerToCup, TaskKind::PnpBowl],
            zero_shot_ur5: 250,
            hand: 550,
            hand_fr3: 10,
            fleet_units: 20,
            fleet_demos: 200,
            many_tasks: vec![TaskKind::MarkerToCup, TaskKind::MarkerFromCup],
            replay_episodes: 10,
        }
    }
}

/// All experiment ids, in report order.
pub(crate) const EXPERIMENTS: [&str; 13] = [
    "replay",
    "calib-traj",
    "cotrain",
    "zero-shot",
    "hand",
    "unit",
    "many-units",
    "rate",
    "payload",
    "kp",
    "raw",
    "ablation",
    "alternatives",
];

/// One line of an experiment's table.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Row {
    pub(crate) condition: String,
    pub(crate) paper: String,
    pub(crate) sim: String,
}

/// One claim and its verdict.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Claim {
    pub(crate) claim: String,
    pub(crate) rule: String,
    pub(crate) measured: String,
    pub(crate) reproduced: bool,
}

/// One experiment's results.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Experiment {
    pub(crate) id: String,
    pub(crate) title: String,
    pub(crate) protocol: String,
    pub(crate) rows: Vec<Row>,
    pub(crate) claims: Vec<Claim>,
    /// Plot files, relative to the output folder.
    pub(crate) plots: Vec<String>,
    /// Every number, by name.
    pub(crate) numbers: serde_json::Map<String, serde_json::Value>,
    pub(crate) wall_s: f64,
}

/// What `reproduce` writes to results.json.
#[derive(Debug, Serialize, Deserialize)]
pub(crate) struct ReproduceResults {
    pub(crate) preset: Preset,
    pub(crate) seed: u64,
    pub(crate) shard: Shard,
    pub(crate) machine: String,
    pub(crate) date: String,
    pub(crate) wall_s: f64,
    pub(crate) experiments: Vec<Experiment>,
}

/// Pooled success over training seeds, with per-seed rates.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct Pooled {
    pub(crate) rate: SuccessRate,
    pub(crate) per_seed: Vec<f64>,
    pub(crate) median_completion_s: Option<f64>,
}

impl Pooled {
    fn of(evals: &[EvalOutcome]) -> Self {
        let all: Vec<_> = evals
            .iter()
            .flat_map(|e| e.outcomes.iter().cloned())
            .collect();
        Self {
            rate: SuccessRate::of(&all),
            per_seed: evals
                .iter()
                .map(|e| SuccessRate::of(&e.outcomes).rate)
                .collect(),
            median_completion_s: space_sim::tasks::rollout::median_completion_s(&all),
        }
    }

    fn pct(&self) -> f64 {
        100.0 * self.rate.rate
    }

    fn show(&self) -> String {
        let r = &self.rate;
        let seeds = if self.per_seed.len() > 1 {
            format!(
                " (seeds {})",
                self.per_seed
                    .iter()
                    .map(|v| format!("{:.0}", 100.0 * v))
                    .collect::<Vec<_>>()
                    .join("/")
            )
        } else {
            String::new()
        };
        format!(
            "{:.0} % [{:.0}–{:.0}] of {}{seeds}",
            100.0 * r.rate,
            100.0 * r.ci_low,
            100.0 * r.ci_high,
            r.trials
        )
    }
}

/// A training source for a cached model.
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
struct SourceSpec {
    dataset: PathBuf,
    target: ActionTarget,
    mask: bool,
}

struct Ctx {
    out: PathBuf,
    preset: Preset,
    seed: u64,
    threads: usize,
    pool: rayon::ThreadPool,
    pb: ProgressBar,
    exp: String,
}

fn read_json<T: DeserializeOwned>(path: &Path) -> Option<T> {
    let text = std::fs::read_to_string(path).ok()?;
    serde_json::from_str(&text).ok()
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create folder {}", dir.display()))?;
    }
    let text = serde_json::to_string_pretty(value)?;
    space_core::util::write_atomic(path, text.as_bytes())
        .with_context(|| format!("cannot write {}", path.display()))
}

impl Ctx {
    fn status(&self, what: &str) {
        self.pb.set_message(format!("[{}] {what}", self.exp));
    }

    /// Record (or reuse) a dataset.
    fn dataset(&self, key: &str, config: RecordConfig) -> Result<PathBuf> {
        let dir = self.out.join("cache/data").join(key);
        let file = dir.join("episodes.mcap");
        let cfg = dir.join("config.json");
        let config = RecordConfig {
            threads: self.threads,
            ..config
        };
        let mut key_cfg = config.clone();
        key_cfg.threads = 0;
        if file.exists() && read_json::<RecordConfig>(&cfg).as_ref() == Some(&key_cfg) {
            return Ok(file);
        }
        self.status(&format!("recording {key}"));
        let (episodes, stats) = record(&config)?;
        if episodes.len() < config.episodes {
            anyhow::bail!(
                "recording {key}: the expert succeeded on {} of {} attempts only",
                stats.succeeded,
                stats.attempted
            );
        }
        std::fs::create_dir_all(&dir)?;
        space_core::dataset::write_episodes(&file, &episodes)?;
        write_json(&cfg, &key_cfg)?;
        Ok(file)
    }

    /// Train (or reuse) a model.
    fn model(&self, key: &str, sources: &[SourceSpec], seed: u64) -> Result<PathBuf> {
        let dir = self.out.join("cache/models").join(format!("{key}-s{seed}"));
        let model = dir.join("model");
        let cfg_path = dir.join("config.json");
        let config = TrainConfig {
            epochs: self.preset.epochs,
            steps_per_epoch: Some(self.preset.steps_per_epoch),
            seed,
            threads: self.threads,
            ..Default::default()
        };
        let key_json = serde_json::json!({ "sources": sources, "config": config });
        if model.join("model.json").exists()
            && read_json::<serde_json::Value>(&cfg_path).as_ref() == Some(&key_json)
        {
            return Ok(model);
        }
        self.status(&format!("training {key} (seed {seed})"));
        let mut train_sources = Vec::new();
        for s in sources {
            let eps = read_episodes(&s.dataset)?;
            train_sources.push(
                TrainSource::new(
                    s.dataset
                        .parent()
                        .and_then(|p| p.file_name())
                        .map(|n| n.to_string_lossy().into_owned())
                        .unwrap_or_default(),
                    eps,
                )
                .with_target(s.target)
                .with_proprio_mask(s.mask),
            );
        }
        let mut trainer = Trainer::new(config, train_sources)?;
        trainer.train()?;
        std::fs::create_dir_all(&dir)?;
        trainer.save_checkpoint(&model)?;
        write_json(&cfg_path, &key_json)?;
        Ok(model)
    }

    /// Evaluate (or reuse) a model under a setting.
    fn eval(&self, key: &str, model: &Path, setting: &EvalSetting) -> Result<EvalOutcome> {
        let path = self.out.join("cache/evals").join(format!("{key}.json"));
        #[derive(Serialize, Deserialize)]
        struct Cached {
            model: PathBuf,
            outcome: EvalOutcome,
        }
        if let Some(c) = read_json::<Cached>(&path) {
            if c.model == model
                && serde_json::to_value(&c.outcome.setting)? == serde_json::to_value(setting)?
            {
                return Ok(c.outcome);
            }
        }
        self.status(&format!("evaluating {key}"));
        let policy = SimPolicy::load(model)?;
        let outcome = self
            .pool
            .install(|| exp::evaluate(setting, &policy, Shard::default(), &|| {}))?;
        write_json(
            &path,
            &Cached {
                model: model.to_path_buf(),
                outcome: outcome.clone(),
            },
        )?;
        Ok(outcome)
    }

    /// Evaluate one model per training seed; pooled result.
    fn eval_seeds(&self, key: &str, models: &[PathBuf], setting: &EvalSetting) -> Result<Pooled> {
        let mut evals = Vec::new();
        for (s, m) in models.iter().enumerate() {
            evals.push(self.eval(&format!("{key}-s{s}"), m, setting)?);
        }
        Ok(Pooled::of(&evals))
    }

    fn models(&self, key: &str, sources: &[SourceSpec]) -> Result<Vec<PathBuf>> {
        (0..self.preset.seeds as u64)
            .map(|s| self.model(key, sources, self.seed.wrapping_add(s)))
            .collect()
    }

    fn setting(&self, robot: Robot, task: TaskKind, executor: ExecutorKind) -> EvalSetting {
        EvalSetting {
            robot,
            arm: ArmSpec {
                plant: PlantKind::Rapier,
                config: space_sim::arm::SimArmConfig::seeded(self.seed),
                unit: Some(match robot {
                    Robot::Fr3 => HardwareUnit::fr3_unit_1(),
                    Robot::Ur5 => HardwareUnit::ur5_unit_1(),
                }),
                ..Default::default()
            },
            task: TaskConfig::new(task),
            executor,
            exec: ExecParams::default(),
            calib: space_core::calib::ValidCalibParams::default(),
            calib_seed: self.seed.wrapping_add(77),
            adapter: space_core::ValidAdapterParams::default(),
            rollouts: self.preset.rollouts,
            seed: self.seed.wrapping_add(100_000),
            continuous: false,
            trace: false,
            adapter_file: None,
            faults: FaultPlan::default(),
        }
    }

    fn record_config(
        &self,
        task: TaskKind,
        source: Source,
        episodes: usize,
        seed: u64,
    ) -> RecordConfig {
        RecordConfig {
            task: TaskConfig::new(task),
            source,
            arm: ArmSpec {
                plant: PlantKind::Rapier,
                ..Default::default()
            },
            episodes,
            seed: self.seed.wrapping_add(seed),
            ..Default::default()
        }
    }
}

fn src(dataset: &Path, target: ActionTarget, mask: bool) -> SourceSpec {
    SourceSpec {
        dataset: dataset.to_path_buf(),
        target,
        mask,
    }
}

const DELTA: ActionTarget = ActionTarget::StateDelta;
const CMD: ActionTarget = ActionTarget::Command;

fn num(map: &mut serde_json::Map<String, serde_json::Value>, key: &str, v: impl Serialize) {
    map.insert(key.into(), serde_json::to_value(v).unwrap_or_default());
}

/// A "SPACE beats the baseline" claim: reproduced when the simulated gap is
/// at least half the paper's (in percentage points).
fn gap_claim(claim: &str, space: &Pooled, base: &Pooled, paper_gap_pp: f64) -> Claim {
    let gap = space.pct() - base.pct();
    Claim {
        claim: claim.into(),
        rule: format!(
            "SPACE − baseline ≥ ½ × the paper's gap ({:.0} pp)",
            paper_gap_pp / 2.0
        ),
        measured: format!(
            "{:+.0} pp ({:.0} % vs {:.0} %)",
            gap,
            space.pct(),
            base.pct()
        ),
        reproduced: gap >= paper_gap_pp / 2.0,
    }
}

fn row(condition: &str, paper: &str, sim: String) -> Row {
    Row {
        condition: condition.into(),
        paper: paper.into(),
        sim,
    }
}

fn unit_dataset(ctx: &Ctx) -> Result<PathBuf> {
    ctx.dataset(
        "fr3-unit1-pnp-box",
        ctx.record_config(TaskKind::PnpBox, Source::Fr3, ctx.preset.unit_demos, 0),
    )
}

/// The unit-1 Δp and command policies (pnp-box, FR3 unit 1).
fn unit_models(ctx: &Ctx) -> Result<(Vec<PathBuf>, Vec<PathBuf>)> {
    let data = unit_dataset(ctx)?;
    Ok((
        ctx.models("unit1-delta", &[src(&data, DELTA, false)])?,
        ctx.models("unit1-command", &[src(&data, CMD, false)])?,
    ))
}

fn new_experiment(id: &str, title: &str, protocol: String) -> Experiment {
    Experiment {
        id: id.into(),
        title: title.into(),
        protocol,
        rows: vec![],
        claims: vec![],
        plots: vec![],
        numbers: Default::default(),
        wall_s: 0.0,
    }
}

fn mean(v: impl Iterator<Item = f64>) -> f64 {
    let (s, n) = v.fold((0.0, 0usize), |(s, n), x| (s + x, n + 1));
    if n == 0 {
        f64::NAN
    } else {
        s / n as f64
    }
}

fn exp_replay(ctx: &Ctx) -> Result<Experiment> {
    let n = ctx.preset.replay_episodes;
    let mut e = new_experiment(
        "replay",
        "Replay tracking: recorded commands vs Δp + adapter",
        format!(
            "{n} teleoperated waypoint episodes per source, replayed from the home pose on the \
             target by their commands (open loop) and by their state deltas through an adapter \
             calibrated on the target (M × K = 10 × 50, LMS μ = 0.2). Error: mean TCP position \
             error relative to the start."
        ),
    );
    let path = ctx.out.join("cache/replay.json");
    #[derive(Serialize, Deserialize)]
    struct R {
        n: usize,
        seed: u64,
        ur5_on_fr3: (f64, f64),
        u1_on_u1: (f64, f64),
        u1_on_u2: (f64, f64),
    }
    let r = match read_json::<R>(&path).filter(|r| r.n == n && r.seed == ctx.seed) {
        Some(r) => r,
        None => {
            ctx.status("recording and replaying teleop episodes");
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ctx.seed);
            let ur5 = record_teleop_episodes(
                Robot::Ur5,
                &HardwareUnit::ur5_unit_1(),
                PlantKind::Rapier,
                n,
                5,
                ctx.seed,
                &mut rng,
                &|| {},
            )?;
            let fr3 = record_teleop_episodes(
                Robot::Fr3,
                &HardwareUnit::fr3_unit_1(),
                PlantKind::Rapier,
                n,
                5,
                ctx.seed,
                &mut rng,
                &|| {},
            )?;
            let spec = |unit: HardwareUnit| ArmSpec {
                unit: Some(unit),
                plant: PlantKind::Rapier,
                config: space_sim::arm::SimArmConfig::seeded(ctx.seed.wrapping_add(9)),
                ..Default::default()
            };
            let avg = |res: &[crate::replay::EpisodeResult]| {
                (
                    mean(res.iter().map(|r| r.commands.mean_pos_mm)),
                    mean(res.iter().map(|r| r.deltas_adapter.mean_pos_mm)),
                )
            };
            let calib = CalibParams::default();
            let (a, _) = replay_on(
                Robot::Fr3,
                &spec(HardwareUnit::fr3_unit_1()),
                &ur5,
                &calib,
                &mut rng,
                &|| {},
            )?;
            let (b, _) = replay_on(
                Robot::Fr3,
                &spec(HardwareUnit::fr3_unit_1()),
                &fr3,
                &calib,
                &mut rng,
                &|| {},
            )?;
            let (c, _) = replay_on(
                Robot::Fr3,
                &spec(HardwareUnit::fr3_unit_2()),
                &fr3,
                &calib,
                &mut rng,
                &|| {},
            )?;
            let r = R {
                n,
                seed: ctx.seed,
                ur5_on_fr3: avg(&a),
                u1_on_u1: avg(&b),
                u1_on_u2: avg(&c),
            };
            write_json(&path, &r)?;
            r
        }
    };
    e.rows.push(row(
        "UR5 → FR3: commands",
        "116–170 mm",
        format!("{:.1} mm", r.ur5_on_fr3.0),
    ));
    e.rows.push(row(
        "UR5 → FR3: Δp + adapter",
        "15–20 mm",
        format!("{:.1} mm", r.ur5_on_fr3.1),
    ));
    e.rows.push(row(
        "FR3 unit 1 → unit 1: commands",
        "6.3 mm",
        format!("{:.1} mm", r.u1_on_u1.0),
    ));
    e.rows.push(row(
        "FR3 unit 1 → unit 2: commands",
        "32.6 mm",
        format!("{:.1} mm", r.u1_on_u2.0),
    ));
    e.rows.push(row(
        "FR3 unit 1 → unit 2: Δp + adapter",
        "much lower than commands",
        format!("{:.1} mm", r.u1_on_u2.1),
    ));
    let ratio = r.ur5_on_fr3.0 / r.ur5_on_fr3.1;
    e.claims.push(Claim {
        claim: "UR5 trajectories replay on the FR3 far better as Δp + adapter than as commands"
            .into(),
        rule: "commands' error ≥ 3 × the adapter's (paper: ≈ 7×)".into(),
        measured: format!("{ratio:.1}×"),
        reproduced: ratio >= 3.0,
    });
    let grow = r.u1_on_u2.0 / r.u1_on_u1.0;
    let gain = r.u1_on_u2.0 / r.u1_on_u2.1;
    e.claims.push(Claim {
        claim: "commands from unit 1 track worse on unit 2; Δp + adapter much better".into(),
        rule: "unit-2 command error ≥ 2 × unit-1's (paper 5.2×) and ≥ 2 × the adapter's".into(),
        measured: format!("{grow:.1}× unit 1's, {gain:.1}× the adapter's"),
        reproduced: grow >= 2.0 && gain >= 2.0,
    });
    num(&mut e.numbers, "ur5_on_fr3_mm", r.ur5_on_fr3);
    num(&mut e.numbers, "unit1_on_unit1_mm", r.u1_on_u1);
    num(&mut e.numbers, "unit1_on_unit2_mm", r.u1_on_u2);
    let plot = "plots/replay.svg";
    crate::plot::bars(
        &ctx.out.join(plot),
        "Replay tracking error (mean TCP position error)",
        "mm",
        (r.ur5_on_fr3.0.max(r.u1_on_u2.0) * 1.15).max(1.0),
        &[
            bar("UR5→FR3 commands", r.ur5_on_fr3.0, None, 1),
            bar("UR5→FR3 Δp + adapter", r.ur5_on_fr3.1, None, 0),
            bar("unit 1→1 commands", r.u1_on_u1.0, None, 2),
            bar("unit 1→2 commands", r.u1_on_u2.0, None, 1),
            bar("unit 1→2 Δp + adapter", r.u1_on_u2.1, None, 0),
        ],
    )?;
    e.plots.push(plot.into());
    let trace = replay_trace(ctx)?;
    let plot = "plots/replay-trace.svg";
    let series = |k: usize| -> Vec<(f64, f64)> {
        trace[k]
            .iter()
            .enumerate()
            .map(|(t, v)| (t as f64 / 15.0, v * 1e3))
            .collect()
    };
    crate::plot::lines(
        &ctx.out.join(plot),
        "A UR5 teleop episode replayed on the FR3: position error over time",
        "time, s",
        "TCP position error, mm",
        &[
            ("Δp + adapter".into(), series(1)),
            ("commands".into(), series(0)),
        ],
    )?;
    e.plots.push(plot.into());
    Ok(e)
}

/// Per-step position error of one UR5 teleop episode replayed on FR3 unit 1
/// by its commands and by Δp + adapter (cached).
fn replay_trace(ctx: &Ctx) -> Result<[Vec<f64>; 2]> {
    let path = ctx.out.join("cache/replay-trace.json");
    if let Some((seed, t)) = read_json::<(u64, [Vec<f64>; 2])>(&path) {
        if seed == ctx.seed {
            return Ok(t);
        }
    }
    ctx.status("tracking trace");
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ctx.seed.wrapping_add(3));
    let eps = record_teleop_episodes(
        Robot::Ur5,
        &HardwareUnit::ur5_unit_1(),
        PlantKind::Rapier,
        1,
        5,
        ctx.seed,
        &mut rng,
        &|| {},
    )?;
    let spec = ArmSpec {
        unit: Some(HardwareUnit::fr3_unit_1()),
        plant: PlantKind::Rapier,
        config: space_sim::arm::SimArmConfig::seeded(ctx.seed.wrapping_add(9)),
        ..Default::default()
    };
    let (_, mut adapter) = replay_on(
        Robot::Fr3,
        &spec,
        &eps[..0],
        &CalibParams::default(),
        &mut rng,
        &|| {},
    )?;
    let mut arm = space_sim::robots::fr3(&spec)?;
    let home = nalgebra::SVector::<f64, 7>::from(space_sim::arm::FR3_HOME);
    let recorded: Vec<Pose> = eps[0].poses().copied().collect();
    arm.reset(&home)?;
    let c = space_sim::replay::replay_commands_poses(&mut arm, &eps[0])?;
    arm.reset(&home)?;
    let d = space_sim::replay::replay_deltas_poses(&mut arm, &eps[0], &mut adapter)?;
    let t = [
        space_sim::replay::tracking_error_trace(&recorded, &c),
        space_sim::replay::tracking_error_trace(&recorded, &d),
    ];
    write_json(&path, &(ctx.seed, &t))?;
    Ok(t)
}

fn bar(label: &str, value: f64, interval: Option<(f64, f64)>, group: usize) -> crate::plot::Bar {
    crate::plot::Bar {
        label: label.into(),
        value,
        interval,
        group,
    }
}

fn rate_bar(label: &str, p: &Pooled, group: usize) -> crate::plot::Bar {
    bar(
        label,
        p.pct(),
        Some((100.0 * p.rate.ci_low, 100.0 * p.rate.ci_high)),
        group,
    )
}

fn success_plot(ctx: &Ctx, e: &mut Experiment, bars: &[crate::plot::Bar]) -> Result<()> {
    let plot = format!("plots/{}.svg", e.id);
    crate::plot::bars(
        &ctx.out.join(&plot),
        &format!("{} — success rate (95 % CI)", e.title),
        "success, %",
        100.0,
        bars,
    )?;
    e.plots.push(plot);
    Ok(())
}

fn exp_calib_traj(ctx: &Ctx) -> Result<Experiment> {
    let n = ctx.preset.replay_episodes;
    let mut e = new_experiment(
        "calib-traj",
        "Calibration trajectories",
        format!(
            "{n} teleop episodes from FR3 unit 1 replayed as Δp + adapter on unit 2, the adapter \
             calibrated with the random (appendix B), circle or square motion (10 × 50 ticks each)."
        ),
    );
    let path = ctx.out.join("cache/calib-traj.json");
    let errs: Vec<f64> =
        match read_json::<(usize, u64, Vec<f64>)>(&path).filter(|r| r.0 == n && r.1 == ctx.seed) {
            Some(r) => r.2,
            None => {
                ctx.status("calibration-trajectory ablation");
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ctx.seed.wrapping_add(1));
                let fr3 = record_teleop_episodes(
                    Robot::Fr3,
                    &HardwareUnit::fr3_unit_1(),
                    PlantKind::Rapier,
                    n,
                    5,
                    ctx.seed,
                    &mut rng,
                    &|| {},
                )?;
                let spec = ArmSpec {
                    unit: Some(HardwareUnit::fr3_unit_2()),
                    plant: PlantKind::Rapier,
                    config: space_sim::arm::SimArmConfig::seeded(ctx.seed.wrapping_add(9)),
                    ..Default::default()
                };
                let mut out = Vec::new();
                for pattern in [
                    CalibPattern::Random,
                    CalibPattern::Circle,
                    CalibPattern::Square,
                ] {
                    let calib = CalibParams {
                        pattern,
                        ..Default::default()
                    };
                    let (res, _) = replay_on(Robot::Fr3, &spec, &fr3, &calib, &mut rng, &|| {})?;
                    out.push(mean(res.iter().map(|r| r.deltas_adapter.mean_pos_mm)));
                }
                write_json(&path, &(n, ctx.seed, out.clone()))?;
                out
            }
        };
    for (name, paper, v) in [
        ("random", "6.39 mm", errs[0]),
        ("circle", "66.96 mm", errs[1]),
        ("square", "143.94 mm", errs[2]),
    ] {
        e.rows.push(row(name, paper, format!("{v:.1} mm")));
    }
    e.claims.push(Claim {
        claim:
            "the random calibration motion gives the lowest replay error (random < circle < square)"
                .into(),
        rule: "random < circle and random < square".into(),
        measured: format!("{:.1} / {:.1} / {:.1} mm", errs[0], errs[1], errs[2]),
        reproduced: errs[0] < errs[1] && errs[0] < errs[2],
    });
    num(
        &mut e.numbers,
        "replay_error_mm_random_circle_square",
        &errs,
    );
    let plot = "plots/calib-traj.svg";
    crate::plot::bars(
        &ctx.out.join(plot),
        "Replay error on unit 2 by calibration motion",
        "mm",
        (errs.iter().cloned().fold(0.0, f64::max) * 1.15).max(1.0),
        &[
            bar("random", errs[0], None, 0),
            bar("circle", errs[1], None, 2),
            bar("square", errs[2], None, 1),
        ],
    )?;
    e.plots.push(plot.into());
    Ok(e)
}

fn exp_cotrain(ctx: &Ctx) -> Result<Experiment> {
    let p = &ctx.preset;
    let mut e = new_experiment(
        "cotrain",
        "UR5 + FR3 co-training",
        format!(
            "Per task: {} FR3 + {} UR5 demos. SPACE: Δp from both, balanced 50/50, UR5 proprio \
             masked, deployed through the adapter on FR3 unit 1. Baselines: command co-training \
             (same data and masking), FR3-only Δp + adapter ({} demos).",
            p.cotrain_fr3, p.cotrain_ur5, p.cotrain_fr3
        ),
    );
    let (mut sp, mut cm, mut fo) = (vec![], vec![], vec![]);
    let mut bars = vec![];
    for (k, &task) in p.cotrain_tasks.iter().enumerate() {
        let t = task.name();
        let fr3 = ctx.dataset(
            &format!("fr3-{t}"),
            ctx.record_config(task, Source::Fr3, p.cotrain_fr3, 1000 + k as u64 * 10_000),
        )?;
        let ur5 = ctx.dataset(
            &format!("ur5-{t}"),
            ctx.record_config(task, Source::Ur5, p.cotrain_ur5, 2000 + k as u64 * 10_000),
        )?;
        let m_sp = ctx.models(
            &format!("cotrain-{t}-delta"),
            &[src(&fr3, DELTA, false), src(&ur5, DELTA, true)],
        )?;
        let m_cm = ctx.models(
            &format!("cotrain-{t}-command"),
            &[src(&fr3, CMD, false), src(&ur5, CMD, true)],
        )?;
        let m_fo = ctx.models(&format!("fr3only-{t}-delta"), &[src(&fr3, DELTA, false)])?;
        let s = ctx.eval_seeds(
            &format!("cotrain-{t}-space"),
            &m_sp,
            &ctx.setting(Robot::Fr3, task, ExecutorKind::Adapter),
        )?;
        let c = ctx.eval_seeds(
            &format!("cotrain-{t}-command"),
            &m_cm,
            &ctx.setting(Robot::Fr3, task, ExecutorKind::Command),
        )?;
        let f = ctx.eval_seeds(
            &format!("fr3only-{t}-space"),
            &m_fo,
            &ctx.setting(Robot::Fr3, task, ExecutorKind::Adapter),
        )?;
        e.rows
            .push(row(&format!("{t}: SPACE co-train"), "", s.show()));
        e.rows
            .push(row(&format!("{t}: command co-train"), "", c.show()));
        e.rows
            .push(row(&format!("{t}: FR3-only (SPACE)"), "", f.show()));
        bars.push(rate_bar(&format!("{t} SPACE co-train"), &s, 0));
        bars.push(rate_bar(&format!("{t} command co-train"), &c, 1));
        bars.push(rate_bar(&format!("{t} FR3-only"), &f, 2));
        num(&mut e.numbers, &format!("{t}_space"), &s);
        num(&mut e.numbers, &format!("{t}_command"), &c);
        num(&mut e.numbers, &format!("{t}_fr3_only"), &f);
        sp.push(s);
        cm.push(c);
        fo.push(f);
    }
    let avg = |v: &[Pooled]| mean(v.iter().map(Pooled::pct));
    let (s, c, f) = (avg(&sp), avg(&cm), avg(&fo));
    e.rows.push(row(
        "average: SPACE − command",
        "+30 pp",
        format!("{:+.0} pp", s - c),
    ));
    e.claims.push(Claim {
        claim: "SPACE co-training beats command co-training (+30 % average)".into(),
        rule: "average gap ≥ 15 pp".into(),
        measured: format!("{:+.0} pp ({s:.0} % vs {c:.0} %)", s - c),
        reproduced: s - c >= 15.0,
    });
    e.claims.push(Claim {
        claim: "SPACE co-training is above FR3-only training".into(),
        rule: "average SPACE co-train > average FR3-only".into(),
        measured: format!("{s:.0} % vs {f:.0} %"),
        reproduced: s > f,
    });
    success_plot(ctx, &mut e, &bars)?;
    Ok(e)
}

fn exp_zero_shot(ctx: &Ctx) -> Result<Experiment> {
    let p = &ctx.preset;
    let mut e = new_experiment(
        "zero-shot",
        "UR5-only zero-shot (sweep)",
        format!(
            "{} UR5 demos of sweep; Δp and command policies deployed on FR3 unit 1 (SPACE through \
             the adapter calibrated there).",
            p.zero_shot_ur5
        ),
    );
    let ur5 = ctx.dataset(
        "ur5-sweep",
        ctx.record_config(TaskKind::Sweep, Source::Ur5, p.zero_shot_ur5, 3000),
    )?;
    let md = ctx.models("zeroshot-delta", &[src(&ur5, DELTA, false)])?;
    let mc = ctx.models("zeroshot-command", &[src(&ur5, CMD, false)])?;
    let s = ctx.eval_seeds(
        "zeroshot-space",
        &md,
        &ctx.setting(Robot::Fr3, TaskKind::Sweep, ExecutorKind::Adapter),
    )?;
    let c = ctx.eval_seeds(
        "zeroshot-command",
        &mc,
        &ctx.setting(Robot::Fr3, TaskKind::Sweep, ExecutorKind::Command),
    )?;
    e.rows.push(row("SPACE", "92 %", s.show()));
    e.rows.push(row("commands", "0 %", c.show()));
    e.claims.push(gap_claim(
        "UR5-only data transfers zero-shot with SPACE, not with commands",
        &s,
        &c,
        92.0,
    ));
    num(&mut e.numbers, "space", &s);
    num(&mut e.numbers, "command", &c);
    success_plot(
        ctx,
        &mut e,
        &[rate_bar("SPACE", &s, 0), rate_bar("commands", &c, 1)],
    )?;
    Ok(e)
}

fn exp_hand(ctx: &Ctx) -> Result<Experiment> {
    let p = &ctx.preset;
    let task = TaskKind::PnpBox;
    let mut e = new_experiment(
        "hand",
        "Hand-held gripper + FR3 co-training (pnp-box)",
        format!(
            "{} hand-held + {} FR3 demos, proprio masked for all sources; SPACE: Δp from both \
             through the adapter; baseline: FR3 commands + hand Δp as command targets.",
            p.hand, p.hand_fr3
        ),
    );
    let hand = ctx.dataset(
        "hand-pnp-box",
        ctx.record_config(task, Source::HandHeld, p.hand, 4000),
    )?;
    let fr3 = ctx.dataset(
        "fr3-hand-pnp-box",
        ctx.record_config(task, Source::Fr3, p.hand_fr3, 5000),
    )?;
    let md = ctx.models(
        "hand-delta",
        &[src(&fr3, DELTA, true), src(&hand, DELTA, true)],
    )?;
    let mc = ctx.models(
        "hand-command",
        &[src(&fr3, CMD, true), src(&hand, DELTA, true)],
    )?;
    let s = ctx.eval_seeds(
        "hand-space",
        &md,
        &ctx.setting(Robot::Fr3, task, ExecutorKind::Adapter),
    )?;
    let c = ctx.eval_seeds(
        "hand-command",
        &mc,
        &ctx.setting(Robot::Fr3, task, ExecutorKind::Command),
    )?;
    e.rows.push(row("SPACE", "+50 pp over commands", s.show()));
    e.rows.push(row("commands", "", c.show()));
    e.claims.push(gap_claim(
        "hand-held data helps through SPACE (+50 %)",
        &s,
        &c,
        50.0,
    ));
    num(&mut e.numbers, "space", &s);
    num(&mut e.numbers, "command", &c);
    success_plot(
        ctx,
        &mut e,
        &[rate_bar("SPACE", &s, 0), rate_bar("commands", &c, 1)],
    )?;
    Ok(e)
}

fn exp_unit(ctx: &Ctx) -> Result<Experiment> {
    let mut e = new_experiment(
        "unit",
        "Unit 1 → unit 2 (pnp-box)",
        format!(
            "{} demos on FR3 unit 1; evaluated on unit 1 (seen) and unit 2 (unseen), the adapter \
             calibrated on each.",
            ctx.preset.unit_demos
        ),
    );
    let (md, mc) = unit_models(ctx)?;
    let set = |unit: HardwareUnit, ex| {
        let mut s = ctx.setting(Robot::Fr3, TaskKind::PnpBox, ex);
        s.arm.unit = Some(unit);
        s
    };
    let c1 = ctx.eval_seeds(
        "unit1-command",
        &mc,
        &set(HardwareUnit::fr3_unit_1(), ExecutorKind::Command),
    )?;
    let s1 = ctx.eval_seeds(
        "unit1-space",
        &md,
        &set(HardwareUnit::fr3_unit_1(), ExecutorKind::Adapter),
    )?;
    let c2 = ctx.eval_seeds(
        "unit2-command",
        &mc,
        &set(HardwareUnit::fr3_unit_2(), ExecutorKind::Command),
    )?;
    let s2 = ctx.eval_seeds(
        "unit2-space",
        &md,
        &set(HardwareUnit::fr3_unit_2(), ExecutorKind::Adapter),
    )?;
    e.rows.push(row("unit 1: commands", "98 %", c1.show()));
    e.rows.push(row("unit 1: SPACE", "", s1.show()));
    e.rows.push(row("unit 2: commands", "18 %", c2.show()));
    e.rows.push(row("unit 2: SPACE", "84 %", s2.show()));
    e.claims.push(Claim {
        claim: "a command policy collapses on another unit of the same robot".into(),
        rule: "unit-1 − unit-2 command success ≥ 40 pp (½ of the paper's 80)".into(),
        measured: format!("{:.0} % → {:.0} %", c1.pct(), c2.pct()),
        reproduced: c1.pct() - c2.pct() >= 40.0,
    });
    e.claims
        .push(gap_claim("SPACE holds on unit 2", &s2, &c2, 84.0 - 18.0));
    for (k, v) in [
        ("unit1_command", &c1),
        ("unit1_space", &s1),
        ("unit2_command", &c2),
        ("unit2_space", &s2),
    ] {
        num(&mut e.numbers, k, v);
    }
    success_plot(
        ctx,
        &mut e,
        &[
            rate_bar("unit 1 commands", &c1, 1),
            rate_bar("unit 1 SPACE", &s1, 0),
            rate_bar("unit 2 commands", &c2, 1),
            rate_bar("unit 2 SPACE", &s2, 0),
        ],
    )?;
    Ok(e)
}

fn exp_many_units(ctx: &Ctx) -> Result<Experiment> {
    let p = &ctx.preset;
    let mut e = new_experiment(
        "many-units",
        "Many-unit data (DROID-like fleet)",
        format!(
            "{} demos per task from a seeded fleet of {} FR3 units (spread 0.3 around unit 1); \
             deployed on FR3 unit 2, which is outside the fleet.",
            p.fleet_demos, p.fleet_units
        ),
    );
    let mut bars = vec![];
    for (k, &task) in p.many_tasks.iter().enumerate() {
        let t = task.name();
        let mut cfg = ctx.record_config(task, Source::Fr3, p.fleet_demos, 6000 + k as u64 * 10_000);
        cfg.fleet = Some(Fleet {
            units: p.fleet_units,
            spread: 0.3,
            seed: ctx.seed.wrapping_add(11),
        });
        let data = ctx.dataset(&format!("fleet-{t}"), cfg)?;
        let md = ctx.models(&format!("fleet-{t}-delta"), &[src(&data, DELTA, false)])?;
        let mc = ctx.models(&format!("fleet-{t}-command"), &[src(&data, CMD, false)])?;
        let set = |ex| {
            let mut s = ctx.setting(Robot::Fr3, task, ex);
            s.arm.unit = Some(HardwareUnit::fr3_unit_2());
            s
        };
        let s = ctx.eval_seeds(
            &format!("fleet-{t}-space"),
            &md,
            &set(ExecutorKind::Adapter),
        )?;
        let c = ctx.eval_seeds(
            &format!("fleet-{t}-command"),
            &mc,
            &set(ExecutorKind::Command),
        )?;
        e.rows.push(row(&format!("{t}: SPACE"), "", s.show()));
        e.rows.push(row(&format!("{t}: commands"), "", c.show()));
        let paper = if k == 0 { 80.0 } else { 84.0 };
        e.claims.push(gap_claim(
            &format!("{t}: SPACE +{paper:.0} % over commands on fleet data"),
            &s,
            &c,
            paper,
        ));
        bars.push(rate_bar(&format!("{t} SPACE"), &s, 0));
        bars.push(rate_bar(&format!("{t} commands"), &c, 1));
        num(&mut e.numbers, &format!("{t}_space"), &s);
        num(&mut e.numbers, &format!("{t}_command"), &c);
    }
    success_plot(ctx, &mut e, &bars)?;
    Ok(e)
}

fn exp_rate(ctx: &Ctx) -> Result<Experiment> {
    let mut e = new_experiment(
        "rate",
        "Control rate 15 → 30 Hz (pnp-box)",
        "Unit-1 policies (trained at 15 Hz) run at 30 Hz; the adapter recalibrated at 30 Hz."
            .into(),
    );
    let (md, mc) = unit_models(ctx)?;
    let at = |hz: f64, ex| {
        let mut s = ctx.setting(Robot::Fr3, TaskKind::PnpBox, ex);
        s.arm.config.control_rate_hz = hz;
        s
    };
    let c15 = ctx.eval_seeds("unit1-command", &mc, &at(15.0, ExecutorKind::Command))?;
    let s15 = ctx.eval_seeds("unit1-space", &md, &at(15.0, ExecutorKind::Adapter))?;
    let c30 = ctx.eval_seeds("rate30-command", &mc, &at(30.0, ExecutorKind::Command))?;
    let s30 = ctx.eval_seeds("rate30-space", &md, &at(30.0, ExecutorKind::Adapter))?;
    let t = |p: &Pooled| {
        p.median_completion_s
            .map(|t| format!("{t:.1} s"))
            .unwrap_or_else(|| "-".into())
    };
    e.rows.push(row("15 Hz: commands", "", c15.show()));
    e.rows.push(row(
        "15 Hz: SPACE",
        "completion 12.4 s",
        format!("{}, completion {}", s15.show(), t(&s15)),
    ));
    e.rows.push(row("30 Hz: commands", "−48 pp", c30.show()));
    e.rows.push(row(
        "30 Hz: SPACE",
        "success kept, completion 8.1 s",
        format!("{}, completion {}", s30.show(), t(&s30)),
    ));
    e.claims.push(Claim {
        claim: "SPACE keeps its success at 30 Hz".into(),
        rule: "30 Hz SPACE ≥ 15 Hz SPACE − 15 pp".into(),
        measured: format!("{:.0} % → {:.0} %", s15.pct(), s30.pct()),
        reproduced: s30.pct() >= s15.pct() - 15.0,
    });
    let faster = match (s15.median_completion_s, s30.median_completion_s) {
        (Some(a), Some(b)) => Some((a, b)),
        _ => None,
    };
    e.claims.push(Claim {
        claim: "SPACE finishes faster at 30 Hz (12.4 s → 8.1 s)".into(),
        rule: "median completion at 30 Hz ≤ 0.85 × at 15 Hz".into(),
        measured: faster.map_or("no successes".into(), |(a, b)| {
            format!("{a:.1} s → {b:.1} s")
        }),
        reproduced: faster.is_some_and(|(a, b)| b <= 0.85 * a),
    });
    e.claims.push(Claim {
        claim: "commands lose success at 30 Hz (−48 %)".into(),
        rule: "15 Hz − 30 Hz command success ≥ 24 pp".into(),
        measured: format!("{:.0} % → {:.0} %", c15.pct(), c30.pct()),
        reproduced: c15.pct() - c30.pct() >= 24.0,
    });
    for (k, v) in [
        ("hz15_command", &c15),
        ("hz15_space", &s15),
        ("hz30_command", &c30),
        ("hz30_space", &s30),
    ] {
        num(&mut e.numbers, k, v);
    }
    success_plot(
        ctx,
        &mut e,
        &[
            rate_bar("15 Hz commands", &c15, 1),
            rate_bar("15 Hz SPACE", &s15, 0),
            rate_bar("30 Hz commands", &c30, 1),
            rate_bar("30 Hz SPACE", &s30, 0),
        ],
    )?;
    Ok(e)
}

fn exp_payload(ctx: &Ctx) -> Result<Experiment> {
    let mut e = new_experiment(
        "payload",
        "Payload 90 g → 530 g (pnp-box)",
        "Unit-1 policies (trained with the 90 g box) on a 530 g box; the adapter calibrated with \
         an empty gripper, the online update does the rest. Bias trace: adapter b_z per tick, \
         averaged over the SPACE rollouts, aligned at the grasp (first tick with gripper target \
         > 0.5)."
            .into(),
    );
    let (md, mc) = unit_models(ctx)?;
    let heavy = |ex| {
        let mut s = ctx.setting(Robot::Fr3, TaskKind::PnpBox, ex);
        s.task.object_mass = Some(0.53);
        s
    };
    let c = ctx.eval_seeds("payload-command", &mc, &heavy(ExecutorKind::Command))?;
    let mut traced = heavy(ExecutorKind::Adapter);
    traced.trace = true;
    let mut evals = vec![];
    for (k, m) in md.iter().enumerate() {
        evals.push(ctx.eval(&format!("payload-space-s{k}"), m, &traced)?);
    }
    let s = Pooled::of(&evals);
    // b_z aligned at the grasp: mean over rollouts per offset.
    let hz = 15.0;
    let (before, after) = (hz as usize * 2, hz as usize * 4);
    let mut sum = vec![0.0; before + after];
    let mut cnt = vec![0usize; before + after];
    let (mut pre, mut post) = (vec![], vec![]);
    for o in evals.iter().flat_map(|e| &e.outcomes) {
        let Some(g) = o.gripper_trace.iter().position(|&g| g > 0.5) else {
            continue;
        };
        for (k, b) in o.bias_trace.iter().enumerate() {
            let off = k as i64 - g as i64 + before as i64;
            if (0..(before + after) as i64).contains(&off) {
                sum[off as usize] += b[2];
                cnt[off as usize] += 1;
            }
        }
        let bz = |r: std::ops::Range<usize>| {
            mean(o.bias_trace.get(r).unwrap_or(&[]).iter().map(|b| b[2]))
        };
        pre.push(bz(g.saturating_sub(8)..g));
        post.push(bz(g + 15..(g + 45).min(o.bias_trace.len())));
    }
    let trace: Vec<(f64, f64)> = (0..before + after)
        .filter(|&k| cnt[k] > 0)
        .map(|k| {
            (
                (k as f64 - before as f64) / hz,
                1e3 * sum[k] / cnt[k] as f64,
            )
        })
        .collect();
    let rise = 1e3
        * (mean(post.iter().copied().filter(|v| v.is_finite()))
            - mean(pre.iter().copied().filter(|v| v.is_finite())));
    e.rows.push(row("commands", "0 %", c.show()));
    e.rows.push(row("SPACE", "92 %", s.show()));
    e.rows.push(row(
        "adapter b_z, 1–3 s after the grasp − before",
        "rises",
        format!("{rise:+.2} mm"),
    ));
    e.claims.push(gap_claim(
        "SPACE handles a 530 g payload, commands do not",
        &s,
        &c,
        92.0,
    ));
    e.claims.push(Claim {
        claim: "the adapter's z bias rises after the grasp".into(),
        rule: "mean b_z 1–3 s after the grasp − in the 0.5 s before > 0".into(),
        measured: format!("{rise:+.2} mm"),
        reproduced: rise > 0.0,
    });
    num(&mut e.numbers, "command", &c);
    num(&mut e.numbers, "space", &s);
    num(&mut e.numbers, "bias_z_rise_mm", rise);
    num(&mut e.numbers, "bias_z_trace_s_mm", &trace);
    success_plot(
        ctx,
        &mut e,
        &[rate_bar("commands", &c, 1), rate_bar("SPACE", &s, 0)],
    )?;
    let plot = "plots/payload-bias.svg";
    crate::plot::lines(
        &ctx.out.join(plot),
        "Adapter bias b_z around the grasp (530 g box)",
        "time from grasp, s",
        "b_z, mm",
        &[("mean b_z over SPACE rollouts".into(), trace)],
    )?;
    e.plots.push(plot.into());
    Ok(e)
}

fn exp_kp(ctx: &Ctx) -> Result<Experiment> {
    let mut e = new_experiment(
        "kp",
        "Controller stiffness Kp × 0.5 / × 1.5 (pnp-box)",
        "Unit-1 policies with the controller's proportional gains scaled (damping held); the \
         adapter recalibrated at the deployed gains."
            .into(),
    );
    let (md, mc) = unit_models(ctx)?;
    let mut bars = vec![];
    for (scale, pc, ps) in [(0.5, 25.0, 95.0), (1.5, 0.0, 100.0)] {
        let at = |ex| {
            let mut s = ctx.setting(Robot::Fr3, TaskKind::PnpBox, ex);
            s.arm.kp_scale = scale;
            s
        };
        let c = ctx.eval_seeds(
            &format!("kp{scale}-command"),
            &mc,
            &at(ExecutorKind::Command),
        )?;
        let s = ctx.eval_seeds(&format!("kp{scale}-space"), &md, &at(ExecutorKind::Adapter))?;
        e.rows.push(row(
            &format!("Kp × {scale}: commands"),
            &format!("{pc:.0} %"),
            c.show(),
        ));
        e.rows.push(row(
            &format!("Kp × {scale}: SPACE"),
            &format!("{ps:.0} %"),
            s.show(),
        ));
        e.claims.push(gap_claim(
            &format!("SPACE is robust to Kp × {scale}, commands are not"),
            &s,
            &c,
            ps - pc,
        ));
        bars.push(rate_bar(&format!("Kp × {scale} commands"), &c, 1));
        bars.push(rate_bar(&format!("Kp × {scale} SPACE"), &s, 0));
        num(&mut e.numbers, &format!("kp{scale}_command"), &c);
        num(&mut e.numbers, &format!("kp{scale}_space"), &s);
    }
    success_plot(ctx, &mut e, &bars)?;
    Ok(e)
}

fn exp_raw(ctx: &Ctx) -> Result<Experiment> {
    let mut e = new_experiment(
        "raw",
        "Δp policy executed without the adapter",
        "The unit-1 Δp policy (pnp-box), its predicted deltas sent as commands on FR3 unit 1."
            .into(),
    );
    let (md, _) = unit_models(ctx)?;
    let r = ctx.eval_seeds(
        "unit1-raw",
        &md,
        &ctx.setting(Robot::Fr3, TaskKind::PnpBox, ExecutorKind::Raw),
    )?;
    let s = ctx.eval_seeds(
        "unit1-space",
        &md,
        &ctx.setting(Robot::Fr3, TaskKind::PnpBox, ExecutorKind::Adapter),
    )?;
    e.rows.push(row("Δp raw", "0 %", r.show()));
    e.rows.push(row("Δp + adapter", "", s.show()));
    e.claims.push(Claim {
        claim: "a Δp policy without the adapter fails (under-reach)".into(),
        rule: "raw success ≤ 20 % and ≥ 30 pp below the adapter's".into(),
        measured: format!("{:.0} % vs {:.0} %", r.pct(), s.pct()),
        reproduced: r.pct() <= 20.0 && s.pct() - r.pct() >= 30.0,
    });
    num(&mut e.numbers, "raw", &r);
    num(&mut e.numbers, "space", &s);
    success_plot(
        ctx,
        &mut e,
        &[rate_bar("Δp raw", &r, 1), rate_bar("Δp + adapter", &s, 0)],
    )?;
    Ok(e)
}

fn exp_ablation(ctx: &Ctx) -> Result<Experiment> {
    let n = ctx.preset.ablation_rollouts;
    let mut e = new_experiment(
        "ablation",
        "Adapter ablation (pnp-box)",
        format!(
            "Unit-1 Δp policy on FR3 unit 2, {n} rollouts each: offline + online (calibrated W0, \
             b0, LMS), offline only (no update), online only (W = I, b = 0, reset per rollout), \
             online continuous (online only, never reset across the {n} sequential rollouts)."
        ),
    );
    let (md, _) = unit_models(ctx)?;
    let at = |ex, continuous| {
        let mut s = ctx.setting(Robot::Fr3, TaskKind::PnpBox, ex);
        s.arm.unit = Some(HardwareUnit::fr3_unit_2());
        s.rollouts = n;
        s.continuous = continuous;
        s
    };
    let full = ctx.eval_seeds("abl-full", &md, &at(ExecutorKind::Adapter, false))?;
    let off = ctx.eval_seeds("abl-offline", &md, &at(ExecutorKind::AdapterOffline, false))?;
    let on = ctx.eval_seeds("abl-online", &md, &at(ExecutorKind::AdapterOnline, false))?;
    let cont = ctx.eval_seeds(
        "abl-continuous",
        &md,
        &at(ExecutorKind::AdapterOnline, true),
    )?;
    e.rows.push(row("offline + online", "96 %", full.show()));
    e.rows.push(row("offline only", "15 %", off.show()));
    e.rows.push(row("online only", "0 %", on.show()));
    e.rows.push(row("online continuous", "30 %", cont.show()));
    e.claims.push(gap_claim(
        "offline + online beats offline only",
        &full,
        &off,
        81.0,
    ));
    e.claims.push(gap_claim(
        "offline + online beats online only",
        &full,
        &on,
        96.0,
    ));
    e.claims.push(Claim {
        claim: "online continuous is better than online only".into(),
        rule: "continuous > online only".into(),
        measured: format!("{:.0} % vs {:.0} %", cont.pct(), on.pct()),
        reproduced: cont.pct() > on.pct(),
    });
    for (k, v) in [
        ("offline_online", &full),
        ("offline_only", &off),
        ("online_only", &on),
        ("online_continuous", &cont),
    ] {
        num(&mut e.numbers, k, v);
    }
    success_plot(
        ctx,
        &mut e,
        &[
            rate_bar("offline + online", &full, 0),
            rate_bar("offline only", &off, 2),
            rate_bar("online only", &on, 2),
            rate_bar("online continuous", &cont, 2),
        ],
    )?;
    Ok(e)
}

/// Replay `ep`'s deltas in chunks of `n` by delta accumulation on `arm`.
fn replay_accumulate<A: Arm>(arm: &mut A, ep: &Episode, n: usize) -> Result<f64> {
    let mut poses = vec![arm.tcp_to_base()];
    let mut anchor = arm.tcp_to_base();
    let mut acc = Vec6::zeros();
    for t in 0..ep.steps.len().saturating_sub(1) {
        if t % n == 0 {
            anchor = arm.tcp_to_base();
            acc = Vec6::zeros();
        }
        acc += ep.steps[t]
            .tcp_to_base
            .delta_to(&ep.steps[t + 1].tcp_to_base)
            .to_rotvec6();
        let target = anchor.apply_delta(&CartesianDelta::new(
            acc.fixed_rows::<3>(0).into(),
            acc.fixed_rows::<3>(3).into(),
        ));
        let u = arm.tcp_to_base().delta_to(&target).to_rotvec6();
        poses.push(arm.step(&u, ep.steps[t].gripper_target)?.tcp_to_base);
    }
    let rec: Vec<Pose> = ep.poses().copied().collect();
    Ok(space_sim::replay::tracking_error(&rec, &poses).mean_pos_mm)
}

fn exp_alternatives(ctx: &Ctx) -> Result<Experiment> {
    let mut e = new_experiment(
        "alternatives",
        "Alternatives to the adapter (pnp-box, FR3 unit 2)",
        "Unit-1 Δp policy on FR3 unit 2. Gain tuning: Kp × {2,4,6,8} × Kd × {1,2,3,4} searched \
         for the lowest error of the calibration motion's deltas sent raw, then the Δp policy run \
         raw on the best gains. Delta accumulation: chunk target p_t ⊕ Σ Δ over the executed 4. \
         Tracking error: teleop episodes from unit 1 replayed on unit 2 by each method."
            .into(),
    );
    let (md, _) = unit_models(ctx)?;
    let at = |ex| {
        let mut s = ctx.setting(Robot::Fr3, TaskKind::PnpBox, ex);
        s.arm.unit = Some(HardwareUnit::fr3_unit_2());
        s
    };
    let ad = ctx.eval_seeds("unit2-space", &md, &at(ExecutorKind::Adapter))?;
    let gt_set = at(ExecutorKind::GainTuned);
    let gt = ctx.eval_seeds("unit2-gain-tuned", &md, &gt_set)?;
    let acc = ctx.eval_seeds("unit2-accumulate", &md, &at(ExecutorKind::Accumulate))?;
    // Tracking errors on replayed teleop episodes.
    let path = ctx.out.join("cache/alternatives-tracking.json");
    let n = ctx.preset.replay_episodes;
    let track: (f64, f64, f64, (f64, f64)) =
        match read_json::<(usize, u64, (f64, f64, f64, (f64, f64)))>(&path)
            .filter(|r| r.0 == n && r.1 == ctx.seed)
        {
            Some(r) => r.2,
            None => {
                ctx.status("tracking error of the alternatives");
                let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(ctx.seed.wrapping_add(2));
                let eps = record_teleop_episodes(
                    Robot::Fr3,
                    &HardwareUnit::fr3_unit_1(),
                    PlantKind::Rapier,
                    n,
                    5,
                    ctx.seed,
                    &mut rng,
                    &|| {},
                )?;
                let spec = gt_set.arm.clone();
                let (res, _) = replay_on(
                    Robot::Fr3,
                    &spec,
                    &eps,
                    &CalibParams::default(),
                    &mut rng,
                    &|| {},
                )?;
                let adapter_mm = mean(res.iter().map(|r| r.deltas_adapter.mean_pos_mm));
                let (_, tuned, summary) = exp::prepare(&gt_set)?;
                let chosen = summary.and_then(|s| s.chosen_gains).unwrap_or((1.0, 1.0));
                let raw_on = |spec: &ArmSpec| -> Result<f64> {
                    let mut arm = space_sim::robots::fr3(spec)?;
                    let home = nalgebra::SVector::<f64, 7>::from(space_sim::arm::FR3_HOME);
                    let mut errs = vec![];
                    for ep in &eps {
                        arm.reset(&home)?;
                        let d = space_sim::replay::replay_deltas(
                            &mut arm,
                            ep,
                            &mut space_core::ActionAdapter::identity(
                                space_core::AdapterParams {
                                    update: space_core::UpdateRule::Frozen,
                                    ..Default::default()
                                }
                                .check()?,
                            ),
                        )?;
                        errs.push(d.mean_pos_mm);
                    }
                    Ok(mean(errs.into_iter()))
                };
                let tuned_mm = raw_on(&tuned)?;
                let mut arm = space_sim::robots::fr3(&spec)?;
                let home = nalgebra::SVector::<f64, 7>::from(space_sim::arm::FR3_HOME);
                let mut errs = vec![];
                for ep in &eps {
                    arm.reset(&home)?;
                    errs.push(replay_accumulate(&mut arm, ep, 4)?);
                }
                let r = (adapter_mm, tuned_mm, mean(errs.into_iter()), chosen);
                write_json(&path, &(n, ctx.seed, r))?;
                r
            }
        };
    e.rows.push(row(
        "adapter",
        "14.6 mm / 94 %",
        format!("{:.1} mm / {}", track.0, ad.show()),
    ));
    e.rows.push(row(
        &format!(
            "gain tuning (chose Kp × {}, Kd × {})",
            track.3 .0, track.3 .1
        ),
        "29.9 mm / 20 %",
        format!("{:.1} mm / {}", track.1, gt.show()),
    ));
    e.rows.push(row(
        "delta accumulation",
        "40.1 mm / 45 %",
        format!("{:.1} mm / {}", track.2, acc.show()),
    ));
    e.claims
        .push(gap_claim("the adapter beats gain tuning", &ad, &gt, 74.0));
    e.claims.push(gap_claim(
        "the adapter beats delta accumulation",
        &ad,
        &acc,
        49.0,
    ));
    e.claims.push(Claim {
        claim: "the adapter tracks best (14.6 vs 29.9 vs 40.1 mm)".into(),
        rule: "adapter error < gain tuning's and < accumulation's".into(),
        measured: format!("{:.1} / {:.1} / {:.1} mm", track.0, track.1, track.2),
        reproduced: track.0 < track.1 && track.0 < track.2,
    });
    num(&mut e.numbers, "adapter", &ad);
    num(&mut e.numbers, "gain_tuned", &gt);
    num(&mut e.numbers, "accumulate", &acc);
    num(
        &mut e.numbers,
        "tracking_mm_adapter_tuned_accumulate",
        (track.0, track.1, track.2),
    );
    num(&mut e.numbers, "gain_tuning_choice", track.3);
    success_plot(
        ctx,
        &mut e,
        &[
            rate_bar("adapter", &ad, 0),
            rate_bar("gain tuning", &gt, 1),
            rate_bar("delta accumulation", &acc, 1),
        ],
    )?;
    Ok(e)
}

fn run_experiment(ctx: &Ctx, id: &str) -> Result<Experiment> {
    match id {
        "replay" => exp_replay(ctx),
        "calib-traj" => exp_calib_traj(ctx),
        "cotrain" => exp_cotrain(ctx),
        "zero-shot" => exp_zero_shot(ctx),
        "hand" => exp_hand(ctx),
        "unit" => exp_unit(ctx),
        "many-units" => exp_many_units(ctx),
        "rate" => exp_rate(ctx),
        "payload" => exp_payload(ctx),
        "kp" => exp_kp(ctx),
        "raw" => exp_raw(ctx),
        "ablation" => exp_ablation(ctx),
        "alternatives" => exp_alternatives(ctx),
        other => anyhow::bail!("unknown experiment `{other}`"),
    }
}

pub(crate) fn machine() -> String {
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

pub(crate) fn today() -> String {
    // Days since the epoch → civil date (Howard Hinnant's algorithm).
    let secs = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_secs()) as i64;
    let z = secs.div_euclid(86_400) + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z - era * 146_097;
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let d = doy - (153 * mp + 2) / 5 + 1;
    let m = if mp < 10 { mp + 3 } else { mp - 9 };
    let y = yoe + era * 400 + i64::from(m <= 2);
    format!("{y:04}-{m:02}-{d:02}")
}

pub(crate) fn run(args: &ReproduceArgs) -> Result<()> {
    let mut preset = if args.full {
        Preset::full()
    } else if args.smoke {
        Preset::smoke()
    } else {
        Preset::quick()
    };
    if let Some(r) = args.rollouts {
        crate::flags::check("--rollouts", &crate::eval::ROLLOUTS, r)?;
        preset.rollouts = r;
        preset.ablation_rollouts = preset.ablation_rollouts.min(r);
    }
    if let Some(s) = args.seeds {
        crate::flags::check("--seeds", &crate::train::TRAINING_SEEDS, s)?;
        preset.seeds = s;
    }
    for o in &args.only {
        if !EXPERIMENTS.contains(&o.as_str()) {
            usage!(
                "unknown experiment `{o}` in --only: use {}",
                EXPERIMENTS.join(", ")
            );
        }
    }
    let shard = match &args.shard {
        Some(s) => match Shard::parse(s) {
            Ok(s) => s,
            Err(e) => usage!("{e}"),
        },
        None => Shard::default(),
    };
    let selected: Vec<&str> = EXPERIMENTS
        .iter()
        .copied()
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
    let pool = crate::eval::thread_pool(args.threads)?;
    let threads = pool.current_num_threads();
    std::fs::create_dir_all(args.out.join("plots"))
        .with_context(|| format!("cannot create output folder {}", args.out.display()))?;
    let pb = crate::calibrate::spinner(mine.len() as u64, "reproducing");
    pb.enable_steady_tick(Duration::from_millis(250));
    let mut ctx = Ctx {
        out: args.out.clone(),
        preset: preset.clone(),
        seed: args.seed,
        threads,
        pool,
        pb,
        exp: String::new(),
    };
    let t0 = Instant::now();
    let mut experiments = Vec::new();
    for id in &mine {
        ctx.exp = id.to_string();
        ctx.status("starting");
        let t = Instant::now();
        let mut e = run_experiment(&ctx, id).with_context(|| format!("experiment {id}"))?;
        e.wall_s = t.elapsed().as_secs_f64();
        experiments.push(e);
        ctx.pb.inc(1);
    }
    ctx.pb.finish_and_clear();
    let results = ReproduceResults {
        preset,
        seed: args.seed,
        shard,
        machine: machine(),
        date: today(),
        wall_s: t0.elapsed().as_secs_f64(),
        experiments,
    };
    finish(&args.out, &results, args.json)
}

/// Write results.json and report.md for `results`.
pub(crate) fn finish(out: &Path, results: &ReproduceResults, json: bool) -> Result<()> {
    write_json(&out.join("results.json"), results)?;
    let report = crate::report::markdown(results);
    space_core::util::write_atomic(&out.join("report.md"), report.as_bytes())
        .with_context(|| format!("cannot write {}", out.join("report.md").display()))?;
    if json {
        println!("{}", serde_json::to_string_pretty(results)?);
    } else {
        let claims: Vec<&Claim> = results.experiments.iter().flat_map(|e| &e.claims).collect();
        let ok = claims.iter().filter(|c| c.reproduced).count();
        println!(
            "{} experiments, {ok} of {} claims reproduced, {:.0} s. Wrote {}/report.md",
            results.experiments.len(),
            claims.len(),
            results.wall_s,
            out.display()
        );
    }
    Ok(())
}
