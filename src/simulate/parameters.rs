//! The simulator's parameters, defined once: [`SimConfig`] (the TOML
//! table), [`PARAMETERS`] (key, documentation, kind and range of each, from
//! which the command line makes its flags) and the lap program.
//!
//! In: TOML values or flags. Out: a checked [`SimConfig`] and its laps.

use std::fmt;

use crate::calibrate::umbmark::Direction;

/// One lap of the program.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct LapSpec {
    /// Direction of the lap.
    pub direction: Direction,
    /// Whether 10 bumps lie under the inside wheel on the first leg.
    #[serde(default)]
    pub bumps: bool,
}

/// Parses a lap program such as `5cw,5ccw` or `cw,ccw,2cw+bumps`; `none`
/// is no lap (a recording of ordinary driving alone, with `drive_s`).
pub fn parse_laps(program: &str) -> Result<Vec<LapSpec>, String> {
    let mut laps = Vec::new();
    for item in program
        .split(',')
        .map(str::trim)
        .filter(|s| !s.is_empty() && *s != "none")
    {
        let (body, bumps) = match item.strip_suffix("+bumps") {
            Some(body) => (body, true),
            None => (item, false),
        };
        let digits = body.chars().take_while(char::is_ascii_digit).count();
        let count = if digits == 0 {
            1
        } else {
            body[..digits]
                .parse::<usize>()
                .map_err(|e| format!("{item:?}: {e}"))?
        };
        let direction = match &body[digits..] {
            "cw" => Direction::Cw,
            "ccw" => Direction::Ccw,
            other => {
                return Err(format!(
                    "{item:?}: expected cw or ccw, optionally with a count and +bumps, got {other:?}"
                ));
            }
        };
        laps.extend(std::iter::repeat_n(LapSpec { direction, bumps }, count));
    }
    if laps.is_empty() && program.trim() != "none" {
        return Err("the lap program is empty (`none` drives no lap)".to_string());
    }
    Ok(laps)
}

/// Defines the simulator's parameters once: [`SimConfig`] (its fields,
/// documented, and their defaults) and [`PARAMETERS`], from which the
/// command line makes a flag for each.
macro_rules! sim_parameters {
    ($( $(#[doc = $doc:literal])+ $name:ident : $ty:ty = $default:expr ; $range:ident, )*) => {
        /// Everything the simulator needs. Every field has a default, so a
        /// TOML file may set any subset.
        #[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
        #[serde(default, deny_unknown_fields)]
        pub struct SimConfig {
            $( $(#[doc = $doc])+ pub $name: $ty, )*
        }

        impl Default for SimConfig {
            fn default() -> Self {
                Self { $( $name: $default, )* }
            }
        }

        impl SimConfig {
            /// Each parameter's value as a number, in the order of
            /// [`PARAMETERS`] (`None` for those that are not numbers, or unset).
            fn numbers(&self) -> Vec<Option<f64>> {
                vec![$( HasKind::number(&self.$name), )*]
            }
        }

        /// Every parameter of [`SimConfig`]: its key (the TOML key, and
        /// the flag with dashes), what it is, how it is written and the
        /// values it may take.
        pub const PARAMETERS: &[Parameter] = &[
            $( Parameter {
                key: stringify!($name),
                help: concat!($($doc),+),
                kind: <$ty as HasKind>::KIND,
                range: Range::$range,
            }, )*
        ];
    };
}

/// How a simulator parameter is written on the command line.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ParameterKind {
    /// A number.
    Number,
    /// A whole number.
    Integer,
    /// Text.
    Text,
    /// A switch: present means true.
    Switch,
    /// A pose: `x,y,heading` (m, m, rad).
    Pose,
}

/// One parameter of the simulator.
#[derive(Debug, Clone, Copy)]
pub struct Parameter {
    /// The TOML key; the flag is `--` and the key with dashes.
    pub key: &'static str,
    /// What it is (the field's documentation).
    pub help: &'static str,
    /// How it is written.
    pub kind: ParameterKind,
    /// The values it may take.
    pub range: Range,
}

impl Parameter {
    /// Whether `value` is in the parameter's range.
    pub fn check(&self, value: f64) -> Result<(), SimError> {
        if self.range.contains(value) {
            Ok(())
        } else {
            Err(SimError::OutOfRange {
                key: self.key,
                value,
                range: self.range,
            })
        }
    }
}

/// The values a numeric parameter may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// Any value its type holds.
    Any,
    /// A finite number > 0.
    Positive,
    /// A finite number >= 0.
    NonNegative,
    /// A share of a period: from 0 to less than 1.
    Phase,
    /// A counter width: 2 to 63 bits.
    Bits,
}

impl Range {
    /// Whether `value` is in the range.
    pub fn contains(self, value: f64) -> bool {
        match self {
            Range::Any => true,
            Range::Positive => value.is_finite() && value > 0.0,
            Range::NonNegative => value.is_finite() && value >= 0.0,
            Range::Phase => (0.0..1.0).contains(&value),
            Range::Bits => (2.0..=63.0).contains(&value),
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Range::Any => "any value",
            Range::Positive => "a positive number",
            Range::NonNegative => "zero or positive",
            Range::Phase => "from 0 to less than 1",
            Range::Bits => "from 2 to 63",
        })
    }
}

/// Why a configuration cannot be simulated.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum SimError {
    /// A parameter is out of its range.
    #[error("{key} must be {range}, got {value}")]
    OutOfRange {
        key: &'static str,
        value: f64,
        range: Range,
    },
    /// The lap program cannot be read.
    #[error("laps = {program:?}: {reason}")]
    Laps {
        /// The program.
        program: String,
        reason: String,
    },
}

trait HasKind {
    const KIND: ParameterKind;
    fn number(&self) -> Option<f64>;
}

macro_rules! kinds {
    ($($ty:ty => $kind:ident, |$v:ident| $number:expr;)*) => {
        $(impl HasKind for $ty {
            const KIND: ParameterKind = ParameterKind::$kind;
            fn number(&self) -> Option<f64> {
                let $v = self;
                $number
            }
        })*
    };
}

kinds!(
    f64 => Number, |v| Some(*v);
    Option<f64> => Number, |v| *v;
    i64 => Integer, |v| Some(*v as f64);
    u64 => Integer, |v| Some(*v as f64);
    Option<u32> => Integer, |v| v.map(f64::from);
    String => Text, |_v| None;
    bool => Switch, |_v| None;
    [f64; 3] => Pose, |_v| None;
);

/// Validates a configuration and returns the laps it drives.
pub(super) fn check(config: &SimConfig) -> Result<Vec<LapSpec>, SimError> {
    for (parameter, value) in PARAMETERS.iter().zip(config.numbers()) {
        if let Some(value) = value {
            parameter.check(value)?;
        }
    }
    let laps = parse_laps(&config.laps).map_err(|reason| SimError::Laps {
        program: config.laps.clone(),
        reason,
    })?;
    if laps.is_empty() && config.drive_s <= 0.0 {
        return Err(SimError::Laps {
            program: config.laps.clone(),
            reason: "no lap and no ordinary driving (drive_s) leave nothing to drive".to_string(),
        });
    }
    Ok(laps)
}

sim_parameters! {
    /// Nominal wheelbase b, m.
    wheelbase_m: f64 = 0.34; Positive,
    /// Nominal wheel diameter D, m.
    wheel_diameter_m: f64 = 0.15; Positive,
    /// Encoder counts per wheel revolution.
    ticks_per_rev: f64 = 8192.0; Positive,
    /// Side L of the square, m.
    square_side_m: f64 = 4.0; Positive,
    /// Width of the encoder counters in bits; counts wrap modulo `2^bits`.
    counter_bits: Option<u32> = None; Bits,
    /// Count of both encoders at the start.
    initial_ticks: i64 = 0; Any,
    /// True `E_d = D_R / D_L`.
    e_d: f64 = 1.0; Positive,
    /// True `E_b = b_actual / b_nominal`.
    e_b: f64 = 1.0; Positive,
    /// True scale error `E_s = (D_R + D_L) / 2 / D_nominal`.
    e_s: f64 = 1.0; Positive,
    /// The laps, e.g. `5cw,5ccw` or `cw,ccw+bumps`, or `none`.
    laps: String = "5cw,5ccw".to_string(); Any,
    /// Ordinary driving after the laps, s: random straights (some in
    /// reverse), arcs both ways, turns on the spot and stops, with the
    /// slips of legs (straights, arcs) and turns.
    drive_s: f64 = 0.0; NonNegative,
    /// Half way through the ordinary driving, the robot is carried 1 m
    /// aside (the wheels stand still, the ground truth moves).
    drive_carry: bool = false; Any,
    /// Half way through the ordinary driving, the ground truth jumps by
    /// this much to the side and keeps the offset (a localiser's
    /// correction), m.
    drive_jump_m: f64 = 0.0; NonNegative,
    /// A third of the way through the ordinary driving, the ground truth
    /// is missing for this long (a tracker that lost the robot), s.
    drive_truth_gap_s: f64 = 0.0; NonNegative,
    /// Cruise speed on the legs, m/s.
    speed_mps: f64 = 0.5; Positive,
    /// Cruise turn rate at the corners, deg/s.
    turn_rate_dps: f64 = 60.0; Positive,
    /// Acceleration of each wheel, m/s^2.
    accel_mps2: f64 = 0.5; Positive,
    /// Encoder sample rate, Hz.
    encoder_hz: f64 = 100.0; Positive,
    /// Ground-truth sample rate, Hz.
    ground_truth_hz: f64 = 30.0; Positive,
    /// Standard deviation of the ground truth's position noise, m.
    ground_truth_noise_m: f64 = 0.0; NonNegative,
    /// Standard deviation of the ground truth's heading noise, rad.
    ground_truth_noise_rad: f64 = 0.0; NonNegative,
    /// Relative standard deviation of each wheel's true travel per leg (slip).
    slip_per_leg: f64 = 0.0; NonNegative,
    /// Relative standard deviation of each wheel's true travel per turn (slip).
    slip_per_turn: f64 = 0.0; NonNegative,
    /// Random wheel noise `k_r` of the per-wheel model: the variance of the
    /// right wheel's true travel about what its encoder counts grows by
    /// `k_r |ds|` (a random walk along the travel), m.
    wheel_noise_right_m: f64 = 0.0; NonNegative,
    /// Random wheel noise `k_l` of the left wheel, m.
    wheel_noise_left_m: f64 = 0.0; NonNegative,
    /// Ground progress lost by the wheel at each bump, m.
    bump_loss_m: f64 = 0.002; NonNegative,
    /// Pause at each corner, before and after the turn, s.
    corner_pause_s: f64 = 0.0; NonNegative,
    /// Rest after each lap (and after carrying), s.
    lap_pause_s: f64 = 2.0; NonNegative,
    /// Where in an encoder period each lap sets off, as a share of the
    /// period (0 to 1): motion then starts between two samples (and, as the
    /// motion's length is not a whole number of periods, stops between
    /// two). Unset: each lap sets off when the rest before it ends.
    motion_phase: Option<f64> = None; Phase,
    /// Carry the robot back to the start pose between laps (encoders stand still).
    carry_back: bool = false; Any,
    /// How long carrying takes, s.
    carry_s: f64 = 5.0; Positive,
    /// Where the ground truth's frame sits on the robot: x forward and y
    /// to the left of the wheel axle's centre (m), yaw (rad); the ground
    /// truth is `robot * offset` (a motion-capture body off the axle).
    truth_offset: [f64; 3] = [0.0, 0.0, 0.0]; Any,
    /// How far the two clocks are apart: the ground truth stamped t is the
    /// robot's pose at the encoders' time t + offset, s.
    truth_clock_offset_s: f64 = 0.0; Any,
    /// Start pose in the world frame: x (m), y (m), heading (rad).
    start_pose: [f64; 3] = [0.0, 0.0, 0.0]; Any,
    /// Time of the first sample, ns since the Unix epoch.
    start_time_ns: i64 = 1_767_225_600_000_000_000; Any, // 2026-01-01T00:00:00Z
    /// Seed of the random numbers.
    seed: u64 = 1; Any,
    /// The robot's id, written as `robot_id` in its `umbmark.robot` record
    /// (none when empty).
    robot_id: String = String::new(); Any,
}
