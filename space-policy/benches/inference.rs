//! Inference latency: one observation → one 16 × 7 chunk through
//! `Policy::act` (normalise, mask, 3 × 256 ReLU MLP, denormalise).
//!
//! `bash bench/anchors.sh` runs it beside PyTorch's batch-1 `no_grad`
//! forward pass of the same network (`bench/torch_infer.py`) and puts both in
//! BENCHMARKS.md. The 672 KiB of `f32` weights are read once per call, so the
//! figure is set by where they stream from and how many instructions each
//! byte costs: on a 2-core AMD EPYC Zen 3 (512 KiB of L2 per core) they do
//! not fit in L2 and come from L3; on a Zen 5 (1 MiB of L2 per core,
//! AVX-512) they fit. The row-major kernel reduces each output's sixteen
//! running sums across a register's lanes; on the Zen 5 it drew about
//! 80 GiB/s from L2 (one layer, 3.0 µs) however it was arranged (a 512-bit
//! build and six rows per pass were tried on 2026-12-24 and were no
//! faster). Since 2026-12-25 a policy packs its weights in tiles of sixteen
//! rows (`PackedMlp`), so that with AVX-512 each output is one lane of a
//! register and the same sums need no reduction: `act` took 4.5–6.6 µs
//! against 7.6–8.9 µs (alternated), the same bits (in 256-bit registers the tiles were slower than
//! the row-major kernel, so a CPU without AVX-512 keeps it).
//!
//! Two more cases bound it: `gemv_256x256_l2_resident` is one 256 → 256
//! linear layer (256 KiB of weights, which stay in L2) through the same
//! packed kernel, so its bytes per second are the most the kernel draws from L2;
//! `gemv_8x256x256_streamed` is eight such layers (2 MiB), which together
//! exceed L2 (so they stream from the next level, as the
//! policy's do). The policy's 672 KiB divided by the first rate is its time if
//! all of it fitted in L2.

use criterion::{criterion_group, criterion_main, Criterion};
use space_core::{Action, Policy};
use space_policy::mlp::{InferenceScratch, PackedMlp};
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
    let one = PackedMlp::new(Mlp::new(layer.clone(), 1).expect("layer"));
    let mut scratch = InferenceScratch::for_mlp(one.mlp());
    g.throughput(criterion::Throughput::Bytes(256 * 256 * 4));
    g.bench_function("gemv_256x256_l2_resident", |b| {
        b.iter(|| {
            one.forward_one(std::hint::black_box(&x), &mut scratch, &mut y)
                .expect("forward")
        })
    });
    // 672 KiB ≈ 2.625 of these layers; 8 of them (2 MiB) are well past L2.
    let many: Vec<PackedMlp> = (0..8)
        .map(|s| PackedMlp::new(Mlp::new(layer.clone(), s).expect("layer")))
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
