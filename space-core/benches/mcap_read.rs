//! MCAP dataset read throughput: 100 episodes × 300 steps (7 joint positions,
//! 20 task observations, a command per step) decoded into typed `Episode`s,
//! for each chunk compression. Reports steps/s (`steps` group) and MB/s of
//! file (`bytes` group); the messages/s figure is 2 × steps/s + episodes/s
//! (each step is a `/step` and a `/tcp_pose` message).

use std::hint::black_box;
use std::path::{Path, PathBuf};
use std::time::Duration;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use space_core::dataset::{read_episodes, ChunkCompression, DatasetWriter, Episode, WriterOptions};

#[path = "common/synthetic.rs"]
mod synthetic;
use synthetic::{episodes, EPISODES, STEPS};

fn write(dir: &Path, eps: &[Episode], compression: ChunkCompression) -> (PathBuf, u64) {
    let path = dir.join(format!("bench-{compression:?}.mcap"));
    let mut w = DatasetWriter::create_with(&path, WriterOptions { compression }).unwrap();
    for e in eps {
        w.write_episode(e).unwrap();
    }
    w.finish().unwrap();
    let len = std::fs::metadata(&path).unwrap().len();
    (path, len)
}

fn read(path: &Path) -> usize {
    let eps = read_episodes(path).unwrap();
    eps.iter().map(|e| e.steps.len()).sum()
}

fn mcap_read(c: &mut Criterion) {
    let dir = tempfile::tempdir().unwrap();
    let eps = episodes();
    let steps = EPISODES * STEPS as u64;
    let files: Vec<(ChunkCompression, PathBuf, u64)> = [
        ChunkCompression::None,
        ChunkCompression::Lz4,
        ChunkCompression::Zstd,
    ]
    .into_iter()
    .map(|comp| {
        let (p, len) = write(dir.path(), &eps, comp);
        (comp, p, len)
    })
    .collect();
    for (comp, path, len) in &files {
        assert_eq!(read(path), steps as usize);
        println!(
            "mcap_read: {comp:?}: {EPISODES} episodes x {STEPS} steps, {len} bytes ({:.1} bytes/step)",
            *len as f64 / steps as f64
        );
    }

    let mut g = c.benchmark_group("mcap_read/steps");
    g.throughput(Throughput::Elements(steps));
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    for (comp, path, _) in &files {
        g.bench_function(format!("{comp:?}"), |b| b.iter(|| black_box(read(path))));
    }
    g.finish();

    let mut g = c.benchmark_group("mcap_read/bytes");
    g.sample_size(30).measurement_time(Duration::from_secs(4));
    for (comp, path, len) in &files {
        g.throughput(Throughput::Bytes(*len));
        g.bench_function(format!("{comp:?}"), |b| b.iter(|| black_box(read(path))));
    }
    g.finish();

    let mut g = c.benchmark_group("mcap_write/steps");
    g.throughput(Throughput::Elements(steps));
    g.sample_size(10).measurement_time(Duration::from_secs(4));
    g.bench_function("None", |b| {
        b.iter(|| black_box(write(dir.path(), &eps, ChunkCompression::None)))
    });
    g.finish();
}

criterion_group!(benches, mcap_read);
criterion_main!(benches);
