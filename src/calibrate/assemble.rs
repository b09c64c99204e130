//! Stage `assemble`: the recordings of one run put together. They must
//! describe one robot; their laps and skipped stretches are pooled, the
//! side L is taken or estimated, and a run without laps in a direction
//! stops here with why.
//!
//! In: the [`Recording`]s of a run. Out: [`Assembled`] laps, or the error
//! that ends the run.

use super::{CalibrateError, MeasuredLap, Recording, Result, SkippedStretch, lap_sets};
use crate::{
    config::{self, RobotParams},
    laps::LapOptions,
    read,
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
    /// What the user should know.
    pub warnings: Vec<String>,
}

/// The laps of a run, pooled from its recordings.
#[derive(Debug, Clone)]
pub struct Assembled {
    /// The run.
    pub run: Run,
    /// All laps, by recording order then start time.
    pub laps: Vec<MeasuredLap>,
}

/// Pools the laps of `recordings` (at least one), which must be of one robot.
pub fn assemble(recordings: Vec<Recording>) -> Result<Assembled> {
    let robot = one_robot(&recordings)?;
    let laps: Vec<MeasuredLap> = recordings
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
    let mut warnings: Vec<String> = recordings.iter().flat_map(recording_warnings).collect();
    warnings.extend(unsettled_laps(&recordings, &laps));
    let (square_side_m, square_side_estimated) = match robot.square_side_m {
        Some(side) => (side, false),
        None => {
            let mut legs: Vec<f64> = laps.iter().flat_map(|l| l.window.legs_m).collect();
            legs.sort_by(f64::total_cmp);
            let side = legs.get(legs.len() / 2).copied().unwrap_or(f64::NAN);
            warnings.push(format!(
                "square_side_m is not given; estimated from the odometry's {} legs: {side:.4} m",
                legs.len()
            ));
            (side, true)
        }
    };
    let systematic = lap_sets(&laps, false);
    for (direction, laps_in) in systematic.iter() {
        if laps_in.is_empty() {
            wrong_side(&robot, &recordings)?;
            return Err(CalibrateError::NoLaps {
                direction,
                inputs: recordings
                    .iter()
                    .map(|r| r.input.path.display().to_string())
                    .collect::<Vec<_>>()
                    .join(", "),
                skipped: skipped.len(),
                first_skipped: skipped.first().map(|s| s.stretch.reason.clone()),
                notes: warnings,
            });
        }
        if laps_in.len() < 5 {
            warnings.push(format!(
                "only {} {direction} lap{} (UMBmark asks for 5 in each direction)",
                laps_in.len(),
                if laps_in.len() == 1 { "" } else { "s" }
            ));
        }
    }
    Ok(Assembled {
        run: Run {
            recordings,
            robot,
            square_side_m,
            square_side_estimated,
            skipped,
            warnings,
        },
        laps,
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
fn recording_warnings(recording: &Recording) -> Vec<String> {
    let path = recording.input.path.display();
    let stats = &recording.stats;
    let damage = read::Damage {
        cut: stats.cut.clone(),
        corrupt_chunks: stats.corrupt_chunks.clone(),
    };
    let mut warnings: Vec<String> = damage
        .describe()
        .into_iter()
        .map(|problem| format!("{problem}; the laps before and after it are used"))
        .collect();
    for problem in recording.clean.describe() {
        warnings.push(format!("{path}: {problem}"));
    }
    if recording.truth_duplicates > 0 {
        warnings.push(format!(
            "{path}: {} ground-truth samples repeated the time of another and were dropped",
            recording.truth_duplicates
        ));
    }
    if stats.skipped_joint_states > 0 {
        warnings.push(format!(
            "{path}: {} JointState messages lacked a wheel joint or had name and position of different lengths, and were skipped",
            stats.skipped_joint_states
        ));
    }
    if stats.unresolved_transforms > 0 {
        let decode = recording.robot.decode_options();
        warnings.push(format!(
            "{path}: {} TF messages held no transform from {} to {}",
            stats.unresolved_transforms, decode.tf_parent_frame, decode.tf_child_frame
        ));
    }
    if stats.undecodable_messages > 0 {
        warnings.push(format!(
            "{path}: {} messages could not be decoded and were skipped; the first: {}",
            stats.undecodable_messages,
            stats.first_undecodable.as_deref().unwrap_or("?")
        ));
    }
    warnings
}

/// A warning for each lap whose counts did not stand still before its start
/// or after its end.
fn unsettled_laps(recordings: &[Recording], laps: &[MeasuredLap]) -> Vec<String> {
    let settle_s = |lap: &MeasuredLap| {
        recordings
            .iter()
            .find(|r| r.input.path == lap.source)
            .map_or(LapOptions::default().settle_s, |r| r.lap_options.settle_s)
    };
    laps.iter()
        .enumerate()
        .filter_map(|(i, lap)| {
            let settled = lap.window.settled;
            let sides: Vec<&str> = [
                (!settled.start, "before its start"),
                (!settled.end, "after its end"),
            ]
            .into_iter()
            .filter_map(|(unsettled, side)| unsettled.then_some(side))
            .collect();
            (!sides.is_empty()).then(|| {
                format!(
                    "lap {} ({}): the counts did not stand still for {} s {} (a wheel dithering at rest, or the recording starting or ending in motion); the boundary is where the stillness began",
                    i + 1,
                    lap.source.display(),
                    settle_s(lap),
                    sides.join(" and ")
                )
            })
        })
        .collect()
}

/// A side length L that the odometry's legs contradict (no lap is found,
/// and the legs it rejected are far from L) is a parameter error.
fn wrong_side(robot: &RobotParams, recordings: &[Recording]) -> Result<()> {
    let Some(side_m) = robot.square_side_m else {
        return Ok(());
    };
    let mut legs: Vec<f64> = recordings
        .iter()
        .flat_map(|r| r.rejected_legs_m.iter().copied())
        .collect();
    legs.sort_by(f64::total_cmp);
    let Some(&median) = legs.get(legs.len() / 2) else {
        return Ok(());
    };
    let ratio = median / side_m;
    if (0.5..=2.0).contains(&ratio) {
        return Ok(());
    }
    Err(config::ConfigError::Invalid {
        key: "square_side_m".to_string(),
        value: side_m.to_string(),
        origin: robot
            .sources
            .get("square_side_m")
            .cloned()
            .unwrap_or_else(|| "the robot parameters".to_string()),
        reason: format!(
            "the odometry drove legs of {median:.3} m (median of {} legs), {ratio:.3} times L",
            legs.len()
        ),
    }
    .into())
}
