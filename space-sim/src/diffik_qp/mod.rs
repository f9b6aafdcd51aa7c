//! Differential inverse kinematics as a small box-constrained QP (the UR5 controller's
//! 125 Hz layer, docs/controllers.md).
//!
//! Each controller tick of length `dt` (default 0.008 s, the CB3's 125 Hz) solves
//!
//! ```text
//! minimise    |W_x (J dq − dx)|² + λ |dq|²
//! subject to  q_min + margin ≤ q + dq ≤ q_max − margin
//!             |dq_i| ≤ qd_max_i · dt
//! ```
//!
//! where `J` is the 6×n TCP Jacobian in the base frame (rows `[linear; angular]`), `dx` the
//! Cartesian error to close this tick (`[m; rad]`, base frame), and
//! `W_x = diag(w_p, w_p, w_p, w_o, w_o, w_o)`. Both constraints are per-joint bounds, so
//! the feasible set is a box `lo ≤ dq ≤ hi`.
//!
//! Solution path, in order:
//! 1. Inputs are validated (shapes, finiteness, limits); invalid input is an error.
//! 2. If a joint sits outside its margined limits by more than one tick of motion, the box
//!    is empty: the step falls back to a clipped damped-least-squares (DLS) step that moves
//!    that joint back toward its range at full speed ([`DiffIkStatus::Infeasible`]).
//! 3. If the unconstrained minimiser `(JᵀW²J + λI)⁻¹ JᵀW² dx` lies inside the box it is the
//!    QP's exact solution and is returned without calling the solver (can be disabled with
//!    [`DiffIkParams::shortcut_unconstrained`]).
//! 4. Otherwise `clarabel` solves the QP (scaled so that the box is within `[−1, 1]`), and
//!    its active set is *polished*: the free joints are re-solved exactly by Cholesky with
//!    the active joints fixed on their bounds, and the result is kept only if it passes the
//!    KKT check. A failed solve falls back to the clipped DLS step
//!    ([`DiffIkStatus::SolverFailed`]).
//!
//! The returned step is always finite and inside the (repaired) box; nothing here panics on
//! any input.
//!
//! Allocation: all problem buffers and the clarabel solver (KKT pattern, symbolic
//! factorisation) are built once in [`DiffIkQp::new`]; a solve only overwrites values
//! through clarabel's `update_P`/`update_q`/`update_b`. Measured (benches/diffik_qp.rs,
//! counting allocator): the shortcut path allocates nothing; a clarabel solve makes one heap
//! allocation of 404 B inside clarabel 0.11 (apparently its timer map: `Timers` clears and
//! re-creates nested sub-timer tables each `solve()`), nothing else.
//!
//! Layout: this module holds the solver and its result types; `params` the
//! settings ([`DiffIkParams`]) and joint limits ([`DiffIkLimits`]); `solve`
//! the steps of [`DiffIkQp::solve`] (validate, assemble, the DLS shortcut,
//! clarabel, polish, finish); `dense` the small dense linear algebra
//! (Cholesky on an index subset, active-set polishing, the clipped DLS
//! fallback). Errors are the crate's [`crate::Error`] (its
//! dimension, finiteness, limit and solver variants).

// Small dense linear algebra over several parallel fixed-size arrays: index loops are the
// clearest form here.
#![allow(clippy::needless_range_loop)]

use clarabel::algebra::CscMatrix;
use clarabel::solver::{DefaultSettings, DefaultSettingsBuilder, DefaultSolver, NonnegativeConeT};

use crate::{Error, Result};

mod dense;
mod params;
mod solve;
#[cfg(test)]
mod tests;

pub use params::{DiffIkLimits, DiffIkParams};

/// Largest joint count the solver supports (the FR3 has 7, the UR5 6).
pub const MAX_JOINTS: usize = 7;

/// Box width (in the solver's scaled units, where the box fits in `[−1, 1]`) below which a
/// joint's bounds are widened before clarabel sees them, so that the interior-point method
/// always has a strict interior. The polished/clipped result still respects the true box.
const MIN_SCALED_WIDTH: f64 = 1e-7;

/// Relative tolerance of the KKT check that accepts a polished solution.
const POLISH_TOL: f64 = 1e-9;

/// Outcome class of one solve.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DiffIkStatus {
    /// The QP optimum (unconstrained shortcut, KKT-verified polish, or clarabel `Solved`).
    Solved,
    /// Clarabel reported reduced accuracy (`AlmostSolved`) and polishing did not verify;
    /// the step is clarabel's, clipped into the box.
    SolvedInaccurate,
    /// The box was empty (a joint beyond its margined limit by more than one tick of
    /// motion); the step is the clipped DLS fallback, which drives such joints back toward
    /// their range at full speed.
    Infeasible,
    /// Clarabel did not converge (iteration limit, numerical error, …); the step is the
    /// clipped DLS fallback.
    SolverFailed,
}

impl DiffIkStatus {
    /// Whether the step is the clipped-DLS fallback rather than a QP solution.
    pub fn is_fallback(self) -> bool {
        matches!(self, Self::Infeasible | Self::SolverFailed)
    }
}

/// Which computation produced the step.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
#[non_exhaustive]
pub enum DiffIkMethod {
    /// Closed-form DLS minimiser, feasible as is (no solver call).
    Unconstrained,
    /// Clarabel's active set, re-solved exactly and KKT-verified.
    QpPolished,
    /// Clarabel's primal solution, clipped into the box.
    Qp,
    /// DLS step scaled to the velocity bounds and clipped into the (repaired) box.
    ClippedDls,
}

/// Result of [`DiffIkQp::solve`]. `Copy`, no heap data.
#[derive(Debug, Clone, Copy, PartialEq)]
#[must_use]
pub struct DiffIkSolution {
    dq: [f64; MAX_JOINTS],
    n: usize,
    /// Outcome class.
    pub status: DiffIkStatus,
    /// What produced the step.
    pub method: DiffIkMethod,
    /// Clarabel interior-point iterations (iterations); 0 when clarabel was not called.
    pub iterations: u32,
    /// Joints whose step lies on a lower or upper bound (within 1e-12 rad).
    pub active_bounds: usize,
    /// Weighted Cartesian residual `|W_x (J dq − dx)|` (dimensionless).
    pub residual: f64,
}

impl DiffIkSolution {
    /// The joint step `dq` (rad), one entry per joint.
    pub fn dq(&self) -> &[f64] {
        &self.dq[..self.n]
    }
}

/// Differential-IK QP solver for a fixed joint count, built once and reused every tick.
pub struct DiffIkQp {
    n: usize,
    params: DiffIkParams,
    solver: DefaultSolver<f64>,
    /// Values of the upper triangle of P, CSC column-major order (n(n+1)/2 entries).
    p_nz: Vec<f64>,
    /// Linear cost (n).
    q_lin: Vec<f64>,
    /// Constraint right-hand side `[hi; −lo]` (2n).
    b: Vec<f64>,
}

impl std::fmt::Debug for DiffIkQp {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("DiffIkQp")
            .field("n", &self.n)
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

/// A clarabel failure (a bug in this module).
fn solver_error(reason: &'static str) -> Error {
    Error::QpSolver { reason }
}

impl DiffIkQp {
    /// Builds the solver for `n` joints (1..=[`MAX_JOINTS`]): validates `params`, lays out
    /// the dense upper-triangular P and the constant `A = [I; −I]` in CSC form, and lets
    /// clarabel do its symbolic setup once.
    pub fn new(n: usize, params: DiffIkParams) -> Result<Self> {
        if n == 0 || n > MAX_JOINTS {
            return Err(Error::InvalidJointCount { count: n });
        }
        params.check()?;

        // P: dense upper triangle, column-major; placeholder values = identity. Explicit
        // zeros are kept (input_sparse_dropzeros = false) so the pattern stays dense and
        // updatable.
        let mut colptr = Vec::with_capacity(n + 1);
        let mut rowval = Vec::with_capacity(n * (n + 1) / 2);
        let mut p_nz = Vec::with_capacity(n * (n + 1) / 2);
        colptr.push(0);
        for col in 0..n {
            for row in 0..=col {
                rowval.push(row);
                p_nz.push(if row == col { 1.0 } else { 0.0 });
            }
            colptr.push(rowval.len());
        }
        let p = CscMatrix::new(n, n, colptr, rowval, p_nz.clone());

        // A = [I; −I] (2n × n): rows 0..n give dq ≤ hi, rows n..2n give −dq ≤ −lo.
        let a_colptr: Vec<usize> = (0..=n).map(|c| 2 * c).collect();
        let a_rowval: Vec<usize> = (0..n).flat_map(|c| [c, n + c]).collect();
        let a_nz: Vec<f64> = (0..n).flat_map(|_| [1.0, -1.0]).collect();
        let a = CscMatrix::new(2 * n, n, a_colptr, a_rowval, a_nz);
        if p.check_format().is_err() || a.check_format().is_err() {
            return Err(solver_error("malformed CSC setup"));
        }

        let q_lin = vec![0.0; n];
        let b = vec![1.0; 2 * n];
        let cones = [NonnegativeConeT(2 * n)];
        let settings = Self::settings(&params)?;
        let solver = DefaultSolver::new(&p, &q_lin, &a, &b, &cones, settings)
            .map_err(|_| solver_error("problem setup rejected"))?;
        if !solver.is_data_update_allowed() {
            return Err(solver_error("data updates not allowed"));
        }
        Ok(Self {
            n,
            params,
            solver,
            p_nz,
            q_lin,
            b,
        })
    }

    fn settings(params: &DiffIkParams) -> Result<DefaultSettings<f64>> {
        DefaultSettingsBuilder::default()
            .verbose(false)
            .max_iter(params.max_iter)
            .tol_gap_abs(params.tol_gap_abs)
            .tol_gap_rel(params.tol_gap_rel)
            .tol_feas(params.tol_feas)
            // Data updates are refused once presolve or zero-dropping changed the problem.
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            // Equilibration is computed once at setup and re-applied to updated data; we
            // scale the problem ourselves per solve instead (box within [-1, 1]).
            .equilibrate_enable(false)
            .direct_solve_method("qdldl".to_string())
            .max_threads(1)
            .build()
            .map_err(|_| solver_error("settings rejected"))
    }

    /// Joint count this solver was built for.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The parameters this solver was built with.
    pub fn params(&self) -> &DiffIkParams {
        &self.params
    }
}
