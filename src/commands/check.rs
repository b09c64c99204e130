//! `umbmark check`: calibrates like `calibrate`, then holds each run to
//! the thresholds (flags over the `[check]` table of `--config`) and writes
//! the verdicts, and JUnit XML with `--junit`.

use std::{io::Write, path::PathBuf};

use anyhow::Result;
use clap::Args;
use umbmark::{
    batch,
    check::{THRESHOLDS, Thresholds},
    output,
};

use super::{
    Outcome, config_table,
    runs::{RunArgs, run_batch},
};

/// `umbmark check`: thresholds from flags override the `--config` file's `[check]` table.
#[derive(Debug, Args)]
pub struct CheckArgs {
    #[command(flatten)]
    pub run: RunArgs,
    #[command(flatten)]
    pub judge: JudgeArgs,
}

/// What runs are held to (`check`, and `summarize` when any is given).
#[derive(Debug, Args)]
pub struct JudgeArgs {
    /// Configuration file whose `[check]` table holds thresholds.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write JUnit XML here: one test case per run and threshold.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// An earlier batch's `summary.json` (or its folder): each robot's
    /// latest calibration is compared with its last one there, held to
    /// the drift thresholds (`max_ed_drift`, ...).
    #[arg(long, value_name = "OLD_SUMMARY")]
    pub baseline: Option<PathBuf>,
    /// The thresholds, one flag per entry of `check::THRESHOLDS`.
    #[command(flatten)]
    pub thresholds: ThresholdFlags,
}

impl JudgeArgs {
    /// Whether anything is given to judge by.
    pub fn is_given(&self) -> bool {
        self.config.is_some()
            || self.junit.is_some()
            || self.baseline.is_some()
            || !self.thresholds.0.is_empty()
    }
}

/// The flags of [`THRESHOLDS`]: `--` and each key with dashes.
#[derive(Debug, Clone, Default)]
pub struct ThresholdFlags(pub Thresholds);

impl clap::FromArgMatches for ThresholdFlags {
    fn from_arg_matches(matches: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut thresholds = Thresholds::default();
        for t in &THRESHOLDS {
            if let Some(limit) = matches.get_one::<f64>(t.key) {
                thresholds.set(t.key, *limit).map_err(|reason| {
                    clap::Error::raw(clap::error::ErrorKind::ValueValidation, reason)
                })?;
            }
        }
        Ok(Self(thresholds))
    }

    fn update_from_arg_matches(&mut self, matches: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(matches)?;
        Ok(())
    }
}

impl clap::Args for ThresholdFlags {
    fn augment_args(command: clap::Command) -> clap::Command {
        THRESHOLDS.iter().fold(command, |command, t| {
            let help = format!("A run fails when {}", t.fails_when.replace("\\|", "|"));
            command.arg(
                clap::Arg::new(t.key)
                    .long(t.flag())
                    .value_name(t.unit)
                    .help(help)
                    .value_parser(move |text: &str| -> Result<f64, String> {
                        let limit: f64 = text
                            .parse()
                            .map_err(|_| format!("{text:?} is not a number"))?;
                        t.validate(limit).map_err(|e| e.to_string())?;
                        Ok(limit)
                    }),
            )
        })
    }

    fn augment_args_for_update(command: clap::Command) -> clap::Command {
        Self::augment_args(command)
    }
}

/// `check`: 1 when a threshold is exceeded, else 3 when a recording could
/// not be processed, else 0.
pub fn run(args: &CheckArgs, quiet: bool) -> Result<Outcome> {
    let thresholds = thresholds(&args.judge)?;
    if thresholds.is_empty() {
        log::warn!(
            "no thresholds given (flags or the [check] table of --config): only calibration failures fail the check"
        );
    }
    let baseline = baseline(&args.judge, &thresholds)?;
    let results = run_batch(&args.run, quiet)?;
    judge(&results, &args.judge, &thresholds, baseline.as_deref())
}

/// The thresholds: flags over the `[check]` table of `--config`.
pub(super) fn thresholds(args: &JudgeArgs) -> Result<Thresholds> {
    let from_file = match &args.config {
        Some(path) => match config_table(path, "check")? {
            Some(table) => Thresholds::from_table(path, &table)?,
            None => Thresholds::default(),
        },
        None => Thresholds::default(),
    };
    Ok(from_file.overridden_by(args.thresholds.0.clone()))
}

/// The rows of `--baseline`, read before any run (a drift threshold needs
/// one).
pub(super) fn baseline(
    args: &JudgeArgs,
    thresholds: &Thresholds,
) -> Result<Option<Vec<batch::RunRow>>> {
    let drift = umbmark::check::drift_thresholds(thresholds);
    match &args.baseline {
        None if !drift.is_empty() => anyhow::bail!(
            "{} compare with an earlier calibration: give --baseline OLD_SUMMARY",
            drift.join(", ")
        ),
        None => Ok(None),
        Some(path) => {
            if drift.is_empty() {
                log::warn!(
                    "--baseline without a drift threshold (max_ed_drift, max_eb_drift, max_es_drift): the drifts are listed, no robot fails on them"
                );
            }
            Ok(Some(batch::read_summary(path)?))
        }
    }
}

/// Holds the runs (and, with a baseline, each robot's drift) to the
/// thresholds; prints the verdicts, writes JUnit. 1 when a threshold is
/// exceeded, else 3 when a run failed, else 0.
pub(super) fn judge(
    results: &[batch::RunResult],
    args: &JudgeArgs,
    thresholds: &Thresholds,
    baseline: Option<&[batch::RunRow]>,
) -> Result<Outcome> {
    let mut verdicts: Vec<_> = results
        .iter()
        .flat_map(|r| umbmark::check::evaluate(&r.row, thresholds))
        .collect();
    let mut stdout = std::io::stdout().lock();
    if let Some(baseline) = baseline {
        let rows: Vec<batch::RunRow> = results.iter().map(|r| r.row.clone()).collect();
        let (drifts, new_robots) = umbmark::fleet::drifts(&rows, baseline);
        for robot in new_robots {
            log::warn!(
                "robot {robot} has no earlier calibration in the baseline: no drift to check"
            );
        }
        let drift_verdicts = umbmark::check::evaluate_drifts(&drifts, thresholds);
        if drift_verdicts.is_empty() {
            for d in &drifts {
                writeln!(
                    stdout,
                    "drift: robot {}: {} {:+} from {} to {}",
                    d.robot_id,
                    d.error,
                    d.change(),
                    d.before.1,
                    d.after.1
                )?;
            }
        }
        verdicts.extend(drift_verdicts);
    }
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

#[cfg(test)]
mod tests {
    use clap::Parser;

    use crate::commands::{Cli, Command};

    #[test]
    fn parses_check() {
        let cli = Cli::try_parse_from([
            "umbmark",
            "check",
            "fixtures",
            "--config",
            "ci.toml",
            "--junit",
            "j.xml",
            "--max-e-max-syst-m",
            "0.3",
            "--min-laps-per-direction",
            "5",
            "--group",
            "all",
        ])
        .unwrap();
        let Command::Check(args) = cli.command else {
            panic!("not check")
        };
        let t = &args.judge.thresholds.0;
        assert_eq!(t.limit("max_e_max_syst_m"), Some(0.3));
        assert_eq!(t.limit("min_laps_per_direction"), Some(5.0));
        assert_eq!(args.run.group.as_deref(), Some("all"));
        for bad in [
            ["--max-ed-deviation", "-1"],
            ["--min-share-inside-95", "95"],
            ["--min-laps-per-direction", "2.5"],
        ] {
            let mut argv = vec!["umbmark", "check", "x"];
            argv.extend(bad);
            assert!(Cli::try_parse_from(&argv).is_err(), "{bad:?}");
        }
    }
}
