//! Inference latency: one observation → one 16 × 7 chunk through
//! `Policy::act` (normalise, mask, 3 × 256 ReLU MLP, denormalise).
//!
//! Measured on the project's 2-core AMD EPYC (Zen 1), idle: 12.5 µs per
//! chunk; PyTorch 2.15 CPU in the same window: 127.6 µs. The 672 KiB of
//! `f32` weights exceed the 512 KiB L2, so the pass streams from L3: the
//! GEMV runs at L3 bandwidth, not at the FMA peak.

use criterion::{criterion_group, criterion_main, Criterion};
use space_core::{Action, Policy};
use space_policy::{Source, TrainConfig, Trainer};

mod common;

fn bench(c: &mut Criterion) {
    let eps = common::reach_32(4, 20);
    let config = TrainConfig {
        model: common::model_3x256(),
        epochs: 1,
        batch_size: 32,
        ..TrainConfig::default()
    };
    let mut tr = Trainer::new(config, vec![Source::new("arm", eps.clone())]).expect("trainer");
    tr.train().expect("train");
    let mut policy = tr.policy();
    let obs = policy
        .feature_spec()
        .observation(&eps[0].steps[5])
        .expect("obs");
    assert_eq!(obs.features.len(), 32);
    let mut chunk = vec![Action::default(); policy.horizon()];
    let mut g = c.benchmark_group("inference");
    g.sample_size(50);
    g.measurement_time(std::time::Duration::from_secs(3));
    g.bench_function("act_3x256_in32_chunk16x7", |b| {
        b.iter(|| {
            policy
                .act(std::hint::black_box(&obs), &mut chunk)
                .expect("act")
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
