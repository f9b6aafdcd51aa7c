//! `space eval --record N` writes rollouts.mcap that a third-party reader
//! (the `mcap` crate) reads as Foxglove messages: the three schemas by
//! name, protobuf with the schemas embedded, every transform chaining to `base`, the TCP
//! where the rollout's path trace has it, the rollouts on separate time
//! ranges, the table and the object in the scene; results.json links it.
//! Without `--record` no file is written.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::{json, merge, ok, space, train_tiny};
use foxglove::schemas::{FrameTransform, Log, SceneUpdate, Timestamp};
use foxglove::Decode;
use serde_json::Value;

fn eval(model: &Path, out: &Path, extra: &[&str]) -> Value {
    ok(space()
        .args([
            "eval",
            "--rollouts",
            "2",
            "--calib-trajectories",
            "2",
            "--calib-steps",
            "30",
            "--threads",
            "2",
            "--model",
        ])
        .arg(model)
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
    json(&out.join("results.json"))
}

/// One message of the file: topic, log time, the decoded message.
struct Msg {
    topic: String,
    log_time: u64,
    data: Data,
}

enum Data {
    Tf(FrameTransform),
    Scene(SceneUpdate),
    Note(Log),
}

fn ns(t: &Option<Timestamp>) -> u64 {
    t.expect("a timestamp").total_nanos()
}

fn read_mcap(path: &Path) -> Vec<Msg> {
    let bytes = std::fs::read(path).unwrap();
    let mut out = Vec::new();
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m
            .channel
            .schema
            .as_ref()
            .expect("every channel has a schema");
        assert_eq!(schema.encoding, "protobuf");
        assert_eq!(m.channel.message_encoding, "protobuf");
        assert!(!schema.data.is_empty(), "the schema is embedded");
        let data = match (m.channel.topic.as_str(), schema.name.as_str()) {
            ("/tf", "foxglove.FrameTransform") => {
                let t = FrameTransform::decode(&m.data[..]).unwrap();
                assert_eq!(ns(&t.timestamp), m.log_time, "/tf");
                Data::Tf(t)
            }
            ("/scene", "foxglove.SceneUpdate") => {
                let u = SceneUpdate::decode(&m.data[..]).unwrap();
                for e in &u.entities {
                    assert_eq!(ns(&e.timestamp), m.log_time, "/scene");
                }
                Data::Scene(u)
            }
            ("/annotations", "foxglove.Log") => {
                let l = Log::decode(&m.data[..]).unwrap();
                assert_eq!(ns(&l.timestamp), m.log_time, "/annotations");
                Data::Note(l)
            }
            (t, s) => panic!("unexpected topic {t} with schema {s}"),
        };
        out.push(Msg {
            topic: m.channel.topic.clone(),
            log_time: m.log_time,
            data,
        });
    }
    out
}

#[test]
fn eval_record_writes_an_mcap_foxglove_shows_and_no_record_writes_none() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    train_tiny(&d.join("train"), &[]);
    let model = d.join("train/model");

    // Default: no recording.
    let plain = eval(&model, &d.join("plain"), &[]);
    assert!(!d.join("plain/rollouts.mcap").exists());
    assert!(plain
        .get("recordings")
        .is_none_or(|r| r.as_array().unwrap().is_empty()));

    // --record 2 (with --trace, for the TCP path to compare with).
    let out = d.join("rec");
    let r = eval(&model, &out, &["--record", "2", "--trace"]);
    assert_eq!(r["recordings"], serde_json::json!(["rollouts.mcap"]));
    let path = out.join("rollouts.mcap");
    let size = std::fs::metadata(&path).unwrap().len();
    eprintln!("rollouts.mcap: {size} bytes");
    // recording does not change the rollouts
    for (a, b) in plain["eval"]["outcomes"]
        .as_array()
        .unwrap()
        .iter()
        .zip(r["eval"]["outcomes"].as_array().unwrap())
    {
        assert_eq!(a["ticks"], b["ticks"]);
        assert_eq!(a["end"], b["end"]);
    }
    let msgs = read_mcap(&path);

    // Two rollouts on separate time ranges, from their start and end notes.
    let notes: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/annotations").collect();
    assert_eq!(notes.len(), 4);
    let ranges: Vec<(u64, u64)> = notes
        .chunks(2)
        .map(|p| (p[0].log_time, p[1].log_time))
        .collect();
    assert!(ranges[0].0 < ranges[0].1 && ranges[0].1 < ranges[1].0 && ranges[1].0 < ranges[1].1);
    assert!(ranges[1].0 - ranges[0].1 >= 1_000_000_000, "{ranges:?}");
    let log_of = |m: &Msg| match &m.data {
        Data::Note(l) => l.clone(),
        _ => unreachable!(),
    };
    for (k, p) in notes.chunks(2).enumerate() {
        let (first, last) = (log_of(p[0]), log_of(p[1]));
        assert!(
            first.message.contains(&format!("rollout {k}")) && first.message.contains("seed"),
            "{}",
            first.message
        );
        assert_eq!(first.level, 2);
        let o = &r["eval"]["outcomes"][k];
        if o["success"].as_bool().unwrap() {
            assert!(last.message.contains("success"), "{}", last.message);
            assert_eq!(last.level, 2);
        } else {
            assert!(last.message.contains("failure"), "{}", last.message);
            assert_eq!(last.level, 3);
        }
    }
    let rollout_of = |t: u64| {
        ranges
            .iter()
            .position(|(a, b)| (*a..=*b).contains(&t))
            .unwrap_or_else(|| panic!("log time {t} outside both rollouts"))
    };

    // Every transform chains to `base`.
    let mut parent: BTreeMap<String, String> = BTreeMap::new();
    let mut tcp: Vec<Vec<[f64; 3]>> = vec![vec![], vec![]];
    for m in &msgs {
        let Data::Tf(t) = &m.data else { continue };
        let child = t.child_frame_id.clone();
        assert_ne!(child, t.parent_frame_id);
        let q = t.rotation.unwrap();
        let n = q.x * q.x + q.y * q.y + q.z * q.z + q.w * q.w;
        assert!((n - 1.0).abs() < 1e-9, "unit quaternion: {q:?}");
        if child == "tcp" {
            let v = t.translation.unwrap();
            let xyz = [v.x, v.y, v.z];
            assert!(
                xyz.iter().map(|v| v * v).sum::<f64>().sqrt() < 1.5,
                "{xyz:?}"
            );
            tcp[rollout_of(m.log_time)].push(xyz);
        }
        parent.insert(child, t.parent_frame_id.clone());
    }
    let frames: BTreeSet<&str> = parent.keys().map(String::as_str).collect();
    for f in ["tcp", "link1", "link7"] {
        assert!(frames.contains(f), "{f} in {frames:?}");
    }
    for start in parent.keys() {
        let mut f = start.as_str();
        let mut steps = 0;
        while f != "base" {
            f = parent
                .get(f)
                .unwrap_or_else(|| panic!("{start}: {f} has no parent"));
            steps += 1;
            assert!(steps < 20, "{start}: a cycle");
        }
    }
    // The TCP transform is the rollout's measured TCP: after tick k it is
    // the path trace's row k (the first transform is the reset).
    for (k, rows) in tcp.iter().enumerate() {
        let trace = r["eval"]["outcomes"][k]["path_trace"].as_array().unwrap();
        let ticks = r["eval"]["outcomes"][k]["ticks"].as_u64().unwrap() as usize;
        assert_eq!(trace.len(), ticks);
        assert_eq!(rows.len(), ticks + 1, "the reset and every tick");
        for (row, want) in rows[1..].iter().zip(trace) {
            for i in 0..3 {
                let w = want[i].as_f64().unwrap();
                assert!((row[i] - w).abs() < 1e-9, "rollout {k}: {row:?} vs {want}");
            }
        }
    }

    // The scene: the table (top at z = 0), the object, the fingers, the
    // policy's plan, the path every few ticks (grey) and once more at each rollout's end,
    // coloured by its outcome, and stable ids.
    let scenes: Vec<(&Msg, &SceneUpdate)> = msgs
        .iter()
        .filter_map(|m| match &m.data {
            Data::Scene(u) => Some((m, u)),
            _ => None,
        })
        .collect();
    assert_eq!(scenes.len(), tcp[0].len() + tcp[1].len() + 2);
    let mut paths = 0;
    let mut ends = Vec::new();
    let (mut plans, mut no_plan) = (0, Vec::new());
    for (m, s) in &scenes {
        let ids: BTreeSet<&str> = s.entities.iter().map(|e| e.id.as_str()).collect();
        assert_eq!(ids.len(), s.entities.len(), "ids are unique in an update");
        for e in &s.entities {
            assert_eq!(e.frame_id, "base");
            assert!(e.arrows.is_empty() && e.spheres.is_empty() && e.cylinders.is_empty());
            assert!(e.triangles.is_empty() && e.texts.is_empty() && e.models.is_empty());
            assert!(e.metadata.is_empty());
            let life = e.lifetime.unwrap();
            assert_eq!((life.sec(), life.nsec()), (0, 0));
            assert!(!e.frame_locked);
        }
        if ids == BTreeSet::from(["tcp_path"]) {
            // a rollout's last update: only its path, coloured by outcome
            let c = s.entities[0].lines[0].color.unwrap();
            ends.push((rollout_of(m.log_time), (c.r, c.g, c.b)));
            continue;
        }
        for id in ["table", "object0", "fingers", "arm"] {
            assert!(ids.contains(id), "{id} in {ids:?}");
        }
        paths += ids.contains("tcp_path") as usize;
        let table = s.entities.iter().find(|e| e.id == "table").unwrap();
        let c = &table.cubes[0];
        let top = c.pose.unwrap().position.unwrap().z + c.size.unwrap().z / 2.0;
        assert!(top.abs() < 1e-12, "table top at {top}");
        let object = s.entities.iter().find(|e| e.id == "object0").unwrap();
        assert!(object.cubes[0].size.unwrap().x > 0.0);
        let fingers = s.entities.iter().find(|e| e.id == "fingers").unwrap();
        assert_eq!(fingers.cubes.len(), 2);
        // the policy's chunk (16 actions) from the pose it was planned at,
        // from the first tick on
        match s.entities.iter().find(|e| e.id == "plan") {
            Some(p) => {
                assert_eq!(p.lines[0].points.len(), 17);
                plans += 1;
            }
            None => no_plan.push(m.log_time),
        }
        for e in s.entities.iter().filter(|e| e.id == "tcp_path") {
            assert_eq!(e.lines[0].r#type, 0, "LINE_STRIP");
            let c = e.lines[0].color.unwrap();
            for v in [c.r, c.g, c.b, c.a] {
                assert!((0.0..=1.0).contains(&v));
            }
        }
    }
    // every 5 ticks: far fewer than every update, at least one a rollout
    assert!(
        paths >= 2 && paths * 3 < scenes.len(),
        "{paths} of {}",
        scenes.len()
    );
    assert_eq!(ends.len(), 2, "one final path per rollout");
    // only the resets come before a plan
    assert_eq!(no_plan, [ranges[0].0, ranges[1].0]);
    assert_eq!(plans, tcp[0].len() + tcp[1].len() - 2);
    for (k, (rgb, o)) in ends
        .iter()
        .map(|e| e.1)
        .zip(r["eval"]["outcomes"].as_array().unwrap())
        .enumerate()
    {
        assert_eq!(ends[k].0, k);
        let green = rgb.1 > rgb.0;
        assert_eq!(
            green,
            o["success"].as_bool().unwrap(),
            "rollout {k}: {rgb:?}"
        );
    }
}

/// An evaluation fanned out in two shards, each recording its rollouts
/// below N, merges into one rollouts.mcap: every rollout in index order,
/// one after another on one timeline.
#[test]
fn merged_eval_shards_join_their_recordings_in_rollout_order() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    train_tiny(&d.join("train"), &[]);
    let model = d.join("train/model");
    let mut shards = Vec::new();
    for i in 0..2 {
        let out = d.join(format!("s{i}"));
        let shard = format!("{i}/2");
        eval(
            &model,
            &out,
            &["--rollouts", "4", "--record", "4", "--shard", &shard],
        );
        shards.push(out);
    }
    let merged = d.join("merged");
    merge(&shards, &merged);
    let r = json(&merged.join("results.json"));
    assert_eq!(r["recordings"], serde_json::json!(["rollouts.mcap"]));
    let msgs = read_mcap(&merged.join("rollouts.mcap"));
    let notes: Vec<(u64, String)> = msgs
        .iter()
        .filter_map(|m| match &m.data {
            Data::Note(l) => Some((m.log_time, l.message.clone())),
            _ => None,
        })
        .collect();
    assert_eq!(notes.len(), 8);
    for (k, p) in notes.chunks(2).enumerate() {
        assert!(p[0].1.starts_with(&format!("rollout {k}: layout")), "{p:?}");
        assert!(p[1].1.starts_with(&format!("rollout {k}: ")), "{p:?}");
    }
    assert!(notes.windows(2).all(|w| w[0].0 < w[1].0), "one timeline");
    assert_eq!(notes[0].0, 0);
    let times: Vec<u64> = msgs.iter().map(|m| m.log_time).collect();
    assert!(times.windows(2).all(|w| w[0] <= w[1]));
}
