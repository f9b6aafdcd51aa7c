//! The task environment: an embodiment (a simulated arm, or a hand-held
//! gripper) in a task's scene, implementing [`Arm`] with the task
//! observation.

use std::collections::BTreeMap;

use nalgebra::Vector3;
use space_core::dataset::{ControllerInfo, SourceKind};
use space_core::{Arm, ArmTick, CommandLimits, Pose, Vec6};

use super::{Layout, Task, TaskObs};
use crate::arm::SimArm;
use crate::controller::{AnyController, Controller};
use crate::faults::{FaultEvent, FaultPlan};
use crate::plant::JointPlant;
use crate::rapier::{RapierPlant, TableConfig};
use crate::robots::{self, AnyPlant, ArmSpec, Fr3Arm, Ur5Arm};
use crate::{Error, Result};

/// What a task reads of the simulated scene: the true physics state.
pub trait Scene {
    /// Pose of object `i`'s centre, base frame.
    fn object_pose(&self, i: usize) -> Option<Pose>;
    /// Linear velocity of object `i`'s centre of mass, base frame, m/s.
    fn object_velocity(&self, i: usize) -> Option<Vector3<f64>>;
    /// Number of free objects.
    fn num_objects(&self) -> usize;
    /// Pose of fixture `i`'s centre, base frame.
    fn fixture_pose(&self, i: usize) -> Option<Pose>;
    /// The object held by the gripper, if any.
    fn grasped_object(&self) -> Option<usize>;
    /// Grasps made since the last reset.
    fn grasp_count(&self) -> u32;
    /// Full edge lengths of object `i`, m (`None` where the scene does not
    /// say; the default).
    fn object_size(&self, i: usize) -> Option<Vector3<f64>> {
        let _ = i;
        None
    }
    /// Number of fixed boxes (0 by default).
    fn num_fixtures(&self) -> usize {
        0
    }
    /// Full edge lengths of fixture `i`, m (`None` by default).
    fn fixture_size(&self, i: usize) -> Option<Vector3<f64>> {
        let _ = i;
        None
    }
    /// The table, if the scene has one (`None` by default).
    fn table(&self) -> Option<&TableConfig> {
        None
    }
}

impl<const N: usize> Scene for RapierPlant<N> {
    fn object_pose(&self, i: usize) -> Option<Pose> {
        RapierPlant::object_pose(self, i)
    }
    fn object_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        RapierPlant::object_velocity(self, i)
    }
    fn num_objects(&self) -> usize {
        RapierPlant::num_objects(self)
    }
    fn fixture_pose(&self, i: usize) -> Option<Pose> {
        RapierPlant::fixture_pose(self, i)
    }
    fn grasped_object(&self) -> Option<usize> {
        RapierPlant::grasped_object(self)
    }
    fn grasp_count(&self) -> u32 {
        RapierPlant::grasp_count(self)
    }
    fn object_size(&self, i: usize) -> Option<Vector3<f64>> {
        RapierPlant::object_size(self, i)
    }
    fn num_fixtures(&self) -> usize {
        RapierPlant::num_fixtures(self)
    }
    fn fixture_size(&self, i: usize) -> Option<Vector3<f64>> {
        self.config().fixtures.get(i).map(|f| f.size)
    }
    fn table(&self) -> Option<&TableConfig> {
        self.config().table.as_ref()
    }
}

/// The nominal plant has no scene: no objects, no fixtures.
impl<const N: usize> Scene for AnyPlant<N> {
    fn object_pose(&self, i: usize) -> Option<Pose> {
        self.rapier()?.object_pose(i)
    }
    fn object_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        self.rapier()?.object_velocity(i)
    }
    fn num_objects(&self) -> usize {
        self.rapier().map_or(0, |p| p.num_objects())
    }
    fn fixture_pose(&self, i: usize) -> Option<Pose> {
        self.rapier()?.fixture_pose(i)
    }
    fn grasped_object(&self) -> Option<usize> {
        self.rapier()?.grasped_object()
    }
    fn grasp_count(&self) -> u32 {
        self.rapier().map_or(0, |p| p.grasp_count())
    }
    fn object_size(&self, i: usize) -> Option<Vector3<f64>> {
        self.rapier()?.object_size(i)
    }
    fn num_fixtures(&self) -> usize {
        self.rapier().map_or(0, |p| p.num_fixtures())
    }
    fn fixture_size(&self, i: usize) -> Option<Vector3<f64>> {
        Scene::fixture_size(self.rapier()?, i)
    }
    fn table(&self) -> Option<&TableConfig> {
        Scene::table(self.rapier()?)
    }
}

/// Who produced an episode, as recorded in its metadata.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct EmbodimentInfo {
    /// Robot model, e.g. `"fr3"`, `"ur5"`, `"hand_held_gripper"`.
    pub robot: String,
    /// Hardware unit name.
    pub hardware_unit: String,
    /// The controller and its gains (empty for a hand-held gripper).
    pub controller: ControllerInfo,
    /// Robot or hand-held.
    pub source: SourceKind,
    /// Joint names of [`Embodiment::joint_positions`].
    pub joint_names: Vec<String>,
    /// Anything else worth recording (payload, physics step, …).
    pub extra: BTreeMap<String, String>,
}

/// A robot (or a hand-held gripper) a task can run on: an [`Arm`] with a
/// physics scene.
pub trait Embodiment: Arm {
    /// The scene's true state.
    fn scene(&self) -> &dyn Scene;
    /// Object start poses and fixture poses for the next reset (base frame).
    fn set_layout(&mut self, objects: &[Pose], fixtures: &[Pose]) -> Result<()>;
    /// Back to rest with the TCP at `start` (base frame; a robot reaches it
    /// by a joint-space move from its home configuration), gripper open,
    /// objects at their start poses, sensor noise and run-to-run variation
    /// re-seeded with `seed`.
    fn reset_episode(&mut self, seed: u64, start: &Pose) -> Result<()>;
    /// Measured joint positions, rad (empty without joints).
    fn joint_positions(&self, out: &mut Vec<f64>);
    /// The finger opening now, m.
    fn finger_width(&self) -> f64;
    /// The pose of every moving link's frame (link `i + 1`, the child of
    /// joint `i`) in the base frame, true (no sensor noise), into `out`
    /// (cleared first). The default leaves it empty: an embodiment without
    /// links (a hand-held gripper).
    fn link_poses(&self, out: &mut Vec<Pose>) {
        out.clear();
    }
    /// Metadata for recorded episodes.
    fn info(&self) -> EmbodimentInfo;
    /// Inject `plan`'s faults from the next episode on (see
    /// [`crate::faults`]). The default, for embodiments that simulate no
    /// faults, accepts only the empty plan.
    fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        if plan.is_empty() {
            Ok(())
        } else {
            Err(Error::InvalidParameter {
                name: "faults",
                value: format!("{plan:?}"),
                reason: "this embodiment simulates no faults".into(),
            })
        }
    }
    /// The faults injected since the last reset (none by default).
    fn fault_events(&self) -> &[FaultEvent] {
        &[]
    }
}

impl<const N: usize> Embodiment for SimArm<N, AnyPlant<N>, AnyController<N>> {
    fn scene(&self) -> &dyn Scene {
        self.plant()
    }

    fn set_layout(&mut self, objects: &[Pose], fixtures: &[Pose]) -> Result<()> {
        let plant = self
            .plant_mut()
            .rapier_mut()
            .ok_or_else(|| Error::InvalidParameter {
                name: "plant",
                value: "nominal".into(),
                reason: "tasks need the rapier plant (PlantKind::Rapier)".into(),
            })?;
        if objects.len() != plant.num_objects() || fixtures.len() != plant.num_fixtures() {
            return Err(Error::InvalidParameter {
                name: "layout",
                value: format!("{} objects, {} fixtures", objects.len(), fixtures.len()),
                reason: format!(
                    "the scene has {} objects and {} fixtures",
                    plant.num_objects(),
                    plant.num_fixtures()
                ),
            });
        }
        for (i, p) in objects.iter().enumerate() {
            plant.set_object_start_pose(i, p)?;
        }
        for (i, p) in fixtures.iter().enumerate() {
            plant.set_fixture_pose(i, p)?;
        }
        Ok(())
    }

    fn reset_episode(&mut self, seed: u64, start: &Pose) -> Result<()> {
        self.reseed(seed);
        self.reset_to(start)
    }

    fn joint_positions(&self, out: &mut Vec<f64>) {
        out.clear();
        out.extend_from_slice(self.read_q().as_slice());
    }

    fn finger_width(&self) -> f64 {
        self.gripper_width()
    }

    /// The rapier plant's simulated bodies; on the nominal plant, the
    /// model's forward kinematics at the true joint positions.
    fn link_poses(&self, out: &mut Vec<Pose>) {
        out.clear();
        match self.plant().rapier() {
            Some(p) => out.extend_from_slice(&p.link_poses()),
            None => out.extend_from_slice(&self.model().link_poses(&self.plant().q())),
        }
    }

    fn info(&self) -> EmbodimentInfo {
        let robot = self.plant().rapier().map_or_else(
            || self.model().name().to_string(),
            |p| p.robot_name().into(),
        );
        let mut extra = BTreeMap::new();
        extra.insert("dt".into(), self.plant().dt().to_string());
        extra.insert(
            "plant".into(),
            if self.plant().rapier().is_some() {
                "rapier".into()
            } else {
                "nominal".into()
            },
        );
        if let Some(p) = self.plant().rapier().and_then(|p| p.payload()) {
            extra.insert("payload_kg".into(), p.mass.to_string());
        }
        EmbodimentInfo {
            joint_names: (1..=N).map(|i| format!("{robot}_joint{i}")).collect(),
            robot,
            hardware_unit: self.unit().name.clone(),
            controller: self.controller().info(),
            source: SourceKind::Robot,
            extra,
        }
    }

    fn set_faults(&mut self, plan: FaultPlan) -> Result<()> {
        SimArm::set_faults(self, plan)
    }

    fn fault_events(&self) -> &[FaultEvent] {
        SimArm::fault_events(self)
    }
}

/// A task running on an embodiment (see the [module docs](super)).
///
/// [`Arm::step`] forwards the command and gripper target to the
/// embodiment, then judges success from the physics state; the first tick
/// it holds is latched as the completion time. [`Arm::observe`] returns the
/// [`TaskObs`], so `space-core`'s executors drive a policy on the task.
pub struct TaskEnv<E> {
    emb: E,
    task: Task,
    layout: Layout,
    ticks: u64,
    success_tick: Option<u64>,
    /// The measured TCP pose one tick ago (the last-delta observation's
    /// reference; the reset pose at the first tick).
    prev_tcp: Pose,
}

impl<E: Embodiment> TaskEnv<E> {
    /// `task` on `emb`, whose scene must be `task`'s ([`Task::scene`]); reset
    /// to the task's first evaluation layout with seed 0.
    pub fn new(emb: E, task: Task) -> Result<Self> {
        let layout = task.eval_layout(0, 0);
        let mut env = Self {
            emb,
            task,
            layout: layout.clone(),
            ticks: 0,
            success_tick: None,
            prev_tcp: Pose::identity(),
        };
        if env.emb.scene().num_objects() != env.task.objects().len() {
            return Err(Error::InvalidParameter {
                name: "scene",
                value: format!("{} objects", env.emb.scene().num_objects()),
                reason: format!(
                    "task {} needs its scene ({} objects); build the arm with Task::scene()",
                    env.task.kind(),
                    env.task.objects().len()
                ),
            });
        }
        env.reset(layout)?;
        Ok(env)
    }

    /// A new rollout at `layout` (its seed re-seeds the sensor noise).
    pub fn reset(&mut self, layout: Layout) -> Result<()> {
        self.emb.set_layout(&layout.objects, &layout.fixtures)?;
        self.emb.reset_episode(layout.seed, &layout.start)?;
        self.layout = layout;
        self.ticks = 0;
        self.success_tick = None;
        self.prev_tcp = self.emb.tcp_to_base();
        Ok(())
    }

    /// A new rollout at evaluation layout `index` jittered by `seed`.
    pub fn reset_eval(&mut self, index: usize, seed: u64) -> Result<()> {
        let l = self.task.eval_layout(index, seed);
        self.reset(l)
    }

    /// A new rollout at a random training layout drawn by `seed`.
    pub fn reset_random(&mut self, seed: u64) -> Result<()> {
        let l = self.task.random_layout(seed);
        self.reset(l)
    }

    /// The task.
    pub fn task(&self) -> &Task {
        &self.task
    }

    /// The current layout.
    pub fn layout(&self) -> &Layout {
        &self.layout
    }

    /// The embodiment.
    pub fn embodiment(&self) -> &E {
        &self.emb
    }

    /// The embodiment, mutably (gains, payload). Do not reset it behind the
    /// environment's back: use [`TaskEnv::reset`].
    pub fn embodiment_mut(&mut self) -> &mut E {
        &mut self.emb
    }

    /// Ticks since the reset.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// Time since the reset, s.
    pub fn elapsed_s(&self) -> f64 {
        self.ticks as f64 / self.emb.control_rate_hz()
    }

    /// The time limit, s.
    pub fn time_limit_s(&self) -> f64 {
        self.task.time_limit_s()
    }

    /// Whether the task has been accomplished (at any tick since the reset).
    pub fn success(&self) -> bool {
        self.success_tick.is_some()
    }

    /// Time of the first success, s.
    pub fn completion_time_s(&self) -> Option<f64> {
        self.success_tick
            .map(|t| t as f64 / self.emb.control_rate_hz())
    }

    /// Whether the rollout is over: success, or the time limit reached.
    pub fn done(&self) -> bool {
        self.success() || self.elapsed_s() >= self.time_limit_s() - 1e-9
    }

    /// The goal pose now, base frame.
    pub fn goal(&self) -> Pose {
        self.task.goal(&self.layout, self.emb.scene())
    }

    /// The task observation now.
    pub fn obs(&self) -> TaskObs {
        let scene = self.emb.scene();
        TaskObs {
            task: self.task.kind(),
            tcp: self.emb.tcp_to_base(),
            gripper_width: self.emb.finger_width(),
            object: scene.object_pose(0).unwrap_or_else(Pose::identity),
            goal: self.goal(),
            tcp_delta: TaskObs::delta(&self.prev_tcp, &self.emb.tcp_to_base()),
        }
    }
}

impl<E: Embodiment> Arm for TaskEnv<E> {
    type Obs = TaskObs;

    fn tcp_to_base(&self) -> Pose {
        self.emb.tcp_to_base()
    }

    fn limits(&self) -> CommandLimits {
        self.emb.limits()
    }

    fn control_rate_hz(&self) -> f64 {
        self.emb.control_rate_hz()
    }

    fn step(&mut self, command: &Vec6, gripper_target: f64) -> space_core::Result<ArmTick> {
        let before = self.emb.tcp_to_base();
        let tick = self.emb.step(command, gripper_target)?;
        self.prev_tcp = before;
        self.ticks += 1;
        if self.success_tick.is_none() && self.task.success(&self.layout, self.emb.scene()) {
            self.success_tick = Some(self.ticks);
        }
        Ok(tick)
    }

    fn observe(&mut self) -> space_core::Result<TaskObs> {
        Ok(self.obs())
    }
}

/// A task on the FR3.
pub type Fr3TaskEnv = TaskEnv<Fr3Arm>;
/// A task on the UR5.
pub type Ur5TaskEnv = TaskEnv<Ur5Arm>;

impl TaskEnv<Fr3Arm> {
    /// `task` on the FR3 for `spec` (always the rapier plant).
    pub fn fr3(task: Task, spec: &ArmSpec) -> Result<Self> {
        let arm = robots::fr3_in(spec, task.scene())?;
        Self::new(arm, task)
    }
}

impl TaskEnv<Ur5Arm> {
    /// `task` on the UR5 for `spec` (always the rapier plant).
    pub fn ur5(task: Task, spec: &ArmSpec) -> Result<Self> {
        let arm = robots::ur5_in(spec, task.scene())?;
        Self::new(arm, task)
    }
}

impl TaskEnv<super::hand::HandHeld> {
    /// `task` with a hand-held gripper (see [`super::hand`]).
    pub fn hand(task: Task, params: super::hand::HandParams) -> Result<Self> {
        let hand = super::hand::HandHeld::new(task.scene(), params)?;
        Self::new(hand, task)
    }
}
