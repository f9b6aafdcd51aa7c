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
    ("train --learning-rate 0.1", "--learning-rate"),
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
    ("train --val-rollouts 0", "--val-rollouts"),
    ("train --val-every -1", "-1"),
    // record
    ("record --perturb-rate 0.9", "--perturb-rate"),
    ("record --speed-spread 2", "--speed-spread"),
    ("record --wrist-speed 0.5", "--wrist-speed"),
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
    ("eval --execute 2 --ensemble-decay 0.01", "not both"),
    ("eval --ensemble-decay -1", "--ensemble-decay"),
    ("eval --ensemble-decay fast", "neither `off` nor a decay"),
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

/// Run every case in an empty folder: exit 2, one line holding the needle,
/// within `limit`, nothing written.
fn assert_usage_errors<'a>(cases: impl IntoIterator<Item = (String, &'a str)>, limit: Duration) {
    let dir = tempfile::tempdir().unwrap();
    let mut failures = Vec::new();
    for (args, needle) in cases {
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
            && took < limit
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
fn every_nonsense_value_is_a_one_line_usage_error_naming_the_flag() {
    assert_usage_errors(
        CASES.iter().map(|(a, n)| (a.to_string(), *n)),
        Duration::from_secs(20),
    );
}

/// Every size flag of every subcommand, and the range a value outside it
/// must be refused with (`None`: refused before its range matters, e.g.
/// `eval` with no checkpoint).
const SIZE_FLAGS: &[(&str, &str, Option<&str>)] = &[
    ("calibrate", "--trajectories", Some("[1, 1000]")),
    ("calibrate", "--steps", Some("[1, 10000]")),
    ("record", "--episodes", Some("[1, 10000]")),
    ("record", "--fleet", Some("[1, 1000]")),
    ("record", "--threads", Some("[1, 256]")),
    ("train", "--epochs", Some("[1, 100000]")),
    ("train", "--horizon", Some("[1, 128]")),
    ("train", "--batch", Some("[1, 16384]")),
    ("train", "--steps-per-epoch", Some("[1, 100000]")),
    ("train", "--threads", Some("[1, 256]")),
    ("train", "--hidden", Some("[1, 2048]")),
    ("train", "--val-every", Some("[0, 100000]")),
    ("train", "--val-rollouts", Some("[1, 10000]")),
    ("eval", "--rollouts", Some("[1, 10000]")),
    ("eval", "--threads", Some("[1, 256]")),
    ("eval", "--calib-trajectories", Some("[1, 1000]")),
    ("eval", "--calib-steps", Some("[1, 10000]")),
    // Bounded by the policy's chunk length, known once a checkpoint is read.
    ("eval", "--execute", None),
    ("replay", "--episodes", Some("[1, 100]")),
    ("replay", "--waypoints", Some("[1, 1000]")),
    ("demo", "--goals", Some("[1, 1000]")),
    ("demo", "--ticks", Some("[1, 1000]")),
    ("reproduce", "--rollouts", Some("[1, 10000]")),
    ("reproduce", "--seeds", Some("[1, 100]")),
    ("reproduce", "--threads", Some("[1, 256]")),
];

/// Real-valued settings with their ranges, at their extremes.
const VALUE_FLAGS: &[(&str, &str, &str)] = &[
    ("record", "--rate-hz", "(0, 100] Hz"),
    ("calibrate", "--kp-scale", "(0, 20]"),
    ("replay", "--payload-kg", "[0, 5] kg"),
    ("record", "--object-mass-kg", "(0, 5] kg"),
    ("eval", "--object-mass-kg", "(0, 5] kg"),
    ("record", "--fleet-spread", "[0, 1]"),
    ("demo", "--alpha", "(0, 2]"),
    ("demo", "--sag-mm", "[-20, 20] mm"),
    ("train", "--obs-noise", "[0, 1]"),
    ("train", "--shift-augment", "[0, 0.2]"),
    ("train", "--dropout", "[0, 0.9]"),
    ("train", "--lr", "[0.00001, 1]"),
    ("train", "--val-fraction", "[0, 1)"),
];

#[test]
fn every_size_at_its_extremes_is_a_usage_error_not_an_abort() {
    let mut cases = Vec::new();
    for (cmd, flag, range) in SIZE_FLAGS {
        for v in ["100000000", &usize::MAX.to_string()] {
            let needle = match range {
                Some(r) => format!("{flag} must be in {r}, got {v}"),
                None => "no checkpoint".to_string(),
            };
            cases.push((format!("{cmd} {flag} {v}"), needle));
        }
        // One past usize::MAX does not parse at all.
        cases.push((
            format!("{cmd} {flag} 18446744073709551616"),
            flag.to_string(),
        ));
    }
    for (cmd, flag, range) in VALUE_FLAGS {
        for v in ["1e308", "-1e308", "inf", "nan"] {
            cases.push((
                format!("{cmd} {flag} {v}"),
                format!("{flag} must be in {range}"),
            ));
        }
    }
    // The calibration pairs M × K are bounded together too.
    for (cmd, m, k) in [
        ("calibrate", "--trajectories", "--steps"),
        ("eval", "--calib-trajectories", "--calib-steps"),
    ] {
        cases.push((
            format!("{cmd} {m} 1000 {k} 10000"),
            format!("{m} × {k} must be in [1, 1000000], got 10000000"),
        ));
    }
    let cases: Vec<(String, String)> = cases;
    assert_usage_errors(
        cases.iter().map(|(a, n)| (a.clone(), n.as_str())),
        Duration::from_secs(5),
    );
}

#[test]
fn help_lists_the_values_of_every_enumerated_flag() {
    let cases: &[(&str, &[&str])] = &[
        (
            "record",
            &[
                "pnp-box",
                "marker-from-cup",
                "pnp-bowl", // --task
                "fr3",
                "ur5", // --robot
                "fr3-unit-1",
                "fr3-unit-2",
                "ur5-unit-1",
                "ideal", // --unit
                "droid",
                "osc", // --controller
                "rapier",
                "nominal", // --plant
                "random",
                "eval", // --layouts
                "none",
                "lz4",
                "zstd", // --compression
                "(0, 100] Hz",
                "[1, 10000]", // ranges
            ],
        ),
        (
            "calibrate",
            &["fr3-unit-2", "circle", "square", "[1, 1000]"],
        ),
        ("replay", &["ur5-unit-1", "rapier", "[1, 100]", "tasks"]),
        (
            "eval",
            &[
                "stack",
                "fr3-unit-2",
                "osc",
                "adapter-offline",
                "adapter-online",
                "accumulate",
                "gain-tuned",
                "circle",
                "dropout",
                "slip",
                "FILE.toml",
                "[1, 10000]",
            ],
        ),
        (
            "train",
            &[
                "[1, 16384]",
                "[1, 100000]",
                "[1, 256]",
                "[0, 100000]",
                "[1, 128]", // --horizon
                "gelu",
                "tanh",        // --activation
                "per-channel", // --action-scale
            ],
        ),
        ("demo", &["(0, 2]", "[1, 1000]"]),
        (
            "reproduce",
            &["calib-traj", "many-units", "alternatives", "[1, 100]"],
        ),
    ];
    for (cmd, values) in cases {
        let out = space().args([cmd, "--help"]).output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{cmd}");
        let text = String::from_utf8_lossy(&out.stdout);
        for v in *values {
            assert!(
                text.contains(v),
                "`space {cmd} --help` does not list `{v}`:\n{text}"
            );
        }
    }
}

#[test]
fn help_and_version_still_print_and_exit_zero() {
    for args in [&["--help"][..], &["--version"], &["eval", "--help"]] {
        let out = space().args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(0), "{args:?}");
        assert!(!out.stdout.is_empty());
    }
}
