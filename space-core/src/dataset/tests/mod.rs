//! Tests of the dataset module: round trips, atomicity, layout (damage
//! tests are in `damage`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use nalgebra::{UnitQuaternion, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use super::format::{self, decode_pose_in_frame};
use super::reader;
use super::*;
use crate::{Error, Pose, RotationConvention, Vec6};

mod damage;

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
        rotation_convention: if id.is_multiple_of(2) {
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

/// Episodes whose clocks all restart at 0 play one after the other: each
/// starts `EPISODE_GAP_NS` after the previous one's last step, with its
/// steps' spacing kept, on the steps, the poses and the episode messages;
/// each episode's range is in its message and in a metadata record; the
/// steps read back with their own timestamps.
#[test]
fn episodes_follow_each_other_on_one_timeline() {
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let period = 66_666_667u64;
    let eps: Vec<Episode> = (0..3)
        .map(|i| {
            let mut e = robot_episode(&mut rng, 20 + i, 4 + i as usize, 2);
            for (k, s) in e.steps.iter_mut().enumerate() {
                s.timestamp_ns = k as u64 * period;
            }
            e
        })
        .collect();
    let dir = temp();
    let path = dir.path().join("timeline.mcap");
    write_episodes(&path, &eps).unwrap();
    let bytes = std::fs::read(&path).unwrap();
    let mut by_topic: BTreeMap<String, Vec<(u64, u64)>> = BTreeMap::new();
    let mut messages = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let (sec, nsec) = if m.channel.topic == POSE_TOPIC {
            let (s, n, _, _) = decode_pose_in_frame(&m.data).unwrap();
            (s as u64, n as u64)
        } else {
            (0, 0)
        };
        by_topic
            .entry(m.channel.topic.clone())
            .or_default()
            .push((m.log_time, sec * 1_000_000_000 + nsec));
        if m.channel.topic == EPISODE_TOPIC {
            messages.push(serde_json::from_slice::<serde_json::Value>(&m.data).unwrap());
        }
    }
    // the expected log times: episode 0 at 0, 3 periods; episode 1 one gap
    // later, 4 periods; episode 2 …
    let mut want = Vec::new();
    let mut start = 0;
    let mut ranges = Vec::new();
    for e in &eps {
        let n = e.steps.len() as u64;
        want.extend((0..n).map(|k| start + k * period));
        let end = start + (n - 1) * period;
        ranges.push((start, end));
        start = end + EPISODE_GAP_NS;
    }
    let log = |topic: &str| -> Vec<u64> { by_topic[topic].iter().map(|m| m.0).collect() };
    assert_eq!(log(STEP_TOPIC), want);
    assert_eq!(log(POSE_TOPIC), want);
    let pose_stamps: Vec<u64> = by_topic[POSE_TOPIC].iter().map(|m| m.1).collect();
    assert_eq!(pose_stamps, want, "the pose's own stamp is its log time");
    assert_eq!(
        log(EPISODE_TOPIC),
        ranges.iter().map(|r| r.1).collect::<Vec<_>>()
    );
    for (m, r) in messages.iter().zip(&ranges) {
        assert_eq!(m["log_time_ns"], serde_json::json!([r.0, r.1]));
    }
    // the metadata records name each episode's range
    let summary = mcap::Summary::read(&bytes).unwrap().unwrap();
    let mut found = Vec::new();
    for idx in &summary.metadata_indexes {
        let md = mcap::read::metadata(&bytes, idx).unwrap();
        found.push((
            md.name.clone(),
            md.metadata["episode_id"].clone(),
            md.metadata["log_time_start_ns"].parse::<u64>().unwrap(),
            md.metadata["log_time_end_ns"].parse::<u64>().unwrap(),
        ));
    }
    let expected: Vec<_> = eps
        .iter()
        .zip(&ranges)
        .map(|(e, r)| {
            let id = e.meta.episode_id;
            (format!("episode {id}"), id.to_string(), r.0, r.1)
        })
        .collect();
    assert_eq!(found, expected);
    // the steps keep their own clock
    assert_episodes_bits_eq(&read_episodes(&path).unwrap(), &eps);
}
