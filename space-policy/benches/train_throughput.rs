//! Training throughput (samples/s): a 3 × 256 ReLU MLP, input 32, chunk
//! 16 × 7, Adam, masked MSE, batch 64 and 256, 1 and 2 threads.
//!
//! Criterion reports the time per optimiser step and, through
//! `Throughput::Elements(batch)`, samples per second.
//!
//! Measured on the project's 2-core AMD EPYC (Zen 1, AVX2/FMA, 512 KiB L2
//! per core), idle machine, one run, next to PyTorch 2.15 CPU (same
//! network, `torch.optim.Adam`, MSE) in the same window:
//!
//! | batch | threads | space-policy | PyTorch | ratio |
//! |---|---|---|---|---|
//! | 64 | 1 | 35.1k samples/s | 16.2k | 2.17× |
//! | 64 | 2 | 46.2k | 19.4k | 2.38× |
//! | 256 | 1 | 41.0k | 28.9k | 1.42× |
//! | 256 | 2 | 69.9k | 43.5k | 1.61× |
//!
//! One sample is about 1.0 MFLOP (forward + backward), so 41k samples/s on
//! one thread is about 87 % of the core's measured FMA peak (~47 GFLOP/s).

use criterion::{criterion_group, criterion_main, BenchmarkId, Criterion, Throughput};
use space_policy::{OptimizerConfig, OptimizerKind, Source, TrainConfig, Trainer};

mod common;

fn trainer(batch: usize, threads: usize) -> Trainer {
    // 10 fixed features + 8 goal features + 14 distractors = 32 inputs
    let eps = common::reach_32(100, 50);
    let config = TrainConfig {
        model: common::model_3x256(),
        horizon: 16,
        batch_size: batch,
        threads,
        epochs: 1000,
        val_fraction: 0.0,
        optimizer: OptimizerConfig {
            kind: OptimizerKind::Adam,
            weight_decay: 0.0,
            max_grad_norm: None,
            ..OptimizerConfig::default()
        },
        ..TrainConfig::default()
    };
    let tr = Trainer::new(config, vec![Source::new("arm", eps)]).expect("trainer");
    assert_eq!(tr.feature_spec().dim(), 32);
    assert_eq!(tr.mlp().config().output_dim, 112);
    tr
}

fn bench(c: &mut Criterion) {
    let mut g = c.benchmark_group("train_step");
    g.sample_size(20);
    g.measurement_time(std::time::Duration::from_secs(4));
    g.warm_up_time(std::time::Duration::from_secs(1));
    for batch in [64usize, 256] {
        for threads in [1usize, 2] {
            let mut tr = trainer(batch, threads);
            g.throughput(Throughput::Elements(batch as u64));
            g.bench_with_input(
                BenchmarkId::new(format!("batch{batch}"), format!("threads{threads}")),
                &batch,
                |b, _| b.iter(|| tr.train_step().expect("step")),
            );
        }
    }
    g.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
