//! Command-line types (clap derive) and their conversion into library
//! options. No logic lives here: `main` calls the library with what these
//! types hold.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use umbmark::{
    batch::BatchOptions,
    calibrate::CalibrateOptions,
    check::{THRESHOLDS, Thresholds},
    input::SelectOptions,
    output::annotated::ExportOptions,
    simulate::{PARAMETERS, ParameterKind, SimConfig},
};

/// Calibrate the odometry of differential-drive robots (UMBmark) from MCAP recordings.
#[derive(Debug, Parser)]
#[command(name = "umbmark", version, about, long_about = None)]
pub struct Cli {
    /// More diagnostics on stderr (-v, -vv, -vvv).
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
    Calibrate(CalibrateArgs),
    /// Calibrate, then compare with thresholds: exit 1 when one is exceeded (for CI).
    Check(CheckArgs),
    /// Apply the calibration of an earlier report to other recordings.
    Correct(CorrectArgs),
    /// Show what an MCAP file holds and which channels umbmark would use.
    Info(InfoArgs),
    /// Simulate a robot driving the UMBmark square; write an MCAP recording.
    Simulate(Box<SimulateArgs>),
}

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
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Recordings of bump runs (extended UMBmark), compared with each run's bump-free laps.
    #[arg(long, value_name = "FILE", num_args = 1..)]
    pub bumps: Vec<PathBuf>,
    /// Pool the laps of all inputs into one run named NAME.
    #[arg(long, value_name = "NAME")]
    pub group: Option<String>,
    /// Output folder; each run writes `<out>/<run>/`, the batch `<out>/summary.json` and `.md`.
    #[arg(long, value_name = "DIR", default_value = "umbmark-out")]
    pub out: PathBuf,
    /// Longest distance in time from a lap's start or end to the ground-truth sample used, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.5, value_parser = positive_f64)]
    pub max_ground_truth_gap_s: f64,
    /// Write the reports only, no calibrated MCAP copies.
    #[arg(long)]
    pub report_only: bool,
    /// A damaged recording (cut short, corrupt chunks) is an error, not a warning.
    #[arg(long)]
    pub strict: bool,
    /// How far back in time an encoder sample may arrive and still be put in order, s.
    #[arg(long, value_name = "SECONDS", default_value_t = 0.5, value_parser = non_negative_f64)]
    pub reorder_window_s: f64,
    /// Wheel speed above which an encoder step is a glitch (not integrated), m/s.
    #[arg(long, value_name = "M/S", default_value_t = 5.0, value_parser = positive_f64)]
    pub max_wheel_speed_mps: f64,
    #[command(flatten)]
    pub export: ExportArgs,
    #[command(flatten)]
    pub input: InputArgs,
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
                ..CalibrateOptions::default()
            },
            export: ExportOptions::from(&args.export),
            out: args.out.clone(),
            report_only: args.report_only,
        }
    }
}

/// Which channels to read when a file holds several candidates.
#[derive(Debug, Args)]
pub struct TopicArgs {
    /// Topic of the wheel-encoder channel, when a file holds several.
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
        }
    }
}

/// `umbmark calibrate`.
#[derive(Debug, Args)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub run: RunArgs,
}

/// `umbmark check`: thresholds from flags override the `--config` file's `[check]` table.
#[derive(Debug, Args)]
pub struct CheckArgs {
    #[command(flatten)]
    pub run: RunArgs,
    /// TOML file whose `[check]` table holds the thresholds.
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
                        t.validate(limit)?;
                        Ok(limit)
                    }),
            )
        })
    }

    fn augment_args_for_update(command: clap::Command) -> clap::Command {
        Self::augment_args(command)
    }
}

fn non_negative_f64(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() && value >= 0.0 => Ok(value),
        _ => Err(format!("expected a number >= 0, got {text:?}")),
    }
}

/// Options of the written MCAP copies.
#[derive(Debug, Args)]
pub struct ExportArgs {
    /// Highest rate of the odometry channels written, Hz (integration uses every sample).
    #[arg(long, value_name = "HZ", default_value_t = 100.0, value_parser = positive_f64)]
    pub odometry_hz: f64,
}

fn positive_f64(text: &str) -> Result<f64, String> {
    match text.parse::<f64>() {
        Ok(value) if value.is_finite() && value > 0.0 => Ok(value),
        _ => Err(format!("expected a positive number, got {text:?}")),
    }
}

impl From<&ExportArgs> for ExportOptions {
    fn from(args: &ExportArgs) -> Self {
        Self {
            odometry_hz: args.odometry_hz,
        }
    }
}

/// `umbmark correct`.
#[derive(Debug, Args)]
pub struct CorrectArgs {
    /// The `report.json` of an earlier `umbmark calibrate`.
    #[arg(long, value_name = "REPORT.json")]
    pub calibration: PathBuf,
    /// Apply the report's exact calibration (E_d, E_b and E_s) instead of
    /// UMBmark's correction.
    #[arg(long)]
    pub exact: bool,
    /// Recordings to correct; each gets `<out>/<stem>/<stem>.umbmark.mcap`.
    #[arg(required = true, value_name = "INPUT")]
    pub inputs: Vec<PathBuf>,
    /// Output folder.
    #[arg(long, value_name = "DIR", default_value = "umbmark-out")]
    pub out: PathBuf,
    #[command(flatten)]
    pub export: ExportArgs,
    #[command(flatten)]
    pub topics: TopicArgs,
}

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

/// `umbmark simulate`: flags override the `--config` TOML file, which
/// overrides the defaults.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Output MCAP file.
    #[arg(short, long, value_name = "FILE")]
    pub out: PathBuf,
    /// TOML file with any of the simulator's parameters (same names as the flags, with _).
    #[arg(long, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// The simulator's parameters, one flag per entry of
    /// `simulate::PARAMETERS`.
    #[command(flatten)]
    pub parameters: SimFlags,
}

/// The flags of the simulator's parameters ([`PARAMETERS`]) that were
/// given, as TOML values by key.
#[derive(Debug, Clone, Default)]
pub struct SimFlags(pub Vec<(&'static str, toml::Value)>);

impl SimFlags {
    /// Applies the flags given on top of `config`.
    pub fn apply(&self, config: &mut SimConfig) -> Result<(), String> {
        let mut table = toml::Table::try_from(&*config).map_err(|e| e.to_string())?;
        for (key, value) in &self.0 {
            table.insert((*key).to_string(), value.clone());
        }
        *config = table
            .try_into()
            .map_err(|e: toml::de::Error| e.to_string())?;
        Ok(())
    }
}

/// A flag's text as the TOML value of a parameter of `kind`.
fn parameter_value(kind: ParameterKind, text: &str) -> Result<toml::Value, String> {
    let number = |text: &str| {
        text.trim()
            .parse::<f64>()
            .map_err(|_| format!("{text:?} is not a number"))
    };
    Ok(match kind {
        ParameterKind::Number => toml::Value::Float(number(text)?),
        ParameterKind::Integer => toml::Value::Integer(
            text.parse()
                .map_err(|_| format!("{text:?} is not a whole number"))?,
        ),
        ParameterKind::Text | ParameterKind::Switch => toml::Value::String(text.to_string()),
        ParameterKind::Pose => {
            let parts: Vec<f64> = text.split(',').map(number).collect::<Result<_, _>>()?;
            if parts.len() != 3 {
                return Err(format!("{text:?} is not x,y,heading"));
            }
            toml::Value::Array(parts.into_iter().map(toml::Value::Float).collect())
        }
    })
}

impl clap::FromArgMatches for SimFlags {
    fn from_arg_matches(matches: &clap::ArgMatches) -> Result<Self, clap::Error> {
        let mut given = Vec::new();
        for p in PARAMETERS {
            let value = match p.kind {
                ParameterKind::Switch => matches
                    .get_flag(p.key)
                    .then_some(toml::Value::Boolean(true)),
                _ => matches.get_one::<toml::Value>(p.key).cloned(),
            };
            if let Some(value) = value {
                given.push((p.key, value));
            }
        }
        Ok(Self(given))
    }

    fn update_from_arg_matches(&mut self, matches: &clap::ArgMatches) -> Result<(), clap::Error> {
        *self = Self::from_arg_matches(matches)?;
        Ok(())
    }
}

impl clap::Args for SimFlags {
    fn augment_args(command: clap::Command) -> clap::Command {
        PARAMETERS.iter().fold(command, |command, p| {
            let arg = clap::Arg::new(p.key)
                .long(p.key.replace('_', "-"))
                .help(p.help.trim());
            let kind = p.kind;
            command.arg(match kind {
                ParameterKind::Switch => arg.action(clap::ArgAction::SetTrue),
                _ => arg
                    .value_name(match kind {
                        ParameterKind::Text => "TEXT",
                        ParameterKind::Pose => "X,Y,HEADING",
                        ParameterKind::Integer => "N",
                        _ => "X",
                    })
                    .allow_negative_numbers(true)
                    .value_parser(move |text: &str| parameter_value(kind, text)),
            })
        })
    }

    fn augment_args_for_update(command: clap::Command) -> clap::Command {
        Self::augment_args(command)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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

    #[test]
    fn parses_info() {
        let cli = Cli::try_parse_from(["umbmark", "-v", "info", "a.mcap", "--json"]).unwrap();
        assert_eq!(cli.verbose, 1);
        let Command::Info(args) = cli.command else {
            panic!("not info")
        };
        assert!(args.json);
    }

    #[test]
    fn parses_simulate_and_applies_flags_over_the_config() {
        let cli = Cli::try_parse_from([
            "umbmark",
            "simulate",
            "-o",
            "x.mcap",
            "--e-d",
            "1.001",
            "--laps",
            "cw",
            "--carry-back",
            "--initial-ticks",
            "-5",
            "--start-pose",
            "1.5,-2,0.3",
            "--counter-bits",
            "16",
            "--motion-phase",
            "0.5",
        ])
        .unwrap();
        let Command::Simulate(args) = cli.command else {
            panic!("not simulate")
        };
        let mut config = SimConfig {
            e_b: 1.01,
            ..SimConfig::default()
        };
        args.parameters.apply(&mut config).unwrap();
        assert_eq!(
            (config.e_d, config.e_b, config.laps.as_str()),
            (1.001, 1.01, "cw")
        );
        assert!(config.carry_back);
        assert_eq!(config.initial_ticks, -5);
        assert_eq!(config.start_pose, [1.5, -2.0, 0.3]);
        assert_eq!(config.counter_bits, Some(16));
        assert_eq!(config.motion_phase, Some(0.5));
        // Every parameter has its flag.
        let help = Cli::try_parse_from(["umbmark", "simulate", "--help"])
            .unwrap_err()
            .to_string();
        for p in PARAMETERS {
            assert!(
                help.contains(&format!("--{}", p.key.replace('_', "-"))),
                "{}",
                p.key
            );
        }
        assert!(Cli::try_parse_from(["umbmark", "simulate", "-o", "x", "--e-d", "one"]).is_err());
    }
}
