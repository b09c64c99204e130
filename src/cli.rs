//! Command-line types (clap derive) and their conversion into library
//! options. No logic lives here: `main` calls the library with what these
//! types hold.

use std::path::PathBuf;

use clap::{Args, Parser, Subcommand};

use umbmark::{
    batch::BatchOptions,
    check::{THRESHOLDS, Thresholds},
    export::ExportOptions,
    pipeline::CalibrateOptions,
    read::SelectOptions,
    simulate::SimConfig,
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
    /// Laps to drive, e.g. `5cw,5ccw` or `5cw+bumps,5ccw+bumps`.
    #[arg(long)]
    pub laps: Option<String>,
    /// True E_d = D_R / D_L.
    #[arg(long)]
    pub e_d: Option<f64>,
    /// True E_b = b_actual / b_nominal.
    #[arg(long)]
    pub e_b: Option<f64>,
    /// True E_s = mean diameter / nominal diameter.
    #[arg(long)]
    pub e_s: Option<f64>,
    /// Nominal wheelbase, m.
    #[arg(long)]
    pub wheelbase_m: Option<f64>,
    /// Nominal wheel diameter, m.
    #[arg(long)]
    pub wheel_diameter_m: Option<f64>,
    /// Encoder counts per wheel revolution.
    #[arg(long)]
    pub ticks_per_rev: Option<f64>,
    /// Side of the square, m.
    #[arg(long)]
    pub square_side_m: Option<f64>,
    /// Counter width in bits (counts wrap).
    #[arg(long)]
    pub counter_bits: Option<u32>,
    /// Encoder count at the start.
    #[arg(long, allow_negative_numbers = true)]
    pub initial_ticks: Option<i64>,
    /// Cruise speed on the legs, m/s.
    #[arg(long)]
    pub speed_mps: Option<f64>,
    /// Turn rate at the corners, deg/s.
    #[arg(long)]
    pub turn_rate_dps: Option<f64>,
    /// Wheel acceleration, m/s^2.
    #[arg(long)]
    pub accel_mps2: Option<f64>,
    /// Encoder rate, Hz.
    #[arg(long)]
    pub encoder_hz: Option<f64>,
    /// Ground-truth rate, Hz.
    #[arg(long)]
    pub ground_truth_hz: Option<f64>,
    /// Ground-truth position noise (standard deviation), m.
    #[arg(long)]
    pub ground_truth_noise_m: Option<f64>,
    /// Ground-truth heading noise (standard deviation), rad.
    #[arg(long)]
    pub ground_truth_noise_rad: Option<f64>,
    /// Relative slip of each wheel per leg (standard deviation).
    #[arg(long)]
    pub slip_per_leg: Option<f64>,
    /// Relative slip of each wheel per turn (standard deviation).
    #[arg(long)]
    pub slip_per_turn: Option<f64>,
    /// Random noise k_r of the right wheel: its travel's variance grows by
    /// k_r |ds| (a random walk), m.
    #[arg(long)]
    pub wheel_noise_right_m: Option<f64>,
    /// Random noise k_l of the left wheel, m.
    #[arg(long)]
    pub wheel_noise_left_m: Option<f64>,
    /// Ground progress lost at each bump, m.
    #[arg(long)]
    pub bump_loss_m: Option<f64>,
    /// Pause before and after each corner turn, s.
    #[arg(long)]
    pub corner_pause_s: Option<f64>,
    /// Rest after each lap, s.
    #[arg(long)]
    pub lap_pause_s: Option<f64>,
    /// Set each lap off this share of an encoder period after a sample
    /// (0 to 1), so motion starts and stops between samples.
    #[arg(long, value_name = "SHARE")]
    pub motion_phase: Option<f64>,
    /// Carry the robot back to the start between laps.
    #[arg(long)]
    pub carry_back: bool,
    /// Random seed.
    #[arg(long)]
    pub seed: Option<u64>,
}

impl SimulateArgs {
    /// Applies the flags given on top of `config`.
    pub fn apply(&self, config: &mut SimConfig) {
        macro_rules! set {
            ($($field:ident),*) => {$(
                if let Some(value) = &self.$field {
                    config.$field = value.clone();
                }
            )*};
        }
        set!(
            laps,
            e_d,
            e_b,
            e_s,
            wheelbase_m,
            wheel_diameter_m,
            ticks_per_rev,
            square_side_m,
            initial_ticks,
            speed_mps,
            turn_rate_dps,
            accel_mps2,
            encoder_hz,
            ground_truth_hz,
            ground_truth_noise_m,
            ground_truth_noise_rad,
            slip_per_leg,
            slip_per_turn,
            wheel_noise_right_m,
            wheel_noise_left_m,
            bump_loss_m,
            corner_pause_s,
            lap_pause_s,
            seed
        );
        if self.counter_bits.is_some() {
            config.counter_bits = self.counter_bits;
        }
        if self.motion_phase.is_some() {
            config.motion_phase = self.motion_phase;
        }
        if self.carry_back {
            config.carry_back = true;
        }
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
        ])
        .unwrap();
        let Command::Simulate(args) = cli.command else {
            panic!("not simulate")
        };
        let mut config = SimConfig {
            e_b: 1.01,
            ..SimConfig::default()
        };
        args.apply(&mut config);
        assert_eq!(
            (config.e_d, config.e_b, config.laps.as_str()),
            (1.001, 1.01, "cw")
        );
        assert!(config.carry_back);
        assert_eq!(config.initial_ticks, -5);
    }
}
