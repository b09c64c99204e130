//! `umbmark calibrate`: calibrates each run of a batch, writes its
//! reports and calibrated copies, and the batch summary.

use anyhow::Result;
use clap::Args;

use super::{
    Outcome,
    runs::{RunArgs, run_batch, run_outcome},
};

/// `umbmark calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub run: RunArgs,
}

/// Runs `calibrate`: 0 when every run is calibrated whole, 3 when a run lost
/// something or failed while others did not, 1 when all failed.
pub fn run(args: &CalibrateArgs, quiet: bool) -> Result<Outcome> {
    let results = run_batch(&args.run, quiet)?;
    Ok(run_outcome(&results))
}

#[cfg(test)]
mod tests {
    use std::path::PathBuf;

    use clap::Parser;
    use umbmark::batch::BatchOptions;

    use crate::commands::{Cli, Command};

    #[test]
    fn parses_calibrate() {
        let cli = Cli::try_parse_from([
            "umbmark",
            "calibrate",
            "a.mcap",
            "b.mcap",
            "--robot",
            "r.toml",
            "--encoders",
            "/enc",
            "--bumps",
            "c.mcap",
            "--out",
            "o",
        ])
        .unwrap();
        let Command::Calibrate(args) = cli.command else {
            panic!("not calibrate")
        };
        assert_eq!(args.run.inputs.len(), 2);
        assert_eq!(args.run.bumps, vec![PathBuf::from("c.mcap")]);
        let options = BatchOptions::from(&args.run);
        assert_eq!(
            options.calibrate.select.encoders_topic.as_deref(),
            Some("/enc")
        );
        assert_eq!(options.calibrate.robot_file, Some(PathBuf::from("r.toml")));
        assert_eq!(options.out, PathBuf::from("o"));
        assert!(Cli::try_parse_from(["umbmark", "calibrate"]).is_err());
    }
}
