//! The settings of the differential-IK QP ([`DiffIkParams`]: tick length, weights,
//! damping, limit margin, clarabel tolerances, shortcuts) and the joint limits it enforces
//! ([`DiffIkLimits`]: position limits in rad, speed limits in rad/s), with their
//! validation.

use super::MAX_JOINTS;
use crate::model::NominalModel;
use crate::{Error, Result};

/// Configuration of [`DiffIkQp`](super::DiffIkQp). All fields are public;
/// [`DiffIkParams::check`] validates.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffIkParams {
    /// Controller tick `dt` (s); the velocity bound is `qd_max · dt`.
    /// Default 0.008 (125 Hz, the UR5 CB3 controller rate). Must be finite and > 0.
    pub dt: f64,
    /// Weight `w_p` of the position residual (1/m). Default 1.0. Finite, > 0.
    pub position_weight: f64,
    /// Weight `w_o` of the orientation residual (1/rad). Default 1.0. Finite, > 0.
    pub orientation_weight: f64,
    /// Damping `λ` on `|dq|²` (1/rad²), keeps steps bounded near singularities and makes
    /// the solution unique for redundant arms (minimum-norm). Default 1e-4. Finite, > 0.
    pub damping: f64,
    /// Distance kept from each position limit (rad). Default 0.01. Finite, ≥ 0, and smaller
    /// than half of every joint's range.
    pub limit_margin: f64,
    /// Clarabel absolute duality-gap tolerance (scaled problem, dimensionless).
    /// Default 1e-8. Finite, in (0, 1).
    pub tol_gap_abs: f64,
    /// Clarabel relative duality-gap tolerance (dimensionless). Default 1e-8. In (0, 1).
    pub tol_gap_rel: f64,
    /// Clarabel primal/dual feasibility tolerance (scaled problem, dimensionless).
    /// Default 1e-8. In (0, 1).
    pub tol_feas: f64,
    /// Clarabel interior-point iteration limit (iterations). Default 50. ≥ 1.
    pub max_iter: u32,
    /// Return the unconstrained DLS minimiser without calling clarabel when it already
    /// satisfies every bound (it is then the QP's exact solution). Default `true`.
    pub shortcut_unconstrained: bool,
    /// Refine clarabel's answer by an exact solve on its active set (accepted only if it
    /// passes the KKT check). Default `true`.
    pub polish: bool,
    /// When the DLS step exceeds a velocity bound, first scale `dx` (and the DLS step)
    /// down uniformly until it just fits, so the Cartesian motion stays parallel to `dx`
    /// unless a position limit binds. Default `false`: the QP then minimises the residual
    /// over the whole velocity box, which closes more of `dx` per tick but can bend the
    /// direction of motion.
    pub preserve_direction: bool,
}

impl Default for DiffIkParams {
    fn default() -> Self {
        Self {
            dt: 0.008,
            position_weight: 1.0,
            orientation_weight: 1.0,
            damping: 1e-4,
            limit_margin: 0.01,
            tol_gap_abs: 1e-8,
            tol_gap_rel: 1e-8,
            tol_feas: 1e-8,
            max_iter: 50,
            shortcut_unconstrained: true,
            polish: true,
            preserve_direction: false,
        }
    }
}

/// An [`Error::InvalidDiffIkParameter`].
fn invalid(field: &'static str, reason: &'static str) -> Error {
    Error::InvalidDiffIkParameter { field, reason }
}

impl DiffIkParams {
    /// Validates every field (ranges in the field docs).
    pub fn check(&self) -> Result<()> {
        fn positive(field: &'static str, v: f64) -> Result<()> {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(invalid(field, "must be finite and > 0"))
            }
        }
        fn tolerance(field: &'static str, v: f64) -> Result<()> {
            if v > 0.0 && v < 1.0 {
                Ok(())
            } else {
                Err(invalid(field, "must be in (0, 1)"))
            }
        }
        positive("dt", self.dt)?;
        positive("position_weight", self.position_weight)?;
        positive("orientation_weight", self.orientation_weight)?;
        positive("damping", self.damping)?;
        if !(self.limit_margin.is_finite() && self.limit_margin >= 0.0) {
            return Err(invalid("limit_margin", "must be finite and >= 0"));
        }
        tolerance("tol_gap_abs", self.tol_gap_abs)?;
        tolerance("tol_gap_rel", self.tol_gap_rel)?;
        tolerance("tol_feas", self.tol_feas)?;
        if self.max_iter == 0 {
            return Err(invalid("max_iter", "must be >= 1"));
        }
        Ok(())
    }
}

/// Joint limits the QP enforces.
#[derive(Debug, Clone, PartialEq)]
pub struct DiffIkLimits {
    /// Lower position limit per joint (rad); `-∞` allowed (continuous joint).
    pub q_min: Vec<f64>,
    /// Upper position limit per joint (rad); `+∞` allowed (continuous joint).
    pub q_max: Vec<f64>,
    /// Speed limit per joint (rad/s); finite and > 0.
    pub qd_max: Vec<f64>,
}

impl DiffIkLimits {
    /// Builds and validates limits (margin 0; [`DiffIkQp::solve`](super::DiffIkQp::solve)
    /// re-checks with its margin).
    pub fn new(q_min: Vec<f64>, q_max: Vec<f64>, qd_max: Vec<f64>) -> Result<Self> {
        let limits = Self {
            q_min,
            q_max,
            qd_max,
        };
        limits.check(0.0)?;
        Ok(limits)
    }

    /// The position limits of a robot's nominal model (rad, ±∞ on continuous joints) with
    /// the speed limits `qd_max` (rad/s, one per joint: a controller's own, which may be
    /// below the model's), validated as [`DiffIkLimits::new`].
    pub fn from_model<const N: usize>(model: &NominalModel<N>, qd_max: Vec<f64>) -> Result<Self> {
        Self::new(
            model.lower_limits().iter().copied().collect(),
            model.upper_limits().iter().copied().collect(),
            qd_max,
        )
    }

    /// Number of joints.
    pub fn n(&self) -> usize {
        self.q_min.len()
    }

    /// Validates lengths (equal, 1..=[`MAX_JOINTS`]), no NaN, `q_min + 2·margin < q_max`,
    /// and finite positive speed limits. `margin` is in rad.
    pub fn check(&self, margin: f64) -> Result<()> {
        let n = self.q_min.len();
        if n == 0 || n > MAX_JOINTS {
            return Err(Error::InvalidJointCount { count: n });
        }
        for (what, len) in [("q_max", self.q_max.len()), ("qd_max", self.qd_max.len())] {
            if len != n {
                return Err(Error::DimensionMismatch {
                    what,
                    expected: n,
                    got: len,
                });
            }
        }
        for joint in 0..n {
            let (lo, hi, vmax) = (self.q_min[joint], self.q_max[joint], self.qd_max[joint]);
            let bad = |reason| Err(Error::InvalidJointLimits { joint, reason });
            if lo.is_nan() || hi.is_nan() {
                return bad("position limit is NaN");
            }
            // Written so that -inf/+inf limits pass and an empty margined range fails.
            if lo + margin >= hi - margin {
                return bad("q_min + 2*margin must be < q_max");
            }
            if !(vmax.is_finite() && vmax > 0.0) {
                return bad("qd_max must be finite and > 0");
            }
        }
        Ok(())
    }
}
