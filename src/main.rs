//! The `umbmark` binary: parses the command line, sets up logging and
//! Ctrl-C, runs the command (see `commands`) and maps its outcome to an
//! exit code (0 ok, 1 error, 2 usage, 3 done with something skipped or
//! lost).

mod commands;

use std::process::ExitCode;

use clap::Parser;

use commands::{Cli, Outcome};

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(error) => {
            let _ = error.print();
            return ExitCode::from(if error.use_stderr() { 2 } else { 0 });
        }
    };
    let level = match (cli.quiet, cli.verbose) {
        (true, _) => log::LevelFilter::Error,
        (false, 0) => log::LevelFilter::Warn,
        (false, 1) => log::LevelFilter::Info,
        (false, 2) => log::LevelFilter::Debug,
        (false, _) => log::LevelFilter::Trace,
    };
    // Ctrl-C asks the readers to stop; outputs being written are dropped with
    // their temporary files, so none is left half-written.
    if let Err(error) = ctrlc::set_handler(umbmark::interrupt::request) {
        log::warn!("cannot install the Ctrl-C handler: {error}");
    }
    env_logger::Builder::new()
        .filter_level(level)
        .format_timestamp(None)
        .format_target(false)
        .init();
    let outcome = match commands::run(&cli) {
        Ok(outcome) => outcome,
        // The reader of our output went away (`umbmark ... | head`): not an error of ours.
        Err(error) if is_broken_pipe(&error) => Outcome::Success,
        Err(error) => {
            eprintln!("error: {error:#}");
            Outcome::Failure
        }
    };
    ExitCode::from(match outcome {
        Outcome::Success => 0,
        Outcome::Failure => 1,
        Outcome::Partial => 3,
    })
}

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}
