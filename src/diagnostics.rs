//! What a user is told besides the figures: the warnings of a run and why a
//! stretch of motion is not a lap, as types. Each has a stable `code` for
//! machines and a `Display` for people; reports carry both as a [`Notice`].
//!
//! In: what the stages found. Out: [`Warning`]s and [`SkipReason`]s, and
//! their [`Notice`]s for report.json, the summaries and stderr.

use std::{fmt, path::PathBuf};

use crate::{calibrate::umbmark::Direction, input::Cut, input::clean::CleanProblem};

/// A diagnostic: a stable code, and a message from its `Display`.
pub trait Diagnostic: fmt::Display {
    /// The stable code, in snake case; it never changes with the wording.
    fn code(&self) -> &'static str;

    /// The diagnostic as reports carry it.
    fn notice(&self) -> Notice {
        Notice {
            code: self.code().to_string(),
            message: self.to_string(),
        }
    }
}

/// A diagnostic as reports carry it: `{"code": …, "message": …}`. Reports
/// of schema version 1 held the message alone; it reads as code
/// [`Notice::UNCODED`].
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct Notice {
    /// The stable code.
    pub code: String,
    /// What a person reads.
    pub message: String,
}

impl Notice {
    /// The code of a notice read from a report that had none.
    pub const UNCODED: &'static str = "uncoded";
}

impl fmt::Display for Notice {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(&self.message)
    }
}

impl<'de> serde::Deserialize<'de> for Notice {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        #[derive(serde::Deserialize)]
        #[serde(untagged)]
        enum Either {
            Coded { code: String, message: String },
            Plain(String),
        }
        Ok(match Either::deserialize(deserializer)? {
            Either::Coded { code, message } => Notice { code, message },
            Either::Plain(message) => Notice {
                code: Notice::UNCODED.to_string(),
                message,
            },
        })
    }
}

/// Something the user of a calibrated run should know.
#[derive(Debug, Clone, PartialEq)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum Warning {
    /// A recording ends early: its tail could not be read.
    Cut(Cut),
    /// A chunk of a recording could not be read and was skipped.
    CorruptChunk(Cut),
    /// Cleaning the encoder stream dropped or repaired samples.
    Encoders {
        input: PathBuf,
        /// What was dropped or repaired.
        problem: CleanProblem,
    },
    /// Ground-truth samples repeated the time of another and were dropped.
    TruthDuplicates { input: PathBuf, count: u64 },
    /// JointState messages without the wheel joints were skipped.
    JointStatesSkipped { input: PathBuf, count: u64 },
    /// The wheel travel was rebuilt (from velocities, or from a wheel
    /// controller's poses), not read as counts or angles.
    WheelsRebuilt {
        input: PathBuf,
        /// The wheel source's topic.
        topic: String,
        /// What it was rebuilt from.
        source: crate::input::WheelSource,
    },
    /// TF messages held no transform between the configured frames.
    TransformsUnresolved {
        input: PathBuf,
        count: u64,
        /// The parent frame.
        parent: String,
        /// The child frame.
        child: String,
    },
    /// Messages could not be decoded and were skipped.
    Undecodable {
        input: PathBuf,
        count: u64,
        /// Why the first could not.
        first: Option<String>,
    },
    /// A lap's counts did not stand still for the settling time at one of
    /// its ends.
    LapUnsettled {
        /// The lap's number in the run, from 1.
        lap: usize,
        input: PathBuf,
        /// The settling time, s.
        settle_s: f64,
        /// Unsettled before its start.
        start: bool,
        /// Unsettled after its end.
        end: bool,
    },
    /// The side L was not given and was estimated from the legs.
    SideEstimated {
        /// How many legs.
        legs: usize,
        /// The estimate, m.
        side_m: f64,
    },
    /// Fewer than the paper's five laps in a direction.
    FewLaps {
        direction: Direction,
        /// How many laps it has.
        count: usize,
    },
    /// Measured returns without headings for every row.
    HeadingsNotMeasured { returns: PathBuf },
}

impl Diagnostic for Warning {
    fn code(&self) -> &'static str {
        match self {
            Warning::Cut(_) => "recording_cut",
            Warning::CorruptChunk(_) => "chunk_corrupt",
            Warning::Encoders { problem, .. } => problem.code(),
            Warning::TruthDuplicates { .. } => "ground_truth_duplicates",
            Warning::JointStatesSkipped { .. } => "joint_states_skipped",
            Warning::WheelsRebuilt { .. } => "wheels_rebuilt",
            Warning::TransformsUnresolved { .. } => "transforms_unresolved",
            Warning::Undecodable { .. } => "messages_undecodable",
            Warning::LapUnsettled { .. } => "lap_unsettled",
            Warning::SideEstimated { .. } => "square_side_estimated",
            Warning::FewLaps { .. } => "few_laps",
            Warning::HeadingsNotMeasured { .. } => "headings_not_measured",
        }
    }
}

impl fmt::Display for Warning {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Warning::Cut(cut) | Warning::CorruptChunk(cut) => write!(
                f,
                "{} at byte {}: {}; the laps before and after it are used",
                cut.file.display(),
                cut.offset,
                cut.reason
            ),
            Warning::Encoders { input, problem } => write!(f, "{}: {problem}", input.display()),
            Warning::TruthDuplicates { input, count } => write!(
                f,
                "{}: {count} ground-truth samples repeated the time of another and were dropped",
                input.display()
            ),
            Warning::JointStatesSkipped { input, count } => write!(
                f,
                "{}: {count} JointState messages lacked a wheel joint or had name and position of different lengths, and were skipped",
                input.display()
            ),
            Warning::WheelsRebuilt {
                input,
                topic,
                source,
            } => write!(
                f,
                "{}: the wheel travel comes from {topic}, {source}: {}",
                input.display(),
                match source {
                    crate::input::WheelSource::JointVelocities => {
                        "less exact than positions (the integration lags the motion by half a sample period, which moves the dead-reckoned path and its return by a fraction of a sample's travel)"
                    }
                    crate::input::WheelSource::ControllerOdometry => {
                        "exact when the controller published every update and ran with the wheelbase, wheel diameter and multipliers of the --robot file; approximate when it published less often (each interval is taken as one arc)"
                    }
                    _ => "",
                }
            ),
            Warning::TransformsUnresolved {
                input,
                count,
                parent,
                child,
            } => write!(
                f,
                "{}: {count} TF lookups from {parent} to {child} could not be made (a link without a sample before the time, or its samples more than 10 s apart)",
                input.display()
            ),
            Warning::Undecodable {
                input,
                count,
                first,
            } => write!(
                f,
                "{}: {count} messages could not be decoded and were skipped; the first: {}",
                input.display(),
                first.as_deref().unwrap_or("?")
            ),
            Warning::LapUnsettled {
                lap,
                input,
                settle_s,
                start,
                end,
            } => {
                let sides = match (start, end) {
                    (true, true) => "before its start and after its end",
                    (true, false) => "before its start",
                    _ => "after its end",
                };
                write!(
                    f,
                    "lap {lap} ({}): the counts did not stand still for {settle_s} s {sides} (a wheel dithering at rest, or the recording starting or ending in motion); the boundary is where the stillness began",
                    input.display()
                )
            }
            Warning::SideEstimated { legs, side_m } => write!(
                f,
                "square_side_m is not given; estimated from the odometry's {legs} legs: {side_m:.4} m"
            ),
            Warning::FewLaps { direction, count } => write!(
                f,
                "only {count} {direction} lap{} (UMBmark asks for 5 in each direction)",
                if *count == 1 { "" } else { "s" }
            ),
            Warning::HeadingsNotMeasured { returns } => write!(
                f,
                "{} has no theta_rad for every row: the headings' figures (mean eps_theta) are not known",
                returns.display()
            ),
        }
    }
}

/// Where a lap's rest pose could not be taken from the ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum TruthGap {
    /// The ground truth starts after the lap's start.
    StartsAfter,
    /// The ground truth ends before the lap's end.
    EndsBefore,
    /// The nearest sample is further away than the largest gap.
    TooFar {
        /// How far it is, s.
        gap_s: f64,
        /// The largest gap, s.
        limit_s: f64,
    },
}

impl fmt::Display for TruthGap {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            TruthGap::StartsAfter => f.write_str("the ground truth starts after it"),
            TruthGap::EndsBefore => f.write_str("the ground truth ends before it"),
            TruthGap::TooFar { gap_s, limit_s } => write!(
                f,
                "the nearest ground truth is {gap_s:.3} s away (limit {limit_s:.3} s)"
            ),
        }
    }
}

/// Why a stretch of motion is not a lap, or a lap could not be measured.
#[derive(Debug, Clone, PartialEq)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum SkipReason {
    /// More legs and turns than a lap without the square closing.
    TooMuchMotion {
        /// How many legs and turns.
        motions: usize,
    },
    /// A turn where a leg was expected.
    TurnForLeg {
        /// The turn, deg.
        turn_deg: f64,
        /// Which motion of the lap, from 1.
        motion: usize,
    },
    /// Two legs without a turn between them.
    LegForTurn {
        /// Which motion of the lap, from 1.
        motion: usize,
    },
    /// A leg that is not about L long.
    LegLength {
        /// Which leg, from 1.
        leg: usize,
        /// Its length, m.
        length_m: f64,
        /// The length expected, m.
        expected_m: f64,
    },
    /// A turn the other way than the first.
    TurnAgainst {
        /// Which turn, from 1.
        turn: usize,
        /// The turn, deg.
        turn_deg: f64,
    },
    /// A turn that is not about 90 deg.
    TurnAngle {
        /// Which turn, from 1.
        turn: usize,
        /// The turn, deg.
        turn_deg: f64,
    },
    /// Four legs and turns whose odometry does not return to the start.
    NotClosed {
        /// How far from the start the odometry ends, m.
        gap_m: f64,
    },
    /// The recording ends while the robot moves.
    EndsInMotion,
    /// The recording ends before a lap is complete.
    EndsEarly,
    /// A lap without ground truth at one of its ends.
    NoTruth {
        direction: Direction,
        /// At its end (else at its start).
        at_end: bool,
        /// What is missing.
        gap: TruthGap,
    },
    /// A lap whose ground truth hardly moves.
    TruthStill {
        direction: Direction,
        /// The most the ground truth moved from the start, m.
        moved_m: f64,
        /// The mean leg of the odometry, m.
        leg_m: f64,
    },
    /// A lap whose samples could not be kept for the later stages.
    NotKept {
        direction: Direction,
        /// What the file system said.
        error: String,
    },
}

impl Diagnostic for SkipReason {
    fn code(&self) -> &'static str {
        match self {
            SkipReason::TooMuchMotion { .. } => "more_than_a_lap",
            SkipReason::TurnForLeg { .. } => "turn_where_leg_expected",
            SkipReason::LegForTurn { .. } => "leg_where_turn_expected",
            SkipReason::LegLength { .. } => "leg_length",
            SkipReason::TurnAgainst { .. } => "turn_other_way",
            SkipReason::TurnAngle { .. } => "turn_angle",
            SkipReason::NotClosed { .. } => "lap_not_closed",
            SkipReason::EndsInMotion => "ends_in_motion",
            SkipReason::EndsEarly => "ends_before_lap",
            SkipReason::NoTruth { .. } => "no_ground_truth",
            SkipReason::TruthStill { .. } => "ground_truth_still",
            SkipReason::NotKept { .. } => "samples_not_kept",
        }
    }
}

impl fmt::Display for SkipReason {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SkipReason::TooMuchMotion { motions } => write!(
                f,
                "more motion than one lap: {motions} legs and turns without closing the square"
            ),
            SkipReason::TurnForLeg { turn_deg, motion } => write!(
                f,
                "a turn of {turn_deg:.1} deg where a leg was expected (motion {motion} of the lap)"
            ),
            SkipReason::LegForTurn { motion } => write!(
                f,
                "two legs without a turn between them (motion {motion} of the lap)"
            ),
            SkipReason::LegLength {
                leg,
                length_m,
                expected_m,
            } => write!(
                f,
                "leg {leg} is {length_m:.3} m long, not about {expected_m:.3} m"
            ),
            SkipReason::TurnAgainst { turn, turn_deg } => {
                write!(f, "turn {turn} goes the other way ({turn_deg:.1} deg)")
            }
            SkipReason::TurnAngle { turn, turn_deg } => {
                write!(f, "turn {turn} is {turn_deg:.1} deg, not about 90 deg")
            }
            SkipReason::NotClosed { gap_m } => write!(
                f,
                "four legs and turns that do not close: the odometry ends {gap_m:.3} m from the start"
            ),
            SkipReason::EndsInMotion => {
                f.write_str("the recording ends while the robot moves, before the lap is complete")
            }
            SkipReason::EndsEarly => f.write_str("the recording ends before the lap is complete"),
            SkipReason::NoTruth {
                direction,
                at_end,
                gap,
            } => write!(
                f,
                "{direction} lap: at its {}, {gap}",
                if *at_end { "end" } else { "start" }
            ),
            SkipReason::TruthStill {
                direction,
                moved_m,
                leg_m,
            } => write!(
                f,
                "{direction} lap: the ground truth hardly moves ({moved_m:.3} m at most) while the odometry drives legs of {leg_m:.3} m"
            ),
            SkipReason::NotKept { direction, error } => {
                write!(f, "{direction} lap: cannot keep its samples: {error}")
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::input::clean::CleanProblem;

    /// One of every warning and skip reason.
    fn every_notice() -> Vec<Notice> {
        let input = PathBuf::from("run.mcap");
        let cut = Cut {
            file: input.clone(),
            offset: 7,
            reason: "cut".into(),
        };
        let encoders = |problem| Warning::Encoders {
            input: input.clone(),
            problem,
        };
        let warnings = [
            Warning::Cut(cut.clone()),
            Warning::CorruptChunk(cut),
            encoders(CleanProblem::Reordered(1)),
            encoders(CleanProblem::Duplicates(1)),
            encoders(CleanProblem::Conflicting(1)),
            encoders(CleanProblem::TooLate(1)),
            encoders(CleanProblem::Glitches {
                count: 1,
                first: Vec::new(),
            }),
            Warning::TruthDuplicates {
                input: input.clone(),
                count: 1,
            },
            Warning::JointStatesSkipped {
                input: input.clone(),
                count: 1,
            },
            Warning::WheelsRebuilt {
                input: input.clone(),
                topic: "/joint_states".into(),
                source: crate::input::WheelSource::JointVelocities,
            },
            Warning::TransformsUnresolved {
                input: input.clone(),
                count: 1,
                parent: "odom".into(),
                child: "base_link".into(),
            },
            Warning::Undecodable {
                input: input.clone(),
                count: 1,
                first: None,
            },
            Warning::LapUnsettled {
                lap: 1,
                input,
                settle_s: 0.15,
                start: true,
                end: false,
            },
            Warning::SideEstimated {
                legs: 4,
                side_m: 4.0,
            },
            Warning::FewLaps {
                direction: Direction::Cw,
                count: 1,
            },
            Warning::HeadingsNotMeasured {
                returns: "returns.csv".into(),
            },
        ];
        let direction = Direction::Ccw;
        let reasons = [
            SkipReason::TooMuchMotion { motions: 9 },
            SkipReason::TurnForLeg {
                turn_deg: 90.0,
                motion: 1,
            },
            SkipReason::LegForTurn { motion: 2 },
            SkipReason::LegLength {
                leg: 1,
                length_m: 1.0,
                expected_m: 4.0,
            },
            SkipReason::TurnAgainst {
                turn: 2,
                turn_deg: 90.0,
            },
            SkipReason::TurnAngle {
                turn: 1,
                turn_deg: 60.0,
            },
            SkipReason::NotClosed { gap_m: 1.0 },
            SkipReason::EndsInMotion,
            SkipReason::EndsEarly,
            SkipReason::NoTruth {
                direction,
                at_end: true,
                gap: TruthGap::EndsBefore,
            },
            SkipReason::TruthStill {
                direction,
                moved_m: 0.0,
                leg_m: 4.0,
            },
            SkipReason::NotKept {
                direction,
                error: "disk full".into(),
            },
        ];
        let mut notices: Vec<Notice> = warnings.iter().map(Diagnostic::notice).collect();
        notices.extend(reasons.iter().map(Diagnostic::notice));
        notices
    }

    #[test]
    fn codes_are_unique_and_listed_in_the_readme() {
        let readme = include_str!("../README.md");
        let notices = every_notice();
        let mut codes: Vec<&str> = notices.iter().map(|n| n.code.as_str()).collect();
        for code in &codes {
            assert!(readme.contains(&format!("`{code}`")), "README lacks {code}");
        }
        codes.sort_unstable();
        let count = codes.len();
        codes.dedup();
        assert_eq!(codes.len(), count, "a code is used twice");
    }

    #[test]
    fn messages_say_what_happened() {
        for notice in every_notice() {
            assert!(notice.message.len() > 15, "{notice:?}");
        }
        let lap = Warning::FewLaps {
            direction: Direction::Cw,
            count: 1,
        };
        assert_eq!(
            lap.to_string(),
            "only 1 cw lap (UMBmark asks for 5 in each direction)"
        );
    }
}
