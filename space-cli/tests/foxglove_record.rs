//! `space eval --record N` writes rollouts.mcap that a third-party reader
//! (the `mcap` crate) reads as Foxglove messages: the three schemas by
//! name, JSON throughout, every transform chaining to `base`, the TCP
//! where the rollout's path trace has it, the rollouts on separate time
//! ranges, the table and the object in the scene; results.json links it.
//! Without `--record` no file is written.

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

use common::{json, ok, space, train_tiny};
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

/// One message of the file: topic, schema name, log time, parsed JSON.
struct Msg {
    topic: String,
    log_time: u64,
    data: Value,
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
        let expected = match m.channel.topic.as_str() {
            "/tf" => "foxglove.FrameTransform",
            "/scene" => "foxglove.SceneUpdate",
            "/annotations" => "foxglove.Log",
            t => panic!("unexpected topic {t}"),
        };
        assert_eq!(schema.name, expected);
        assert_eq!(schema.encoding, "jsonschema");
        assert_eq!(m.channel.message_encoding, "json");
        let _: Value = serde_json::from_slice(&schema.data).expect("the schema is JSON");
        let data: Value = serde_json::from_slice(&m.data).expect("every message is JSON");
        // the timestamps inside are the log time
        let ns =
            |ts: &Value| ts["sec"].as_u64().unwrap() * 1_000_000_000 + ts["nsec"].as_u64().unwrap();
        if m.channel.topic == "/scene" {
            for e in data["entities"].as_array().unwrap() {
                assert_eq!(ns(&e["timestamp"]), m.log_time, "/scene");
            }
        } else {
            assert_eq!(ns(&data["timestamp"]), m.log_time, "{}", m.channel.topic);
        }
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
    for (k, p) in notes.chunks(2).enumerate() {
        let start = p[0].data["message"].as_str().unwrap();
        assert!(
            start.contains(&format!("rollout {k}")) && start.contains("seed"),
            "{start}"
        );
        assert_eq!(p[0].data["level"], 2);
        let end = p[1].data["message"].as_str().unwrap();
        let o = &r["eval"]["outcomes"][k];
        if o["success"].as_bool().unwrap() {
            assert!(end.contains("success"), "{end}");
            assert_eq!(p[1].data["level"], 2);
        } else {
            assert!(end.contains("failure"), "{end}");
            assert_eq!(p[1].data["level"], 3);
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
    for m in msgs.iter().filter(|m| m.topic == "/tf") {
        let child = m.data["child_frame_id"].as_str().unwrap().to_string();
        let p = m.data["parent_frame_id"].as_str().unwrap().to_string();
        assert_ne!(child, p);
        let q = &m.data["rotation"];
        let n: f64 = ["x", "y", "z", "w"]
            .iter()
            .map(|k| q[k].as_f64().unwrap().powi(2))
            .sum();
        assert!((n - 1.0).abs() < 1e-9, "unit quaternion: {q}");
        if child == "tcp" {
            let t = &m.data["translation"];
            let xyz = ["x", "y", "z"].map(|k| t[k].as_f64().unwrap());
            assert!(
                xyz.iter().map(|v| v * v).sum::<f64>().sqrt() < 1.5,
                "{xyz:?}"
            );
            tcp[rollout_of(m.log_time)].push(xyz);
        }
        parent.insert(child, p);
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
    // path at least at the end of each rollout, and stable ids.
    let scenes: Vec<&Msg> = msgs.iter().filter(|m| m.topic == "/scene").collect();
    assert_eq!(scenes.len(), tcp[0].len() + tcp[1].len());
    let mut paths = 0;
    for s in &scenes {
        let entities = s.data["entities"].as_array().unwrap();
        let ids: BTreeSet<&str> = entities.iter().map(|e| e["id"].as_str().unwrap()).collect();
        assert_eq!(ids.len(), entities.len(), "ids are unique in an update");
        for id in ["table", "object0", "fingers", "arm"] {
            assert!(ids.contains(id), "{id} in {ids:?}");
        }
        paths += ids.contains("tcp_path") as usize;
        for e in entities {
            assert_eq!(e["frame_id"], "base");
            for k in [
                "arrows",
                "spheres",
                "cylinders",
                "triangles",
                "texts",
                "models",
                "metadata",
            ] {
                assert!(e[k].as_array().unwrap().is_empty(), "{k}");
            }
            assert_eq!(e["lifetime"], serde_json::json!({"sec": 0, "nsec": 0}));
            assert_eq!(e["frame_locked"], false);
        }
        let table = entities.iter().find(|e| e["id"] == "table").unwrap();
        let c = &table["cubes"][0];
        let top =
            c["pose"]["position"]["z"].as_f64().unwrap() + c["size"]["z"].as_f64().unwrap() / 2.0;
        assert!(top.abs() < 1e-12, "table top at {top}");
        let object = entities.iter().find(|e| e["id"] == "object0").unwrap();
        assert!(object["cubes"][0]["size"]["x"].as_f64().unwrap() > 0.0);
        let fingers = entities.iter().find(|e| e["id"] == "fingers").unwrap();
        assert_eq!(fingers["cubes"].as_array().unwrap().len(), 2);
        for e in entities.iter().filter(|e| e["id"] == "tcp_path") {
            assert_eq!(e["lines"][0]["type"], 0);
            for c in ["r", "g", "b", "a"] {
                let v = e["lines"][0]["color"][c].as_f64().unwrap();
                assert!((0.0..=1.0).contains(&v));
            }
        }
    }
    // every 5 ticks and the end: far fewer than every update, at least one a rollout
    assert!(
        paths >= 2 && paths * 3 < scenes.len(),
        "{paths} of {}",
        scenes.len()
    );
    let last = scenes.last().unwrap();
    assert!(last.data["entities"]
        .as_array()
        .unwrap()
        .iter()
        .any(|e| e["id"] == "tcp_path"));
}
