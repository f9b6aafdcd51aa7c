//! The joint-level plant an arm controller drives, and a simple ideal plant.
//!
//! [`JointPlant`] is what a controller sees of the physics: joint positions
//! and velocities in, joint torques out, one call per physics step (1 kHz by
//! default). The true plant is [`crate::rapier::RapierPlant`] (rapier
//! multibody with the hardware unit's friction, actuator gains and mass
//! errors, payloads and a scene); [`NominalPlant`] integrates the nominal
//! model itself — exact, frictionless, contact-free — for tests and as a
//! reference.

use nalgebra::{SVector, Vector3};
use serde::{Deserialize, Serialize};

use crate::model::NominalModel;
use crate::{Error, HardwareUnit, Result};

/// Reflected rotor inertia per FR3 joint, kg·m² (MuJoCo Menagerie's
/// `armature`): part of the true plant, not of the controllers' rigid-body
/// nominal model.
pub const FR3_ARMATURE: [f64; 7] = [0.195, 0.195, 0.195, 0.195, 0.074, 0.074, 0.074];
/// Reflected rotor inertia per UR5 joint, kg·m² (Menagerie's UR5e value).
pub const UR5_ARMATURE: [f64; 6] = [0.1; 6];

/// A payload rigidly held at the TCP (a grasped object), loading the arm
/// through the physics. Never part of the controllers' nominal model.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Payload {
    /// Mass, kg.
    pub mass: f64,
    /// Centre of mass in the TCP frame, m.
    pub com_in_tcp: Vector3<f64>,
    /// Principal moments of inertia about the COM, TCP axes, kg·m².
    pub inertia_diag: Vector3<f64>,
}

impl Payload {
    /// A solid box of `mass` kg and full edge lengths `size` (m), centred
    /// at the TCP.
    #[must_use]
    pub fn solid_box(mass: f64, size: Vector3<f64>) -> Self {
        let (x2, y2, z2) = (size.x * size.x, size.y * size.y, size.z * size.z);
        Self {
            mass,
            com_in_tcp: Vector3::zeros(),
            inertia_diag: Vector3::new(y2 + z2, x2 + z2, x2 + y2) * (mass / 12.0),
        }
    }

    /// Refuses a mass outside [0, 50) kg (or non-finite).
    pub(crate) fn check_mass(&self) -> Result<()> {
        if self.mass.is_finite() && self.mass >= 0.0 && self.mass < 50.0 {
            return Ok(());
        }
        Err(Error::InvalidParameter {
            name: "payload.mass",
            value: self.mass.to_string(),
            reason: "must be in [0, 50) kg".into(),
        })
    }
}

/// Joint-level physics driven by a torque controller (see the module docs).
pub trait JointPlant<const N: usize> {
    /// Physics step, s.
    fn dt(&self) -> f64;
    /// Simulated time since the last reset, s.
    fn time(&self) -> f64;
    /// Joint positions, rad (as the joint encoders read them).
    fn q(&self) -> SVector<f64, N>;
    /// Joint velocities, rad/s.
    fn qd(&self) -> SVector<f64, N>;
    /// Apply commanded joint torques `tau` (N·m) for one physics step. The
    /// plant applies its own friction and torque limits.
    /// A NaN or diverging state is an [`Error::Diverged`].
    fn step(&mut self, tau: &SVector<f64, N>) -> Result<()>;
    /// Put the arm at `q` (rad) at rest, time to 0, objects to their start.
    fn reset(&mut self, q: &SVector<f64, N>) -> Result<()>;
    /// Attach (`Some`) or remove (`None`) a payload at the TCP.
    fn set_payload(&mut self, payload: Option<Payload>) -> Result<()>;
    /// The gripper's absolute target in [0, 1] (0 open, 1 closed), held
    /// until changed. Plants without simulated fingers ignore it (the
    /// default).
    fn set_gripper_target(&mut self, _target: f64) {}
    /// The simulated finger opening, m, or `None` where the plant does not
    /// simulate fingers (the default).
    fn gripper_width(&self) -> Option<f64> {
        None
    }
    /// Whether the gripper holds an object (false where the plant does not
    /// simulate grasps, the default).
    fn holds_object(&self) -> bool {
        false
    }
    /// Fault injection: the held object slips out of the fingers (see
    /// [`crate::faults`]). Returns whether an object was held; the default
    /// holds none.
    fn slip_grasp(&mut self) -> bool {
        false
    }
    /// Scale every joint's friction (Coulomb and viscous) by `scale` (> 0)
    /// from now on, relative to the unit's: a run's friction variation
    /// ([`crate::unit::RunVariation`]). The default ignores it.
    fn set_friction_scale(&mut self, _scale: f64) {}
    /// Scale the free objects' surface friction by `scale` (> 0) from the
    /// next reset on: a run's contact perturbation. The default (no
    /// objects) ignores it.
    fn set_contact_friction_scale(&mut self, _scale: f64) {}
}

/// The joint state a plant integrates (what [`JointPlant`] reads out).
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) struct JointState<const N: usize> {
    /// Simulated time since the last reset, s.
    pub(crate) time: f64,
    /// Joint positions, rad.
    pub(crate) q: SVector<f64, N>,
    /// Joint velocities, rad/s.
    pub(crate) qd: SVector<f64, N>,
}

impl<const N: usize> JointState<N> {
    /// At rest at `q`, time 0.
    pub(crate) fn at_rest(q: SVector<f64, N>) -> Self {
        Self {
            time: 0.0,
            q,
            qd: SVector::zeros(),
        }
    }
}

/// Implements [`JointPlant`]'s read-outs `dt`, `time`, `q` and `qd` (inside
/// the `impl JointPlant<N>` block) from a plant's physics-step field path
/// and its [`JointState`] field: `joint_state_readouts!(dt: config.dt,
/// state: state)`.
macro_rules! joint_state_readouts {
    (dt: $($dt:ident).+, state: $state:ident) => {
        fn dt(&self) -> f64 {
            self.$($dt).+
        }
        fn time(&self) -> f64 {
            self.$state.time
        }
        fn q(&self) -> nalgebra::SVector<f64, N> {
            self.$state.q
        }
        fn qd(&self) -> nalgebra::SVector<f64, N> {
            self.$state.qd
        }
    };
}
pub(crate) use joint_state_readouts;

/// The nominal model integrated directly (semi-implicit Euler on
/// `M q̈ = gain·τ − C q̇ − g − friction`), with an optional payload added as
/// a point mass at the TCP. Deterministic and contact-free.
#[derive(Clone, Debug)]
pub struct NominalPlant<const N: usize> {
    model: NominalModel<N>,
    unit: HardwareUnit,
    dt: f64,
    state: JointState<N>,
    payload: Option<Payload>,
    armature: SVector<f64, N>,
    /// The run's friction factor ([`JointPlant::set_friction_scale`]).
    friction_scale: f64,
}

impl<const N: usize> NominalPlant<N> {
    /// A plant from a nominal model, a hardware unit (friction is applied;
    /// mass scale is not) and a physics step `dt` (s).
    pub fn new(model: NominalModel<N>, unit: HardwareUnit, dt: f64) -> Result<Self> {
        unit.check(N)?;
        if !(dt.is_finite() && dt > 0.0 && dt <= 0.01) {
            return Err(Error::InvalidParameter {
                name: "dt",
                value: dt.to_string(),
                reason: "the physics step must be in (0, 0.01] s".into(),
            });
        }
        Ok(Self {
            model,
            unit,
            dt,
            state: JointState::at_rest(SVector::zeros()),
            payload: None,
            armature: SVector::zeros(),
            friction_scale: 1.0,
        })
    }

    /// Set the per-joint reflected rotor inertia (kg·m², e.g.
    /// [`FR3_ARMATURE`]); default zero.
    pub fn with_armature(mut self, armature: &[f64]) -> Result<Self> {
        if armature.len() != N || !armature.iter().all(|a| a.is_finite() && *a >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "armature",
                value: format!("{armature:?}"),
                reason: format!("need {N} finite values >= 0"),
            });
        }
        self.armature = SVector::from_column_slice(armature);
        Ok(self)
    }

    /// The model integrated.
    pub fn model(&self) -> &NominalModel<N> {
        &self.model
    }
}

impl<const N: usize> JointPlant<N> for NominalPlant<N> {
    joint_state_readouts!(dt: dt, state: state);

    fn set_friction_scale(&mut self, scale: f64) {
        if scale.is_finite() && scale > 0.0 {
            self.friction_scale = scale;
        }
    }

    fn step(&mut self, tau: &SVector<f64, N>) -> Result<()> {
        let m = self.model.mass_matrix(&self.state.q);
        let effort = self.model.effort_limits();
        let bias = self.model.coriolis(&self.state.q, &self.state.qd)
            + self.model.gravity_torque(&self.state.q);
        let mut rhs = -bias;
        let mut m_eff = m;
        for i in 0..N {
            // Actuator torque limit (the torque is served as asked).
            let t = if tau[i].is_nan() {
                tau[i]
            } else {
                tau[i].clamp(-effort[i], effort[i])
            };
            let (viscous, coulomb) = (
                self.unit.viscous(i) * self.friction_scale,
                self.unit.coulomb(i) * self.friction_scale,
            );
            rhs[i] += t - viscous * self.state.qd[i];
            // Coulomb friction, regularised (smooth sign over 0.01 rad/s).
            rhs[i] -= coulomb * (self.state.qd[i] / 0.01).tanh();
            // Implicit viscous term for stability.
            m_eff[(i, i)] += self.dt * viscous + self.armature[i];
        }
        if let Some(p) = self.payload {
            // Point mass at the payload COM: τ_g = J_pᵀ m g, M += m J_pᵀ J_p.
            let (tcp, j) = self.model.tcp_pose_and_jacobian(&self.state.q);
            let r = tcp.rotation * p.com_in_tcp;
            let mut jp = j.fixed_rows::<3>(0).into_owned();
            for c in 0..N {
                let w = Vector3::new(j[(3, c)], j[(4, c)], j[(5, c)]);
                let v = w.cross(&r);
                jp[(0, c)] += v.x;
                jp[(1, c)] += v.y;
                jp[(2, c)] += v.z;
            }
            let g = self.model.gravity();
            rhs += jp.transpose() * (g * p.mass);
            m_eff += jp.transpose() * jp * p.mass;
        }
        let qdd = m_eff
            .cholesky()
            .map(|c| c.solve(&rhs))
            .ok_or_else(|| Error::Diverged {
                time: self.state.time,
                reason: "mass matrix not positive definite".into(),
            })?;
        self.state.qd += qdd * self.dt;
        self.state.q += self.state.qd * self.dt;
        // Joint limits: a hard stop (inelastic).
        let (lo, hi) = (self.model.lower_limits(), self.model.upper_limits());
        for i in 0..N {
            if self.state.q[i] < lo[i] {
                self.state.q[i] = lo[i];
                self.state.qd[i] = self.state.qd[i].max(0.0);
            } else if self.state.q[i] > hi[i] {
                self.state.q[i] = hi[i];
                self.state.qd[i] = self.state.qd[i].min(0.0);
            }
        }
        self.state.time += self.dt;
        if !(self
            .state
            .q
            .iter()
            .chain(self.state.qd.iter())
            .all(|v| v.is_finite())
            && self.state.qd.amax() < 100.0)
        {
            return Err(Error::Diverged {
                time: self.state.time,
                reason: format!(
                    "joint state non-finite or runaway (|q̇| = {:.3e})",
                    self.state.qd.amax()
                ),
            });
        }
        Ok(())
    }

    fn reset(&mut self, q: &SVector<f64, N>) -> Result<()> {
        self.state = JointState::at_rest(*q);
        Ok(())
    }

    fn set_payload(&mut self, payload: Option<Payload>) -> Result<()> {
        if let Some(p) = payload {
            p.check_mass()?;
        }
        self.payload = payload;
        Ok(())
    }
}
