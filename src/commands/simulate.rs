//! `umbmark simulate`: a recording of the simulated robot, written to
//! `<out>/<name>.mcap`, and its truth printed as JSON.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use umbmark::simulate::{self, PARAMETERS, Parameter, ParameterKind, SimConfig};

use super::{OutArgs, Outcome, config_table};

/// `umbmark simulate`: flags override the `[simulate]` table of
/// `--config`, which overrides the defaults.
#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// Output folder: the recording is `<out>/<name>.mcap`.
    #[command(flatten)]
    pub out: OutArgs,
    /// Name of the recording; by default the stem of `--config`, else
    /// `simulation`.
    #[arg(long, value_name = "NAME")]
    pub name: Option<String>,
    /// Configuration file whose `[simulate]` table holds any of the
    /// simulator's parameters (the flags' names with underscores).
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

/// A flag's text as the TOML value of `parameter`, in its range.
fn parameter_value(parameter: &Parameter, text: &str) -> Result<toml::Value, String> {
    let number = |text: &str| {
        text.trim()
            .parse::<f64>()
            .map_err(|_| format!("{text:?} is not a number"))
    };
    let in_range = |value: f64| parameter.check(value).map_err(|e| e.to_string());
    Ok(match parameter.kind {
        ParameterKind::Number => {
            let value = number(text)?;
            in_range(value)?;
            toml::Value::Float(value)
        }
        ParameterKind::Integer => {
            let value: i64 = text
                .parse()
                .map_err(|_| format!("{text:?} is not a whole number"))?;
            in_range(value as f64)?;
            toml::Value::Integer(value)
        }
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
                    .value_parser(move |text: &str| parameter_value(p, text)),
            })
        })
    }

    fn augment_args_for_update(command: clap::Command) -> clap::Command {
        Self::augment_args(command)
    }
}

/// Runs `simulate`: writes the recording and prints its truth.
pub fn run(args: &SimulateArgs) -> Result<Outcome> {
    let mut config = SimConfig::default();
    if let Some(path) = &args.config
        && let Some(table) = config_table(path, "simulate")?
    {
        config = table
            .try_into()
            .with_context(|| format!("{}: invalid [simulate] table", path.display()))?;
    }
    args.parameters
        .apply(&mut config)
        .map_err(anyhow::Error::msg)?;
    let simulation = simulate::simulate(&config)?;
    let name = match (&args.name, &args.config) {
        (Some(name), _) => name.clone(),
        (None, Some(path)) => path
            .file_stem()
            .map_or_else(|| "simulation".into(), |s| s.to_string_lossy().into_owned()),
        (None, None) => "simulation".to_string(),
    };
    let destination = args.out.out.join(format!("{name}.mcap"));
    simulation.write(&destination)?;
    let truth = serde_json::json!({
        "output": destination,
        "truth": simulation.truth,
        "robot": simulation.robot,
        "encoder_samples": simulation.encoders.len(),
        "ground_truth_samples": simulation.ground_truth.len(),
    });
    println!("{}", serde_json::to_string_pretty(&truth)?);
    Ok(Outcome::Success)
}

#[cfg(test)]
mod tests {
    use clap::Parser;
    use umbmark::simulate::{PARAMETERS, SimConfig};

    use crate::commands::{Cli, Command};

    #[test]
    fn parses_simulate_and_applies_flags_over_the_config() {
        let cli = Cli::try_parse_from([
            "umbmark",
            "simulate",
            "--out",
            "x",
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
        assert!(Cli::try_parse_from(["umbmark", "simulate", "--e-d", "one"]).is_err());
        // Values out of a parameter's range are usage errors, named.
        for bad in [
            ["--e-d", "-1"],
            ["--encoder-hz", "0"],
            ["--motion-phase", "1"],
            ["--counter-bits", "70"],
            ["--slip-per-leg", "-0.1"],
        ] {
            let mut argv = vec!["umbmark", "simulate"];
            argv.extend(bad);
            let error = Cli::try_parse_from(&argv).unwrap_err().to_string();
            assert!(error.contains(&bad[0][2..].replace('-', "_")), "{error}");
        }
    }
}
