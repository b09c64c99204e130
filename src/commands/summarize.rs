//! `umbmark summarize`: merges the run folders a batch's shards wrote
//! (`calibrate --shard K/N`, on as many machines) into the summary one
//! machine doing the whole batch would have written, and, given
//! thresholds, holds the runs to them as `check` does.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;
use umbmark::batch;

use super::{
    OutArgs, Outcome,
    check::{JudgeArgs, baseline, judge, thresholds},
    runs::{Out, print_results, run_outcome, write_summary},
};

/// `umbmark summarize`.
#[derive(Debug, Args)]
pub struct SummarizeArgs {
    /// Folders holding run folders (each with its `run.json`), such as the
    /// `--out` of each shard, or run folders themselves.
    #[arg(required = true, value_name = "DIR")]
    pub folders: Vec<PathBuf>,
    /// Where `summary.json`, `summary.md` (and `fleet.md`, `trends.svg`)
    /// are written.
    #[command(flatten)]
    pub out: OutArgs,
    #[command(flatten)]
    pub judge: JudgeArgs,
}

/// Runs `summarize`: with thresholds (or `--config`, `--junit`,
/// `--baseline`) the exit code is `check`'s, else `calibrate`'s.
pub fn run(args: &SummarizeArgs, quiet: bool) -> Result<Outcome> {
    let thresholds = thresholds(&args.judge)?;
    let baseline = baseline(&args.judge, &thresholds)?;
    let results = batch::summarize(&args.folders)?;
    let mut stdout = std::io::stdout().lock();
    print_results(&results, quiet, &mut stdout)?;
    let out = Out::of(&args.out.out)?;
    let results = write_summary(results, &out, &mut stdout)?;
    if args.judge.is_given() {
        judge(&results, &args.judge, &thresholds, baseline.as_deref())
    } else {
        Ok(run_outcome(&results))
    }
}

#[cfg(test)]
mod tests {
    use clap::Parser;

    use crate::commands::{Cli, Command};

    #[test]
    fn parses_summarize() {
        let cli = Cli::try_parse_from([
            "umbmark",
            "summarize",
            "shard-0",
            "shard-1",
            "--out",
            "all",
            "--baseline",
            "old/summary.json",
            "--max-ed-drift",
            "0.001",
        ])
        .unwrap();
        let Command::Summarize(args) = cli.command else {
            panic!("not summarize")
        };
        assert_eq!(args.folders.len(), 2);
        assert!(args.judge.is_given());
        assert_eq!(args.judge.thresholds.0.limit("max_ed_drift"), Some(0.001));
        assert!(Cli::try_parse_from(["umbmark", "summarize"]).is_err());
    }
}
