//! Policy rollouts on a task: any [`Policy`] over [`TaskObs`], driven by a
//! `space-core` [`Executor`] (command, Δp + adapter, Δp raw, delta
//! accumulation), judged by the task's success predicate.
//!
//! A rollout resets the environment to a layout, resets the executor (and
//! with it the adapter to its calibrated `W0, b0`, unless the rollout is
//! *continuous*), then ticks until success or the time limit. A fault of the
//! arm or the policy ends the rollout with [`RolloutEnd::Fault`] and its
//! reason instead of aborting a sweep; a non-finite adapter state is
//! reported the same way.

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};
use space_core::exec::Executor;
use space_core::{Policy, Pose};

use super::{Embodiment, Layout, TaskEnv, TaskObs};
use crate::faults::FaultEvent;
use crate::rapier::TableConfig;
use crate::Result;

/// How a rollout ended.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum RolloutEnd {
    /// The task succeeded (at [`RolloutOutcome::completion_time_s`]).
    Success,
    /// The time limit passed without success.
    TimeLimit,
    /// The arm, the policy or the adapter failed; the rollout stopped.
    Fault {
        /// What failed.
        reason: String,
    },
}

/// What a rollout achieved.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RolloutOutcome {
    /// Evaluation layout index, if the layout was one.
    pub layout: Option<usize>,
    /// The rollout seed (layout jitter, sensor noise).
    pub seed: u64,
    /// Whether the task succeeded.
    pub success: bool,
    /// Time of the first success, s.
    pub completion_time_s: Option<f64>,
    /// Ticks run.
    pub ticks: u64,
    /// How it ended.
    pub end: RolloutEnd,
    /// Mean distance between the policy's per-step target Δp and the
    /// achieved one, mm per tick (translation; `None` for command policies,
    /// whose actions are not motions).
    #[serde(default)]
    pub tracking_error_mm: Option<f64>,
    /// Adapter bias `b` after every tick (base frame, m and rad; empty
    /// unless tracing was asked for and the executor has an adapter).
    pub bias_trace: Vec<[f64; 6]>,
    /// Gripper target after every tick, [0, 1] (empty unless tracing).
    pub gripper_trace: Vec<f64>,
    /// After every tick: the measured TCP position then the object's centre,
    /// base frame, m (`[tcp x, y, z, object x, y, z]`; empty unless tracing).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub path_trace: Vec<[f64; 6]>,
    /// The faults injected into this rollout (see [`crate::faults`]).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub faults: Vec<FaultEvent>,
    /// Ticks whose pose reading was missing or irregular, so the adapter
    /// did not learn from them ([`space_core::exec::TickReport::fresh`]).
    #[serde(default, skip_serializing_if = "is_zero")]
    pub stale_ticks: u64,
    /// Whether the gripper target went above 0.5 at any tick (traced or
    /// not): a failed rollout that never closed it failed before its grasp.
    /// `None` in outcomes written before it was recorded (2026-12-17).
    #[serde(default)]
    pub gripper_closed: Option<bool>,
    /// The scene at the reset and after every tick, for a viewer (`None`
    /// unless [`RolloutOptions::scene`]; never serialised: it is recorded
    /// to MCAP, not to results.json).
    #[serde(skip)]
    pub scene_trace: Option<SceneTrace>,
}

/// What a rollout's scene looked like, tick by tick
/// ([`RolloutOptions::scene`]): the geometry once, then one
/// [`SceneFrame`] at the reset and one after every tick.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneTrace {
    /// The table, if the scene has one.
    pub table: Option<TableConfig>,
    /// Full edge lengths of every free object, m (`None` where the scene
    /// does not say).
    pub object_sizes_m: Vec<Option<Vector3<f64>>>,
    /// Full edge lengths of every fixture, m.
    pub fixture_sizes_m: Vec<Option<Vector3<f64>>>,
    /// The state at the reset (`elapsed_s` 0), then after every tick.
    pub frames: Vec<SceneFrame>,
}

/// The scene at one instant of a rollout; every pose in the base frame.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SceneFrame {
    /// Time since the reset, s ([`TaskEnv::elapsed_s`]).
    pub elapsed_s: f64,
    /// The true pose of every moving link's frame
    /// ([`Embodiment::link_poses`]; empty for an embodiment without links).
    pub link_poses: Vec<Pose>,
    /// The measured TCP pose (what the policy observes; the TCP columns of
    /// [`RolloutOutcome::path_trace`] at the same tick).
    pub tcp: Pose,
    /// The finger opening, m.
    pub finger_width_m: f64,
    /// The pose of every free object's centre (identity where the scene
    /// has none).
    pub objects: Vec<Pose>,
    /// The pose of every fixture's centre.
    pub fixtures: Vec<Pose>,
    /// The policy's newest chunk as a path, base frame, m: the TCP position
    /// it was planned at, then that plus the running sum of each action's
    /// linear part (for a Δp policy the motion it predicts; for a command
    /// policy the motion it commands, which a lagging arm achieves only in
    /// part). Empty before the first plan, and for a recording's expert.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub plan: Vec<Vector3<f64>>,
}

impl SceneFrame {
    /// The scene of `env` now.
    pub fn of<E: Embodiment>(env: &TaskEnv<E>) -> Self {
        let emb = env.embodiment();
        let scene = emb.scene();
        let mut link_poses = Vec::new();
        emb.link_poses(&mut link_poses);
        Self {
            elapsed_s: env.elapsed_s(),
            link_poses,
            tcp: emb.tcp_to_base(),
            finger_width_m: emb.finger_width(),
            objects: (0..scene.num_objects())
                .map(|i| scene.object_pose(i).unwrap_or_else(Pose::identity))
                .collect(),
            fixtures: (0..scene.num_fixtures())
                .map(|i| scene.fixture_pose(i).unwrap_or_else(Pose::identity))
                .collect(),
            plan: Vec::new(),
        }
    }

    /// [`SceneFrame::of`] with `exec`'s newest chunk as its [`plan`](Self::plan).
    pub fn with_plan<E: Embodiment>(env: &TaskEnv<E>, exec: &Executor) -> Self {
        let mut frame = Self::of(env);
        if let Some((chunk, at)) = exec.latest_chunk() {
            let mut p = at.position;
            frame.plan.reserve(chunk.len() + 1);
            frame.plan.push(p);
            for a in chunk {
                p += a.motion.fixed_rows::<3>(0);
                frame.plan.push(p);
            }
        }
        frame
    }
}

impl SceneTrace {
    /// The geometry of `env`'s scene and its state now as the first frame.
    pub fn start<E: Embodiment>(env: &TaskEnv<E>) -> Self {
        let scene = env.embodiment().scene();
        Self {
            table: scene.table().cloned(),
            object_sizes_m: (0..scene.num_objects())
                .map(|i| scene.object_size(i))
                .collect(),
            fixture_sizes_m: (0..scene.num_fixtures())
                .map(|i| scene.fixture_size(i))
                .collect(),
            frames: vec![SceneFrame::of(env)],
        }
    }
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Rollout options.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default)]
pub struct RolloutOptions {
    /// Keep the adapter's learned state from the previous rollout (the
    /// "online continuous" ablation) instead of resetting it to `W0, b0`.
    /// Default false.
    pub continuous: bool,
    /// Record the adapter bias and gripper target per tick. Default false.
    pub trace: bool,
    /// Record the scene at the reset and after every tick
    /// ([`RolloutOutcome::scene_trace`], for a viewer). Only reads the
    /// state: the rollout is the same with it or without. Default false.
    pub scene: bool,
}

/// Roll `policy` out on `env` from `layout` through `exec` (see the module
/// docs). Errors only when the environment cannot be reset; faults during
/// the rollout end it with [`RolloutEnd::Fault`].
pub fn rollout<E, P>(
    env: &mut TaskEnv<E>,
    exec: &mut Executor,
    policy: &mut P,
    layout: Layout,
    options: RolloutOptions,
) -> Result<RolloutOutcome>
where
    E: Embodiment,
    P: Policy<TaskObs>,
{
    rollout_watched(env, exec, policy, layout, options, None)
}

/// Something that sees a rollout's scene while it runs (a live viewer):
/// [`rollout_watched`] calls it with the scene's geometry (a
/// [`SceneTrace`] holding only the first frame) at the reset and after
/// every tick.
pub type SceneWatcher<'a> = &'a mut dyn FnMut(&SceneTrace, &SceneFrame);

/// [`rollout`], showing the scene to `watch` at the reset and after every
/// tick. Watching only reads the state: the outcome is the same with a
/// watcher or without.
pub fn rollout_watched<E, P>(
    env: &mut TaskEnv<E>,
    exec: &mut Executor,
    policy: &mut P,
    layout: Layout,
    options: RolloutOptions,
    mut watch: Option<SceneWatcher<'_>>,
) -> Result<RolloutOutcome>
where
    E: Embodiment,
    P: Policy<TaskObs>,
{
    let index = layout.eval_index;
    let seed = layout.seed;
    env.reset(layout)?;
    if options.continuous {
        exec.reset_keep_adapter();
    } else {
        exec.reset();
    }
    let mut bias_trace = Vec::new();
    let mut gripper_trace = Vec::new();
    let mut path_trace = Vec::new();
    let mut end = RolloutEnd::TimeLimit;
    let deltas = exec.mode() != space_core::exec::ExecMode::Command;
    let (mut err_sum, mut err_n) = (0.0, 0usize);
    let mut stale_ticks = 0;
    let mut gripper_closed = false;
    let mut scene_trace = options.scene.then(|| SceneTrace::start(env));
    let geometry = watch.is_some().then(|| SceneTrace::start(env));
    if let (Some(w), Some(g)) = (watch.as_mut(), &geometry) {
        w(g, &g.frames[0]);
    }
    while !env.done() {
        match exec.tick(env, policy) {
            Ok(report) => {
                gripper_closed |= report.gripper > 0.5;
                if !report.fresh {
                    stale_ticks += 1;
                } else if deltas {
                    let e = report.delta_obs.fixed_rows::<3>(0) - report.action.fixed_rows::<3>(0);
                    err_sum += e.norm() * 1e3;
                    err_n += 1;
                }
                if options.trace {
                    if let Some(a) = exec.adapter() {
                        let b = a.b();
                        bias_trace.push([b[0], b[1], b[2], b[3], b[4], b[5]]);
                    }
                    gripper_trace.push(report.gripper);
                    let o = env.obs();
                    let (t, b) = (o.tcp.position, o.object.position);
                    path_trace.push([t.x, t.y, t.z, b.x, b.y, b.z]);
                }
                if scene_trace.is_some() || watch.is_some() {
                    let frame = SceneFrame::with_plan(env, exec);
                    if let (Some(w), Some(g)) = (watch.as_mut(), &geometry) {
                        w(g, &frame);
                    }
                    if let Some(s) = &mut scene_trace {
                        s.frames.push(frame);
                    }
                }
                if let Some(a) = exec.adapter() {
                    if !(a.w().iter().all(|v| v.is_finite()) && a.b().iter().all(|v| v.is_finite()))
                    {
                        end = RolloutEnd::Fault {
                            reason: "the adapter state became non-finite".into(),
                        };
                        break;
                    }
                }
            }
            Err(e) => {
                end = RolloutEnd::Fault {
                    reason: space_core::ErrorChain(&e).to_string(),
                };
                break;
            }
        }
    }
    let success = env.success();
    if success {
        end = RolloutEnd::Success;
    }
    Ok(RolloutOutcome {
        layout: index,
        seed,
        success,
        completion_time_s: env.completion_time_s(),
        ticks: env.ticks(),
        end,
        tracking_error_mm: (err_n > 0).then(|| err_sum / err_n as f64),
        bias_trace,
        gripper_trace,
        path_trace,
        faults: env.embodiment().fault_events().to_vec(),
        stale_ticks,
        gripper_closed: Some(gripper_closed),
        scene_trace,
    })
}

/// Rollouts `range` of an evaluation: rollout `i` runs at evaluation layout
/// `i mod 10`, jittered with seed `seed + i`, so every method in a row meets
/// the same layouts and seeds.
pub fn evaluate<E, P>(
    env: &mut TaskEnv<E>,
    exec: &mut Executor,
    policy: &mut P,
    range: std::ops::Range<usize>,
    seed: u64,
    options: RolloutOptions,
) -> Result<Vec<RolloutOutcome>>
where
    E: Embodiment,
    P: Policy<TaskObs>,
{
    range
        .map(|i| {
            let layout = env.task().eval_layout(i, seed.wrapping_add(i as u64));
            rollout(env, exec, policy, layout, options)
        })
        .collect()
}

/// A binomial proportion with its Wilson 95 % interval.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SuccessRate {
    /// Successes.
    pub successes: usize,
    /// Trials.
    pub trials: usize,
    /// `successes / trials` (0 for no trials).
    pub rate: f64,
    /// Lower end of the Wilson 95 % interval.
    pub ci_low: f64,
    /// Upper end of the Wilson 95 % interval.
    pub ci_high: f64,
}

impl SuccessRate {
    /// The rate of `successes` in `trials`, with the Wilson score interval
    /// at z = 1.96 (well-behaved at 0 % and 100 %, unlike the Wald one).
    ///
    /// ```
    /// let r = space_sim::tasks::rollout::SuccessRate::new(45, 50);
    /// assert!((r.rate - 0.9).abs() < 1e-12);
    /// assert!(r.ci_low < 0.9 && r.ci_high > 0.9);
    /// ```
    pub fn new(successes: usize, trials: usize) -> Self {
        if trials == 0 {
            return Self {
                successes,
                trials,
                rate: 0.0,
                ci_low: 0.0,
                ci_high: 1.0,
            };
        }
        let n = trials as f64;
        let p = successes as f64 / n;
        let z = 1.96_f64;
        let z2 = z * z;
        let centre = (p + z2 / (2.0 * n)) / (1.0 + z2 / n);
        let half = z / (1.0 + z2 / n) * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt();
        Self {
            successes,
            trials,
            rate: p,
            ci_low: (centre - half).max(0.0),
            ci_high: (centre + half).min(1.0),
        }
    }

    /// The rate of the successes among `outcomes`.
    pub fn of(outcomes: &[RolloutOutcome]) -> Self {
        Self::new(
            outcomes.iter().filter(|o| o.success).count(),
            outcomes.len(),
        )
    }
}

/// Mean per-tick tracking error over the rollouts that report one, mm.
pub fn mean_tracking_error_mm(outcomes: &[RolloutOutcome]) -> Option<f64> {
    let v: Vec<f64> = outcomes
        .iter()
        .filter_map(|o| o.tracking_error_mm)
        .collect();
    (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64)
}

/// Median completion time of the successful rollouts, s.
pub fn median_completion_s(outcomes: &[RolloutOutcome]) -> Option<f64> {
    median(
        outcomes
            .iter()
            .filter_map(|o| o.completion_time_s)
            .collect(),
    )
}

/// The median of `t`: the middle value, the mean of the middle pair for an
/// even count, `None` for none. The one definition of every
/// `median_completion_s` (evaluation and recording).
pub(crate) fn median(mut t: Vec<f64>) -> Option<f64> {
    if t.is_empty() {
        return None;
    }
    t.sort_by(f64::total_cmp);
    let n = t.len();
    Some(if n % 2 == 1 {
        t[n / 2]
    } else {
        0.5 * (t[n / 2 - 1] + t[n / 2])
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_interval_matches_closed_form() {
        // 0 of 10: [0, z²/(n+z²)] = [0, 0.2775].
        let r = SuccessRate::new(0, 10);
        assert_eq!(r.ci_low, 0.0);
        assert!((r.ci_high - 3.8416 / 13.8416).abs() < 1e-12);
        // 10 of 10 mirrors it.
        let r = SuccessRate::new(10, 10);
        assert!((r.ci_low - 10.0 / 13.8416).abs() < 1e-12);
        assert_eq!(r.ci_high, 1.0);
        // 25 of 50: symmetric about 0.5, half-width 0.13356 (closed form).
        let r = SuccessRate::new(25, 50);
        assert!((r.ci_low + r.ci_high - 1.0).abs() < 1e-12);
        assert!((r.ci_high - 0.5 - 0.133557).abs() < 1e-6);
    }

    #[test]
    fn median_of_even_and_odd_counts() {
        let o = |t: Option<f64>| RolloutOutcome {
            layout: None,
            seed: 0,
            success: t.is_some(),
            completion_time_s: t,
            ticks: 0,
            end: RolloutEnd::TimeLimit,
            tracking_error_mm: None,
            bias_trace: vec![],
            gripper_trace: vec![],
            path_trace: vec![],
            faults: vec![],
            stale_ticks: 0,
            gripper_closed: Some(false),
            scene_trace: None,
        };
        assert_eq!(median_completion_s(&[o(None)]), None);
        assert_eq!(
            median_completion_s(&[o(Some(3.0)), o(Some(1.0)), o(None)]),
            Some(2.0)
        );
        assert_eq!(
            median_completion_s(&[o(Some(3.0)), o(Some(1.0)), o(Some(2.0))]),
            Some(2.0)
        );
    }

    #[test]
    fn recording_and_evaluation_share_one_median() {
        let stats = |t: &[f64]| crate::tasks::record::RecordStats {
            completion_times_s: t.to_vec(),
            ..Default::default()
        };
        assert_eq!(stats(&[]).median_completion_s(), None);
        assert_eq!(stats(&[3.0, 1.0, 2.0]).median_completion_s(), Some(2.0));
        assert_eq!(
            stats(&[4.0, 1.0, 3.0, 2.0]).median_completion_s(),
            Some(2.5)
        );
    }
}
