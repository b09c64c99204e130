//! `umbmark correct`: the calibration of an earlier report applied to
//! other recordings: a copy of each with the raw and corrected odometry.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use rayon::prelude::*;
use umbmark::{
    batch,
    calibrate::umbmark::Correction,
    input::{self, SelectOptions},
    output::{self, annotated::ExportOptions},
    report::json::Report,
};

use super::{
    ExportArgs, OutArgs, Outcome,
    runs::{InputArgs, Out},
};

/// `umbmark correct`.
#[derive(Debug, Args)]
pub struct CorrectArgs {
    /// The `report.json` of an earlier `umbmark calibrate`.
    #[arg(long, value_name = "REPORT.json")]
    pub calibration: PathBuf,
    /// Apply the report's exact calibration (E_d, E_b and E_s) instead of
    /// the correction it applied.
    #[arg(long, conflicts_with = "drive")]
    pub exact: bool,
    /// Apply the report's drive-wide calibration (E_d, E_b and E_s of the
    /// whole drive) instead of the correction it applied.
    #[arg(long)]
    pub drive: bool,
    /// Recordings to correct: MCAP files, or folders searched for them (a
    /// rosbag2 folder is one recording); each gets
    /// `<out>/<stem>/<stem>.umbmark.mcap`.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    #[command(flatten)]
    pub out: OutArgs,
    #[command(flatten)]
    pub export: ExportArgs,
    #[command(flatten)]
    pub input: InputArgs,
}

/// Runs `correct`: 0 when every copy is whole, 3 when an input was damaged
/// or failed while others did not, 1 when all failed.
pub fn run(args: &CorrectArgs) -> Result<Outcome> {
    let text = umbmark::input::read_text(&args.calibration)
        .with_context(|| format!("cannot read {}", args.calibration.display()))?;
    let report: Report = serde_json::from_str(&text)
        .with_context(|| format!("{} is not an umbmark report", args.calibration.display()))?;
    let robot = report.robot.params();
    // A calibration the report does not hold is refused with its reason.
    let held = |correction: Option<Correction>, what: &str, refused: Option<&str>| {
        correction.with_context(|| {
            format!(
                "{} has no {what}: {}",
                args.calibration.display(),
                refused.unwrap_or("it was written by an older umbmark")
            )
        })
    };
    let correction = if args.exact {
        held(
            report.exact.correction,
            "exact calibration",
            report.exact.refused.as_deref(),
        )?
    } else if args.drive {
        held(
            report.drive.correction,
            "drive-wide calibration",
            report.drive.refused.as_deref(),
        )?
    } else {
        report.correction
    };
    let select = SelectOptions::from(&args.input.topics);
    // Inputs are planned as `calibrate` plans them: folders searched for
    // recordings, a rosbag2 folder one recording.
    let inputs = input::find_recordings(&args.inputs)?;
    let mut all_inputs = inputs.clone();
    all_inputs.push(args.calibration.clone());
    let stems = batch::run_names(&inputs);
    let out = Out::of(&args.out.out)?;
    let results: Vec<Result<(output::annotated::CorrectedCopy, String)>> = inputs
        .par_iter()
        .zip(&stems)
        .map(|(input, stem)| {
            let folder = out.local().join(stem);
            let destination = output::annotated::output_path(&folder, input);
            output::annotated::write_corrected(
                input,
                output::annotated::CorrectionToApply {
                    robot: &robot,
                    correction: &correction,
                },
                &select,
                args.input.robot.as_deref(),
                &destination,
                &all_inputs,
                ExportOptions::from(&args.export),
            )
            .map_err(anyhow::Error::from)
            .and_then(|copy| {
                let shown = out.shown_path(&copy.path);
                if let Some(upload) = &out.upload {
                    batch::upload_folder(&folder, &upload.child(stem))?;
                }
                Ok((copy, shown))
            })
        })
        .collect();
    let mut outcomes = Vec::new();
    for result in results {
        outcomes.push(match result {
            Ok((
                output::annotated::CorrectedCopy {
                    damage, warnings, ..
                },
                shown,
            )) => {
                println!("{shown}");
                for warning in warnings {
                    eprintln!("warning: {warning}");
                }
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
    Ok(Outcome::of_batch(&outcomes))
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use clap::Parser;
    use umbmark::output::annotated::ExportOptions;

    use crate::commands::{Cli, Command};

    #[test]
    fn parses_correct() {
        let cli = Cli::try_parse_from([
            "umbmark",
            "correct",
            "--calibration",
            "r.json",
            "a.mcap",
            "--odometry-hz",
            "20",
        ])
        .unwrap();
        let Command::Correct(args) = cli.command else {
            panic!("not correct")
        };
        assert_eq!(args.calibration, PathBuf::from("r.json"));
        assert_eq!(ExportOptions::from(&args.export).odometry_hz, 20.0);
        assert!(Cli::try_parse_from(["umbmark", "correct", "a.mcap"]).is_err());
        assert!(
            Cli::try_parse_from([
                "umbmark",
                "correct",
                "--calibration",
                "r",
                "a",
                "--odometry-hz",
                "0"
            ])
            .is_err()
        );
    }
}
