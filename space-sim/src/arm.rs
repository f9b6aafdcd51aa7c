//! The Cartesian delta command interface: a simulated arm that implements
//! [`space_core::Arm`].
//!
//! Each policy tick (default 15 Hz) [`SimArm::step`] clips the command by
//! norm (0.075 m / 0.15 rad), sets the controller's target to
//! `measured TCP pose ⊕ u` (the pose measured at that tick), runs the torque
//! controller on the plant at the physics rate until the next tick, and
//! reports the command it executed and the TCP pose measured at the end of
//! the tick. Measurements carry the hardware unit's seeded sensor noise and
//! latency; nothing else is written in: the command→motion map emerges from
//! the controller and the plant.
//!
//! The gripper target (the 7th action channel, absolute in [0, 1], 0 open)
//! goes to the plant every tick ([`JointPlant::set_gripper_target`]); the
//! opening reported in [`ArmTick::gripper_width`] and [`ArmObs`] is the
//! plant's simulated finger opening where it simulates fingers (the rapier
//! plant: the held object's width while grasping), otherwise the commanded
//! opening.

use nalgebra::{SVector, UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};
use space_core::range::{CONTROL_RATE_HZ, DEFAULT_CONTROL_RATE_HZ};
use space_core::{Arm, ArmTick, CartesianDelta, CommandLimits, Pose, Vec6};

use crate::controller::Controller;
use crate::faults::{FaultEvent, FaultKind, FaultLog, FaultPlan};
use crate::model::NominalModel;
use crate::plant::{JointPlant, Payload};
use crate::{Error, HardwareUnit, Result};

/// The FR3's ready pose (rad): TCP about 0.31 m in front of the base,
/// 0.49 m up, pointing down.
pub const FR3_HOME: [f64; 7] = [
    0.0,
    -std::f64::consts::FRAC_PI_4,
    0.0,
    -3.0 * std::f64::consts::FRAC_PI_4,
    0.0,
    std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_4,
];

/// The UR5's home pose (rad): elbow up, tool pointing down, the shoulder
/// turned so the tool is in front of the base (+x) as on the FR3, and the
/// wrist turned so the TCP frame is the FR3's (x forward, fingers closing
/// along the base's y; docs/conventions.md).
pub const UR5_HOME: [f64; 6] = [
    std::f64::consts::PI,
    -std::f64::consts::FRAC_PI_2,
    std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
    -std::f64::consts::FRAC_PI_2,
];

/// Settings of the command interface. Validate with [`SimArmConfig::check`]
/// ([`SimArm::new`] does).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct SimArmConfig {
    /// Policy (command) rate, Hz. Default
    /// [`DEFAULT_CONTROL_RATE_HZ`] = 15, range [`CONTROL_RATE_HZ`] =
    /// (0, 100] Hz, and at most half the physics rate.
    pub control_rate_hz: f64,
    /// Per-tick command clip. Default 0.075 m / 0.15 rad.
    pub limits: CommandLimits,
    /// Seed of the sensor noise. Default 0.
    pub seed: u64,
    /// Workspace box for the TCP target (base frame): a target outside is
    /// moved to the nearest point inside, and the executed command reported
    /// accordingly. Default none.
    pub workspace: Option<space_core::calib::WorkspaceBox>,
}

impl Default for SimArmConfig {
    fn default() -> Self {
        Self {
            control_rate_hz: DEFAULT_CONTROL_RATE_HZ,
            limits: CommandLimits::default(),
            seed: 0,
            workspace: None,
        }
    }
}

impl SimArmConfig {
    /// The default settings with sensor-noise seed `seed`.
    pub fn seeded(seed: u64) -> Self {
        Self {
            seed,
            ..Self::default()
        }
    }

    /// Check the ranges that do not depend on the plant: the control rate
    /// in [`CONTROL_RATE_HZ`], valid command limits.
    pub fn check(&self) -> Result<()> {
        CONTROL_RATE_HZ.check("control_rate_hz", self.control_rate_hz)?;
        self.limits.validate()?;
        Ok(())
    }
}

/// What a simulated arm observes at a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
#[must_use]
pub struct ArmObs<const N: usize> {
    /// Measured TCP pose, base frame.
    pub tcp_to_base: Pose,
    /// Finger opening, m (see the module docs).
    pub gripper_width: f64,
    /// Measured joint positions, rad.
    pub q: SVector<f64, N>,
}

/// Largest finger opening of the simulated grippers, m.
pub const GRIPPER_MAX_WIDTH: f64 = 0.08;

/// A simulated arm: a plant, a controller, the nominal model and the
/// command interface (see the module docs).
pub struct SimArm<const N: usize, P, C> {
    plant: P,
    controller: C,
    model: NominalModel<N>,
    unit: HardwareUnit,
    config: SimArmConfig,
    rng: ChaCha8Rng,
    noise_pos: Normal<f64>,
    noise_rot: Normal<f64>,
    measured: Pose,
    gripper_target: f64,
    ticks: u64,
    steps: u64,
    /// Time stamp of `measured`, ns.
    measured_ns: u64,
    /// Ring of past joint readings (latency); `head` is the next slot to
    /// write. Holds at least the unit's latency steps + 1 entries (more with
    /// a latency-spike fault).
    history: Vec<(SVector<f64, N>, SVector<f64, N>)>,
    head: usize,
    /// The unit's latency, physics steps.
    latency_steps: usize,
    home: SVector<f64, N>,
    faults: FaultPlan,
    fault_rng: ChaCha8Rng,
    fault_log: FaultLog,
    /// Extra latency of the pose reading now, physics steps (a latency spike).
    extra_latency_steps: usize,
    /// The torque-limit fault's scale now (1 outside its window).
    torque_scale: f64,
    /// Whether a torque saturated at the reduced limit during this tick.
    saturated: bool,
    /// Plant time when the current grasp was first seen, s.
    grasp_since: Option<f64>,
    /// Whether the grasp-slip fault has fired this episode.
    slipped: bool,
    /// The unit's joint-offset calibration error, rad (reading = true + offset).
    offset: SVector<f64, N>,
    /// The unit's feedback-gain tolerance per joint; `None` when all are 1.
    feedback_gain: Option<SVector<f64, N>>,
    /// The run-to-run variation's stream (re-seeded with the sensor noise).
    var_rng: ChaCha8Rng,
    tick_jitter: Normal<f64>,
    posture: Normal<f64>,
}

/// Salt of the fault RNG's seed (kept apart from the sensor-noise stream).
const FAULT_SEED_SALT: u64 = 0xFA17_5EED_0000_0001;
/// Salt of the run-to-run variation's RNG seed.
const RUN_SEED_SALT: u64 = 0x7A21_A710_0000_0013;

impl<const N: usize, P: JointPlant<N>, C: Controller<N>> SimArm<N, P, C> {
    /// A simulated arm at joint configuration `q0`, holding still.
    pub fn new(
        plant: P,
        controller: C,
        model: NominalModel<N>,
        unit: HardwareUnit,
        config: SimArmConfig,
        q0: &SVector<f64, N>,
    ) -> Result<Self> {
        unit.check(N)?;
        config.check()?;
        if config.control_rate_hz > 0.5 / plant.dt() {
            return Err(Error::InvalidParameter {
                name: "control_rate_hz",
                value: config.control_rate_hz.to_string(),
                reason: format!(
                    "must be in (0, {}] Hz for the physics step",
                    0.5 / plant.dt()
                ),
            });
        }
        let latency_steps = (unit.latency / plant.dt()).round() as usize;
        let normal = |s: f64| {
            Normal::new(0.0, s).map_err(|e| Error::InvalidParameter {
                name: "sensor noise",
                value: s.to_string(),
                reason: e.to_string(),
            })
        };
        let offset = SVector::<f64, N>::from_fn(|i, _| unit.offset(i));
        let gains = SVector::<f64, N>::from_fn(|i, _| unit.gain(i));
        let feedback_gain = (gains.iter().any(|g| *g != 1.0)).then_some(gains);
        let var = unit.run_to_run;
        let mut arm = Self {
            noise_pos: normal(unit.sensor_noise_pos)?,
            noise_rot: normal(unit.sensor_noise_rot)?,
            tick_jitter: normal(var.tick_jitter)?,
            posture: normal(var.start_posture_sd)?,
            offset,
            feedback_gain,
            var_rng: ChaCha8Rng::seed_from_u64(config.seed ^ RUN_SEED_SALT),
            plant,
            controller,
            model,
            unit,
            rng: ChaCha8Rng::seed_from_u64(config.seed),
            config,
            fault_rng: ChaCha8Rng::seed_from_u64(config.seed ^ FAULT_SEED_SALT),
            measured: Pose::identity(),
            measured_ns: 0,
            gripper_target: 0.0,
            ticks: 0,
            steps: 0,
            history: vec![(SVector::zeros(), SVector::zeros()); latency_steps + 1],
            head: 0,
            latency_steps,
            home: *q0,
            faults: FaultPlan::default(),
            fault_log: FaultLog::with_capacity(),
            extra_latency_steps: 0,
            torque_scale: 1.0,
            saturated: false,
            grasp_since: None,
            slipped: false,
        };
        arm.reseed(config.seed);
        arm.reset(q0)?;
        Ok(arm)
    }

    /// Back to joint configuration `q` (rad, as the encoders read it: the
    /// true joints are `q` minus the unit's joint offset) at rest, holding
    /// still.
    pub fn reset(&mut self, q: &SVector<f64, N>) -> Result<()> {
        let (lo, hi) = (self.model.lower_limits(), self.model.upper_limits());
        let q_true = SVector::<f64, N>::from_fn(|i, _| (q[i] - self.offset[i]).clamp(lo[i], hi[i]));
        self.plant.reset(&q_true)?;
        self.controller.hold(q, &self.model)?;
        for h in self.history.iter_mut() {
            *h = (*q, SVector::zeros());
        }
        self.head = 0;
        self.ticks = 0;
        self.steps = 0;
        self.gripper_target = 0.0;
        self.measured = self.sample_tcp();
        self.measured_ns = (self.plant.time() * 1e9).round() as u64;
        self.fault_log.clear();
        self.extra_latency_steps = 0;
        self.torque_scale = 1.0;
        self.saturated = false;
        self.grasp_since = None;
        self.slipped = false;
        Ok(())
    }

    /// The joint configuration whose nominal TCP pose is `tcp_to_base`
    /// (base frame), reached from the home configuration by damped
    /// least-squares inverse kinematics of the nominal model within the
    /// joint limits: the end of the joint-space move a robot makes to an
    /// episode's start pose. Errors when the pose is out of reach (a
    /// residual above 0.1 mm / 1 mrad).
    pub fn joints_for(&self, tcp_to_base: &Pose) -> Result<SVector<f64, N>> {
        self.joints_from(&self.home, tcp_to_base)
    }

    fn joints_from(&self, from: &SVector<f64, N>, tcp_to_base: &Pose) -> Result<SVector<f64, N>> {
        let q = crate::controller::dls_ik(&self.model, from, tcp_to_base, 300, 1e-3);
        let reached = self.model.tcp_pose(&q);
        let dp = (reached.position - tcp_to_base.position).norm();
        let dr = reached.rotation.angle_to(&tcp_to_base.rotation);
        if !(dp <= 1e-4 && dr <= 1e-3) {
            return Err(Error::InvalidParameter {
                name: "start pose",
                value: format!("{:?}", tcp_to_base.position),
                reason: format!(
                    "out of the {}'s reach from its home pose (residual {:.1} mm, {:.1} mrad)",
                    self.model.name(),
                    dp * 1e3,
                    dr * 1e3
                ),
            });
        }
        Ok(q)
    }

    /// Back to rest with the TCP at `tcp_to_base` (base frame, as the arm
    /// measures it): the joint configuration [`SimArm::joints_for`] gives
    /// — from a home posture perturbed by the unit's
    /// [`start_posture_sd`](crate::unit::RunVariation::start_posture_sd),
    /// so a redundant arm ends in a slightly different posture each run —
    /// then [`SimArm::reset`].
    pub fn reset_to(&mut self, tcp_to_base: &Pose) -> Result<()> {
        let from = if self.unit.run_to_run.start_posture_sd > 0.0 {
            let d = SVector::<f64, N>::from_fn(|_, _| self.posture.sample(&mut self.var_rng));
            self.home + d
        } else {
            self.home
        };
        let q = match self.joints_from(&from, tcp_to_base) {
            Ok(q) => q,
            Err(_) => self.joints_for(tcp_to_base)?,
        };
        self.reset(&q)
    }

    /// Re-seed the sensor noise (a new rollout seed), the fault draws and
    /// the run-to-run variation ([`crate::unit::RunVariation`]): draws this
    /// run's friction factor now; the tick jitter and the start posture
    /// come from the same stream.
    pub fn reseed(&mut self, seed: u64) {
        self.config.seed = seed;
        self.rng = ChaCha8Rng::seed_from_u64(seed);
        self.fault_rng = ChaCha8Rng::seed_from_u64(seed ^ FAULT_SEED_SALT);
        self.var_rng = ChaCha8Rng::seed_from_u64(seed ^ RUN_SEED_SALT);
        let sd = self.unit.run_to_run.friction_log_sd;
        let factor = if sd > 0.0 {
            Normal::new(0.0, sd).map_or(1.0, |n| n.sample(&mut self.var_rng).exp())
        } else {
            1.0
        };
        self.plant.set_friction_scale(factor);
        let sd = self.unit.run_to_run.contact_friction_log_sd;
        let contact = if sd > 0.0 {
            Normal::new(0.0, sd).map_or(1.0, |n| n.sample(&mut self.var_rng).exp())
        } else {
            1.0
        };
        self.plant.set_contact_friction_scale(contact);
    }

    /// Inject `plan`'s faults into every episode from now on (see
    /// [`crate::faults`]); set it between episodes (the latency buffer is
    /// refilled with the current reading). [`FaultPlan::default`] turns them
    /// off.
    pub fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        plan.check()?;
        let extra = plan
            .latency_spike
            .map_or(0, |l| (l.extra_s / self.plant.dt()).round() as usize);
        let len = self.latency_steps + extra + 1;
        let now = (self.read_q(), self.plant.qd());
        self.history.clear();
        self.history.resize(len, now);
        self.head = 0;
        self.faults = plan;
        Ok(())
    }

    /// The fault plan in force.
    pub fn faults(&self) -> &FaultPlan {
        &self.faults
    }

    /// The faults injected since the last reset, in order (at most
    /// [`crate::faults::MAX_FAULT_EVENTS`]; see
    /// [`SimArm::fault_events_dropped`]).
    pub fn fault_events(&self) -> &[FaultEvent] {
        &self.fault_log.events
    }

    /// Fault events since the last reset beyond the logged ones.
    pub fn fault_events_dropped(&self) -> u64 {
        self.fault_log.dropped
    }

    /// The plant.
    pub fn plant(&self) -> &P {
        &self.plant
    }

    /// The plant, mutably (scene objects, payloads).
    pub fn plant_mut(&mut self) -> &mut P {
        &mut self.plant
    }

    /// The controller.
    pub fn controller(&self) -> &C {
        &self.controller
    }

    /// The controller, mutably (gains).
    pub fn controller_mut(&mut self) -> &mut C {
        &mut self.controller
    }

    /// The controllers' nominal model.
    pub fn model(&self) -> &NominalModel<N> {
        &self.model
    }

    /// The hardware unit.
    pub fn unit(&self) -> &HardwareUnit {
        &self.unit
    }

    /// The interface settings.
    pub fn config(&self) -> &SimArmConfig {
        &self.config
    }

    /// Attach or remove a payload at the TCP (through the plant's physics).
    pub fn set_payload(&mut self, payload: Option<Payload>) -> Result<()> {
        self.plant.set_payload(payload)
    }

    /// The true TCP pose (no sensor noise, no joint-offset error), base
    /// frame.
    pub fn true_tcp(&self) -> Pose {
        self.model.tcp_pose(&self.plant.q())
    }

    /// Scale the controller's proportional gains (damping held).
    pub fn set_kp_scale(&mut self, scale: f64) -> Result<()> {
        self.controller.set_kp_scale(scale)
    }

    /// The finger opening, m: the plant's simulated fingers where it has
    /// them (the rapier plant), otherwise the commanded opening
    /// `GRIPPER_MAX_WIDTH · (1 − target)`.
    pub fn gripper_width(&self) -> f64 {
        self.plant
            .gripper_width()
            .unwrap_or(GRIPPER_MAX_WIDTH * (1.0 - self.gripper_target))
    }

    /// The last gripper target, [0, 1] (0 open, 1 closed).
    pub fn gripper_target(&self) -> f64 {
        self.gripper_target
    }

    /// The joint configuration the arm was built at (its home pose), rad.
    pub fn home(&self) -> SVector<f64, N> {
        self.home
    }

    /// The joint reading now, rad: the true joints plus the unit's
    /// joint-offset calibration error.
    pub fn read_q(&self) -> SVector<f64, N> {
        self.plant.q() + self.offset
    }

    fn sample_tcp(&mut self) -> Pose {
        let truth = self.model.tcp_pose(&self.read_q());
        let dp = Vector3::from_fn(|_, _| self.noise_pos.sample(&mut self.rng));
        let dr = Vector3::from_fn(|_, _| self.noise_rot.sample(&mut self.rng));
        truth.apply_delta(&CartesianDelta::new(dp, dr))
    }

    /// The joint reading `delay` physics steps older than the last one
    /// recorded (`delay` < the ring's length).
    fn reading(&self, delay: usize) -> (SVector<f64, N>, SVector<f64, N>) {
        let len = self.history.len();
        self.history[(self.head + len - 1 - delay.min(len - 1)) % len]
    }

    fn physics_step(&mut self) -> Result<()> {
        // Record the current reading, hand the controller the delayed one.
        let len = self.history.len();
        self.history[self.head] = (self.read_q(), self.plant.qd());
        self.head = (self.head + 1) % len;
        let (q_seen, qd_seen) = self.reading(self.latency_steps);
        let dt = self.plant.dt();
        let mut tau = self.controller.torque(&q_seen, &qd_seen, &self.model, dt);
        if let Some(k) = &self.feedback_gain {
            // Gravity compensation is served as computed; the feedback part
            // carries the unit's gain tolerance.
            let g = self.model.gravity_torque(&q_seen);
            tau = g + k.component_mul(&(tau - g));
        }
        if self.torque_scale < 1.0 {
            let limit = self.model.effort_limits() * self.torque_scale;
            for i in 0..N {
                if tau[i].abs() > limit[i] {
                    tau[i] = tau[i].clamp(-limit[i], limit[i]);
                    self.saturated = true;
                }
            }
        }
        self.plant.step(&tau)?;
        self.steps += 1;
        Ok(())
    }

    /// Switches the windowed faults on or off for the tick starting at
    /// plant time `t` and fires the grasp slip when due.
    fn apply_faults(&mut self, t: f64) {
        let tick = self.ticks;
        let dt = self.plant.dt();
        let spike = self.faults.latency_spike.filter(|l| l.window.contains(t));
        let extra = spike.map_or(0, |l| (l.extra_s / dt).round() as usize);
        if extra > 0 && self.extra_latency_steps == 0 {
            self.fault_log.push(tick, t, FaultKind::LatencySpike);
        }
        self.extra_latency_steps = extra;
        let scale = self
            .faults
            .torque_limit
            .filter(|l| l.window.contains(t))
            .map_or(1.0, |l| l.scale);
        if scale < 1.0 && self.torque_scale == 1.0 {
            self.fault_log.push(tick, t, FaultKind::TorqueLimit);
        }
        self.torque_scale = scale;
        if let Some(after) = self.faults.grasp_slip_after_s {
            if self.plant.holds_object() {
                let since = *self.grasp_since.get_or_insert(t);
                if !self.slipped && t - since >= after && self.plant.slip_grasp() {
                    self.slipped = true;
                    self.fault_log.push(tick, t, FaultKind::GraspSlip);
                }
            } else {
                self.grasp_since = None;
            }
        }
    }

    /// Takes the end-of-tick pose reading, or keeps the last one if the
    /// sensor drops it.
    fn measure(&mut self, t_start: f64) {
        let f = self.faults;
        let dropped = f.dropout.is_some_and(|w| w.contains(t_start))
            | (f.dropout_prob > 0.0 && self.fault_rng.random::<f64>() < f.dropout_prob);
        if dropped {
            self.fault_log
                .push(self.ticks, t_start, FaultKind::SensorDropout);
            return;
        }
        if self.extra_latency_steps > 0 {
            let delay = self.extra_latency_steps;
            let (q, _) = self.reading(delay.saturating_sub(1));
            let truth = self.model.tcp_pose(&q);
            let dp = Vector3::from_fn(|_, _| self.noise_pos.sample(&mut self.rng));
            let dr = Vector3::from_fn(|_, _| self.noise_rot.sample(&mut self.rng));
            self.measured = truth.apply_delta(&CartesianDelta::new(dp, dr));
            let taken = (self.plant.time() - delay as f64 * self.plant.dt()).max(0.0);
            self.measured_ns = (taken * 1e9).round() as u64;
        } else {
            self.measured = self.sample_tcp();
            self.measured_ns = (self.plant.time() * 1e9).round() as u64;
        }
    }

    /// Physics steps from the episode start to the end of tick `k`
    /// (0-based): the nominal instant plus this tick's jitter, never less
    /// than half a period after the current step.
    fn steps_until_tick_end(&mut self, k: u64) -> u64 {
        let per_tick = 1.0 / (self.config.control_rate_hz * self.plant.dt());
        let jitter = if self.unit.run_to_run.tick_jitter > 0.0 {
            self.tick_jitter.sample(&mut self.var_rng) / self.plant.dt()
        } else {
            0.0
        };
        let end = ((k + 1) as f64 * per_tick + jitter).round() as u64;
        end.max(self.steps + (per_tick / 2.0).round().max(1.0) as u64)
    }

    fn tick(&mut self, command: &Vec6, gripper_target: f64) -> Result<ArmTick> {
        let mut executed = self.config.limits.clamp(command);
        let mut target = self.measured.apply_delta(&CartesianDelta::new(
            Vector3::new(executed[0], executed[1], executed[2]),
            Vector3::new(executed[3], executed[4], executed[5]),
        ));
        if let Some(ws) = self.config.workspace {
            let clamped = Vector3::from_fn(|i, _| target.position[i].clamp(ws.min[i], ws.max[i]));
            if clamped != target.position {
                target.position = clamped;
                let lin = clamped - self.measured.position;
                executed[0] = lin.x;
                executed[1] = lin.y;
                executed[2] = lin.z;
            }
        }
        let t_start = self.plant.time();
        if !self.faults.is_empty() {
            self.apply_faults(t_start);
        }
        let (q_seen, _) = self.reading(self.latency_steps);
        self.controller.set_target(&target, &q_seen, &self.model)?;
        self.gripper_target = if gripper_target.is_finite() {
            gripper_target.clamp(0.0, 1.0)
        } else {
            self.gripper_target
        };
        self.plant.set_gripper_target(self.gripper_target);
        let end = self.steps_until_tick_end(self.ticks);
        self.saturated = false;
        while self.steps < end {
            self.physics_step()?;
        }
        if self.saturated {
            self.fault_log
                .push(self.ticks, t_start, FaultKind::TorqueSaturated);
        }
        self.measure(t_start);
        self.ticks += 1;
        Ok(ArmTick {
            executed,
            tcp_to_base: self.measured,
            gripper_width: self.gripper_width(),
            timestamp_ns: self.measured_ns,
        })
    }
}

impl<const N: usize, P: JointPlant<N>, C: Controller<N>> Arm for SimArm<N, P, C> {
    type Obs = ArmObs<N>;

    fn tcp_to_base(&self) -> Pose {
        self.measured
    }

    fn limits(&self) -> CommandLimits {
        self.config.limits
    }

    fn control_rate_hz(&self) -> f64 {
        self.config.control_rate_hz
    }

    fn step(&mut self, command: &Vec6, gripper_target: f64) -> space_core::Result<ArmTick> {
        self.tick(command, gripper_target)
            .map_err(|e| space_core::Error::arm_fault("a control tick", e))
    }

    fn observe(&mut self) -> space_core::Result<ArmObs<N>> {
        Ok(ArmObs {
            tcp_to_base: self.measured,
            gripper_width: self.gripper_width(),
            q: self.read_q(),
        })
    }
}

/// The identity rotation pointing the TCP's z axis down (roll π): the
/// typical tool orientation at the home poses.
pub fn tool_down() -> UnitQuaternion<f64> {
    UnitQuaternion::from_euler_angles(std::f64::consts::PI, 0.0, 0.0)
}
