//! The callback-driven front-end of the executor ([`CallbackExecutor`],
//! re-exported by [`crate::exec`]).

use super::{Core, ExecParams, Execution, ObserveOutcome};
use crate::adapter::ActionAdapter;
use crate::interfaces::{CommandLimits, Policy};
use crate::range::{CONTROL_RATE_HZ, DEFAULT_CONTROL_RATE_HZ};
use crate::{Action, Error, Pose, Result, Vec6};
use serde::{Deserialize, Serialize};

/// Settings of the callback front-end. Validate with [`CallbackParams::check`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct CallbackParams {
    /// Control (policy) rate, Hz: the rate `next_command` is called at, and
    /// the period a fresh pose sample follows the previous one by. Default
    /// 15, range [`CONTROL_RATE_HZ`] = (0, 100] Hz.
    pub control_rate_hz: f64,
    /// Oldest TCP pose sample a command is issued on, in control periods:
    /// an older one holds (`Hold::StaleState`). Default 1.5, finite and > 0.
    pub max_state_age_periods: f64,
    /// The arm's own per-tick clip: [`CallbackExecutor::on_state`] takes the
    /// executed command as the command sent, clipped by these (use
    /// [`CallbackExecutor::on_state_executed`] when the arm reports it).
    /// Default: DROID's 0.075 m, 0.15 rad.
    pub arm_limits: CommandLimits,
}

impl Default for CallbackParams {
    fn default() -> Self {
        Self {
            control_rate_hz: DEFAULT_CONTROL_RATE_HZ,
            max_state_age_periods: 1.5,
            arm_limits: CommandLimits::default(),
        }
    }
}

impl CallbackParams {
    /// Validate once: the rate in its range, a finite positive state age,
    /// valid limits.
    ///
    /// ```
    /// use space_core::exec::CallbackParams;
    /// assert!(CallbackParams::default().check().is_ok());
    /// assert!(CallbackParams { control_rate_hz: 0.0, ..Default::default() }.check().is_err());
    /// ```
    pub fn check(self) -> Result<Self> {
        CONTROL_RATE_HZ.check("control_rate_hz", self.control_rate_hz)?;
        let age = self.max_state_age_periods;
        if !(age.is_finite() && age > 0.0) {
            return Err(Error::InvalidParameter {
                name: "max_state_age_periods",
                value: age.to_string(),
                reason: "must be finite and > 0 (control periods)".into(),
            });
        }
        self.arm_limits.validate()?;
        Ok(self)
    }
}

/// Why [`CallbackExecutor::next_command`] gave no command.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Hold {
    /// No TCP pose has arrived yet ([`CallbackExecutor::on_state`]).
    NoState,
    /// The newest TCP pose is older than
    /// [`CallbackParams::max_state_age_periods`] control periods.
    StaleState,
    /// A chunk is due: call [`CallbackExecutor::on_observation`] first.
    NeedsObservation,
}

/// The command for one control tick ([`CallbackExecutor::next_command`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NextCommand {
    /// Cartesian delta command to send, `[lin (m); rotvec (rad)]`, base
    /// frame (before the arm's own clip).
    pub command: Vec6,
    /// Absolute gripper target, [0, 1].
    pub gripper: f64,
    /// The action it came from (after ensembling), rotation vector, base
    /// frame: a target delta, or a command in [`Execution::Command`].
    pub action: Vec6,
    /// Whether a chunk was planned for this command.
    pub replanned: bool,
}

/// What [`CallbackExecutor::on_state`] learned from the sample that ended
/// a commanded tick.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TickObservation {
    /// The command taken as executed, base frame.
    pub executed: Vec6,
    /// Observed delta `p_{t+1} ⊖ p_t`, rotation vector, base frame.
    pub delta_obs: Vec6,
    /// Whether the sample followed the previous one by one control period
    /// (±50 %); only a fresh one updates the adapter.
    pub fresh: bool,
    /// The adapter update's outcome (adapter mode, fresh samples only).
    pub adapter: Option<ObserveOutcome>,
}

/// Counters of a [`CallbackExecutor`] since it was built.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct CallbackStats {
    /// Commands issued.
    pub commands: u64,
    /// `next_command` calls that held for want of any pose.
    pub held_no_state: u64,
    /// `next_command` calls that held on a stale pose.
    pub held_stale_state: u64,
    /// `next_command` calls that held for want of a chunk.
    pub held_needs_observation: u64,
    /// Commands whose end-of-tick pose never came (the next command went
    /// out first): nothing was learned from them.
    pub missed_states: u64,
}

/// A command sent and not yet observed.
#[derive(Clone, Copy, Debug)]
struct Pending {
    /// The pose it was issued from, `p_t`.
    p_t: Pose,
    /// The command sent.
    commanded: Vec6,
}

/// Algorithm 1's executor driven by callbacks, for a control stack that
/// calls the executor instead of being called by it (a ROS 2 node's timer
/// and subscriptions, a real-time thread fed by a driver).
///
/// It holds the same private core as [`Executor`](super::Executor)
/// (chunking, ensembling, the adapter and its update, the freshness
/// check): `Executor::tick` is exactly
/// [`CallbackExecutor::on_observation`] (when a chunk is due),
/// [`CallbackExecutor::next_command`] and [`CallbackExecutor::on_state`]
/// with a blocking arm in between, and gives the same commands bit for bit.
///
/// # The calls
///
/// | call | when | does |
/// |---|---|---|
/// | [`on_state`](CallbackExecutor::on_state) | once per control tick, with the TCP pose that ends it: sampled just before the next command | the newest pose; if a command is out, the observed delta `p_{t+1} ⊖ p_t`, its freshness and the adapter update |
/// | [`needs_observation`](CallbackExecutor::needs_observation) | at the control tick | whether the policy must be queried before the next command |
/// | [`on_observation`](CallbackExecutor::on_observation) | when it does | queries the policy, starts a new chunk |
/// | [`next_command`](CallbackExecutor::next_command) | at the control tick | the command (and gripper target) to send, or `None` to hold ([`Hold`]) |
///
/// A driver whose state topic runs faster than the control rate keeps the
/// newest message in its subscription callback and hands it to `on_state`
/// at the control tick, before `next_command`: the adapter learns from the
/// motion over one control period, and a delta over a fraction of one
/// would teach it that each command moved less than it did (such a sample
/// is not fresh, and is skipped). `space-core/examples/callback_loop.rs`
/// is such a node.
///
/// Freshness is judged as by `Executor::tick` (see [missing and late pose
/// readings](super#missing-and-late-pose-readings)): a sample that repeats the
/// previous stamp, or follows it by less than 0.5 or more than 1.5 control
/// periods, teaches the adapter nothing; right after construction or a
/// reset the first tick's sample is taken as is. A command whose pose
/// never came (the next `next_command` went first) is given up, and the
/// next delta, which spans it, is timed against the pose it started from.
///
/// None of the per-tick calls allocates (`tests/no_alloc_in_control_loop.rs`).
///
/// ```
/// use space_core::exec::{CallbackExecutor, CallbackParams, ExecParams, Execution};
/// use space_core::linear_arm::{ConstantPolicy, LinearArm};
/// use space_core::{ActionAdapter, ActionTarget, AdapterParams, Arm, Mat6, Vec6};
/// let mut arm = LinearArm::new(Mat6::identity() * 0.5, Vec6::zeros()); // the robot
/// let step = Vec6::new(0.005, 0.0, 0.0, 0.0, 0.0, 0.0);
/// let mut policy = ConstantPolicy::new(step, 0.0, 16, ActionTarget::StateDelta);
/// let adapter = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), AdapterParams::default().check()?);
/// let mut exec = CallbackExecutor::new(
///     Execution::Adapter(adapter), ExecParams::default(), 16, CallbackParams::default().check()?)?;
/// exec.on_state(arm.tcp_to_base(), 0); // the state topic
/// for tick in 0..10 {
///     // the control timer
///     if exec.needs_observation() {
///         exec.on_observation(&arm.tcp_to_base(), &mut policy)?;
///     }
///     let now_ns = tick * 1_000_000_000 / 15;
///     let cmd = exec.next_command(now_ns).expect("fresh state, planned chunk");
///     let tick = arm.step(&cmd.command, cmd.gripper)?; // publish; the arm moves
///     exec.on_state(tick.tcp_to_base, tick.timestamp_ns);
/// }
/// assert!((arm.pose().position.x - (0.5 + 0.05)).abs() < 1e-12);
/// assert_eq!(exec.adapter().unwrap().stats().updates, 10);
/// # Ok::<(), space_core::Error>(())
/// ```
#[derive(Clone, Debug)]
pub struct CallbackExecutor {
    core: Core,
    params: CallbackParams,
    /// The newest TCP pose and its time stamp, ns.
    latest: Option<(Pose, u64)>,
    pending: Option<Pending>,
    /// A chunk was planned since the last command.
    planned: bool,
    stats: CallbackStats,
}

impl CallbackExecutor {
    /// An executor for a policy with chunk length `horizon`, called back at
    /// `callback.control_rate_hz`.
    pub fn new(
        execution: Execution,
        params: ExecParams,
        horizon: usize,
        callback: CallbackParams,
    ) -> Result<Self> {
        Ok(Self {
            core: Core::new(execution, params, horizon)?,
            params: callback.check()?,
            latest: None,
            pending: None,
            planned: false,
            stats: CallbackStats::default(),
        })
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

    /// The settings.
    #[must_use]
    pub fn params(&self) -> &CallbackParams {
        &self.params
    }

    /// The counters.
    #[must_use]
    pub fn stats(&self) -> &CallbackStats {
        &self.stats
    }

    /// The newest TCP pose and its time stamp (ns), if any arrived.
    #[must_use]
    pub fn latest_state(&self) -> Option<(Pose, u64)> {
        self.latest
    }

    /// Start a new, independent rollout: forget queued chunks and the
    /// command in flight, reset the adapter to `W0, b0`. The newest pose is
    /// kept (the arm is where it is).
    pub fn reset(&mut self) {
        self.reset_keep_adapter();
        if let Some(a) = self.adapter_mut() {
            a.reset();
        }
    }

    /// [`CallbackExecutor::reset`] keeping the adapter's learned state.
    pub fn reset_keep_adapter(&mut self) {
        self.core.reset_keep_adapter();
        self.pending = None;
        self.planned = false;
    }

    /// The newest chunk the policy planned and the TCP pose it was planned
    /// at, as [`Executor::latest_chunk`](super::Executor::latest_chunk).
    #[must_use]
    pub fn latest_chunk(&self) -> Option<(&[Action], &Pose)> {
        self.core.latest_chunk()
    }

    /// Whether the next command needs a new chunk: call
    /// [`CallbackExecutor::on_observation`] first.
    #[must_use]
    pub fn needs_observation(&self) -> bool {
        !self.planned && self.core.need_plan()
    }

    /// Query the policy on `obs` and start a new chunk, anchored at the
    /// newest TCP pose (delta accumulation's chunk start). Allocates nothing
    /// unless the policy does.
    ///
    /// Errors: a policy of the wrong target or chunk length, a policy
    /// fault or a non-finite action ([`Error::PolicyFault`]), and no pose yet
    /// ([`Error::CallOrder`]: call `on_state` first).
    pub fn on_observation<O, P: Policy<O>>(&mut self, obs: &O, policy: &mut P) -> Result<()> {
        self.core.check_policy(policy)?;
        let Some((anchor, _)) = self.latest else {
            return Err(Error::CallOrder {
                what: "on_observation before any on_state: a chunk starts at a TCP pose",
            });
        };
        self.core.plan(obs, anchor, policy)?;
        self.planned = true;
        Ok(())
    }

    /// Why [`CallbackExecutor::next_command`] would hold at `now_ns`, if it would.
    #[must_use]
    pub fn hold_reason(&self, now_ns: u64) -> Option<Hold> {
        let Some((_, stamp)) = self.latest else {
            return Some(Hold::NoState);
        };
        let age_ns = now_ns.saturating_sub(stamp) as f64;
        if age_ns > self.params.max_state_age_periods * 1e9 / self.params.control_rate_hz {
            return Some(Hold::StaleState);
        }
        if self.needs_observation() {
            return Some(Hold::NeedsObservation);
        }
        None
    }

    /// The command for the control tick at `now_ns` (the clock of the pose
    /// stamps), issued from the newest pose; `None` to hold (send nothing,
    /// the arm keeps its last target): no pose yet, a stale one, or a chunk
    /// due ([`CallbackExecutor::hold_reason`]). A command whose end-of-tick
    /// pose has not arrived is given up (counted in
    /// [`CallbackStats::missed_states`]).
    pub fn next_command(&mut self, now_ns: u64) -> Option<NextCommand> {
        if let Some(hold) = self.hold_reason(now_ns) {
            match hold {
                Hold::NoState => self.stats.held_no_state += 1,
                Hold::StaleState => self.stats.held_stale_state += 1,
                Hold::NeedsObservation => self.stats.held_needs_observation += 1,
            }
            return None;
        }
        let (p_t, p_t_stamp) = self.latest?;
        if self.pending.take().is_some() {
            self.stats.missed_states += 1;
            self.core.set_reference_sample(p_t_stamp);
        }
        let (action, commanded) = self.core.command(&p_t);
        self.core.advance();
        let replanned = std::mem::take(&mut self.planned);
        self.pending = Some(Pending { p_t, commanded });
        self.stats.commands += 1;
        Some(NextCommand {
            command: commanded,
            gripper: action.gripper,
            action: action.motion,
            replanned,
        })
    }

    /// A TCP pose sample (base frame) at `stamp_ns`: the end of the tick
    /// whose command is out, sampled just before the next command. Takes the
    /// command sent, clipped by [`CallbackParams::arm_limits`], as executed;
    /// see [`CallbackExecutor::on_state_executed`]. Returns what the
    /// tick taught, or `None` when no command was out (the pose is kept as
    /// the start of the next delta).
    pub fn on_state(&mut self, tcp_to_base: Pose, stamp_ns: u64) -> Option<TickObservation> {
        let executed = self
            .pending
            .map(|p| self.params.arm_limits.clamp(&p.commanded));
        self.state(tcp_to_base, stamp_ns, executed)
    }

    /// [`CallbackExecutor::on_state`] for an arm that reports the command
    /// it executed (after its own clip), `executed`, base frame.
    pub fn on_state_executed(
        &mut self,
        tcp_to_base: Pose,
        stamp_ns: u64,
        executed: &Vec6,
    ) -> Option<TickObservation> {
        self.state(tcp_to_base, stamp_ns, Some(*executed))
    }

    fn state(
        &mut self,
        tcp_to_base: Pose,
        stamp_ns: u64,
        executed: Option<Vec6>,
    ) -> Option<TickObservation> {
        self.latest = Some((tcp_to_base, stamp_ns));
        let (Some(p), Some(executed)) = (self.pending.take(), executed) else {
            self.core.note_sample(stamp_ns);
            return None;
        };
        let seen = self.core.observe(
            &p.p_t,
            &tcp_to_base,
            stamp_ns,
            &executed,
            self.params.control_rate_hz,
        );
        Some(TickObservation {
            executed,
            delta_obs: seen.delta_obs,
            fresh: seen.fresh,
            adapter: seen.adapter,
        })
    }
}
