//! `space eval --live` serves Foxglove's WebSocket protocol: a plain
//! WebSocket client (not the SDK) offering Foxglove's subprotocol gets the
//! server's info and the three topics advertised with Foxglove's schema
//! names, subscribes, and receives every rollout's transforms (chained to
//! `base`, stamped with the wall clock) and its start and end notes; the
//! evaluation then ends and writes its results as without `--live`.

mod common;

use std::io::{BufRead, BufReader};
use std::process::Stdio;
use std::time::{Duration, SystemTime, UNIX_EPOCH};

use common::{json, space, train_tiny};
use foxglove::schemas::{FrameTransform, Log};
use foxglove::Decode;
use serde_json::Value;
use tungstenite::client::IntoClientRequest;
use tungstenite::Message;

#[test]
fn eval_live_streams_the_rollouts_to_a_foxglove_websocket_client() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path();
    train_tiny(&d.join("train"), &[]);
    let mut child = space()
        .args([
            "eval",
            "--rollouts",
            "2",
            "--calib-trajectories",
            "2",
            "--calib-steps",
            "30",
            "--threads",
            "1",
            "--live",
            "127.0.0.1:0",
            "--live-speed",
            "40",
            "--model",
        ])
        .arg(d.join("train/model"))
        .arg("--out")
        .arg(d.join("eval"))
        .stderr(Stdio::piped())
        .stdout(Stdio::null())
        .spawn()
        .unwrap();

    // The address it serves on, from its first line.
    let mut stderr = BufReader::new(child.stderr.take().unwrap());
    let mut line = String::new();
    let url = loop {
        line.clear();
        assert!(
            stderr.read_line(&mut line).unwrap() > 0,
            "no address printed"
        );
        if let Some(rest) = line.split("live view on ").nth(1) {
            break rest.split(':').take(3).collect::<Vec<_>>().join(":");
        }
    };
    // keep draining stderr so the child never blocks on a full pipe
    let drain = std::thread::spawn(move || {
        let mut rest = String::new();
        for l in stderr.lines() {
            rest.push_str(&l.unwrap());
            rest.push('\n');
        }
        rest
    });
    assert!(url.starts_with("ws://127.0.0.1:"), "{url}");

    let mut req = url.as_str().into_client_request().unwrap();
    req.headers_mut()
        .insert("Sec-WebSocket-Protocol", "foxglove.sdk.v1".parse().unwrap());
    let (mut ws, response) = tungstenite::connect(req).unwrap();
    assert_eq!(
        response.headers()["sec-websocket-protocol"],
        "foxglove.sdk.v1"
    );
    if let tungstenite::stream::MaybeTlsStream::Plain(s) = ws.get_mut() {
        s.set_read_timeout(Some(Duration::from_secs(60))).unwrap();
    }

    // serverInfo, then the channels
    let mut channels: Vec<Value> = Vec::new();
    let mut server_info = false;
    while channels.len() < 3 {
        let Message::Text(t) = ws.read().unwrap() else {
            continue;
        };
        let v: Value = serde_json::from_str(&t).unwrap();
        match v["op"].as_str().unwrap() {
            "serverInfo" => {
                server_info = true;
                assert_eq!(v["name"], "space eval");
            }
            "advertise" => channels.extend(v["channels"].as_array().unwrap().iter().cloned()),
            _ => {}
        }
    }
    assert!(server_info);
    let id_of = |topic: &str, schema: &str| {
        let c = channels
            .iter()
            .find(|c| c["topic"] == topic)
            .unwrap_or_else(|| panic!("{topic} advertised: {channels:?}"));
        assert_eq!(c["schemaName"], schema);
        assert_eq!(c["encoding"], "protobuf");
        c["id"].as_u64().unwrap()
    };
    let tf = id_of("/tf", "foxglove.FrameTransform");
    let notes = id_of("/annotations", "foxglove.Log");
    id_of("/scene", "foxglove.SceneUpdate");
    let subscribe = serde_json::json!({
        "op": "subscribe",
        "subscriptions": [{"id": 1, "channelId": tf}, {"id": 2, "channelId": notes}],
    });
    ws.send(Message::Text(subscribe.to_string().into()))
        .unwrap();

    // Binary message data: opcode 1, subscription id, log time, payload.
    let now_ns = || {
        SystemTime::now()
            .duration_since(UNIX_EPOCH)
            .unwrap()
            .as_nanos() as u64
    };
    let subscribed_ns = now_ns();
    let (mut transforms, mut ends, mut starts) = (0, 0, 0);
    let mut last_log_time = 0;
    while ends < 2 {
        let Message::Binary(b) = ws.read().unwrap() else {
            continue;
        };
        assert_eq!(b[0], 1, "message data");
        let sub = u32::from_le_bytes(b[1..5].try_into().unwrap());
        let log_time = u64::from_le_bytes(b[5..13].try_into().unwrap());
        assert!(log_time >= last_log_time, "log times never go back");
        last_log_time = log_time;
        // the wall clock at the start, then simulated time at 40 × the
        // wall clock's pace (1 s of slack for the first subscription)
        let now = now_ns();
        assert!(
            log_time + 1_000_000_000 > subscribed_ns
                && log_time < now + 40 * (now - subscribed_ns) + 1_000_000_000,
            "{log_time} vs subscribed at {subscribed_ns}, now {now}"
        );
        let payload = &b[13..];
        match sub {
            1 => {
                let t = FrameTransform::decode(payload).unwrap();
                assert_eq!(t.parent_frame_id, "base");
                assert!(t.child_frame_id == "tcp" || t.child_frame_id.starts_with("link"));
                assert_eq!(t.timestamp.unwrap().total_nanos(), log_time);
                transforms += 1;
            }
            2 => {
                let l = Log::decode(payload).unwrap();
                let k = starts.max(1) - 1;
                if l.message.contains("layout") {
                    assert_eq!(
                        l.message,
                        format!("rollout {starts}: layout {starts}, seed {starts}")
                    );
                    starts += 1;
                } else {
                    assert!(
                        l.message.starts_with(&format!("rollout {k}: ")),
                        "{}",
                        l.message
                    );
                    ends += 1;
                }
            }
            s => panic!("subscription {s}"),
        }
    }
    assert_eq!(starts, 2);
    assert!(transforms > 2 * 8 * 10, "{transforms} transforms");
    // a viewer that leaves lets the server stop at once
    ws.close(None).unwrap();
    while ws.read().is_ok() {}

    let status = child.wait().unwrap();
    let err = drain.join().unwrap();
    assert!(status.success(), "{err}");
    let r = json(&d.join("eval/results.json"));
    assert_eq!(r["eval"]["outcomes"].as_array().unwrap().len(), 2);
}
