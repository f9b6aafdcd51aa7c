//! Inference latency: one observation → one 16 × 7 chunk through
//! `Policy::act` (normalise, mask, 3 × 256 ReLU MLP, denormalise).
//!
//! `bash bench/anchors.sh` runs it beside PyTorch's batch-1 `no_grad`
//! forward pass of the same network (`bench/torch_infer.py`) and puts both in
//! BENCHMARKS.md. The 672 KiB of `f32` weights are read once per call, so the
//! figure is set by where they stream from: on a 2-core AMD EPYC Zen 3
//! (512 KiB of L2 per core) they do not fit in L2 and come from L3; on a
//! Zen 5 (1 MiB of L2 per core, AVX-512) they fit, and the call is bound by
//! L2 bandwidth: a 512-bit version of the GEMV (the same bits, with 64-byte
//! aligned weights) was tried there on 2026-12-24 and measured no faster
//! than the 256-bit kernel in alternating runs, so it was not kept. Nor
//! was taking six rows per pass instead of four (twelve FMA chains instead
//! of eight, each row's summation unchanged, so the same bits): on the same
//! Zen 5 that evening, in three builds of it (indexed, an array of row
//! iterators, rows written out), each alternating with the four-row build,
//! the one-layer case took 3.3–9.6 µs against 2.5–3.6 µs and `act`
//! 9.7–19.1 µs against 6.9–9.8 µs. The compiler did not keep the extra
//! accumulators in registers; whether more chains would help in
//! hand-written assembly is untested.
//!
//! Two more cases bound it: `gemv_256x256_l2_resident` is one 256 → 256
//! linear layer (256 KiB of weights, which stay in L2) through the same
//! kernel, so its bytes per second are the most the kernel draws from L2;
//! `gemv_8x256x256_streamed` is eight such layers (2 MiB), which together
//! exceed L2 (so they stream from the next level, as the
//! policy's do). The policy's 672 KiB divided by the first rate is its time if
//! all of it fitted in L2.

use criterion::{criterion_group, criterion_main, Criterion};
use space_core::{Action, Policy};
use space_policy::mlp::InferenceScratch;
use space_policy::{Activation, Mlp, MlpConfig, Source, TrainConfig, Trainer};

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
    // The kernel's ceilings: one L2-resident layer, and a volume that is not.
    let layer = MlpConfig {
        input_dim: 256,
        hidden: vec![],
        output_dim: 256,
        activation: Activation::Relu,
        layer_norm: false,
    };
    let x: Vec<f32> = (0..256).map(|i| (i as f32 * 0.37).sin()).collect();
    let mut y = vec![0.0f32; 256];
    let one = Mlp::new(layer.clone(), 1).expect("layer");
    let mut scratch = InferenceScratch::for_mlp(&one);
    g.throughput(criterion::Throughput::Bytes(256 * 256 * 4));
    g.bench_function("gemv_256x256_l2_resident", |b| {
        b.iter(|| {
            one.forward_one(std::hint::black_box(&x), &mut scratch, &mut y)
                .expect("forward")
        })
    });
    // 672 KiB ≈ 2.625 of these layers; 8 of them (2 MiB) are well past L2.
    let many: Vec<Mlp> = (0..8)
        .map(|s| Mlp::new(layer.clone(), s).expect("layer"))
        .collect();
    g.throughput(criterion::Throughput::Bytes(8 * 256 * 256 * 4));
    g.bench_function("gemv_8x256x256_streamed", |b| {
        b.iter(|| {
            for m in &many {
                m.forward_one(std::hint::black_box(&x), &mut scratch, &mut y)
                    .expect("forward");
            }
        })
    });
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
