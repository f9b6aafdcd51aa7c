//! Writes the seed corpora under `fuzz/seeds/<target>/` (run by `run.sh`
//! when a seed directory is missing; the seeds are kept in the tree):
//!
//! ```text
//! cargo +nightly run --manifest-path fuzz/Cargo.toml --example make_seeds
//! ```

use std::collections::BTreeMap;
use std::fs;
use std::path::{Path, PathBuf};

use space_core::dataset::{
    ChunkCompression, ControllerInfo, DatasetWriter, Episode, EpisodeMeta, Step, WriterOptions,
};
use space_core::{Pose, Vec6};

fn main() {
    let seeds = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("seeds");
    mcap_seeds(&seeds.join("mcap_reader"));
    urdf_seeds(&seeds.join("urdf_loader"));
    adapter_seeds(&seeds.join("adapter_update"));
}

fn episode(id: u64, steps: usize) -> Episode {
    let mut gains = BTreeMap::new();
    gains.insert("kp".to_string(), vec![100.0, 50.0]);
    let meta = EpisodeMeta {
        episode_id: id,
        robot: "fr3".into(),
        controller: ControllerInfo {
            name: "osc".into(),
            gains,
        },
        control_rate_hz: 10.0,
        task: "pnp".into(),
        task_obs_names: vec!["goal_x".into()],
        joint_names: vec!["j1".into(), "j2".into()],
        success: Some(true),
        ..EpisodeMeta::default()
    };
    let steps = (0..steps)
        .map(|i| Step {
            timestamp_ns: 100_000_000 * i as u64,
            tcp_to_base: Pose::identity(),
            gripper_width: 0.04,
            gripper_target: 0.0,
            command: (i % 2 == 0).then(|| Vec6::repeat(0.001 * i as f64)),
            joint_positions: if i == 1 { Vec::new() } else { vec![0.1, -0.2] },
            task_obs: vec![0.5],
        })
        .collect();
    Episode { meta, steps }
}

fn write(path: &Path, compression: ChunkCompression, episodes: &[Episode]) {
    let options = WriterOptions { compression };
    let mut w = DatasetWriter::create_with(path, options).expect("create");
    for e in episodes {
        w.write_episode(e).expect("write");
    }
    w.finish().expect("finish");
}

fn mcap_seeds(dir: &Path) {
    fs::create_dir_all(dir).unwrap();
    let empty = Episode {
        meta: EpisodeMeta {
            episode_id: 1,
            ..EpisodeMeta::default()
        },
        steps: Vec::new(),
    };
    let episodes = [episode(0, 2), empty, episode(7, 3)];
    write(&dir.join("tiny.mcap"), ChunkCompression::None, &episodes);
    write(
        &dir.join("tiny_zstd.mcap"),
        ChunkCompression::Zstd,
        &episodes[..2],
    );
    // The same file without CRCs (MCAP's "0 = not computed"), so that
    // mutations reach the record and message decoding instead of stopping
    // at a CRC mismatch.
    let mut bytes = fs::read(dir.join("tiny.mcap")).unwrap();
    zero_crcs(&mut bytes);
    fs::write(dir.join("tiny_nocrc.mcap"), bytes).unwrap();
}

/// Zeroes the CRC fields of the top-level chunk, data-end and footer records.
fn zero_crcs(b: &mut [u8]) {
    let mut at = 8; // after the magic
    while at + 9 <= b.len() {
        let op = b[at];
        let len = u64::from_le_bytes(b[at + 1..at + 9].try_into().unwrap()) as usize;
        let body = at + 9;
        match op {
            // Chunk: start time, end time, uncompressed size, then the CRC.
            0x06 => b[body + 24..body + 28].fill(0),
            // Data end: the data section CRC.
            0x0F => b[body..body + 4].fill(0),
            // Footer: summary start, summary offset start, then the CRC.
            0x02 => {
                b[body + 16..body + 20].fill(0);
                break;
            }
            _ => {}
        }
        at = body + len;
    }
}

fn urdf_seeds(dir: &Path) {
    fs::create_dir_all(dir).unwrap();
    fs::write(dir.join("fr3.urdf"), space_sim::model::FR3_URDF).unwrap();
    fs::write(dir.join("ur5.urdf"), space_sim::model::UR5_URDF).unwrap();
    fs::write(dir.join("arm.urdf"), space_testkit::urdf::fuzz_seed_arm()).unwrap();
}

/// An adapter program in the harness's input format (`fuzz/src/adapter_update.rs`).
#[derive(Default)]
struct Program(Vec<u8>);

impl Program {
    fn byte(mut self, b: u8) -> Self {
        self.0.push(b);
        self
    }
    fn num(mut self, v: f64) -> Self {
        self.0.push(0);
        self.0.extend_from_slice(&v.to_le_bytes());
        self
    }
    fn nums(self, vs: &[f64]) -> Self {
        vs.iter().fold(self, |p, &v| p.num(v))
    }
}

fn adapter_seeds(dir: &Path) {
    fs::create_dir_all(dir).unwrap();
    let tail = |p: Program, steps: usize| {
        let mut p = p;
        for i in 0..steps {
            let t = 0.002 * (i as f64 - 3.0);
            p = p
                .byte(1)
                .nums(&[t, -t, 0.5 * t, 0.01, 0.0, -t])
                .byte(2)
                .nums(&[0.5, 0.0005]);
        }
        p
    };
    let limits = [0.075, 0.15, 1.0]; // lin_max, ang_max, max_obs_norm
    let generated = |p: Program| p.byte(2 * 20 + 1).nums(&[0.01, 2.0, 0.001]);
    // LMS, calibrated from generated pairs, closed loop.
    let p = generated(Program::default().byte(1).num(0.2).num(0.0).nums(&limits));
    fs::write(dir.join("lms.bin"), tail(p, 12).0).unwrap();
    // NLMS with a ridge term.
    let p = generated(
        Program::default()
            .byte(2)
            .nums(&[0.5, 1e-6, 1e-9])
            .nums(&limits),
    );
    fs::write(dir.join("nlms.bin"), tail(p, 12).0).unwrap();
    // RLS, then a reset and limit changes.
    let p = generated(
        Program::default()
            .byte(3)
            .nums(&[0.99, 1.0, 1e6, 0.0])
            .nums(&limits),
    );
    let p = tail(p, 8)
        .byte(3)
        .byte(4)
        .nums(&[0.05, 0.1])
        .byte(5)
        .nums(&[100.0, 1e-9]);
    fs::write(dir.join("rls.bin"), tail(p, 4).0).unwrap();
    // Frozen, eight raw pairs, raw observations.
    let mut p = Program::default()
        .byte(0)
        .num(0.0)
        .nums(&limits)
        .byte(2 * 8);
    for i in 0..8 {
        let mut d = [0.0; 6];
        d[i % 6] = 0.01 * (i as f64 + 1.0);
        let u: Vec<f64> = d.iter().map(|v| 2.0 * v + 0.001).collect();
        p = p.nums(&d).nums(&u);
    }
    let p = p.byte(0).nums(&[0.01; 12]).byte(1).nums(&[0.01; 6]);
    fs::write(dir.join("frozen_raw.bin"), p.0).unwrap();
}
