//! The Action Adapter: a linear map `û = W Δp + b` from a desired Cartesian
//! state delta to the command that achieves it on one robot.
//!
//! - Offline: [`LeastSquares`] accumulates `(Δp, u)` calibration pairs and
//!   fits `W0, b0` in closed form (ordinary least squares with intercept,
//!   optional ridge term).
//! - Online: [`ActionAdapter::observe`] updates `W, b` after every executed
//!   tick from the *observed* delta and the *executed* command, by LMS exactly
//!   as the paper (`e = W Δp_obs + b − u`, `W ← W − μ e Δp_obsᵀ`,
//!   `b ← b − μ e`), or by normalised LMS, or by recursive least squares with
//!   a forgetting factor ([`UpdateRule`]).
//! - Offline + RLS (beyond the paper): [`ActionAdapter::from_fit`] with
//!   [`UpdateRule::Rls`] starts the RLS covariance from the calibration's
//!   information matrix, so the online update continues the offline fit
//!   (with λ = 1 it stays the least-squares fit of every pair seen) and
//!   forgets at a rate set by λ ([`DEFAULT_RLS_FORGETTING`] = 0.99 for
//!   [`UpdateRule::rls_default`]).
//! - [`ActionAdapter::reset`] restores `W0, b0` bit for bit.
//! - Saved: [`AdapterFile`] (`adapter.json`, format 2) holds the adapter
//!   with `W` row-major and the robot, unit, controller, control rate,
//!   calibration and fit it came from, and refuses to drive another robot,
//!   controller or rate ([`AdapterFile::check_setup`]); format-1 files
//!   (column-major `W`, no provenance) still load ([`mod@file`]).
//!
//! Every vector is `[lin xyz (m); rotvec xyz (rad)]` in the robot's base
//! frame, SI units with no normalisation (docs/conventions.md). The gripper channel never
//! passes through `W`. `command` and `observe` do not allocate.

use crate::interfaces::CommandLimits;
use crate::{Error, Mat6, Result, Vec6};
use nalgebra::{SMatrix, SVector};
use serde::{Deserialize, Serialize};
use std::path::Path;

pub mod file;

pub use file::{
    AdapterFile, AdapterProvenance, AdapterSetup, CalibrationRecord, FitRecord, SetupCheck,
    ADAPTER_FORMAT,
};

/// 7×7 matrix over the augmented regressor `[Δp; 1]` (RLS covariance).
pub type Mat7 = SMatrix<f64, 7, 7>;
type Vec7 = SVector<f64, 7>;

/// How the adapter updates online after each executed tick.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "rule", rename_all = "snake_case")]
pub enum UpdateRule {
    /// No online update ("offline only" ablation).
    Frozen,
    /// Least mean squares, the paper's rule: `W ← W − μ e Δp_obsᵀ`, `b ← b − μ e`.
    Lms {
        /// Learning rate μ (dimensionless for SI deltas). Paper: 0.2.
        mu: f64,
    },
    /// Normalised LMS: the LMS step divided by `eps + |Δp_obs|² + 1`, which
    /// makes the step size independent of the motion's scale.
    Nlms {
        /// Learning rate μ in (0, 2). Typical: 0.5.
        mu: f64,
        /// Regulariser added to the regressor energy. Typical: 1e-6.
        eps: f64,
    },
    /// Recursive least squares with exponential forgetting over the augmented
    /// regressor `x = [Δp_obs; 1]`, for `Θ = [W b]`: with `e = Θ x − u`,
    /// `k = P x / (λ + xᵀ P x)`, `Θ ← Θ − e kᵀ`, `P ← (P − k xᵀ P) / λ`.
    /// Started from a calibration fit ([`ActionAdapter::from_fit`]), `P0` is
    /// the inverse of the calibration data's information matrix `Σ x xᵀ`
    /// (regularised by the fit's ridge term, bounded by
    /// `max_covariance_trace`), so the update continues the offline
    /// least-squares fit: with λ = 1 it equals the batch fit of the
    /// calibration pairs and every pair observed since. With λ < 1 an
    /// observation `n` ticks old weighs `λⁿ` (memory ≈ `1 / (1 − λ)` ticks),
    /// so it follows a change (a payload, another unit) at a rate set by λ
    /// instead of LMS's fixed step. [`UpdateRule::rls`] gives the typical
    /// settings below.
    Rls {
        /// Forgetting factor λ per update (dimensionless), in (0, 1]; 1 =
        /// never forget. Default of [`UpdateRule::rls_default`]:
        /// [`DEFAULT_RLS_FORGETTING`] = 0.99 (memory ≈ 100 ticks, 6.7 s at
        /// 15 Hz).
        forgetting: f64,
        /// Initial covariance `P0 = c · I` when there is no calibration
        /// information (an identity adapter, [`ActionAdapter::new`]), in
        /// 1 / (m or rad)² for the `W` block (dimensionless for `b`); > 0.
        /// Default 1.0.
        initial_covariance: f64,
        /// Upper bound on `trace(P)`, same units as `initial_covariance`:
        /// stops covariance wind-up while the arm holds still (no
        /// excitation), and bounds `P0`; > 0. Default 1e6.
        max_covariance_trace: f64,
    },
}

impl Default for UpdateRule {
    fn default() -> Self {
        UpdateRule::Lms { mu: 0.2 }
    }
}

/// The forgetting factor λ of [`UpdateRule::rls_default`] (dimensionless,
/// per update): 0.99, a memory of about 100 ticks.
pub const DEFAULT_RLS_FORGETTING: f64 = 0.99;

impl UpdateRule {
    /// RLS with the given forgetting factor (dimensionless, in (0, 1]),
    /// initial covariance 1.0 and covariance-trace bound 1e6.
    pub fn rls(forgetting: f64) -> Self {
        UpdateRule::Rls {
            forgetting,
            initial_covariance: 1.0,
            max_covariance_trace: 1e6,
        }
    }

    /// [`UpdateRule::rls`] with [`DEFAULT_RLS_FORGETTING`] (λ = 0.99): the
    /// update of the "offline calibration + RLS" executor.
    pub fn rls_default() -> Self {
        Self::rls(DEFAULT_RLS_FORGETTING)
    }
}

/// User-set adapter hyper-parameters. Validate with [`AdapterParams::check`].
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct AdapterParams {
    /// Online update rule. Default: LMS with μ = 0.2 (the paper's).
    pub update: UpdateRule,
    /// Ridge term λ added to the centred normal equations of the calibration
    /// fit, in (m or rad)² per pair. Default 0 (plain OLS).
    pub ridge: f64,
    /// Per-tick clip of the command the adapter outputs. Default: 0.075 m, 0.15 rad.
    pub limits: CommandLimits,
    /// Largest plausible observed delta or executed command norm per tick (m
    /// and rad together). A larger one is an outlier (a sensor glitch, a
    /// reset, a corrupt command): the update is skipped and counted. Default 1.0. Also bounds the LMS step:
    /// μ must satisfy `μ (max_obs_norm² + 1) < 2`.
    pub max_obs_norm: f64,
}

impl Default for AdapterParams {
    fn default() -> Self {
        Self {
            update: UpdateRule::default(),
            ridge: 0.0,
            limits: CommandLimits::default(),
            max_obs_norm: 1.0,
        }
    }
}

/// [`AdapterParams`] that passed [`AdapterParams::check`].
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "AdapterParams", into = "AdapterParams")]
#[must_use = "validated parameters do nothing until an adapter is built with them"]
pub struct ValidAdapterParams(AdapterParams);

impl ValidAdapterParams {
    /// The validated parameters.
    pub fn get(&self) -> &AdapterParams {
        &self.0
    }

    /// The same parameters with the online update switched off
    /// ([`UpdateRule::Frozen`], valid whatever the others are).
    pub fn frozen(self) -> Self {
        Self(AdapterParams {
            update: UpdateRule::Frozen,
            ..self.0
        })
    }
}

impl TryFrom<AdapterParams> for ValidAdapterParams {
    type Error = Error;
    fn try_from(p: AdapterParams) -> Result<Self> {
        p.check()
    }
}

impl From<ValidAdapterParams> for AdapterParams {
    fn from(v: ValidAdapterParams) -> Self {
        v.0
    }
}

fn invalid(name: &'static str, value: f64, reason: &str) -> Error {
    Error::InvalidParameter {
        name,
        value: value.to_string(),
        reason: reason.into(),
    }
}

impl AdapterParams {
    /// Validate once. Refuses an LMS/NLMS learning rate that would diverge on
    /// the largest accepted observation, and RLS settings outside their range.
    ///
    /// ```
    /// use space_core::{AdapterParams, UpdateRule};
    /// assert!(AdapterParams::default().check().is_ok());
    /// let bad = AdapterParams { update: UpdateRule::Lms { mu: 1.5 }, ..Default::default() };
    /// assert!(bad.check().is_err());
    /// ```
    pub fn check(self) -> Result<ValidAdapterParams> {
        if !(self.ridge.is_finite() && self.ridge >= 0.0) {
            return Err(invalid("ridge", self.ridge, "must be finite and >= 0"));
        }
        self.limits.validate()?;
        if !(self.max_obs_norm.is_finite() && self.max_obs_norm > 0.0) {
            return Err(invalid(
                "max_obs_norm",
                self.max_obs_norm,
                "must be finite and > 0",
            ));
        }
        match self.update {
            UpdateRule::Frozen => {}
            UpdateRule::Lms { mu } => {
                let bound = 2.0 / (self.max_obs_norm * self.max_obs_norm + 1.0);
                if !(mu.is_finite() && mu > 0.0 && mu < bound) {
                    return Err(invalid(
                        "update.mu",
                        mu,
                        &format!(
                            "LMS diverges unless 0 < mu < 2 / (max_obs_norm² + 1) = {bound:.4}; \
                             use NLMS for a scale-free step"
                        ),
                    ));
                }
            }
            UpdateRule::Nlms { mu, eps } => {
                if !(mu.is_finite() && mu > 0.0 && mu < 2.0) {
                    return Err(invalid("update.mu", mu, "NLMS needs 0 < mu < 2"));
                }
                if !(eps.is_finite() && eps >= 0.0) {
                    return Err(invalid("update.eps", eps, "must be finite and >= 0"));
                }
            }
            UpdateRule::Rls {
                forgetting,
                initial_covariance,
                max_covariance_trace,
            } => {
                if !(forgetting.is_finite() && forgetting > 0.0 && forgetting <= 1.0) {
                    return Err(invalid(
                        "update.forgetting",
                        forgetting,
                        "must be in (0, 1]",
                    ));
                }
                if !(initial_covariance.is_finite() && initial_covariance > 0.0) {
                    return Err(invalid(
                        "update.initial_covariance",
                        initial_covariance,
                        "must be finite and > 0",
                    ));
                }
                if !(max_covariance_trace.is_finite() && max_covariance_trace > 0.0) {
                    return Err(invalid(
                        "update.max_covariance_trace",
                        max_covariance_trace,
                        "must be finite and > 0",
                    ));
                }
            }
        }
        Ok(ValidAdapterParams(self))
    }
}

/// Streaming accumulator for the closed-form calibration fit.
///
/// Keeps running means and centred co-moments (Welford's update), so pairs
/// can be fed as they are recorded and the fit is numerically stable for
/// millimetre-scale deltas.
#[derive(Clone, Debug, Default)]
pub struct LeastSquares {
    n: usize,
    rejected: usize,
    mean_x: Vec6,
    mean_y: Vec6,
    cxx: Mat6,
    cyx: Mat6,
    cyy: Mat6,
}

/// Outcome of a calibration fit.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[must_use = "a fit does nothing until an adapter is built from it"]
pub struct CalibrationFit {
    /// Fitted map from state delta to command.
    pub w: Mat6,
    /// Fitted command intercept, `[m; rad]`, base frame.
    pub b: Vec6,
    /// Finite pairs used.
    pub pairs: usize,
    /// Pairs rejected as non-finite.
    pub rejected: usize,
    /// Root-mean-square residual per command channel, `[m; rad]`.
    pub rmse: Vec6,
    /// Eigenvalues of the centred delta covariance (per pair), ascending:
    /// how well each direction was excited, (m or rad)².
    pub excitation: Vec6,
    /// Inverse of the augmented information matrix `Σ [Δp;1][Δp;1]ᵀ`, the
    /// natural starting covariance for RLS.
    pub information_inverse: Mat7,
}

/// Relative eigenvalue below which a delta direction counts as unexcited:
/// its standard deviation is under 1e-4 of the best-excited direction's.
const RANK_RTOL: f64 = 1e-8;

impl LeastSquares {
    /// An empty accumulator.
    pub fn new() -> Self {
        Self::default()
    }

    /// Add one pair: the achieved delta `delta` and the command `command` that
    /// produced it. A pair with any non-finite component is rejected and
    /// counted, never folded in.
    pub fn push(&mut self, delta: &Vec6, command: &Vec6) {
        if !(delta.iter().all(|v| v.is_finite()) && command.iter().all(|v| v.is_finite())) {
            self.rejected += 1;
            return;
        }
        self.n += 1;
        let n = self.n as f64;
        let dx = delta - self.mean_x;
        let dy = command - self.mean_y;
        self.mean_x += dx / n;
        self.mean_y += dy / n;
        let dx2 = delta - self.mean_x;
        let dy2 = command - self.mean_y;
        self.cxx += dx2 * dx.transpose();
        self.cyx += dy2 * dx.transpose();
        self.cyy += dy2 * dy.transpose();
    }

    /// Finite pairs accumulated so far.
    pub fn len(&self) -> usize {
        self.n
    }

    /// True when no finite pair has been accumulated.
    pub fn is_empty(&self) -> bool {
        self.n == 0
    }

    /// Pairs rejected as non-finite.
    pub fn rejected(&self) -> usize {
        self.rejected
    }

    /// Closed-form fit of `u ≈ W Δp + b` minimising
    /// `Σ |W Δp + b − u|² + ridge · n · |W|²_F`.
    ///
    /// Errors: fewer than 7 finite pairs ([`Error::TooFewPairs`]); with
    /// `ridge == 0`, delta data that leaves a direction unexcited
    /// ([`Error::RankDeficient`], naming the directions); pairs or a ridge
    /// term so extreme that the fit overflows (e.g. a subnormal ridge on an
    /// unexcited direction), leaving `W`, `b` or the information inverse
    /// non-finite ([`Error::NonFinite`]).
    pub fn fit(&self, ridge: f64) -> Result<CalibrationFit> {
        const NEEDED: usize = 7;
        if self.n < NEEDED {
            return Err(Error::TooFewPairs {
                needed: NEEDED,
                got: self.n,
                rejected: self.rejected,
            });
        }
        if !(ridge.is_finite() && ridge >= 0.0) {
            return Err(invalid("ridge", ridge, "must be finite and >= 0"));
        }
        let n = self.n as f64;
        let eig = self.cxx.symmetric_eigen();
        let lmax = eig.eigenvalues.max().max(0.0);
        let threshold = (lmax * RANK_RTOL).max(f64::MIN_POSITIVE);
        let mut unexcited = Vec::new();
        for i in 0..6 {
            if eig.eigenvalues[i] <= threshold {
                unexcited.push(i);
            }
        }
        if ridge == 0.0 && !unexcited.is_empty() {
            let dirs: Vec<String> = unexcited
                .iter()
                .map(|&i| {
                    let v = eig.eigenvectors.column(i);
                    format!(
                        "[{}]",
                        v.iter()
                            .map(|c| format!("{:.3}", if c.abs() < 5e-4 { 0.0 } else { *c }))
                            .collect::<Vec<_>>()
                            .join(", ")
                    )
                })
                .collect();
            return Err(Error::RankDeficient {
                rank: 6 - unexcited.len(),
                pairs: self.n,
                unexcited: dirs.join(" "),
            });
        }
        // W = Cyx (Cxx + ridge·n·I)⁻¹ via the eigen-decomposition.
        let mut inv_diag = Vec6::zeros();
        for i in 0..6 {
            let l = eig.eigenvalues[i].max(0.0) + ridge * n;
            inv_diag[i] = if l > 0.0 { 1.0 / l } else { 0.0 };
        }
        let v = &eig.eigenvectors;
        let cxx_inv = v * Mat6::from_diagonal(&inv_diag) * v.transpose();
        let w = self.cyx * cxx_inv;
        let b = self.mean_y - w * self.mean_x;
        // Residual covariance for any W: Cyy − W Cxy − Cyx Wᵀ + W Cxx Wᵀ.
        let res = self.cyy - w * self.cyx.transpose() - self.cyx * w.transpose()
            + w * self.cxx * w.transpose();
        let rmse = res.diagonal().map(|v| (v.max(0.0) / n).sqrt());
        // Augmented information inverse: [[Cxx + n x̄x̄ᵀ, n x̄], [n x̄ᵀ, n]]⁻¹ in
        // closed form (Schur complement), using the regularised Cxx inverse.
        let mut info_inv = Mat7::zeros();
        let m = cxx_inv * self.mean_x;
        info_inv.fixed_view_mut::<6, 6>(0, 0).copy_from(&cxx_inv);
        info_inv.fixed_view_mut::<6, 1>(0, 6).copy_from(&(-m));
        info_inv
            .fixed_view_mut::<1, 6>(6, 0)
            .copy_from(&(-m.transpose()));
        info_inv[(6, 6)] = 1.0 / n + self.mean_x.dot(&m);
        let finite = w.iter().chain(b.iter()).chain(info_inv.iter());
        if !finite.copied().all(f64::is_finite) {
            return Err(Error::NonFinite {
                what: "calibration fit (the pairs or the ridge term overflow it)",
            });
        }
        let mut excitation = eig.eigenvalues / n;
        excitation.as_mut_slice().sort_by(f64::total_cmp);
        Ok(CalibrationFit {
            w,
            b,
            pairs: self.n,
            rejected: self.rejected,
            rmse,
            excitation,
            information_inverse: info_inv,
        })
    }
}

/// Counters the adapter keeps about its online updates.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct AdapterStats {
    /// Updates applied since the last reset.
    pub updates: u64,
    /// Observations skipped because a component was NaN or infinite.
    pub skipped_non_finite: u64,
    /// Observations skipped as outliers (norm above `max_obs_norm`).
    pub skipped_outlier: u64,
    /// Updates not applied because their error was non-finite or absurd.
    pub rolled_back: u64,
    /// Commands clipped by the adapter's limits.
    pub clipped: u64,
}

/// What [`ActionAdapter::observe`] did with an observation.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ObserveOutcome {
    /// The parameters were updated.
    Updated,
    /// The update rule is [`UpdateRule::Frozen`].
    Frozen,
    /// Skipped: a non-finite component.
    SkippedNonFinite,
    /// Skipped: an outlier observation.
    SkippedOutlier,
    /// Not applied: the prediction error was non-finite or absurdly large
    /// (it would have made `W` or `b` non-finite).
    RolledBack,
}

/// The Action Adapter for one robot (see the module docs).
///
/// ```
/// use space_core::{ActionAdapter, AdapterParams, Vec6, Mat6};
/// let params = AdapterParams::default().check()?;
/// // A robot that achieves half of every command: W = 2 I.
/// let mut adapter = ActionAdapter::new(Mat6::identity() * 2.0, Vec6::zeros(), params);
/// let target = Vec6::new(0.01, 0.0, 0.0, 0.0, 0.0, 0.0);
/// let u = adapter.command(&target);
/// assert!((u[0] - 0.02).abs() < 1e-15);
/// // After executing u the arm moved 0.01: the prediction was right, no change.
/// adapter.observe(&target, &u);
/// assert!((adapter.w()[(0, 0)] - 2.0).abs() < 1e-15);
/// # Ok::<(), space_core::Error>(())
/// ```
///
/// Saved and loaded as JSON through [`AdapterFile`] (format 2; `to_json`,
/// `save` write one without provenance).
#[derive(Clone, Debug, PartialEq)]
pub struct ActionAdapter {
    w0: Mat6,
    b0: Vec6,
    w: Mat6,
    b: Vec6,
    p0: Mat7,
    p: Mat7,
    params: ValidAdapterParams,
    stats: AdapterStats,
}

impl ActionAdapter {
    /// An adapter starting from `W0 = w0`, `b0 = b0`.
    pub fn new(w0: Mat6, b0: Vec6, params: ValidAdapterParams) -> Self {
        let c = match params.get().update {
            UpdateRule::Rls {
                initial_covariance, ..
            } => initial_covariance,
            _ => 1.0,
        };
        let p0 = Mat7::identity() * c;
        Self {
            w0,
            b0,
            w: w0,
            b: b0,
            p0,
            p: p0,
            params,
            stats: AdapterStats::default(),
        }
    }

    /// `W = I`, `b = 0`: the "online only" ablation's starting point, and what
    /// a Δp policy sent raw amounts to.
    pub fn identity(params: ValidAdapterParams) -> Self {
        Self::new(Mat6::identity(), Vec6::zeros(), params)
    }

    /// Start from a calibration fit. RLS starts from the fit's information:
    /// `P0` is [`CalibrationFit::information_inverse`] (the inverse of the
    /// calibration pairs' `Σ [Δp;1][Δp;1]ᵀ`, regularised by the fit's ridge
    /// term), scaled down to `max_covariance_trace` if its trace is larger,
    /// so the online update continues the least-squares fit as if the
    /// calibration pairs had been the first observations.
    pub fn from_fit(fit: &CalibrationFit, params: ValidAdapterParams) -> Self {
        let mut a = Self::new(fit.w, fit.b, params);
        if let UpdateRule::Rls {
            max_covariance_trace,
            ..
        } = params.get().update
        {
            let mut p0 = fit.information_inverse;
            let tr = p0.trace();
            if tr > max_covariance_trace {
                p0 *= max_covariance_trace / tr;
            }
            a.p0 = p0;
            a.p = a.p0;
        }
        a
    }

    /// Fit `W0, b0` from `(Δp, u)` calibration pairs (achieved delta, executed
    /// command) with the params' ridge term, and build the adapter.
    pub fn calibrate<'a, I>(pairs: I, params: ValidAdapterParams) -> Result<(Self, CalibrationFit)>
    where
        I: IntoIterator<Item = (&'a Vec6, &'a Vec6)>,
    {
        let mut ls = LeastSquares::new();
        for (d, u) in pairs {
            ls.push(d, u);
        }
        let fit = ls.fit(params.get().ridge)?;
        Ok((Self::from_fit(&fit, params), fit))
    }

    /// The command for a desired state delta, `û = W Δp_target + b`, clipped
    /// by the adapter's limits. A non-finite target gives a zero command.
    #[inline]
    pub fn command(&mut self, target: &Vec6) -> Vec6 {
        let u = self.command_unclipped(target);
        let limits = self.params.get().limits;
        let (out, clipped) = limits.clamp_report(&u);
        self.stats.clipped += u64::from(clipped);
        out
    }

    /// `W Δp_target + b` without the clip.
    #[inline]
    pub fn command_unclipped(&self, target: &Vec6) -> Vec6 {
        self.w * target + self.b
    }

    /// Online update after one executed tick from the observed delta
    /// `delta_obs = p_{t+1} ⊖ p_t` and the command the arm *executed*.
    ///
    /// Skips (and counts) non-finite or outlier inputs; an update whose error
    /// is non-finite or absurdly large (norm > 1e100), or whose new `W`, `b`
    /// or RLS covariance would not be finite (or hold entries so large,
    /// ≳ 1e307, that their sum overflows), is not applied and is counted as
    /// rolled back, so `W` and `b` stay finite under any input.
    #[inline]
    pub fn observe(&mut self, delta_obs: &Vec6, executed: &Vec6) -> ObserveOutcome {
        let params = self.params.get();
        let update = params.update;
        if matches!(update, UpdateRule::Frozen) {
            return ObserveOutcome::Frozen;
        }
        let max2 = params.max_obs_norm * params.max_obs_norm;
        let (n_obs, n_exec) = (delta_obs.norm_squared(), executed.norm_squared());
        // One comparison for the common case: NaN fails `<=`, and ±inf
        // gives an infinite or NaN square.
        if !(n_obs <= max2 && n_exec <= max2) {
            // Slow path: non-finite input, or an outlier (a finite but huge
            // vector may overflow its square).
            let all_finite = delta_obs
                .iter()
                .chain(executed.iter())
                .all(|v| v.is_finite());
            if all_finite {
                self.stats.skipped_outlier += 1;
                return ObserveOutcome::SkippedOutlier;
            }
            self.stats.skipped_non_finite += 1;
            return ObserveOutcome::SkippedNonFinite;
        }
        let e = self.w * delta_obs + self.b - executed;
        // |e| ≤ 1e100 as one dot product: NaN and ±inf fail `<=`, and so
        // does a square that overflows
        let e2 = e.norm_squared();
        if e2.is_nan() || e2 > 1e200 {
            self.stats.rolled_back += 1;
            return ObserveOutcome::RolledBack;
        }
        // The update is computed on copies and committed only if all of it
        // is finite: a huge gain (e.g. RLS with a tiny forgetting factor)
        // must not overflow `W`, `b` or `P`. LMS and NLMS leave `P` alone,
        // so only RLS copies and checks it.
        let (mut w, mut b) = (self.w, self.b);
        let p = match update {
            UpdateRule::Frozen => return ObserveOutcome::Frozen,
            UpdateRule::Lms { mu } => {
                w.ger(-mu, &e, delta_obs, 1.0);
                b.axpy(-mu, &e, 1.0);
                None
            }
            UpdateRule::Nlms { mu, eps } => {
                let k = mu / (eps + n_obs + 1.0);
                w.ger(-k, &e, delta_obs, 1.0);
                b.axpy(-k, &e, 1.0);
                None
            }
            UpdateRule::Rls {
                forgetting,
                max_covariance_trace,
                ..
            } => {
                let mut p = self.p;
                let x = Vec7::from([
                    delta_obs[0],
                    delta_obs[1],
                    delta_obs[2],
                    delta_obs[3],
                    delta_obs[4],
                    delta_obs[5],
                    1.0,
                ]);
                let px = p * x;
                let denom = forgetting + x.dot(&px);
                if !(denom.is_finite() && denom > 0.0) {
                    self.stats.rolled_back += 1;
                    return ObserveOutcome::RolledBack;
                }
                let k = px / denom;
                // Θ = [W b] ← Θ − e kᵀ
                w.ger(-1.0, &e, &k.fixed_rows::<6>(0), 1.0);
                b.axpy(-k[6], &e, 1.0);
                // P ← (P − k (P x)ᵀ) / λ, kept symmetric; bounded trace.
                p.ger(-1.0, &k, &px, 1.0);
                p = (p + p.transpose()) * (0.5 / forgetting);
                let tr = p.trace();
                if tr > max_covariance_trace {
                    p *= max_covariance_trace / tr;
                }
                Some(p)
            }
        };
        let finite = sums_finite(w.column_iter(), *b.as_ref())
            && p.as_ref()
                .is_none_or(|p| sums_finite(p.column_iter(), [0.0; 7]));
        if !finite {
            self.stats.rolled_back += 1;
            return ObserveOutcome::RolledBack;
        }
        (self.w, self.b) = (w, b);
        if let Some(p) = p {
            self.p = p;
        }
        self.stats.updates += 1;
        ObserveOutcome::Updated
    }

    /// Back to `W0, b0` (and the initial RLS covariance), bit for bit; the
    /// statistics restart from zero.
    pub fn reset(&mut self) {
        self.w = self.w0;
        self.b = self.b0;
        self.p = self.p0;
        self.stats = AdapterStats::default();
    }

    /// Replace the starting point `W0, b0` (e.g. after recalibration) and reset.
    pub fn set_initial(&mut self, w0: Mat6, b0: Vec6) {
        self.w0 = w0;
        self.b0 = b0;
        self.reset();
    }

    /// Set the command limits; refuses non-positive or non-finite limits.
    pub fn set_limits(&mut self, limits: CommandLimits) -> Result<()> {
        limits.validate()?;
        self.params.0.limits = limits;
        Ok(())
    }

    /// Set the command limits, clamping each into [1e-6, 10] (m or rad);
    /// a non-finite limit keeps the current value.
    pub fn set_limits_clamped(&mut self, limits: CommandLimits) {
        let cur = self.params.0.limits;
        let fix = |v: f64, old: f64| {
            if v.is_finite() {
                v.clamp(1e-6, 10.0)
            } else {
                old
            }
        };
        self.params.0.limits = CommandLimits {
            lin_max: fix(limits.lin_max, cur.lin_max),
            ang_max: fix(limits.ang_max, cur.ang_max),
        };
    }

    /// Set the command limits without validation (hot loops with known-good values).
    pub fn set_limits_unchecked(&mut self, limits: CommandLimits) {
        self.params.0.limits = limits;
    }

    /// Current `W`.
    pub fn w(&self) -> &Mat6 {
        &self.w
    }

    /// Current `b`, `[m; rad]`, base frame.
    pub fn b(&self) -> &Vec6 {
        &self.b
    }

    /// Starting `W0`.
    pub fn w0(&self) -> &Mat6 {
        &self.w0
    }

    /// Starting `b0`.
    pub fn b0(&self) -> &Vec6 {
        &self.b0
    }

    /// The validated parameters.
    pub fn params(&self) -> &AdapterParams {
        self.params.get()
    }

    /// Update counters since the last reset.
    pub fn stats(&self) -> &AdapterStats {
        &self.stats
    }

    /// The state as format-2 JSON without provenance (see [`AdapterFile`]
    /// for a file that records where the adapter was calibrated).
    pub fn to_json(&self) -> Result<String> {
        AdapterFile::new(self.clone(), None).to_json()
    }

    /// An adapter from format-2 or format-1 JSON (its provenance, if any,
    /// is dropped: [`AdapterFile::from_json`] keeps it); the parameters are
    /// validated again.
    pub fn from_json(s: &str) -> Result<Self> {
        AdapterFile::from_json(s).map(AdapterFile::into_adapter)
    }

    /// Save as format-2 JSON without provenance, atomically (temp file +
    /// rename); [`AdapterFile::save`] records the provenance too.
    pub fn save(&self, path: &Path) -> Result<()> {
        AdapterFile::new(self.clone(), None).save(path)
    }

    /// Load from a JSON file (format 2 or 1), dropping its provenance;
    /// [`AdapterFile::load`] keeps it, and a consumer that can check the
    /// setup should use that.
    pub fn load(path: &Path) -> Result<Self> {
        AdapterFile::load(path).map(AdapterFile::into_adapter)
    }
}

/// Whether the sum of `columns` and `start` is finite: a NaN or infinite
/// entry anywhere makes it non-finite (NaN and ±inf propagate through
/// addition), so this checks every entry with one vector addition per
/// column instead of a branch per entry. It also fails for finite entries so
/// large (≳ 1e307) that their sum overflows, which the adapter then treats
/// like a non-finite update (rolled back), as it should such a state.
#[inline]
fn sums_finite<'a, const R: usize>(
    columns: impl Iterator<
        Item = nalgebra::Matrix<
            f64,
            nalgebra::Const<R>,
            nalgebra::U1,
            nalgebra::ViewStorage<
                'a,
                f64,
                nalgebra::Const<R>,
                nalgebra::U1,
                nalgebra::U1,
                nalgebra::Const<R>,
            >,
        >,
    >,
    start: [f64; R],
) -> bool {
    let mut acc = nalgebra::SVector::<f64, R>::from(start);
    for c in columns {
        acc += c;
    }
    acc.sum().is_finite()
}

#[cfg(test)]
mod tests;
