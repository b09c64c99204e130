//! Stage `assemble`: the recordings of one run put together. They must
//! describe one robot; their laps and skipped stretches are pooled, the
//! side L is taken or estimated, and a run without laps in a direction
//! stops here with why.
//!
//! In: the [`Recording`]s of a run. Out: [`Assembled`] laps, or the error
//! that ends the run (a run without laps in a direction is assembled, with
//! why it gives no UMBmark, for the drive-wide calibration).

use super::{
    CalibrateError, MeasuredLap, MeasuredReturns, Recording, Result, SkippedStretch, lap_sets,
};
use crate::{
    config::{self, RobotParams},
    diagnostics::Warning,
    laps::LapOptions,
    odometry::OdometryParams,
};

/// What a run is besides its laps: its recordings, its robot and square,
/// what was skipped and what the user should know.
#[derive(Debug, Clone)]
pub struct Run {
    /// The recordings, in the order given.
    pub recordings: Vec<Recording>,
    /// The robot's nominal parameters (of the first recording).
    pub robot: RobotParams,
    /// The side L used.
    pub square_side_m: f64,
    /// Whether L was estimated from the odometry's legs.
    pub square_side_estimated: bool,
    /// All skipped stretches.
    pub skipped: Vec<SkippedStretch>,
    /// The returns file that measured the laps, for a run without ground
    /// truth.
    pub measured_returns: Option<std::path::PathBuf>,
    /// What the user should know.
    pub warnings: Vec<Warning>,
}

/// The laps of a run, pooled from its recordings.
#[derive(Debug)]
pub struct Assembled {
    /// The run.
    pub run: Run,
    /// All laps, by recording order then start time.
    pub laps: Vec<MeasuredLap>,
    /// Why the laps give no UMBmark ([`CalibrateError::NoLaps`]): a
    /// direction without laps. The run may still be calibrated from the
    /// whole drive.
    pub no_umbmark: Option<CalibrateError>,
}

/// Pools the laps of `recordings` (at least one), which must be of one
/// robot; with `returns`, the rows measure the laps.
pub fn assemble(
    recordings: Vec<Recording>,
    returns: Option<&MeasuredReturns>,
) -> Result<Assembled> {
    let robot = one_robot(&recordings)?;
    let mut laps: Vec<MeasuredLap> = recordings
        .iter()
        .flat_map(|r| r.laps.iter().cloned())
        .collect();
    let skipped: Vec<SkippedStretch> = recordings
        .iter()
        .flat_map(|r| {
            r.skipped.iter().map(|s| SkippedStretch {
                input: r.input.path.clone(),
                stretch: s.clone(),
            })
        })
        .collect();
    let mut warnings: Vec<Warning> = recordings.iter().flat_map(recording_warnings).collect();
    warnings.extend(unsettled_laps(&recordings, &laps));
    let (square_side_m, square_side_estimated) = match robot.square_side_m {
        Some(side) => (side, false),
        None => {
            let mut legs: Vec<f64> = laps.iter().flat_map(|l| l.window.legs_m).collect();
            legs.sort_by(f64::total_cmp);
            // Without laps there is nothing to estimate L from; the run
            // stops below, without a figure made of NaN.
            let side = legs.get(legs.len() / 2).copied().unwrap_or(f64::NAN);
            if !legs.is_empty() {
                warnings.push(Warning::SideEstimated {
                    legs: legs.len(),
                    side_m: side,
                });
            }
            (side, true)
        }
    };
    if let Some(returns) = returns {
        returns.apply(&mut laps, square_side_m, OdometryParams::nominal(&robot))?;
        if !returns.headings_measured() {
            warnings.push(Warning::HeadingsNotMeasured {
                returns: returns.path.clone(),
            });
        }
    }
    let systematic = lap_sets(&laps, false);
    let mut no_umbmark = None;
    for (direction, laps_in) in systematic.iter() {
        if laps_in.is_empty() && no_umbmark.is_none() {
            wrong_side(&robot, &recordings)?;
            no_umbmark = Some(CalibrateError::NoLaps {
                direction,
                inputs: recordings
                    .iter()
                    .map(|r| r.input.path.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                skipped: skipped.len(),
                first_skipped: skipped.first().map(|s| s.stretch.reason.clone()),
                notes: warnings.clone(),
            });
        }
        if !laps_in.is_empty() && laps_in.len() < 5 {
            warnings.push(Warning::FewLaps {
                direction,
                count: laps_in.len(),
            });
        }
    }
    Ok(Assembled {
        run: Run {
            recordings,
            robot,
            square_side_m,
            square_side_estimated,
            skipped,
            measured_returns: returns.map(|r| r.path.clone()),
            warnings,
        },
        laps,
        no_umbmark,
    })
}

/// The robot of the first recording, which every other must share (the
/// side L aside: a later recording may leave it out).
fn one_robot(recordings: &[Recording]) -> Result<RobotParams> {
    let first = recordings.first().expect("a run has at least one input");
    let robot = first.robot.clone();
    for recording in &recordings[1..] {
        let same = RobotParams {
            square_side_m: robot.square_side_m,
            ..recording.robot.clone()
        } == robot;
        if !same {
            return Err(CalibrateError::MixedRobots {
                first: first.input.path.clone(),
                path: recording.input.path.clone(),
            });
        }
    }
    Ok(robot)
}

/// What reading `recording` lost or had to repair.
fn recording_warnings(recording: &Recording) -> Vec<Warning> {
    let input = || recording.input.path.clone();
    let stats = &recording.stats;
    let mut warnings: Vec<Warning> = stats.cut.iter().cloned().map(Warning::Cut).collect();
    warnings.extend(
        stats
            .corrupt_chunks
            .iter()
            .cloned()
            .map(Warning::CorruptChunk),
    );
    warnings.extend(
        recording
            .clean
            .problems()
            .into_iter()
            .map(|problem| Warning::Encoders {
                input: input(),
                problem,
            }),
    );
    if recording.truth_duplicates > 0 {
        warnings.push(Warning::TruthDuplicates {
            input: input(),
            count: recording.truth_duplicates,
        });
    }
    if stats.skipped_joint_states > 0 {
        warnings.push(Warning::JointStatesSkipped {
            input: input(),
            count: stats.skipped_joint_states,
        });
    }
    if let Some(source) = stats.wheel_source.filter(|s| !s.is_exact()) {
        warnings.push(Warning::WheelsRebuilt {
            input: input(),
            topic: recording.selection.encoders.topic.clone(),
            source,
        });
    }
    if stats.unresolved_transforms > 0 {
        let decode = recording
            .robot
            .decode_options(recording.selection.tf_frames.as_ref());
        warnings.push(Warning::TransformsUnresolved {
            input: input(),
            count: stats.unresolved_transforms,
            parent: decode.tf_parent_frame.to_string(),
            child: decode.tf_child_frame.to_string(),
        });
    }
    if stats.undecodable_messages > 0 {
        warnings.push(Warning::Undecodable {
            input: input(),
            count: stats.undecodable_messages,
            first: stats.first_undecodable.clone(),
        });
    }
    warnings
}

/// A warning for each lap whose counts did not stand still before its start
/// or after its end.
fn unsettled_laps(recordings: &[Recording], laps: &[MeasuredLap]) -> Vec<Warning> {
    let settle_s = |lap: &MeasuredLap| {
        recordings
            .iter()
            .find(|r| r.input.path == lap.source)
            .map_or(LapOptions::default().settle_s, |r| r.lap_options.settle_s)
    };
    laps.iter()
        .enumerate()
        .filter(|(_, lap)| !lap.window.settled.start || !lap.window.settled.end)
        .map(|(i, lap)| Warning::LapUnsettled {
            lap: i + 1,
            input: lap.source.clone(),
            settle_s: settle_s(lap),
            start: !lap.window.settled.start,
            end: !lap.window.settled.end,
        })
        .collect()
}

/// A side length L that the odometry's legs contradict (no lap is found,
/// and the legs it rejected are of one length far from L: a square of
/// another side) is a parameter error. Legs of many lengths are not a
/// square at all, and say nothing of L.
fn wrong_side(robot: &RobotParams, recordings: &[Recording]) -> Result<()> {
    let Some(side_m) = robot.square_side_m else {
        return Ok(());
    };
    let legs: Vec<f64> = recordings
        .iter()
        .flat_map(|r| r.rejected_legs_m.iter().copied())
        .collect();
    let Some((median, ratio)) = contradicted_side(side_m, legs.clone()) else {
        return Ok(());
    };
    Err(config::ConfigError::Invalid {
        key: "square_side_m".to_string(),
        value: side_m.to_string(),
        origin: robot
            .sources
            .get("square_side_m")
            .cloned()
            .unwrap_or_else(|| "the robot parameters".to_string()),
        reason: format!(
            "the odometry drove {} legs of one length, {median:.3} m (median), {ratio:.3} times L: a square of another side",
            legs.len()
        ),
    }
    .into())
}

/// The median leg and its ratio to `side_m`, when at least four legs are
/// of one length (their middle half within 20% of the median) and that
/// length is not within a factor 2 of `side_m`.
fn contradicted_side(side_m: f64, mut legs: Vec<f64>) -> Option<(f64, f64)> {
    if legs.len() < 4 {
        return None;
    }
    legs.sort_by(f64::total_cmp);
    let n = legs.len();
    let median = legs[n / 2];
    let spread = legs[(3 * n) / 4] - legs[n / 4];
    let ratio = median / side_m;
    (spread <= 0.2 * median && !(0.5..=2.0).contains(&ratio)).then_some((median, ratio))
}

#[cfg(test)]
mod tests {
    use super::contradicted_side;

    #[test]
    fn only_legs_of_one_length_far_from_l_contradict_it() {
        // A 1 m square driven with L = 4: L is wrong.
        let square = vec![1.01, 0.99, 1.0, 1.02, 0.98, 1.0, 1.0, 0.99];
        let (median, ratio) = contradicted_side(4.0, square.clone()).unwrap();
        assert!((median - 1.0).abs() < 0.02 && (ratio - 0.25).abs() < 0.01);
        // The same legs with L = 1: nothing to say.
        assert!(contradicted_side(1.0, square).is_none());
        // Ordinary driving, legs of every length: no square, L not blamed.
        let drive = vec![15.9, 0.4, 3.2, 7.7, 0.9, 22.0, 1.6, 5.1];
        assert!(contradicted_side(1.0, drive).is_none());
        // Too few legs to tell.
        assert!(contradicted_side(1.0, vec![15.9, 15.8]).is_none());
    }
}
