//! Stage `calibrate`: the calibration of one run, as a short orchestrator
//! over stages that each take an immutable input and return an immutable
//! result:
//!
//! ```text
//! recording   each recording streamed once, in parallel: laps found and
//!   |         measured against the ground truth        -> Recording
//! assemble    the run's recordings pooled: one robot, L, the laps
//!   |                                                   -> Assembled
//! figures     UMBmark on the nominal return errors      -> Umbmark
//! read_back   each lap read back once, in parallel      -> ReadBack
//! figures     after correction, leave-one-out, wheel noise, exact fit,
//!             extended UMBmark                          -> LapCalibration
//! drive       the exact calibration over the whole drive,
//!             laps or not                               -> DriveCalibration
//! ```
//!
//! A run without laps in a direction has no UMBmark; it is calibrated from
//! the drive alone, and stops only when that fails too.
//!
//! In: the recordings of one run ([`Input`]s) and [`CalibrateOptions`].
//! Out: a [`Calibration`]. A new calibration method is a function of the
//! laps in [`figures`] (of the read-back laps when it needs their samples),
//! called from [`combine`]; a new input source goes into `read`, which hands
//! samples to [`recording`].

mod assemble;
pub mod drive;
pub mod exact;
pub mod figures;
pub mod read_back;
pub mod recording;
pub mod returns;
pub mod spill;
mod truth;
pub mod umbmark;
pub mod uncertainty;

use std::path::PathBuf;

use rayon::prelude::*;

pub use assemble::{Assembled, Run};
pub use figures::{AfterFigures, ExactCalibration, LapNoise, Umbmark};
pub use read_back::{
    AfterCorrection, ELLIPSE_SPACING_M, LapPaths, MAX_PATH_POINTS, ReadBack, ReadBackPlan,
    figures_with, lap_ellipses, world_paths,
};
pub use recording::{
    Input, MeasuredLap, Recording, SkippedStretch, clean_options, raw_params, resolve_params,
    select,
};
pub use returns::MeasuredReturns;

use crate::{
    calibrate::drive::{DriveCalibration, DriveData, DriveError},
    calibrate::exact::{ExactError, ExactOptions, WheelErrors},
    calibrate::umbmark::{
        Correction, Direction, Figures, Nonsystematic, PerDirection, ReturnError,
    },
    calibrate::uncertainty::NoiseFit,
    config,
    diagnostics::{SkipReason, Warning},
    input::{self, SelectOptions},
    laps::LapOptions,
    odometry::OdometryParams,
};

/// What can stop a run.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum CalibrateError {
    /// A recording could not be read.
    #[error(transparent)]
    Read(#[from] input::ReadError),
    /// A parameter is missing or wrong.
    #[error(transparent)]
    Config(#[from] config::ConfigError),
    /// The robot TOML file could not be read.
    #[error("cannot read {path}: {source}")]
    RobotFile {
        path: PathBuf,
        source: std::io::Error,
    },
    /// No lap was found in a direction.
    #[error("no {direction} lap found in {inputs}{}", skipped_note(*.skipped, .first_skipped, .notes))]
    NoLaps {
        /// The direction without laps.
        direction: Direction,
        inputs: String,
        /// How many stretches were skipped.
        skipped: usize,
        /// Why the first of them was.
        first_skipped: Option<SkipReason>,
        /// What else went wrong on the way (skipped messages, a cut file).
        notes: Vec<Warning>,
    },
    /// The scratch file of the laps failed.
    #[error("cannot use the temporary file that holds the laps: {0}")]
    Spill(std::io::Error),
    /// The measured returns cannot be used.
    #[error(transparent)]
    Returns(#[from] returns::ReturnsRunError),
    /// A damaged recording, with `--strict`.
    #[error("{path} is damaged (--strict makes this an error): {}", .problems.join("; "))]
    Damaged {
        path: PathBuf,
        problems: Vec<String>,
    },
    /// Neither the laps nor the drive give a calibration.
    #[error("{laps}; nor can the whole drive be calibrated: {drive}")]
    Uncalibrated {
        laps: Box<CalibrateError>,
        drive: DriveError,
    },
    /// The recordings of one run describe different robots.
    #[error("{path} has other robot parameters than {first}: one run must be one robot")]
    MixedRobots { first: PathBuf, path: PathBuf },
}

fn skipped_note(skipped: usize, first: &Option<SkipReason>, notes: &[Warning]) -> String {
    let mut parts = Vec::new();
    if let Some(first) = first {
        parts.push(format!(
            "{skipped} {} of motion {} not laps, the first: {first}",
            if skipped == 1 { "stretch" } else { "stretches" },
            if skipped == 1 { "is" } else { "are" }
        ));
    }
    parts.extend(notes.iter().map(ToString::to_string));
    if parts.is_empty() {
        String::new()
    } else {
        format!(" ({})", parts.join("; "))
    }
}

/// The result of a calibration stage.
pub type Result<T> = std::result::Result<T, CalibrateError>;

/// Options of a calibration run.
#[derive(Debug, Clone)]
pub struct CalibrateOptions {
    /// A TOML file whose keys override the recordings' `umbmark.robot` record.
    pub robot_file: Option<PathBuf>,
    /// Which channels to read.
    pub select: SelectOptions,
    /// Lap segmentation tolerances.
    pub laps: LapOptions,
    /// Longest distance in time from a lap's start or end to the
    /// ground-truth sample used, s.
    pub max_ground_truth_gap_s: f64,
    /// How far back in time an encoder sample may arrive and still be put in order, s.
    pub reorder_window_s: f64,
    /// Wheel speed above which an encoder step is a glitch, m/s.
    pub max_wheel_speed_mps: f64,
    /// A damaged recording (cut short, corrupt chunks) is an error.
    pub strict: bool,
    /// Returns measured by hand (a CSV file), for recordings without a
    /// ground-truth channel: with it, no ground truth is looked for.
    pub returns: Option<PathBuf>,
}

impl Default for CalibrateOptions {
    fn default() -> Self {
        Self {
            robot_file: None,
            select: SelectOptions::default(),
            laps: LapOptions::default(),
            max_ground_truth_gap_s: 0.5,
            reorder_window_s: 0.5,
            max_wheel_speed_mps: 5.0,
            strict: false,
            returns: None,
        }
    }
}

/// A lap of the calibration: as measured, after correction, and against
/// the fitted wheel noise.
#[derive(Debug, Clone)]
pub struct Lap {
    /// The lap as found and measured with the nominal parameters.
    pub measured: MeasuredLap,
    /// The lap dead-reckoned with the correction.
    pub after: AfterCorrection,
    /// Its predicted ellipse and spread, when the wheel noise was fitted.
    pub noise: Option<LapNoise>,
}

impl AsRef<MeasuredLap> for Lap {
    fn as_ref(&self) -> &MeasuredLap {
        &self.measured
    }
}

/// The laps of one kind (bump runs or not) by direction, in order.
pub fn lap_sets<L: AsRef<MeasuredLap>>(laps: &[L], bumps: bool) -> PerDirection<Vec<&L>> {
    PerDirection::split(laps.iter().filter(|l| l.as_ref().bumps == bumps), |l| {
        l.as_ref().window.direction
    })
}

/// UMBmark and everything that rests on the laps.
#[derive(Debug, Clone)]
pub struct LapCalibration {
    /// UMBmark figures of the bump-free laps.
    pub figures: Figures,
    /// The corrected parameters.
    pub correction: Correction,
    /// The bump-free laps dead-reckoned with the correction.
    pub after: AfterFigures,
    /// The extended UMBmark's figure, when there are bump runs.
    pub nonsystematic: Option<Nonsystematic>,
    /// The wheel noise fitted to the scatter of the laps, when a direction
    /// has two bump-free laps or more.
    pub wheel_noise: Option<NoiseFit>,
    /// The exact calibration of the whole laps, or why the laps cannot
    /// give one.
    pub exact: std::result::Result<ExactCalibration, ExactError>,
}

/// The outcome of a calibration run: UMBmark from the laps, the drive-wide
/// calibration from the whole drive, or both.
#[derive(Debug, Clone)]
pub struct Calibration {
    /// The run: its recordings, robot, square, skipped stretches and
    /// warnings.
    pub run: Run,
    /// All laps, by recording order then start time (none without UMBmark).
    pub laps: Vec<Lap>,
    /// Without UMBmark, the laps that were found (in one direction): listed,
    /// not calibrated.
    pub one_way_laps: Vec<MeasuredLap>,
    /// UMBmark and what rests on the laps, or why the laps give none (a
    /// direction without laps).
    pub umbmark: std::result::Result<LapCalibration, String>,
    /// The exact calibration over the whole drive, or why the drive gives
    /// none.
    pub drive: std::result::Result<DriveCalibration, DriveError>,
    /// UMBmark's figures of the bump-free laps dead-reckoned with the
    /// drive-wide calibration, when there are both.
    pub drive_on_laps: Option<Figures>,
}

impl Calibration {
    /// The correction the run applies: UMBmark's, or without laps the
    /// drive-wide calibration's.
    pub fn correction(&self) -> Correction {
        match (&self.umbmark, &self.drive) {
            (Ok(laps), _) => laps.correction,
            (Err(_), Ok(drive)) => Correction::of(&self.run.robot, &drive.errors),
            (Err(_), Err(_)) => unreachable!("a calibration has UMBmark or the drive's"),
        }
    }

    /// The odometry with [`Calibration::correction`].
    pub fn corrected_params(&self) -> OdometryParams {
        let c = self.correction();
        OdometryParams::corrected(&self.run.robot, c.c_l, c.c_r, c.wheelbase_m)
    }

    /// How many laps of `direction` there are, bump runs or not.
    pub fn laps_in(&self, direction: Direction, bumps: bool) -> usize {
        lap_sets(&self.laps, bumps).get(direction).len()
    }

    /// Whether anything was skipped or lost (exit code 3). Without laps,
    /// the stretches of motion that are not laps are the drive itself.
    pub fn lost_something(&self) -> bool {
        (self.umbmark.is_ok() && !self.run.skipped.is_empty())
            || self.run.recordings.iter().any(|r| {
                r.stats.cut.is_some()
                    || !r.stats.corrupt_chunks.is_empty()
                    || r.clean.lost_something()
                    || r.truth_duplicates > 0
                    || r.stats.undecodable_messages > 0
                    || r.stats.skipped_joint_states > 0
            })
    }
}

/// Calibrates from the laps of `inputs` (one run).
pub fn calibrate(inputs: &[Input], options: &CalibrateOptions) -> Result<Calibration> {
    // A bad returns file stops the run before the recordings are read.
    let returns = options
        .returns
        .as_deref()
        .map(MeasuredReturns::read)
        .transpose()?;
    let mut options = options.clone();
    options.select.without_ground_truth |= returns.is_some();
    let recordings: Vec<Recording> = inputs
        .par_iter()
        .map(|input| {
            timed(&format!("read {}", input.path.display()), || {
                recording::read(input, &options)
            })
        })
        .collect::<Result<_>>()?;
    combine(recordings, returns.as_ref())
}

/// Runs the stage `what`, logging how long it took (`-v`).
fn timed<T>(what: &str, stage: impl FnOnce() -> T) -> T {
    let started = std::time::Instant::now();
    let result = stage();
    log::info!("{what}: {:.3} s", started.elapsed().as_secs_f64());
    result
}

/// Calibrates from the laps and the drive of `recordings` (one run, at
/// least one); `returns` measure the laps of recordings read without
/// ground truth.
pub fn combine(
    mut recordings: Vec<Recording>,
    returns: Option<&MeasuredReturns>,
) -> Result<Calibration> {
    let drive_options = recordings
        .first()
        .map(|r| r.drive_options.clone())
        .unwrap_or_default();
    let drives: Vec<DriveData> = recordings
        .iter_mut()
        .map(|r| std::mem::take(&mut r.drive))
        .collect();
    let Assembled {
        run,
        laps,
        no_umbmark,
    } = assemble::assemble(recordings, returns)?;
    let robot = run.robot.clone();
    // UMBmark's figures come from the laps' returns alone; the drive-wide
    // fit starts from them, and the laps are read back once with both
    // corrections.
    let first = match no_umbmark {
        None => Ok(Umbmark::of(&laps, &robot, run.square_side_m)),
        Some(reason) => Err(reason),
    };
    let start = first
        .as_ref()
        .ok()
        .map_or(WheelErrors::NONE, |u| WheelErrors {
            e_d: u.figures.e_d,
            e_b: u.figures.e_b,
            e_s: 1.0,
        });
    let drive = match returns {
        Some(returns) => Err(DriveError::NoGroundTruth {
            returns: returns.path.clone(),
        }),
        None => timed("drive-wide calibration", || {
            drive::calibrate(&robot, &drives, start, &drive_options)
        }),
    };
    let drive_odometry = drive.as_ref().ok().map(|d| d.odometry(&robot));
    let (laps, one_way_laps, umbmark, drive_on_laps) = match first {
        Ok(first) => {
            let (laps, calibration, drive_on_laps) =
                calibrate_laps(&run, laps, first, drive_odometry)?;
            (laps, Vec::new(), Ok(calibration), drive_on_laps)
        }
        Err(reason) => (Vec::new(), laps, Err(reason), None),
    };
    let umbmark = match (umbmark, &drive) {
        (Ok(u), _) => Ok(u),
        (Err(reason), Ok(_)) => Err(reason.to_string()),
        (Err(reason), Err(drive)) => {
            return Err(CalibrateError::Uncalibrated {
                laps: Box::new(reason),
                drive: drive.clone(),
            });
        }
    };
    Ok(Calibration {
        run,
        laps,
        one_way_laps,
        umbmark,
        drive,
        drive_on_laps,
    })
}

/// UMBmark and what rests on the laps, and UMBmark's figures of the
/// bump-free laps dead-reckoned with `drive` (the drive-wide calibration's
/// odometry), when there is one.
fn calibrate_laps(
    run: &Run,
    laps: Vec<MeasuredLap>,
    umbmark: Umbmark,
    drive: Option<OdometryParams>,
) -> Result<(Vec<Lap>, LapCalibration, Option<Figures>)> {
    let (robot, square_side_m) = (&run.robot, run.square_side_m);
    let plan = ReadBackPlan {
        nominal: OdometryParams::nominal(robot),
        corrected: umbmark.corrected,
        leave_one_out: figures::leave_one_out_params(&laps, robot, square_side_m),
        drive,
        exact: ExactOptions::default().for_laps(laps.iter().filter(|l| !l.bumps).count()),
        path_points: read_back::path_points(laps.len()),
        ellipse_spacing_m: read_back::ELLIPSE_SPACING_M,
    };
    let read_back = timed("laps read back", || read_back::read_back(&laps, &plan))?;
    let (after, leave_one_out, tracks, with_drive) = split_read_back(read_back);
    let drive_on_laps = drive.map(|drive| {
        let mut errors = PerDirection::<Vec<ReturnError>>::default();
        for (lap, error) in laps.iter().zip(&with_drive) {
            if let (false, Some(error)) = (lap.bumps, error) {
                errors.get_mut(lap.window.direction).push(*error);
            }
        }
        Figures::compute(&errors.cw, &errors.ccw, square_side_m, drive.wheelbase_m)
    });
    let after_figures = AfterFigures::of(
        &laps,
        &after,
        &leave_one_out,
        square_side_m,
        robot,
        &umbmark.correction,
    );
    let (wheel_noise, lap_noise) = match figures::lap_noise(&laps, &after) {
        Some((fit, noise)) => (Some(fit), noise.into_iter().map(Some).collect()),
        None => (None, vec![None; laps.len()]),
    };
    let exact = timed("exact calibration", || {
        figures::exact_calibration(robot, &laps, tracks, &umbmark.figures, square_side_m)
    });
    let nonsystematic = figures::nonsystematic(&laps, &umbmark.figures);
    let laps = laps
        .into_iter()
        .zip(after)
        .zip(lap_noise)
        .map(|((measured, after), noise)| Lap {
            measured,
            after,
            noise,
        })
        .collect();
    Ok((
        laps,
        LapCalibration {
            figures: umbmark.figures,
            correction: umbmark.correction,
            after: after_figures,
            nonsystematic,
            wheel_noise,
            exact,
        },
        drive_on_laps,
    ))
}

type SplitReadBack = (
    Vec<AfterCorrection>,
    Vec<Option<ReturnError>>,
    Vec<Option<crate::calibrate::exact::LapTrack>>,
    Vec<Option<ReturnError>>,
);

/// The read-back's parts, each one per lap.
fn split_read_back(read_back: Vec<ReadBack>) -> SplitReadBack {
    let mut split: SplitReadBack = Default::default();
    for r in read_back {
        split.0.push(r.after);
        split.1.push(r.leave_one_out);
        split.2.push(r.track);
        split.3.push(r.drive);
    }
    split
}
