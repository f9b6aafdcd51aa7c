//! `space`: record, calibrate, train, evaluate and reproduce SPACE experiments.
//!
//! This file parses the command line (clap, `--config` files, one-line
//! usage errors with exit code 2) and dispatches to the subcommands' `run`
//! functions in the `space_cli` library, where everything else is: `record`
//! (`space_sim::tasks::record`), `calibrate` and `replay`
//! (`space_sim::replay`), `train` (`space_policy::Trainer`), `eval`
//! (`space_cli::engine`), `reproduce` (`space_cli::experiments`, cached and
//! resumable) and `merge` (sharded runs); `demo` shows the executors on
//! `space-core`'s scripted linear arm.

#![forbid(unsafe_code)]

use clap::{Parser, Subcommand};
use space_cli::{calibrate, demo, eval, merge, record, replay, reproduce, train, UsageError};
use std::process::ExitCode;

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
    Demo(demo::DemoArgs),
    /// Record scripted-expert demonstrations of a task to MCAP.
    Record(record::RecordArgs),
    /// Calibrate the Action Adapter on a simulated robot; saves adapter.json.
    Calibrate(calibrate::CalibrateArgs),
    /// Replay tracking test: recorded commands vs state deltas through the adapter.
    Replay(replay::ReplayArgs),
    /// Train a behaviour-cloning policy from MCAP datasets.
    Train(train::TrainArgs),
    /// Evaluate a trained policy on a simulated robot with an executor.
    Eval(eval::EvalArgs),
    /// Run every experiment of the paper in simulation; writes report.md.
    Reproduce(reproduce::ReproduceArgs),
    /// Combine the output folders of sharded record / eval / reproduce runs.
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
            // A flag given twice (say, in --config and on the command line)
            // takes the last value.
            s.args_override_self(true).mut_args(|a| {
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
    let args = match space_cli::expand_config(std::env::args_os().collect()) {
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
