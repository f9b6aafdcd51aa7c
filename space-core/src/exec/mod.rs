//! The executors of the paper's Algorithm 1, written once over [`Arm`] and
//! [`Policy`].
//!
//! [`Executor`] owns re-planning (query the policy for a chunk of `H`
//! actions, execute the first `n`, query again) and optional temporal
//! ensembling of overlapping chunks, and turns each action into a command by
//! its [`Execution`] (which carries the adapter in adapter mode; its
//! [`ExecMode`] is the plain, copyable name of the mode):
//!
//! | execution | command sent at tick `t + k` of a chunk planned at `t` |
//! |---|---|
//! | [`Execution::Command`] | the policy's command as predicted (baseline) |
//! | [`Execution::Adapter`] | `W Δp_target + b`, then the LMS/RLS update from the observed delta and the executed command (SPACE) |
//! | [`Execution::Raw`] | the predicted delta itself (the "no adapter" ablation) |
//! | [`Execution::Accumulate`] | `(p_t ⊕ (Δ_0 + … + Δ_k)) ⊖ p_{t+k}` (the delta-accumulation baseline) |
//!
//! A tick does not allocate: buffers are sized when the executor is built.
//!
//! # Two front-ends, one executor
//!
//! [`Executor::tick`] drives a blocking [`Arm`]: observe, plan if due,
//! command, wait for the tick to end, update. A control stack that calls
//! back instead (a ROS 2 node's timer and state subscription, a driver's
//! real-time callback) uses [`CallbackExecutor`]:
//! [`on_observation`](CallbackExecutor::on_observation) (query the policy,
//! start a chunk), [`next_command`](CallbackExecutor::next_command) (the
//! command of this control tick, or a [`Hold`]) and
//! [`on_state`](CallbackExecutor::on_state) (the pose that ends the tick:
//! the observed delta and the adapter update). Both are thin layers over
//! one private core (chunk ring and index, ensembling, the action →
//! command step, the freshness check and the update), so `tick` is those
//! three calls with `Arm::step` between them, and gives the same commands
//! bit for bit (`tests/callback_front_end.rs`).
//!
//! # Missing and late pose readings
//!
//! The adapter learns only from deltas between two regularly timed pose
//! samples. A tick whose [`ArmTick::timestamp_ns`] does not advance (the
//! sensor dropped a reading and the arm repeated its last one) or advances by
//! more than 1.5 or less than 0.5 control periods since the previous tick's
//! sample (a latency spike starting or ending, or the tick after a dropout,
//! whose delta spans two ticks) is reported with [`TickReport::fresh`] false
//! and skips the update: a held reading would teach the adapter that the
//! command moved nothing, a two-tick delta that it moved twice as far.

use crate::adapter::{ActionAdapter, ObserveOutcome};
use crate::interfaces::{Action, ActionTarget, Arm, ArmTick, Policy};
use crate::{CartesianDelta, Error, Pose, Result, RotationConvention, Vec6};
use serde::{Deserialize, Serialize};

mod callback;

pub use callback::{
    CallbackExecutor, CallbackParams, CallbackStats, Hold, NextCommand, TickObservation,
};

/// The name of an [`Execution`]: how an executor turns a policy's action
/// into a command (for configuration, reports and checks; it carries no
/// state).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ExecMode {
    /// Send the predicted command (control-command policy).
    Command,
    /// Δp policy through the Action Adapter with online update (SPACE).
    Adapter,
    /// Δp policy sent as the command, no adapter.
    Raw,
    /// Δp policy, tracking the absolute target accumulated over the chunk.
    Accumulate,
}

impl ExecMode {
    /// The policy target this mode needs.
    #[must_use]
    pub fn required_target(self) -> ActionTarget {
        match self {
            ExecMode::Command => ActionTarget::Command,
            _ => ActionTarget::StateDelta,
        }
    }
}

/// How an executor turns a policy's action into a command, with the state
/// that needs: the Action Adapter in adapter mode, nothing otherwise.
#[derive(Clone, Debug, PartialEq)]
#[allow(
    clippy::large_enum_variant,
    reason = "built once per executor and kept inline, as the adapter always was: \
              boxing it would add an indirection to every tick"
)]
pub enum Execution {
    /// Send the predicted command (control-command policy).
    Command,
    /// Δp policy through this Action Adapter with online update (SPACE).
    Adapter(ActionAdapter),
    /// Δp policy sent as the command, no adapter.
    Raw,
    /// Δp policy, tracking the absolute target accumulated over the chunk.
    Accumulate,
}

impl Execution {
    /// The execution named `mode`, given the adapter it carries: `adapter`
    /// must be `Some` for [`ExecMode::Adapter`] and `None` otherwise (for
    /// callers that choose the mode and the adapter separately, from a
    /// configuration).
    pub fn new(mode: ExecMode, adapter: Option<ActionAdapter>) -> Result<Self> {
        match (mode, adapter) {
            (ExecMode::Adapter, Some(a)) => Ok(Execution::Adapter(a)),
            (ExecMode::Adapter, None) => Err(Error::InvalidParameter {
                name: "adapter",
                value: "None".into(),
                reason: "the adapter mode needs a calibrated ActionAdapter".into(),
            }),
            (_, Some(_)) => Err(Error::InvalidParameter {
                name: "adapter",
                value: "Some".into(),
                reason: format!("the {mode:?} mode uses no ActionAdapter"),
            }),
            (ExecMode::Command, None) => Ok(Execution::Command),
            (ExecMode::Raw, None) => Ok(Execution::Raw),
            (ExecMode::Accumulate, None) => Ok(Execution::Accumulate),
        }
    }

    /// The mode's name.
    #[must_use]
    pub fn mode(&self) -> ExecMode {
        match self {
            Execution::Command => ExecMode::Command,
            Execution::Adapter(_) => ExecMode::Adapter,
            Execution::Raw => ExecMode::Raw,
            Execution::Accumulate => ExecMode::Accumulate,
        }
    }

    /// The adapter, in adapter mode.
    #[must_use]
    pub fn adapter(&self) -> Option<&ActionAdapter> {
        match self {
            Execution::Adapter(a) => Some(a),
            _ => None,
        }
    }

    /// Mutable access to the adapter, in adapter mode.
    pub fn adapter_mut(&mut self) -> Option<&mut ActionAdapter> {
        match self {
            Execution::Adapter(a) => Some(a),
            _ => None,
        }
    }
}

/// Chunk execution settings. Validate with [`ExecParams::check`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExecParams {
    /// Actions executed from each chunk before re-planning, n. Default 4.
    pub execute: usize,
    /// Temporal ensembling (ACT-style): re-plan every tick and average the
    /// predictions of all chunks covering the tick with weights
    /// `exp(−decay · i)`, `i = 0` the oldest. `None` (default) = off.
    pub ensemble_decay: Option<f64>,
}

impl Default for ExecParams {
    fn default() -> Self {
        Self {
            execute: 4,
            ensemble_decay: None,
        }
    }
}

impl ExecParams {
    /// Validate against the chunk length `horizon` and the mode.
    pub fn check(&self, horizon: usize, mode: ExecMode) -> Result<()> {
        if horizon == 0 {
            return Err(Error::InvalidParameter {
                name: "horizon",
                value: "0".into(),
                reason: "a policy chunk needs at least one action".into(),
            });
        }
        if self.execute == 0 || self.execute > horizon {
            return Err(Error::InvalidParameter {
                name: "execute",
                value: self.execute.to_string(),
                reason: format!("must be in 1..={horizon} (the chunk length)"),
            });
        }
        if let Some(d) = self.ensemble_decay {
            if !(d.is_finite() && d >= 0.0) {
                return Err(Error::InvalidParameter {
                    name: "ensemble_decay",
                    value: d.to_string(),
                    reason: "must be finite and >= 0".into(),
                });
            }
            if mode == ExecMode::Accumulate {
                return Err(Error::InvalidParameter {
                    name: "ensemble_decay",
                    value: d.to_string(),
                    reason: "temporal ensembling is undefined for delta accumulation, \
                             whose targets are anchored at each chunk's start"
                        .into(),
                });
            }
        }
        Ok(())
    }
}

/// What one executor tick did.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickReport {
    /// The action taken (after ensembling), 6-D part as a rotation vector,
    /// base frame: a target delta, or a command in [`Execution::Command`].
    pub action: Vec6,
    /// Gripper target sent, [0, 1].
    pub gripper: f64,
    /// Command sent to the arm (before the arm's clip), base frame.
    pub commanded: Vec6,
    /// What the arm reported.
    pub arm: ArmTick,
    /// Observed delta `p_{t+1} ⊖ p_t`, rotation vector, base frame.
    pub delta_obs: Vec6,
    /// Whether the policy was queried this tick.
    pub replanned: bool,
    /// The adapter update's outcome ([`Execution::Adapter`] only; `None`
    /// when the tick was not [`TickReport::fresh`]).
    pub adapter: Option<ObserveOutcome>,
    /// Whether `delta_obs` spans exactly one control period between two pose
    /// samples (see the [module docs](self#missing-and-late-pose-readings)).
    pub fresh: bool,
}

/// The logic both front-ends share ([`Executor`] and
/// [`CallbackExecutor`]): the chunk ring and index, temporal ensembling, the
/// action → command step, and the adapter update from one observed tick
/// with its freshness check.
#[derive(Clone, Debug)]
pub(crate) struct Core {
    execution: Execution,
    params: ExecParams,
    horizon: usize,
    /// Ring of the last `horizon` chunks (one slot without ensembling).
    chunks: Vec<Action>,
    /// Tick at which each ring slot was planned.
    starts: Vec<u64>,
    /// Valid ring slots.
    filled: usize,
    /// Next ring slot to write.
    next_slot: usize,
    /// Ticks since the current chunk was planned (no ensembling).
    pos: usize,
    /// Ticks since the episode started.
    tick: u64,
    /// Delta accumulation: chunk anchor pose and running sum.
    anchor: Pose,
    accum: Vec6,
    /// Time stamp of the previous pose sample, ns (`None` after a reset).
    last_sample_ns: Option<u64>,
}

/// What [`Core::observe`] found for one executed tick.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Observed {
    pub(crate) delta_obs: Vec6,
    pub(crate) fresh: bool,
    pub(crate) adapter: Option<ObserveOutcome>,
}

impl Core {
    pub(crate) fn new(execution: Execution, params: ExecParams, horizon: usize) -> Result<Self> {
        params.check(horizon, execution.mode())?;
        let slots = if params.ensemble_decay.is_some() {
            horizon
        } else {
            1
        };
        Ok(Self {
            execution,
            params,
            horizon,
            chunks: vec![Action::default(); slots * horizon],
            starts: vec![0; slots],
            filled: 0,
            next_slot: 0,
            pos: 0,
            tick: 0,
            anchor: Pose::identity(),
            accum: Vec6::zeros(),
            last_sample_ns: None,
        })
    }

    pub(crate) fn execution(&self) -> &Execution {
        &self.execution
    }

    pub(crate) fn execution_mut(&mut self) -> &mut Execution {
        &mut self.execution
    }

    pub(crate) fn reset_keep_adapter(&mut self) {
        self.filled = 0;
        self.next_slot = 0;
        self.pos = 0;
        self.tick = 0;
        self.accum = Vec6::zeros();
        self.last_sample_ns = None;
    }

    /// Refuses a policy whose target or chunk length does not fit.
    pub(crate) fn check_policy<O, P: Policy<O>>(&self, policy: &P) -> Result<()> {
        let mode = self.execution.mode();
        let needed = mode.required_target();
        if policy.target() != needed {
            return Err(Error::InvalidParameter {
                name: "mode",
                value: format!("{mode:?}"),
                reason: format!(
                    "this mode needs a policy that predicts {needed:?}, the policy predicts {:?}",
                    policy.target()
                ),
            });
        }
        if policy.horizon() != self.horizon {
            return Err(Error::ShapeMismatch {
                expected: format!("policy horizon {}", self.horizon),
                got: policy.horizon().to_string(),
            });
        }
        Ok(())
    }

    /// The newest planned chunk (rotation-vector form) and the TCP pose it
    /// was planned at; `None` before the first plan of a rollout.
    pub(crate) fn latest_chunk(&self) -> Option<(&[Action], &Pose)> {
        if self.filled == 0 {
            return None;
        }
        let slots = self.starts.len();
        let slot = (self.next_slot + slots - 1) % slots;
        let h = self.horizon;
        Some((&self.chunks[slot * h..(slot + 1) * h], &self.anchor))
    }

    /// Whether the next command needs a new chunk first.
    pub(crate) fn need_plan(&self) -> bool {
        self.filled == 0 || self.params.ensemble_decay.is_some() || self.pos >= self.params.execute
    }

    /// Query the policy on `obs` and start a new chunk, anchored (delta
    /// accumulation) at `anchor`, the TCP pose at the observation.
    pub(crate) fn plan<O, P: Policy<O>>(
        &mut self,
        obs: &O,
        anchor: Pose,
        policy: &mut P,
    ) -> Result<()> {
        let slot = self.next_slot;
        let h = self.horizon;
        let chunk = &mut self.chunks[slot * h..(slot + 1) * h];
        policy.act(obs, chunk)?;
        let conv = policy.rotation_convention();
        for (k, a) in chunk.iter_mut().enumerate() {
            if !(a.motion.iter().all(|v| v.is_finite()) && a.gripper.is_finite()) {
                return Err(Error::PolicyFault {
                    reason: format!("non-finite action at chunk index {k}"),
                });
            }
            if conv != RotationConvention::RotationVector {
                a.motion = CartesianDelta::from_vector(&a.motion, conv).to_rotvec6();
            }
        }
        self.starts[slot] = self.tick;
        self.next_slot = (slot + 1) % self.starts.len();
        self.filled = (self.filled + 1).min(self.starts.len());
        self.pos = 0;
        self.anchor = anchor;
        self.accum = Vec6::zeros();
        Ok(())
    }

    /// The action for the current tick (rotation vector form).
    fn current_action(&self) -> Action {
        let h = self.horizon;
        match self.params.ensemble_decay {
            None => self.chunks[self.pos],
            Some(decay) => {
                // Oldest first: slots in ring order starting after the newest.
                let slots = self.starts.len();
                let mut sum = Vec6::zeros();
                let mut grip = 0.0;
                let mut wsum = 0.0;
                let mut i = 0.0;
                for j in 0..self.filled {
                    let slot = (self.next_slot + slots - self.filled + j) % slots;
                    let age = (self.tick - self.starts[slot]) as usize;
                    if age < h {
                        let w = (-decay * i).exp();
                        let a = &self.chunks[slot * h + age];
                        sum += a.motion * w;
                        grip += a.gripper * w;
                        wsum += w;
                        i += 1.0;
                    }
                }
                Action {
                    motion: sum / wsum,
                    gripper: grip / wsum,
                }
            }
        }
    }

    /// The current tick's action and the command for it from the TCP pose
    /// `p_t` sampled just before it. Needs a planned chunk (`!need_plan()`
    /// or a plan just made); [`Core::advance`] moves on to the next tick.
    pub(crate) fn command(&mut self, p_t: &Pose) -> (Action, Vec6) {
        let action = self.current_action();
        let commanded = match &mut self.execution {
            Execution::Command | Execution::Raw => action.motion,
            Execution::Adapter(a) => a.command(&action.motion),
            Execution::Accumulate => {
                // Σ of per-step deltas from the chunk start, as 6-vectors.
                self.accum += action.motion;
                let target = self.anchor.apply_delta(&CartesianDelta::new(
                    self.accum.fixed_rows::<3>(0).into(),
                    self.accum.fixed_rows::<3>(3).into(),
                ));
                p_t.delta_to(&target).to_rotvec6()
            }
        };
        (action, commanded)
    }

    /// The command of this tick went out: the next one is the chunk's next.
    pub(crate) fn advance(&mut self) {
        self.pos += 1;
        self.tick += 1;
    }

    /// One executed tick observed: the delta from `p_t` (sampled before the
    /// command) to `p_t1` (sampled at `stamp_ns`, at its end), its freshness
    /// at `rate_hz`, and (adapter mode, fresh only) the adapter update from
    /// the command the arm `executed`.
    pub(crate) fn observe(
        &mut self,
        p_t: &Pose,
        p_t1: &Pose,
        stamp_ns: u64,
        executed: &Vec6,
        rate_hz: f64,
    ) -> Observed {
        let delta_obs = p_t.delta_to(p_t1).to_rotvec6();
        let fresh = self.sample_is_regular(stamp_ns, rate_hz);
        self.last_sample_ns = Some(stamp_ns);
        let adapter = match &mut self.execution {
            Execution::Adapter(a) if fresh => Some(a.observe(&delta_obs, executed)),
            _ => None,
        };
        Observed {
            delta_obs,
            fresh,
            adapter,
        }
    }

    /// A pose sample that ends no commanded tick: the next delta starts at
    /// it. Right after a reset there is no previous sample to time it
    /// against, and the first tick's sample is taken as is, as in
    /// [`Executor::tick`].
    pub(crate) fn note_sample(&mut self, stamp_ns: u64) {
        if self.last_sample_ns.is_some() {
            self.last_sample_ns = Some(stamp_ns);
        }
    }

    /// The next delta starts at a sample taken at `stamp_ns`, whether or not
    /// the executor was just reset (a command went out and was never
    /// observed: the next delta spans it, and must be timed).
    pub(crate) fn set_reference_sample(&mut self, stamp_ns: u64) {
        self.last_sample_ns = Some(stamp_ns);
    }

    /// Whether a sample at `now_ns` follows the previous one by one control
    /// period (within ±50 %); the first sample after a reset is taken as is.
    fn sample_is_regular(&self, now_ns: u64, rate_hz: f64) -> bool {
        let Some(last) = self.last_sample_ns else {
            return true;
        };
        if now_ns <= last {
            return false;
        }
        let period_ns = 1e9 / rate_hz;
        let gap = (now_ns - last) as f64;
        !period_ns.is_finite() || (gap >= 0.5 * period_ns && gap <= 1.5 * period_ns)
    }
}

/// Algorithm 1's executor over a blocking [`Arm`] (see the module docs);
/// [`CallbackExecutor`] is the same logic for a control stack that calls
/// back instead.
///
/// ```
/// use space_core::exec::{ExecParams, Execution, Executor};
/// use space_core::linear_arm::{LinearArm, ConstantPolicy};
/// use space_core::{ActionAdapter, ActionTarget, AdapterParams, Mat6, Vec6};
/// // An arm that achieves half of every command.
/// let mut arm = LinearArm::new(Mat6::identity() * 0.5, Vec6::zeros());
/// let step = Vec6::new(0.005, 0.0, 0.0, 0.0, 0.0, 0.0);
/// let mut policy = ConstantPolicy::new(step, 0.0, 16, ActionTarget::StateDelta);
/// let adapter = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), AdapterParams::default().check()?);
/// let mut exec = Executor::new(Execution::Adapter(adapter), ExecParams::default(), 16)?;
/// for _ in 0..10 {
///     exec.tick(&mut arm, &mut policy)?;
/// }
/// assert!((arm.pose().position.x - (0.5 + 0.05)).abs() < 1e-12);
/// # Ok::<(), space_core::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct Executor {
    core: Core,
}

impl Executor {
    /// An executor for a policy with chunk length `horizon`.
    pub fn new(execution: Execution, params: ExecParams, horizon: usize) -> Result<Self> {
        Ok(Self {
            core: Core::new(execution, params, horizon)?,
        })
    }

    /// The mode.
    #[must_use]
    pub fn mode(&self) -> ExecMode {
        self.core.execution().mode()
    }

    /// How actions become commands, with the adapter in adapter mode.
    #[must_use]
    pub fn execution(&self) -> &Execution {
        self.core.execution()
    }

    /// The adapter, in adapter mode.
    #[must_use]
    pub fn adapter(&self) -> Option<&ActionAdapter> {
        self.core.execution().adapter()
    }

    /// Mutable access to the adapter (recalibration, limits), in adapter mode.
    pub fn adapter_mut(&mut self) -> Option<&mut ActionAdapter> {
        self.core.execution_mut().adapter_mut()
    }

    /// Start a new, independent rollout: forget queued chunks and reset the
    /// adapter to `W0, b0`.
    pub fn reset(&mut self) {
        self.reset_keep_adapter();
        if let Some(a) = self.adapter_mut() {
            a.reset();
        }
    }

    /// Start a new rollout but keep the adapter's learned state (the
    /// "online continuous" ablation).
    pub fn reset_keep_adapter(&mut self) {
        self.core.reset_keep_adapter();
    }

    /// The newest chunk the policy planned (its actions in rotation-vector
    /// form, base frame) and the TCP pose (`tcp_to_base`) it was planned
    /// at, for a viewer; `None` before the first tick of a rollout.
    #[must_use]
    pub fn latest_chunk(&self) -> Option<(&[Action], &Pose)> {
        self.core.latest_chunk()
    }

    /// Run one control tick: re-plan if due, pick the action, command the
    /// arm, observe the motion and (adapter mode) update the adapter.
    pub fn tick<A: Arm, P: Policy<A::Obs>>(
        &mut self,
        arm: &mut A,
        policy: &mut P,
    ) -> Result<TickReport> {
        self.core.check_policy(policy)?;
        let replanned = self.core.need_plan();
        if replanned {
            let obs = arm.observe()?;
            self.core.plan(&obs, arm.tcp_to_base(), policy)?;
        }
        let p_t = arm.tcp_to_base();
        let (action, commanded) = self.core.command(&p_t);
        let arm_tick = arm.step(&commanded, action.gripper)?;
        self.core.advance();
        let seen = self.core.observe(
            &p_t,
            &arm_tick.tcp_to_base,
            arm_tick.timestamp_ns,
            &arm_tick.executed,
            arm.control_rate_hz(),
        );
        Ok(TickReport {
            action: action.motion,
            gripper: action.gripper,
            commanded,
            arm: arm_tick,
            delta_obs: seen.delta_obs,
            replanned,
            adapter: seen.adapter,
            fresh: seen.fresh,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::linear_arm::{ConstantPolicy, LinearArm, ScriptedPolicy};
    use crate::{AdapterParams, Mat6};

    fn params() -> crate::ValidAdapterParams {
        AdapterParams::default().check().unwrap()
    }

    #[test]
    fn replans_every_n_ticks() {
        let mut arm = LinearArm::new(Mat6::identity(), Vec6::zeros());
        let mut pol = ConstantPolicy::new(Vec6::repeat(0.001), 0.0, 16, ActionTarget::StateDelta);
        let mut ex = Executor::new(Execution::Raw, ExecParams::default(), 16).unwrap();
        let plans: Vec<bool> = (0..12)
            .map(|_| ex.tick(&mut arm, &mut pol).unwrap().replanned)
            .collect();
        let expect: Vec<bool> = (0..12).map(|i| i % 4 == 0).collect();
        assert_eq!(plans, expect);
        assert_eq!(pol.calls(), 3);
    }

    #[test]
    fn the_latest_chunk_is_the_policys_newest_plan_at_its_pose() {
        let mut arm = LinearArm::new(Mat6::identity(), Vec6::zeros());
        let step = Vec6::new(0.001, 0.0, 0.0, 0.0, 0.0, 0.0);
        let mut pol = ConstantPolicy::new(step, 0.0, 16, ActionTarget::StateDelta);
        let mut ex = Executor::new(Execution::Raw, ExecParams::default(), 16).unwrap();
        assert!(ex.latest_chunk().is_none());
        let mut planned_at = arm.pose();
        for t in 0..6 {
            if t % 4 == 0 {
                planned_at = arm.pose();
            }
            ex.tick(&mut arm, &mut pol).unwrap();
            let (chunk, at) = ex.latest_chunk().unwrap();
            assert_eq!(chunk.len(), 16);
            assert!(chunk.iter().all(|a| a.motion == step));
            assert_eq!(*at, planned_at, "tick {t}");
        }
        ex.reset();
        assert!(ex.latest_chunk().is_none());
    }

    #[test]
    fn refuses_mismatched_policy_and_params() {
        let mut arm = LinearArm::new(Mat6::identity(), Vec6::zeros());
        let mut pol = ConstantPolicy::new(Vec6::zeros(), 0.0, 16, ActionTarget::Command);
        let mut ex = Executor::new(Execution::Raw, ExecParams::default(), 16).unwrap();
        assert!(ex.tick(&mut arm, &mut pol).is_err());
        assert!(Execution::new(ExecMode::Adapter, None).is_err());
        let ad = ActionAdapter::identity(params());
        assert!(Execution::new(ExecMode::Raw, Some(ad.clone())).is_err());
        assert_eq!(
            Execution::new(ExecMode::Adapter, Some(ad.clone())).unwrap(),
            Execution::Adapter(ad)
        );
        for mode in [ExecMode::Command, ExecMode::Raw, ExecMode::Accumulate] {
            let e = Execution::new(mode, None).unwrap();
            assert_eq!(e.mode(), mode);
            assert!(e.adapter().is_none());
        }
        let p = ExecParams {
            execute: 17,
            ..Default::default()
        };
        assert!(Executor::new(Execution::Raw, p, 16).is_err());
        let p = ExecParams {
            ensemble_decay: Some(0.1),
            ..Default::default()
        };
        assert!(Executor::new(Execution::Accumulate, p, 16).is_err());
    }

    #[test]
    fn accumulation_tracks_the_chunk_target() {
        // Arm achieves 60 % of each command: per-step raw deltas under-reach,
        // accumulation re-sends the shortfall and ends closer to the target.
        let a = Mat6::identity() * 0.6;
        let step = Vec6::new(0.004, -0.002, 0.001, 0.0, 0.0, 0.01);
        let run = |mode| {
            let mut arm = LinearArm::new(a, Vec6::zeros());
            let mut pol = ConstantPolicy::new(step, 0.0, 16, ActionTarget::StateDelta);
            let mut ex = Executor::new(mode, ExecParams::default(), 16).unwrap();
            for _ in 0..40 {
                ex.tick(&mut arm, &mut pol).unwrap();
            }
            arm.pose().position - LinearArm::home().position
        };
        let goal = step.fixed_rows::<3>(0) * 40.0;
        let raw_err = (run(Execution::Raw) - goal).norm();
        let acc_err = (run(Execution::Accumulate) - goal).norm();
        assert!((raw_err - 0.4 * goal.norm()).abs() < 1e-9, "{raw_err}");
        assert!(acc_err < 0.5 * raw_err, "acc {acc_err} raw {raw_err}");
    }

    #[test]
    fn ensembling_averages_overlapping_chunks() {
        // A policy whose chunk at plan i is all (i+1)·1e-3 in x: with decay 0
        // the action at tick t is the mean over the chunks covering t.
        let mut arm = LinearArm::new(Mat6::identity(), Vec6::zeros());
        let mut pol = ScriptedPolicy::new(4, |call, k| {
            let _ = k;
            Vec6::new((call + 1) as f64 * 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0)
        });
        let p = ExecParams {
            execute: 1,
            ensemble_decay: Some(0.0),
        };
        let mut ex = Executor::new(Execution::Raw, p, 4).unwrap();
        let xs: Vec<f64> = (0..6)
            .map(|_| ex.tick(&mut arm, &mut pol).unwrap().action[0])
            .collect();
        // tick 0: {1}, 1: {1,2}, 2: {1,2,3}, 3: {1..4}, 4: {2..5}, 5: {3..6} (×1e-3)
        let expect = [1.0, 1.5, 2.0, 2.5, 3.5, 4.5];
        for (x, e) in xs.iter().zip(expect) {
            assert!((x - e * 1e-3).abs() < 1e-15, "{xs:?}");
        }
        // With a large decay the oldest chunk dominates.
        let mut arm = LinearArm::new(Mat6::identity(), Vec6::zeros());
        let mut pol = ScriptedPolicy::new(4, |call, _| {
            Vec6::new((call + 1) as f64 * 1e-3, 0.0, 0.0, 0.0, 0.0, 0.0)
        });
        let p = ExecParams {
            execute: 1,
            ensemble_decay: Some(50.0),
        };
        let mut ex = Executor::new(Execution::Raw, p, 4).unwrap();
        let xs: Vec<f64> = (0..6)
            .map(|_| ex.tick(&mut arm, &mut pol).unwrap().action[0])
            .collect();
        assert!((xs[5] - 3e-3).abs() < 1e-12, "{xs:?}");
    }

    /// A linear arm whose pose sensor drops the readings of chosen ticks: the
    /// tick reports the last good pose and its time stamp again.
    struct DroppingArm {
        inner: LinearArm,
        drop: fn(u64) -> bool,
        ticks: u64,
        reported: (Pose, u64),
    }

    impl Arm for DroppingArm {
        type Obs = Pose;
        fn tcp_to_base(&self) -> Pose {
            self.reported.0
        }
        fn limits(&self) -> crate::CommandLimits {
            self.inner.limits()
        }
        fn control_rate_hz(&self) -> f64 {
            self.inner.control_rate_hz()
        }
        fn step(&mut self, command: &Vec6, gripper: f64) -> Result<ArmTick> {
            let mut t = self.inner.step(command, gripper)?;
            self.ticks += 1;
            if (self.drop)(self.ticks) {
                t.tcp_to_base = self.reported.0;
                t.timestamp_ns = self.reported.1;
            }
            self.reported = (t.tcp_to_base, t.timestamp_ns);
            Ok(t)
        }
        fn observe(&mut self) -> Result<Pose> {
            Ok(self.reported.0)
        }
    }

    #[test]
    fn dropped_readings_skip_the_adapter_update() {
        // The arm achieves 0.5 u - 3 mm z per tick; the adapter starts right.
        let a = Mat6::identity() * 0.5;
        let c = Vec6::new(0.0, 0.0, -0.003, 0.0, 0.0, 0.0);
        let w_true = Mat6::identity() * 2.0;
        let b_true = -(w_true * c);
        let run = |drop: fn(u64) -> bool| {
            let inner = LinearArm::new(a, c);
            let start = (inner.pose(), 0);
            let mut arm = DroppingArm {
                inner,
                drop,
                ticks: 0,
                reported: start,
            };
            let step = Vec6::new(0.004, -0.002, 0.001, 0.0, 0.0, 0.01);
            let mut pol = ConstantPolicy::new(step, 0.0, 16, ActionTarget::StateDelta);
            let ad = ActionAdapter::new(w_true, b_true, params());
            let mut ex = Executor::new(Execution::Adapter(ad), ExecParams::default(), 16);
            let ex = ex.as_mut().unwrap();
            let fresh: Vec<bool> = (0..30)
                .map(|_| ex.tick(&mut arm, &mut pol).unwrap().fresh)
                .collect();
            let ad = ex.adapter().unwrap();
            let err = (ad.w() - w_true).amax().max((ad.b() - b_true).amax());
            (fresh, err, ad.stats().updates)
        };
        let (fresh, err, updates) = run(|_| false);
        assert!(fresh.iter().all(|&f| f));
        assert_eq!(updates, 30);
        assert!(err < 1e-9, "{err}");
        // Every 5th reading missing: that tick and the next (a two-tick
        // delta) are not fresh and teach the adapter nothing.
        let (fresh, err, updates) = run(|t| t % 5 == 0);
        let want: Vec<bool> = (1..=30u64).map(|t| t % 5 != 0 && t % 5 != 1).collect();
        assert_eq!(fresh[1..], want[1..]);
        assert_eq!(updates as usize, fresh.iter().filter(|&&f| f).count());
        assert!(err < 1e-9, "a dropped reading corrupted the adapter: {err}");
    }

    #[test]
    fn reset_restores_adapter_unless_continuous() {
        let mut arm = LinearArm::new(
            Mat6::identity() * 0.5,
            Vec6::new(0.0, 0.0, -0.003, 0.0, 0.0, 0.0),
        );
        let mut pol = ConstantPolicy::new(Vec6::repeat(0.002), 0.0, 16, ActionTarget::StateDelta);
        let ad = ActionAdapter::identity(params());
        let mut ex = Executor::new(Execution::Adapter(ad), ExecParams::default(), 16).unwrap();
        for _ in 0..20 {
            ex.tick(&mut arm, &mut pol).unwrap();
        }
        assert_ne!(ex.adapter().unwrap().w(), &Mat6::identity());
        let learned = ex.adapter().unwrap().clone();
        ex.reset_keep_adapter();
        assert_eq!(ex.adapter().unwrap(), &learned);
        ex.reset();
        assert_eq!(ex.adapter().unwrap().w(), &Mat6::identity());
    }
}
