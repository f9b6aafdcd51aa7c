//! One experiment run from a Rust program through the `space_cli` library
//! (what the `experiments` module docs and `examples/one_experiment.rs`
//! show): the replay tracking test with the smoke preset into a temporary
//! folder gives the golden file's numbers (it trains nothing, so they hold
//! on any CPU), writes its plots, and a second run is served by the cache.

use space_cli::experiments::{self, Runner};
use space_cli::preset::Preset;
use space_cli::results::ReproduceResults;

#[test]
fn one_experiment_runs_from_the_library_and_reruns_from_its_cache() {
    let golden: serde_json::Value =
        serde_json::from_str(include_str!("golden/reproduce-smoke.json")).unwrap();
    let want = golden["experiments"]
        .as_array()
        .unwrap()
        .iter()
        .find(|e| e["id"] == "replay")
        .unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut runner = Runner::new(dir.path(), Preset::smoke(), 0, Some(2)).unwrap();
    let e = runner.run("replay").unwrap();
    assert_eq!(
        e.title,
        "Replay tracking: recorded commands vs Δp + adapter"
    );
    let json = serde_json::to_value(&e).unwrap();
    for key in ["numbers", "claims", "rows"] {
        assert_eq!(json[key], want[key], "{key}");
    }
    for p in &e.plots {
        let svg = std::fs::read_to_string(dir.path().join(p)).unwrap();
        assert!(svg.starts_with("<svg"), "{p}");
    }
    assert!(dir.path().join("cache/replay-tasks.json").exists());

    // A second run is served by the cache and gives the same numbers.
    let t = std::time::Instant::now();
    let again = runner.run("replay").unwrap();
    assert_eq!(again.numbers, e.numbers);
    assert!(
        t.elapsed().as_secs_f64() < e.wall_s.max(1.0),
        "{:?}",
        t.elapsed()
    );

    // results.json and report.md, as `space reproduce` writes them.
    let results = ReproduceResults {
        preset: runner.preset().clone(),
        seed: runner.seed(),
        shard: Default::default(),
        machine: "test".into(),
        date: "2026-01-01".into(),
        wall_s: e.wall_s,
        experiments: vec![e],
    };
    experiments::write_outputs(dir.path(), &results).unwrap();
    let report = std::fs::read_to_string(dir.path().join("report.md")).unwrap();
    assert!(report.contains("## Replay tracking: recorded commands vs Δp + adapter (`replay`)"));
    assert!(runner.run("everything").is_err());
}
