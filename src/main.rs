//! The `umbmark` binary: parses the command line, calls the library, maps
//! the outcome to an exit code (0 ok, 1 error, 2 usage, 3 done with
//! something skipped or lost).

mod cli;

use std::{io::Write, path::PathBuf, process::ExitCode};

use anyhow::{Context, Result};
use clap::Parser;
use rayon::prelude::*;

use cli::{CalibrateArgs, CheckArgs, Cli, Command, CorrectArgs, InfoArgs, RunArgs, SimulateArgs};
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use umbmark::{
    batch::{self, BatchOptions},
    check::Thresholds,
    input::{self, Role, SelectOptions},
    output::{self, annotated::ExportOptions},
    report::json::Report,
    simulate,
};

/// How a command ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Outcome {
    /// Everything worked.
    Success,
    /// Finished, but something was skipped or lost.
    Partial,
    /// Failed.
    Failure,
}

impl Outcome {
    fn code(self) -> ExitCode {
        ExitCode::from(match self {
            Outcome::Success => 0,
            Outcome::Failure => 1,
            Outcome::Partial => 3,
        })
    }
}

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
    let result = match &cli.command {
        Command::Calibrate(args) => calibrate(args, cli.quiet),
        Command::Check(args) => check(args, cli.quiet),
        Command::Correct(args) => correct(args),
        Command::Info(args) => info(args),
        Command::Simulate(args) => simulate(args),
    };
    match result {
        Ok(outcome) => outcome.code(),
        // The reader of our output went away (`umbmark ... | head`): not an error of ours.
        Err(error) if is_broken_pipe(&error) => Outcome::Success.code(),
        Err(error) => {
            eprintln!("error: {error:#}");
            Outcome::Failure.code()
        }
    }
}

fn is_broken_pipe(error: &anyhow::Error) -> bool {
    error.chain().any(|cause| {
        cause
            .downcast_ref::<std::io::Error>()
            .is_some_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe)
    })
}

fn simulate(args: &SimulateArgs) -> Result<Outcome> {
    let mut config = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            toml::from_str(&text)
                .with_context(|| format!("invalid simulator config {}", path.display()))?
        }
        None => simulate::SimConfig::default(),
    };
    args.parameters
        .apply(&mut config)
        .map_err(anyhow::Error::msg)?;
    let simulation = simulate::simulate(&config).map_err(anyhow::Error::msg)?;
    simulation.write(&args.out)?;
    let truth = serde_json::json!({
        "output": args.out,
        "truth": simulation.truth,
        "robot": simulation.robot,
        "encoder_samples": simulation.encoders.len(),
        "ground_truth_samples": simulation.ground_truth.len(),
    });
    println!("{}", serde_json::to_string_pretty(&truth)?);
    Ok(Outcome::Success)
}

fn info(args: &InfoArgs) -> Result<Outcome> {
    let select = SelectOptions::from(&args.topics);
    let mut outcome = Outcome::Success;
    let mut out = std::io::stdout().lock();
    let mut json = Vec::new();
    // Folders are searched as `calibrate` searches them; a path that gives
    // no recording keeps its entry, with the error.
    let mut recordings: Vec<(
        PathBuf,
        std::result::Result<input::RecordingSummary, input::ReadError>,
    )> = Vec::new();
    for path in &args.files {
        match input::find_recordings(std::slice::from_ref(path)) {
            Ok(found) => recordings.extend(found.into_iter().map(|p| {
                let summary = input::summarize(&p);
                (p, summary)
            })),
            Err(error) => recordings.push((path.clone(), Err(error))),
        }
    }
    for (path, summary) in recordings {
        let summary = match summary {
            Ok(summary) => summary,
            Err(error) => {
                eprintln!("error: {error}");
                outcome = Outcome::Failure;
                if args.json {
                    json.push(serde_json::json!({
                        "path": path,
                        "error": error.to_string(),
                    }));
                }
                continue;
            }
        };
        if (summary.cut.is_some() || !summary.corrupt_chunks.is_empty())
            && outcome == Outcome::Success
        {
            outcome = Outcome::Partial;
        }
        let encoders = input::select_role(
            &summary,
            Role::WheelEncoder,
            select.encoders_topic.as_deref(),
        );
        let truth = input::select_role(
            &summary,
            Role::GroundTruth,
            select.ground_truth_topic.as_deref(),
        );
        if args.json {
            let topic = |choice: &std::result::Result<input::SelectedChannel, input::ReadError>| {
                choice.as_ref().ok().map(|c| c.topic.clone())
            };
            let reason = |choice: &std::result::Result<
                input::SelectedChannel,
                input::ReadError,
            >| { choice.as_ref().err().map(|e| e.to_string()) };
            json.push(serde_json::json!({
                "path": path,
                "summary": summary,
                "encoders": topic(&encoders),
                "encoders_reason": reason(&encoders),
                "ground_truth": topic(&truth),
                "ground_truth_reason": reason(&truth),
            }));
            continue;
        }
        umbmark::report::info::write_text(&summary, &encoders, &truth, &mut out)?;
    }
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
    }
    Ok(outcome)
}

/// Plans and runs a batch with a progress bar on stderr (drawn only when
/// stderr is a terminal); prints each run's summary to stdout and writes
/// the batch summary.
fn run_batch(args: &RunArgs, quiet: bool) -> Result<Vec<batch::RunResult>> {
    let runs = batch::plan(&args.inputs, &args.bumps, args.group.as_deref())?;
    let options = BatchOptions::from(args);
    let progress = if quiet {
        ProgressBar::hidden()
    } else {
        ProgressBar::with_draw_target(Some(runs.len() as u64), ProgressDrawTarget::stderr())
    };
    progress.set_style(
        ProgressStyle::with_template(
            "{spinner} [{elapsed_precise}] {bar:30} {pos}/{len} runs {msg}",
        )
        .expect("a valid template"),
    );
    let results = batch::run_all(&runs, &options, &|result| {
        progress.inc(1);
        progress.set_message(result.row.name.clone());
    });
    progress.finish_and_clear();
    let mut stdout = std::io::stdout().lock();
    for result in &results {
        match result.row.status {
            batch::Status::Failed => eprintln!(
                "error: {}",
                result.row.note.as_deref().unwrap_or("the run failed")
            ),
            _ => stdout.write_all(result.text.as_bytes())?,
        }
        if !quiet {
            for line in &result.diagnostics {
                eprintln!("warning: {}: {line}", result.row.name);
            }
        }
    }
    if umbmark::interrupt::requested() {
        anyhow::bail!("interrupted: no summary written");
    }
    batch::write_summary(&results, &args.out)?;
    writeln!(stdout, "summary: {}", args.out.join("summary.md").display())?;
    Ok(results)
}

fn run_outcome(results: &[batch::RunResult]) -> Outcome {
    let outcomes: Vec<Outcome> = results
        .iter()
        .map(|r| match r.row.status {
            batch::Status::Ok => Outcome::Success,
            batch::Status::Partial => Outcome::Partial,
            batch::Status::Failed => Outcome::Failure,
        })
        .collect();
    batch_outcome(&outcomes)
}

fn calibrate(args: &CalibrateArgs, quiet: bool) -> Result<Outcome> {
    let results = run_batch(&args.run, quiet)?;
    Ok(run_outcome(&results))
}

/// `check`: 1 when a threshold is exceeded, else 3 when a recording could
/// not be processed, else 0.
fn check(args: &CheckArgs, quiet: bool) -> Result<Outcome> {
    let from_file = match &args.config {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            Thresholds::from_toml(path, &text)?
        }
        None => Thresholds::default(),
    };
    let thresholds = from_file.overridden_by(args.thresholds.0.clone());
    if thresholds.is_empty() {
        log::warn!(
            "no thresholds given (flags or the [check] table of --config): only calibration failures fail the check"
        );
    }
    let results = run_batch(&args.run, quiet)?;
    let verdicts: Vec<_> = results
        .iter()
        .flat_map(|r| umbmark::check::evaluate(&r.row, &thresholds))
        .collect();
    let mut stdout = std::io::stdout().lock();
    for verdict in &verdicts {
        let mark = if verdict.passed() { "pass" } else { "FAIL" };
        writeln!(stdout, "{mark}: {}", verdict)?;
    }
    if let Some(path) = &args.junit {
        output::write_file(path, umbmark::report::junit::render(&verdicts).as_bytes())?;
    }
    let exceeded = verdicts
        .iter()
        .any(|v| !v.passed() && v.threshold.is_some());
    let unprocessed = results
        .iter()
        .any(|r| r.row.status == batch::Status::Failed);
    Ok(if exceeded {
        Outcome::Failure
    } else if unprocessed {
        Outcome::Partial
    } else {
        Outcome::Success
    })
}

fn correct(args: &CorrectArgs) -> Result<Outcome> {
    let text = std::fs::read_to_string(&args.calibration)
        .with_context(|| format!("cannot read {}", args.calibration.display()))?;
    let report: Report = serde_json::from_str(&text)
        .with_context(|| format!("{} is not an umbmark report", args.calibration.display()))?;
    let robot = report.robot.params();
    let correction = if args.exact {
        report.exact.correction.with_context(|| {
            format!(
                "{} has no exact calibration: {}",
                args.calibration.display(),
                report
                    .exact
                    .refused
                    .as_deref()
                    .unwrap_or("it was written by an older umbmark")
            )
        })?
    } else {
        report.correction
    };
    let select = SelectOptions::from(&args.topics);
    // Inputs are planned as `calibrate` plans them: folders searched for
    // recordings, a rosbag2 folder one recording.
    let inputs = input::find_recordings(&args.inputs)?;
    let mut all_inputs = inputs.clone();
    all_inputs.push(args.calibration.clone());
    let stems = batch::run_names(&inputs);
    let results: Vec<Result<(PathBuf, input::Damage)>> = inputs
        .par_iter()
        .zip(&stems)
        .map(|(input, stem)| {
            let destination = output::annotated::output_path(&args.out.join(stem), input);
            output::annotated::write_corrected(
                input,
                &robot,
                &correction,
                &select,
                &destination,
                &all_inputs,
                ExportOptions::from(&args.export),
            )
            .map_err(anyhow::Error::from)
        })
        .collect();
    let mut outcomes = Vec::new();
    for result in results {
        outcomes.push(match result {
            Ok((path, damage)) => {
                println!("{}", path.display());
                for problem in damage.describe() {
                    eprintln!("warning: {problem}; the copy holds what could be read");
                }
                if damage.is_empty() {
                    Outcome::Success
                } else {
                    Outcome::Partial
                }
            }
            Err(error) => {
                eprintln!("error: {error:#}");
                Outcome::Failure
            }
        });
    }
    Ok(batch_outcome(&outcomes))
}

/// One run failing among several makes the batch partial, not failed.
fn batch_outcome(outcomes: &[Outcome]) -> Outcome {
    let failed = outcomes.iter().filter(|o| **o == Outcome::Failure).count();
    if failed == outcomes.len() {
        Outcome::Failure
    } else if failed > 0 || outcomes.contains(&Outcome::Partial) {
        Outcome::Partial
    } else {
        Outcome::Success
    }
}
