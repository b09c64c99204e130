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
    /// Configuration file whose `[check]` table holds thresholds.
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Write JUnit XML here: one test case per run and threshold.
    #[arg(long, value_name = "FILE")]
    pub junit: Option<PathBuf>,
    /// The thresholds, one flag per entry of `check::THRESHOLDS`.
    #[command(flatten)]
    pub thresholds: ThresholdFlags,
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
    let from_file = match &args.config {
        Some(path) => match config_table(path, "check")? {
            Some(table) => Thresholds::from_table(path, &table)?,
            None => Thresholds::default(),
        },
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
        let t = &args.thresholds.0;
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
