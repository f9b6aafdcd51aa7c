//! Tests of the action adapter, one module per concept: the least-squares
//! fit ([`fit`]), the update rules and the observe/adapt cycle ([`update`]),
//! RLS started from a fit ([`rls`]) and the saved file ([`file`]). The
//! helpers shared by them are here.

use super::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal, Uniform};

fn rand_vec6(rng: &mut ChaCha8Rng, lin: f64, ang: f64) -> Vec6 {
    let n = Normal::new(0.0, 1.0).unwrap();
    let mut v = Vec6::zeros();
    for i in 0..6 {
        v[i] = n.sample(rng) * if i < 3 { lin } else { ang };
    }
    v
}

/// A well-conditioned "robot inverse": W = A⁻¹ for A near 0.5 I with coupling.
fn known_w_b(rng: &mut ChaCha8Rng) -> (Mat6, Vec6) {
    let u = Uniform::new(-0.3, 0.3).unwrap();
    let mut w = Mat6::identity() * 2.0;
    for r in 0..6 {
        for c in 0..6 {
            w[(r, c)] += u.sample(rng);
        }
    }
    let b = Vec6::new(0.001, -0.002, 0.01, 0.003, 0.0, -0.004);
    (w, b)
}

fn all_bits(a: &ActionAdapter) -> Vec<u64> {
    a.w0.iter()
        .chain(a.b0.iter())
        .chain(a.w.iter())
        .chain(a.b.iter())
        .chain(a.p0.iter())
        .chain(a.p.iter())
        .map(|v| v.to_bits())
        .collect()
}

mod file;
mod fit;
mod rls;
mod update;
