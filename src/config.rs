//! Robot and test parameters: from the recording's `umbmark.robot` metadata
//! record, overridden key by key by a TOML file.
//!
//! In: key/value strings from metadata, and TOML text. Out: validated
//! [`RobotParams`], or an error naming the key and where it was read.

use std::{collections::BTreeMap, fmt, path::PathBuf};

/// Name of the metadata record holding the robot parameters.
pub const ROBOT_RECORD: &str = "umbmark.robot";
/// Name of the metadata record holding a simulation's true parameters.
pub const TRUTH_RECORD: &str = "umbmark.truth";
/// Name of the metadata record describing the test (e.g. bumps).
pub const TEST_RECORD: &str = "umbmark.test";

/// The keys the robot parameters are read from.
pub const ROBOT_KEYS: &[&str] = &[
    "wheelbase_m",
    "wheel_diameter_m",
    "ticks_per_rev",
    "square_side_m",
    "counter_bits",
    "left_joint",
    "right_joint",
    "ground_truth_parent_frame",
    "ground_truth_child_frame",
    "odom_frame",
    "wheel_separation_multiplier",
    "left_wheel_radius_multiplier",
    "right_wheel_radius_multiplier",
];

/// Where a parameter was read.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Source {
    /// A metadata record of a recording.
    Metadata {
        /// The recording.
        path: PathBuf,
        /// The record's name.
        record: String,
    },
    /// A TOML file.
    Toml {
        /// The file.
        path: PathBuf,
    },
}

impl fmt::Display for Source {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Source::Metadata { path, record } => {
                write!(f, "metadata record {record} of {}", path.display())
            }
            Source::Toml { path } => write!(f, "TOML file {}", path.display()),
        }
    }
}

/// A bad or missing parameter.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum ConfigError {
    /// A required key was found nowhere.
    #[error("missing robot parameter {key} (looked in: {looked_in})")]
    Missing {
        key: &'static str,
        /// The places searched.
        looked_in: String,
    },
    /// A value is not a number, or not a sensible one.
    #[error("robot parameter {key} = {value:?} in {origin}: {reason}")]
    Invalid {
        key: String,
        /// The value as written.
        value: String,
        /// Where it was written.
        origin: String,
        /// What is wrong with it.
        reason: String,
    },
    /// The TOML file is not valid TOML, or has keys umbmark does not know.
    #[error("{path}: {reason}")]
    Toml { path: PathBuf, reason: String },
}

/// `pub type Result` of the config stage.
pub type Result<T> = std::result::Result<T, ConfigError>;

/// Nominal robot parameters and the test's square. Two are equal when
/// their values are, wherever they were read.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct RobotParams {
    /// Nominal wheelbase b, m.
    pub wheelbase_m: f64,
    /// Nominal wheel diameter D (both wheels), m.
    pub wheel_diameter_m: f64,
    /// Encoder counts per wheel revolution, gearing included.
    pub ticks_per_rev: f64,
    /// Side L of the square, m; estimated from the odometry when absent.
    pub square_side_m: Option<f64>,
    /// Width of the hardware counters in bits, when they wrap.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub counter_bits: Option<u32>,
    /// ROS 2 inputs: names of the wheel joints and the TF ground truth's frames.
    #[serde(skip_serializing_if = "Ros2Params::is_empty", default)]
    pub ros2: Ros2Params,
    /// Where each key was read (for messages).
    #[serde(skip)]
    pub sources: BTreeMap<String, String>,
}

impl PartialEq for RobotParams {
    fn eq(&self, other: &Self) -> bool {
        (
            self.wheelbase_m,
            self.wheel_diameter_m,
            self.ticks_per_rev,
            self.square_side_m,
            self.counter_bits,
            &self.ros2,
        ) == (
            other.wheelbase_m,
            other.wheel_diameter_m,
            other.ticks_per_rev,
            other.square_side_m,
            other.counter_bits,
            &other.ros2,
        )
    }
}

/// Parameters only ROS 2 inputs use.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ros2Params {
    /// Name of the left wheel joint in `JointState` messages.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub left_joint: Option<String>,
    /// Name of the right wheel joint in `JointState` messages.
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub right_joint: Option<String>,
    /// Parent frame of a TF ground truth (default `world`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ground_truth_parent_frame: Option<String>,
    /// Child frame of a TF ground truth (default `base_link`).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub ground_truth_child_frame: Option<String>,
    /// The odometry frame (default `odom`, REP 105).
    #[serde(skip_serializing_if = "Option::is_none", default)]
    pub odom_frame: Option<String>,
    /// The `diff_drive_controller` multipliers the robot ran with (1 when
    /// not given): `wheel_separation_multiplier`,
    /// `left_wheel_radius_multiplier`, `right_wheel_radius_multiplier`.
    #[serde(skip_serializing_if = "ControllerMultipliers::is_one", default)]
    pub multipliers: ControllerMultipliers,
}

/// The multipliers of `diff_drive_controller`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ControllerMultipliers {
    /// `wheel_separation_multiplier`.
    pub wheel_separation: f64,
    /// `left_wheel_radius_multiplier`.
    pub left_wheel_radius: f64,
    /// `right_wheel_radius_multiplier`.
    pub right_wheel_radius: f64,
}

impl Default for ControllerMultipliers {
    fn default() -> Self {
        Self {
            wheel_separation: 1.0,
            left_wheel_radius: 1.0,
            right_wheel_radius: 1.0,
        }
    }
}

impl ControllerMultipliers {
    /// Whether all are 1.
    pub fn is_one(&self) -> bool {
        *self == Self::default()
    }
}

impl Ros2Params {
    /// Whether nothing is set.
    pub fn is_empty(&self) -> bool {
        *self == Self::default()
    }
}

/// Parameter values as read, each with its source, before validation.
#[derive(Debug, Clone, Default)]
pub struct RawParams {
    values: BTreeMap<String, (String, Source)>,
    looked_in: Vec<String>,
}

impl RawParams {
    /// Whether `key` was given.
    pub fn has(&self, key: &str) -> bool {
        self.values.contains_key(key)
    }

    /// Adds the keys of a metadata record; they replace earlier values.
    pub fn add_metadata(&mut self, path: PathBuf, values: &BTreeMap<String, String>) {
        let source = Source::Metadata {
            path,
            record: ROBOT_RECORD.to_string(),
        };
        self.looked_in.push(source.to_string());
        for (key, value) in values {
            self.values
                .insert(key.clone(), (value.clone(), source.clone()));
        }
    }

    /// Adds the keys of a TOML file's top level; they replace earlier values.
    pub fn add_toml(&mut self, path: PathBuf, text: &str) -> Result<()> {
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| ConfigError::Toml {
                path: path.clone(),
                reason: e.to_string(),
            })?;
        let source = Source::Toml { path: path.clone() };
        self.looked_in.push(source.to_string());
        for (key, value) in table {
            if value.is_table() {
                continue; // other sections ([check], ...) belong to other readers
            }
            if !ROBOT_KEYS.contains(&key.as_str()) {
                return Err(ConfigError::Toml {
                    path,
                    reason: format!(
                        "unknown robot parameter {key:?} (known: {})",
                        ROBOT_KEYS.join(", ")
                    ),
                });
            }
            let text = match value {
                toml::Value::String(s) => s,
                other => other.to_string(),
            };
            if (key.ends_with("_joint") || key.ends_with("_frame")) && text.trim().is_empty() {
                return Err(ConfigError::Toml {
                    path,
                    reason: format!("{key} is empty"),
                });
            }
            self.values.insert(key, (text, source.clone()));
        }
        Ok(())
    }

    /// Adds every value of `other`; they replace earlier values.
    pub fn extend(&mut self, other: &RawParams) {
        self.looked_in.extend(other.looked_in.iter().cloned());
        for (key, value) in &other.values {
            self.values.insert(key.clone(), value.clone());
        }
    }

    /// The trimmed text of `key`, if given.
    pub fn text(&self, key: &str) -> Option<String> {
        self.values
            .get(key)
            .map(|(value, _)| value.trim().to_string())
    }

    /// `options` completed with the frames and joints these parameters
    /// give (the options' own values win).
    pub fn select_options(
        &self,
        options: &crate::input::SelectOptions,
    ) -> crate::input::SelectOptions {
        crate::input::SelectOptions {
            tf_parent_frame: options
                .tf_parent_frame
                .clone()
                .or_else(|| self.text("ground_truth_parent_frame")),
            tf_child_frame: options
                .tf_child_frame
                .clone()
                .or_else(|| self.text("ground_truth_child_frame")),
            odom_frame: options
                .odom_frame
                .clone()
                .or_else(|| self.text("odom_frame")),
            joints_named: options.joints_named
                || (self.text("left_joint").is_some() && self.text("right_joint").is_some()),
            ..options.clone()
        }
    }

    /// Validates the values into [`RobotParams`]. `ticks_per_rev` is the
    /// given one, or, where the encoders report wheel angles rather than
    /// counts (`JointState`), `angle_counts_per_rev`.
    pub fn resolve(&self, angle_counts_per_rev: Option<f64>) -> Result<RobotParams> {
        let text = |key: &str| {
            self.values
                .get(key)
                .map(|(value, _)| value.trim().to_string())
        };
        Ok(RobotParams {
            wheelbase_m: self.positive("wheelbase_m")?,
            wheel_diameter_m: self.positive("wheel_diameter_m")?,
            ticks_per_rev: match angle_counts_per_rev {
                Some(counts) => counts,
                None => self.positive("ticks_per_rev")?,
            },
            square_side_m: self.optional_positive("square_side_m")?,
            counter_bits: match angle_counts_per_rev {
                Some(_) => None,
                None => self.counter_bits()?,
            },
            ros2: Ros2Params {
                left_joint: text("left_joint"),
                right_joint: text("right_joint"),
                ground_truth_parent_frame: text("ground_truth_parent_frame"),
                ground_truth_child_frame: text("ground_truth_child_frame"),
                odom_frame: text("odom_frame"),
                multipliers: ControllerMultipliers {
                    wheel_separation: self.multiplier("wheel_separation_multiplier")?,
                    left_wheel_radius: self.multiplier("left_wheel_radius_multiplier")?,
                    right_wheel_radius: self.multiplier("right_wheel_radius_multiplier")?,
                },
            },
            sources: self
                .values
                .iter()
                .map(|(key, (_, source))| (key.clone(), source.to_string()))
                .collect(),
        })
    }

    fn number(&self, key: &'static str) -> Result<Option<(f64, &(String, Source))>> {
        let Some(entry) = self.values.get(key) else {
            return Ok(None);
        };
        let value: f64 = entry
            .0
            .trim()
            .parse()
            .map_err(|_| self.invalid(key, "not a number"))?;
        if !value.is_finite() {
            return Err(self.invalid(key, "not a finite number"));
        }
        Ok(Some((value, entry)))
    }

    fn optional_positive(&self, key: &'static str) -> Result<Option<f64>> {
        match self.number(key)? {
            Some((value, _)) if value <= 0.0 => Err(self.invalid(key, "must be positive")),
            other => Ok(other.map(|(value, _)| value)),
        }
    }

    fn positive(&self, key: &'static str) -> Result<f64> {
        self.optional_positive(key)?
            .ok_or_else(|| ConfigError::Missing {
                key,
                looked_in: if self.looked_in.is_empty() {
                    "no metadata record umbmark.robot and no --robot file".to_string()
                } else {
                    self.looked_in.join("; ")
                },
            })
    }

    fn multiplier(&self, key: &'static str) -> Result<f64> {
        Ok(self.optional_positive(key)?.unwrap_or(1.0))
    }

    fn counter_bits(&self) -> Result<Option<u32>> {
        let key = "counter_bits";
        match self.number(key)? {
            None => Ok(None),
            Some((value, _)) if value.fract() == 0.0 && (2.0..=64.0).contains(&value) => {
                Ok(Some(value as u32))
            }
            Some(_) => Err(self.invalid(key, "must be a whole number of bits from 2 to 64")),
        }
    }

    fn invalid(&self, key: &str, reason: &str) -> ConfigError {
        let (value, origin) = self.values[key].clone();
        ConfigError::Invalid {
            key: key.to_string(),
            value,
            origin: origin.to_string(),
            reason: reason.to_string(),
        }
    }
}

impl RobotParams {
    /// What reading needs of these parameters: the wheel joints, the TF
    /// frames (those chosen for a TF ground truth, else the configured
    /// ones), the odometry frame, and the wheels the controller ran with.
    pub fn decode_options(
        &self,
        tf_frames: Option<&crate::input::TfFrames>,
    ) -> crate::input::DecodeOptions {
        let defaults = crate::input::DecodeOptions::default();
        let frames = tf_frames.cloned();
        let m = self.ros2.multipliers;
        let radius_m = 0.5 * self.wheel_diameter_m;
        crate::input::DecodeOptions {
            left_joint: self.ros2.left_joint.clone(),
            right_joint: self.ros2.right_joint.clone(),
            tf_parent_frame: frames
                .as_ref()
                .map(|f| f.parent.clone())
                .or_else(|| self.ros2.ground_truth_parent_frame.clone())
                .unwrap_or(defaults.tf_parent_frame),
            tf_child_frame: frames
                .map(|f| f.child)
                .or_else(|| self.ros2.ground_truth_child_frame.clone())
                .unwrap_or(defaults.tf_child_frame),
            odom_frame: self.ros2.odom_frame.clone().unwrap_or(defaults.odom_frame),
            controller: Some(crate::input::ControllerWheels {
                separation_m: self.wheelbase_m * m.wheel_separation,
                left_radius_m: radius_m * m.left_wheel_radius,
                right_radius_m: radius_m * m.right_wheel_radius,
            }),
        }
    }

    /// The key/value strings of a `umbmark.robot` metadata record.
    pub fn to_metadata(&self) -> BTreeMap<String, String> {
        let mut values = BTreeMap::from([
            ("wheelbase_m".to_string(), self.wheelbase_m.to_string()),
            (
                "wheel_diameter_m".to_string(),
                self.wheel_diameter_m.to_string(),
            ),
            ("ticks_per_rev".to_string(), self.ticks_per_rev.to_string()),
        ]);
        if let Some(side) = self.square_side_m {
            values.insert("square_side_m".to_string(), side.to_string());
        }
        if let Some(bits) = self.counter_bits {
            values.insert("counter_bits".to_string(), bits.to_string());
        }
        values
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metadata(pairs: &[(&str, &str)]) -> BTreeMap<String, String> {
        pairs
            .iter()
            .map(|(k, v)| (k.to_string(), v.to_string()))
            .collect()
    }

    const GOOD: &[(&str, &str)] = &[
        ("wheelbase_m", "0.34"),
        ("wheel_diameter_m", "0.15"),
        ("ticks_per_rev", "4096"),
        ("square_side_m", "4"),
    ];

    #[test]
    fn toml_overrides_metadata_key_by_key() {
        let mut raw = RawParams::default();
        raw.add_metadata("run.mcap".into(), &metadata(GOOD));
        raw.add_toml(
            "robot.toml".into(),
            "wheelbase_m = 0.336\ncounter_bits = \"16\"\n",
        )
        .unwrap();
        let params = raw.resolve(None).unwrap();
        assert_eq!(params.wheelbase_m, 0.336);
        assert_eq!(params.wheel_diameter_m, 0.15);
        assert_eq!(params.counter_bits, Some(16));
        assert_eq!(params.square_side_m, Some(4.0));
    }

    #[test]
    fn round_trips_through_metadata() {
        let mut raw = RawParams::default();
        raw.add_metadata("run.mcap".into(), &metadata(GOOD));
        let params = raw.resolve(None).unwrap();
        let mut again = RawParams::default();
        again.add_metadata("copy.mcap".into(), &params.to_metadata());
        assert_eq!(again.resolve(None).unwrap(), params);
    }

    #[test]
    fn errors_name_the_key_and_where_it_was_read() {
        let mut raw = RawParams::default();
        raw.add_metadata(
            "run.mcap".into(),
            &metadata(&[("wheelbase_m", "0.34m"), ("wheel_diameter_m", "0.15")]),
        );
        let message = raw.resolve(None).unwrap_err().to_string();
        assert!(message.contains("wheelbase_m"), "{message}");
        assert!(
            message.contains("metadata record umbmark.robot of run.mcap"),
            "{message}"
        );
        assert!(message.contains("not a number"), "{message}");

        let mut raw = RawParams::default();
        raw.add_metadata("run.mcap".into(), &metadata(GOOD));
        raw.add_toml("robot.toml".into(), "wheel_diameter_m = -0.15")
            .unwrap();
        let message = raw.resolve(None).unwrap_err().to_string();
        assert!(message.contains("wheel_diameter_m"), "{message}");
        assert!(message.contains("TOML file robot.toml"), "{message}");
        assert!(message.contains("positive"), "{message}");
    }

    #[test]
    fn a_missing_key_says_where_it_was_looked_for() {
        let mut raw = RawParams::default();
        raw.add_metadata("run.mcap".into(), &metadata(&GOOD[..2]));
        let message = raw.resolve(None).unwrap_err().to_string();
        assert!(
            message.contains("missing robot parameter ticks_per_rev"),
            "{message}"
        );
        assert!(message.contains("run.mcap"), "{message}");
    }

    #[test]
    fn unknown_toml_keys_and_bad_toml_are_refused() {
        let mut raw = RawParams::default();
        let message = raw
            .add_toml("robot.toml".into(), "wheel_base_m = 0.3")
            .unwrap_err()
            .to_string();
        assert!(message.contains("wheel_base_m"), "{message}");
        assert!(raw.add_toml("robot.toml".into(), "wheelbase_m = ").is_err());
    }

    #[test]
    fn counter_bits_must_be_a_whole_number_of_bits() {
        for bad in ["0", "1.5", "65", "x"] {
            let mut raw = RawParams::default();
            let mut values = metadata(GOOD);
            values.insert("counter_bits".into(), bad.into());
            raw.add_metadata("run.mcap".into(), &values);
            assert!(raw.resolve(None).is_err(), "counter_bits = {bad}");
        }
    }
}
