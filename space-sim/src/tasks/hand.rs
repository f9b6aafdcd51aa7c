//! A hand-held gripper source (UMI-like): demonstrations with no robot.
//!
//! [`HandHeld`] is a free-floating parallel gripper in the task's scene (the
//! FR3 hand's geometry, fingers and grasping, see
//! [`crate::rapier`]) that a person carries: its pose is a kinematic
//! body, so no arm dynamics, no controller and no commands shape the motion.
//! The scripted expert drives it as it drives a robot; each tick the hand
//! moves by the expert's intended delta (the ideal pose trajectory),
//! spread over the tick at the physics rate, with
//!
//! - a per-episode speed factor (a person moves faster or slower than
//!   intended, uniform in `1 ± speed_spread`),
//! - hand tremor: an Ornstein–Uhlenbeck offset on the physical pose
//!   (`tremor_pos` m, `tremor_rot` rad, correlation time `tremor_time` s),
//! - tracking noise on the recorded pose (SLAM-like, white, `tracking_pos`
//!   m, `tracking_rot` rad) and on the measured finger opening
//!   (`width_noise` m).
//!
//! Episodes from it are recorded with [`SourceKind::HandHeld`], robot
//! `"hand_held_gripper"`, and no commands: only poses, gripper targets and
//! widths, and task observations. Grasped objects hang from the hand by the
//! same fixed joint as on the robots, so they swing and collide as they
//! would in a hand.

use std::collections::BTreeMap;

use nalgebra::{Isometry3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};
use rapier3d::dynamics::{RigidBodyBuilder, RigidBodyHandle};
use rapier3d::math::Vector as RVector;
use rapier3d::pipeline::PhysicsPipeline;
use serde::{Deserialize, Serialize};
use space_core::dataset::{ControllerInfo, SourceKind};
use space_core::{Arm, ArmTick, CartesianDelta, CommandLimits, Pose, Vec6};

use super::env::{Embodiment, EmbodimentInfo, Scene};
use crate::model::RobotModel;
use crate::rapier::config::RapierPlantConfig;
use crate::rapier::convert::{body_shapes, rpose, rvec};
use crate::rapier::gripper::{
    build_gripper, place_fingers, step_gripper, FingerCollider, Gripper, HandScene,
};
use crate::rapier::world::{
    add_boxes, add_table, hand_groups, integration_parameters, Boxes, World,
};
use crate::{Error, Result};

/// The hand-held source's motion and noise (see the module docs).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HandParams {
    /// Recording rate, Hz. Default 15, range (0, 100] Hz
    /// ([`space_core::range::CONTROL_RATE_HZ`]).
    pub control_rate_hz: f64,
    /// Per-episode speed spread: the hand moves `s ×` the intended delta,
    /// `s` uniform in `[1 − spread, 1 + spread]`. Default 0.15.
    pub speed_spread: f64,
    /// Tremor standard deviation (position), m. Default 0.0015.
    pub tremor_pos: f64,
    /// Tremor standard deviation (orientation), rad. Default 0.01.
    pub tremor_rot: f64,
    /// Tremor correlation time, s. Default 0.25.
    pub tremor_time: f64,
    /// Tracking noise on the recorded position, m. Default 0.001.
    pub tracking_pos: f64,
    /// Tracking noise on the recorded orientation, rad. Default 0.005.
    pub tracking_rot: f64,
    /// Noise on the measured finger opening, m. Default 0.0005.
    pub width_noise: f64,
    /// How far from the episode's start pose ([`Layout::start`](super::Layout::start))
    /// the person puts the gripper (each position axis, uniform ±), m.
    /// Default 0.005.
    pub start_jitter: f64,
}

impl Default for HandParams {
    fn default() -> Self {
        Self {
            control_rate_hz: space_core::range::DEFAULT_CONTROL_RATE_HZ,
            speed_spread: 0.15,
            tremor_pos: 0.0015,
            tremor_rot: 0.01,
            tremor_time: 0.25,
            tracking_pos: 0.001,
            tracking_rot: 0.005,
            width_noise: 0.0005,
            start_jitter: 0.005,
        }
    }
}

impl HandParams {
    fn check(&self) -> Result<()> {
        space_core::range::CONTROL_RATE_HZ.check("control_rate_hz", self.control_rate_hz)?;
        let ok = (0.0..0.9).contains(&self.speed_spread)
            && self.tremor_time.is_finite()
            && self.tremor_time > 0.0
            && [
                self.tremor_pos,
                self.tremor_rot,
                self.tracking_pos,
                self.tracking_rot,
                self.width_noise,
                self.start_jitter,
            ]
            .iter()
            .all(|v| v.is_finite() && (0.0..=0.1).contains(v));
        if ok {
            Ok(())
        } else {
            Err(Error::InvalidParameter {
                name: "hand",
                value: format!("{self:?}"),
                reason: "rate in (0, 500] Hz, speed spread in [0, 0.9), tremor time > 0, \
                         noises in [0, 0.1]"
                    .into(),
            })
        }
    }
}

/// What the hand-held gripper observes at a tick.
#[derive(Clone, Copy, Debug, PartialEq)]
#[must_use]
pub struct HandObs {
    /// Tracked TCP pose (with tracking noise), base frame.
    pub tcp_to_base: Pose,
    /// Measured finger opening, m.
    pub gripper_width: f64,
}

/// A hand-held gripper in a task scene (see the module docs).
pub struct HandHeld {
    params: HandParams,
    scene: RapierPlantConfig,
    integration: rapier3d::dynamics::IntegrationParameters,
    gravity: RVector,
    pipeline: PhysicsPipeline,
    world: World,
    pristine: World,
    hand: RigidBodyHandle,
    boxes: Boxes,
    gripper: Gripper,
    rng: ChaCha8Rng,
    unit: Normal<f64>,
    home: Pose,
    /// The intended (ideal) pose; the physical pose is it ⊕ the tremor.
    ideal: Pose,
    tremor: Vec6,
    measured: Pose,
    measured_width: f64,
    speed: f64,
    gripper_target: f64,
    steps: u64,
    ticks: u64,
}

impl std::fmt::Debug for HandHeld {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("HandHeld")
            .field("params", &self.params)
            .field("ideal", &self.ideal)
            .field("ticks", &self.ticks)
            .finish_non_exhaustive()
    }
}

/// Attaches the shapes of `model`'s hand and fingers (the gripper links on
/// the TCP's body) to the kinematic body `hand`, in the TCP frame
/// (`reframe`: the TCP frame from the model's body frame); returns the
/// finger shapes for the gripper.
fn attach_hand_shapes(
    world: &mut World,
    hand: RigidBodyHandle,
    model: &RobotModel,
    reframe: &Isometry3<f64>,
    friction: f64,
) -> Vec<FingerCollider> {
    let body = model.tcp.body;
    let (shapes, _meshes) = body_shapes(model);
    let mut fingers = Vec::new();
    for s in shapes.into_iter().filter(|s| s.gripper && s.body == body) {
        let collider =
            world.attach_arm_shape(hand, s.shape, &(reframe * s.pose), friction, hand_groups());
        if let Some((joint, post)) = s.finger {
            fingers.push(FingerCollider {
                body,
                collider,
                joint,
                post,
            });
        }
    }
    fingers
}

impl HandHeld {
    /// A hand-held gripper (the FR3 hand's geometry) in `scene` (table,
    /// fixtures, objects, gripper settings, physics step), starting at the
    /// shared nominal start pose ([`super::start::nominal_start`]).
    pub fn new(scene: RapierPlantConfig, params: HandParams) -> Result<Self> {
        params.check()?;
        let probe_rate = 0.5 / scene.dt;
        if params.control_rate_hz > probe_rate {
            return Err(Error::InvalidParameter {
                name: "control_rate_hz",
                value: params.control_rate_hz.to_string(),
                reason: format!("must be at most {probe_rate} Hz for the physics step"),
            });
        }
        scene.check(7)?;
        let model = RobotModel::fr3()?;
        let home = super::start::nominal_start();
        let mut world = World::new();
        if let Some(t) = &scene.table {
            add_table(&mut world, t);
        }
        let boxes = add_boxes(&mut world, &scene);
        let hand = world.bodies.insert(
            RigidBodyBuilder::kinematic_position_based()
                .pose(rpose(&home.to_isometry()))
                .can_sleep(false),
        );
        let reframe = model.tcp.offset.inverse();
        let fingers = attach_hand_shapes(&mut world, hand, &model, &reframe, scene.arm_friction);
        let gripper = build_gripper(&model, &scene.gripper, &fingers, &world, &reframe)?
            .ok_or_else(|| Error::InvalidParameter {
                name: "hand",
                value: model.name.clone(),
                reason: "the FR3 model has no usable gripper".into(),
            })?;
        place_fingers(&gripper, gripper.max_width(), &mut world.colliders);
        let integration = integration_parameters(&scene);
        let mut h = Self {
            params,
            gravity: rvec(&scene.gravity),
            scene,
            integration,
            pipeline: PhysicsPipeline::new(),
            pristine: world.clone(),
            world,
            hand,
            boxes,
            gripper,
            rng: ChaCha8Rng::seed_from_u64(0),
            unit: Normal::new(0.0, 1.0).map_err(|e| Error::InvalidParameter {
                name: "noise",
                value: "1".into(),
                reason: e.to_string(),
            })?,
            home,
            ideal: home,
            tremor: Vec6::zeros(),
            measured: home,
            measured_width: 0.0,
            speed: 1.0,
            gripper_target: 0.0,
            steps: 0,
            ticks: 0,
        };
        h.reset_episode(0, &home)?;
        Ok(h)
    }

    /// The settings.
    pub fn params(&self) -> &HandParams {
        &self.params
    }

    /// The true (physical) TCP pose, base frame.
    pub fn true_tcp(&self) -> Pose {
        self.physical()
    }

    /// This episode's speed factor.
    pub fn speed(&self) -> f64 {
        self.speed
    }

    fn physical(&self) -> Pose {
        self.ideal.apply_delta(&CartesianDelta::new(
            Vector3::new(self.tremor[0], self.tremor[1], self.tremor[2]),
            Vector3::new(self.tremor[3], self.tremor[4], self.tremor[5]),
        ))
    }

    fn gauss(&mut self) -> f64 {
        self.unit.sample(&mut self.rng)
    }

    fn sample_measurement(&mut self) {
        let dp = Vector3::from_fn(|_, _| self.gauss() * self.params.tracking_pos);
        let dr = Vector3::from_fn(|_, _| self.gauss() * self.params.tracking_rot);
        self.measured = self.physical().apply_delta(&CartesianDelta::new(dp, dr));
        self.measured_width =
            (self.gripper.width() + self.gauss() * self.params.width_noise).max(0.0);
    }

    fn tick(&mut self, command: &Vec6, gripper_target: f64) -> Result<ArmTick> {
        let executed = CommandLimits::default().clamp(command);
        if gripper_target.is_finite() {
            self.gripper_target = gripper_target.clamp(0.0, 1.0);
        }
        self.gripper.set_target(self.gripper_target);
        let dt = self.scene.dt;
        let per_tick = 1.0 / (self.params.control_rate_hz * dt);
        let end = ((self.ticks + 1) as f64 * per_tick).round() as u64;
        let n = end.saturating_sub(self.steps).max(1);
        let start = self.ideal;
        let step = CartesianDelta::new(
            Vector3::new(executed[0], executed[1], executed[2]) * self.speed,
            Vector3::new(executed[3], executed[4], executed[5]) * self.speed,
        );
        let a = (-dt / self.params.tremor_time).exp();
        let b = (1.0 - a * a).sqrt();
        for k in 1..=n {
            let frac = k as f64 / n as f64;
            self.ideal = start.apply_delta(&CartesianDelta::new(step.lin * frac, step.ang * frac));
            for i in 0..6 {
                let s = if i < 3 {
                    self.params.tremor_pos
                } else {
                    self.params.tremor_rot
                };
                self.tremor[i] = a * self.tremor[i] + b * s * self.gauss();
            }
            let pose = self.physical();
            if let Some(rb) = self.world.bodies.get_mut(self.hand) {
                rb.set_next_kinematic_position(rpose(&pose.to_isometry()));
            }
            let scene = HandScene {
                hand: self.hand,
                objects: &self.boxes.objects,
                specs: &self.scene.objects,
            };
            step_gripper(&mut self.gripper, &mut self.world, &scene, dt);
            self.world
                .step(&mut self.pipeline, self.gravity, &self.integration);
            self.steps += 1;
            for (i, h) in self.boxes.objects.iter().enumerate() {
                let ok = self
                    .world
                    .bodies
                    .get(*h)
                    .is_some_and(|rb| rb.position().is_finite() && rb.linvel().is_finite());
                if !ok {
                    return Err(Error::Diverged {
                        time: self.steps as f64 * dt,
                        reason: format!("object {i} state non-finite"),
                    });
                }
            }
        }
        self.ticks += 1;
        self.sample_measurement();
        Ok(ArmTick {
            executed,
            tcp_to_base: self.measured,
            gripper_width: self.measured_width,
            timestamp_ns: (self.steps as f64 * dt * 1e9).round() as u64,
        })
    }
}

impl Scene for HandHeld {
    fn object_pose(&self, i: usize) -> Option<Pose> {
        self.boxes.object_pose(&self.world, i)
    }
    fn object_velocity(&self, i: usize) -> Option<Vector3<f64>> {
        self.boxes.object_velocity(&self.world, i)
    }
    fn num_objects(&self) -> usize {
        self.boxes.objects.len()
    }
    fn fixture_pose(&self, i: usize) -> Option<Pose> {
        self.boxes.fixture_pose(&self.world, i)
    }
    fn grasped_object(&self) -> Option<usize> {
        self.gripper.grasped()
    }
    fn grasp_count(&self) -> u32 {
        self.gripper.grasps()
    }
    fn object_size(&self, i: usize) -> Option<Vector3<f64>> {
        self.scene.objects.get(i).map(|o| o.size)
    }
    fn num_fixtures(&self) -> usize {
        self.boxes.fixtures.len()
    }
    fn fixture_size(&self, i: usize) -> Option<Vector3<f64>> {
        self.scene.fixtures.get(i).map(|f| f.size)
    }
    fn table(&self) -> Option<&crate::rapier::TableConfig> {
        self.scene.table.as_ref()
    }
}

impl Arm for HandHeld {
    type Obs = HandObs;

    fn tcp_to_base(&self) -> Pose {
        self.measured
    }

    fn limits(&self) -> CommandLimits {
        CommandLimits::default()
    }

    fn control_rate_hz(&self) -> f64 {
        self.params.control_rate_hz
    }

    fn step(&mut self, command: &Vec6, gripper_target: f64) -> space_core::Result<ArmTick> {
        self.tick(command, gripper_target)
            .map_err(|e| space_core::Error::arm_fault("a control tick", e))
    }

    fn observe(&mut self) -> space_core::Result<HandObs> {
        Ok(HandObs {
            tcp_to_base: self.measured,
            gripper_width: self.measured_width,
        })
    }
}

impl Embodiment for HandHeld {
    fn scene(&self) -> &dyn Scene {
        self
    }

    fn set_layout(&mut self, objects: &[Pose], fixtures: &[Pose]) -> Result<()> {
        let b = &self.boxes;
        if objects.len() != b.objects.len() || fixtures.len() != b.fixtures.len() {
            return Err(Error::InvalidParameter {
                name: "layout",
                value: format!("{} objects, {} fixtures", objects.len(), fixtures.len()),
                reason: format!(
                    "the scene has {} objects and {} fixtures",
                    b.objects.len(),
                    b.fixtures.len()
                ),
            });
        }
        for (h, p) in b
            .objects
            .iter()
            .zip(objects)
            .chain(b.fixtures.iter().zip(fixtures))
        {
            if !p.is_finite() {
                return Err(Error::InvalidParameter {
                    name: "layout",
                    value: format!("{p:?}"),
                    reason: "poses must be finite".into(),
                });
            }
            self.pristine.set_pose(*h, p);
        }
        for (o, p) in self.scene.objects.iter_mut().zip(objects) {
            o.pose = *p;
        }
        Ok(())
    }

    fn reset_episode(&mut self, seed: u64, start: &Pose) -> Result<()> {
        self.world = self.pristine.clone();
        self.pipeline = PhysicsPipeline::new();
        self.gripper.reset_open();
        self.rng = ChaCha8Rng::seed_from_u64(seed ^ 0x4a4e_d0b5);
        let s = self.params.speed_spread;
        self.speed = if s > 0.0 {
            self.rng.random_range(1.0 - s..=1.0 + s)
        } else {
            1.0
        };
        let j = self.params.start_jitter;
        let jitter = if j > 0.0 {
            Vector3::from_fn(|_, _| self.rng.random_range(-j..=j))
        } else {
            Vector3::zeros()
        };
        self.home = *start;
        self.ideal = Pose::new(start.position + jitter, start.rotation);
        self.tremor = Vec6::zeros();
        let iso = rpose(&self.ideal.to_isometry());
        if let Some(rb) = self.world.bodies.get_mut(self.hand) {
            rb.set_position(iso, true);
            rb.set_next_kinematic_position(iso);
        }
        self.gripper_target = 0.0;
        self.steps = 0;
        self.ticks = 0;
        self.sample_measurement();
        Ok(())
    }

    fn joint_positions(&self, out: &mut Vec<f64>) {
        out.clear();
    }

    fn finger_width(&self) -> f64 {
        self.measured_width
    }

    fn info(&self) -> EmbodimentInfo {
        let mut extra = BTreeMap::new();
        extra.insert("speed_factor".into(), format!("{:.4}", self.speed));
        extra.insert(
            "hand_params".into(),
            serde_json::to_string(&self.params).unwrap_or_default(),
        );
        EmbodimentInfo {
            robot: "hand_held_gripper".into(),
            hardware_unit: "hand".into(),
            controller: ControllerInfo {
                name: "none".into(),
                ..Default::default()
            },
            source: SourceKind::HandHeld,
            joint_names: Vec::new(),
            extra,
        }
    }
}
