//! Recording: episodes carry everything both policy kinds train from, round
//! trip through MCAP, and are deterministic for a seed (whatever the thread
//! count); fleets and hand-held recordings.

use space_core::dataset::{read_episodes, SourceKind};
use space_sim::tasks::record::{
    record, record_observed, record_to_file, Fleet, LayoutMode, RecordConfig, Source,
};
use space_sim::tasks::{TaskConfig, TaskKind, TaskObs};

fn config(episodes: usize) -> RecordConfig {
    RecordConfig {
        task: TaskConfig::new(TaskKind::PnpBox),
        episodes,
        seed: 42,
        ..Default::default()
    }
}

#[test]
fn recorded_episodes_round_trip_and_are_deterministic() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("pnp-box.mcap");
    let cfg = config(2);
    let stats = record_to_file(&cfg, &path).unwrap();
    assert_eq!(stats.kept, 2);
    let back = read_episodes(&path).unwrap();
    let (again, _) = record(&cfg).unwrap();
    assert_eq!(back, again, "file round trip and determinism");
    // Bit-identical poses.
    for (a, b) in back.iter().zip(&again) {
        for (s, t) in a.steps.iter().zip(&b.steps) {
            assert_eq!(
                s.tcp_to_base.position.x.to_bits(),
                t.tcp_to_base.position.x.to_bits()
            );
        }
    }
    // observed on two threads: every attempt is reported once, with its outcome
    let (attempts, successes) = (
        std::sync::atomic::AtomicUsize::new(0),
        std::sync::atomic::AtomicUsize::new(0),
    );
    let (threaded, tstats) = record_observed(
        &RecordConfig {
            threads: 2,
            ..cfg.clone()
        },
        &|ok| {
            attempts.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
            successes.fetch_add(usize::from(ok), std::sync::atomic::Ordering::Relaxed);
        },
    )
    .unwrap();
    assert_eq!(threaded, again, "independent of the thread count");
    assert_eq!(attempts.into_inner(), tstats.attempted);
    assert_eq!(successes.into_inner(), tstats.succeeded);
    let ep = &back[0];
    let m = &ep.meta;
    assert_eq!(
        (m.robot.as_str(), m.hardware_unit.as_str()),
        ("fr3", "fr3-unit-1")
    );
    assert_eq!(m.task, "pnp-box");
    assert_eq!(m.success, Some(true));
    assert_eq!(m.source, SourceKind::Robot);
    assert_eq!(m.control_rate_hz, 15.0);
    assert_eq!(m.seed, 42);
    assert!(m.controller.name.contains("droid"));
    assert!(m.controller.gains.contains_key("kx"));
    assert_eq!(m.task_obs_names.len(), TaskObs::DIM);
    assert_eq!(m.joint_names.len(), 7);
    for key in ["layout", "completion_time_s", "time_limit_s", "dt", "plant"] {
        assert!(m.extra.contains_key(key), "{key}");
    }
    // A few hundred steps at 15 Hz, each with a command, a pose, the gripper,
    // joints and the task observation.
    assert!(ep.len() > 100 && ep.len() < 400, "{}", ep.len());
    for s in &ep.steps {
        assert!(s.command.is_some());
        assert_eq!(s.joint_positions.len(), 7);
        assert_eq!(s.task_obs.len(), TaskObs::DIM);
        let obs = TaskObs::from_slice(&s.task_obs).unwrap();
        assert_eq!(obs.tcp.position, s.tcp_to_base.position);
        assert_eq!(obs.gripper_width, s.gripper_width);
    }
    // The gripper closes and opens once; the commands are larger than the
    // achieved motion on the compliant FR3 (the expert closes the loop).
    assert!(ep.steps.iter().any(|s| s.gripper_target == 1.0));
    let (mut cmd, mut moved) = (0.0, 0.0);
    for w in ep.steps.windows(2) {
        cmd += w[0].command.unwrap().fixed_rows::<3>(0).norm();
        moved += (w[1].tcp_to_base.position - w[0].tcp_to_base.position).norm();
    }
    eprintln!("sum |u| = {cmd:.3} m, sum |Δp| = {moved:.3} m");
    assert!(cmd > 1.3 * moved);
}

#[test]
fn fleets_eval_layouts_and_hand_held_sources() {
    let cfg = RecordConfig {
        fleet: Some(Fleet {
            units: 2,
            spread: 0.3,
            seed: 3,
        }),
        layouts: LayoutMode::Eval,
        ..config(2)
    };
    let (eps, stats) = record(&cfg).unwrap();
    eprintln!(
        "{stats:?} {:?}",
        eps.iter()
            .map(|e| (&e.meta.hardware_unit, e.meta.extra.get("eval_layout")))
            .collect::<Vec<_>>()
    );
    assert_eq!(stats.kept, 2);
    assert_ne!(eps[0].meta.hardware_unit, eps[1].meta.hardware_unit);
    assert!(eps[0].meta.hardware_unit.starts_with("fr3-unit-1-fleet3-"));
    assert_eq!(
        eps[1].meta.extra.get("eval_layout").map(String::as_str),
        Some("1")
    );
    let (hand, _) = record(&RecordConfig {
        source: Source::HandHeld,
        ..config(1)
    })
    .unwrap();
    let h = &hand[0];
    assert_eq!(h.meta.source, SourceKind::HandHeld);
    assert!(h.steps.iter().all(|s| s.command.is_none()));
    assert_eq!(h.meta.success, Some(true));
}

/// DART-style recordings: some steps are perturbed and listed, the expert
/// recovers and still succeeds, the speed varies per episode, and the whole
/// is seeded; the default records neither.
#[test]
fn perturbed_recordings_are_listed_and_still_succeed() {
    use space_sim::tasks::record::Perturbations;
    let cfg = RecordConfig {
        task: TaskConfig::new(TaskKind::Stack),
        episodes: 6,
        seed: 40,
        perturb: Perturbations::dart(),
        speed_spread: 0.3,
        ..Default::default()
    };
    assert!(!RecordConfig::default().perturb.is_active());
    assert_eq!(RecordConfig::default().speed_spread, 0.0);
    let (eps, stats) = record(&cfg).unwrap();
    assert_eq!(eps.len(), 6);
    // The scripted expert recovers from the pushes.
    assert!(stats.succeeded * 10 >= stats.attempted * 9, "{stats:?}");
    let listed: Vec<Vec<usize>> = eps
        .iter()
        .map(|e| {
            e.meta
                .extra
                .get("perturbed_steps")
                .map(|s| serde_json::from_str(s).unwrap())
                .unwrap_or_default()
        })
        .collect();
    let total: usize = listed.iter().map(Vec::len).sum();
    assert!(total >= 6, "perturbed steps: {listed:?}");
    for (e, l) in eps.iter().zip(&listed) {
        assert!(l.iter().all(|&t| t + 1 < e.steps.len()));
        // Segments of `ticks` consecutive steps.
        assert!(l.windows(2).all(|w| w[0] < w[1]));
    }
    // Speeds differ: the episodes' lengths spread.
    let lens: Vec<usize> = eps.iter().map(|e| e.steps.len()).collect();
    assert!(
        lens.iter().max().unwrap() - lens.iter().min().unwrap() > 10,
        "{lens:?}"
    );
    // Seeded: the same configuration gives the same episodes.
    let (again, _) = record(&cfg).unwrap();
    assert_eq!(eps, again);
    // Off: nothing listed.
    let off = RecordConfig {
        perturb: Perturbations::NONE,
        speed_spread: 0.0,
        episodes: 2,
        ..cfg
    };
    let (plain, _) = record(&off).unwrap();
    assert!(plain
        .iter()
        .all(|e| !e.meta.extra.contains_key("perturbed_steps")));
}
