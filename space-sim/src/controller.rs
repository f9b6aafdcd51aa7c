//! Torque-level controllers that track a Cartesian TCP target (docs/controllers.md).
//!
//! A [`Controller`] gets a new TCP target pose once per policy tick
//! ([`Controller::set_target`]) and returns joint torques once per physics
//! step ([`Controller::torque`]), computed from the *nominal* model only
//! (gripper included, payload never), so payloads and the hardware unit's
//! friction, actuator gains and mass errors show up as tracking error.
//!
//! - [`DroidController`] (FR3, the paper's and the default): differential IK
//!   of the target pose to joint targets, then Polymetis' hybrid joint
//!   impedance `τ = (Kq + Jᵀ Kx J) Δq + (Kqd + Jᵀ Kxd J) Δq̇ + g(q)` with
//!   DROID's FR3 gains.
//! - [`OscController`] (FR3): operational-space control
//!   `τ = Jᵀ Λ (Kp e − Kd ẋ) + g(q) + N τ_null` as robosuite.
//! - [`Ur5Controller`] (UR5, CB3): differential IK as a QP with joint-limit
//!   and velocity bounds at 125 Hz, interpolated into a joint PD servo.
//!
//! "Kp × s" ([`Controller::set_kp_scale`]) scales the proportional gains
//! alone (Kq and Kx, Kp, or the servo's Kp), holding the damping.

use nalgebra::{SMatrix, SVector, Vector3};
use serde::{Deserialize, Serialize};
use space_core::dataset::ControllerInfo;
use space_core::{Pose, Vec6};

use crate::diffik_qp::{DiffIkLimits, DiffIkParams, DiffIkQp};
use crate::model::NominalModel;
use crate::{Error, Result};

/// A Cartesian-target torque controller (see the module docs).
pub trait Controller<const N: usize> {
    /// A new TCP target (base frame), once per policy tick, with the joint
    /// state measured at that tick.
    fn set_target(
        &mut self,
        target: &Pose,
        q: &SVector<f64, N>,
        model: &NominalModel<N>,
    ) -> Result<()>;

    /// Joint torques (N·m) for one physics step of `dt` s at the measured
    /// joint state.
    fn torque(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        model: &NominalModel<N>,
        dt: f64,
    ) -> SVector<f64, N>;

    /// Hold the current configuration (after a reset): target = where the arm is.
    fn hold(&mut self, q: &SVector<f64, N>, model: &NominalModel<N>) -> Result<()>;

    /// Scale the proportional gains (damping held). 1 = the defaults.
    fn set_kp_scale(&mut self, scale: f64) -> Result<()>;

    /// Scale the damping (derivative) gains, stiffness held. 1 = the
    /// defaults. Used by the gain-tuning baseline (Kd × {1, 2, 3, 4}).
    fn set_kd_scale(&mut self, scale: f64) -> Result<()>;

    /// Name and gains, as recorded in datasets.
    fn info(&self) -> ControllerInfo;
}

/// Valid gain scales (Kp or Kd multipliers, dimensionless): (0, 20]. The
/// one definition: [`ArmSpec::GAIN_SCALE`](crate::robots::ArmSpec::GAIN_SCALE)
/// is this range.
pub const GAIN_SCALE: space_core::RangeSpec<f64> =
    space_core::RangeSpec::new(0.0, 20.0).open_below();

fn check_scale(scale: f64) -> Result<()> {
    if GAIN_SCALE.contains(scale) {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "kp_scale",
            value: scale.to_string(),
            reason: format!("must be in {GAIN_SCALE}"),
        })
    }
}

/// A gain set with its unscaled values: the gains in force are `base × s`
/// for the last scale `s` set (1 at first; see [`Controller::set_kp_scale`]
/// and [`Controller::set_kd_scale`]).
#[derive(Clone, Copy, Debug)]
struct Scaled<V> {
    base: V,
    value: V,
}

impl<V: Copy + std::ops::Mul<f64, Output = V>> Scaled<V> {
    fn new(base: V) -> Self {
        Self { base, value: base }
    }

    /// Puts `base × scale` in force (`scale` in (0, 20]).
    fn set_scale(&mut self, scale: f64) -> Result<()> {
        check_scale(scale)?;
        self.value = self.base * scale;
        Ok(())
    }
}

/// A controller's [`ControllerInfo`]: its name and its gains in force, by
/// name.
fn info_of<const K: usize>(name: &str, gains: [(&str, Vec<f64>); K]) -> ControllerInfo {
    let mut info = ControllerInfo {
        name: name.into(),
        ..Default::default()
    };
    for (key, values) in gains {
        info.gains.insert(key.into(), values);
    }
    info
}

/// The entries of a gain vector (or a diagonal), in order.
fn entries<'a>(v: impl IntoIterator<Item = &'a f64>) -> Vec<f64> {
    v.into_iter().copied().collect()
}

/// Orientation error `log(R_target R_currentᵀ)` as a rotation vector, base frame.
fn rot_error(target: &Pose, current: &Pose) -> Vector3<f64> {
    current.delta_to(target).ang
}

fn pose_error(target: &Pose, current: &Pose) -> Vec6 {
    current.delta_to(target).to_rotvec6()
}

/// Differential IK by damped least squares: joint positions whose TCP
/// reaches `target`, starting from `q0` (a few Newton steps, joint limits
/// clamped).
pub(crate) fn dls_ik<const N: usize>(
    model: &NominalModel<N>,
    q0: &SVector<f64, N>,
    target: &Pose,
    iterations: usize,
    damping: f64,
) -> SVector<f64, N> {
    let (lo, hi) = (model.lower_limits(), model.upper_limits());
    let mut q = *q0;
    for _ in 0..iterations {
        let (pose, j) = model.tcp_pose_and_jacobian(&q);
        let e = pose_error(target, &pose);
        if e.norm() < 1e-7 {
            break;
        }
        // dq = Jᵀ (J Jᵀ + λ² I)⁻¹ e
        let jjt = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * (damping * damping);
        let y = match jjt.cholesky() {
            Some(c) => c.solve(&e),
            None => break,
        };
        q += j.transpose() * y;
        for i in 0..N {
            q[i] = q[i].clamp(lo[i], hi[i]);
        }
    }
    q
}

/// Gains of [`DroidController`] (DROID's FR3 values by default).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct DroidGains {
    /// Joint stiffness Kq, N·m/rad. Default [40, 30, 50, 25, 35, 25, 10].
    pub kq: Vec<f64>,
    /// Joint damping Kqd, N·m·s/rad. Default [4, 6, 5, 5, 3, 2, 1].
    pub kqd: Vec<f64>,
    /// Cartesian stiffness Kx `[x, y, z, rx, ry, rz]`, N/m and N·m/rad.
    /// Default [400, 400, 400, 15, 15, 15].
    pub kx: [f64; 6],
    /// Cartesian damping Kxd, N·s/m and N·m·s/rad. Default [37, 37, 37, 2, 2, 2].
    pub kxd: [f64; 6],
    /// Newton steps of the differential IK per policy tick. Default 3.
    pub ik_iterations: usize,
    /// Damping λ of the differential IK, dimensionless. Default 0.01.
    pub ik_damping: f64,
}

impl Default for DroidGains {
    fn default() -> Self {
        Self {
            kq: vec![40.0, 30.0, 50.0, 25.0, 35.0, 25.0, 10.0],
            kqd: vec![4.0, 6.0, 5.0, 5.0, 3.0, 2.0, 1.0],
            kx: [400.0, 400.0, 400.0, 15.0, 15.0, 15.0],
            kxd: [37.0, 37.0, 37.0, 2.0, 2.0, 2.0],
            ik_iterations: 3,
            ik_damping: 0.01,
        }
    }
}

/// DROID-style FR3 controller (see the module docs).
#[derive(Clone, Debug)]
pub struct DroidController<const N: usize> {
    gains: DroidGains,
    kq: Scaled<SVector<f64, N>>,
    kqd: Scaled<SVector<f64, N>>,
    kx: Scaled<SMatrix<f64, 6, 6>>,
    kxd: Scaled<SMatrix<f64, 6, 6>>,
    q_des: SVector<f64, N>,
}

impl<const N: usize> DroidController<N> {
    /// A controller with these gains (vectors of length `N`).
    pub fn new(gains: DroidGains) -> Result<Self> {
        if gains.kq.len() != N || gains.kqd.len() != N {
            return Err(Error::InvalidParameter {
                name: "kq/kqd",
                value: format!("{} / {}", gains.kq.len(), gains.kqd.len()),
                reason: format!("need {N} joint gains each"),
            });
        }
        let all = gains
            .kq
            .iter()
            .chain(&gains.kqd)
            .chain(&gains.kx)
            .chain(&gains.kxd);
        if !all.clone().all(|g| g.is_finite() && *g >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "gains",
                value: format!("{gains:?}"),
                reason: "gains must be finite and >= 0".into(),
            });
        }
        Ok(Self {
            kq: Scaled::new(SVector::from_column_slice(&gains.kq)),
            kqd: Scaled::new(SVector::from_column_slice(&gains.kqd)),
            kx: Scaled::new(SMatrix::from_diagonal(&Vec6::from_column_slice(&gains.kx))),
            kxd: Scaled::new(SMatrix::from_diagonal(&Vec6::from_column_slice(&gains.kxd))),
            gains,
            q_des: SVector::zeros(),
        })
    }
}

impl<const N: usize> Controller<N> for DroidController<N> {
    fn set_target(
        &mut self,
        target: &Pose,
        q: &SVector<f64, N>,
        model: &NominalModel<N>,
    ) -> Result<()> {
        self.q_des = dls_ik(
            model,
            q,
            target,
            self.gains.ik_iterations,
            self.gains.ik_damping,
        );
        Ok(())
    }

    fn torque(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        model: &NominalModel<N>,
        _dt: f64,
    ) -> SVector<f64, N> {
        let j = model.tcp_jacobian(q);
        let dq = self.q_des - q;
        let k =
            SMatrix::<f64, N, N>::from_diagonal(&self.kq.value) + j.transpose() * self.kx.value * j;
        let d = SMatrix::<f64, N, N>::from_diagonal(&self.kqd.value)
            + j.transpose() * self.kxd.value * j;
        k * dq - d * qd + model.gravity_torque(q)
    }

    fn hold(&mut self, q: &SVector<f64, N>, _model: &NominalModel<N>) -> Result<()> {
        self.q_des = *q;
        Ok(())
    }

    fn set_kp_scale(&mut self, scale: f64) -> Result<()> {
        self.kq.set_scale(scale)?;
        self.kx.set_scale(scale)
    }

    fn set_kd_scale(&mut self, scale: f64) -> Result<()> {
        self.kqd.set_scale(scale)?;
        self.kxd.set_scale(scale)
    }

    fn info(&self) -> ControllerInfo {
        info_of(
            ControllerKind::Droid.info_name(),
            [
                ("kq", entries(&self.kq.value)),
                ("kqd", entries(&self.kqd.value)),
                ("kx", entries(&self.kx.value.diagonal())),
                ("kxd", entries(&self.kxd.value.diagonal())),
            ],
        )
    }
}

/// Gains of [`OscController`] (robosuite's defaults).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OscGains {
    /// Position stiffness per axis, 1/s². Default 150.
    pub kp_pos: [f64; 3],
    /// Orientation stiffness per axis, 1/s². Default 150.
    pub kp_ori: [f64; 3],
    /// Damping ratio ζ: `Kd = 2 √Kp ζ` (computed from the unscaled Kp, so
    /// a Kp scale holds the damping). Default 1.
    pub damping_ratio: f64,
    /// Nullspace posture stiffness, 1/s². Default 10.
    pub kp_null: f64,
}

impl OscGains {
    /// The stiffness per axis `[x, y, z, rx, ry, rz]`, 1/s².
    fn stiffness(&self) -> Vec6 {
        Vec6::new(
            self.kp_pos[0],
            self.kp_pos[1],
            self.kp_pos[2],
            self.kp_ori[0],
            self.kp_ori[1],
            self.kp_ori[2],
        )
    }
}

impl Default for OscGains {
    fn default() -> Self {
        Self {
            kp_pos: [150.0; 3],
            kp_ori: [150.0; 3],
            damping_ratio: 1.0,
            kp_null: 10.0,
        }
    }
}

/// Operational-space FR3 controller (see the module docs).
#[derive(Clone, Debug)]
pub struct OscController<const N: usize> {
    gains: OscGains,
    kp: Scaled<Vec6>,
    kd: Scaled<Vec6>,
    target: Pose,
    q_null: SVector<f64, N>,
}

impl<const N: usize> OscController<N> {
    /// A controller with these gains.
    pub fn new(gains: OscGains) -> Result<Self> {
        let ok = gains
            .kp_pos
            .iter()
            .chain(&gains.kp_ori)
            .chain([&gains.damping_ratio, &gains.kp_null])
            .all(|g| g.is_finite() && *g >= 0.0);
        if !ok {
            return Err(Error::InvalidParameter {
                name: "osc gains",
                value: format!("{gains:?}"),
                reason: "must be finite and >= 0".into(),
            });
        }
        let kp0 = gains.stiffness();
        let kd = kp0.map(|k| 2.0 * k.sqrt() * gains.damping_ratio);
        Ok(Self {
            gains,
            kp: Scaled::new(kp0),
            kd: Scaled::new(kd),
            target: Pose::identity(),
            q_null: SVector::zeros(),
        })
    }
}

impl<const N: usize> Controller<N> for OscController<N> {
    fn set_target(
        &mut self,
        target: &Pose,
        _q: &SVector<f64, N>,
        _model: &NominalModel<N>,
    ) -> Result<()> {
        self.target = *target;
        Ok(())
    }

    fn torque(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        model: &NominalModel<N>,
        _dt: f64,
    ) -> SVector<f64, N> {
        let (pose, j) = model.tcp_pose_and_jacobian(q);
        let m = model.mass_matrix(q);
        let g = model.gravity_torque(q);
        let Some(m_chol) = m.cholesky() else {
            return g;
        };
        let m_inv = m_chol.inverse();
        let lambda_inv = j * m_inv * j.transpose();
        // Λ = (J M⁻¹ Jᵀ)⁻¹, damped near singularities.
        let lambda = match (lambda_inv + SMatrix::<f64, 6, 6>::identity() * 1e-6).cholesky() {
            Some(c) => c.inverse(),
            None => return g,
        };
        let mut e = Vec6::zeros();
        let ep = self.target.position - pose.position;
        let eo = rot_error(&self.target, &pose);
        for i in 0..3 {
            e[i] = ep[i];
            e[i + 3] = eo[i];
        }
        let xd = j * qd;
        let f = lambda * (self.kp.value.component_mul(&e) - self.kd.value.component_mul(&xd));
        let tau_task = j.transpose() * f;
        // Nullspace posture: N = I − Jᵀ J̄ᵀ, J̄ = M⁻¹ Jᵀ Λ.
        let jbar = m_inv * j.transpose() * lambda;
        let nullspace = SMatrix::<f64, N, N>::identity() - j.transpose() * jbar.transpose();
        let kd_null = 2.0 * self.gains.kp_null.sqrt();
        let tau_null = m * ((self.q_null - q) * self.gains.kp_null - qd * kd_null);
        tau_task + g + nullspace * tau_null
    }

    fn hold(&mut self, q: &SVector<f64, N>, model: &NominalModel<N>) -> Result<()> {
        self.target = model.tcp_pose(q);
        self.q_null = *q;
        Ok(())
    }

    fn set_kp_scale(&mut self, scale: f64) -> Result<()> {
        self.kp.set_scale(scale)
    }

    /// Kd × `scale` (the damping from the unscaled Kp and ζ, times `scale`).
    fn set_kd_scale(&mut self, scale: f64) -> Result<()> {
        self.kd.set_scale(scale)
    }

    fn info(&self) -> ControllerInfo {
        info_of(
            ControllerKind::Osc.info_name(),
            [
                ("kp", entries(&self.kp.value)),
                ("kd", entries(&self.kd.value)),
                ("kp_null", vec![self.gains.kp_null]),
            ],
        )
    }
}

/// Gains of [`Ur5Controller`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct Ur5Gains {
    /// Rate of the differential-IK QP, Hz. Default 125 (the CB3's).
    pub ik_rate_hz: f64,
    /// Share of the remaining Cartesian error the QP closes per IK tick,
    /// (0, 1]. Default 0.3 (a 37 rad/s Cartesian servo bandwidth at 125 Hz).
    pub ik_gain: f64,
    /// Joint servo stiffness, N·m/rad. Default [3000, 3000, 1500, 300, 300, 300].
    pub kp: Vec<f64>,
    /// Joint servo damping, N·m·s/rad. Default [100, 100, 40, 4, 4, 3].
    pub kd: Vec<f64>,
    /// Joint speed limit used by the QP, rad/s. Default π on every joint.
    pub qd_max: Vec<f64>,
}

impl Default for Ur5Gains {
    fn default() -> Self {
        Self {
            ik_rate_hz: 125.0,
            ik_gain: 0.3,
            kp: vec![3000.0, 3000.0, 1500.0, 300.0, 300.0, 300.0],
            kd: vec![100.0, 100.0, 40.0, 4.0, 4.0, 3.0],
            qd_max: vec![std::f64::consts::PI; 6],
        }
    }
}

/// UR5 (CB3) controller (see the module docs).
#[derive(Debug)]
pub struct Ur5Controller<const N: usize> {
    gains: Ur5Gains,
    kp: Scaled<SVector<f64, N>>,
    kd: Scaled<SVector<f64, N>>,
    qp: DiffIkQp,
    limits: DiffIkLimits,
    target: Pose,
    /// Servo reference at the start and end of the current IK interval.
    q_from: SVector<f64, N>,
    q_to: SVector<f64, N>,
    /// Time into the current IK interval, s.
    t_in: f64,
    started: bool,
    q_buf: Vec<f64>,
}

impl<const N: usize> Ur5Controller<N> {
    /// A controller for an arm with the given nominal model's joint limits.
    pub fn new(gains: Ur5Gains, model: &NominalModel<N>) -> Result<Self> {
        if gains.kp.len() != N || gains.kd.len() != N || gains.qd_max.len() != N {
            return Err(Error::InvalidParameter {
                name: "ur5 gains",
                value: format!(
                    "{}/{}/{}",
                    gains.kp.len(),
                    gains.kd.len(),
                    gains.qd_max.len()
                ),
                reason: format!("need {N} entries in kp, kd and qd_max"),
            });
        }
        let rate_ok = gains.ik_rate_hz.is_finite() && gains.ik_rate_hz > 0.0;
        let gain_ok = gains.ik_gain > 0.0 && gains.ik_gain <= 1.0;
        if !(rate_ok && gain_ok) {
            return Err(Error::InvalidParameter {
                name: "ik_rate_hz/ik_gain",
                value: format!("{} / {}", gains.ik_rate_hz, gains.ik_gain),
                reason: "rate > 0 and gain in (0, 1]".into(),
            });
        }
        let params = DiffIkParams {
            dt: 1.0 / gains.ik_rate_hz,
            ..Default::default()
        };
        let qp = DiffIkQp::new(N, params).map_err(|e| Error::InvalidParameter {
            name: "diff-ik qp",
            value: String::new(),
            reason: e.to_string(),
        })?;
        let limits = DiffIkLimits::from_model(model, gains.qd_max.clone()).map_err(|e| {
            Error::InvalidParameter {
                name: "joint limits",
                value: String::new(),
                reason: e.to_string(),
            }
        })?;
        Ok(Self {
            kp: Scaled::new(SVector::from_column_slice(&gains.kp)),
            kd: Scaled::new(SVector::from_column_slice(&gains.kd)),
            gains,
            qp,
            limits,
            target: Pose::identity(),
            q_from: SVector::zeros(),
            q_to: SVector::zeros(),
            t_in: 0.0,
            started: false,
            q_buf: vec![0.0; N],
        })
    }

    fn ik_tick(&mut self, q: &SVector<f64, N>, model: &NominalModel<N>) {
        let (pose, j) = model.tcp_pose_and_jacobian(q);
        let dx = pose_error(&self.target, &pose) * self.gains.ik_gain;
        self.q_buf.copy_from_slice(q.as_slice());
        let dq = match self.qp.solve(&j, &dx, &self.q_buf, &self.limits) {
            Ok(sol) => SVector::<f64, N>::from_column_slice(sol.dq()),
            Err(_) => SVector::zeros(),
        };
        // Interpolate from the previous reference to the new joint target
        // (the measured q plus the QP step), like servoj streaming.
        self.q_from = self.q_to;
        self.q_to = *q + dq;
    }
}

impl<const N: usize> Controller<N> for Ur5Controller<N> {
    fn set_target(
        &mut self,
        target: &Pose,
        _q: &SVector<f64, N>,
        _model: &NominalModel<N>,
    ) -> Result<()> {
        self.target = *target;
        Ok(())
    }

    fn torque(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        model: &NominalModel<N>,
        dt: f64,
    ) -> SVector<f64, N> {
        let period = 1.0 / self.gains.ik_rate_hz;
        if !self.started || self.t_in >= period - 1e-12 {
            self.ik_tick(q, model);
            self.t_in = 0.0;
            self.started = true;
        }
        self.t_in += dt;
        let s = (self.t_in / period).min(1.0);
        let q_ref = self.q_from + (self.q_to - self.q_from) * s;
        let qd_ref = (self.q_to - self.q_from) / period;
        self.kp.value.component_mul(&(q_ref - q))
            + self.kd.value.component_mul(&(qd_ref - qd))
            + model.gravity_torque(q)
    }

    fn hold(&mut self, q: &SVector<f64, N>, model: &NominalModel<N>) -> Result<()> {
        self.target = model.tcp_pose(q);
        self.q_from = *q;
        self.q_to = *q;
        self.t_in = 0.0;
        self.started = false;
        Ok(())
    }

    fn set_kp_scale(&mut self, scale: f64) -> Result<()> {
        self.kp.set_scale(scale)
    }

    fn set_kd_scale(&mut self, scale: f64) -> Result<()> {
        self.kd.set_scale(scale)
    }

    fn info(&self) -> ControllerInfo {
        info_of(
            ControllerKind::Ur5.info_name(),
            [
                ("kp", entries(&self.kp.value)),
                ("kd", entries(&self.kd.value)),
                ("ik_rate_hz", vec![self.gains.ik_rate_hz]),
                ("ik_gain", vec![self.gains.ik_gain]),
            ],
        )
    }
}

/// Which controller drives an arm (selectable per robot).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ControllerKind {
    /// [`DroidController`] (FR3 default).
    Droid,
    /// [`OscController`].
    Osc,
    /// [`Ur5Controller`] (UR5 default).
    Ur5,
}

impl ControllerKind {
    /// Every controller, in [`ControllerKind::NAMES`] order.
    pub const ALL: [ControllerKind; 3] = [Self::Droid, Self::Osc, Self::Ur5];

    /// The controllers' names (as serialised and on the command line;
    /// `ur5_qp` also reads as `ur5`).
    pub const NAMES: &'static [&'static str] = &["droid", "osc", "ur5"];

    /// The controller's name, e.g. `"osc"`.
    pub fn name(self) -> &'static str {
        Self::NAMES[self as usize]
    }

    /// The name its [`Controller::info`] reports (and datasets record as
    /// `EpisodeMeta::controller.name`), e.g. `"droid_hybrid_joint_impedance"`.
    pub fn info_name(self) -> &'static str {
        match self {
            Self::Droid => "droid_hybrid_joint_impedance",
            Self::Osc => "osc",
            Self::Ur5 => "ur5_qp_diffik_joint_pd",
        }
    }

    /// The controller whose [`Controller::info`] name is `name`
    /// ([`ControllerKind::info_name`]), if any.
    pub fn from_info_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|k| k.info_name() == name)
    }

    /// Parse `droid`, `osc` or `ur5`.
    pub fn parse(name: &str) -> Result<Self> {
        match name {
            "droid" => Ok(Self::Droid),
            "osc" => Ok(Self::Osc),
            "ur5" | "ur5_qp" => Ok(Self::Ur5),
            other => Err(Error::UnknownPreset {
                kind: "controller",
                name: other.into(),
                known: "droid, osc, ur5",
            }),
        }
    }
}

impl std::fmt::Display for ControllerKind {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

impl std::str::FromStr for ControllerKind {
    type Err = Error;
    fn from_str(s: &str) -> Result<Self> {
        Self::parse(s)
    }
}

/// Any of the controllers, chosen at run time.
// One per arm, never moved in a loop: the size difference does not matter.
#[allow(clippy::large_enum_variant)]
#[derive(Debug)]
pub enum AnyController<const N: usize> {
    /// DROID-style hybrid joint impedance.
    Droid(DroidController<N>),
    /// Operational-space control.
    Osc(OscController<N>),
    /// UR5 QP differential IK + joint PD (boxed: it holds the QP solver).
    Ur5(Box<Ur5Controller<N>>),
}

impl<const N: usize> AnyController<N> {
    /// The default-gain controller of `kind` for an arm with this nominal model.
    pub fn new(kind: ControllerKind, model: &NominalModel<N>) -> Result<Self> {
        Ok(match kind {
            ControllerKind::Droid => Self::Droid(DroidController::new(DroidGains::default())?),
            ControllerKind::Osc => Self::Osc(OscController::new(OscGains::default())?),
            ControllerKind::Ur5 => {
                Self::Ur5(Box::new(Ur5Controller::new(Ur5Gains::default(), model)?))
            }
        })
    }

    fn inner(&mut self) -> &mut dyn Controller<N> {
        match self {
            Self::Droid(c) => c,
            Self::Osc(c) => c,
            Self::Ur5(c) => c.as_mut(),
        }
    }

    fn inner_ref(&self) -> &dyn Controller<N> {
        match self {
            Self::Droid(c) => c,
            Self::Osc(c) => c,
            Self::Ur5(c) => c.as_ref(),
        }
    }
}

impl<const N: usize> Controller<N> for AnyController<N> {
    fn set_target(
        &mut self,
        target: &Pose,
        q: &SVector<f64, N>,
        model: &NominalModel<N>,
    ) -> Result<()> {
        self.inner().set_target(target, q, model)
    }
    fn torque(
        &mut self,
        q: &SVector<f64, N>,
        qd: &SVector<f64, N>,
        model: &NominalModel<N>,
        dt: f64,
    ) -> SVector<f64, N> {
        self.inner().torque(q, qd, model, dt)
    }
    fn hold(&mut self, q: &SVector<f64, N>, model: &NominalModel<N>) -> Result<()> {
        self.inner().hold(q, model)
    }
    fn set_kp_scale(&mut self, scale: f64) -> Result<()> {
        self.inner().set_kp_scale(scale)
    }
    fn set_kd_scale(&mut self, scale: f64) -> Result<()> {
        self.inner().set_kd_scale(scale)
    }
    fn info(&self) -> ControllerInfo {
        self.inner_ref().info()
    }
}
