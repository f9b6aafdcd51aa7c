//! The evaluation engine shared by `eval` and `reproduce`: a trained policy
//! reading task observations ([`SimPolicy`]), the executors
//! ([`ExecutorKind`], including the gain-tuning baseline), one evaluation
//! condition ([`EvalSetting`]) and its parallel, sharded, deterministic
//! evaluation ([`evaluate`], [`merge_outcomes`]). Tasks run on either arm
//! through [`space_sim::AnyTaskEnv`].

use anyhow::{Context, Result};
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use space_core::calib::{CalibrationData, ValidCalibParams};
use space_core::exec::{ExecMode, ExecParams, Execution, Executor};
use space_core::{
    Action, ActionAdapter, ActionTarget, AdapterParams, Arm, Policy, RotationConvention,
    UpdateRule, ValidAdapterParams,
};
use space_policy::MlpPolicy;
use space_sim::robots::ArmSpec;
use space_sim::tasks::rollout::{
    rollout, rollout_watched, RolloutOptions, RolloutOutcome, SceneFrame, SceneTrace,
};
use space_sim::tasks::{Layout, Task, TaskConfig, TaskObs};
use space_sim::{AnyTaskEnv, FaultPlan, RobotKind};

/// A task on the robot `robot` for `spec` (always the rapier plant).
fn task_env(robot: RobotKind, task: &Task, spec: &ArmSpec) -> Result<AnyTaskEnv> {
    Ok(AnyTaskEnv::on(robot, task.clone(), spec)?)
}

/// The calibration motion from the arm's home pose (at evaluation layout 0,
/// jittered by `seed`), and the adapter fit.
fn calibrate(
    env: &mut AnyTaskEnv,
    calib: &ValidCalibParams,
    adapter: ValidAdapterParams,
    seed: u64,
) -> Result<(ActionAdapter, CalibrationData)> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    env.reset_eval(0, seed)?;
    env.calibrate(calib, adapter, &mut rng)
        .context("calibration failed")
}

/// Send each trajectory's recorded state deltas as raw commands from the
/// home pose and return the mean position error (mm) against the recorded
/// trajectory, relative to its start.
fn raw_tracking_error_mm(env: &mut AnyTaskEnv, data: &CalibrationData) -> Result<f64> {
    env.reset_eval(0, 0)?;
    let arm = env.embodiment_mut();
    let (mut sum, mut n) = (0.0, 0usize);
    for traj in &data.trajectories {
        arm.reset_home()?;
        let start = arm.tcp_to_base();
        for w in traj.windows(2) {
            let d = w[0].delta_to(&w[1]).to_rotvec6();
            let tick = arm.step(&d, 0.0)?;
            let want = w[1].position - traj[0].position;
            let got = tick.tcp_to_base.position - start.position;
            sum += (want - got).norm() * 1e3;
            n += 1;
        }
    }
    Ok(if n == 0 { 0.0 } else { sum / n as f64 })
}

/// A task environment set up for the rollouts of one evaluation.
fn rollout_env(setting: &EvalSetting, task: &Task, spec: &ArmSpec) -> Result<AnyTaskEnv> {
    let mut env = task_env(setting.robot, task, spec)?;
    env.set_faults(setting.faults)?;
    Ok(env)
}

/// A trained [`MlpPolicy`] reading the simulator's [`TaskObs`]: the flat
/// observation is re-ordered into the policy's feature layout by name.
#[derive(Clone)]
pub struct SimPolicy {
    inner: MlpPolicy,
    index_map: Vec<usize>,
    flat: [f64; TaskObs::DIM],
    task_obs: Vec<f64>,
    features: Vec<f32>,
}

impl SimPolicy {
    /// Wrap `inner`; fails when its observations are not the simulator's
    /// task observations.
    pub fn new(inner: MlpPolicy) -> Result<Self> {
        let spec = inner.feature_spec().clone();
        let index_map = spec
            .task_obs_index_map(&TaskObs::names())
            .context("the policy's observations are not the simulator's task observations")?;
        Ok(Self {
            task_obs: vec![0.0; index_map.len()],
            features: vec![0.0; spec.dim()],
            index_map,
            flat: [0.0; TaskObs::DIM],
            inner,
        })
    }

    /// Load the checkpoint `space train` wrote to `dir`.
    pub fn load(dir: &std::path::Path) -> Result<Self> {
        let p = MlpPolicy::load(dir).with_context(|| {
            format!(
                "cannot load a policy from {} (train one with `space train`)",
                dir.display()
            )
        })?;
        Self::new(p)
    }

    /// The wrapped policy.
    pub fn inner(&self) -> &MlpPolicy {
        &self.inner
    }
}

impl Policy<TaskObs> for SimPolicy {
    fn horizon(&self) -> usize {
        Policy::<Vec<f32>>::horizon(&self.inner)
    }

    fn target(&self) -> ActionTarget {
        Policy::<Vec<f32>>::target(&self.inner)
    }

    fn rotation_convention(&self) -> RotationConvention {
        Policy::<Vec<f32>>::rotation_convention(&self.inner)
    }

    fn act(&mut self, obs: &TaskObs, chunk: &mut [Action]) -> space_core::Result<()> {
        obs.write(&mut self.flat);
        for (o, &i) in self.task_obs.iter_mut().zip(&self.index_map) {
            *o = self.flat[i];
        }
        self.inner
            .feature_spec()
            .write_parts(
                &obs.tcp,
                obs.gripper_width,
                &self.task_obs,
                &mut self.features,
            )
            .map_err(|e| space_core::Error::PolicyFault {
                reason: e.to_string(),
            })?;
        self.inner.act(&self.features, chunk)
    }
}

/// How a policy's actions become commands (docs/experiments.md rows and baselines).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ExecutorKind {
    /// A command policy, its commands sent as predicted.
    Command,
    /// Δp through the adapter: calibrated W0, b0 and LMS online (SPACE).
    Adapter,
    /// Offline only: calibrated W0, b0, no online update.
    AdapterOffline,
    /// Online only: W = I, b = 0, LMS online.
    AdapterOnline,
    /// Offline calibration + RLS: calibrated W0, b0, then recursive least
    /// squares with forgetting online, its covariance started from the
    /// calibration's information matrix (beyond the paper). The setting's
    /// adapter parameters give λ when their update rule is RLS; otherwise
    /// [`UpdateRule::rls_default`] (λ = 0.99).
    AdapterRls,
    /// Δp sent as the command (no adapter).
    Raw,
    /// Δp accumulated over the executed chunk.
    Accumulate,
    /// Δp raw on the gains that tracked the calibration data best.
    GainTuned,
}

impl ExecutorKind {
    /// Every executor's name (as on the command line and in results.json).
    pub const NAMES: &'static [&'static str] = &[
        "command",
        "adapter",
        "adapter-offline",
        "adapter-online",
        "adapter-rls",
        "raw",
        "accumulate",
        "gain-tuned",
    ];

    /// The executor called `s` (see [`ExecutorKind::NAMES`]).
    pub fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "command" => Self::Command,
            "adapter" => Self::Adapter,
            "adapter-offline" => Self::AdapterOffline,
            "adapter-online" => Self::AdapterOnline,
            "adapter-rls" => Self::AdapterRls,
            "raw" => Self::Raw,
            "accumulate" => Self::Accumulate,
            "gain-tuned" => Self::GainTuned,
            _ => return None,
        })
    }

    /// How `space-core`'s executor runs it.
    pub fn mode(self) -> ExecMode {
        match self {
            Self::Command => ExecMode::Command,
            Self::Adapter | Self::AdapterOffline | Self::AdapterOnline | Self::AdapterRls => {
                ExecMode::Adapter
            }
            Self::Raw | Self::GainTuned => ExecMode::Raw,
            Self::Accumulate => ExecMode::Accumulate,
        }
    }

    /// Its name on the command line and in results.
    pub fn name(self) -> &'static str {
        match self {
            Self::Command => "command",
            Self::Adapter => "adapter",
            Self::AdapterOffline => "adapter-offline",
            Self::AdapterOnline => "adapter-online",
            Self::AdapterRls => "adapter-rls",
            Self::Raw => "raw",
            Self::Accumulate => "accumulate",
            Self::GainTuned => "gain-tuned",
        }
    }
}

impl std::fmt::Display for ExecutorKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ExecutorKind {
    type Err = space_core::Error;
    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        Self::parse(s).ok_or_else(|| space_core::Error::UnknownName {
            kind: "executor",
            name: s.into(),
            known: Self::NAMES.join(", "),
        })
    }
}

/// One evaluation condition: where, what task, which executor, how many.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalSetting {
    /// The deployed robot.
    pub robot: RobotKind,
    /// Its unit, controller, rate, gains and physics.
    pub arm: ArmSpec,
    /// The task.
    pub task: TaskConfig,
    /// How the policy's actions become commands.
    pub executor: ExecutorKind,
    /// Executor parameters (actions executed per chunk).
    pub exec: ExecParams,
    /// The calibration motion before the rollouts.
    pub calib: ValidCalibParams,
    /// Seed of the calibration motion.
    pub calib_seed: u64,
    /// Adapter parameters (LMS step, ...).
    pub adapter: ValidAdapterParams,
    /// Rollouts in the whole evaluation (all shards).
    pub rollouts: usize,
    /// Seed of rollout 0 (rollout i uses seed + i and layout i mod 10).
    pub seed: u64,
    /// Keep the adapter across rollouts (sequential, one worker).
    pub continuous: bool,
    /// Record adapter-bias traces.
    pub trace: bool,
    /// Use this saved adapter (`space calibrate`) instead of calibrating
    /// (its `W0`, `b0`). Not checked against `robot` and `arm` here: `space
    /// eval` checks it first (`AdapterFile::check_setup`), a program should too.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub adapter_file: Option<std::path::PathBuf>,
    /// Faults injected into every rollout (not into the calibration).
    #[serde(default, skip_serializing_if = "FaultPlan::is_empty")]
    pub faults: FaultPlan,
    /// Which layouts the rollouts run on: the evaluation layouts (default)
    /// or the validation layouts of model selection (`space train
    /// --val-every`).
    #[serde(default, skip_serializing_if = "LayoutSet::is_evaluation")]
    pub layouts: LayoutSet,
    /// Record the scene of rollouts `0..record` per tick
    /// ([`RolloutOutcome::scene_trace`], for `space eval --record`). Only
    /// reads the state, so the outcomes are the same; 0 (the default) is
    /// left out of the JSON, so settings without it keep their cache keys.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub record: usize,
}

fn is_zero(n: &usize) -> bool {
    *n == 0
}

/// The layouts an evaluation's rollouts run on.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LayoutSet {
    /// Rollout `i`: evaluation layout `i mod 10` jittered by seed `seed + i`
    /// ([`Task::eval_layout`]).
    #[default]
    Evaluation,
    /// Rollout `i`: validation layout `i` with seed `seed + i`
    /// ([`Task::validation_layout`]; never an evaluation layout).
    Validation,
}

impl LayoutSet {
    /// Whether this is [`LayoutSet::Evaluation`] (left out of results.json).
    pub fn is_evaluation(&self) -> bool {
        *self == Self::Evaluation
    }

    /// Rollout `i`'s layout of `task` for base seed `seed`.
    pub fn layout(self, task: &Task, i: usize, seed: u64) -> Layout {
        let s = seed.wrapping_add(i as u64);
        match self {
            Self::Evaluation => task.eval_layout(i, s),
            Self::Validation => task.validation_layout(i, s),
        }
    }
}

/// What the calibration before an evaluation gave.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub struct CalibSummary {
    /// diag(W0).
    pub w0_diag: [f64; 6],
    /// b0.
    pub b0: [f64; 6],
    /// Gain-tuning: the chosen (Kp ×, Kd ×) and the tracking error of every
    /// candidate, mm.
    pub gain_search: Vec<(f64, f64, f64)>,
    /// Gain-tuning: the chosen (Kp ×, Kd ×).
    pub chosen_gains: Option<(f64, f64)>,
}

/// An evaluation's (or a shard's) results.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvalOutcome {
    /// What was evaluated.
    pub setting: EvalSetting,
    /// What the calibration before the rollouts gave (adapter executors
    /// and gain tuning).
    pub calibration: Option<CalibSummary>,
    /// Rollout indices of this shard, in order.
    pub indices: Vec<usize>,
    /// One outcome per rollout of `indices`.
    pub outcomes: Vec<RolloutOutcome>,
}

/// `i/n`: the `i`-th (0-based) of `n` interleaved slices of the rollouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct Shard {
    /// This shard, 0-based.
    pub index: usize,
    /// Number of shards.
    pub count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Self { index: 0, count: 1 }
    }
}

impl Shard {
    /// `i/n` from the command line; the error is the message to show.
    pub fn parse(s: &str) -> std::result::Result<Self, String> {
        let (i, n) = s
            .split_once('/')
            .ok_or_else(|| format!("--shard `{s}`: use i/n, e.g. 0/4"))?;
        let index: usize = i
            .trim()
            .parse()
            .map_err(|_| format!("--shard `{s}`: `{i}` is not a number"))?;
        let count: usize = n
            .trim()
            .parse()
            .map_err(|_| format!("--shard `{s}`: `{n}` is not a number"))?;
        if count == 0 || index >= count {
            return Err(format!("--shard `{s}`: need 0 <= i < n"));
        }
        Ok(Self { index, count })
    }

    /// `--shard`'s value: `i/n`, or `auto` / `auto/N` to read the index
    /// (and count) that the cluster's scheduler set in the environment,
    /// looked up with `env`:
    ///
    /// - a Slurm job array (`sbatch --array=…`): the index is
    ///   (`SLURM_ARRAY_TASK_ID` − `SLURM_ARRAY_TASK_MIN`) /
    ///   `SLURM_ARRAY_TASK_STEP` (min 0 and step 1 where unset), the count
    ///   `SLURM_ARRAY_TASK_COUNT` (`auto/N` must agree with it);
    /// - a Kubernetes Indexed Job: the index is `JOB_COMPLETION_INDEX`, the
    ///   count the job's `completions`, given as `auto/N` (Kubernetes does
    ///   not set it).
    ///
    /// The error is the message to show.
    ///
    /// ```
    /// use space_cli::engine::Shard;
    /// let slurm = |k: &str| match k {
    ///     "SLURM_ARRAY_TASK_ID" => Some("3".to_string()),
    ///     "SLURM_ARRAY_TASK_MIN" => Some("1".to_string()),
    ///     "SLURM_ARRAY_TASK_COUNT" => Some("3".to_string()),
    ///     _ => None,
    /// };
    /// assert_eq!(Shard::from_flag("auto", &slurm), Ok(Shard { index: 2, count: 3 }));
    /// let k8s = |k: &str| (k == "JOB_COMPLETION_INDEX").then(|| "0".to_string());
    /// assert_eq!(Shard::from_flag("auto/4", &k8s), Ok(Shard { index: 0, count: 4 }));
    /// ```
    pub fn from_flag(
        s: &str,
        env: &dyn Fn(&str) -> Option<String>,
    ) -> std::result::Result<Self, String> {
        let Some(rest) = s.strip_prefix("auto") else {
            return Self::parse(s);
        };
        let given: Option<usize> = match rest {
            "" => None,
            r => Some(
                r.strip_prefix('/')
                    .and_then(|n| n.trim().parse().ok())
                    .filter(|&n| n > 0)
                    .ok_or_else(|| format!("--shard `{s}`: use auto or auto/N with N ≥ 1"))?,
            ),
        };
        let number = |name: &str| -> std::result::Result<Option<usize>, String> {
            env(name)
                .map(|v| {
                    v.trim()
                        .parse::<usize>()
                        .map_err(|_| format!("--shard {s}: {name}=`{v}` is not a count"))
                })
                .transpose()
        };
        let (index, count) = if let Some(id) = number("SLURM_ARRAY_TASK_ID")? {
            let min = number("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
            let step = number("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
            let offset = id
                .checked_sub(min)
                .filter(|o| o % step == 0)
                .ok_or_else(|| {
                    format!(
                        "--shard {s}: SLURM_ARRAY_TASK_ID {id} is not MIN {min} + k × STEP {step}"
                    )
                })?;
            let count = match (number("SLURM_ARRAY_TASK_COUNT")?, given) {
                (Some(c), Some(n)) if c != n => {
                    return Err(format!(
                    "--shard {s}: the Slurm array has {c} tasks (SLURM_ARRAY_TASK_COUNT), not {n}"
                ))
                }
                (Some(c), _) | (None, Some(c)) => c,
                (None, None) => {
                    return Err(format!(
                        "--shard {s}: SLURM_ARRAY_TASK_COUNT is not set: use --shard auto/N"
                    ))
                }
            };
            (offset / step, count)
        } else if let Some(index) = number("JOB_COMPLETION_INDEX")? {
            let count = given.ok_or_else(|| {
                format!(
                    "--shard {s}: a Kubernetes Indexed Job does not say its size: use \
                     --shard auto/N with N its completions"
                )
            })?;
            (index, count)
        } else {
            return Err(format!(
                "--shard {s}: neither SLURM_ARRAY_TASK_ID (a Slurm job array) nor \
                 JOB_COMPLETION_INDEX (a Kubernetes Indexed Job) is set; use --shard i/n"
            ));
        };
        if index >= count {
            return Err(format!(
                "--shard {s}: index {index} is not below the count {count}"
            ));
        }
        Ok(Self { index, count })
    }

    /// This shard's items out of `0..total` (every n-th from i).
    pub fn indices(&self, total: usize) -> Vec<usize> {
        (self.index..total).step_by(self.count).collect()
    }
}

/// The gain-tuning grid of the paper: Kp × {2, 4, 6, 8}, Kd × {1, 2, 3, 4}.
pub const GAIN_GRID_KP: [f64; 4] = [2.0, 4.0, 6.0, 8.0];
/// See [`GAIN_GRID_KP`].
pub const GAIN_GRID_KD: [f64; 4] = [1.0, 2.0, 3.0, 4.0];

/// The adapter parameters the setting's executor runs with: frozen for
/// offline only, RLS for offline + RLS (the setting's own RLS rule, else
/// [`UpdateRule::rls_default`]).
fn adapter_params(setting: &EvalSetting) -> Result<ValidAdapterParams> {
    let p = setting.adapter;
    Ok(match setting.executor {
        ExecutorKind::AdapterOffline => p.frozen(),
        ExecutorKind::AdapterRls if !matches!(p.get().update, UpdateRule::Rls { .. }) => {
            AdapterParams {
                update: UpdateRule::rls_default(),
                ..*p.get()
            }
            .check()?
        }
        _ => p,
    })
}

/// What [`prepare`] makes of a setting before its rollouts: the calibrated
/// adapter, the arm to deploy and what the calibration gave. It depends on
/// the setting alone, not on the policy, so one preparation serves every
/// evaluation of the setting ([`evaluate_prepared`]).
#[derive(Clone, Debug)]
pub struct Prepared {
    /// The adapter the executor starts every rollout from (adapter executors).
    pub adapter: Option<ActionAdapter>,
    /// The arm the rollouts run on (the setting's, or gain tuning's choice).
    pub arm: ArmSpec,
    /// What the calibration gave.
    pub calibration: Option<CalibSummary>,
}

/// Calibrate (and for gain tuning, search the gains) as the setting asks.
pub fn prepare(setting: &EvalSetting) -> Result<Prepared> {
    let (adapter, arm, calibration) = prepare_parts(setting)?;
    Ok(Prepared {
        adapter,
        arm,
        calibration,
    })
}

fn prepare_parts(
    setting: &EvalSetting,
) -> Result<(Option<ActionAdapter>, ArmSpec, Option<CalibSummary>)> {
    let task = Task::new(setting.task.clone())?;
    let params = adapter_params(setting)?;
    match setting.executor {
        ExecutorKind::AdapterOnline => Ok((
            Some(ActionAdapter::identity(params)),
            setting.arm.clone(),
            None,
        )),
        ExecutorKind::AdapterRls if setting.adapter_file.is_some() => anyhow::bail!(
            "executor adapter-rls starts RLS from the calibration's information matrix, which \
             a saved adapter does not hold: leave out --adapter-file to calibrate"
        ),
        ExecutorKind::Adapter | ExecutorKind::AdapterOffline if setting.adapter_file.is_some() => {
            let path = setting
                .adapter_file
                .as_deref()
                .unwrap_or(std::path::Path::new(""));
            let saved = ActionAdapter::load(path)
                .with_context(|| format!("cannot load the adapter {}", path.display()))?;
            let adapter = ActionAdapter::new(*saved.w0(), *saved.b0(), params);
            let summary = CalibSummary {
                w0_diag: std::array::from_fn(|i| adapter.w0()[(i, i)]),
                b0: std::array::from_fn(|i| adapter.b0()[i]),
                ..Default::default()
            };
            Ok((Some(adapter), setting.arm.clone(), Some(summary)))
        }
        ExecutorKind::Adapter | ExecutorKind::AdapterOffline | ExecutorKind::AdapterRls => {
            let mut env = task_env(setting.robot, &task, &setting.arm)?;
            let (adapter, _) = calibrate(&mut env, &setting.calib, params, setting.calib_seed)?;
            let summary = CalibSummary {
                w0_diag: std::array::from_fn(|i| adapter.w0()[(i, i)]),
                b0: std::array::from_fn(|i| adapter.b0()[i]),
                ..Default::default()
            };
            Ok((Some(adapter), setting.arm.clone(), Some(summary)))
        }
        ExecutorKind::GainTuned => {
            // The calibration data on the deployed gains is the reference.
            let mut env = task_env(setting.robot, &task, &setting.arm)?;
            let (_, data) = calibrate(&mut env, &setting.calib, params, setting.calib_seed)?;
            let grid: Vec<(f64, f64)> = GAIN_GRID_KP
                .iter()
                .flat_map(|&kp| GAIN_GRID_KD.iter().map(move |&kd| (kp, kd)))
                .collect();
            let errors: Vec<Result<(f64, f64, f64)>> = grid
                .par_iter()
                .map(|&(kp, kd)| {
                    let spec = ArmSpec {
                        kp_scale: setting.arm.kp_scale * kp,
                        kd_scale: setting.arm.kd_scale * kd,
                        ..setting.arm.clone()
                    };
                    let mut env = task_env(setting.robot, &task, &spec)?;
                    Ok((kp, kd, raw_tracking_error_mm(&mut env, &data)?))
                })
                .collect();
            let errors = errors.into_iter().collect::<Result<Vec<_>>>()?;
            let best = errors
                .iter()
                .filter(|e| e.2.is_finite())
                .min_by(|a, b| a.2.total_cmp(&b.2))
                .copied()
                .context("every gain setting diverged")?;
            let spec = ArmSpec {
                kp_scale: setting.arm.kp_scale * best.0,
                kd_scale: setting.arm.kd_scale * best.1,
                ..setting.arm.clone()
            };
            Ok((
                None,
                spec,
                Some(CalibSummary {
                    gain_search: errors,
                    chosen_gains: Some((best.0, best.1)),
                    ..Default::default()
                }),
            ))
        }
        _ => Ok((None, setting.arm.clone(), None)),
    }
}

/// Evaluate `policy` on this shard of the setting's rollouts, in parallel on
/// the current rayon pool. Deterministic: rollout `i` depends only on the
/// setting and `i`.
pub fn evaluate(
    setting: &EvalSetting,
    policy: &SimPolicy,
    shard: Shard,
    progress: &(dyn Fn() + Sync),
) -> Result<EvalOutcome> {
    evaluate_watched(setting, policy, shard, progress, None)
}

/// Sees an evaluation's rollouts while they run (`space eval --live`):
/// each rollout's start, its scene at the reset and after every tick, and
/// its end. A watched evaluation runs its rollouts one after another.
pub trait EvalWatcher {
    /// Rollout `index` starts at `layout`.
    fn begin(&mut self, index: usize, layout: &Layout);
    /// The scene (`trace`'s geometry) at `frame`.
    fn frame(&mut self, trace: &SceneTrace, frame: &SceneFrame);
    /// The rollout that began last ended with `outcome`.
    fn end(&mut self, outcome: &RolloutOutcome);
}

/// [`evaluate`], showing every rollout to `watch` (if any) as it runs;
/// the same outcome as [`evaluate`].
pub fn evaluate_watched(
    setting: &EvalSetting,
    policy: &SimPolicy,
    shard: Shard,
    progress: &(dyn Fn() + Sync),
    watch: Option<&mut dyn EvalWatcher>,
) -> Result<EvalOutcome> {
    check_target(setting, policy)?;
    let prepared = prepare(setting)?;
    evaluate_prepared_watched(setting, &prepared, policy, shard, progress, watch)
}

/// Fails when the setting's executor cannot run `policy`'s actions.
fn check_target(setting: &EvalSetting, policy: &SimPolicy) -> Result<()> {
    let needed = setting.executor.mode().required_target();
    let has = Policy::<TaskObs>::target(policy);
    if has != needed {
        anyhow::bail!(
            "executor {} needs a policy that predicts {:?}; this one predicts {:?}",
            setting.executor.name(),
            needed,
            has
        );
    }
    Ok(())
}

/// [`evaluate`] with the calibration done beforehand by [`prepare`] for
/// this `setting` (so several policies, e.g. the checkpoints of one
/// training run, are evaluated after one calibration). The same outcome as
/// [`evaluate`].
pub fn evaluate_prepared(
    setting: &EvalSetting,
    prepared: &Prepared,
    policy: &SimPolicy,
    shard: Shard,
    progress: &(dyn Fn() + Sync),
) -> Result<EvalOutcome> {
    evaluate_prepared_watched(setting, prepared, policy, shard, progress, None)
}

fn evaluate_prepared_watched(
    setting: &EvalSetting,
    prepared: &Prepared,
    policy: &SimPolicy,
    shard: Shard,
    progress: &(dyn Fn() + Sync),
    mut watch: Option<&mut dyn EvalWatcher>,
) -> Result<EvalOutcome> {
    check_target(setting, policy)?;
    let Prepared {
        adapter,
        arm: spec,
        calibration,
    } = prepared;
    let calibration = calibration.clone();
    let task = Task::new(setting.task.clone())?;
    let horizon = Policy::<TaskObs>::horizon(policy);
    let make_exec = || {
        let execution = Execution::new(setting.executor.mode(), adapter.clone())?;
        Executor::new(execution, setting.exec, horizon)
    };
    let indices = shard.indices(setting.rollouts);
    let layout = |i: usize| setting.layouts.layout(&task, i, setting.seed);
    let options = |i: usize| RolloutOptions {
        continuous: setting.continuous,
        trace: setting.trace,
        scene: i < setting.record,
    };
    let outcomes: Vec<RolloutOutcome> = if setting.continuous || watch.is_some() {
        let mut env = rollout_env(setting, &task, spec)?;
        let mut exec = make_exec()?;
        let mut pol = policy.clone();
        let mut out = Vec::new();
        for &i in &indices {
            let at = layout(i);
            let o = match watch.as_deref_mut() {
                Some(w) => {
                    w.begin(i, &at);
                    let o = rollout_watched(
                        &mut env,
                        &mut exec,
                        &mut pol,
                        at,
                        options(i),
                        Some(&mut |t: &SceneTrace, f: &SceneFrame| w.frame(t, f)),
                    )?;
                    w.end(&o);
                    o
                }
                None => rollout(&mut env, &mut exec, &mut pol, at, options(i))?,
            };
            out.push(o);
            progress();
        }
        out
    } else {
        let results: Vec<Result<RolloutOutcome>> = indices
            .par_iter()
            .map_init(
                || -> Result<(AnyTaskEnv, Executor, SimPolicy)> {
                    Ok((
                        rollout_env(setting, &task, spec)?,
                        make_exec()?,
                        policy.clone(),
                    ))
                },
                |state, &i| {
                    let (env, exec, pol) = state.as_mut().map_err(|e| anyhow::anyhow!("{e:#}"))?;
                    let r = rollout(env, exec, pol, layout(i), options(i));
                    progress();
                    Ok(r?)
                },
            )
            .collect();
        results.into_iter().collect::<Result<Vec<_>>>()?
    };
    Ok(EvalOutcome {
        setting: setting.clone(),
        calibration,
        indices,
        outcomes,
    })
}

/// Combine shards of one evaluation (same setting) into one, ordered by
/// rollout index. Fails on overlapping or missing rollouts.
pub fn merge_outcomes(mut parts: Vec<EvalOutcome>) -> Result<EvalOutcome> {
    let first = parts.first().context("nothing to merge")?.clone();
    let total = first.setting.rollouts;
    let key = serde_json::to_string(&first.setting)?;
    let mut all: Vec<(usize, RolloutOutcome)> = Vec::new();
    for p in parts.drain(..) {
        if serde_json::to_string(&p.setting)? != key {
            anyhow::bail!("the shards come from different settings; merge shards of one run");
        }
        all.extend(p.indices.into_iter().zip(p.outcomes));
    }
    all.sort_by_key(|a| a.0);
    for (k, (i, _)) in all.iter().enumerate() {
        if *i != k {
            anyhow::bail!(
                "rollout {k} of {total} is {} (a shard is missing or was merged twice)",
                if *i > k { "missing" } else { "duplicated" }
            );
        }
    }
    if all.len() != total {
        anyhow::bail!(
            "{} of {total} rollouts present: a shard is missing",
            all.len()
        );
    }
    let (indices, outcomes) = all.into_iter().unzip();
    Ok(EvalOutcome {
        setting: first.setting,
        calibration: first.calibration,
        indices,
        outcomes,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An environment of `vars`.
    fn env<'a>(vars: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
        move |k| {
            vars.iter()
                .find(|(n, _)| *n == k)
                .map(|(_, v)| v.to_string())
        }
    }

    #[test]
    fn auto_shards_read_slurm_arrays_and_kubernetes_indexed_jobs() {
        let shard = |s: &str, vars: &[(&str, &str)]| Shard::from_flag(s, &env(vars));
        let at = |index, count| Ok(Shard { index, count });
        // i/n as before, whatever the environment says
        assert_eq!(shard("1/4", &[("SLURM_ARRAY_TASK_ID", "0")]), at(1, 4));
        // sbatch --array=0-2
        let slurm = [
            ("SLURM_ARRAY_TASK_ID", "2"),
            ("SLURM_ARRAY_TASK_MIN", "0"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert_eq!(shard("auto", &slurm), at(2, 3));
        assert_eq!(shard("auto/3", &slurm), at(2, 3));
        let e = shard("auto/4", &slurm).unwrap_err();
        assert!(e.contains("has 3 tasks"), "{e}");
        // sbatch --array=1-7:3 (ids 1, 4, 7)
        let stepped = [
            ("SLURM_ARRAY_TASK_ID", "7"),
            ("SLURM_ARRAY_TASK_MIN", "1"),
            ("SLURM_ARRAY_TASK_STEP", "3"),
            ("SLURM_ARRAY_TASK_COUNT", "3"),
        ];
        assert_eq!(shard("auto", &stepped), at(2, 3));
        // a Kubernetes Indexed Job needs its size
        let k8s = [("JOB_COMPLETION_INDEX", "3")];
        assert_eq!(shard("auto/4", &k8s), at(3, 4));
        assert!(shard("auto", &k8s).unwrap_err().contains("auto/N"));
        assert!(shard("auto/3", &k8s).unwrap_err().contains("not below"));
        // neither, or nonsense
        assert!(shard("auto", &[])
            .unwrap_err()
            .contains("neither SLURM_ARRAY_TASK_ID"));
        assert!(shard("auto/0", &k8s).is_err());
        assert!(shard("autox", &k8s).is_err());
        assert!(shard("auto", &[("SLURM_ARRAY_TASK_ID", "x")])
            .unwrap_err()
            .contains("not a count"));
    }

    #[test]
    fn offline_rls_runs_rls_with_the_settings_forgetting_or_the_default() {
        let mut s = crate::experiments::tests::fr3_setting();
        s.executor = ExecutorKind::AdapterRls;
        assert_eq!(s.executor.mode(), ExecMode::Adapter);
        let p = adapter_params(&s).unwrap();
        assert_eq!(p.get().update, UpdateRule::rls_default());
        // The other settings are kept.
        assert_eq!(p.get().limits, s.adapter.get().limits);
        s.adapter = AdapterParams {
            update: UpdateRule::rls(0.9),
            ..Default::default()
        }
        .check()
        .unwrap();
        assert_eq!(
            adapter_params(&s).unwrap().get().update,
            UpdateRule::rls(0.9)
        );
        // A saved adapter holds no calibration information to start RLS from.
        s.adapter_file = Some("adapter.json".into());
        let err = prepare(&s).unwrap_err().to_string();
        assert!(err.contains("adapter-rls"), "{err}");
    }
}
