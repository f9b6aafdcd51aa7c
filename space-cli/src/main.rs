//! `space`: record, calibrate, train, evaluate and reproduce SPACE experiments.
//!
//! The subcommands are thin wrappers over the libraries: `record`
//! (`space_sim::tasks::record`), `calibrate` and `replay`
//! (`space_sim::replay`), `train` (`space_policy::Trainer`), `eval`
//! (`space_sim::tasks::rollout` through `space_core::exec::Executor`),
//! `reproduce` (every experiment of the paper, cached and resumable) and
//! `merge` (sharded runs); `demo` shows the executors on `space-core`'s
//! scripted linear arm.

use clap::{Parser, Subcommand};
use std::process::ExitCode;

mod calibrate;
mod config;
mod demo;
mod eval;
mod exp;
mod flags;
mod merge;
mod plot;
mod record;
mod replay;
mod report;
mod reproduce;
mod sim;
mod train;

/// A bad command line (contradictory or out-of-range flags): exit code 2,
/// like clap's own usage errors.
#[derive(Debug)]
pub(crate) struct UsageError(pub(crate) String);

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

/// SPACE: State Prediction and Adaptive Command Execution.
#[derive(Debug, Parser)]
#[command(name = "space", version, about)]
struct Cli {
    /// Read the subcommand's flags from a TOML file (keys = long flag names;
    /// a `[subcommand]` table or top-level keys); command-line flags win.
    #[arg(long, global = true, value_name = "FILE.toml")]
    config: Option<std::path::PathBuf>,
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Calibrate an adapter on a compliant linear arm and compare the executors.
    #[command(args_override_self = true)]
    Demo(demo::DemoArgs),
    /// Record scripted-expert demonstrations of a task to MCAP.
    #[command(args_override_self = true)]
    Record(record::RecordArgs),
    /// Calibrate the Action Adapter on a simulated robot; saves adapter.json.
    #[command(args_override_self = true)]
    Calibrate(calibrate::CalibrateArgs),
    /// Replay tracking test: recorded commands vs state deltas through the adapter.
    #[command(args_override_self = true)]
    Replay(replay::ReplayArgs),
    /// Train a behaviour-cloning policy from MCAP datasets.
    #[command(args_override_self = true)]
    Train(train::TrainArgs),
    /// Evaluate a trained policy on a simulated robot with an executor.
    #[command(args_override_self = true)]
    Eval(eval::EvalArgs),
    /// Run every experiment of the paper in simulation; writes report.md.
    #[command(args_override_self = true)]
    Reproduce(reproduce::ReproduceArgs),
    /// Combine the output folders of sharded record / eval / reproduce runs.
    #[command(args_override_self = true)]
    Merge(merge::MergeArgs),
}

/// Parses the command line. Negative numbers are values (`--kp-scale -1`
/// reaches the range check instead of reading as a flag); a usage error is
/// one line on stderr and exit code 2; help and version print as usual.
fn parse(args: Vec<std::ffi::OsString>) -> Result<Cli, ExitCode> {
    use clap::error::ErrorKind;
    use clap::{CommandFactory, FromArgMatches};
    let mut cmd = Cli::command();
    let names: Vec<String> = cmd
        .get_subcommands()
        .map(|s| s.get_name().to_string())
        .collect();
    for name in names {
        cmd = cmd.mut_subcommand(name, |s| {
            s.mut_args(|a| {
                if a.get_action().takes_values() {
                    a.allow_negative_numbers(true)
                } else {
                    a
                }
            })
        });
    }
    let err = match cmd.try_get_matches_from_mut(args) {
        Ok(m) => match Cli::from_arg_matches(&m) {
            Ok(cli) => return Ok(cli),
            Err(e) => e.with_cmd(&cmd),
        },
        Err(e) => e,
    };
    match err.kind() {
        ErrorKind::DisplayHelp
        | ErrorKind::DisplayVersion
        | ErrorKind::DisplayHelpOnMissingArgumentOrSubcommand => err.exit(),
        _ => {
            // clap's message, up to its usage block, on one line.
            let text = err.render().to_string();
            let parts: Vec<&str> = text
                .lines()
                .take_while(|l| !l.starts_with("Usage:") && !l.starts_with("For more"))
                .map(str::trim)
                .filter(|l| !l.is_empty())
                .collect();
            eprintln!("{} (see --help)", parts.join(" "));
            Err(ExitCode::from(2))
        }
    }
}

fn main() -> ExitCode {
    let args = match config::expand(std::env::args_os().collect()) {
        Ok(a) => a,
        Err(e) => {
            eprintln!("error: {e:#}");
            return ExitCode::from(2);
        }
    };
    let cli = match parse(args) {
        Ok(c) => c,
        Err(code) => return code,
    };
    let result = match cli.command {
        Command::Demo(args) => demo::run(&args),
        Command::Record(args) => record::run(&args),
        Command::Calibrate(args) => calibrate::run(&args),
        Command::Replay(args) => replay::run(&args),
        Command::Train(args) => train::run(&args),
        Command::Eval(args) => eval::run(&args),
        Command::Reproduce(args) => reproduce::run(&args),
        Command::Merge(args) => merge::run(&args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            if e.downcast_ref::<UsageError>().is_some() {
                ExitCode::from(2)
            } else {
                ExitCode::from(1)
            }
        }
    }
}
