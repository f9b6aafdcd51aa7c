//! Run one of the paper's experiments from a program, through the
//! `space_cli` library: `cargo run -p space-cli --example one_experiment
//! [ID]` (default `replay`) with the smoke preset (a few demos and rollouts:
//! its numbers mean nothing) into a temporary folder, then print its table
//! and verdicts and write its report.

use space_cli::experiments::{self, Runner};
use space_cli::preset::Preset;
use space_cli::results::ReproduceResults;

fn main() -> anyhow::Result<()> {
    let id = std::env::args().nth(1).unwrap_or_else(|| "replay".into());
    let out = std::env::temp_dir().join(format!("space-example-{id}"));
    let mut runner = Runner::new(&out, Preset::smoke(), 0, None)?;
    let e = runner.run(&id)?;
    println!("{} ({:.0} s)", e.title, e.wall_s);
    for row in &e.rows {
        println!(
            "  {}: paper {:?}, simulation {}",
            row.condition, row.paper, row.sim
        );
    }
    for c in &e.claims {
        println!(
            "  {}: {} ({}; {}; rule: {})",
            c.claim,
            c.verdict,
            c.measured,
            c.show_intervals(),
            c.rule
        );
    }
    let results = ReproduceResults {
        preset: runner.preset().clone(),
        seed: runner.seed(),
        shard: Default::default(),
        machine: "example".into(),
        date: String::new(),
        wall_s: e.wall_s,
        experiments: vec![e],
    };
    experiments::write_outputs(&out, &results)?;
    println!("Wrote {}/report.md", out.display());
    Ok(())
}
