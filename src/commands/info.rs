//! `umbmark info`: what recordings hold and which channels umbmark would
//! use, as text or JSON.

use std::{io::Write, path::PathBuf};

use anyhow::Result;
use clap::Args;
use umbmark::{
    calibrate,
    input::{self, Role, SelectOptions},
};

use super::{Outcome, runs::InputArgs};

/// `umbmark info`.
#[derive(Debug, Args)]
pub struct InfoArgs {
    /// MCAP files, rosbag2 folders, or folders to search for them.
    #[arg(required = true, value_name = "INPUT")]
    pub files: Vec<PathBuf>,
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    #[command(flatten)]
    pub input: InputArgs,
}

/// Runs `info`: 0, 3 when a recording is damaged, 1 when one cannot be read.
pub fn run(args: &InfoArgs) -> Result<Outcome> {
    let select = SelectOptions::from(&args.input.topics);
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
        let candidates = calibrate::raw_params(&summary, args.input.robot.as_deref())
            .map_err(|e| anyhow::anyhow!("{e}"))
            .and_then(|raw| {
                input::Candidates::of(&summary, &raw.select_options(&select))
                    .map_err(anyhow::Error::from)
            });
        let candidates = match candidates {
            Ok(candidates) => Ok(candidates),
            Err(error) => {
                eprintln!("error: {error:#}");
                outcome = Outcome::Failure;
                Err(error)
            }
        };
        if args.json {
            let choice = |role: Role| match &candidates {
                Ok(c) => c.choose(role).map(|c| c.topic).map_err(|e| e.to_string()),
                Err(e) => Err(format!("{e:#}")),
            };
            let (encoders, truth) = (choice(Role::WheelEncoder), choice(Role::GroundTruth));
            json.push(serde_json::json!({
                "path": path,
                "summary": summary,
                "candidates": candidates.as_ref().ok(),
                "encoders": encoders.as_ref().ok(),
                "encoders_reason": encoders.as_ref().err(),
                "ground_truth": truth.as_ref().ok(),
                "ground_truth_reason": truth.as_ref().err(),
            }));
            continue;
        }
        let candidates = candidates.map_err(|e| input::ReadError::Bag {
            path: path.clone(),
            reason: format!("{e:#}"),
        });
        umbmark::report::info::write_text(&summary, &candidates, &mut out)?;
    }
    if args.json {
        writeln!(out, "{}", serde_json::to_string_pretty(&json)?)?;
    }
    Ok(outcome)
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use crate::commands::{Cli, Command};

    #[test]
    fn parses_info() {
        let cli = Cli::try_parse_from(["umbmark", "-v", "info", "a.mcap", "--json"]).unwrap();
        assert_eq!(cli.verbose, 1);
        let Command::Info(args) = cli.command else {
            panic!("not info")
        };
        assert!(args.json);
    }
}
