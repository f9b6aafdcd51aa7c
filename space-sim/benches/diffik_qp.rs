//! Latency and allocations of one `DiffIkQp::solve` (UR5 controller tick, 125 Hz).
//!
//! Cases, for n = 6 and n = 7, each cycling through 64 random well-conditioned Jacobians:
//! - `inside`: small `dx` whose DLS step fits the box (the common tick; closed-form
//!   shortcut, no clarabel call);
//! - `inside_qp`: the same inputs with the shortcut disabled (clarabel + polish, no active
//!   bound);
//! - `vel_bound`: `dx` ten times what one tick can do (clarabel + polish, velocity bounds
//!   active).
//!
//! Before criterion runs, a counting allocator reports heap allocations per solve and a
//! plain timing loop reports p50/p99/max, which matter for a real-time tick.

use std::hint::black_box;
use std::time::Instant;

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion};
use nalgebra::{DMatrix, DVector};
use space_sim::diffik_qp::{DiffIkLimits, DiffIkMethod, DiffIkParams, DiffIkQp};

mod common;

#[global_allocator]
static GLOBAL: common::Counting = common::Counting;

/// SplitMix64.
struct Rng(u64);
impl Rng {
    fn sym(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

struct Case {
    jacobians: Vec<DMatrix<f64>>,
    dxs: Vec<DVector<f64>>,
    q: Vec<f64>,
    limits: DiffIkLimits,
}

fn make_case(n: usize, dx_scale: f64, seed: u64) -> Case {
    let mut rng = Rng(seed);
    let mut jacobians = Vec::new();
    while jacobians.len() < 64 {
        let j = DMatrix::from_fn(6, n, |r, _| if r < 3 { 0.5 } else { 1.0 } * rng.sym());
        if j.clone().svd(false, false).singular_values.min() >= 0.15 {
            jacobians.push(j);
        }
    }
    let dxs = (0..64)
        .map(|_| {
            DVector::from_fn(6, |r, _| {
                dx_scale * if r < 3 { 1.0 } else { 2.0 } * rng.sym()
            })
        })
        .collect();
    let two_pi = 2.0 * std::f64::consts::PI;
    let limits = DiffIkLimits::new(
        vec![-two_pi; n],
        vec![two_pi; n],
        vec![std::f64::consts::PI; n],
    )
    .expect("valid limits");
    Case {
        jacobians,
        dxs,
        q: vec![0.1; n],
        limits,
    }
}

fn cases() -> Vec<(String, usize, DiffIkParams, Case)> {
    let mut out = Vec::new();
    for n in [6usize, 7] {
        let shortcut_off = DiffIkParams {
            shortcut_unconstrained: false,
            ..DiffIkParams::default()
        };
        out.push((
            "inside".to_string(),
            n,
            DiffIkParams::default(),
            make_case(n, 1e-3, 11),
        ));
        out.push((
            "inside_qp".to_string(),
            n,
            shortcut_off,
            make_case(n, 1e-3, 11),
        ));
        out.push((
            "vel_bound".to_string(),
            n,
            DiffIkParams::default(),
            make_case(n, 0.05, 12),
        ));
    }
    out
}

fn report_allocs_and_tails() {
    for (name, n, params, case) in cases() {
        let mut qp = DiffIkQp::new(n, params).expect("solver setup");
        // Warm up (first solve may size internal maps).
        for k in 0..64 {
            let _ = qp.solve(&case.jacobians[k], &case.dxs[k], &case.q, &case.limits);
        }
        let reps = 2000;
        let mut times = Vec::with_capacity(reps);
        let (a0, b0) = common::counts();
        let mut iters = 0u64;
        // [Unconstrained, QpPolished, Qp, ClippedDls, other]; no allocation in the loop.
        let mut methods = [0usize; 5];
        for r in 0..reps {
            let k = r % 64;
            let t = Instant::now();
            let sol = qp
                .solve(
                    black_box(&case.jacobians[k]),
                    black_box(&case.dxs[k]),
                    &case.q,
                    &case.limits,
                )
                .expect("solve");
            times.push(t.elapsed().as_secs_f64() * 1e6);
            iters += u64::from(sol.iterations);
            methods[match sol.method {
                DiffIkMethod::Unconstrained => 0,
                DiffIkMethod::QpPolished => 1,
                DiffIkMethod::Qp => 2,
                DiffIkMethod::ClippedDls => 3,
                _ => 4,
            }] += 1;
        }
        let (a1, b1) = common::counts();
        let allocs = (a1 - a0) as f64 / reps as f64;
        let bytes = (b1 - b0) as f64 / reps as f64;
        times.sort_by(f64::total_cmp);
        let pct = |p: f64| times[((times.len() - 1) as f64 * p) as usize];
        eprintln!(
            "diffik_qp {name:>9} n={n}: p50 {:.2} µs, p99 {:.2} µs, max {:.2} µs; \
             {allocs:.2} heap allocs ({bytes:.0} B) per solve [{} allocs / {reps} solves]; \
             mean clarabel iters {:.1}; [shortcut, polished, qp, fallback, other] {methods:?}",
            pct(0.5),
            pct(0.99),
            times[times.len() - 1],
            a1 - a0,
            iters as f64 / reps as f64
        );
    }
}

fn bench_solve(c: &mut Criterion) {
    report_allocs_and_tails();
    let mut group = c.benchmark_group("diffik_qp_solve");
    for (name, n, params, case) in cases() {
        let mut qp = DiffIkQp::new(n, params).expect("solver setup");
        let mut k = 0usize;
        group.bench_function(BenchmarkId::new(name, n), |b| {
            b.iter(|| {
                k = (k + 1) % 64;
                qp.solve(
                    black_box(&case.jacobians[k]),
                    black_box(&case.dxs[k]),
                    &case.q,
                    &case.limits,
                )
                .expect("solve")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_solve);
criterion_main!(benches);
