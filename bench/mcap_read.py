#!/usr/bin/env python3
"""Python anchor for `mcap_read`: read a space-rs MCAP dataset into episodes.

Times three ways of reading the same files that
`space-core/examples/read_throughput.rs` times (`read_episodes`):

* `struct` (the anchor of the table): Python's `mcap` reader
  (`make_reader(f, validate_crcs=True)`, `iter_messages(log_time_order=False)`,
  i.e. file order, as the Rust reader streams it), every `/step` message
  decoded from its CDR bytes with `struct.unpack_from` (the layout of
  space-core/src/dataset/format.rs: encapsulation header, u64 episode_id,
  u64 timestamp_ns, Pose = 7 float64, 2 float64, three float64 sequences),
  into one tuple per step (pose, widths, command tuple or None, joint list,
  task-obs list), grouped into episodes at each `/episode` message, whose
  JSON is parsed with `json.loads`; `/tcp_pose` messages are passed over
  without decoding (the Rust reader skips that channel too);
* `raw`: the same iteration over every message with no decoding at all
  (messages/s; a bound no decoding Python reader can beat);
* `mcap_ros2`: `iter_decoded_messages` with `mcap_ros2`'s generic ros2msg
  decoder for `/step` (what a Python user gets without writing a decoder),
  plus `json.loads` for `/episode`; only when `mcap_ros2` is installed.

Each: one warm-up read, then `--repeats` timed reads, median. Prints one JSON
object on stdout.
"""

import argparse
import json
import os
import statistics
import struct
import sys
import time

from mcap.reader import make_reader

HEAD = struct.Struct("<QQ9d")  # episode_id, timestamp_ns, pose(7), width, target
U32 = struct.Struct("<I")


def decode_step(data):
    """CDR (XCDR1 LE) `space_rs_msgs/msg/Step` -> (episode_id, step tuple)."""
    if data[1] != 1:
        raise ValueError("not little-endian CDR")
    v = HEAD.unpack_from(data, 4)
    pos = 4 + HEAD.size  # 92: offsets are relative to byte 4, so 88 there
    seqs = []
    for _ in range(3):
        (n,) = U32.unpack_from(data, pos)
        pos += 4
        if n:
            pos += (-(pos - 4)) % 8
            seqs.append(struct.unpack_from(f"<{n}d", data, pos))
            pos += 8 * n
        else:
            seqs.append(())
    command = seqs[0] if seqs[0] else None
    step = (v[1], v[2:9], v[9], v[10], command, list(seqs[1]), list(seqs[2]))
    return v[0], step


def read_struct(path):
    episodes = []
    pending = []
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _schema, channel, msg in reader.iter_messages(log_time_order=False):
            topic = channel.topic
            if topic == "/step":
                _eid, step = decode_step(msg.data)
                pending.append(step)
            elif topic == "/episode":
                meta = json.loads(msg.data)
                episodes.append((meta, pending))
                pending = []
    return episodes


def read_raw(path):
    n = 0
    nbytes = 0
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True)
        for _schema, _channel, msg in reader.iter_messages(log_time_order=False):
            n += 1
            nbytes += len(msg.data)
    return n, nbytes


def read_ros2(path):
    from mcap_ros2.decoder import DecoderFactory

    episodes = []
    pending = []
    with open(path, "rb") as f:
        reader = make_reader(f, validate_crcs=True, decoder_factories=[DecoderFactory()])
        for _schema, channel, msg, decoded in reader.iter_decoded_messages(
            topics=["/step"], log_time_order=False
        ):
            pending.append(decoded)
        f.seek(0)
        reader = make_reader(f, validate_crcs=True)
        for _schema, _channel, msg in reader.iter_messages(
            topics=["/episode"], log_time_order=False
        ):
            episodes.append(json.loads(msg.data))
    return len(episodes), len(pending)


def timed(fn, path, repeats):
    fn(path)  # warm-up (page cache, imports)
    ts = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn(path)
        ts.append(time.perf_counter() - t0)
    return statistics.median(ts), min(ts)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("files", nargs="+")
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--no-ros2", action="store_true")
    args = ap.parse_args()
    try:
        import mcap_ros2  # noqa: F401

        have_ros2 = not args.no_ros2
    except ImportError:
        have_ros2 = False
    out = []
    for path in args.files:
        eps = read_struct(path)
        steps = sum(len(s) for _, s in eps)
        # sanity: the decoded step count matches each episode's own record
        for meta, s in eps:
            if meta.get("step_count", len(s)) != len(s):
                raise SystemExit(f"{path}: step count mismatch")
        messages, payload_bytes = read_raw(path)
        med, mn = timed(read_struct, path, args.repeats)
        raw_med, _ = timed(read_raw, path, args.repeats)
        row = {
            "file": path,
            "bytes": os.path.getsize(path),
            "episodes": len(eps),
            "steps": steps,
            "messages": messages,
            "payload_bytes": payload_bytes,
            "struct_median_s": med,
            "struct_min_s": mn,
            "struct_steps_per_s": steps / med,
            "raw_median_s": raw_med,
            "raw_messages_per_s": messages / raw_med,
        }
        if have_ros2:
            r_med, _ = timed(read_ros2, path, max(1, min(args.repeats, 3)))
            row["ros2_median_s"] = r_med
            row["ros2_steps_per_s"] = steps / r_med
        out.append(row)
    import mcap

    versions = {"mcap": getattr(mcap, "__version__", "?")}
    if have_ros2:
        import mcap_ros2

        versions["mcap_ros2"] = getattr(mcap_ros2, "__version__", "?")
    json.dump({"versions": versions, "files": out}, sys.stdout, indent=1)
    print()


if __name__ == "__main__":
    main()
