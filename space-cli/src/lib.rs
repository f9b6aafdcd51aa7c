//! The library behind the `space` command: record, calibrate, train,
//! evaluate and reproduce SPACE experiments in simulation.
//!
//! `src/main.rs` only parses the command line and dispatches to the `run`
//! function of a subcommand module here; everything else is library code a
//! Rust program can call (see [`experiments`] for running one of the
//! paper's experiments from a program).
//!
//! # What is where
//!
//! | concept | module |
//! |---|---|
//! | the subcommands: their flags (`…Args`) and `run` | [`record`], [`calibrate`], [`replay`], [`train`], [`eval`], [`reproduce`], [`merge`], [`demo`] |
//! | a bad command line: exit code 2 and one line | [`UsageError`] |
//! | evaluating a trained policy: executors, settings, sharded parallel rollouts | [`engine`] |
//! | closed-loop model selection while training (`train --val-every`): validation rollouts, the best checkpoint | [`selection`] |
//! | the paper's experiments as a table of conditions and claims, and the [`experiments::Runner`] | [`experiments`], [`experiments::spec`] |
//! | the presets' counts (`--quick`, `--full`, `--smoke`) | [`preset`] |
//! | the results schema of `reproduce` (`results.json`) | [`results`] |
//! | `report.md` from the results | [`report`] |
//! | the cache of datasets, checkpoints and evaluations | [`cache`] |
//! | the replay tracking test on either arm | [`teleop`] |
//! | `space eval --record`: rollouts.mcap for Foxglove's 3D panel | [`foxglove`] |
//! | atomic `results.json` writes, progress bars | [`output`] |
//! | where a run writes: dated folders, `latest`, `run.json`, `--overwrite` | [`rundir`] |
//!
//! Either robot (FR3 or UR5) is a [`space_sim::AnyArm`] /
//! [`space_sim::AnyTaskEnv`], chosen once from the `--robot` flag.

#![forbid(unsafe_code)]

pub mod cache;
pub mod calibrate;
mod config;
pub mod demo;
pub mod engine;
pub mod eval;
pub mod experiments;
mod flags;
pub mod foxglove;
pub mod live;
pub mod merge;
pub mod output;
mod plot;
pub mod preset;
pub mod record;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod results;
pub mod rundir;
pub mod selection;
mod sim;
pub mod teleop;
pub mod train;

/// A bad command line (contradictory or out-of-range flags): the `space`
/// command exits with code 2, like clap's own usage errors.
#[derive(Debug)]
pub struct UsageError(pub String);

impl std::fmt::Display for UsageError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(&self.0)
    }
}

impl std::error::Error for UsageError {}

/// Return a [`UsageError`] from the current function.
macro_rules! usage {
    ($($t:tt)*) => {
        return Err(anyhow::Error::new($crate::UsageError(format!($($t)*))))
    };
}
pub(crate) use usage;

/// Expand `--config FILE.toml` in the command line `args` into the file's
/// flags, right after the subcommand, so the command line's own flags win
/// (keys are long flag names; a `[subcommand]` table or top-level keys).
pub fn expand_config(args: Vec<std::ffi::OsString>) -> anyhow::Result<Vec<std::ffi::OsString>> {
    config::expand(args)
}
