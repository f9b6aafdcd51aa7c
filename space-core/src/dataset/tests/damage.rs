//! Damage tests of the dataset reader: truncated files, flipped bytes,
//! inconsistent or duplicated episodes, foreign files, wrong schemas and
//! files still being written. Fixtures come from the parent test module.

use super::*;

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
