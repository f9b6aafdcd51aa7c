//! Adam/AdamW, the learning-rate schedule and gradient clipping.

use serde::{Deserialize, Serialize};

use crate::exec::Exec;
use crate::mlp::TensorInfo;
use crate::{Error, Result};

/// Which Adam variant.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OptimizerKind {
    /// Adam; `weight_decay` (if any) is L2 added to the gradient, as PyTorch's `Adam`.
    Adam,
    /// AdamW: decoupled weight decay `p ← p (1 − lr · wd)`, as PyTorch's `AdamW`.
    #[default]
    AdamW,
}

/// Optimiser, schedule and clipping settings. Validate with [`OptimizerConfig::validate`].
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default)]
pub struct OptimizerConfig {
    /// Adam or AdamW. Default AdamW.
    pub kind: OptimizerKind,
    /// Peak learning rate. Default 1e-3.
    pub lr: f64,
    /// First-moment decay. Default 0.9.
    pub beta1: f64,
    /// Second-moment decay. Default 0.999.
    pub beta2: f64,
    /// Denominator epsilon. Default 1e-8.
    pub eps: f64,
    /// Weight decay, applied to `Linear` weights only (not to biases or
    /// LayerNorm parameters). Default 1e-4.
    pub weight_decay: f64,
    /// Linear warm-up from `lr / warmup_steps` to `lr` over this many
    /// optimiser steps. Default 100.
    pub warmup_steps: u64,
    /// Learning rate at the end of the cosine decay. Default 1e-5.
    pub min_lr: f64,
    /// Clip the global L2 norm of the gradient to this value; `None` = no
    /// clipping. Default `Some(1.0)`.
    pub max_grad_norm: Option<f64>,
}

impl Default for OptimizerConfig {
    fn default() -> Self {
        Self {
            kind: OptimizerKind::AdamW,
            lr: 1e-3,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            weight_decay: 1e-4,
            warmup_steps: 100,
            min_lr: 1e-5,
            max_grad_norm: Some(1.0),
        }
    }
}

impl OptimizerConfig {
    /// Check every field's range.
    pub fn validate(&self) -> Result<()> {
        let pos = |name, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(Error::invalid(name, v, "must be finite and > 0"))
            }
        };
        pos("lr", self.lr)?;
        pos("eps", self.eps)?;
        for (name, b) in [("beta1", self.beta1), ("beta2", self.beta2)] {
            if !(0.0..1.0).contains(&b) {
                return Err(Error::invalid(name, b, "must be in [0, 1)"));
            }
        }
        if !(self.weight_decay.is_finite() && self.weight_decay >= 0.0) {
            return Err(Error::invalid(
                "weight_decay",
                self.weight_decay,
                "must be finite and >= 0",
            ));
        }
        if !(self.min_lr.is_finite() && self.min_lr >= 0.0 && self.min_lr <= self.lr) {
            return Err(Error::invalid("min_lr", self.min_lr, "must be in [0, lr]"));
        }
        if let Some(c) = self.max_grad_norm {
            pos("max_grad_norm", c)?;
        }
        Ok(())
    }

    /// Learning rate of optimiser step `step` (0-based) out of `total`:
    /// linear warm-up, then cosine decay from `lr` to `min_lr`.
    pub fn lr_at(&self, step: u64, total: u64) -> f64 {
        let w = self.warmup_steps;
        if step < w {
            return self.lr * (step + 1) as f64 / w as f64;
        }
        let span = total.saturating_sub(w).max(1);
        let progress = ((step - w) as f64 / span as f64).min(1.0);
        self.min_lr
            + 0.5 * (self.lr - self.min_lr) * (1.0 + (std::f64::consts::PI * progress).cos())
    }
}

/// Adam's moment estimates and step count (saved in trainer checkpoints).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct AdamState {
    pub(crate) m: Vec<f32>,
    pub(crate) v: Vec<f32>,
    /// Updates done so far.
    pub(crate) t: u64,
}

/// Elements per parallel work item: fixed, so results never depend on the
/// thread count.
pub(crate) const CHUNK: usize = 16 * 1024;

impl AdamState {
    pub(crate) fn new(n: usize) -> Self {
        Self {
            m: vec![0.0; n],
            v: vec![0.0; n],
            t: 0,
        }
    }

    /// One update of `params` with gradient `grad · grad_scale` at learning
    /// rate `lr`. Elementwise, so chunking (and threads) cannot change it.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn update(
        &mut self,
        cfg: &OptimizerConfig,
        tensors: &[TensorInfo],
        params: &mut [f32],
        grad: &[f32],
        grad_scale: f32,
        lr: f64,
        exec: &Exec,
    ) {
        use rayon::prelude::*;
        self.t += 1;
        let t = self.t as i32;
        let bc1 = 1.0 - cfg.beta1.powi(t);
        let bc2 = 1.0 - cfg.beta2.powi(t);
        let step_size = (lr / bc1) as f32;
        let inv_sqrt_bc2 = (1.0 / bc2.sqrt()) as f32;
        let (b1, b2, eps) = (cfg.beta1 as f32, cfg.beta2 as f32, cfg.eps as f32);
        // One piece of work per tensor, or per CHUNK of a tensor longer
        // than CHUNK, all run in one parallel pass: the same pieces as one
        // tensor at a time, so the same bits.
        let mut pieces = Vec::with_capacity(tensors.len() + params.len() / CHUNK);
        let (mut p_rest, mut m_rest, mut v_rest, mut g_rest) =
            (params, &mut self.m[..], &mut self.v[..], grad);
        let mut at = 0;
        for ti in tensors {
            let r = ti.range();
            let wd = if ti.decay {
                cfg.weight_decay as f32
            } else {
                0.0
            };
            let (decoupled, l2) = match cfg.kind {
                OptimizerKind::AdamW => (1.0 - lr as f32 * wd, 0.0),
                OptimizerKind::Adam => (1.0, wd),
            };
            let k = AdamConsts {
                grad_scale,
                l2,
                b1,
                b2,
                inv_sqrt_bc2,
                eps,
                decoupled,
                step_size,
            };
            // Tensors are laid out in order; skip any gap before this one.
            let skip = r.start - at;
            let piece = if exec.is_parallel() && r.len() > CHUNK {
                CHUNK
            } else {
                r.len()
            };
            let mut left = r.len();
            let mut first = true;
            while left > 0 {
                let n = piece.min(left);
                let off = if first { skip } else { 0 };
                first = false;
                let (p, pr) = std::mem::take(&mut p_rest)[off..].split_at_mut(n);
                let (m, mr) = std::mem::take(&mut m_rest)[off..].split_at_mut(n);
                let (v, vr) = std::mem::take(&mut v_rest)[off..].split_at_mut(n);
                let (g, gr) = g_rest[off..].split_at(n);
                (p_rest, m_rest, v_rest, g_rest) = (pr, mr, vr, gr);
                pieces.push((k, p, m, v, g));
                left -= n;
            }
            at = r.end;
        }
        let kernel = |(k, p, m, v, g): (AdamConsts, &mut [f32], &mut [f32], &mut [f32], &[f32])| {
            k.apply(p, m, v, g)
        };
        exec.run(|par| {
            if par {
                pieces.into_par_iter().for_each(kernel)
            } else {
                pieces.into_iter().for_each(kernel)
            }
        })
    }
}

/// The per-step constants of one Adam update of one tensor.
#[derive(Clone, Copy)]
struct AdamConsts {
    grad_scale: f32,
    l2: f32,
    b1: f32,
    b2: f32,
    inv_sqrt_bc2: f32,
    eps: f32,
    decoupled: f32,
    step_size: f32,
}

impl AdamConsts {
    #[inline(always)]
    fn body(&self, p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32]) {
        let k = *self;
        for (((p, m), v), g) in p.iter_mut().zip(m.iter_mut()).zip(v.iter_mut()).zip(g) {
            let gi = g * k.grad_scale + k.l2 * *p;
            let mi = k.b1 * *m + (1.0 - k.b1) * gi;
            let vi = k.b2 * *v + (1.0 - k.b2) * gi * gi;
            *m = mi;
            *v = vi;
            let denom = vi.sqrt() * k.inv_sqrt_bc2 + k.eps;
            *p = *p * k.decoupled - k.step_size * mi / denom;
        }
    }

    /// Same IEEE operations in either path (Rust never contracts `a * b + c`
    /// into an FMA), so the AVX2 build gives bit-identical results.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2")]
    unsafe fn body_avx2(&self, p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32]) {
        self.body(p, m, v, g)
    }

    /// The same body in 512-bit registers (elementwise, so again the same bits).
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx512f")]
    unsafe fn body_avx512(&self, p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32]) {
        self.body(p, m, v, g)
    }

    fn apply(&self, p: &mut [f32], m: &mut [f32], v: &mut [f32], g: &[f32]) {
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F.
                unsafe { self.body_avx512(p, m, v, g) };
                return;
            }
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2.
                unsafe { self.body_avx2(p, m, v, g) };
                return;
            }
        }
        self.body(p, m, v, g)
    }
}

#[inline(always)]
fn chunk_sum_body(c: &[f32]) -> f64 {
    let mut lanes = [0.0f64; 8];
    let mut it = c.chunks_exact(8);
    for v in &mut it {
        for l in 0..8 {
            lanes[l] += (v[l] as f64) * (v[l] as f64);
        }
    }
    let mut s: f64 = lanes.iter().sum();
    for v in it.remainder() {
        s += (*v as f64) * (*v as f64);
    }
    s
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn chunk_sum_avx2(c: &[f32]) -> f64 {
    chunk_sum_body(c)
}

pub(crate) fn chunk_sum(c: &[f32]) -> f64 {
    #[cfg(target_arch = "x86_64")]
    {
        if std::is_x86_feature_detected!("avx2") {
            // SAFETY: the CPU supports AVX2.
            return unsafe { chunk_sum_avx2(c) };
        }
    }
    chunk_sum_body(c)
}

/// Sum of squares of `x` in `f64`, in fixed [`CHUNK`]s added in order
/// (deterministic for any thread count).
pub(crate) fn sum_squares(x: &[f32], exec: &Exec) -> f64 {
    use rayon::prelude::*;
    let partial: Vec<f64> = exec.run(|par| {
        if par {
            x.par_chunks(CHUNK).map(chunk_sum).collect()
        } else {
            x.chunks(CHUNK).map(chunk_sum).collect()
        }
    });
    partial.iter().sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn schedule_warms_up_then_decays() {
        let c = OptimizerConfig {
            warmup_steps: 10,
            lr: 1e-3,
            min_lr: 1e-5,
            ..Default::default()
        };
        assert!((c.lr_at(0, 100) - 1e-4).abs() < 1e-12);
        assert!((c.lr_at(9, 100) - 1e-3).abs() < 1e-12);
        assert!((c.lr_at(10, 100) - 1e-3).abs() < 1e-12);
        assert!((c.lr_at(55, 100) - (1e-5 + 0.5 * (1e-3 - 1e-5))).abs() < 1e-12);
        assert!((c.lr_at(100, 100) - 1e-5).abs() < 1e-12);
        assert!(c.lr_at(40, 100) > c.lr_at(41, 100));
        assert!(c.validate().is_ok());
        assert!(OptimizerConfig {
            beta2: 1.0,
            ..c.clone()
        }
        .validate()
        .is_err());
        assert!(OptimizerConfig { min_lr: 1.0, ..c }.validate().is_err());
    }

    /// The AVX2 and AVX-512 builds of the Adam body give the portable
    /// body's bits (when this CPU runs them).
    #[test]
    fn adam_body_is_the_same_bits_in_every_build() {
        let k = AdamConsts {
            grad_scale: 0.7,
            l2: 1e-3,
            b1: 0.9,
            b2: 0.999,
            inv_sqrt_bc2: 1.3,
            eps: 1e-8,
            decoupled: 0.9999,
            step_size: 1e-3,
        };
        let n = 1000;
        let init = |s: u32| -> Vec<f32> {
            (0..n as u32)
                .map(|i| ((i.wrapping_mul(2654435761) ^ s) % 2000) as f32 / 1000.0 - 1.0)
                .collect()
        };
        let g = init(4);
        type Body<'a> = &'a dyn Fn(&mut [f32], &mut [f32], &mut [f32]);
        let run = |f: Body<'_>| {
            let (mut p, mut m, mut v) = (init(1), init(2), init(3));
            v.iter_mut().for_each(|x| *x = x.abs());
            f(&mut p, &mut m, &mut v);
            [p, m, v].map(|x| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>())
        };
        let portable = run(&|p, m, v| k.body(p, m, v, &g));
        #[cfg(target_arch = "x86_64")]
        {
            if std::is_x86_feature_detected!("avx2") {
                // SAFETY: the CPU supports AVX2.
                let got = run(&|p, m, v| unsafe { k.body_avx2(p, m, v, &g) });
                assert_eq!(got, portable);
            }
            if std::is_x86_feature_detected!("avx512f") {
                // SAFETY: the CPU supports AVX-512F.
                let got = run(&|p, m, v| unsafe { k.body_avx512(p, m, v, &g) });
                assert_eq!(got, portable);
            }
        }
    }

    #[test]
    fn adam_matches_reference_formula() {
        // one parameter, two steps, against PyTorch's Adam formula in f64
        let tensors = vec![TensorInfo {
            name: "w".into(),
            shape: vec![1],
            offset: 0,
            decay: true,
        }];
        let cfg = OptimizerConfig {
            kind: OptimizerKind::AdamW,
            weight_decay: 0.1,
            ..Default::default()
        };
        let mut st = AdamState::new(1);
        let mut p = [1.0f32];
        let (mut m, mut v, mut pr) = (0.0f64, 0.0f64, 1.0f64);
        for (t, g) in [0.5f64, -0.25].iter().enumerate() {
            st.update(
                &cfg,
                &tensors,
                &mut p,
                &[*g as f32],
                1.0,
                1e-2,
                &Exec::Serial,
            );
            let t = t as i32 + 1;
            pr *= 1.0 - 1e-2 * 0.1;
            m = 0.9 * m + 0.1 * g;
            v = 0.999 * v + 0.001 * g * g;
            let mh = m / (1.0 - 0.9f64.powi(t));
            let vh = v / (1.0 - 0.999f64.powi(t));
            pr -= 1e-2 * mh / (vh.sqrt() + 1e-8);
        }
        assert!((p[0] as f64 - pr).abs() < 1e-6, "{} vs {pr}", p[0]);
        let x: Vec<f32> = (0..40000).map(|i| (i % 7) as f32 - 3.0).collect();
        let want: f64 = x.iter().map(|v| (*v as f64).powi(2)).sum();
        assert_eq!(sum_squares(&x, &Exec::Serial), want);
        // the same bits on a pool of its own and on the caller's pool
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let bits = sum_squares(&x, &Exec::Serial).to_bits();
        assert_eq!(
            pool.install(|| sum_squares(&x, &Exec::Caller)).to_bits(),
            bits
        );
        assert_eq!(
            sum_squares(&x, &Exec::Own(std::sync::Arc::new(pool))).to_bits(),
            bits
        );
    }

    /// Adam in one parallel pass over its pieces (whole short tensors,
    /// CHUNKs of long ones) gives the serial update's bits, tail lanes
    /// included, for AdamW with decay on some tensors only.
    #[test]
    fn parallel_adam_gives_the_serial_bits() {
        let shapes = [
            (vec![3 * CHUNK + 13], true),
            (vec![77], false),
            (vec![CHUNK], true),
        ];
        let mut offset = 0;
        let tensors: Vec<TensorInfo> = shapes
            .iter()
            .enumerate()
            .map(|(i, (shape, decay))| {
                let t = TensorInfo {
                    name: format!("t{i}"),
                    shape: shape.clone(),
                    offset,
                    decay: *decay,
                };
                offset += t.len();
                t
            })
            .collect();
        let n = offset;
        let cfg = OptimizerConfig {
            kind: OptimizerKind::AdamW,
            weight_decay: 0.05,
            ..Default::default()
        };
        let grad: Vec<f32> = (0..n)
            .map(|i| ((i * 37 % 101) as f32 - 50.0) * 1e-3)
            .collect();
        let run = |exec: &Exec| {
            let mut st = AdamState::new(n);
            let mut p: Vec<f32> = (0..n).map(|i| (i % 13) as f32 * 0.1).collect();
            for step in 0..3 {
                st.update(
                    &cfg,
                    &tensors,
                    &mut p,
                    &grad,
                    0.5,
                    1e-3 * (step + 1) as f64,
                    exec,
                );
            }
            let bits = |x: &[f32]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
            (bits(&p), bits(&st.m), bits(&st.v))
        };
        let serial = run(&Exec::Serial);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(2)
            .build()
            .unwrap();
        let own = run(&Exec::Own(std::sync::Arc::new(pool)));
        assert!(serial == own, "parallel Adam changed the bits");
        assert_ne!(serial.0[0], 0.0f32.to_bits());
    }
}
