//! Scripted experts: a teleoperator in *command* space.
//!
//! An [`Expert`] runs a task's plan — a short list of phases such as "over
//! the object", "down to the grasp", "close", "lift", "carry over the goal",
//! "lower", "open", "retreat" — and closes the loop on what it observes
//! ([`TaskObs`]: the measured TCP pose, the finger opening, the object's and
//! the goal's poses), as a teleoperator does (DROID's VR teleoperation): the
//! operator's hand leads the way to each phase's target at the operator's
//! speed, and each tick the command is the hand's pose relative to the
//! arm's measured pose (the lead; at most [`ExpertParams::max_lead`]), with
//! a slow
//! integral term near each target once the arm has stopped short of it (a
//! person leans on the stick when the load sags the arm or friction holds it
//! back, not while the arm is still on its way). On a compliant robot the arm
//! achieves only part of each command and lags the hand, so the commands
//! grow until the arm keeps up: the recorded commands are larger than the
//! achieved motion, and their size depends on the robot, unit, controller and
//! rate they were recorded on — the effect SPACE removes.
//!
//! The orientation has no such hand by default: the angular command is the
//! gained orientation error, clipped at [`ExpertParams::max_rot_step`], so
//! the wrist turns as fast as the arm follows that command (a stiff UR5 at
//! up to about 0.12 rad per tick, a compliant FR3 at about 0.04). That is
//! what the paper's replay table asks for: replayed on the FR3 through the
//! adapter, UR5 demos err 15–20 mm there, and the simulated ones do so only
//! when their wrist turns faster than the FR3 can follow (docs/learner.md).
//! [`ExpertParams::rot_speed`] gives the operator a wrist speed instead.

//! A failed grasp (the fingers close to nothing) is retried from the
//! approach, up to [`ExpertParams::max_retries`] times; then the expert
//! gives up (done, gripper open, holding still).
//!
//! The expert is also a [`Policy`] (horizon 1, [`ActionTarget::Command`]),
//! so `space-core`'s executors can run it.

use nalgebra::{UnitQuaternion, Vector3};
use serde::{Deserialize, Serialize};
use space_core::{Action, ActionTarget, Policy, Pose, Vec6};

use super::{marker, pnp_bowl, pnp_box, stack, sweep, yaw_rot, TaskKind, TaskObs};

/// The expert's gains and speeds.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct ExpertParams {
    /// Command per tick as a fraction of the hand's lead over the arm
    /// (see the module docs). Default 1.0.
    pub gain: f64,
    /// Same for the orientation error. Default 0.8.
    pub rot_gain: f64,
    /// The hand's speed in transit, m per tick. Default 0.009 (0.135 m/s at
    /// 15 Hz).
    pub fast_step: f64,
    /// The hand's speed near objects, m per tick. Default 0.0045.
    pub slow_step: f64,
    /// Largest lead of the hand over the arm, m. Default 0.07.
    pub max_lead: f64,
    /// Largest angular command per tick, rad. Default 0.1.
    pub max_rot_step: f64,
    /// The operator's wrist speed, rad per tick: the hand's orientation
    /// turns towards the phase's by at most this much per tick and leads
    /// the arm's by at most the angle at which the angular command
    /// saturates (`max_rot_step / rot_gain`); the same for every robot, as
    /// one operator's hand is, and scaled with the linear speeds per
    /// episode. Default `None`: no wrist model, the angular command is the
    /// gained orientation error (see the module docs).
    pub rot_speed: Option<f64>,
    /// Integral gain on the position error near a target, per tick
    /// (reset at every grasp and release, when the load changes). Default
    /// 0.25.
    pub integral_gain: f64,
    /// Largest integral term, m. Default 0.08.
    pub integral_limit: f64,
    /// Grasp retries after the fingers close on nothing. Default 2.
    pub max_retries: u32,
}

impl Default for ExpertParams {
    fn default() -> Self {
        Self {
            gain: 1.0,
            rot_gain: 0.8,
            fast_step: 0.009,
            slow_step: 0.0045,
            max_lead: 0.07,
            max_rot_step: 0.1,
            rot_speed: None,
            integral_gain: 0.25,
            integral_limit: 0.08,
            max_retries: 2,
        }
    }
}

/// Where a phase moves the TCP (all base frame).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Target {
    /// The TCP at the object's centre plus an offset, m.
    Object(Vector3<f64>),
    /// The held object's centre to height `z` (m), the TCP's x–y held
    /// where the phase began.
    Lift(f64),
    /// The held object's centre to the goal plus an offset, m.
    Carry(Vector3<f64>),
    /// The TCP up by `dz` (m) from where the phase began.
    Up(f64),
    /// The TCP `back` m behind the object (away from the goal, in x–y) at
    /// height `z` m.
    Behind {
        /// Distance behind the object's centre, m.
        back: f64,
        /// TCP height, m.
        z: f64,
    },
    /// Pushes the object to the goal: the TCP at the goal minus `back` m
    /// along the object→goal direction, at height `z`; done when the object
    /// is at the goal.
    Push {
        /// Distance behind the object's centre, m.
        back: f64,
        /// TCP height, m.
        z: f64,
    },
}

/// How a phase orients the TCP (always tool down, about the base z axis).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Orient {
    /// Keep the current orientation target.
    Keep,
    /// Finger axis along the nearest face normal of the object.
    Object,
    /// Finger axis across the object→goal direction (two-finger push).
    Push,
}

/// What a phase does.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum Step {
    /// Move to the target.
    Move(Target),
    /// Set the gripper and wait until the fingers stop.
    Grip,
    /// Check the fingers hold something wider than `min_width` (m); else
    /// open and go back to phase `retry_to`.
    Check {
        /// Least opening of a held object, m.
        min_width: f64,
        /// Phase to retry from.
        retry_to: usize,
    },
}

/// One phase of a plan.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct Phase {
    pub step: Step,
    /// Gripper target, [0, 1].
    pub gripper: f64,
    /// Error below which the phase is done, m.
    pub tol: f64,
    /// Slow (near objects) or fast moves.
    pub slow: bool,
    pub orient: Orient,
    /// Ticks after which the phase ends anyway.
    pub max_ticks: u32,
}

impl Phase {
    /// A fast move to `target` with the gripper at `gripper`, done within `tol` m.
    pub(crate) fn go(target: Target, gripper: f64, tol: f64) -> Self {
        Self {
            step: Step::Move(target),
            gripper,
            tol,
            slow: false,
            orient: Orient::Keep,
            max_ticks: 90,
        }
    }
    /// Slow moves.
    #[must_use]
    pub(crate) fn slow(mut self) -> Self {
        self.slow = true;
        self
    }
    /// Orientation rule.
    #[must_use]
    pub(crate) fn orient(mut self, o: Orient) -> Self {
        self.orient = o;
        self
    }
    /// Set the gripper and wait.
    pub(crate) fn grip(gripper: f64) -> Self {
        Self {
            step: Step::Grip,
            gripper,
            tol: 0.0,
            slow: true,
            orient: Orient::Keep,
            max_ticks: 15,
        }
    }
    /// Check the grasp.
    pub(crate) fn check(min_width: f64, retry_to: usize) -> Self {
        Self {
            step: Step::Check {
                min_width,
                retry_to,
            },
            gripper: 1.0,
            tol: 0.0,
            slow: true,
            orient: Orient::Keep,
            max_ticks: 1,
        }
    }
}

/// Geometry of a pick-and-place plan (heights of the object's centre, m).
#[derive(Clone, Copy, Debug)]
pub(crate) struct PickPlace {
    /// TCP above the object's centre at the grasp.
    pub grasp_dz: f64,
    /// TCP above the object's centre before descending.
    pub approach_dz: f64,
    /// Height of the object's centre after the lift.
    pub lift_z: f64,
    /// Object centre above the goal while travelling.
    pub carry_dz: f64,
    /// Object centre above the goal at the release.
    pub place_dz: f64,
    /// Least opening of a held object, m.
    pub min_width: f64,
}

impl PickPlace {
    /// The phases: approach, descend, close, check, lift, carry, lower,
    /// open, retreat.
    pub(crate) fn plan(&self) -> Vec<Phase> {
        let z = Vector3::z();
        vec![
            Phase::go(Target::Object(z * self.approach_dz), 0.0, 0.012).orient(Orient::Object),
            Phase::go(Target::Object(z * self.grasp_dz), 0.0, 0.004)
                .slow()
                .orient(Orient::Object),
            Phase::grip(1.0),
            Phase::check(self.min_width, 0),
            Phase::go(Target::Lift(self.lift_z), 1.0, 0.01),
            Phase::go(Target::Carry(z * self.carry_dz), 1.0, 0.012),
            Phase::go(Target::Carry(z * self.place_dz), 1.0, 0.005).slow(),
            Phase::grip(0.0),
            Phase::go(Target::Up(0.08), 0.0, 0.015),
        ]
    }
}

/// The plan of `task`.
pub(crate) fn plan(task: TaskKind) -> Vec<Phase> {
    match task {
        TaskKind::PnpBox => pnp_box::plan(),
        TaskKind::Stack => stack::plan(),
        TaskKind::Sweep => sweep::plan(),
        TaskKind::MarkerToCup => marker::plan_to_cup(),
        TaskKind::MarkerFromCup => marker::plan_from_cup(),
        TaskKind::PnpBowl => pnp_bowl::plan(),
    }
}

/// The integral term accumulates only within this distance of a target, m
/// (no wind-up in transit).
const INTEGRAL_ZONE: f64 = 0.03;

/// ... and only while the arm has stopped short of it: moving less than
/// this per tick, m. A lagging arm that is still on its way is not leaned
/// on (before 2026-12-17 it was, and on `sweep`, the one task whose
/// integral no grasp resets, the lag of the descent wound up 2.4 cm of
/// downward lean that pressed the fingers onto the table for the whole
/// push).
const SETTLED_STEP: f64 = 0.0005;

fn wrap(a: f64, period: f64) -> f64 {
    let mut x = a % period;
    if x > period / 2.0 {
        x -= period;
    } else if x < -period / 2.0 {
        x += period;
    }
    x
}

fn yaw_of(v: &Vector3<f64>) -> f64 {
    v.y.atan2(v.x)
}

fn clamp_norm(v: Vector3<f64>, max: f64) -> Vector3<f64> {
    let n = v.norm();
    if n > max && n > 0.0 {
        v * (max / n)
    } else {
        v
    }
}

/// `from` turned towards `to` by at most `max` rad (about the axis between
/// them).
fn turn_towards(
    from: &UnitQuaternion<f64>,
    to: &UnitQuaternion<f64>,
    max: f64,
) -> UnitQuaternion<f64> {
    let d = (to * from.inverse()).scaled_axis();
    let n = d.norm();
    if n <= max {
        *to
    } else {
        UnitQuaternion::from_scaled_axis(d * (max / n)) * from
    }
}

/// A scripted expert for one task (see the module docs).
#[derive(Clone, Debug)]
pub struct Expert {
    task: TaskKind,
    params: ExpertParams,
    phases: Vec<Phase>,
    idx: usize,
    ticks: u32,
    started: bool,
    /// TCP pose when the current phase began.
    phase_start: Pose,
    /// Where Grip/Check phases hold the TCP.
    hold: Vector3<f64>,
    /// The TCP orientation at the episode start (tool down).
    start_rot: UnitQuaternion<f64>,
    rot_target: UnitQuaternion<f64>,
    integral: Vector3<f64>,
    /// The operator's hand: where the TCP is being led to.
    carrot: Vector3<f64>,
    /// The hand's orientation, which turns towards `rot_target` at the
    /// operator's wrist speed.
    rot_carrot: UnitQuaternion<f64>,
    /// Object→goal direction (x–y, unit) when the phase began.
    push_dir: Vector3<f64>,
    retries: u32,
    last_width: f64,
    gripper: f64,
    done: bool,
    /// (phase, ticks spent) of every phase left, in order.
    log: Vec<(usize, u32)>,
}

impl Expert {
    /// The expert for `task` with `params`.
    pub fn new(task: TaskKind, params: ExpertParams) -> Self {
        Self {
            task,
            params,
            phases: plan(task),
            idx: 0,
            ticks: 0,
            started: false,
            phase_start: Pose::identity(),
            hold: Vector3::zeros(),
            start_rot: UnitQuaternion::identity(),
            rot_target: UnitQuaternion::identity(),
            integral: Vector3::zeros(),
            carrot: Vector3::zeros(),
            rot_carrot: UnitQuaternion::identity(),
            push_dir: Vector3::x(),
            retries: 0,
            last_width: 0.0,
            gripper: 0.0,
            done: false,
            log: Vec::new(),
        }
    }

    /// The task.
    pub fn task(&self) -> TaskKind {
        self.task
    }

    /// The parameters.
    pub fn params(&self) -> &ExpertParams {
        &self.params
    }

    /// Start a new episode.
    pub fn reset(&mut self) {
        *self = Self::new(self.task, self.params);
    }

    /// Whether the plan is finished (the expert then holds still).
    pub fn done(&self) -> bool {
        self.done
    }

    /// Index of the current phase.
    pub fn phase(&self) -> usize {
        self.idx
    }

    /// Number of phases in the plan.
    pub fn num_phases(&self) -> usize {
        self.phases.len()
    }

    /// Grasp retries so far.
    pub fn retries(&self) -> u32 {
        self.retries
    }

    /// `(phase, ticks spent)` of every phase left so far, in order.
    pub fn phase_log(&self) -> &[(usize, u32)] {
        &self.log
    }

    fn enter(&mut self, idx: usize, obs: &TaskObs) {
        if self.started && self.idx < self.phases.len() && (idx != 0 || self.ticks > 0) {
            self.log.push((self.idx, self.ticks));
        }
        self.idx = idx;
        self.ticks = 0;
        self.phase_start = obs.tcp;
        let d = obs.goal.position - obs.object.position;
        let d = Vector3::new(d.x, d.y, 0.0);
        if d.norm() > 1e-6 {
            self.push_dir = d.normalize();
        }
        match self.phases.get(idx) {
            None => self.done = true,
            Some(p) => {
                // The load changes at a grasp or release: a new bias.
                if p.step == Step::Grip {
                    self.integral = Vector3::zeros();
                }
            }
        }
    }

    /// The TCP position the phase aims at and its completion error, m.
    fn target(&self, step: &Step, obs: &TaskObs) -> (Vector3<f64>, f64) {
        let tcp = obs.tcp.position;
        let obj = obs.object.position;
        let goal = obs.goal.position;
        let dir = self.push_dir;
        match *step {
            Step::Move(Target::Object(off)) => {
                let t = obj + off;
                (t, (t - tcp).norm())
            }
            Step::Move(Target::Lift(z)) => {
                let s = self.phase_start.position;
                let t = Vector3::new(s.x, s.y, tcp.z + (z - obj.z));
                (t, (t - tcp).norm())
            }
            Step::Move(Target::Carry(off)) => {
                let e = goal + off - obj;
                (tcp + e, e.norm())
            }
            Step::Move(Target::Up(dz)) => {
                let t = self.phase_start.position + Vector3::new(0.0, 0.0, dz);
                (t, (t - tcp).norm())
            }
            Step::Move(Target::Behind { back, z }) => {
                let mut t = obj - dir * back;
                t.z = z;
                (t, (t - tcp).norm())
            }
            Step::Move(Target::Push { back, z }) => {
                // Along the push: to `back` short of the goal; across it:
                // in line with the object's centre.
                let across = Vector3::new(-dir.y, dir.x, 0.0);
                let mut t = goal - dir * back + across * (obj - goal).dot(&across);
                t.z = z;
                // Done once the object is at (or past) the goal along the push.
                (t, (goal - obj).dot(&dir).max(0.0))
            }
            Step::Grip | Step::Check { .. } => (self.hold, 0.0),
        }
    }

    fn update_orientation(&mut self, orient: Orient, obs: &TaskObs) {
        let finger0 = yaw_of(&(self.start_rot * Vector3::y()));
        let delta = match orient {
            Orient::Keep => return,
            Orient::Object => {
                let face = yaw_of(&(obs.object.rotation * Vector3::x()));
                wrap(face - finger0, std::f64::consts::FRAC_PI_2)
            }
            Orient::Push => {
                let d = self.push_dir;
                let across = d.y.atan2(d.x) + std::f64::consts::FRAC_PI_2;
                wrap(across - finger0, std::f64::consts::PI)
            }
        };
        self.rot_target = yaw_rot(delta) * self.start_rot;
    }

    /// The command (`[lin (m); rotvec (rad)]`, base frame) and gripper
    /// target for observation `obs`.
    pub fn act(&mut self, obs: &TaskObs) -> (Vec6, f64) {
        if !self.started {
            self.started = true;
            self.start_rot = obs.tcp.rotation;
            self.rot_target = obs.tcp.rotation;
            self.hold = obs.tcp.position;
            self.carrot = obs.tcp.position;
            self.rot_carrot = obs.tcp.rotation;
            self.last_width = obs.gripper_width;
            self.enter(0, obs);
        }
        // Phase transitions (at most one pass over the plan per tick).
        for _ in 0..=self.phases.len() {
            let Some(phase) = self.phases.get(self.idx).copied() else {
                break;
            };
            self.update_orientation(phase.orient, obs);
            let rot_err = (self.rot_target * obs.tcp.rotation.inverse()).angle();
            let finished = match phase.step {
                Step::Move(_) => {
                    let (_, err) = self.target(&phase.step, obs);
                    err < phase.tol && rot_err < 0.05
                }
                Step::Grip => self.ticks >= 3 && (obs.gripper_width - self.last_width).abs() < 3e-4,
                Step::Check {
                    min_width,
                    retry_to,
                } => {
                    if obs.gripper_width < min_width {
                        if self.retries >= self.params.max_retries {
                            // Give up: hold still with the gripper open.
                            self.phases.truncate(self.idx);
                            self.enter(self.idx, obs);
                            self.gripper = 0.0;
                            return (Vec6::zeros(), self.gripper);
                        }
                        self.retries += 1;
                        self.enter(retry_to, obs);
                        continue;
                    }
                    true
                }
            };
            if finished || self.ticks >= phase.max_ticks {
                if let Step::Move(_) = phase.step {
                    self.hold = self.target(&phase.step, obs).0;
                }
                self.enter(self.idx + 1, obs);
            } else {
                break;
            }
        }
        self.last_width = obs.gripper_width;
        let Some(phase) = self.phases.get(self.idx).copied() else {
            self.done = true;
            return (Vec6::zeros(), self.gripper);
        };
        self.ticks += 1;
        let (target, _) = self.target(&phase.step, obs);
        let e = target - obs.tcp.position;
        // The integral leans against what is left once the hand is at the
        // target and the arm has stopped short of it (sag, friction).
        let settled = (target - self.carrot).norm() < 1e-9
            && obs.tcp_delta.fixed_rows::<3>(0).norm() < SETTLED_STEP;
        if matches!(phase.step, Step::Move(_)) && e.norm() < INTEGRAL_ZONE && settled {
            self.integral = clamp_norm(
                self.integral + e * self.params.integral_gain,
                self.params.integral_limit,
            );
        }
        let step = if phase.slow {
            self.params.slow_step
        } else {
            self.params.fast_step
        };
        // The operator's hand (the carrot) moves towards the target at the
        // operator's speed; the command is where the hand is relative to
        // where the arm is. A lagging arm gets larger commands (up to the
        // lead limit).
        self.carrot += clamp_norm(target - self.carrot, step);
        let lead = self.carrot - obs.tcp.position;
        if lead.norm() > self.params.max_lead {
            self.carrot = obs.tcp.position + lead * (self.params.max_lead / lead.norm());
        }
        let lin = (self.carrot - obs.tcp.position) * self.params.gain + self.integral;
        // With a wrist speed, the hand's orientation turns towards the
        // phase's at that speed and runs ahead of the arm's by at most the
        // angle at which the command saturates; without, it is the phase's.
        self.rot_carrot = match self.params.rot_speed {
            Some(speed) => {
                let turned = turn_towards(&self.rot_carrot, &self.rot_target, speed);
                let max_lead = self.params.max_rot_step / self.params.rot_gain.max(1e-9);
                turn_towards(&obs.tcp.rotation, &turned, max_lead)
            }
            None => self.rot_target,
        };
        let r = obs
            .tcp
            .delta_to(&Pose::new(obs.tcp.position, self.rot_carrot))
            .ang;
        let ang = clamp_norm(r * self.params.rot_gain, self.params.max_rot_step);
        self.gripper = phase.gripper;
        (
            Vec6::new(lin.x, lin.y, lin.z, ang.x, ang.y, ang.z),
            self.gripper,
        )
    }
}

impl Policy<TaskObs> for Expert {
    fn horizon(&self) -> usize {
        1
    }

    fn target(&self) -> ActionTarget {
        ActionTarget::Command
    }

    fn act(&mut self, obs: &TaskObs, chunk: &mut [Action]) -> space_core::Result<()> {
        let (u, g) = Expert::act(self, obs);
        for a in chunk.iter_mut() {
            *a = Action {
                motion: u,
                gripper: g,
            };
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// What one tick of [`lagging_sweep`] saw.
    struct Tick {
        /// The TCP motion the arm reported, m.
        moved: f64,
        /// Whether the integral changed.
        leaned: bool,
        /// The angle the TCP turned by, rad.
        turned: f64,
        /// The angular command's size, rad.
        ang_cmd: f64,
        /// The TCP position before the tick, base frame, m.
        tcp: Vector3<f64>,
    }

    /// A point arm that achieves `alpha` of each linear command and
    /// `alpha_rot` of each angular one and cannot go below `floor_z`, on
    /// `sweep` (whose push turns the fingers by a quarter turn).
    fn lagging_sweep(
        params: ExpertParams,
        alpha: f64,
        alpha_rot: f64,
        floor_z: f64,
        ticks: usize,
    ) -> Vec<Tick> {
        let mut ex = Expert::new(TaskKind::Sweep, params);
        let rot = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), std::f64::consts::PI);
        let mut obs = TaskObs {
            task: TaskKind::Sweep,
            tcp: Pose::new(Vector3::new(0.45, 0.0, 0.30), rot),
            gripper_width: 0.08,
            object: Pose::new(Vector3::new(0.48, -0.15, 0.01), UnitQuaternion::identity()),
            goal: Pose::new(Vector3::new(0.48, 0.14, 0.01), UnitQuaternion::identity()),
            tcp_delta: Vec6::zeros(),
        };
        let mut out = Vec::new();
        for _ in 0..ticks {
            let before = ex.integral;
            let (cmd, _) = ex.act(&obs);
            let ang: Vector3<f64> = cmd.fixed_rows::<3>(3).into_owned();
            out.push(Tick {
                moved: obs.tcp_delta.fixed_rows::<3>(0).norm(),
                leaned: ex.integral != before,
                turned: obs.tcp_delta.fixed_rows::<3>(3).norm(),
                ang_cmd: ang.norm(),
                tcp: obs.tcp.position,
            });
            let mut p = obs.tcp.position + cmd.fixed_rows::<3>(0) * alpha;
            p.z = p.z.max(floor_z);
            let d = p - obs.tcp.position;
            let r = ang * alpha_rot;
            obs.tcp_delta = Vec6::new(d.x, d.y, d.z, r.x, r.y, r.z);
            obs.tcp.position = p;
            obs.tcp.rotation = UnitQuaternion::from_scaled_axis(r) * obs.tcp.rotation;
        }
        out
    }

    #[test]
    fn the_integral_does_not_wind_up_while_a_lagging_arm_still_moves() {
        let ticks = lagging_sweep(ExpertParams::default(), 0.3, 1.0, 0.0, 120);
        for (i, t) in ticks.iter().enumerate() {
            assert!(
                !t.leaned || t.moved < SETTLED_STEP,
                "tick {i}: the integral changed while the arm moved {} m",
                t.moved
            );
        }
    }

    #[test]
    fn the_sweep_expert_enters_the_push_zone_only_at_the_push_height() {
        // The slab at (0.48, -0.15), the goal at +y: the push is along +y.
        // Below 6 cm and until the push height is reached, the TCP stays at
        // least `BACK` behind the slab's centre (5 mm tolerance), on a
        // lagging arm and on a stiff one.
        for alpha in [0.3, 1.0] {
            let ticks = lagging_sweep(ExpertParams::default(), alpha, 1.0, 0.0, 200);
            let low = sweep::PUSH_Z + 0.005;
            let reached = ticks
                .iter()
                .position(|t| t.tcp.z < low)
                .expect("never reached the push height");
            for (i, t) in ticks[..reached].iter().enumerate() {
                let behind = -0.15 - t.tcp.y;
                if t.tcp.z < 0.06 && behind > -0.05 {
                    assert!(
                        behind > sweep::BACK - 0.005,
                        "alpha {alpha}, tick {i}: {behind} m behind the slab at z = {} m",
                        t.tcp.z
                    );
                }
            }
        }
    }

    #[test]
    fn the_integral_leans_once_the_arm_stops_short_of_the_target() {
        // A floor 1 cm above the push height stops the descent short.
        let ticks = lagging_sweep(ExpertParams::default(), 0.3, 1.0, sweep::PUSH_Z + 0.01, 200);
        assert!(ticks.iter().any(|t| t.leaned), "the integral never leaned");
    }

    #[test]
    fn turning_towards_an_orientation_stops_there_and_steps_by_at_most_max() {
        let from = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), 0.3);
        let to = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), 1.0) * from;
        let step = turn_towards(&from, &to, 0.25);
        assert!((step.angle_to(&from) - 0.25).abs() < 1e-12);
        assert!((step.angle_to(&to) - 0.75).abs() < 1e-12);
        assert_eq!(turn_towards(&from, &to, 1.5), to);
    }

    #[test]
    fn a_wrist_speed_bounds_the_turn_on_a_stiff_arm_and_a_compliant_one_still_turns() {
        let speed = 0.03;
        let params = ExpertParams {
            rot_speed: Some(speed),
            ..ExpertParams::default()
        };
        // An arm that follows its angular commands (α 1, the UR5's is
        // 0.96–1.10) turns no faster than the operator's wrist; a
        // compliant one (α 0.4, the FR3's with DROID is 0.32–0.47) gets
        // larger commands and still completes the quarter turn.
        for alpha_rot in [1.0, 0.4] {
            let ticks = lagging_sweep(params, 1.0, alpha_rot, 0.0, 200);
            let total: f64 = ticks.iter().map(|t| t.turned).sum();
            assert!(total > 1.2, "α {alpha_rot}: turned {total} rad in all");
            let fastest = ticks.iter().map(|t| t.turned).fold(0.0, f64::max);
            let most = ticks.iter().map(|t| t.ang_cmd).fold(0.0, f64::max);
            assert!(most <= ExpertParams::default().max_rot_step + 1e-12);
            if alpha_rot == 1.0 {
                assert!(fastest <= speed + 1e-9, "turned {fastest} rad in a tick");
            } else {
                assert!(most > speed, "α {alpha_rot}: largest command {most} rad");
            }
        }
        // Without a wrist speed the stiff arm turns at the command's limit.
        let ticks = lagging_sweep(ExpertParams::default(), 1.0, 1.0, 0.0, 200);
        let fastest = ticks.iter().map(|t| t.turned).fold(0.0, f64::max);
        assert!((fastest - ExpertParams::default().max_rot_step).abs() < 1e-9);
    }
}
