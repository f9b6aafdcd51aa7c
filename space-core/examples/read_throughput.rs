//! Times [`read_episodes`] on MCAP dataset files, so that another reader
//! (`bench/mcap_read.py`, Python's `mcap`) can be timed on the very same
//! files.
//!
//! ```text
//! cargo run --release -p space-core --example read_throughput -- \
//!     [--write DIR] [--repeats N] [FILE ...]
//! ```
//!
//! `--write DIR` first writes `DIR/synthetic-{None,Lz4,Zstd}.mcap`: the
//! synthetic dataset of `benches/mcap_read.rs` (100 episodes × 300 steps, 7
//! joint positions, 20 task observations, a command per step, seed 42), one
//! file per chunk compression, and times them too. Each file is read once to
//! warm the page cache, then `N` times (default 10); one JSON object per file
//! goes to stdout with the median wall time and steps/s (a full typed decode
//! into `Episode`s, the `/tcp_pose` channel skipped as the reader does).

use std::path::{Path, PathBuf};
use std::time::Instant;

use space_core::dataset::{read_episodes, ChunkCompression, DatasetWriter, WriterOptions};

#[path = "../benches/common/synthetic.rs"]
mod synthetic;
use synthetic::episodes;

fn write_synthetic(dir: &Path) -> Result<Vec<PathBuf>, Box<dyn std::error::Error>> {
    std::fs::create_dir_all(dir)?;
    let eps = episodes();
    let mut out = Vec::new();
    for compression in [
        ChunkCompression::None,
        ChunkCompression::Lz4,
        ChunkCompression::Zstd,
    ] {
        let path = dir.join(format!("synthetic-{compression:?}.mcap"));
        let mut w = DatasetWriter::create_with(&path, WriterOptions { compression })?;
        for e in &eps {
            w.write_episode(e)?;
        }
        w.finish()?;
        out.push(path);
    }
    Ok(out)
}

fn json_str(s: &str) -> String {
    serde_json::Value::String(s.to_string()).to_string()
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut files = Vec::new();
    let mut repeats = 10usize;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--write" => {
                let dir = args.next().ok_or("--write needs a directory")?;
                files.extend(write_synthetic(Path::new(&dir))?);
            }
            "--repeats" => {
                repeats = args.next().ok_or("--repeats needs a number")?.parse()?;
            }
            "-h" | "--help" => {
                eprintln!("usage: read_throughput [--write DIR] [--repeats N] [FILE ...]");
                return Ok(());
            }
            _ => files.push(PathBuf::from(a)),
        }
    }
    if files.is_empty() {
        return Err("no files to time (give FILE arguments or --write DIR)".into());
    }
    for path in &files {
        let bytes = std::fs::metadata(path)?.len();
        let eps = read_episodes(path)?;
        let episodes = eps.len();
        let steps: usize = eps.iter().map(|e| e.steps.len()).sum();
        let mut times = Vec::with_capacity(repeats);
        for _ in 0..repeats.max(1) {
            let t = Instant::now();
            let eps = read_episodes(path)?;
            std::hint::black_box(&eps);
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let median = times[times.len() / 2];
        println!(
            "{{\"file\": {}, \"bytes\": {bytes}, \"episodes\": {episodes}, \"steps\": {steps}, \
             \"repeats\": {}, \"median_s\": {median:.6}, \"min_s\": {:.6}, \
             \"steps_per_s\": {:.1}, \"mb_per_s\": {:.2}}}",
            json_str(&path.display().to_string()),
            times.len(),
            times[0],
            steps as f64 / median,
            bytes as f64 / median / 1e6,
        );
    }
    Ok(())
}
