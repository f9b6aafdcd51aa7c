//! Tests of the dataset module: round trips, damage, atomicity, layout.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::format::{self, decode_pose_in_frame};
use super::reader;
use super::*;
use crate::{Error, Pose, RotationConvention, Vec6};

// ---------------------------------------------------------------- fixtures

fn random_pose(rng: &mut ChaCha8Rng) -> Pose {
    let position = Vector3::new(
        rng.random_range(-1.0..1.0),
        rng.random_range(-1.0..1.0),
        rng.random_range(0.0..1.0),
    );
    let rotation = UnitQuaternion::from_euler_angles(
        rng.random_range(-3.0..3.0),
        rng.random_range(-1.5..1.5),
        rng.random_range(-3.0..3.0),
    );
    Pose::new(position, rotation)
}

fn gains(rng: &mut ChaCha8Rng, names: &[&str], n: usize) -> BTreeMap<String, Vec<f64>> {
    names
        .iter()
        .map(|k| {
            let v = (0..n).map(|_| rng.random_range(0.0..500.0)).collect();
            (k.to_string(), v)
        })
        .collect()
}

/// A robot episode: commands, 7 joints, `n_task` named task observations.
fn robot_episode(rng: &mut ChaCha8Rng, id: u64, steps: usize, n_task: usize) -> Episode {
    let joint_names: Vec<String> = (1..=7).map(|i| format!("fr3_joint{i}")).collect();
    let task_obs_names: Vec<String> = (0..n_task).map(|i| format!("obs_{i}")).collect();
    let mut extra = BTreeMap::new();
    extra.insert("operator".to_string(), "sim".to_string());
    extra.insert("note".to_string(), "ünïcödé \"quoted\"\n".to_string());
    let meta = EpisodeMeta {
        episode_id: id,
        robot: "fr3".into(),
        hardware_unit: format!("unit-{}", id % 3),
        controller: ControllerInfo {
            name: "droid_joint_impedance".into(),
            gains: gains(rng, &["kq", "kqd", "kx", "kxd"], 7),
        },
        control_rate_hz: 15.0,
        task: "pnp-box".into(),
        instruction: "put the box on the shelf".into(),
        seed: rng.random(),
        source: SourceKind::Robot,
        rotation_convention: if id % 2 == 0 {
            RotationConvention::RotationVector
        } else {
            RotationConvention::EulerXyz
        },
        task_obs_names,
        joint_names,
        success: match id % 3 {
            0 => Some(true),
            1 => Some(false),
            _ => None,
        },
        extra,
    };
    let steps = (0..steps)
        .map(|i| Step {
            timestamp_ns: 1_700_000_000_000_000_000 + i as u64 * 66_666_667,
            tcp_to_base: random_pose(rng),
            gripper_width: rng.random_range(0.0..0.08),
            gripper_target: if i % 5 < 2 { 1.0 } else { 0.0 },
            command: Some(Vec6::from_fn(|_, _| rng.random_range(-0.05..0.05))),
            joint_positions: (0..7).map(|_| rng.random_range(-2.8..2.8)).collect(),
            task_obs: (0..n_task).map(|_| rng.random_range(-1.0..1.0)).collect(),
        })
        .collect();
    Episode::new(meta, steps)
}

/// A hand-held episode: no commands, no joints, no task observations.
fn hand_held_episode(rng: &mut ChaCha8Rng, id: u64, steps: usize) -> Episode {
    let meta = EpisodeMeta {
        episode_id: id,
        robot: "hand_held_gripper".into(),
        source: SourceKind::HandHeld,
        rotation_convention: RotationConvention::EulerXyz,
        control_rate_hz: 10.0,
        task: "stack".into(),
        ..EpisodeMeta::default()
    };
    let steps = (0..steps)
        .map(|i| Step {
            timestamp_ns: i as u64 * 100_000_000,
            tcp_to_base: random_pose(rng),
            gripper_width: rng.random_range(0.0..0.08),
            gripper_target: rng.random_range(0.0..1.0),
            command: None,
            joint_positions: Vec::new(),
            task_obs: Vec::new(),
        })
        .collect();
    Episode::new(meta, steps)
}

/// A small mixed dataset (one chunk per episode, a few KB).
fn small_dataset() -> Vec<Episode> {
    let mut rng = ChaCha8Rng::seed_from_u64(7);
    vec![
        robot_episode(&mut rng, 0, 3, 4),
        hand_held_episode(&mut rng, 1, 2),
        Episode::new(
            EpisodeMeta {
                episode_id: 2,
                ..EpisodeMeta::default()
            },
            Vec::new(),
        ),
        robot_episode(&mut rng, 3, 2, 0),
    ]
}

fn temp() -> tempfile::TempDir {
    tempfile::tempdir().expect("temp dir")
}

// ---------------------------------------------------------------- bit-exact comparison

fn bits(v: impl IntoIterator<Item = f64>) -> Vec<u64> {
    v.into_iter().map(f64::to_bits).collect()
}

fn pose_bits(p: &Pose) -> Vec<u64> {
    bits(p.position.iter().chain(p.rotation.coords.iter()).copied())
}

fn assert_step_bits_eq(a: &Step, b: &Step, ctx: &str) {
    assert_eq!(a.timestamp_ns, b.timestamp_ns, "{ctx}: timestamp");
    assert_eq!(
        pose_bits(&a.tcp_to_base),
        pose_bits(&b.tcp_to_base),
        "{ctx}: pose"
    );
    assert_eq!(
        a.gripper_width.to_bits(),
        b.gripper_width.to_bits(),
        "{ctx}: width"
    );
    assert_eq!(
        a.gripper_target.to_bits(),
        b.gripper_target.to_bits(),
        "{ctx}: target"
    );
    assert_eq!(
        a.command.map(|c| bits(c.iter().copied())),
        b.command.map(|c| bits(c.iter().copied())),
        "{ctx}: command"
    );
    assert_eq!(
        bits(a.joint_positions.iter().copied()),
        bits(b.joint_positions.iter().copied()),
        "{ctx}: joints"
    );
    assert_eq!(
        bits(a.task_obs.iter().copied()),
        bits(b.task_obs.iter().copied()),
        "{ctx}: task obs"
    );
}

fn assert_meta_bits_eq(a: &EpisodeMeta, b: &EpisodeMeta) {
    let gain_bits = |m: &EpisodeMeta| -> Vec<(String, Vec<u64>)> {
        m.controller
            .gains
            .iter()
            .map(|(k, v)| (k.clone(), bits(v.iter().copied())))
            .collect()
    };
    assert_eq!(gain_bits(a), gain_bits(b), "gains");
    assert_eq!(a.control_rate_hz.to_bits(), b.control_rate_hz.to_bits());
    assert_eq!(a, b);
}

fn assert_episodes_bits_eq(got: &[Episode], want: &[Episode]) {
    assert_eq!(got.len(), want.len(), "episode count");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_meta_bits_eq(&g.meta, &w.meta);
        assert_eq!(g.steps.len(), w.steps.len(), "episode {i}: step count");
        for (j, (gs, ws)) in g.steps.iter().zip(&w.steps).enumerate() {
            assert_step_bits_eq(gs, ws, &format!("episode {i} step {j}"));
        }
    }
}

fn assert_names_file(e: &Error, path: &Path) {
    match e {
        Error::Dataset { path: p, reason } => {
            assert_eq!(p, path, "error names another file: {e}");
            assert!(!reason.is_empty());
            assert!(e.to_string().contains(&*path.to_string_lossy()));
        }
        other => panic!("expected a Dataset error, got {other:?}"),
    }
}

// ---------------------------------------------------------------- round trips

#[test]
fn round_trip_every_field_bit_exact() {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let mut eps = vec![
        robot_episode(&mut rng, 0, 40, 20),
        robot_episode(&mut rng, 1, 5, 0),
        hand_held_episode(&mut rng, 2, 30),
        Episode::new(
            EpisodeMeta {
                episode_id: 3,
                ..EpisodeMeta::default()
            },
            Vec::new(),
        ),
    ];
    // Awkward f64s travel bit for bit: -0, subnormals, extremes, NaN payloads,
    // infinities, and a quaternion that is not quite unit.
    let odd = [
        -0.0,
        f64::MIN_POSITIVE / 3.0,
        f64::MAX,
        f64::from_bits(0x7ff8_0000_dead_beef),
        f64::NEG_INFINITY,
        1.0 + f64::EPSILON,
    ];
    let s = &mut eps[0].steps[3];
    s.task_obs[..odd.len()].copy_from_slice(&odd);
    s.gripper_width = f64::from_bits(0xfff0_0000_0000_0001);
    s.joint_positions[6] = -0.0;
    s.tcp_to_base.rotation = UnitQuaternion::new_unchecked(nalgebra::Quaternion::new(
        0.5 + f64::EPSILON,
        0.5,
        -0.5,
        0.5,
    ));
    eps[0]
        .meta
        .controller
        .gains
        .insert("odd".into(), vec![0.1 + 0.2, 1e-300, -0.0, 5e-324]);
    eps[1].meta.controller = ControllerInfo {
        name: "osc".into(),
        gains: gains(&mut rng, &["kp", "kd"], 6),
    };
    eps[1].steps[1].timestamp_ns = u64::MAX;
    eps[1].meta.seed = u64::MAX;
    eps[1].meta.episode_id = u64::MAX - 1;

    let dir = temp();
    let path = dir.path().join("rt.mcap");
    write_episodes(&path, &eps).unwrap();
    let got = read_episodes(&path).unwrap();
    assert_episodes_bits_eq(&got, &eps);
    assert_eq!(got[2].meta.source, SourceKind::HandHeld);
    assert!(got[2].steps.iter().all(|s| s.command.is_none()));
    assert_eq!(
        got[0].meta.rotation_convention,
        RotationConvention::RotationVector
    );
    assert_eq!(
        got[1].meta.rotation_convention,
        RotationConvention::EulerXyz
    );
    assert_eq!(got[0].meta.success, Some(true));
    assert_eq!(got[1].meta.success, Some(false));
    assert_eq!(got[3].meta.success, None);

    // The streaming reader and the partial reader see the same.
    let streamed: Vec<Episode> = EpisodeReader::open(&path)
        .unwrap()
        .collect::<crate::Result<_>>()
        .unwrap();
    assert_episodes_bits_eq(&streamed, &eps);
    let partial = read_episodes_partial(&path).unwrap();
    assert!(partial.error.is_none());
    assert_episodes_bits_eq(&partial.episodes, &eps);
}

#[test]
fn many_episodes_per_file_in_order() {
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let eps: Vec<Episode> = (0..60)
        .map(|i| {
            if i % 4 == 3 {
                hand_held_episode(&mut rng, i, (i % 7) as usize)
            } else {
                robot_episode(&mut rng, i, (i % 11) as usize, 3)
            }
        })
        .collect();
    let dir = temp();
    let path = dir.path().join("many.mcap");
    let mut w = DatasetWriter::create(&path).unwrap();
    for e in &eps {
        w.write_episode(e).unwrap();
    }
    assert_eq!(w.episodes_written(), 60);
    w.finish().unwrap();
    let got = read_episodes(&path).unwrap();
    assert_episodes_bits_eq(&got, &eps);
}

#[test]
fn compressed_chunks_round_trip() {
    let eps = small_dataset();
    let dir = temp();
    for compression in [ChunkCompression::Lz4, ChunkCompression::Zstd] {
        let path = dir.path().join(format!("{compression:?}.mcap"));
        let mut w = DatasetWriter::create_with(&path, WriterOptions { compression }).unwrap();
        for e in &eps {
            w.write_episode(e).unwrap();
        }
        w.finish().unwrap();
        assert_episodes_bits_eq(&read_episodes(&path).unwrap(), &eps);
    }
}

#[test]
fn meta_json_defaults_missing_fields() {
    // Old or hand-written metadata without some fields still reads.
    let m: EpisodeMeta =
        serde_json::from_str(r#"{"episode_id": 4, "source": "hand_held"}"#).unwrap();
    assert_eq!(m.episode_id, 4);
    assert_eq!(m.source, SourceKind::HandHeld);
    assert_eq!(m.rotation_convention, RotationConvention::RotationVector);
    let j = serde_json::to_value(EpisodeMeta::default()).unwrap();
    assert_eq!(j["source"], "robot");
    assert_eq!(j["rotation_convention"], "rotation_vector");
}

// ---------------------------------------------------------------- damage

/// Byte offsets just past the end of each top-level chunk record (one per
/// episode, since the writer ends a chunk after each episode), and the start
/// of every top-level record.
fn layout(bytes: &[u8]) -> (Vec<usize>, Vec<usize>) {
    let mut pos = 8;
    let (mut chunk_ends, mut starts) = (Vec::new(), Vec::new());
    while pos + 9 <= bytes.len() {
        starts.push(pos);
        let opcode = bytes[pos];
        let len = u64::from_le_bytes(bytes[pos + 1..pos + 9].try_into().unwrap()) as usize;
        let end = pos + 9 + len;
        if opcode == mcap::records::op::CHUNK {
            chunk_ends.push(end);
        }
        if opcode == mcap::records::op::FOOTER {
            break;
        }
        pos = end;
    }
    starts.push(bytes.len() - 8);
    (chunk_ends, starts)
}

/// Offsets worth damaging: all within 12 bytes of a record start (opcodes,
/// lengths, chunk headers) and every `stride`-th one elsewhere.
fn offsets(len: usize, starts: &[usize], stride: usize) -> Vec<usize> {
    (0..len)
        .filter(|&o| o % stride == 0 || starts.iter().any(|&s| o + 12 >= s && o <= s + 12))
        .collect()
}

fn partial_from_bytes(name: &Path, bytes: &[u8]) -> PartialRead {
    let reader = EpisodeReader::from_bytes(name.to_path_buf(), bytes.to_vec());
    reader::collect_partial(reader).unwrap()
}

fn strict_from_bytes(name: &Path, bytes: &[u8]) -> crate::Result<Vec<Episode>> {
    EpisodeReader::from_bytes(name.to_path_buf(), bytes.to_vec())?.collect()
}

#[test]
fn truncated_file_keeps_complete_episodes() {
    let eps = small_dataset();
    let dir = temp();
    let full = dir.path().join("full.mcap");
    write_episodes(&full, &eps).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let (ends, starts) = layout(&bytes);
    assert_eq!(ends.len(), eps.len(), "one chunk per episode");
    let name = dir.path().join("cut.mcap");

    let cuts = offsets(bytes.len(), &starts, 5);
    for (i, &len) in cuts.iter().enumerate() {
        let cut = &bytes[..len];
        let partial = partial_from_bytes(&name, cut);
        let want = ends.iter().filter(|&&e| e <= len).count();
        assert_eq!(
            partial.episodes.len(),
            want,
            "cut at {len} of {}: {:?}",
            bytes.len(),
            partial.error
        );
        assert_episodes_bits_eq(&partial.episodes, &eps[..want]);
        assert_names_file(partial.error.as_ref().expect("damage reported"), &name);
        if i % 4 == 0 {
            let err =
                strict_from_bytes(&name, cut).expect_err("a truncated file must not read cleanly");
            assert_names_file(&err, &name);
        }
    }

    // The same through the file API, at each episode's end and in between.
    let cut = dir.path().join("cut.mcap");
    for (k, &end) in ends.iter().enumerate() {
        for len in [end - 7, end, end + 3] {
            std::fs::write(&cut, &bytes[..len]).unwrap();
            let err = read_episodes(&cut).expect_err("truncated");
            assert_names_file(&err, &cut);
            let p = read_episodes_partial(&cut).unwrap();
            let want = if len >= end { k + 1 } else { k };
            assert_episodes_bits_eq(&p.episodes, &eps[..want]);
            assert_names_file(p.error.as_ref().unwrap(), &cut);
        }
    }
    // A cut inside an episode's chunk says "truncated".
    std::fs::write(&cut, &bytes[..ends[1] - 10]).unwrap();
    let msg = read_episodes(&cut).unwrap_err().to_string();
    assert!(
        msg.contains("truncated") && msg.contains("after 1 complete episode;"),
        "{msg}"
    );
}

fn check_flips(eps: &[Episode], bytes: &[u8], name: &Path, flips: &[(usize, u8)]) {
    let (ends, _) = layout(bytes);
    for (i, &(pos, mask)) in flips.iter().enumerate() {
        let mut b = bytes.to_vec();
        b[pos] ^= mask;
        let partial = partial_from_bytes(name, &b);
        let err = partial
            .error
            .unwrap_or_else(|| panic!("flip {mask:#x} at {pos} went unnoticed"));
        assert_names_file(&err, name);
        // Whatever comes back is a bit-exact prefix of the dataset, and
        // every episode whose chunk ends before the flip comes back.
        let n = partial.episodes.len();
        assert_episodes_bits_eq(&partial.episodes, &eps[..n]);
        let before = ends.iter().filter(|&&e| e <= pos).count();
        assert!(
            n >= before,
            "flip at {pos}: {n} episodes, {before} ended before it"
        );
        if i % 4 == 0 {
            assert_names_file(&strict_from_bytes(name, &b).unwrap_err(), name);
        }
    }
}

#[test]
fn flipped_bytes_are_errors_never_panics() {
    let eps = small_dataset();
    let dir = temp();
    let full = dir.path().join("full.mcap");
    write_episodes(&full, &eps).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let (_, starts) = layout(&bytes);
    let mut flips: Vec<(usize, u8)> = offsets(bytes.len(), &starts, 7)
        .into_iter()
        .map(|p| (p, 0xff))
        .collect();
    flips.extend((3..bytes.len()).step_by(13).map(|p| (p, 0x04)));
    check_flips(&eps, &bytes, &full, &flips);

    // And once through the file API.
    let bad = dir.path().join("bad.mcap");
    let mut b = bytes.clone();
    b[bytes.len() / 2] ^= 1;
    std::fs::write(&bad, &b).unwrap();
    assert_names_file(&read_episodes(&bad).unwrap_err(), &bad);
    assert!(read_episodes_partial(&bad).unwrap().error.is_some());
}

#[test]
fn flipped_bytes_in_compressed_file_are_errors() {
    let eps = small_dataset();
    let dir = temp();
    let full = dir.path().join("lz4.mcap");
    let mut w = DatasetWriter::create_with(
        &full,
        WriterOptions {
            compression: ChunkCompression::Lz4,
        },
    )
    .unwrap();
    for e in &eps {
        w.write_episode(e).unwrap();
    }
    w.finish().unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let (_, starts) = layout(&bytes);
    let flips: Vec<(usize, u8)> = offsets(bytes.len(), &starts, 11)
        .into_iter()
        .map(|p| (p, 0x5a))
        .collect();
    check_flips(&eps, &bytes, &full, &flips);
}

#[test]
fn episode_spanning_chunks_is_complete_or_absent() {
    // 2500 steps of ~560 bytes exceed the writer's 1 MiB chunk target.
    let mut rng = ChaCha8Rng::seed_from_u64(6);
    let eps = vec![
        robot_episode(&mut rng, 0, 2500, 20),
        hand_held_episode(&mut rng, 1, 3),
    ];
    let dir = temp();
    let path = dir.path().join("big.mcap");
    write_episodes(&path, &eps).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let (ends, _) = layout(&bytes);
    assert_eq!(ends.len(), 3, "the big episode takes two chunks");
    let name = dir.path().join("cut.mcap");
    for (len, want) in [
        (ends[0], 0),
        (ends[0] + 500, 0),
        (ends[1] - 1, 0),
        (ends[1], 1),
        (ends[2], 2),
    ] {
        let p = partial_from_bytes(&name, &bytes[..len]);
        assert_episodes_bits_eq(&p.episodes, &eps[..want]);
        assert!(p.error.is_some());
    }
    // Cut right after the first chunk: the episode's steps so far are not
    // returned, and the error says the file is truncated.
    let p = partial_from_bytes(&name, &bytes[..ends[0] + 5]);
    let msg = p.error.unwrap().to_string();
    assert!(
        msg.contains("truncated") && msg.contains("after 0 complete episodes"),
        "{msg}"
    );
}

/// Writes a file with this crate's channels but arbitrary messages.
fn raw_file(path: &Path, write: impl FnOnce(&mut mcap::Writer<std::fs::File>, u16, u16)) {
    let mut w = mcap::WriteOptions::new()
        .compression(None)
        .create(std::fs::File::create(path).unwrap())
        .unwrap();
    let ss = w
        .add_schema(STEP_SCHEMA_NAME, "ros2msg", STEP_SCHEMA.as_bytes())
        .unwrap();
    let es = w
        .add_schema(
            EPISODE_SCHEMA_NAME,
            "jsonschema",
            format::episode_json_schema().as_bytes(),
        )
        .unwrap();
    let step = w
        .add_channel(ss, STEP_TOPIC, "cdr", &BTreeMap::new())
        .unwrap();
    let ep = w
        .add_channel(es, EPISODE_TOPIC, "json", &BTreeMap::new())
        .unwrap();
    write(&mut w, step, ep);
    w.finish().unwrap();
}

fn put(w: &mut mcap::Writer<std::fs::File>, channel: u16, sequence: u32, data: &[u8]) {
    let header = mcap::records::MessageHeader {
        channel_id: channel,
        sequence,
        log_time: 0,
        publish_time: 0,
    };
    w.write_to_known_channel(&header, data).unwrap();
}

fn put_step(w: &mut mcap::Writer<std::fs::File>, channel: u16, seq: u32, episode: u64) {
    let mut buf = Vec::new();
    format::encode_step(&mut buf, episode, &Step::default());
    put(w, channel, seq, &buf);
}

fn put_end(w: &mut mcap::Writer<std::fs::File>, channel: u16, seq: u32, episode: u64, n: u64) {
    let msg = serde_json::json!({
        "format_version": 1, "step_count": n, "meta": {"episode_id": episode}
    });
    put(w, channel, seq, msg.to_string().as_bytes());
}

#[test]
fn inconsistent_episodes_are_damage() {
    let dir = temp();
    let path = dir.path().join("raw.mcap");
    type Writes = Box<dyn FnOnce(&mut mcap::Writer<std::fs::File>, u16, u16)>;
    let cases: Vec<(&str, Writes)> = vec![
        (
            "is incomplete: 2 steps",
            Box::new(|w, s, e| {
                put_end(w, e, 0, 9, 0);
                put_step(w, s, 0, 3);
                put_step(w, s, 1, 3);
            }),
        ),
        (
            "has 2 steps but its completion message says 3",
            Box::new(|w, s, e| {
                put_step(w, s, 0, 3);
                put_step(w, s, 1, 3);
                put_end(w, e, 0, 3, 3);
            }),
        ),
        (
            "a step of episode 4 follows 1 steps of episode 3",
            Box::new(|w, s, _| {
                put_step(w, s, 0, 3);
                put_step(w, s, 0, 4);
            }),
        ),
        (
            "step 2 of episode 3 where step 1 was expected",
            Box::new(|w, s, _| {
                put_step(w, s, 0, 3);
                put_step(w, s, 2, 3);
            }),
        ),
        (
            "number 1 in the file where number 0 was expected",
            Box::new(|w, _, e| put_end(w, e, 1, 0, 0)),
        ),
        (
            "undecodable step message",
            Box::new(|w, s, _| put(w, s, 0, &[0, 1, 0, 0, 1, 2, 3])),
        ),
        (
            "undecodable episode message",
            Box::new(|w, _, e| put(w, e, 0, b"{\"step_count\": -1}")),
        ),
    ];
    for (want, write) in cases {
        raw_file(&path, write);
        let p = read_episodes_partial(&path).unwrap();
        let err = p.error.expect(want);
        assert_names_file(&err, &path);
        assert!(err.to_string().contains(want), "{err} lacks {want:?}");
        assert!(read_episodes(&path).is_err());
    }
    // The first case still returns its one complete (empty) episode.
    raw_file(&path, |w, s, e| {
        put_end(w, e, 0, 9, 0);
        put_step(w, s, 0, 3);
    });
    assert_eq!(read_episodes_partial(&path).unwrap().episodes.len(), 1);
}

#[test]
fn empty_and_foreign_files_give_clear_errors() {
    let dir = temp();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    let e = read_episodes(&empty).unwrap_err();
    assert_names_file(&e, &empty);
    assert!(e.to_string().contains("empty file"), "{e}");
    let p = read_episodes_partial(&empty).unwrap();
    assert!(p.episodes.is_empty() && p.error.is_some());

    let text = dir.path().join("notes.mcap");
    std::fs::write(&text, b"episode,step,x\n0,0,0.4\n0,1,0.41\n").unwrap();
    let e = read_episodes(&text).unwrap_err();
    assert_names_file(&e, &text);
    assert!(e.to_string().contains("not an MCAP file"), "{e}");

    let tiny = dir.path().join("tiny.mcap");
    std::fs::write(&tiny, b"\x89MC").unwrap();
    let e = read_episodes(&tiny).unwrap_err();
    assert_names_file(&e, &tiny);

    let missing = dir.path().join("missing.mcap");
    assert!(matches!(read_episodes(&missing), Err(Error::Io { .. })));
    assert!(matches!(
        read_episodes_partial(&missing),
        Err(Error::Io { .. })
    ));

    // Bytes after the end magic are damage too.
    let good = dir.path().join("good.mcap");
    write_episodes(&good, &small_dataset()).unwrap();
    let mut b = std::fs::read(&good).unwrap();
    b.extend_from_slice(b"junk");
    std::fs::write(&good, &b).unwrap();
    let e = read_episodes(&good).unwrap_err();
    assert!(e.to_string().contains("after the end"), "{e}");
    assert_eq!(read_episodes_partial(&good).unwrap().episodes.len(), 4);
}

#[test]
fn truncated_at_every_byte_of_a_small_file() {
    // Two tiny episodes: every prefix of the file, not a sample of them.
    let mut rng = ChaCha8Rng::seed_from_u64(21);
    let eps = vec![
        robot_episode(&mut rng, 0, 2, 1),
        hand_held_episode(&mut rng, 1, 1),
    ];
    let dir = temp();
    let full = dir.path().join("small.mcap");
    write_episodes(&full, &eps).unwrap();
    let bytes = std::fs::read(&full).unwrap();
    let (ends, _) = layout(&bytes);
    let name = dir.path().join("cut.mcap");
    for len in 0..bytes.len() {
        let partial = match EpisodeReader::from_bytes(name.clone(), bytes[..len].to_vec()) {
            Ok(r) => reader::collect_partial(Ok(r)).unwrap(),
            Err(e) => {
                assert_eq!(len, 0, "only an empty file fails to open: {e}");
                continue;
            }
        };
        let want = ends.iter().filter(|&&e| e <= len).count();
        assert_eq!(
            partial.episodes.len(),
            want,
            "cut at {len} of {}",
            bytes.len()
        );
        assert_episodes_bits_eq(&partial.episodes, &eps[..want]);
        assert_names_file(partial.error.as_ref().expect("damage reported"), &name);
    }
    assert_eq!(partial_from_bytes(&name, &bytes).episodes.len(), 2);
}

#[test]
fn duplicate_episode_ids_are_refused_on_write_and_damage_on_read() {
    let mut rng = ChaCha8Rng::seed_from_u64(22);
    let a = robot_episode(&mut rng, 5, 3, 2);
    let dir = temp();
    let path = dir.path().join("dup.mcap");
    let mut w = DatasetWriter::create(&path).unwrap();
    w.write_episode(&a).unwrap();
    let e = w.write_episode(&a).unwrap_err();
    assert!(
        e.to_string().contains("episode 5 is already in this file"),
        "{e}"
    );
    // The refused episode left nothing behind.
    w.finish().unwrap();
    assert_episodes_bits_eq(&read_episodes(&path).unwrap(), std::slice::from_ref(&a));

    // A file from elsewhere with a repeated id keeps the episodes before it.
    raw_file(&path, |w, s, e| {
        put_step(w, s, 0, 7);
        put_end(w, e, 0, 7, 1);
        put_step(w, s, 0, 8);
        put_end(w, e, 1, 8, 1);
        put_step(w, s, 0, 7);
        put_end(w, e, 2, 7, 1);
    });
    let p = read_episodes_partial(&path).unwrap();
    assert_eq!(p.episodes.len(), 2);
    let err = p.error.unwrap();
    assert_names_file(&err, &path);
    assert!(
        err.to_string()
            .contains("episode id 7 appears twice (episodes number 0 and 2"),
        "{err}"
    );
}

#[test]
fn wrong_schemas_and_encodings_are_named() {
    let dir = temp();
    let path = dir.path().join("schema.mcap");
    type Make = fn(&mut mcap::Writer<std::fs::File>);
    let cases: Vec<(&str, Make)> = vec![
        ("unsupported encoding `jsonschema`", |w| {
            w.add_schema(STEP_SCHEMA_NAME, "jsonschema", b"{}").unwrap();
        }),
        ("unsupported message encoding `json`", |w| {
            let s = w
                .add_schema(STEP_SCHEMA_NAME, "ros2msg", STEP_SCHEMA.as_bytes())
                .unwrap();
            let c = w
                .add_channel(s, STEP_TOPIC, "json", &BTreeMap::new())
                .unwrap();
            put(w, c, 0, b"{}");
        }),
        (
            // A step message whose bytes follow another schema.
            "undecodable step message",
            |w| {
                let s = w
                    .add_schema(STEP_SCHEMA_NAME, "ros2msg", STEP_SCHEMA.as_bytes())
                    .unwrap();
                let c = w
                    .add_channel(s, STEP_TOPIC, "cdr", &BTreeMap::new())
                    .unwrap();
                put(w, c, 0, &[0, 1, 0, 0, 0x42, 0x42]);
            },
        ),
    ];
    for (want, make) in cases {
        let mut w = mcap::WriteOptions::new()
            .compression(None)
            .create(std::fs::File::create(&path).unwrap())
            .unwrap();
        make(&mut w);
        w.finish().unwrap();
        let p = read_episodes_partial(&path).unwrap();
        let err = p.error.unwrap_or_else(|| panic!("{want}: read cleanly"));
        assert_names_file(&err, &path);
        assert!(err.to_string().contains(want), "{err} lacks {want:?}");
    }
    // A foreign MCAP file (other schemas only) reads as zero episodes, cleanly.
    let mut w = mcap::WriteOptions::new()
        .create(std::fs::File::create(&path).unwrap())
        .unwrap();
    let s = w
        .add_schema("tf2_msgs/msg/TFMessage", "ros2msg", b"x")
        .unwrap();
    let c = w.add_channel(s, "/tf", "cdr", &BTreeMap::new()).unwrap();
    put(&mut w, c, 0, &[0, 1, 0, 0]);
    w.finish().unwrap();
    assert!(read_episodes(&path).unwrap().is_empty());
}

#[test]
fn a_file_still_being_written_gives_its_flushed_episodes() {
    let eps = small_dataset();
    let dir = temp();
    let path = dir.path().join("live.mcap");
    let mut w = DatasetWriter::create(&path).unwrap();
    let live = || dir.path().join(&dir_names(dir.path())[0]);
    // Nothing written yet: no complete episode, a clear error.
    let p = read_episodes_partial(live()).unwrap();
    assert!(p.episodes.is_empty() && p.error.is_some());
    for k in 1..=2 {
        w.write_episode(&eps[k - 1]).unwrap();
        let p = read_episodes_partial(live()).unwrap();
        assert_episodes_bits_eq(&p.episodes, &eps[..k]);
        let err = p.error.expect("an unfinished file is incomplete");
        assert!(err.to_string().contains("truncated"), "{err}");
    }
    w.finish().unwrap();
    assert_episodes_bits_eq(&read_episodes(&path).unwrap(), &eps[..2]);
}

// ---------------------------------------------------------------- atomicity and validation

fn dir_names(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn writes_are_atomic() {
    let eps = small_dataset();
    let dir = temp();
    let path = dir.path().join("ds.mcap");

    // Nothing at the target until finish; a hidden temp file beside it.
    let mut w = DatasetWriter::create(&path).unwrap();
    w.write_episode(&eps[0]).unwrap();
    assert!(!path.exists());
    let names = dir_names(dir.path());
    assert_eq!(names.len(), 1);
    assert!(names[0].starts_with(".ds.mcap.tmp-"), "{names:?}");
    // Dropped without finish: the temp file is gone, no target.
    drop(w);
    assert!(dir_names(dir.path()).is_empty());

    // An old dataset at the target survives until the new one is finished.
    write_episodes(&path, &eps[..1]).unwrap();
    assert_eq!(dir_names(dir.path()), vec!["ds.mcap".to_string()]);
    let mut w = DatasetWriter::create(&path).unwrap();
    for e in &eps {
        w.write_episode(e).unwrap();
    }
    assert_eq!(read_episodes(&path).unwrap().len(), 1);
    w.finish().unwrap();
    assert_eq!(dir_names(dir.path()), vec!["ds.mcap".to_string()]);
    assert_episodes_bits_eq(&read_episodes(&path).unwrap(), &eps);

    // Two writers to one target do not share a temp file.
    let a = DatasetWriter::create(&path).unwrap();
    let b = DatasetWriter::create(&path).unwrap();
    assert_eq!(dir_names(dir.path()).len(), 3);
    drop((a, b));
    assert_eq!(dir_names(dir.path()), vec!["ds.mcap".to_string()]);

    // A relative path with no directory part works (temp in the current dir
    // is not exercised here; a bare directory is refused).
    assert!(DatasetWriter::create(dir.path().join("..")).is_err());
}

#[test]
fn invalid_episodes_are_rejected_before_writing() {
    let mut rng = ChaCha8Rng::seed_from_u64(3);
    let good = robot_episode(&mut rng, 0, 4, 3);
    let dir = temp();
    let path = dir.path().join("v.mcap");
    let mut w = DatasetWriter::create(&path).unwrap();

    let mut bad = good.clone();
    bad.steps[2].task_obs.push(0.0);
    let e = w.write_episode(&bad).unwrap_err();
    assert!(
        e.to_string().contains("step 2") && e.to_string().contains("task observations"),
        "{e}"
    );

    let mut bad = good.clone();
    bad.steps[1].joint_positions.truncate(3);
    assert!(w.write_episode(&bad).is_err());

    let mut bad = good.clone();
    bad.meta.controller.gains.get_mut("kq").unwrap()[1] = f64::NAN;
    let e = w.write_episode(&bad).unwrap_err();
    assert!(e.to_string().contains("kq[1]"), "{e}");

    let mut bad = good.clone();
    bad.meta.control_rate_hz = f64::INFINITY;
    assert!(w.write_episode(&bad).is_err());

    // Absent joints are fine even with names; the writer is still usable and
    // the rejected episodes left nothing behind.
    let mut ok = good.clone();
    ok.meta.episode_id = 1;
    ok.steps.iter_mut().for_each(|s| s.joint_positions.clear());
    w.write_episode(&good).unwrap();
    w.write_episode(&ok).unwrap();
    w.finish().unwrap();
    assert_episodes_bits_eq(&read_episodes(&path).unwrap(), &[good, ok]);
}

// ---------------------------------------------------------------- third-party view

#[test]
fn layout_is_what_the_schemas_say() {
    let mut rng = ChaCha8Rng::seed_from_u64(4);
    let eps = vec![
        robot_episode(&mut rng, 11, 3, 2),
        hand_held_episode(&mut rng, 12, 2),
    ];
    let dir = temp();
    let path = dir.path().join("layout.mcap");
    write_episodes(&path, &eps).unwrap();
    let bytes = std::fs::read(&path).unwrap();

    // The generic MCAP reader (indexed summary, as Foxglove uses) agrees.
    let summary = mcap::Summary::read(&bytes).unwrap().expect("summary");
    let mut topics: Vec<(String, String, String, String)> = summary
        .channels
        .values()
        .map(|c| {
            let s = c.schema.as_ref().unwrap();
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                s.name.clone(),
                s.encoding.clone(),
            )
        })
        .collect();
    topics.sort();
    let t = |a: &str, b: &str, c: &str, d: &str| (a.into(), b.into(), c.into(), d.into());
    assert_eq!(
        topics,
        vec![
            t("/episode", "json", "space_rs.Episode", "jsonschema"),
            t("/step", "cdr", "space_rs_msgs/msg/Step", "ros2msg"),
            t(
                "/tcp_pose",
                "cdr",
                "foxglove_msgs/msg/PoseInFrame",
                "ros2msg"
            ),
        ]
    );
    let js: serde_json::Value = serde_json::from_slice(
        &summary
            .schemas
            .values()
            .find(|s| s.name == EPISODE_SCHEMA_NAME)
            .unwrap()
            .data,
    )
    .unwrap();
    assert_eq!(
        js["properties"]["meta"]["properties"]["source"]["enum"][1],
        "hand_held"
    );

    let mut steps = Vec::new();
    let mut poses = Vec::new();
    let mut episodes = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        match m.channel.topic.as_str() {
            STEP_TOPIC => steps.push(m),
            POSE_TOPIC => poses.push(m),
            EPISODE_TOPIC => episodes.push(m),
            other => panic!("unexpected topic {other}"),
        }
    }
    assert_eq!((steps.len(), poses.len(), episodes.len()), (5, 5, 2));

    // Step CDR at the offsets the schema implies (XCDR1, 8-aligned f64
    // counted after the 4-byte header).
    let s0 = &eps[0].steps[0];
    let d = &steps[0].data;
    let f = |o: usize| f64::from_le_bytes(d[o..o + 8].try_into().unwrap());
    let u = |o: usize| u32::from_le_bytes(d[o..o + 4].try_into().unwrap());
    assert_eq!(&d[..4], &[0, 1, 0, 0]);
    assert_eq!(u64::from_le_bytes(d[4..12].try_into().unwrap()), 11);
    assert_eq!(
        u64::from_le_bytes(d[12..20].try_into().unwrap()),
        s0.timestamp_ns
    );
    assert_eq!(steps[0].log_time, s0.timestamp_ns);
    assert_eq!(f(20), s0.tcp_to_base.position.x);
    assert_eq!(f(44), s0.tcp_to_base.rotation.i);
    assert_eq!(f(68), s0.tcp_to_base.rotation.w);
    assert_eq!(f(76), s0.gripper_width);
    assert_eq!(f(84), s0.gripper_target);
    assert_eq!(u(92), 6); // command length at offset 88 after the header
    assert_eq!(f(100), s0.command.unwrap()[0]); // padded to 96
    assert_eq!(u(148), 7); // joints length at 144
    assert_eq!(f(156), s0.joint_positions[0]); // padded to 152
    assert_eq!(u(212), 2); // task obs length at 208
    assert_eq!(f(220), s0.task_obs[0]);
    assert_eq!(d.len(), 236);
    // Hand-held: empty command, no padding after an empty sequence.
    let d = &steps[3].data;
    let u = |o: usize| u32::from_le_bytes(d[o..o + 4].try_into().unwrap());
    assert_eq!((u(92), u(96), u(100)), (0, 0, 0));
    assert_eq!(d.len(), 104);

    // Pose channel: PoseInFrame in frame "base", same pose and time.
    let (sec, nsec, frame, pose) = decode_pose_in_frame(&poses[1].data).unwrap();
    let s1 = &eps[0].steps[1];
    assert_eq!(frame, BASE_FRAME_ID);
    assert_eq!(
        sec as u64 * 1_000_000_000 + nsec as u64,
        s1.timestamp_ns
            .min(i32::MAX as u64 * 1_000_000_000 + 999_999_999)
    );
    assert_eq!(pose_bits(&pose), pose_bits(&s1.tcp_to_base));

    // Episode message: JSON with the step count and metadata.
    let v: serde_json::Value = serde_json::from_slice(&episodes[1].data).unwrap();
    assert_eq!(v["format_version"], 1);
    assert_eq!(v["step_count"], 2);
    assert_eq!(v["meta"]["episode_id"], 12);
    assert_eq!(v["meta"]["source"], "hand_held");
}

#[test]
fn schema_texts_are_well_formed() {
    // Dependencies are split by lines of '=' and named "MSG: pkg/Type", every
    // complex type used has a definition, and field lines are "type name".
    for (text, deps) in [
        (
            STEP_SCHEMA,
            &[
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
            ][..],
        ),
        (
            POSE_SCHEMA,
            &[
                "builtin_interfaces/Time",
                "geometry_msgs/Pose",
                "geometry_msgs/Point",
                "geometry_msgs/Quaternion",
            ][..],
        ),
    ] {
        let sections: Vec<&str> = text.split(&format!("{}\n", "=".repeat(80))).collect();
        assert_eq!(sections.len(), deps.len() + 1);
        let mut defined: Vec<&str> = Vec::new();
        for (i, sec) in sections.iter().enumerate().skip(1) {
            let first = sec.lines().next().unwrap();
            assert_eq!(first, format!("MSG: {}", deps[i - 1]));
            defined.push(deps[i - 1]);
        }
        for sec in &sections {
            for line in sec
                .lines()
                .filter(|l| !l.starts_with('#') && !l.starts_with("MSG:"))
            {
                let parts: Vec<&str> = line.split_whitespace().collect();
                assert_eq!(parts.len(), 2, "field line {line:?}");
                let ty = parts[0].trim_end_matches("[]");
                if ty.contains('/') {
                    assert!(defined.contains(&ty), "{ty} has no definition");
                }
            }
        }
    }
    let _ = format::episode_json_schema();
}

/// Writes a sample dataset for checking with third-party readers:
/// `SPACE_RS_SAMPLE_MCAP=/tmp/s.mcap cargo test -p space-core export_sample -- --ignored`.
#[test]
#[ignore = "writes a file for external tools; run by hand"]
fn export_sample() {
    let Some(path) = std::env::var_os("SPACE_RS_SAMPLE_MCAP").map(PathBuf::from) else {
        return;
    };
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let eps = vec![
        robot_episode(&mut rng, 0, 300, 20),
        hand_held_episode(&mut rng, 1, 50),
        robot_episode(&mut rng, 2, 10, 0),
    ];
    write_episodes(&path, &eps).unwrap();
    let json = path.with_extension("json");
    std::fs::write(&json, serde_json::to_vec(&eps).unwrap()).unwrap();
}

#[test]
fn compression_names_round_trip() {
    assert_eq!(ChunkCompression::ALL.len(), ChunkCompression::NAMES.len());
    for (c, name) in ChunkCompression::ALL
        .into_iter()
        .zip(ChunkCompression::NAMES)
    {
        assert_eq!(c.to_string(), *name);
        assert_eq!(name.parse::<ChunkCompression>().unwrap(), c);
        assert_eq!(serde_json::to_value(c).unwrap(), *name);
    }
    assert!("rar".parse::<ChunkCompression>().is_err());
}
