//! Mean/std normalisation of observations and actions, stored with the model.

use serde::{Deserialize, Serialize};

use crate::{Error, Result};

/// Per-feature affine normalisation `x̂ = (x − mean) / std`, with `std`
/// floored when fitted. Stored in the checkpoint's JSON (exact `f32` round trip).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Normalizer {
    /// Per-feature mean.
    pub mean: Vec<f32>,
    /// Per-feature standard deviation (already floored; all > 0).
    pub std: Vec<f32>,
}

impl Normalizer {
    /// The identity map (mean 0, std 1) for `dim` features.
    pub fn identity(dim: usize) -> Self {
        Self {
            mean: vec![0.0; dim],
            std: vec![1.0; dim],
        }
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Check that the statistics are usable: equal lengths, finite, std > 0.
    pub fn validate(&self) -> Result<()> {
        if self.mean.len() != self.std.len() {
            return Err(Error::shape(
                "normaliser std",
                self.mean.len(),
                self.std.len(),
            ));
        }
        if !self.mean.iter().all(|m| m.is_finite())
            || !self.std.iter().all(|s| s.is_finite() && *s > 0.0)
        {
            return Err(Error::invalid(
                "normaliser",
                "non-finite or non-positive entries",
                "mean must be finite and std finite and > 0",
            ));
        }
        Ok(())
    }

    /// Normalise `x` in place (length [`Normalizer::dim`], or a multiple of
    /// it: rows of features).
    #[inline]
    pub fn normalize(&self, x: &mut [f32]) {
        let d = self.dim();
        for row in x.chunks_exact_mut(d) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = (*v - m) / s;
            }
        }
    }

    /// Undo [`Normalizer::normalize`] in place.
    #[inline]
    pub fn denormalize(&self, x: &mut [f32]) {
        let d = self.dim();
        for row in x.chunks_exact_mut(d) {
            for ((v, m), s) in row.iter_mut().zip(&self.mean).zip(&self.std) {
                *v = *v * s + m;
            }
        }
    }
}

/// Streaming per-feature mean and variance (Welford, in `f64`).
#[derive(Clone, Debug)]
pub(crate) struct Moments {
    n: Vec<f64>,
    mean: Vec<f64>,
    m2: Vec<f64>,
}

impl Moments {
    pub(crate) fn new(dim: usize) -> Self {
        Self {
            n: vec![0.0; dim],
            mean: vec![0.0; dim],
            m2: vec![0.0; dim],
        }
    }

    /// Add one value of feature `i`.
    #[inline]
    pub(crate) fn push(&mut self, i: usize, x: f64) {
        self.n[i] += 1.0;
        let d = x - self.mean[i];
        self.mean[i] += d / self.n[i];
        self.m2[i] += d * (x - self.mean[i]);
    }

    /// Mean and population std (unfloored) of feature `i`; `None` without samples.
    pub(crate) fn stats(&self, i: usize) -> Option<(f64, f64)> {
        (self.n[i] > 0.0).then(|| (self.mean[i], (self.m2[i] / self.n[i]).sqrt()))
    }

    /// The normaliser: population std floored at `floor`; features with no
    /// samples get mean 0, std 1.
    pub(crate) fn finish(&self, floor: f64) -> Normalizer {
        let mut mean = Vec::with_capacity(self.n.len());
        let mut std = Vec::with_capacity(self.n.len());
        for i in 0..self.n.len() {
            if self.n[i] == 0.0 {
                mean.push(0.0);
                std.push(1.0);
            } else {
                mean.push(self.mean[i] as f32);
                let s = (self.m2[i] / self.n[i]).sqrt().max(floor);
                std.push(s as f32);
            }
        }
        Normalizer { mean, std }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fit_round_trip_and_floor() {
        let mut m = Moments::new(3);
        for i in 0..100 {
            let x = i as f64 * 0.001;
            m.push(0, x);
            m.push(1, 0.5); // constant: floored
        }
        let n = m.finish(1e-5);
        assert!((n.mean[0] - 0.0495).abs() < 1e-6);
        assert!((n.std[0] - 0.028866).abs() < 1e-5);
        assert_eq!(n.std[1], 1e-5);
        assert_eq!((n.mean[2], n.std[2]), (0.0, 1.0));
        n.validate().unwrap();
        let mut x = vec![0.01, 0.5, 3.0, 0.02, 0.5, -1.0];
        let orig = x.clone();
        n.normalize(&mut x);
        assert_eq!(x[1], 0.0);
        n.denormalize(&mut x);
        for (a, b) in x.iter().zip(&orig) {
            assert!((a - b).abs() < 1e-6);
        }
        let bad = Normalizer {
            mean: vec![0.0],
            std: vec![0.0],
        };
        assert!(bad.validate().is_err());
    }
}
