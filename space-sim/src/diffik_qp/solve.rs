//! One tick of [`DiffIkQp::solve`] in named steps, in the order they run: check the
//! inputs' shapes and copy them into fixed-size arrays, validate them, assemble the weighted normal equations and the box, the closed-form DLS step
//! (returned as is when it fits the box), clarabel on the scaled QP, polishing its active
//! set, and packing the result (clipped into the box, with its residual).

// Index loops over several parallel fixed-size arrays are the clearest form here.
#![allow(clippy::needless_range_loop)]

use clarabel::solver::{IPSolver, SolverStatus};
use nalgebra::{Dim, Matrix, RawStorage};

use super::dense::{chol_solve, clipped_dls, polish, Square};
use super::{
    solver_error, DiffIkLimits, DiffIkMethod, DiffIkParams, DiffIkQp, DiffIkSolution, DiffIkStatus,
    MAX_JOINTS, MIN_SCALED_WIDTH,
};
use crate::{Error, Result};

/// The weighted problem of one tick (entries past the joint count are 0).
struct Tick {
    /// `W_x J` (6 × n).
    jw: [[f64; MAX_JOINTS]; 6],
    /// `W_x dx`.
    dxw: [f64; 6],
    /// `H = JᵀW²J + λI`.
    h: Square,
    /// `g = JᵀW² dx`.
    g: [f64; MAX_JOINTS],
    /// The box `lo ≤ dq ≤ hi`, rad (repaired where it was empty).
    lo: [f64; MAX_JOINTS],
    hi: [f64; MAX_JOINTS],
    /// Whether some joint's box was empty (beyond its limit by more than a tick).
    empty_box: bool,
}

/// The closed-form DLS minimiser `u = H⁻¹ g`, and whether the solve succeeded.
struct Dls {
    u: [f64; MAX_JOINTS],
    ok: bool,
}

fn mismatch(what: &'static str, expected: usize, got: usize) -> Error {
    Error::DimensionMismatch {
        what,
        expected,
        got,
    }
}

/// The Jacobian (6 × n, row-major, zero past `n`) and `dx` as fixed-size arrays.
type Inputs = ([[f64; MAX_JOINTS]; 6], [f64; 6]);

/// Checks the limits (with the margin) and that every input is finite; the first
/// non-finite entry is named by its flat index (column-major for the Jacobian).
fn validate(
    n: usize,
    p: &DiffIkParams,
    (jacobian, dx): &Inputs,
    q: &[f64],
    limits: &DiffIkLimits,
) -> Result<()> {
    limits.check(p.limit_margin)?;
    let non_finite = |what, index| Err(Error::NonFinite { what, index });
    let mut column_major = (0..n).flat_map(|c| (0..6).map(move |r| jacobian[r][c]));
    if let Some(index) = column_major.position(|v| !v.is_finite()) {
        return non_finite("jacobian", index);
    }
    if let Some(index) = dx.iter().position(|v| !v.is_finite()) {
        return non_finite("dx", index);
    }
    if let Some(index) = q.iter().position(|v| !v.is_finite()) {
        return non_finite("q", index);
    }
    Ok(())
}

/// The normal equations `H = JᵀW²J + λI`, `g = JᵀW² dx` (an overflow is an error), and
/// the box from the position limits (with the margin) and one tick of the speed limits.
fn assemble(
    n: usize,
    p: &DiffIkParams,
    (jacobian, dx): &Inputs,
    q: &[f64],
    limits: &DiffIkLimits,
) -> Result<Tick> {
    let w = [
        p.position_weight,
        p.position_weight,
        p.position_weight,
        p.orientation_weight,
        p.orientation_weight,
        p.orientation_weight,
    ];
    let mut jw = [[0.0; MAX_JOINTS]; 6];
    let mut dxw = [0.0; 6];
    for r in 0..6 {
        dxw[r] = w[r] * dx[r];
        for c in 0..n {
            jw[r][c] = w[r] * jacobian[r][c];
        }
    }
    let mut h: Square = [[0.0; MAX_JOINTS]; MAX_JOINTS];
    let mut g = [0.0; MAX_JOINTS];
    for i in 0..n {
        for j in i..n {
            let mut s = 0.0;
            for row in &jw {
                s += row[i] * row[j];
            }
            h[i][j] = s;
            h[j][i] = s;
        }
        h[i][i] += p.damping;
        let mut s = 0.0;
        for r in 0..6 {
            s += jw[r][i] * dxw[r];
        }
        g[i] = s;
    }
    if h[..n]
        .iter()
        .any(|row| row[..n].iter().any(|v| !v.is_finite()))
        || g[..n].iter().any(|v| !v.is_finite())
    {
        return Err(Error::Overflow {
            what: "normal equations",
        });
    }
    let (lo, hi, empty_box) = joint_box(n, p, q, limits);
    Ok(Tick {
        jw,
        dxw,
        h,
        g,
        lo,
        hi,
        empty_box,
    })
}

/// The box `lo ≤ dq ≤ hi` (rad) and whether a joint's was empty: such a joint beyond its
/// limit by more than one tick heads back at full speed.
fn joint_box(
    n: usize,
    p: &DiffIkParams,
    q: &[f64],
    limits: &DiffIkLimits,
) -> ([f64; MAX_JOINTS], [f64; MAX_JOINTS], bool) {
    let mut lo = [0.0; MAX_JOINTS];
    let mut hi = [0.0; MAX_JOINTS];
    let mut empty_box = false;
    for i in 0..n {
        let v = limits.qd_max[i] * p.dt;
        let pos_lo = limits.q_min[i] + p.limit_margin - q[i];
        let pos_hi = limits.q_max[i] - p.limit_margin - q[i];
        lo[i] = pos_lo.max(-v);
        hi[i] = pos_hi.min(v);
        // (No NaN can reach here: inputs and limits were checked above.)
        if lo[i] > hi[i] {
            // Beyond a limit by more than one tick: head back at full speed.
            empty_box = true;
            let back = if pos_lo > v { v } else { -v };
            lo[i] = back;
            hi[i] = back;
        }
    }
    (lo, hi, empty_box)
}

impl Tick {
    /// The closed-form DLS minimiser.
    fn dls(&self, n: usize) -> Dls {
        let all: [usize; MAX_JOINTS] = [0, 1, 2, 3, 4, 5, 6];
        let mut u = self.g;
        let ok =
            chol_solve(&self.h, &all[..n], &mut u[..n]) && u[..n].iter().all(|v| v.is_finite());
        Dls { u, ok }
    }

    /// Scales `dx` (through `g`) and the DLS step down uniformly until the step fits the
    /// speed limits ([`DiffIkParams::preserve_direction`]).
    fn preserve_direction(&mut self, dls: &mut Dls, limits: &DiffIkLimits, dt: f64, n: usize) {
        let u = &mut dls.u;
        let over = (0..n).fold(1.0_f64, |m, i| m.max(u[i].abs() / (limits.qd_max[i] * dt)));
        if over > 1.0 {
            for i in 0..n {
                let v = limits.qd_max[i] * dt;
                u[i] = (u[i] / over).clamp(-v, v);
                self.g[i] /= over;
            }
        }
    }

    /// Whether `dq` lies in the box.
    fn contains(&self, dq: &[f64; MAX_JOINTS], n: usize) -> bool {
        (0..n).all(|i| self.lo[i] <= dq[i] && dq[i] <= self.hi[i])
    }
}

impl DiffIkQp {
    /// Solves one tick.
    ///
    /// * `jacobian`: 6×n TCP Jacobian in the base frame, rows `[linear (m/rad); angular
    ///   (rad/rad)]`; any nalgebra matrix (static, dynamic or a view).
    /// * `dx`: the 6-vector `[m; rad]` of Cartesian error to close this tick (base frame).
    /// * `q`: current joint positions (rad) (n).
    /// * `limits`: joint limits (n joints); checked with [`DiffIkParams::limit_margin`].
    ///
    /// Errors on shape mismatch, non-finite input or invalid limits; otherwise always
    /// returns a finite step inside the box (see [`DiffIkStatus`]).
    pub fn solve<R1, C1, S1, R2, C2, S2>(
        &mut self,
        jacobian: &Matrix<f64, R1, C1, S1>,
        dx: &Matrix<f64, R2, C2, S2>,
        q: &[f64],
        limits: &DiffIkLimits,
    ) -> Result<DiffIkSolution>
    where
        R1: Dim,
        C1: Dim,
        S1: RawStorage<f64, R1, C1>,
        R2: Dim,
        C2: Dim,
        S2: RawStorage<f64, R2, C2>,
    {
        let (n, p) = (self.n, &self.params);
        if jacobian.nrows() != 6 {
            return Err(mismatch("jacobian rows", 6, jacobian.nrows()));
        }
        if jacobian.ncols() != n {
            return Err(mismatch("jacobian columns", n, jacobian.ncols()));
        }
        if dx.len() != 6 {
            return Err(mismatch("dx", 6, dx.len()));
        }
        if q.len() != n {
            return Err(mismatch("q", n, q.len()));
        }
        if limits.n() != n {
            return Err(mismatch("limits", n, limits.n()));
        }
        let inputs: Inputs = (
            std::array::from_fn(|r| {
                std::array::from_fn(|c| if c < n { jacobian[(r, c)] } else { 0.0 })
            }),
            std::array::from_fn(|r| dx[r]),
        );
        validate(n, p, &inputs, q, limits)?;
        let mut tick = assemble(n, p, &inputs, q, limits)?;
        let mut dls = tick.dls(n);
        if tick.empty_box {
            let dq = clipped_dls(&dls.u, dls.ok, limits, p.dt, &tick.lo, &tick.hi, n);
            let (status, method) = (DiffIkStatus::Infeasible, DiffIkMethod::ClippedDls);
            return Ok(self.finish(dq, status, method, 0, &tick));
        }
        if p.preserve_direction && dls.ok {
            tick.preserve_direction(&mut dls, limits, p.dt, n);
        }
        if p.shortcut_unconstrained && dls.ok && tick.contains(&dls.u, n) {
            let (status, method) = (DiffIkStatus::Solved, DiffIkMethod::Unconstrained);
            return Ok(self.finish(dls.u, status, method, 0, &tick));
        }
        self.solve_qp(&tick, &dls, limits)
    }

    /// Loads the QP scaled by `σ` (`dq = σ y`, the box within `[−1, 1]`, degenerate boxes
    /// widened to [`MIN_SCALED_WIDTH`]) into clarabel; returns `σ`.
    fn load_scaled(&mut self, t: &Tick) -> Result<f64> {
        let n = self.n;
        let (lo, hi) = (&t.lo, &t.hi);
        let sigma = (0..n).fold(0.0_f64, |m, i| m.max(lo[i].abs()).max(hi[i].abs()));
        let sigma = if sigma > 0.0 { sigma } else { 1.0 };
        let mut k = 0;
        for col in 0..n {
            for row in 0..=col {
                self.p_nz[k] = t.h[row][col];
                k += 1;
            }
            self.q_lin[col] = -t.g[col] / sigma;
            let (mut ylo, mut yhi) = (lo[col] / sigma, hi[col] / sigma);
            if yhi - ylo < MIN_SCALED_WIDTH {
                let mid = 0.5 * (ylo + yhi);
                ylo = mid - 0.5 * MIN_SCALED_WIDTH;
                yhi = mid + 0.5 * MIN_SCALED_WIDTH;
            }
            self.b[col] = yhi;
            self.b[n + col] = -ylo;
        }
        self.solver
            .update_P(&self.p_nz)
            .and_then(|()| self.solver.update_q(&self.q_lin))
            .and_then(|()| self.solver.update_b(&self.b))
            .map_err(|_| solver_error("data update rejected"))?;
        Ok(sigma)
    }

    /// Clarabel on the scaled QP, then its active set polished; clarabel's own answer
    /// (clipped) if polishing does not verify, the clipped DLS step if clarabel failed.
    fn solve_qp(&mut self, t: &Tick, dls: &Dls, limits: &DiffIkLimits) -> Result<DiffIkSolution> {
        let sigma = self.load_scaled(t)?;
        self.solver.solve();
        let n = self.n;
        let sol = &self.solver.solution;
        let iterations = sol.iterations;
        let finite = sol
            .x
            .iter()
            .chain(&sol.z)
            .chain(&sol.s)
            .all(|v| v.is_finite());
        if finite && self.params.polish {
            if let Some(dq) = self.polish_active_set(t, sigma) {
                let (status, method) = (DiffIkStatus::Solved, DiffIkMethod::QpPolished);
                return Ok(self.finish(dq, status, method, iterations, t));
            }
        }
        let status = match sol.status {
            SolverStatus::Solved if finite => DiffIkStatus::Solved,
            SolverStatus::AlmostSolved if finite => DiffIkStatus::SolvedInaccurate,
            _ => DiffIkStatus::SolverFailed,
        };
        if status.is_fallback() {
            let dq = clipped_dls(&dls.u, dls.ok, limits, self.params.dt, &t.lo, &t.hi, n);
            return Ok(self.finish(dq, status, DiffIkMethod::ClippedDls, iterations, t));
        }
        let mut dq = [0.0; MAX_JOINTS];
        for i in 0..n {
            dq[i] = sol.x[i] * sigma;
        }
        Ok(self.finish(dq, status, DiffIkMethod::Qp, iterations, t))
    }

    /// Clarabel's active set (a bound whose dual exceeds its slack, or a degenerate box)
    /// re-solved exactly and KKT-checked by [`polish`].
    fn polish_active_set(&self, t: &Tick, sigma: f64) -> Option<[f64; MAX_JOINTS]> {
        let n = self.n;
        let sol = &self.solver.solution;
        let mut fixed = [None; MAX_JOINTS];
        for i in 0..n {
            let (z_up, s_up) = (sol.z[i], sol.s[i]);
            let (z_lo, s_lo) = (sol.z[n + i], sol.s[n + i]);
            if t.hi[i] - t.lo[i] < MIN_SCALED_WIDTH * sigma {
                fixed[i] = Some(0.5 * (t.lo[i] + t.hi[i]));
            } else if z_up > s_up {
                fixed[i] = Some(t.hi[i]);
            } else if z_lo > s_lo {
                fixed[i] = Some(t.lo[i]);
            }
        }
        polish(&t.h, &t.g, &mut fixed, &t.lo, &t.hi, sigma, n)
    }

    /// Clips into the box (exact bound guarantee), computes the residual, packs the result.
    fn finish(
        &self,
        mut dq: [f64; MAX_JOINTS],
        status: DiffIkStatus,
        method: DiffIkMethod,
        iterations: u32,
        t: &Tick,
    ) -> DiffIkSolution {
        let n = self.n;
        let (lo, hi) = (&t.lo, &t.hi);
        let mut active_bounds = 0;
        for i in 0..n {
            let v = if dq[i].is_finite() { dq[i] } else { 0.0 };
            dq[i] = v.clamp(lo[i], hi[i]);
            if dq[i] - lo[i] <= 1e-12 || hi[i] - dq[i] <= 1e-12 {
                active_bounds += 1;
            }
        }
        for v in &mut dq[n..] {
            *v = 0.0;
        }
        let mut r2 = 0.0;
        for r in 0..6 {
            let mut s = -t.dxw[r];
            for c in 0..n {
                s += t.jw[r][c] * dq[c];
            }
            r2 += s * s;
        }
        DiffIkSolution {
            dq,
            n,
            status,
            method,
            iterations,
            active_bounds,
            residual: r2.sqrt(),
        }
    }
}
