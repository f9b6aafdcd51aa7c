//! Hardware units: what makes one physical arm differ from another of the
//! same model, and one run from the next on the same arm. Applied to the
//! *true plant* and the arm's sensing only; the controllers' nominal model
//! always stays as published, and gravity compensation always uses it (as
//! on a real FR3, whose joint torque sensors make it serve the torque it is
//! asked for: nothing scales the served torque).
//!
//! **Unit to unit** ([`HardwareUnit`]): joint Coulomb and viscous friction
//! (rapier's joint friction holds a joint at rest up to the same torque, so
//! stiction equals the Coulomb level), link masses (cabling; the last body
//! carries the gripper), the tolerance of the joint controller's feedback
//! gains, joint-offset calibration error (a few mrad), sensor noise and
//! latency. A fleet, and unit 2, are draws from one distribution
//! ([`HardwareUnit::sample`]).
//!
//! **Run to run** ([`RunVariation`]): per rollout seed, the policy tick's
//! period jitters, joint friction varies (temperature, lubrication), and the
//! joint-space move to the start pose ends in a slightly different posture
//! (a redundant arm's null space), and the objects' surface friction varies
//! (contact perturbation), besides the sensor noise.

use rand::Rng;
use rand_distr::{Distribution, Normal};
use serde::{Deserialize, Serialize};

use crate::robots::RobotKind;
use crate::{Error, Result};

/// One hardware unit of an arm model (docs/method.md: wear, friction, cable
/// tension, calibration). Per-joint vectors have one entry per arm joint;
/// per-body vectors one entry per moving arm body (body `i + 1` is moved by
/// joint `i`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct HardwareUnit {
    /// Unit name, e.g. `"fr3-unit-1"`.
    pub name: String,
    /// Coulomb (dry) joint friction, N·m per joint (the largest torque
    /// friction can resist). Default: none.
    pub coulomb_friction: Vec<f64>,
    /// Viscous joint friction, N·m·s/rad per joint. Default: none.
    pub viscous_friction: Vec<f64>,
    /// Tolerance of the joint controller's feedback gains, per joint
    /// (dimensionless, 1 = nominal): the controller's torque minus its
    /// nominal gravity compensation is scaled by it; gravity compensation
    /// is served as computed. Default 1. (Serialised before as
    /// `torque_gain`, which is read as this.)
    #[serde(alias = "torque_gain")]
    pub feedback_gain: Vec<f64>,
    /// Scale of each moving body's mass and inertia (dimensionless, 1 =
    /// as published). Default 1.
    pub mass_scale: Vec<f64>,
    /// Standard deviation of the TCP position reading noise, m. Default 5e-5
    /// (docs/conventions.md: at most 0.1 mm).
    pub sensor_noise_pos: f64,
    /// Standard deviation of the TCP orientation reading noise, rad.
    /// Default 1e-4.
    pub sensor_noise_rot: f64,
    /// Sensor latency, s: the controller sees the state this long ago.
    /// Rounded to physics steps. Default 0.
    pub latency: f64,
    /// Joint-offset calibration error per joint, rad: the encoders read
    /// `q_true + offset`, so the arm believes its TCP is where the nominal
    /// model puts it at the read angles. Default none.
    pub joint_offset: Vec<f64>,
    /// How runs on this unit differ from each other. Default
    /// [`RunVariation::default`] (the ideal unit has none).
    pub run_to_run: RunVariation,
}

/// How two runs on one arm differ (drawn per rollout seed, see the module
/// docs). All zero: runs differ only by the sensor noise.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct RunVariation {
    /// Standard deviation of each policy tick's end instant, s (rounded to
    /// physics steps; a tick never lasts less than half the nominal
    /// period). Default 0.002 (a policy loop on a workstation at 15 Hz).
    pub tick_jitter: f64,
    /// Standard deviation of the log of a per-run factor on every joint's
    /// friction (dimensionless; temperature and lubrication). Default 0.2,
    /// the one run-to-run value calibrated on a replay: it puts the FR3
    /// unit-1 → unit-1 command replay of 72 task demos at the paper's
    /// 6.3 mm (6.0 mm pooled; space-sim README, "Physics calibration").
    pub friction_log_sd: f64,
    /// Standard deviation of the per-joint perturbation of the start of the
    /// joint-space move to the start pose, rad: on a redundant arm the move
    /// ends in a slightly different posture. Default 0.05.
    pub start_posture_sd: f64,
    /// Standard deviation of the log of a per-run factor on the free
    /// objects' surface friction (contact perturbation: surface state,
    /// dust). Default 0.1.
    pub contact_friction_log_sd: f64,
}

impl Default for RunVariation {
    fn default() -> Self {
        Self {
            tick_jitter: 0.002,
            friction_log_sd: 0.2,
            start_posture_sd: 0.05,
            contact_friction_log_sd: 0.1,
        }
    }
}

impl RunVariation {
    /// No run-to-run variation.
    pub const NONE: RunVariation = RunVariation {
        tick_jitter: 0.0,
        friction_log_sd: 0.0,
        start_posture_sd: 0.0,
        contact_friction_log_sd: 0.0,
    };

    fn check(&self) -> std::result::Result<(), String> {
        for (name, x, max) in [
            ("tick_jitter", self.tick_jitter, 0.02),
            ("friction_log_sd", self.friction_log_sd, 1.0),
            ("start_posture_sd", self.start_posture_sd, 0.3),
            ("contact_friction_log_sd", self.contact_friction_log_sd, 1.0),
        ] {
            if !(x.is_finite() && (0.0..=max).contains(&x)) {
                return Err(format!("run_to_run.{name} = {x} must be in [0, {max}]"));
            }
        }
        Ok(())
    }
}

impl Default for HardwareUnit {
    fn default() -> Self {
        Self {
            name: "nominal".into(),
            coulomb_friction: Vec::new(),
            viscous_friction: Vec::new(),
            feedback_gain: Vec::new(),
            mass_scale: Vec::new(),
            sensor_noise_pos: 5e-5,
            sensor_noise_rot: 1e-4,
            latency: 0.0,
            joint_offset: Vec::new(),
            run_to_run: RunVariation::default(),
        }
    }
}

/// The named hardware-unit presets, each of one robot model (or, `ideal`,
/// of any).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum UnitPreset {
    /// [`HardwareUnit::fr3_unit_1`].
    #[serde(rename = "fr3-unit-1")]
    Fr3Unit1,
    /// [`HardwareUnit::fr3_unit_2`].
    #[serde(rename = "fr3-unit-2")]
    Fr3Unit2,
    /// [`HardwareUnit::ur5_unit_1`].
    #[serde(rename = "ur5-unit-1")]
    Ur5Unit1,
    /// [`HardwareUnit::ideal`], for either model.
    #[serde(rename = "ideal")]
    Ideal,
}

impl UnitPreset {
    /// Every preset, in [`UnitPreset::NAMES`] order.
    pub const ALL: [UnitPreset; 4] = [Self::Fr3Unit1, Self::Fr3Unit2, Self::Ur5Unit1, Self::Ideal];

    /// The presets' names (the units' [`HardwareUnit::name`], as serialised
    /// and on the command line).
    pub const NAMES: &'static [&'static str] = &["fr3-unit-1", "fr3-unit-2", "ur5-unit-1", "ideal"];

    /// The preset's name, e.g. `"fr3-unit-2"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The robot model the unit belongs to; `None` for `ideal` (any model).
    pub fn robot(self) -> Option<RobotKind> {
        match self {
            Self::Fr3Unit1 | Self::Fr3Unit2 => Some(RobotKind::Fr3),
            Self::Ur5Unit1 => Some(RobotKind::Ur5),
            Self::Ideal => None,
        }
    }

    /// Whether the unit can be fitted to `robot`.
    pub fn fits(self, robot: RobotKind) -> bool {
        self.robot().is_none_or(|r| r == robot)
    }

    /// The unit.
    pub fn unit(self) -> HardwareUnit {
        match self {
            Self::Fr3Unit1 => HardwareUnit::fr3_unit_1(),
            Self::Fr3Unit2 => HardwareUnit::fr3_unit_2(),
            Self::Ur5Unit1 => HardwareUnit::ur5_unit_1(),
            Self::Ideal => HardwareUnit::ideal(),
        }
    }
}

impl std::fmt::Display for UnitPreset {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for UnitPreset {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::ALL
            .into_iter()
            .find(|u| u.name() == s)
            .ok_or_else(|| Error::UnknownPreset {
                kind: "hardware unit",
                name: s.to_string(),
                known: "fr3-unit-1, fr3-unit-2, ur5-unit-1, ideal",
            })
    }
}

/// The documented unit-to-unit spread ([`HardwareUnit::sample`]): unit 2
/// and the default fleet are drawn with it. Calibrated on the paper's FR3
/// unit-1 → unit-2 command replay (32.6 mm; 32.3 mm simulated, 72 task
/// demos pooled, space-sim README "Physics calibration"): friction σ_log
/// 0.7, feedback gains ±11.7 % and link masses ±2.3 % at 1σ, joint offsets
/// 7 mrad at 1σ, up to 7 ms latency.
pub const FLEET_SPREAD: f64 = 0.7;

/// The seed unit 2 is drawn with (fixed before any measurement).
pub const UNIT_2_SEED: u64 = 2;

/// A per-joint value, with the default where the vector is shorter.
fn at(v: &[f64], i: usize, default: f64) -> f64 {
    v.get(i).copied().unwrap_or(default)
}

impl HardwareUnit {
    /// An ideal unit: no friction, unit gains and masses, no noise, no
    /// run-to-run variation.
    pub fn ideal() -> Self {
        Self {
            name: "ideal".into(),
            sensor_noise_pos: 0.0,
            sensor_noise_rot: 0.0,
            run_to_run: RunVariation::NONE,
            ..Default::default()
        }
    }

    /// FR3 unit 1: the recording unit of the paper's cross-hardware rows.
    /// The residual joint friction a torque-sensing FR3 shows to an
    /// impedance controller: franka_description's `friction 0.2` N·m on
    /// every joint, viscous 0.02 N·m·s/rad.
    pub fn fr3_unit_1() -> Self {
        Self {
            name: "fr3-unit-1".into(),
            coulomb_friction: vec![0.2; 7],
            viscous_friction: vec![0.02; 7],
            feedback_gain: vec![1.0; 7],
            mass_scale: vec![1.0; 7],
            ..Default::default()
        }
    }

    /// FR3 unit 2: another unit of the same model, drawn from the
    /// unit-to-unit distribution around unit 1 ([`HardwareUnit::sample`]
    /// with [`FLEET_SPREAD`], seed [`UNIT_2_SEED`]).
    pub fn fr3_unit_2() -> Self {
        let mut rng = <rand_chacha::ChaCha8Rng as rand::SeedableRng>::seed_from_u64(UNIT_2_SEED);
        Self::sample(
            &Self::fr3_unit_1(),
            "fr3-unit-2".into(),
            FLEET_SPREAD,
            &mut rng,
        )
    }

    /// UR5 unit 1: CB3 joint friction as a position-controlled arm's servo
    /// sees it (harmonic drives; larger on the shoulder and elbow).
    pub fn ur5_unit_1() -> Self {
        Self {
            name: "ur5-unit-1".into(),
            coulomb_friction: vec![1.5, 1.5, 1.0, 0.4, 0.4, 0.4],
            viscous_friction: vec![0.3, 0.3, 0.2, 0.1, 0.1, 0.1],
            feedback_gain: vec![1.0; 6],
            mass_scale: vec![1.0; 6],
            ..Default::default()
        }
    }

    /// A preset by name: `fr3-unit-1`, `fr3-unit-2`, `ur5-unit-1`, `ideal`
    /// (see [`UnitPreset`]).
    pub fn preset(name: &str) -> Result<Self> {
        name.parse::<UnitPreset>().map(UnitPreset::unit)
    }

    /// A random unit of the same model as `base` (the unit-to-unit
    /// distribution; `spread` scales it, [`FLEET_SPREAD`] is the
    /// documented one): each joint's friction scaled by a log-normal factor
    /// (σ = `spread`); each feedback gain multiplied by `1 + N(0, spread/6)`
    /// and each link mass scale by `1 + N(0, spread/30)` (cabling and tools
    /// add grams, not kilograms), both clamped to [0.7, 1.3]; a joint offset
    /// `N(0, spread/100)` rad per joint; a
    /// latency uniform in [0, spread/100] s added to the base's. Deterministic
    /// for the `rng` state.
    pub fn sample<R: Rng + ?Sized>(base: &Self, name: String, spread: f64, rng: &mut R) -> Self {
        let normal =
            |sd: f64| Normal::new(0.0, sd.max(0.0)).unwrap_or(Normal::new(0.0, 0.0).unwrap());
        let spread = if spread.is_finite() {
            spread.max(0.0)
        } else {
            0.0
        };
        let (n, n6, n30, off) = (
            normal(spread),
            normal(spread / 6.0),
            normal(spread / 30.0),
            normal(spread / 100.0),
        );
        let dof = base
            .coulomb_friction
            .len()
            .max(base.feedback_gain.len())
            .max(base.mass_scale.len());
        let mut unit = base.clone();
        unit.name = name;
        unit.coulomb_friction = (0..dof)
            .map(|i| at(&base.coulomb_friction, i, 0.0) * n.sample(rng).exp())
            .collect();
        unit.viscous_friction = (0..dof)
            .map(|i| at(&base.viscous_friction, i, 0.0) * n.sample(rng).exp())
            .collect();
        unit.feedback_gain = (0..dof)
            .map(|i| (at(&base.feedback_gain, i, 1.0) * (1.0 + n6.sample(rng))).clamp(0.7, 1.3))
            .collect();
        unit.mass_scale = (0..dof)
            .map(|i| (at(&base.mass_scale, i, 1.0) * (1.0 + n30.sample(rng))).clamp(0.7, 1.3))
            .collect();
        unit.joint_offset = (0..dof)
            .map(|i| at(&base.joint_offset, i, 0.0) + off.sample(rng))
            .collect();
        unit.latency = (base.latency + rng.random_range(0.0..=spread / 100.0)).min(0.5);
        unit
    }

    /// Validate against an arm with `dof` joints: vectors empty or of length
    /// `dof`, values finite, frictions ≥ 0, gains and scales in (0, 3].
    pub fn check(&self, dof: usize) -> Result<()> {
        let bad = |field: &'static str, reason: String| Error::InvalidUnit {
            unit: self.name.clone(),
            field,
            reason,
        };
        for (field, v, lo_ok) in [
            ("coulomb_friction", &self.coulomb_friction, true),
            ("viscous_friction", &self.viscous_friction, true),
            ("feedback_gain", &self.feedback_gain, false),
            ("joint_offset", &self.joint_offset, true),
            ("mass_scale", &self.mass_scale, false),
        ] {
            if !v.is_empty() && v.len() != dof {
                return Err(bad(
                    field,
                    format!("has {} entries, the arm has {dof} joints", v.len()),
                ));
            }
            for &x in v.iter() {
                let ok = x.is_finite()
                    && if field == "joint_offset" {
                        x.abs() <= 0.1
                    } else if lo_ok {
                        (0.0..=100.0).contains(&x)
                    } else {
                        x > 0.0 && x <= 3.0
                    };
                if !ok {
                    return Err(bad(field, format!("value {x} out of range")));
                }
            }
        }
        self.run_to_run
            .check()
            .map_err(|reason| bad("run_to_run", reason))?;
        for (field, x, max) in [
            ("sensor_noise_pos", self.sensor_noise_pos, 0.01),
            ("sensor_noise_rot", self.sensor_noise_rot, 0.1),
            ("latency", self.latency, 0.5),
        ] {
            if !(x.is_finite() && (0.0..=max).contains(&x)) {
                return Err(bad(field, format!("{x} must be in [0, {max}]")));
            }
        }
        Ok(())
    }

    /// Coulomb friction of joint `i`, N·m.
    pub fn coulomb(&self, i: usize) -> f64 {
        at(&self.coulomb_friction, i, 0.0)
    }

    /// Viscous friction of joint `i`, N·m·s/rad.
    pub fn viscous(&self, i: usize) -> f64 {
        at(&self.viscous_friction, i, 0.0)
    }

    /// Feedback-gain tolerance of joint `i`.
    pub fn gain(&self, i: usize) -> f64 {
        at(&self.feedback_gain, i, 1.0)
    }

    /// Joint-offset calibration error of joint `i`, rad.
    pub fn offset(&self, i: usize) -> f64 {
        at(&self.joint_offset, i, 0.0)
    }

    /// Mass scale of moving body `i + 1` (moved by joint `i`).
    pub fn mass(&self, i: usize) -> f64 {
        at(&self.mass_scale, i, 1.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn presets_are_valid_and_differ() {
        for name in ["fr3-unit-1", "fr3-unit-2", "ideal"] {
            HardwareUnit::preset(name).unwrap().check(7).unwrap();
        }
        HardwareUnit::ur5_unit_1().check(6).unwrap();
        assert!(HardwareUnit::fr3_unit_1().check(6).is_err());
        assert_ne!(HardwareUnit::fr3_unit_1(), HardwareUnit::fr3_unit_2());
        let e = HardwareUnit::preset("fr3-unit-9").unwrap_err().to_string();
        assert!(e.contains("fr3-unit-1"), "{e}");
    }

    #[test]
    fn preset_names_round_trip_and_know_their_robot() {
        assert_eq!(UnitPreset::ALL.len(), UnitPreset::NAMES.len());
        for (u, name) in UnitPreset::ALL.into_iter().zip(UnitPreset::NAMES) {
            assert_eq!(u.to_string(), *name);
            assert_eq!(name.parse::<UnitPreset>().unwrap(), u);
            assert_eq!(serde_json::to_value(u).unwrap(), *name);
            // The preset's name is the unit's name.
            assert_eq!(u.unit().name, *name);
            assert_eq!(HardwareUnit::preset(name).unwrap(), u.unit());
            let dof = |r: RobotKind| match r {
                RobotKind::Fr3 => 7,
                RobotKind::Ur5 => 6,
            };
            for r in RobotKind::ALL {
                assert_eq!(u.fits(r), u.unit().check(dof(r)).is_ok(), "{u} on {r}");
            }
        }
        assert_eq!(UnitPreset::Fr3Unit2.robot(), Some(RobotKind::Fr3));
        assert_eq!(UnitPreset::Ur5Unit1.robot(), Some(RobotKind::Ur5));
        assert!(UnitPreset::Ideal.fits(RobotKind::Ur5) && UnitPreset::Ideal.fits(RobotKind::Fr3));
        assert!(!UnitPreset::Ur5Unit1.fits(RobotKind::Fr3));
    }

    #[test]
    fn sampling_is_seeded_and_valid() {
        let base = HardwareUnit::fr3_unit_1();
        let mut a = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let mut b = rand_chacha::ChaCha8Rng::seed_from_u64(1);
        let ua = HardwareUnit::sample(&base, "u".into(), 0.3, &mut a);
        let ub = HardwareUnit::sample(&base, "u".into(), 0.3, &mut b);
        assert_eq!(ua, ub);
        ua.check(7).unwrap();
        assert_ne!(ua.coulomb_friction, base.coulomb_friction);
    }
}
