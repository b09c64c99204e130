//! What `calibrate` and `check` share: the batch's arguments, and the
//! batch run with a progress bar on stderr, each run's summary on stdout.

use std::{
    io::Write,
    path::{Path, PathBuf},
};

use anyhow::{Context, Result};
use clap::Args;
use indicatif::{ProgressBar, ProgressDrawTarget, ProgressStyle};
use umbmark::{
    batch::{self, BatchOptions, Shard},
    calibrate::CalibrateOptions,
    fleet::{ROBOT_ID_KEY, ROBOT_ID_RECORD, RobotIdOptions},
    input::SelectOptions,
    input::remote::Location,
    output::annotated::ExportOptions,
};

use super::{ExportArgs, OutArgs, Outcome, TopicArgs, non_negative_f64, positive_f64};

/// Which channels and parameters to use.
#[derive(Debug, Args)]
pub struct InputArgs {
    /// TOML file with robot parameters; its keys override the recording's
    /// `umbmark.robot` metadata record.
    #[arg(long, value_name = "FILE")]
    pub robot: Option<PathBuf>,
    #[command(flatten)]
    pub topics: TopicArgs,
}

/// What a batch of runs reads and writes (`calibrate` and `check`).
#[derive(Debug, Args)]
pub struct RunArgs {
    /// Recordings: MCAP files, or folders searched for them (a rosbag2
    /// folder is one recording). Each is calibrated on its own unless
    /// `--group` is given.
    #[arg(required_unless_present = "returns", value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Return positions measured by hand (CSV: `x_m`, `y_m`, optionally
    /// `lap`, `direction`, `theta_rad`; where the robot stopped, in the
    /// lap-start frame). With a recording (one run), row k measures its
    /// k-th lap in time order and no ground truth is read; without one
    /// (needs `--robot` and a `direction` column), the rows are the return
    /// errors of a square driven under the robot's own odometry.
    #[arg(long, value_name = "FILE.csv")]
    pub returns: Option<PathBuf>,
    /// Recordings of bump runs (extended UMBmark), compared with each run's bump-free laps.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub bumps: Vec<PathBuf>,
    /// Pool the laps of all inputs into one run named NAME.
    #[arg(long, value_name = "NAME")]
    pub group: Option<String>,
    /// Output folder: each run writes `<out>/<run>/`, the batch
    /// `<out>/summary.json` and `.md`.
    #[command(flatten)]
    pub out: OutArgs,
    /// Longest distance in time from a lap's start or end to the ground-truth sample used, s.
    #[arg(long, value_name = "SECONDS", default_value_t = CalibrateOptions::default().max_ground_truth_gap_s, value_parser = positive_f64)]
    pub max_ground_truth_gap_s: f64,
    /// Write the reports only, no calibrated MCAP copies.
    #[arg(long)]
    pub report_only: bool,
    /// The node `controller.yaml` holds parameters for (a namespace may be
    /// part of it: `/robot1/diff_drive_controller`).
    #[arg(long, value_name = "NAME", default_value = umbmark::report::controller::DEFAULT_CONTROLLER_NODE)]
    pub controller_node: String,
    /// A damaged recording (cut short, corrupt chunks) is an error, not a warning.
    #[arg(long)]
    pub strict: bool,
    /// How far back in time an encoder sample may arrive and still be put in order, s.
    #[arg(long, value_name = "SECONDS", default_value_t = CalibrateOptions::default().reorder_window_s, value_parser = non_negative_f64)]
    pub reorder_window_s: f64,
    /// Wheel speed above which an encoder step is a glitch (not integrated), m/s.
    #[arg(long, value_name = "M/S", default_value_t = CalibrateOptions::default().max_wheel_speed_mps, value_parser = positive_f64)]
    pub max_wheel_speed_mps: f64,
    #[command(flatten)]
    pub export: ExportArgs,
    #[command(flatten)]
    pub input: InputArgs,
    /// Process only shard K of N (K from 0): the runs whose name's CRC-32
    /// leaves K divided by N. The shards' run folders are merged with
    /// `umbmark summarize`; a shard writes no summary of its own.
    #[arg(long, value_name = "K/N")]
    pub shard: Option<Shard>,
    #[command(flatten)]
    pub fleet: FleetArgs,
}

/// How runs name their robot.
#[derive(Debug, Args)]
pub struct FleetArgs {
    /// The robot every run calibrates.
    #[arg(long, value_name = "ID")]
    pub robot_id: Option<String>,
    /// A regular expression over each recording's path whose first group
    /// (or whole match) names the robot, e.g. `robots/([^/]+)/`.
    #[arg(long, value_name = "REGEX", value_parser = regex_arg)]
    pub robot_id_pattern: Option<regex::Regex>,
    /// The metadata record and key that name the robot, when neither flag
    /// above is given.
    #[arg(long, value_name = "RECORD:KEY", default_value_t = format!("{ROBOT_ID_RECORD}:{ROBOT_ID_KEY}"), value_parser = record_key_arg)]
    pub robot_id_key: String,
}

fn regex_arg(text: &str) -> Result<regex::Regex, String> {
    regex::Regex::new(text).map_err(|e| e.to_string())
}

fn record_key_arg(text: &str) -> Result<String, String> {
    match text.split_once(':') {
        Some((record, key)) if !record.is_empty() && !key.is_empty() => Ok(text.to_string()),
        _ => Err(format!(
            "{text:?}: expected RECORD:KEY, e.g. {ROBOT_ID_RECORD}:{ROBOT_ID_KEY}"
        )),
    }
}

impl From<&FleetArgs> for RobotIdOptions {
    fn from(args: &FleetArgs) -> Self {
        let (record, key) = args
            .robot_id_key
            .split_once(':')
            .expect("checked when parsed");
        Self {
            id: args.robot_id.clone(),
            pattern: args.robot_id_pattern.clone(),
            metadata: (record.to_string(), key.to_string()),
        }
    }
}

impl From<&RunArgs> for BatchOptions {
    fn from(args: &RunArgs) -> Self {
        Self {
            calibrate: CalibrateOptions {
                robot_file: args.input.robot.clone(),
                select: SelectOptions::from(&args.input.topics),
                max_ground_truth_gap_s: args.max_ground_truth_gap_s,
                reorder_window_s: args.reorder_window_s,
                max_wheel_speed_mps: args.max_wheel_speed_mps,
                strict: args.strict,
                returns: args.returns.clone(),
                ..CalibrateOptions::default()
            },
            export: ExportOptions::from(&args.export),
            out: args.out.out.clone(),
            report_only: args.report_only,
            controller_node: args.controller_node.clone(),
            robot_ids: RobotIdOptions::from(&args.fleet),
            upload: None,
        }
    }
}

/// Plans and runs a batch with a progress bar on stderr (drawn only when
/// stderr is a terminal); prints each run's summary to stdout and writes
/// the batch summary.
pub(super) fn run_batch(args: &RunArgs, quiet: bool) -> Result<Vec<batch::RunResult>> {
    let mut options = BatchOptions::from(args);
    let out = Out::of(&args.out.out)?;
    options.out = out.local().to_path_buf();
    options.upload = out.upload.clone();
    if let Some(returns) = args.returns.as_ref().filter(|_| args.inputs.is_empty()) {
        return run_returns(args, returns, &options, &out);
    }
    let mut runs = batch::plan(&args.inputs, &args.bumps, args.group.as_deref())?;
    if let Some(shard) = args.shard {
        let all = runs.len();
        runs.retain(|run| shard.holds(&run.name));
        if !quiet {
            eprintln!(
                "shard {shard}: {} of {all} runs{}",
                runs.len(),
                if runs.is_empty() {
                    " (no run of this batch hashes to it)"
                } else {
                    ""
                }
            );
        }
    }
    if let (Some(returns), true) = (&args.returns, runs.len() > 1) {
        anyhow::bail!(
            "{} measures the laps of one run, and the inputs are {} runs ({}): give one recording, or --group NAME to pool them",
            returns.display(),
            runs.len(),
            runs.iter()
                .map(|r| r.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        );
    }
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
    print_results(&results, quiet, &mut stdout)?;
    if umbmark::interrupt::requested() {
        anyhow::bail!("interrupted: no summary written");
    }
    if let Some(shard) = args.shard {
        writeln!(
            stdout,
            "shard {shard}: {} runs written to {}; merge the shards with `umbmark summarize`",
            results.len(),
            args.out.out.display()
        )?;
        return Ok(results);
    }
    write_summary(results, &out, &mut stdout)
}

/// Prints each run's summary on stdout, its error and warnings on stderr.
pub(super) fn print_results(
    results: &[batch::RunResult],
    quiet: bool,
    stdout: &mut impl Write,
) -> Result<()> {
    for result in results {
        match &result.error {
            Some(error) => eprintln!("error: {error}"),
            None => stdout.write_all(result.text.as_bytes())?,
        }
        if !quiet {
            for line in &result.diagnostics {
                eprintln!("warning: {}: {line}", result.row.name);
            }
        }
    }
    Ok(())
}

/// Where a batch's outputs go: a local folder, or object storage through a
/// local staging folder (removed when done).
pub(super) struct Out {
    /// Kept for as long as the outputs are written; removed with them.
    _staging: Option<tempfile::TempDir>,
    local: PathBuf,
    /// The object-storage prefix, when the outputs go there.
    pub upload: Option<Location>,
}

impl Out {
    /// The outputs of `--out DIR_OR_PREFIX`.
    pub fn of(out: &Path) -> Result<Self> {
        if !umbmark::input::remote::is_remote(out) {
            return Ok(Self {
                _staging: None,
                local: out.to_path_buf(),
                upload: None,
            });
        }
        let url = format!("{}/", out.to_string_lossy().trim_end_matches('/'));
        let upload = Location::parse(&url).with_context(|| format!("--out {url}"))?;
        let staging = tempfile::tempdir().context("cannot make a staging folder for --out")?;
        Ok(Self {
            local: staging.path().to_path_buf(),
            _staging: Some(staging),
            upload: Some(upload),
        })
    }

    /// The local folder written to.
    pub fn local(&self) -> &Path {
        &self.local
    }

    /// How `file` of the output folder is named to people.
    fn shown(&self, file: &str) -> String {
        match &self.upload {
            Some(upload) => upload.child(file).url,
            None => self.local.join(file).display().to_string(),
        }
    }

    /// How the output written at `path` (in the local folder) is named.
    pub fn shown_path(&self, path: &Path) -> String {
        match path.strip_prefix(&self.local) {
            Ok(relative) if self.upload.is_some() => self.shown(&relative.to_string_lossy()),
            _ => path.display().to_string(),
        }
    }
}

/// Writes the batch summary (uploading it when the outputs go to object
/// storage) and says where it is.
pub(super) fn write_summary(
    results: Vec<batch::RunResult>,
    out: &Out,
    stdout: &mut impl Write,
) -> Result<Vec<batch::RunResult>> {
    batch::write_summary(
        results.iter().map(|r| &r.row),
        out.local(),
        out.upload.as_ref(),
    )?;
    writeln!(stdout, "summary: {}", out.shown("summary.md"))?;
    Ok(results)
}

/// UMBmark of measured returns alone: one run, printed and summarised as
/// the batch's runs are.
fn run_returns(
    args: &RunArgs,
    returns: &Path,
    options: &BatchOptions,
    out: &Out,
) -> Result<Vec<batch::RunResult>> {
    let Some(robot_file) = &args.input.robot else {
        anyhow::bail!(
            "--returns without a recording needs --robot FILE (wheelbase_m, wheel_diameter_m, square_side_m)"
        );
    };
    let text = umbmark::input::read_text(robot_file)
        .with_context(|| format!("cannot read {}", robot_file.display()))?;
    let mut raw = umbmark::config::RawParams::default();
    raw.add_toml(robot_file.clone(), &text)?;
    // Counts per revolution do not enter measured returns.
    let robot = raw.resolve((!raw.has("ticks_per_rev")).then_some(f64::NAN))?;
    let result = batch::run_returns(returns, &robot, options);
    let mut stdout = std::io::stdout().lock();
    match &result.error {
        Some(error) => eprintln!("error: {error}"),
        None => stdout.write_all(result.text.as_bytes())?,
    }
    for line in &result.diagnostics {
        eprintln!("warning: {}: {line}", result.row.name);
    }
    write_summary(vec![result], out, &mut stdout)
}

pub(super) fn run_outcome(results: &[batch::RunResult]) -> Outcome {
    let outcomes: Vec<Outcome> = results
        .iter()
        .map(|r| match r.row.status {
            batch::Status::Ok => Outcome::Success,
            batch::Status::Partial => Outcome::Partial,
            batch::Status::Failed => Outcome::Failure,
        })
        .collect();
    Outcome::of_batch(&outcomes)
}
