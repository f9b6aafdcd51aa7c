//! Hardware units: what makes one physical arm differ from another of the
//! same model. Applied to the *true plant* only; the controllers' nominal
//! model always stays as published.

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
    /// Actuator torque gain per joint: the torque delivered is
    /// `gain × commanded` (motor constant and gear wear). Default 1.
    pub torque_gain: Vec<f64>,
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
}

impl Default for HardwareUnit {
    fn default() -> Self {
        Self {
            name: "nominal".into(),
            coulomb_friction: Vec::new(),
            viscous_friction: Vec::new(),
            torque_gain: Vec::new(),
            mass_scale: Vec::new(),
            sensor_noise_pos: 5e-5,
            sensor_noise_rot: 1e-4,
            latency: 0.0,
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

/// A per-joint value, with the default where the vector is shorter.
fn at(v: &[f64], i: usize, default: f64) -> f64 {
    v.get(i).copied().unwrap_or(default)
}

impl HardwareUnit {
    /// An ideal unit: no friction, unit gains and masses, no noise.
    pub fn ideal() -> Self {
        Self {
            name: "ideal".into(),
            sensor_noise_pos: 0.0,
            sensor_noise_rot: 0.0,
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
            torque_gain: vec![1.0; 7],
            mass_scale: vec![1.0; 7],
            ..Default::default()
        }
    }

    /// FR3 unit 2: a worn unit of the same model — 2.5× the joint friction
    /// on the shoulder and elbow, weaker actuators on joints 2 and 4 (torque
    /// sensor calibration, gear wear), heavier links (cabling), 2 ms
    /// latency.
    pub fn fr3_unit_2() -> Self {
        Self {
            name: "fr3-unit-2".into(),
            coulomb_friction: vec![0.5, 0.6, 0.45, 0.55, 0.3, 0.25, 0.2],
            viscous_friction: vec![0.08, 0.1, 0.08, 0.1, 0.05, 0.05, 0.05],
            torque_gain: vec![0.98, 0.93, 0.97, 0.94, 0.97, 0.98, 1.0],
            mass_scale: vec![1.03, 1.05, 1.03, 1.05, 1.03, 1.03, 1.03],
            latency: 0.002,
            ..Default::default()
        }
    }

    /// UR5 unit 1: CB3 joint friction as a position-controlled arm's servo
    /// sees it (harmonic drives; larger on the shoulder and elbow).
    pub fn ur5_unit_1() -> Self {
        Self {
            name: "ur5-unit-1".into(),
            coulomb_friction: vec![1.5, 1.5, 1.0, 0.4, 0.4, 0.4],
            viscous_friction: vec![0.3, 0.3, 0.2, 0.1, 0.1, 0.1],
            torque_gain: vec![1.0; 6],
            mass_scale: vec![1.0; 6],
            ..Default::default()
        }
    }

    /// A preset by name: `fr3-unit-1`, `fr3-unit-2`, `ur5-unit-1`, `ideal`
    /// (see [`UnitPreset`]).
    pub fn preset(name: &str) -> Result<Self> {
        name.parse::<UnitPreset>().map(UnitPreset::unit)
    }

    /// A random unit around `base` for many-unit fleets: each friction
    /// scaled by a log-normal factor (σ = `spread`), each torque gain and
    /// mass scale multiplied by `1 + N(0, spread/4)`, clamped to [0.7, 1.3].
    /// Deterministic for the `rng` state.
    pub fn sample<R: Rng + ?Sized>(base: &Self, name: String, spread: f64, rng: &mut R) -> Self {
        let n = Normal::new(0.0, spread.max(0.0)).unwrap_or(Normal::new(0.0, 0.0).unwrap());
        let n4 = Normal::new(0.0, spread.max(0.0) / 4.0).unwrap_or(Normal::new(0.0, 0.0).unwrap());
        let dof = base
            .coulomb_friction
            .len()
            .max(base.torque_gain.len())
            .max(base.mass_scale.len());
        let mut unit = base.clone();
        unit.name = name;
        unit.coulomb_friction = (0..dof)
            .map(|i| at(&base.coulomb_friction, i, 0.0) * n.sample(rng).exp())
            .collect();
        unit.viscous_friction = (0..dof)
            .map(|i| at(&base.viscous_friction, i, 0.0) * n.sample(rng).exp())
            .collect();
        unit.torque_gain = (0..dof)
            .map(|i| (at(&base.torque_gain, i, 1.0) * (1.0 + n4.sample(rng))).clamp(0.7, 1.3))
            .collect();
        unit.mass_scale = (0..dof)
            .map(|i| (at(&base.mass_scale, i, 1.0) * (1.0 + n4.sample(rng))).clamp(0.7, 1.3))
            .collect();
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
            ("torque_gain", &self.torque_gain, false),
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
                    && if lo_ok {
                        (0.0..=100.0).contains(&x)
                    } else {
                        x > 0.0 && x <= 3.0
                    };
                if !ok {
                    return Err(bad(field, format!("value {x} out of range")));
                }
            }
        }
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

    /// Torque gain of joint `i`.
    pub fn gain(&self, i: usize) -> f64 {
        at(&self.torque_gain, i, 1.0)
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
