//! The command line: one module per subcommand, each with its arguments
//! (clap derive) and a `run(args) -> Result<Outcome>` that calls the
//! library; `main` only parses, sets up logging and maps the [`Outcome`] to
//! an exit code. Flags shared by several subcommands live here and mean the
//! same in each: `--out` is always a folder, `--config` always an umbmark
//! configuration file (TOML; each subcommand reads its own table of it).

mod calibrate;
mod check;
mod correct;
mod info;
mod runs;
mod simulate;
mod summarize;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};
use umbmark::{input::SelectOptions, output::annotated::ExportOptions};

/// How a command ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// Everything worked (exit 0).
    Success,
    /// Finished, but something was skipped or lost (exit 3).
    Partial,
    /// Failed (exit 1).
    Failure,
}

impl Outcome {
    /// One run failing among several makes the batch partial, not failed.
    fn of_batch(outcomes: &[Outcome]) -> Outcome {
        let failed = outcomes.iter().filter(|o| **o == Outcome::Failure).count();
        if failed == outcomes.len() {
            Outcome::Failure
        } else if failed > 0 || outcomes.contains(&Outcome::Partial) {
            Outcome::Partial
        } else {
            Outcome::Success
        }
    }
}

/// Calibrate the odometry of differential-drive robots (UMBmark) from MCAP recordings.
#[derive(Debug, Parser)]
#[command(name = "umbmark", version, about, long_about = None)]
pub struct Cli {
    /// More diagnostics on stderr (-v stage timings, -vv detail).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    pub verbose: u8,
    /// Only errors on stderr.
    #[arg(short, long, global = true, conflicts_with = "verbose")]
    pub quiet: bool,
    /// The command to run.
    #[command(subcommand)]
    pub command: Command,
}

/// The commands.
#[derive(Debug, Subcommand)]
pub enum Command {
    /// Find the cw/ccw laps, compute the UMBmark figures and the corrections.
    Calibrate(calibrate::CalibrateArgs),
    /// Calibrate, then compare with thresholds: exit 1 when one is exceeded (for CI).
    Check(check::CheckArgs),
    /// Apply the calibration of an earlier report to other recordings.
    Correct(correct::CorrectArgs),
    /// Show what an MCAP file holds and which channels umbmark would use.
    Info(info::InfoArgs),
    /// Simulate a robot driving the UMBmark square; write an MCAP recording.
    Simulate(Box<simulate::SimulateArgs>),
    /// Merge the run folders of a batch's shards into one summary (and check them).
    Summarize(summarize::SummarizeArgs),
}

/// Runs the command of `cli`.
pub fn run(cli: &Cli) -> Result<Outcome> {
    match &cli.command {
        Command::Calibrate(args) => calibrate::run(args, cli.quiet),
        Command::Check(args) => check::run(args, cli.quiet),
        Command::Correct(args) => correct::run(args),
        Command::Info(args) => info::run(args),
        Command::Simulate(args) => simulate::run(args),
        Command::Summarize(args) => summarize::run(args, cli.quiet),
    }
}

/// The table `name` of the umbmark configuration file at `path` (`None`
/// when the file has no such table). A configuration file holds a table
/// per subcommand that reads one: `[check]` (thresholds) and `[simulate]`
/// (the simulator's parameters).
fn config_table(path: &Path, name: &str) -> Result<Option<toml::Table>> {
    let text = umbmark::input::read_text(path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let mut file: toml::Table = text
        .parse()
        .with_context(|| format!("{} is not valid TOML", path.display()))?;
    if let Some(key) = file.keys().find(|k| !CONFIG_TABLES.contains(&k.as_str())) {
        anyhow::bail!(
            "{}: unknown key or table {key:?} (a configuration file holds the tables {})",
            path.display(),
            CONFIG_TABLES.map(|t| format!("[{t}]")).join(", ")
        );
    }
    match file.remove(name) {
        None => Ok(None),
        Some(toml::Value::Table(table)) => Ok(Some(table)),
        Some(_) => anyhow::bail!("{}: [{name}] must be a table", path.display()),
    }
}

/// The tables of an umbmark configuration file.
const CONFIG_TABLES: [&str; 2] = ["check", "simulate"];

/// Which channels to read when a file holds several candidates.
#[derive(Debug, Args)]
pub struct TopicArgs {
    /// Topic of the wheel source (encoders, joint states, or the wheel
    /// controller's odometry), when a file holds several.
    #[arg(long, value_name = "TOPIC")]
    pub encoders: Option<String>,
    /// Topic of the ground-truth channel, when a file holds several.
    #[arg(long, value_name = "TOPIC")]
    pub ground_truth: Option<String>,
}

impl From<&TopicArgs> for SelectOptions {
    fn from(args: &TopicArgs) -> Self {
        Self {
            encoders_topic: args.encoders.clone(),
            ground_truth_topic: args.ground_truth.clone(),
            ..Self::default()
        }
    }
}

/// Options of the written MCAP copies.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Highest rate of the odometry channels written, Hz (integration uses every sample).
    #[arg(long, value_name = "HZ", default_value_t = ExportOptions::default().odometry_hz, value_parser = positive_f64)]
    pub odometry_hz: f64,
}

impl From<&ExportArgs> for ExportOptions {
    fn from(args: &ExportArgs) -> Self {
        Self {
            odometry_hz: args.odometry_hz,
        }
    }
}

/// The output folder, as every subcommand that writes takes it.
#[derive(Debug, Args)]
pub struct OutArgs {
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "umbmark-out")]
    pub out: PathBuf,
}

fn non_negative_f64(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() && value >= 0.0 => Ok(value),
        _ => Err(format!("expected a number >= 0, got {text:?}")),
    }
}

fn positive_f64(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() && value > 0.0 => Ok(value),
        _ => Err(format!("expected a positive number, got {text:?}")),
    }
}
