//! Small dense linear algebra of the differential-IK QP on fixed-size arrays (at most
//! [`MAX_JOINTS`] joints, no allocation): Cholesky solves on an index subset of `H`, exact
//! polishing of a guessed active set with its KKT check, and the clipped DLS fallback
//! step. Steps in rad, `H` and `g` in the units of the normal equations.

// Index loops over several parallel fixed-size arrays are the clearest form here.
#![allow(clippy::needless_range_loop)]

use super::{DiffIkLimits, MAX_JOINTS, MIN_SCALED_WIDTH, POLISH_TOL};

/// A dense `MAX_JOINTS × MAX_JOINTS` matrix (row-major), of which the leading `n × n` is
/// used.
pub(super) type Square = [[f64; MAX_JOINTS]; MAX_JOINTS];

/// DLS step scaled uniformly onto the velocity bounds (keeps its direction), then clipped
/// per joint into the box. Zero step if the DLS solve failed.
pub(super) fn clipped_dls(
    u: &[f64; MAX_JOINTS],
    dls_ok: bool,
    limits: &DiffIkLimits,
    dt: f64,
    lo: &[f64; MAX_JOINTS],
    hi: &[f64; MAX_JOINTS],
    n: usize,
) -> [f64; MAX_JOINTS] {
    let mut dq = [0.0; MAX_JOINTS];
    if dls_ok {
        let mut scale: f64 = 1.0;
        for i in 0..n {
            let v = limits.qd_max[i] * dt;
            if u[i].abs() > v {
                scale = scale.min(v / u[i].abs());
            }
        }
        for i in 0..n {
            dq[i] = u[i] * scale;
        }
    }
    for i in 0..n {
        dq[i] = dq[i].clamp(lo[i], hi[i]);
    }
    dq
}

/// Exact solve of the box QP from a guessed active set (`fixed[i] = Some(bound)`).
///
/// Each round solves `H_FF x_F = g_F − H_FA x_A` for the free joints and checks the KKT
/// conditions (free joints inside the box, gradient of the fixed joints of the sign that
/// keeps them on their bound) to a relative tolerance. Violations update the active set —
/// a free joint outside the box is fixed on the bound it crossed, a fixed joint whose
/// gradient pulls it inside is released — and the next round re-solves; clarabel's guess is
/// usually right or one change away (weakly active bounds). Returns `None` if no verified
/// point is found within `2n + 2` rounds.
pub(super) fn polish(
    h: &Square,
    g: &[f64; MAX_JOINTS],
    fixed: &mut [Option<f64>; MAX_JOINTS],
    lo: &[f64; MAX_JOINTS],
    hi: &[f64; MAX_JOINTS],
    sigma: f64,
    n: usize,
) -> Option<[f64; MAX_JOINTS]> {
    let tol_x = POLISH_TOL * sigma;
    let h_norm = (0..n).fold(0.0_f64, |m, i| {
        m.max(h[i][..n].iter().map(|v| v.abs()).sum())
    });
    let g_norm = g[..n].iter().fold(0.0_f64, |m, v| m.max(v.abs()));
    let tol_grad = POLISH_TOL * (g_norm + h_norm * sigma);
    for _round in 0..2 * n + 2 {
        let mut x = [0.0; MAX_JOINTS];
        let mut free = [0usize; MAX_JOINTS];
        let mut nf = 0;
        for i in 0..n {
            match fixed[i] {
                Some(v) => x[i] = v,
                None => {
                    free[nf] = i;
                    nf += 1;
                }
            }
        }
        if nf > 0 {
            let mut rhs = [0.0; MAX_JOINTS];
            for (k, &i) in free[..nf].iter().enumerate() {
                let mut s = g[i];
                for j in 0..n {
                    if fixed[j].is_some() {
                        s -= h[i][j] * x[j];
                    }
                }
                rhs[k] = s;
            }
            if !chol_solve(h, &free[..nf], &mut rhs[..nf]) {
                return None;
            }
            for (k, &i) in free[..nf].iter().enumerate() {
                x[i] = rhs[k];
            }
        }
        if x[..n].iter().any(|v| !v.is_finite()) {
            return None;
        }
        let mut changed = false;
        for i in 0..n {
            match fixed[i] {
                None => {
                    if x[i] > hi[i] + tol_x {
                        fixed[i] = Some(hi[i]);
                        changed = true;
                    } else if x[i] < lo[i] - tol_x {
                        fixed[i] = Some(lo[i]);
                        changed = true;
                    }
                }
                Some(v) => {
                    // Gradient of ½xᵀHx − gᵀx: at an upper bound it must be ≤ 0, at a lower
                    // bound ≥ 0. Degenerate boxes (lo ≈ hi) stay fixed either way.
                    if hi[i] - lo[i] < MIN_SCALED_WIDTH * sigma {
                        continue;
                    }
                    let grad: f64 = (0..n).map(|j| h[i][j] * x[j]).sum::<f64>() - g[i];
                    if (v == hi[i] && grad > tol_grad) || (v == lo[i] && grad < -tol_grad) {
                        fixed[i] = None;
                        changed = true;
                    }
                }
            }
        }
        if !changed {
            return Some(x);
        }
    }
    None
}

/// Solves `H[idx, idx] x = rhs` in place by Cholesky (`H` symmetric positive definite).
/// Returns `false` if a pivot is not positive.
pub(super) fn chol_solve(h: &Square, idx: &[usize], rhs: &mut [f64]) -> bool {
    let m = idx.len();
    let mut l: Square = [[0.0; MAX_JOINTS]; MAX_JOINTS];
    for i in 0..m {
        for j in 0..=i {
            let mut s = h[idx[i]][idx[j]];
            for k in 0..j {
                s -= l[i][k] * l[j][k];
            }
            if i == j {
                if s.is_nan() || s <= 0.0 {
                    return false;
                }
                l[i][i] = s.sqrt();
            } else {
                l[i][j] = s / l[j][j];
            }
        }
    }
    for i in 0..m {
        let mut s = rhs[i];
        for k in 0..i {
            s -= l[i][k] * rhs[k];
        }
        rhs[i] = s / l[i][i];
    }
    for i in (0..m).rev() {
        let mut s = rhs[i];
        for k in i + 1..m {
            s -= l[k][i] * rhs[k];
        }
        rhs[i] = s / l[i][i];
    }
    true
}
