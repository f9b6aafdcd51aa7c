//! The experiment engine shared by `eval` and `reproduce`: task environments
//! on either arm, a trained policy reading task observations, calibration,
//! the executors (including the gain-tuning baseline) and parallel, sharded
//! evaluation.

use anyhow::{Context, Result};
use rand::SeedableRng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use space_core::calib::{CalibrationData, ValidCalibParams};
use space_core::exec::{ExecMode, ExecParams, Executor};
use space_core::{
    Action, ActionAdapter, ActionTarget, Arm, Policy, RotationConvention, ValidAdapterParams,
};
use space_policy::MlpPolicy;
use space_sim::robots::ArmSpec;
use space_sim::tasks::rollout::{rollout, RolloutOptions, RolloutOutcome};
use space_sim::tasks::{Fr3TaskEnv, Layout, Task, TaskConfig, TaskEnv, TaskObs, Ur5TaskEnv};
use space_sim::FaultPlan;

use crate::sim::Robot;

/// A task on one of the two arms.
pub(crate) enum SimEnv {
    Fr3(Box<Fr3TaskEnv>),
    Ur5(Box<Ur5TaskEnv>),
}

/// Run `$body` with `$env` bound to the concrete task environment.
macro_rules! on_env {
    ($self:expr, |$env:ident| $body:expr) => {
        match $self {
            SimEnv::Fr3($env) => $body,
            SimEnv::Ur5($env) => $body,
        }
    };
}

impl SimEnv {
    pub(crate) fn new(robot: Robot, task: &Task, spec: &ArmSpec) -> Result<Self> {
        Ok(match robot {
            Robot::Fr3 => SimEnv::Fr3(Box::new(TaskEnv::fr3(task.clone(), spec)?)),
            Robot::Ur5 => SimEnv::Ur5(Box::new(TaskEnv::ur5(task.clone(), spec)?)),
        })
    }

    /// The calibration motion from the arm's home pose, and the adapter fit.
    pub(crate) fn calibrate(
        &mut self,
        calib: &ValidCalibParams,
        adapter: ValidAdapterParams,
        seed: u64,
    ) -> Result<(ActionAdapter, CalibrationData)> {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        on_env!(self, |env| {
            env.reset_eval(0, seed)?;
            let home = env.embodiment().home();
            let r = space_sim::replay::calibrate(
                env.embodiment_mut(),
                calib,
                adapter,
                &mut rng,
                |a, _| {
                    a.reset(&home).map_err(|e| space_core::Error::ArmFault {
                        reason: e.to_string(),
                    })
                },
            )
            .context("calibration failed")?;
            Ok(r)
        })
    }

    /// Send each trajectory's recorded state deltas as raw commands from the
    /// home pose and return the mean position error (mm) against the
    /// recorded trajectory, relative to its start.
    pub(crate) fn raw_tracking_error_mm(&mut self, data: &CalibrationData) -> Result<f64> {
        on_env!(self, |env| {
            env.reset_eval(0, 0)?;
            let home = env.embodiment().home();
            let arm = env.embodiment_mut();
            let (mut sum, mut n) = (0.0, 0usize);
            for traj in &data.trajectories {
                arm.reset(&home)?;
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
        })
    }

    /// Inject `plan`'s faults into the following rollouts.
    pub(crate) fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        on_env!(self, |env| env.embodiment_mut().set_faults(plan))?;
        Ok(())
    }

    pub(crate) fn rollout(
        &mut self,
        exec: &mut Executor,
        policy: &mut SimPolicy,
        layout: Layout,
        options: RolloutOptions,
    ) -> Result<RolloutOutcome> {
        Ok(on_env!(self, |env| rollout(
            env.as_mut(),
            exec,
            policy,
            layout,
            options
        ))?)
    }
}

/// A trained [`MlpPolicy`] reading the simulator's [`TaskObs`]: the flat
/// observation is re-ordered into the policy's feature layout by name.
#[derive(Clone)]
pub(crate) struct SimPolicy {
    inner: MlpPolicy,
    index_map: Vec<usize>,
    flat: [f64; TaskObs::DIM],
    task_obs: Vec<f64>,
    features: Vec<f32>,
}

impl SimPolicy {
    pub(crate) fn new(inner: MlpPolicy) -> Result<Self> {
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

    pub(crate) fn load(dir: &std::path::Path) -> Result<Self> {
        let p = MlpPolicy::load(dir).with_context(|| {
            format!(
                "cannot load a policy from {} (train one with `space train`)",
                dir.display()
            )
        })?;
        Self::new(p)
    }

    pub(crate) fn inner(&self) -> &MlpPolicy {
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

/// How a policy's actions become commands (SPEC §4 rows and baselines).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub(crate) enum ExecutorKind {
    /// A command policy, its commands sent as predicted.
    Command,
    /// Δp through the adapter: calibrated W0, b0 and LMS online (SPACE).
    Adapter,
    /// Offline only: calibrated W0, b0, no online update.
    AdapterOffline,
    /// Online only: W = I, b = 0, LMS online.
    AdapterOnline,
    /// Δp sent as the command (no adapter).
    Raw,
    /// Δp accumulated over the executed chunk.
    Accumulate,
    /// Δp raw on the gains that tracked the calibration data best.
    GainTuned,
}

impl ExecutorKind {
    pub(crate) const NAMES: &'static [&'static str] = &[
        "command",
        "adapter",
        "adapter-offline",
        "adapter-online",
        "raw",
        "accumulate",
        "gain-tuned",
    ];

    pub(crate) fn parse(s: &str) -> Option<Self> {
        Some(match s {
            "command" => Self::Command,
            "adapter" => Self::Adapter,
            "adapter-offline" => Self::AdapterOffline,
            "adapter-online" => Self::AdapterOnline,
            "raw" => Self::Raw,
            "accumulate" => Self::Accumulate,
            "gain-tuned" => Self::GainTuned,
            _ => return None,
        })
    }

    pub(crate) fn mode(self) -> ExecMode {
        match self {
            Self::Command => ExecMode::Command,
            Self::Adapter | Self::AdapterOffline | Self::AdapterOnline => ExecMode::Adapter,
            Self::Raw | Self::GainTuned => ExecMode::Raw,
            Self::Accumulate => ExecMode::Accumulate,
        }
    }

    pub(crate) fn name(self) -> &'static str {
        match self {
            Self::Command => "command",
            Self::Adapter => "adapter",
            Self::AdapterOffline => "adapter-offline",
            Self::AdapterOnline => "adapter-online",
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
pub(crate) struct EvalSetting {
    pub(crate) robot: Robot,
    pub(crate) arm: ArmSpec,
    pub(crate) task: TaskConfig,
    pub(crate) executor: ExecutorKind,
    pub(crate) exec: ExecParams,
    pub(crate) calib: ValidCalibParams,
    pub(crate) calib_seed: u64,
    pub(crate) adapter: ValidAdapterParams,
    /// Rollouts in the whole evaluation (all shards).
    pub(crate) rollouts: usize,
    /// Seed of rollout 0 (rollout i uses seed + i and layout i mod 10).
    pub(crate) seed: u64,
    /// Keep the adapter across rollouts (sequential, one worker).
    pub(crate) continuous: bool,
    /// Record adapter-bias traces.
    pub(crate) trace: bool,
    /// Use this saved adapter (`space calibrate`) instead of calibrating.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub(crate) adapter_file: Option<std::path::PathBuf>,
    /// Faults injected into every rollout (not into the calibration).
    #[serde(default, skip_serializing_if = "FaultPlan::is_empty")]
    pub(crate) faults: FaultPlan,
}

/// What the calibration before an evaluation gave.
#[derive(Clone, Debug, Default, Serialize, Deserialize)]
pub(crate) struct CalibSummary {
    /// diag(W0).
    pub(crate) w0_diag: [f64; 6],
    /// b0.
    pub(crate) b0: [f64; 6],
    /// Gain-tuning: the chosen (Kp ×, Kd ×) and the tracking error of every
    /// candidate, mm.
    pub(crate) gain_search: Vec<(f64, f64, f64)>,
    pub(crate) chosen_gains: Option<(f64, f64)>,
}

/// An evaluation's (or a shard's) results.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub(crate) struct EvalOutcome {
    pub(crate) setting: EvalSetting,
    pub(crate) calibration: Option<CalibSummary>,
    /// Rollout indices of this shard, in order.
    pub(crate) indices: Vec<usize>,
    pub(crate) outcomes: Vec<RolloutOutcome>,
}

/// `i/n`: the `i`-th (0-based) of `n` interleaved slices of the rollouts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub(crate) struct Shard {
    pub(crate) index: usize,
    pub(crate) count: usize,
}

impl Default for Shard {
    fn default() -> Self {
        Self { index: 0, count: 1 }
    }
}

impl Shard {
    pub(crate) fn parse(s: &str) -> std::result::Result<Self, String> {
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

    /// This shard's items out of `0..total` (every n-th from i).
    pub(crate) fn indices(&self, total: usize) -> Vec<usize> {
        (self.index..total).step_by(self.count).collect()
    }
}

/// The gain-tuning grid of the paper: Kp × {2, 4, 6, 8}, Kd × {1, 2, 3, 4}.
pub(crate) const GAIN_GRID_KP: [f64; 4] = [2.0, 4.0, 6.0, 8.0];
pub(crate) const GAIN_GRID_KD: [f64; 4] = [1.0, 2.0, 3.0, 4.0];

fn adapter_params(setting: &EvalSetting) -> ValidAdapterParams {
    let mut p = setting.adapter;
    if setting.executor == ExecutorKind::AdapterOffline {
        p = p.frozen();
    }
    p
}

/// Calibrate (and for gain tuning, search the gains) as the setting asks.
/// Returns the adapter, the arm spec to deploy and the summary.
pub(crate) fn prepare(
    setting: &EvalSetting,
) -> Result<(Option<ActionAdapter>, ArmSpec, Option<CalibSummary>)> {
    let task = Task::new(setting.task.clone())?;
    let params = adapter_params(setting);
    match setting.executor {
        ExecutorKind::AdapterOnline => Ok((
            Some(ActionAdapter::identity(params)),
            setting.arm.clone(),
            None,
        )),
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
        ExecutorKind::Adapter | ExecutorKind::AdapterOffline => {
            let mut env = SimEnv::new(setting.robot, &task, &setting.arm)?;
            let (adapter, _) = env.calibrate(&setting.calib, params, setting.calib_seed)?;
            let summary = CalibSummary {
                w0_diag: std::array::from_fn(|i| adapter.w0()[(i, i)]),
                b0: std::array::from_fn(|i| adapter.b0()[i]),
                ..Default::default()
            };
            Ok((Some(adapter), setting.arm.clone(), Some(summary)))
        }
        ExecutorKind::GainTuned => {
            // The calibration data on the deployed gains is the reference.
            let mut env = SimEnv::new(setting.robot, &task, &setting.arm)?;
            let (_, data) = env.calibrate(&setting.calib, params, setting.calib_seed)?;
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
                    let mut env = SimEnv::new(setting.robot, &task, &spec)?;
                    Ok((kp, kd, env.raw_tracking_error_mm(&data)?))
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
pub(crate) fn evaluate(
    setting: &EvalSetting,
    policy: &SimPolicy,
    shard: Shard,
    progress: &(dyn Fn() + Sync),
) -> Result<EvalOutcome> {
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
    let (adapter, spec, calibration) = prepare(setting)?;
    let task = Task::new(setting.task.clone())?;
    let horizon = Policy::<TaskObs>::horizon(policy);
    let make_exec = || {
        Executor::new(
            setting.executor.mode(),
            setting.exec,
            horizon,
            adapter.clone(),
        )
    };
    let indices = shard.indices(setting.rollouts);
    let layout = |i: usize| task.eval_layout(i, setting.seed.wrapping_add(i as u64));
    let options = RolloutOptions {
        continuous: setting.continuous,
        trace: setting.trace,
    };
    let outcomes: Vec<RolloutOutcome> = if setting.continuous {
        let mut env = SimEnv::new(setting.robot, &task, &spec)?;
        env.set_faults(setting.faults)?;
        let mut exec = make_exec()?;
        let mut pol = policy.clone();
        let mut out = Vec::new();
        for &i in &indices {
            out.push(env.rollout(&mut exec, &mut pol, layout(i), options)?);
            progress();
        }
        out
    } else {
        let results: Vec<Result<RolloutOutcome>> = indices
            .par_iter()
            .map_init(
                || -> Result<(SimEnv, Executor, SimPolicy)> {
                    let mut env = SimEnv::new(setting.robot, &task, &spec)?;
                    env.set_faults(setting.faults)?;
                    Ok((env, make_exec()?, policy.clone()))
                },
                |state, &i| {
                    let (env, exec, pol) = state.as_mut().map_err(|e| anyhow::anyhow!("{e:#}"))?;
                    let r = env.rollout(exec, pol, layout(i), options);
                    progress();
                    r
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
pub(crate) fn merge_outcomes(mut parts: Vec<EvalOutcome>) -> Result<EvalOutcome> {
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
