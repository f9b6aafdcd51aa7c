//! The paper's thirteen experiments in simulation, as library code.
//!
//! - [`TABLE`] describes every experiment by data: its conditions (each
//!   with the paper's figure, how it is measured and how it is shown) and
//!   its claims (each with its test and the paper's numbers); the
//!   vocabulary is in [`spec`], the one rule every claim is judged by in
//!   [`verdict`].
//! - A [`Runner`] runs one experiment by id: the experiment's own code
//!   makes its datasets and policies (`experiments/replay.rs` for the
//!   tracking tests, `transfer.rs` for the cross-embodiment ones,
//!   `robustness.rs` for rate, payload and gains, `ablation.rs` for the
//!   adapter's parts and its alternatives), then one function, driven by
//!   the table, evaluates every rollout condition, and another turns the
//!   measurements into the experiment's rows, claims, numbers and plot
//!   ([`crate::results`]). A new experiment is a [`TABLE`] entry and such a
//!   function.
//! - Everything expensive goes through the [`Cache`], so a rerun only
//!   re-renders.
//!
//! Running one experiment from a program (the smoke preset's numbers mean
//! nothing; `Preset::quick()` is the default of `space reproduce`):
//!
//! ```no_run
//! use space_cli::experiments::Runner;
//! use space_cli::preset::Preset;
//!
//! let out = std::env::temp_dir().join("space-replay");
//! let mut runner = Runner::new(&out, Preset::smoke(), 0, Some(2))?;
//! let e = runner.run("replay")?;
//! for c in &e.claims {
//!     println!("{}: {} ({})", c.claim, c.verdict, c.measured);
//! }
//! # Ok::<(), anyhow::Error>(())
//! ```

mod ablation;
mod replay;
mod robustness;
pub mod spec;
mod table;
mod transfer;
pub mod verdict;
mod why;

pub use spec::{ClaimSpec, Condition, ExperimentSpec, PaperFigure};
pub use table::TABLE;

use crate::cache::{Cache, SourceSpec};
use crate::engine::{EvalOutcome, EvalSetting, ExecutorKind, LayoutSet};
use crate::plot::{self, Bar};
use crate::preset::Preset;
use crate::results::{mean, Experiment, FailurePhases, Pooled, Row, Stages};
use anyhow::{Context, Result};
use indicatif::ProgressBar;
use space_core::calib::ValidCalibParams;
use space_core::exec::ExecParams;
use space_core::{ActionTarget, ValidAdapterParams};
use space_sim::arm::SimArmConfig;
use space_sim::robots::{ArmSpec, PlantKind};
use space_sim::tasks::record::{RecordConfig, Source};
use space_sim::tasks::{TaskConfig, TaskKind};
use space_sim::{FaultPlan, HardwareUnit, RobotKind};
use spec::{
    expand, fill, render_claim, Fill, How, Measurement, Over, Reading, Robot, Trained, Unit,
};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

/// Every experiment id, in report order.
pub fn ids() -> impl Iterator<Item = &'static str> {
    TABLE.iter().map(|e| e.id)
}

/// The experiment `id`.
pub fn by_id(id: &str) -> Option<&'static ExperimentSpec> {
    TABLE.iter().find(|e| e.id == id)
}

/// The evaluation setting `space reproduce` runs rollouts with, on `robot`'s
/// `unit` and `task` with `executor`, for a run with base seed `run_seed`:
/// the rapier plant at the default 15 Hz, nominal gains, the default
/// calibration (seed `run_seed + 77`), the evaluation layouts from seed
/// `run_seed + 100000`, no faults, nothing traced or recorded. The
/// experiments change what their condition varies (rate, Kp, payload,
/// continuous adaptation); examples that probe a reproduction's policies
/// start from it too.
///
/// ```
/// use space_cli::engine::ExecutorKind;
/// use space_cli::experiments::rollout_setting;
/// use space_sim::tasks::TaskKind;
/// use space_sim::{HardwareUnit, RobotKind};
/// let s = rollout_setting(
///     RobotKind::Fr3,
///     HardwareUnit::fr3_unit_1(),
///     TaskKind::Sweep,
///     ExecutorKind::Adapter,
///     20,
///     0,
/// );
/// assert_eq!((s.calib_seed, s.seed, s.rollouts), (77, 100_000, 20));
/// ```
pub fn rollout_setting(
    robot: RobotKind,
    unit: HardwareUnit,
    task: TaskKind,
    executor: ExecutorKind,
    rollouts: usize,
    run_seed: u64,
) -> EvalSetting {
    EvalSetting {
        robot,
        arm: ArmSpec {
            plant: PlantKind::Rapier,
            config: SimArmConfig::seeded(run_seed),
            unit: Some(unit),
            ..Default::default()
        },
        task: TaskConfig::new(task),
        executor,
        exec: ExecParams::default(),
        calib: ValidCalibParams::default(),
        calib_seed: run_seed.wrapping_add(77),
        adapter: ValidAdapterParams::default(),
        rollouts,
        seed: run_seed.wrapping_add(100_000),
        continuous: false,
        trace: false,
        adapter_file: None,
        faults: FaultPlan::default(),
        layouts: LayoutSet::Evaluation,
        record: 0,
    }
}

/// Runs experiments into one output folder (plots in `OUT/plots/`, the
/// cache in `OUT/cache/`) with one preset and base seed.
pub struct Runner {
    out: PathBuf,
    preset: Preset,
    seed: u64,
    pool: rayon::ThreadPool,
    cache: Cache,
    progress: ProgressBar,
    current: String,
    /// Where the current experiment's time went so far.
    stages: std::sync::Mutex<Stages>,
}

impl Runner {
    /// A runner writing to `out` with `preset` and base seed `seed`, on
    /// `threads` workers (default: all cores). Results do not depend on the
    /// thread count: every training cuts its batches into
    /// [`Preset::TRAIN_SHARDS`] shards, however many workers run them.
    pub fn new(
        out: impl AsRef<Path>,
        preset: Preset,
        seed: u64,
        threads: Option<usize>,
    ) -> Result<Self> {
        let out = out.as_ref().to_path_buf();
        let pool = crate::eval::thread_pool(threads)?;
        std::fs::create_dir_all(out.join("plots"))
            .with_context(|| format!("cannot create output folder {}", out.display()))?;
        Ok(Self {
            cache: Cache::new(&out, pool.current_num_threads()),
            out,
            preset,
            seed,
            pool,
            progress: ProgressBar::hidden(),
            current: String::new(),
            stages: Default::default(),
        })
    }

    /// Keep the cache in `dir` instead of `OUT/cache` (shared by several
    /// output folders: `space reproduce` without `--out` keeps one cache
    /// for all its dated runs).
    pub fn with_cache_dir(mut self, dir: impl AsRef<Path>) -> Self {
        self.cache = Cache::in_dir(dir.as_ref(), self.pool.current_num_threads());
        self
    }

    /// Report progress on `pb` (hidden by default).
    pub fn with_progress(mut self, pb: ProgressBar) -> Self {
        self.progress = pb;
        self
    }

    /// The progress bar.
    pub fn progress(&self) -> &ProgressBar {
        &self.progress
    }

    /// The output folder.
    pub fn out(&self) -> &Path {
        &self.out
    }

    /// The preset.
    pub fn preset(&self) -> &Preset {
        &self.preset
    }

    /// The base seed.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Run experiment `id` (see [`ids`]), reusing whatever the cache holds.
    pub fn run(&mut self, id: &str) -> Result<Experiment> {
        let spec = by_id(id).with_context(|| {
            format!(
                "unknown experiment `{id}`: use {}",
                ids().collect::<Vec<_>>().join(", ")
            )
        })?;
        self.current = id.to_string();
        self.status("starting");
        *self.stages.lock().expect("stage times") = Stages::default();
        let t = Instant::now();
        let measured = measure(self, spec).with_context(|| format!("experiment {id}"))?;
        let mut e = self
            .assemble(spec, measured)
            .with_context(|| format!("experiment {id}"))?;
        e.wall_s = t.elapsed().as_secs_f64();
        e.stages = *self.stages.lock().expect("stage times");
        Ok(e)
    }

    pub(crate) fn status(&self, what: &str) {
        self.progress
            .set_message(format!("[{}] {what}", self.current));
    }

    pub(crate) fn cache(&self) -> &Cache {
        &self.cache
    }

    /// `f()`, its wall time added to the current experiment's `stage`.
    fn timed<R>(&self, stage: fn(&mut Stages) -> &mut f64, f: impl FnOnce() -> R) -> R {
        let t = Instant::now();
        let r = f();
        *stage(&mut self.stages.lock().expect("stage times")) += t.elapsed().as_secs_f64();
        r
    }

    /// Record (or reuse) a dataset.
    pub(crate) fn dataset(&self, key: &str, config: RecordConfig) -> Result<PathBuf> {
        self.timed(
            |s| &mut s.record_s,
            || self.cache.dataset(key, config, &|s| self.status(s)),
        )
    }

    /// Train (or reuse) one model per training seed for each of `jobs`
    /// (the policy's slot, its cache key, its sources), every training of
    /// the batch at once on the runner's workers: each trainer's shards run
    /// as tasks of the one pool, so the cores stay busy through the serial
    /// parts of each step, and the checkpoints are the same bits as when
    /// trained one after another.
    pub(crate) fn train(&self, jobs: &[(Trained, String, Vec<SourceSpec>)]) -> Result<Models> {
        use rayon::prelude::*;
        let seeds = self.preset.seeds as u64;
        let runs: Vec<(usize, u64)> = (0..jobs.len())
            .flat_map(|j| (0..seeds).map(move |s| (j, s)))
            .collect();
        let paths = self.timed(
            |s| &mut s.train_s,
            || {
                self.pool.install(|| {
                    runs.par_iter()
                        .map(|&(j, s)| {
                            let (_, key, sources) = &jobs[j];
                            let config = self.preset.train_config(self.seed.wrapping_add(s));
                            self.cache.model(key, sources, config, &|m| self.status(m))
                        })
                        .collect::<Result<Vec<_>>>()
                })
            },
        )?;
        let mut models = Models::default();
        for (&(j, _), path) in runs.iter().zip(paths) {
            models.slot(jobs[j].0).push(path);
        }
        Ok(models)
    }

    /// The recording of `episodes` demos of `task` from `source` on the
    /// rapier plant, attempt seeds from base seed + `seed`.
    pub(crate) fn record_config(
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

    /// The FR3 unit-1 pick-and-place data and its Δp and command policies
    /// (shared by the unit, rate, payload, Kp, raw, ablation and
    /// alternatives experiments).
    pub(crate) fn unit_models(&self) -> Result<Models> {
        let data = self.dataset(
            "fr3-unit1-pnp-box",
            self.record_config(TaskKind::PnpBox, Source::Fr3, self.preset.unit_demos, 0),
        )?;
        self.train(&[
            (
                Trained::Delta,
                "unit1-delta".into(),
                vec![delta(&data, false)],
            ),
            (
                Trained::Command,
                "unit1-command".into(),
                vec![command(&data, false)],
            ),
        ])
    }

    /// Roll the unit-1 pick-and-place policies ([`Runner::unit_models`])
    /// out under every condition of `spec`: the whole of the experiments
    /// that change only where and how those policies run.
    pub(crate) fn on_unit_policies(
        &self,
        spec: &ExperimentSpec,
        protocol: String,
    ) -> Result<Measured> {
        let mut m = Measured::new(protocol);
        self.evaluate(spec, TaskKind::PnpBox, &self.unit_models()?, &mut m)?;
        Ok(m)
    }

    /// The evaluation setting of rollout condition `c` on `task`.
    pub(crate) fn setting(&self, c: &Condition, task: TaskKind) -> Result<EvalSetting> {
        let How::Rollouts {
            executor, deploy, ..
        } = c.how
        else {
            anyhow::bail!("condition {} has no rollouts", c.id);
        };
        let (robot, unit) = match (deploy.robot, deploy.unit) {
            (Robot::Fr3, Unit::One) => (RobotKind::Fr3, HardwareUnit::fr3_unit_1()),
            (Robot::Fr3, Unit::Two) => (RobotKind::Fr3, HardwareUnit::fr3_unit_2()),
            (Robot::Ur5, Unit::One) => (RobotKind::Ur5, HardwareUnit::ur5_unit_1()),
            (Robot::Ur5, Unit::Two) => {
                anyhow::bail!("condition {}: the UR5 has no unit 2", c.id)
            }
        };
        let rollouts = if deploy.ablation_rollouts {
            self.preset.ablation_rollouts
        } else {
            self.preset.rollouts
        };
        let mut s = rollout_setting(robot, unit, task, executor, rollouts, self.seed);
        s.exec = self.preset.exec(executor);
        s.continuous = deploy.continuous;
        s.trace = deploy.trace;
        s.arm.config.control_rate_hz = deploy.rate_hz;
        s.arm.kp_scale = deploy.kp_scale;
        if let Some(kg) = deploy.object_mass_kg {
            s.task.object_mass = Some(kg);
        }
        Ok(s)
    }

    /// Evaluate every rollout condition of `spec` on `task` (`{t}` in the
    /// ids replaced by it) with the policies `models`, one evaluation per
    /// training seed, pooled; in table order, into `m`.
    pub(crate) fn evaluate(
        &self,
        spec: &ExperimentSpec,
        task: TaskKind,
        models: &Models,
        m: &mut Measured,
    ) -> Result<()> {
        use rayon::prelude::*;
        let t = Some(task);
        // Every (condition, training seed) evaluation at once on the
        // runner's workers: the calibration that starts each evaluation
        // runs beside the others' rollouts. Each outcome is the same as
        // when evaluated alone.
        let mut jobs = Vec::new();
        for c in spec.conditions {
            let How::Rollouts { policy, cache, .. } = c.how else {
                continue;
            };
            let setting = self.setting(c, task)?;
            let key = expand(cache, t);
            for (s, model) in models.get(policy)?.iter().enumerate() {
                jobs.push((c.id, format!("{key}-s{s}"), model, setting.clone()));
            }
        }
        let outcomes = self.timed(
            |t| &mut t.eval_s,
            || {
                self.pool.install(|| {
                    jobs.par_iter()
                        .map(|(_, key, model, setting)| {
                            self.cache
                                .eval(key, model, setting, &self.pool, &|x| self.status(x))
                        })
                        .collect::<Result<Vec<_>>>()
                })
            },
        )?;
        let mut by_condition: Vec<(&str, Vec<EvalOutcome>)> = Vec::new();
        for ((id, ..), outcome) in jobs.iter().zip(outcomes) {
            match by_condition.last_mut() {
                Some((last, evals)) if last == id => evals.push(outcome),
                _ => by_condition.push((id, vec![outcome])),
            }
        }
        for (id, evals) in by_condition {
            let id = expand(id, t);
            m.values
                .insert(id.clone(), Measurement::rate(Pooled::of(&evals)));
            m.evals.insert(id, evals);
        }
        self.paths(spec, task, models, m)
    }

    /// At most this many traced rollouts draw an experiment's path plot.
    const PATH_ROLLOUTS: usize = 10;

    /// The experiment's path plot (`plots/ID-paths.svg`, once, on its first
    /// task): the top and side views of the TCP and object paths of the
    /// first [`Self::PATH_ROLLOUTS`] rollouts of one representative
    /// condition (its first SPACE condition, else its first rollout
    /// condition), first training seed, traced in a cached evaluation of
    /// their own (the measured conditions are not traced, so their cache
    /// keys do not change).
    fn paths(
        &self,
        spec: &ExperimentSpec,
        task: TaskKind,
        models: &Models,
        m: &mut Measured,
    ) -> Result<()> {
        let file = format!("plots/{}-paths.svg", spec.id);
        if m.plots.contains(&file) {
            return Ok(());
        }
        let rollouts = || {
            spec.conditions
                .iter()
                .filter(|c| matches!(c.how, How::Rollouts { .. }))
        };
        let Some(c) = rollouts()
            .find(|c| c.bar.is_some_and(|(_, g)| g == spec::SPACE))
            .or_else(|| rollouts().next())
        else {
            return Ok(());
        };
        let How::Rollouts { policy, cache, .. } = c.how else {
            return Ok(());
        };
        let Some(model) = models.get(policy)?.first() else {
            return Ok(());
        };
        let mut setting = self.setting(c, task)?;
        setting.trace = true;
        setting.rollouts = setting.rollouts.min(Self::PATH_ROLLOUTS);
        let key = format!("{}-paths-s0", expand(cache, Some(task)));
        let eval = self.timed(
            |t| &mut t.eval_s,
            || {
                self.cache
                    .eval(&key, model, &setting, &self.pool, &|x| self.status(x))
            },
        )?;
        let paths = plot::RolloutPath::of(&eval.outcomes);
        let label = fill(c.label, &|n| m.var(n, Some(task)))?;
        plot::rollout_paths(
            &self.out.join(&file),
            &format!(
                "{} — {label} ({}, training seed 0)",
                spec.title,
                task.name()
            ),
            &paths,
        )?;
        m.plots.push(file);
        Ok(())
    }

    /// The bars of `spec`'s conditions that have one (success rates with
    /// their interval, or measured values).
    pub(crate) fn bars(&self, spec: &ExperimentSpec, m: &Measured) -> Result<Vec<Bar>> {
        let mut bars = Vec::new();
        for (c, t) in rows_of(spec, &m.tasks) {
            let Some((label, group)) = c.bar else {
                continue;
            };
            let v = m.get(&expand(c.id, t))?;
            let label = fill(label, &|n| m.var(n, t))?;
            bars.push(match (&v.rate, v.value) {
                (Some(p), _) => Bar {
                    label,
                    value: p.pct(),
                    interval: Some((100.0 * p.rate.ci_low, 100.0 * p.rate.ci_high)),
                    paper: c.paper.success(),
                    group,
                },
                (None, Some(value)) => Bar {
                    label,
                    value,
                    interval: {
                        // the whisker: the mean's normal 95 % interval (none
                        // below two samples)
                        let i = verdict::mean_interval(&v.samples);
                        (i.low.is_finite() && i.high.is_finite()).then_some((i.low, i.high))
                    },
                    paper: c.paper.mm(),
                    group,
                },
                (None, None) => anyhow::bail!("condition {} measured nothing", c.id),
            });
        }
        Ok(bars)
    }

    /// The experiment's results from the table and the measurements: rows
    /// (paper beside simulation), rollout numbers, claims with verdicts, and
    /// the success plot.
    fn assemble(&self, spec: &ExperimentSpec, m: Measured) -> Result<Experiment> {
        let mut e = Experiment::new(spec.id, spec.title, m.protocol.clone());
        for (c, t) in rows_of(spec, &m.tasks) {
            let id = expand(c.id, t);
            let v = m.get(&id)?;
            e.rows.push(Row {
                condition: fill(c.label, &|n| m.var(n, t))?,
                paper: c.paper.to_string(),
                sim: v.show(c.show)?,
            });
            if let (How::Rollouts { .. }, Some(p)) = (c.how, &v.rate) {
                e.number(&id, p);
                if c.home {
                    e.home.push(crate::results::HomeRate {
                        condition: e.rows[e.rows.len() - 1].condition.clone(),
                        rate: p.clone(),
                    });
                }
            }
            if let Some(evals) = m.evals.get(&id) {
                let f = FailurePhases::of(&e.rows[e.rows.len() - 1].condition, evals);
                if f.failures > 0 {
                    e.failures.push(f);
                }
            }
        }
        let figure = |id: &str| {
            spec.condition(id)
                .map(|c| c.paper)
                .with_context(|| format!("no condition `{id}` in {}", spec.id))
        };
        for claim in spec.claims {
            let per_task = claim.conditions().iter().any(|id| id.contains("{t}"));
            match (claim.over, per_task) {
                (Over::Average, _) => {
                    let r = Averages { m: &m };
                    let mut c = render_claim(claim, None, &r, &figure)?;
                    c.why = why::why(spec, claim, None, &c, &e.rows, &m)?;
                    e.claims.push(c);
                }
                (Over::Each, true) => {
                    for &t in &m.tasks {
                        let r = ForTask {
                            m: &m,
                            task: Some(t),
                        };
                        let mut c = render_claim(claim, Some(t), &r, &figure)?;
                        c.why = why::why(spec, claim, Some(t), &c, &e.rows, &m)?;
                        e.claims.push(c);
                    }
                }
                (Over::Each, false) => {
                    let r = ForTask { m: &m, task: None };
                    let mut c = render_claim(claim, None, &r, &figure)?;
                    c.why = why::why(spec, claim, None, &c, &e.rows, &m)?;
                    e.claims.push(c);
                }
            }
        }
        for (k, v) in &m.numbers {
            e.numbers.insert(k.clone(), v.clone());
        }
        if spec.success_plot {
            let file = format!("plots/{}.svg", e.id);
            plot::bars(
                &self.out.join(&file),
                &format!("{} — success rate (95 % CI)", e.title),
                "success, %",
                100.0,
                &self.bars(spec, &m)?,
            )?;
            e.plots.push(file);
        }
        e.plots.extend(m.plots);
        Ok(e)
    }
}

/// The rows of `spec` in order: the per-task conditions for each task,
/// task by task, then the others.
fn rows_of<'a>(
    spec: &'a ExperimentSpec,
    tasks: &'a [TaskKind],
) -> impl Iterator<Item = (&'a Condition, Option<TaskKind>)> + 'a {
    let per_task = tasks.iter().flat_map(move |&t| {
        spec.conditions
            .iter()
            .filter(|c| c.per_task())
            .map(move |c| (c, Some(t)))
    });
    let others = spec
        .conditions
        .iter()
        .filter(|c| !c.per_task())
        .map(|c| (c, None));
    per_task.chain(others)
}

/// The trained policies an experiment's conditions roll out (one
/// checkpoint per training seed).
#[derive(Debug, Default)]
pub(crate) struct Models {
    pub(crate) delta: Vec<PathBuf>,
    pub(crate) command: Vec<PathBuf>,
    pub(crate) fr3_only: Vec<PathBuf>,
    pub(crate) source_only: Vec<PathBuf>,
    pub(crate) source_only_command: Vec<PathBuf>,
}

impl Models {
    fn slot(&mut self, which: Trained) -> &mut Vec<PathBuf> {
        match which {
            Trained::Delta => &mut self.delta,
            Trained::Command => &mut self.command,
            Trained::Fr3Only => &mut self.fr3_only,
            Trained::SourceOnly => &mut self.source_only,
            Trained::SourceOnlyCommand => &mut self.source_only_command,
        }
    }

    fn get(&self, which: Trained) -> Result<&[PathBuf]> {
        let m = match which {
            Trained::Delta => &self.delta,
            Trained::Command => &self.command,
            Trained::Fr3Only => &self.fr3_only,
            Trained::SourceOnly => &self.source_only,
            Trained::SourceOnlyCommand => &self.source_only_command,
        };
        anyhow::ensure!(
            !m.is_empty(),
            "no {which:?} policy was trained for this experiment"
        );
        Ok(m)
    }
}

/// What an experiment's own code measured: the protocol in words, the
/// tasks of its per-task conditions, every condition's measurement (by id,
/// `{t}` replaced), and what the table does not describe (extra numbers,
/// extra plots, values for the labels' placeholders).
#[derive(Debug, Default)]
pub(crate) struct Measured {
    pub(crate) protocol: String,
    pub(crate) tasks: Vec<TaskKind>,
    pub(crate) values: BTreeMap<String, Measurement>,
    pub(crate) evals: BTreeMap<String, Vec<EvalOutcome>>,
    pub(crate) numbers: Vec<(String, serde_json::Value)>,
    pub(crate) plots: Vec<String>,
    pub(crate) vars: Vec<(&'static str, f64)>,
}

impl Measured {
    pub(crate) fn new(protocol: String) -> Self {
        Self {
            protocol,
            ..Default::default()
        }
    }

    fn get(&self, id: &str) -> Result<&Measurement> {
        self.values
            .get(id)
            .with_context(|| format!("condition {id} was not measured"))
    }

    /// Set condition `id`'s measured value (a derived one, without samples).
    pub(crate) fn set_value(&mut self, id: &str, v: f64) {
        self.values.entry(id.to_string()).or_default().value = Some(v);
    }

    /// Set condition `id`'s per-sample values; its value is their mean.
    pub(crate) fn set_samples(&mut self, id: &str, samples: Vec<f64>) {
        let m = self.values.entry(id.to_string()).or_default();
        m.value = Some(mean(samples.iter().copied()));
        m.samples = samples;
    }

    /// Record an extra number.
    pub(crate) fn number(&mut self, key: &str, v: impl serde::Serialize) {
        self.numbers
            .push((key.into(), serde_json::to_value(v).unwrap_or_default()));
    }

    /// The average success (%) of per-task condition `id` over the tasks.
    pub(crate) fn average_pct(&self, id: &str) -> Result<f64> {
        let each = self
            .tasks
            .iter()
            .map(|&t| {
                let (s, n) = ForTask {
                    m: self,
                    task: Some(t),
                }
                .counts(id)?;
                Ok(if n == 0 {
                    0.0
                } else {
                    100.0 * s as f64 / n as f64
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Ok(mean(each.into_iter()))
    }

    fn var(&self, name: &str, task: Option<TaskKind>) -> Option<Fill> {
        if name == "t" {
            return task.map(|t| Fill::Text(t.name().into()));
        }
        self.vars
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| Fill::Num(*v))
    }
}

/// The measurements of one task (or of an experiment without tasks).
struct ForTask<'a> {
    m: &'a Measured,
    task: Option<TaskKind>,
}

impl Reading for ForTask<'_> {
    fn counts(&self, id: &str) -> Result<(usize, usize)> {
        let v = self.m.get(&expand(id, self.task))?;
        let r = &v.rate.as_ref().context("no success rate measured")?.rate;
        Ok((r.successes, r.trials))
    }
    fn completions(&self, id: &str) -> Result<Vec<f64>> {
        let id = expand(id, self.task);
        let evals = self
            .m
            .evals
            .get(&id)
            .with_context(|| format!("condition {id} has no rollouts"))?;
        Ok(evals
            .iter()
            .flat_map(|e| &e.outcomes)
            .filter_map(|o| o.completion_time_s)
            .collect())
    }
    fn samples(&self, id: &str) -> Result<Vec<f64>> {
        let v = self.m.get(&expand(id, self.task))?;
        anyhow::ensure!(
            !v.samples.is_empty() || v.value.is_some(),
            "condition {id} has no measured value"
        );
        Ok(v.samples.clone())
    }
}

/// Each condition pooled over the experiment's tasks.
struct Averages<'a> {
    m: &'a Measured,
}

impl Reading for Averages<'_> {
    fn counts(&self, id: &str) -> Result<(usize, usize)> {
        let mut all = (0, 0);
        for &t in &self.m.tasks {
            let (s, n) = ForTask {
                m: self.m,
                task: Some(t),
            }
            .counts(id)
            .with_context(|| format!("pooling {id} over the tasks"))?;
            all = (all.0 + s, all.1 + n);
        }
        Ok(all)
    }
    fn completions(&self, id: &str) -> Result<Vec<f64>> {
        anyhow::bail!("no completion times of {id} over the tasks")
    }
    fn samples(&self, id: &str) -> Result<Vec<f64>> {
        anyhow::bail!("no samples of {id} over the tasks")
    }
}

/// Δp labels from `data`, proprio-masked when `mask`.
pub(crate) fn delta(data: &Path, mask: bool) -> SourceSpec {
    SourceSpec::new(data, ActionTarget::StateDelta, mask)
}

/// Command labels from `data`, proprio-masked when `mask`.
pub(crate) fn command(data: &Path, mask: bool) -> SourceSpec {
    SourceSpec::new(data, ActionTarget::Command, mask)
}

/// The proprio masking of every source of a policy that meets more than
/// one embodiment: trained on data of another embodiment than the FR3 it
/// deploys on (the UR5 data of `zero-shot`, the in-domain controls on the
/// UR5 included), or on a mixture of embodiments (every source of the
/// `cotrain` and `hand` policies, the FR3's own included): masked. The
/// absolute TCP pose (and the absolute object and goal poses, which give
/// it with their TCP-relative copies) would otherwise tell the policy which
/// embodiment it is on; and in a mixture, masking one source only makes
/// the zeros themselves that flag (measured in docs/experiments.md). A
/// policy whose sources are all masked is masked at inference too, so it
/// reads relative poses only. Single-embodiment policies (FR3-only,
/// `unit`, `many-units` and the rest) stay unmasked. The one place this is
/// set.
pub(crate) const CROSS_EMBODIMENT_MASK: bool = true;

/// Δp labels from `data`, a source of a policy that meets more than one
/// embodiment, masked as [`CROSS_EMBODIMENT_MASK`].
pub(crate) fn cross_delta(data: &Path) -> SourceSpec {
    delta(data, CROSS_EMBODIMENT_MASK)
}

/// Command labels from `data`, a source of a policy that meets more than
/// one embodiment, masked as [`CROSS_EMBODIMENT_MASK`].
pub(crate) fn cross_command(data: &Path) -> SourceSpec {
    command(data, CROSS_EMBODIMENT_MASK)
}

/// Run the experiment's own code.
fn measure(r: &Runner, spec: &ExperimentSpec) -> Result<Measured> {
    match spec.id {
        "replay" => replay::replay(r, spec),
        "calib-traj" => replay::calib_traj(r, spec),
        "cotrain" => transfer::cotrain(r, spec),
        "zero-shot" => transfer::zero_shot(r, spec),
        "hand" => transfer::hand(r, spec),
        "unit" => transfer::unit(r, spec),
        "many-units" => transfer::many_units(r, spec),
        "rate" => robustness::rate(r, spec),
        "payload" => robustness::payload(r, spec),
        "kp" => robustness::kp(r, spec),
        "raw" => ablation::raw(r, spec),
        "ablation" => ablation::ablation(r, spec),
        "alternatives" => ablation::alternatives(r, spec),
        other => anyhow::bail!("experiment `{other}` has no code"),
    }
}

/// Write `results.json` and `report.md` for `results` into `out`.
pub fn write_outputs(out: &Path, results: &crate::results::ReproduceResults) -> Result<()> {
    crate::output::write_json(&out.join("results.json"), results)?;
    let report = crate::report::markdown(results);
    space_core::util::write_atomic(&out.join("report.md"), report.as_bytes())
        .with_context(|| format!("cannot write {}", out.join("report.md").display()))
}

#[cfg(test)]
pub(crate) mod tests;
