//! `space record` writes demos.mcap beside the dataset: every kept
//! demonstration as Foxglove scenes (protobuf, Foxglove's schema names),
//! on the dataset's own timeline (each TCP transform at the log time of
//! the dataset's step with the same pose), each demo noted at its start
//! and end; `--no-view` writes none.

mod common;

use std::path::Path;

use common::{json, merge, ok, space};
use foxglove::schemas::{FrameTransform, Log};
use foxglove::Decode;
use space_core::dataset::read_episodes;

fn record(out: &Path, extra: &[&str]) {
    ok(space()
        .args([
            "record",
            "--task",
            "pnp-box",
            "--episodes",
            "3",
            "--seed",
            "7",
            "--threads",
            "2",
        ])
        .args(extra)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap());
}

/// The log times of a topic's messages in an MCAP file.
fn log_times(path: &Path, topic: &str) -> Vec<u64> {
    let bytes = std::fs::read(path).unwrap();
    mcap::MessageStream::new(&bytes)
        .unwrap()
        .map(Result::unwrap)
        .filter(|m| m.channel.topic == topic)
        .map(|m| m.log_time)
        .collect()
}

/// The view in `out` holds every episode of the dataset beside it, each
/// TCP transform at the log time of the step with the same pose, and a
/// start and an end note per demo.
fn check_view(out: &Path, n: usize) {
    let view = out.join("demos.mcap");
    let episodes = read_episodes(out.join("episodes.mcap")).unwrap();
    assert_eq!(episodes.len(), n);
    let bytes = std::fs::read(&view).unwrap();
    let (mut tcp, mut notes) = (Vec::new(), Vec::new());
    for m in mcap::MessageStream::new(&bytes).unwrap() {
        let m = m.unwrap();
        let schema = m.channel.schema.as_ref().unwrap();
        assert_eq!(schema.encoding, "protobuf");
        match m.channel.topic.as_str() {
            "/tf" => {
                assert_eq!(schema.name, "foxglove.FrameTransform");
                let t = FrameTransform::decode(&m.data[..]).unwrap();
                assert_eq!(t.parent_frame_id, "base");
                if t.child_frame_id == "tcp" {
                    tcp.push((m.log_time, t.translation.unwrap()));
                }
            }
            "/annotations" => {
                assert_eq!(schema.name, "foxglove.Log");
                notes.push(Log::decode(&m.data[..]).unwrap().message);
            }
            "/scene" => assert_eq!(schema.name, "foxglove.SceneUpdate"),
            t => panic!("topic {t}"),
        }
    }
    // one TCP transform per dataset step, at that step's log time, where
    // the dataset has the TCP
    let steps: Vec<_> = episodes.iter().flat_map(|e| &e.steps).collect();
    let times = log_times(&out.join("episodes.mcap"), "/tcp_pose");
    assert_eq!(tcp.len(), steps.len());
    assert_eq!(times.len(), steps.len());
    for ((&(t, p), s), &want) in tcp.iter().zip(&steps).zip(&times) {
        assert_eq!(t, want, "the view's log time is the dataset's");
        let q = s.tcp_to_base.position;
        assert!(
            (p.x - q.x).abs() < 1e-12 && (p.y - q.y).abs() < 1e-12 && (p.z - q.z).abs() < 1e-12
        );
    }
    let want: Vec<String> = episodes
        .iter()
        .flat_map(|e| {
            let m = &e.meta;
            [
                format!("demo {}: seed {}", m.episode_id, m.seed),
                format!("demo {}: success", m.episode_id),
            ]
        })
        .collect();
    assert_eq!(notes, want);
}

#[test]
fn record_writes_a_foxglove_view_of_its_demos_on_the_datasets_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("rec");
    record(&out, &[]);
    let view = out.join("demos.mcap");
    let r = json(&out.join("results.json"));
    assert_eq!(r["view"].as_str().unwrap(), view.to_str().unwrap());

    check_view(&out, 3);

    let quiet = dir.path().join("quiet");
    record(&quiet, &["--no-view"]);
    assert!(!quiet.join("demos.mcap").exists());
    assert!(json(&quiet.join("results.json")).get("view").is_none());
}

/// A record fanned out in two shards and merged has one view, on the
/// merged dataset's timeline, its demos in episode order.
#[test]
fn merged_record_shards_have_one_view_on_the_merged_timeline() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    let mut shards = Vec::new();
    for i in 0..2 {
        let out = d.join(format!("s{i}"));
        ok(space()
            .args([
                "record",
                "--task",
                "pnp-box",
                "--episodes",
                "4",
                "--seed",
                "7",
            ])
            .args(["--threads", "1", "--shard", &format!("{i}/2"), "--out"])
            .arg(&out)
            .output()
            .unwrap());
        shards.push(out);
    }
    let merged = d.join("merged");
    merge(&shards, &merged);
    let r = json(&merged.join("results.json"));
    assert!(r["view"].as_str().unwrap().ends_with("demos.mcap"));
    check_view(&merged, 4);
}
