//! Control-loop math: adapter command + observe (LMS, NLMS, RLS), the
//! calibration fit on 500 pairs, and the per-step delta.

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use space_core::{ActionAdapter, AdapterParams, LeastSquares, Mat6, Pose, UpdateRule, Vec6};
use std::hint::black_box;

fn rand6(rng: &mut ChaCha8Rng, s: f64) -> Vec6 {
    Vec6::from_fn(|_, _| rng.random_range(-s..s))
}

/// The per-axis fraction of each command the benchmark's plant achieves:
/// the observed delta is `u ⊙ ACHIEVED`, so LMS converges to
/// `W = diag(1 / ACHIEVED)` and every timed step is an ordinary update (no
/// clip, no rollback; checked after each case).
const ACHIEVED: [f64; 6] = [0.5, 0.45, 0.55, 0.5, 0.48, 0.52];

fn adapter(c: &mut Criterion) {
    let mut g = c.benchmark_group("adapter");
    let achieved = Vec6::from(ACHIEVED);
    // Baseline: the bare arithmetic of one LMS step (two 6×6 mat-vecs and a
    // rank-1 update) and the plant's response, no clip, no checks, no
    // bookkeeping.
    {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut w = Mat6::identity() * 2.0 + Mat6::from_fn(|_, _| rng.random_range(-0.1..0.1));
        let mut bb = Vec6::zeros();
        let targets: Vec<Vec6> = (0..256).map(|_| rand6(&mut rng, 0.005)).collect();
        let mut i = 0usize;
        g.bench_function("bare_lms_math_baseline", |b| {
            b.iter(|| {
                let k = i & 255;
                i = i.wrapping_add(1);
                let u = w * black_box(&targets[k]) + bb;
                let o = u.component_mul(&achieved);
                let e = w * o + bb - u;
                w.ger(-0.2, &e, &o, 1.0);
                bb.axpy(-0.2, &e, 1.0);
                black_box(&u);
            })
        });
        assert!(w.iter().all(|v| v.is_finite()), "the baseline diverged");
    }
    for (name, update) in [
        ("lms", UpdateRule::Lms { mu: 0.2 }),
        ("nlms", UpdateRule::Nlms { mu: 0.5, eps: 1e-6 }),
        ("rls", UpdateRule::rls(0.99)),
    ] {
        let params = AdapterParams {
            update,
            ..Default::default()
        }
        .check()
        .unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let mut ad = ActionAdapter::new(
            Mat6::identity() * 2.0 + Mat6::from_fn(|_, _| rng.random_range(-0.1..0.1)),
            Vec6::zeros(),
            params,
        );
        let targets: Vec<Vec6> = (0..256).map(|_| rand6(&mut rng, 0.005)).collect();
        let mut i = 0usize;
        g.bench_function(format!("command_plus_observe/{name}"), |b| {
            b.iter(|| {
                let k = i & 255;
                i = i.wrapping_add(1);
                let u = ad.command(black_box(&targets[k]));
                let o = u.component_mul(&achieved);
                black_box(ad.observe(&o, &u));
            })
        });
        // (no updates at all: the case was filtered out of this run)
        let st = ad.stats();
        assert!(
            st.rolled_back == 0
                && st.clipped == 0
                && st.skipped_outlier == 0
                && st.skipped_non_finite == 0,
            "{name}: every timed step must be an ordinary update: {st:?}"
        );
    }
    g.finish();
}

fn fit(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let w = Mat6::identity() * 2.0;
    let pairs: Vec<(Vec6, Vec6)> = (0..500)
        .map(|_| {
            let d = rand6(&mut rng, 0.01);
            (d, w * d + rand6(&mut rng, 1e-5))
        })
        .collect();
    let mut g = c.benchmark_group("calibration");
    g.throughput(Throughput::Elements(500));
    g.bench_function("fit_500_pairs", |b| {
        b.iter(|| {
            let mut ls = LeastSquares::new();
            for (d, u) in black_box(&pairs) {
                ls.push(d, u);
            }
            black_box(ls.fit(0.0).unwrap())
        })
    });
    g.finish();
}

fn delta(c: &mut Criterion) {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let poses: Vec<Pose> = (0..1024)
        .map(|_| {
            Pose::new(
                Vector3::new(rng.random(), rng.random(), rng.random()),
                UnitQuaternion::from_euler_angles(rng.random(), rng.random(), rng.random()),
            )
        })
        .collect();
    let mut g = c.benchmark_group("delta");
    g.throughput(Throughput::Elements(1023));
    g.bench_function("state_delta_per_step_x1023", |b| {
        b.iter(|| {
            let mut acc = Vec6::zeros();
            for w in black_box(&poses).windows(2) {
                acc += w[0].delta_to(&w[1]).to_rotvec6();
            }
            black_box(acc)
        })
    });
    g.bench_function("state_delta_euler_per_step_x1023", |b| {
        b.iter(|| {
            let mut acc = Vec6::zeros();
            for w in black_box(&poses).windows(2) {
                acc += w[0]
                    .delta_to(&w[1])
                    .to_vector(space_core::RotationConvention::EulerXyz);
            }
            black_box(acc)
        })
    });
    g.finish();
}

criterion_group!(benches, adapter, fit, delta);
criterion_main!(benches);
