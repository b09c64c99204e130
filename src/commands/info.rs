//! `umbmark info`: what recordings hold and which channels umbmark would
//! use, as text or JSON.

use std::{io::Write, path::PathBuf};

use anyhow::Result;
use clap::Args;
use umbmark::input::{self, Role, SelectOptions};

use super::{Outcome, TopicArgs};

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
    pub topics: TopicArgs,
}

/// Runs `info`: 0, 3 when a recording is damaged, 1 when one cannot be read.
pub fn run(args: &InfoArgs) -> Result<Outcome> {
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
