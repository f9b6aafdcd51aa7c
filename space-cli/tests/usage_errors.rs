//! Every flag value that makes no sense, on every subcommand, is a one-line
//! usage error with exit code 2 that names the flag, before any work starts
//! (no model, dataset or robot is needed to be told).

use std::time::{Duration, Instant};

mod common;
use common::{space, stderr};

/// (arguments, a piece of the message that must appear).
const CASES: &[(&str, &str)] = &[
    // clap-level: unknown flags, missing values, bad numbers
    ("bogus", "unrecognized subcommand"),
    ("train --lr 0.1", "--lr"),
    ("train --epochs", "--epochs"),
    ("train --epochs ten", "ten"),
    ("train --epochs -1", "-1"),
    ("merge", "INPUTS"),
    // train
    ("train --epochs 0", "--epochs"),
    ("train --batch 0", "--batch"),
    ("train --obs-std-floor nan", "--obs-std-floor"),
    ("train --obs-std-floor -1", "--obs-std-floor"),
    ("train --obs-std-floor 0", "--obs-std-floor"),
    ("train --threads 0", "--threads"),
    // record
    ("record --task juggle", "juggle"),
    ("record --episodes 0", "--episodes"),
    ("record --rate-hz nan", "rate"),
    ("record --rate-hz 0", "rate"),
    ("record --rate-hz -15", "rate"),
    ("record --rate-hz 100000", "rate"),
    ("record --kp-scale 0", "kp"),
    ("record --kp-scale -1", "kp"),
    ("record --kp-scale nan", "kp"),
    ("record --payload-kg -1", "payload"),
    ("record --payload-kg nan", "payload"),
    ("record --payload-kg 1e9", "payload"),
    ("record --object-mass-kg 0", "--object-mass-kg"),
    ("record --object-mass-kg -0.1", "--object-mass-kg"),
    ("record --fleet 0", "--fleet"),
    ("record --fleet 3 --fleet-spread -1", "--fleet-spread"),
    ("record --fleet-spread nan", "--fleet-spread"),
    ("record --threads 0", "--threads"),
    ("record --plant mujoco", "mujoco"),
    ("record --controller pid", "pid"),
    ("record --robot ur5 --controller droid", "droid"),
    ("record --robot hand --unit fr3-unit-2", "hand has no unit"),
    ("record --shard 2/2", "shard"),
    ("record --layouts sideways", "sideways"),
    ("record --compression rar", "rar"),
    // eval
    ("eval --faults gremlins", "gremlins"),
    ("eval --rollouts 0", "--rollouts"),
    ("eval --execute 0", "--execute"),
    ("eval --calib-trajectories 0", "calib"),
    ("eval --calib-steps 0", "calib"),
    ("eval --calib-pattern zig", "zig"),
    ("eval --executor magic", "magic"),
    ("eval --threads 0", "--threads"),
    ("eval --shard 3/2", "shard"),
    ("eval --continuous --shard 0/2", "--continuous"),
    ("eval --kp-scale nan", "kp"),
    ("eval --rate-hz -5", "rate"),
    ("eval --object-mass-kg -1", "--object-mass-kg"),
    ("eval --plant nominal", "nominal"),
    // reproduce
    ("reproduce --rollouts 0", "--rollouts"),
    ("reproduce --seeds 0", "--seeds"),
    ("reproduce --threads 0", "--threads"),
    ("reproduce --shard x", "shard"),
    ("reproduce --only everything", "everything"),
    ("reproduce --quick --full", "--full"),
    // calibrate
    ("calibrate --trajectories 0", "trajector"),
    ("calibrate --steps 0", "steps"),
    ("calibrate --kp-scale inf", "kp"),
    ("calibrate --payload-kg -0.5", "payload"),
    ("calibrate --robot kuka", "kuka"),
    ("calibrate --robot fr3 --unit ur5-unit-1", "ur5-unit-1"),
    // replay
    ("replay --episodes 0", "--episodes"),
    ("replay --waypoints 0", "--waypoints"),
    ("replay --rate-hz 0", "rate"),
    ("replay --from abb:x", "abb"),
    // demo
    ("demo --alpha 0", "alpha"),
    ("demo --alpha 3", "alpha"),
    ("demo --alpha nan", "alpha"),
    ("demo --sag-mm nan", "sag"),
    ("demo --goals 0", "goals"),
    ("demo --ticks 0", "ticks"),
];

#[test]
fn every_nonsense_value_is_a_one_line_usage_error_naming_the_flag() {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (args, needle) in CASES {
        let start = Instant::now();
        let out = space()
            .args(args.split_whitespace())
            .current_dir(dir.path())
            .output()
            .unwrap();
        let took = start.elapsed();
        let err = stderr(&out);
        let lines = err.trim().lines().count();
        // Nothing was written to the working folder: no run started.
        let left = std::fs::read_dir(dir.path()).unwrap().count();
        let ok = out.status.code() == Some(2)
            && lines == 1
            && err.contains(needle)
            && took < Duration::from_secs(20)
            && left == 0;
        if !ok {
            failures.push(format!(
                "`space {args}`: exit {:?}, {lines} lines, {took:?}, {left} files left: {}",
                out.status.code(),
                err.trim()
            ));
            for e in std::fs::read_dir(dir.path()).unwrap() {
                let p = e.unwrap().path();
                std::fs::remove_dir_all(&p)
                    .or_else(|_| std::fs::remove_file(&p))
                    .unwrap();
            }
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

#[test]
fn help_and_version_still_print_and_exit_zero() {
    for args in [&["--help"][..], &["--version"], &["eval", "--help"]] {
        let out = space().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{args:?}");
        assert!(!out.stdout.is_empty());
    }
}
