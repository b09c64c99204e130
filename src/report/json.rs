//! The JSON report (`report.json`): a stable, versioned view of a
//! calibration, SI units in the key names.
//!
//! In: a [`Calibration`]. Out: a [`Report`], serialisable with serde.

use std::path::PathBuf;

use crate::{
    calibrate::drive::{
        ClockOffset, DriveError, FrameOffset, Holdout, LeftOut, MotionShares, Robust,
    },
    calibrate::exact::{ExactError, WheelErrors},
    calibrate::figures::HeldOut,
    calibrate::returns::ReturnsCalibration,
    calibrate::umbmark::Figures,
    calibrate::umbmark::{
        Correction, Direction, DirectionFigures, ErrorKind, Nonsystematic, ReturnError, Rotations,
        Scatter,
    },
    calibrate::uncertainty::{Ellipse, LapSpread},
    calibrate::{Calibration, ExactCalibration, SkippedStretch},
    config::{RobotParams, Ros2Params},
    diagnostics::{Diagnostic, Notice},
    laps::Settled,
};

/// Version of the report's layout; raised when keys change meaning.
/// Version 2: warnings and the reasons of skipped stretches are objects
/// with a `code` and a `message` (they were strings). Version 3: `umbmark`,
/// `after_correction` and `honest` are null for a run without laps
/// (`umbmark_refused` says why); `correction` is the one applied, from
/// `correction_from`; `drive` is the drive-wide calibration.
pub const SCHEMA_VERSION: u32 = 3;

/// The report of one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Report {
    /// [`SCHEMA_VERSION`].
    pub schema_version: u32,
    /// The recordings of the run.
    pub input: Vec<PathBuf>,
    /// What each recording was read from: the wheel source and the ground
    /// truth (absent in reports of older versions).
    #[serde(default)]
    pub sources: Vec<SourceReport>,
    /// The file of returns measured by hand that measured the laps, when
    /// there is no ground truth.
    #[serde(default)]
    pub measured_returns: Option<PathBuf>,
    /// The robot's nominal parameters.
    pub robot: RobotReport,
    /// The laps, by recording then start time.
    pub laps: Vec<LapReport>,
    /// Stretches of motion that are not laps.
    pub skipped: Vec<SkippedReport>,
    /// The UMBmark figures (bump-free laps); null without laps in a
    /// direction.
    pub umbmark: Option<UmbmarkReport>,
    /// Why there are no UMBmark figures.
    #[serde(default)]
    pub umbmark_refused: Option<String>,
    /// The corrected parameters applied (to the corrected odometry written
    /// back, `controller.yaml`, `umbmark correct`).
    pub correction: Correction,
    /// Where `correction` comes from: `umbmark`, or `drive` for a run
    /// without laps.
    #[serde(default = "umbmark_label")]
    pub correction_from: String,
    /// The same laps dead-reckoned with the corrected parameters.
    pub after_correction: Option<AfterReport>,
    /// Out-of-sample figures and whether another round is advised.
    pub honest: Option<HonestReport>,
    /// The extended UMBmark, when there are bump runs.
    pub nonsystematic: Option<Nonsystematic>,
    /// The exact calibration of the whole laps (next to UMBmark's), or why
    /// the laps cannot give one (absent in reports of older versions).
    #[serde(default)]
    pub exact: ExactReport,
    /// The random error: wheel noise fitted to the laps' scatter, and how
    /// many laps fell inside their predicted 95% ellipse.
    #[serde(default)]
    pub random_error: Option<NoiseReport>,
    /// The exact calibration over the whole drive, laps or not, or why the
    /// drive cannot give one (absent in reports of older versions).
    #[serde(default)]
    pub drive: DriveReport,
    /// Things the user should know.
    pub warnings: Vec<Notice>,
}

/// The channels one recording was read from.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SourceReport {
    /// The recording.
    pub input: PathBuf,
    /// The wheel source's topic.
    pub wheels_topic: String,
    /// What the wheel travel was read from: `encoder-counts`,
    /// `joint-positions`, `joint-velocities` (integrated) or
    /// `controller-odometry` (recovered from the controller's poses).
    pub wheels_source: Option<String>,
    /// Whether the travel is exactly the encoders' (counts or angles), not
    /// rebuilt from velocities or poses.
    pub wheels_exact: bool,
    /// The ground truth's topic; null when the returns were measured by
    /// hand ([`Report::measured_returns`]).
    pub ground_truth_topic: Option<String>,
    /// How it was decoded.
    pub ground_truth_kind: Option<String>,
    /// The frame the ground truth is given in.
    pub ground_truth_frame: Option<String>,
    /// For a TF ground truth: the links of the chain, `parent -> child`.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub tf_chain: Vec<String>,
    /// For a recording in object storage: the bytes fetched to calibrate
    /// it, of the bytes in the object.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fetched: Option<crate::input::remote::Fetched>,
}

impl SourceReport {
    fn of(recording: &crate::calibrate::Recording) -> Self {
        let stats = &recording.stats;
        Self {
            input: recording.input.path.clone(),
            wheels_topic: recording.selection.encoders.topic.clone(),
            wheels_source: stats.wheel_source.map(|s| serde_name(&s)),
            wheels_exact: stats.wheel_source.is_some_and(|s| s.is_exact()),
            ground_truth_topic: recording
                .selection
                .ground_truth
                .as_ref()
                .map(|c| c.topic.clone()),
            ground_truth_kind: recording
                .selection
                .ground_truth
                .as_ref()
                .map(|c| serde_name(&c.kind)),
            ground_truth_frame: stats.ground_truth_frame.clone(),
            tf_chain: stats.tf_chain.iter().map(ToString::to_string).collect(),
            fetched: stats.fetched,
        }
    }
}

/// The name of a unit enum variant as report.json writes it.
fn serde_name(value: &impl serde::Serialize) -> String {
    serde_json::to_value(value)
        .ok()
        .and_then(|v| v.as_str().map(str::to_string))
        .unwrap_or_default()
}

/// A stretch of motion that is not a lap, and why.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct SkippedReport {
    /// The recording.
    pub input: PathBuf,
    /// Start of the stretch, ns.
    pub start_time_ns: i64,
    /// End of the stretch, ns.
    pub end_time_ns: i64,
    /// Why it is not a lap.
    pub reason: Notice,
}

impl SkippedReport {
    fn of(skipped: &SkippedStretch) -> Self {
        Self {
            input: skipped.input.clone(),
            start_time_ns: skipped.stretch.start_time_ns,
            end_time_ns: skipped.stretch.end_time_ns,
            reason: skipped.stretch.reason.notice(),
        }
    }
}

/// The robot's nominal parameters as used.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct RobotReport {
    /// Nominal wheelbase, m.
    pub wheelbase_m: f64,
    /// Nominal wheel diameter, m.
    pub wheel_diameter_m: f64,
    /// Encoder counts per wheel revolution.
    pub ticks_per_rev: f64,
    /// Side L used, m.
    pub square_side_m: f64,
    /// Whether L was estimated from the odometry (it was not given).
    pub square_side_estimated: bool,
    /// Counter width, when the counters wrap.
    pub counter_bits: Option<u32>,
    /// ROS 2 inputs: wheel joints and TF frames.
    #[serde(default, skip_serializing_if = "Ros2Params::is_empty")]
    pub ros2: Ros2Params,
}

impl RobotReport {
    /// The nominal parameters again, e.g. to apply the report's correction
    /// to other recordings.
    pub fn params(&self) -> RobotParams {
        RobotParams {
            wheelbase_m: self.wheelbase_m,
            wheel_diameter_m: self.wheel_diameter_m,
            ticks_per_rev: self.ticks_per_rev,
            square_side_m: Some(self.square_side_m),
            counter_bits: self.counter_bits,
            ros2: self.ros2.clone(),
            sources: Default::default(),
        }
    }
}

/// One lap.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LapReport {
    /// 1-based position among the run's laps.
    pub index: usize,
    /// The recording.
    pub input: PathBuf,
    /// Direction.
    pub direction: Direction,
    /// Whether it is a bump run.
    pub bumps: bool,
    /// Start, ns since the epoch.
    pub start_time_ns: i64,
    /// End, ns since the epoch.
    pub end_time_ns: i64,
    /// The pose at rest before the lap is the median of the ground truth
    /// from here to the start, ns since the epoch.
    #[serde(default)]
    pub rest_before_ns: i64,
    /// The pose at rest after the lap is the median of the ground truth
    /// from the end to here, ns since the epoch.
    #[serde(default)]
    pub rest_after_ns: i64,
    /// Return error with the nominal parameters.
    pub error: ReturnError,
    /// Return error with the corrected parameters.
    pub error_after: Option<ReturnError>,
    /// Leg lengths seen by the nominal odometry, m.
    pub legs_m: [f64; 4],
    /// Corner turns seen by the nominal odometry, deg.
    pub turns_deg: [f64; 4],
    /// A turn on the spot before the first leg (a heading correction), deg;
    /// 0 when the lap starts with its leg.
    #[serde(default)]
    pub heading_correction_deg: f64,
    /// Whether the counts stood still at the lap's start and end; where
    /// they did not (a wheel dithering at rest, a recording that starts or
    /// ends in motion) the boundary is where the stillness began.
    #[serde(default)]
    pub settled: Settled,
    /// Predicted 95% ellipse of the return position, lap-start frame.
    #[serde(default)]
    pub ellipse_95: Option<Ellipse>,
    /// Where the return position fell against it (bump-free laps).
    #[serde(default)]
    pub spread: Option<LapSpread>,
}

impl LapReport {
    /// A lap as found and measured: no figures after correction yet.
    fn measured(lap: &crate::calibrate::MeasuredLap) -> Self {
        Self {
            index: 0,
            input: lap.source.clone(),
            direction: lap.window.direction,
            bumps: lap.bumps,
            start_time_ns: lap.window.start_time_ns,
            end_time_ns: lap.window.end_time_ns,
            rest_before_ns: lap.window.rest_before_ns,
            rest_after_ns: lap.window.rest_after_ns,
            error: lap.error,
            error_after: None,
            legs_m: lap.window.legs_m,
            turns_deg: lap.window.turns_rad.map(f64::to_degrees),
            heading_correction_deg: lap.window.heading_correction_rad.to_degrees(),
            settled: lap.window.settled,
            ellipse_95: None,
            spread: None,
        }
    }
}

/// The exact calibration: `E_d`, `E_b`, `E_s` by non-linear least squares
/// over the whole laps. Either `refused` is set, or every other key is.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExactReport {
    /// Why the laps give no exact calibration (e.g. one direction only).
    pub refused: Option<String>,
    /// The fitted errors.
    pub errors: Option<WheelErrors>,
    /// Their jackknife standard errors over laps.
    pub standard_errors: Option<WheelErrors>,
    /// The corrected parameters (diameters relative to the nominal one,
    /// so they carry `E_s`).
    pub correction: Option<Correction>,
    /// E_max,syst of the laps dead-reckoned with the fit, m.
    pub e_max_syst_after_m: Option<f64>,
    /// E_max,syst of each lap dead-reckoned with the fit made without it, m.
    pub e_max_syst_after_loo_m: Option<f64>,
    /// The held-out laps' distances from their start with the fit made
    /// without each, before, and the random floor.
    #[serde(default)]
    pub held_out: Option<HeldOut>,
    /// Root-mean-square position residual along the laps, m.
    pub rms_residual_m: Option<f64>,
    /// Ground-truth samples used.
    pub points: Option<usize>,
    /// Condition number of the normal equations.
    pub condition: Option<f64>,
}

impl ExactReport {
    fn of(exact: &Result<ExactCalibration, ExactError>) -> Self {
        match exact {
            Ok(e) => Self {
                refused: None,
                errors: Some(e.fit.errors),
                standard_errors: Some(e.fit.standard_errors),
                correction: Some(e.correction),
                e_max_syst_after_m: Some(e.figures_after.e_max_syst_m),
                e_max_syst_after_loo_m: Some(e.figures_loo.e_max_syst_m),
                held_out: e.held_out,
                rms_residual_m: Some(e.fit.rms_residual_m),
                points: Some(e.fit.points),
                condition: Some(e.fit.condition),
            },
            Err(reason) => Self {
                refused: Some(reason.to_string()),
                errors: None,
                standard_errors: None,
                correction: None,
                e_max_syst_after_m: None,
                e_max_syst_after_loo_m: None,
                held_out: None,
                rms_residual_m: None,
                points: None,
                condition: None,
            },
        }
    }
}

fn umbmark_label() -> String {
    "umbmark".to_string()
}

/// The drive-wide calibration. Either `refused` is set, or `errors` and
/// the rest are (`motion` is also there when the drive was refused for
/// lack of some kind of motion).
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DriveReport {
    /// Why the drive gives no calibration (no ground truth along it, or
    /// motion that cannot tell the errors apart, with what to drive).
    pub refused: Option<String>,
    /// The fitted errors.
    pub errors: Option<WheelErrors>,
    /// Their standard errors, from the fits each made without one block of
    /// the drive.
    pub standard_errors: Option<WheelErrors>,
    /// The corrected parameters of the fit (diameters relative to the
    /// nominal one, so they carry `E_s`).
    pub correction: Option<Correction>,
    /// The ground truth's frame on the robot (`ground truth = robot *
    /// offset`), fitted with the errors.
    #[serde(default)]
    pub frame: Option<FrameOffset>,
    /// Its standard errors.
    #[serde(default)]
    pub frame_standard_errors: Option<FrameOffset>,
    /// The clock offset between the ground truth and the encoders, fitted
    /// with the errors (or why not).
    #[serde(default)]
    pub clock: Option<ClockOffset>,
    /// Held-out RMS position errors per 10 m of travel (`before_m`,
    /// `after_m`) and per stretch length.
    pub holdout: Option<Holdout>,
    /// E_max,syst of the laps dead-reckoned with the fit, when there are
    /// laps, m (in sample: the laps are part of the drive).
    #[serde(default)]
    pub e_max_syst_after_m: Option<f64>,
    /// The kinds of motion in the drive.
    pub motion: Option<MotionShares>,
    /// Condition number of the normal equations.
    pub condition: Option<f64>,
    /// Blocks in time of the standard errors and the held-out errors.
    pub blocks: Option<usize>,
    /// Stretches fitted.
    pub stretches: Option<usize>,
    /// RMS of a stretch's residual coordinate at the optimum, m.
    pub rms_residual_m: Option<f64>,
    /// What the robust loss down-weighted.
    pub robust: Option<Robust>,
    /// Jumps, carrying and gaps of the ground truth, left out.
    pub left_out: Option<LeftOut>,
}

impl DriveReport {
    fn of(calibration: &Calibration) -> Self {
        let robot = &calibration.run.robot;
        match &calibration.drive {
            Ok(fit) => Self {
                refused: None,
                e_max_syst_after_m: calibration.drive_on_laps.map(|f| f.e_max_syst_m),
                errors: Some(fit.errors),
                standard_errors: Some(fit.standard_errors),
                correction: Some(Correction::of(robot, &fit.errors)),
                frame: Some(fit.frame),
                frame_standard_errors: Some(fit.frame_standard_errors),
                clock: Some(fit.clock.clone()),
                holdout: Some(fit.holdout.clone()),
                motion: Some(fit.motion),
                condition: Some(fit.condition),
                blocks: Some(fit.blocks),
                stretches: Some(fit.stretches),
                rms_residual_m: Some(fit.rms_residual_m),
                robust: Some(fit.robust),
                left_out: Some(fit.left_out.clone()),
            },
            Err(reason) => Self {
                refused: Some(reason.to_string()),
                motion: match reason {
                    DriveError::Unobservable { motion, .. } => Some(*motion),
                    _ => None,
                },
                ..Self::default()
            },
        }
    }
}

/// The random error of the odometry.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseReport {
    /// `k_r`: variance of the right wheel's travel per metre, m.
    pub k_right_m: f64,
    /// `k_l`: variance of the left wheel's travel per metre, m.
    pub k_left_m: f64,
    /// Bump-free laps the fit used.
    pub laps: usize,
    /// Share of them whose return position fell inside its 95% ellipse.
    pub share_inside_95: f64,
}

/// The UMBmark figures.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct UmbmarkReport {
    /// Clockwise runs.
    pub cw: DirectionFigures,
    /// Counter-clockwise runs.
    pub ccw: DirectionFigures,
    /// `E_max,syst`, m.
    pub e_max_syst_m: f64,
    /// alpha (x-based, used for the correction), deg.
    pub alpha_deg: f64,
    /// beta (x-based, used for the correction), deg.
    pub beta_deg: f64,
    /// alpha from the y coordinates, deg.
    pub alpha_y_deg: f64,
    /// beta from the y coordinates, deg.
    pub beta_y_deg: f64,
    /// Radius of the curved legs, m; null for straight legs.
    pub radius_m: Option<f64>,
    /// `E_d`.
    pub e_d: f64,
    /// `E_b`.
    pub e_b: f64,
    /// `A`, `B` or `A+B`.
    pub error_type: ErrorKind,
    /// The total rotations that show the error type.
    pub rotations: Rotations,
}

impl UmbmarkReport {
    fn of(f: &Figures) -> Self {
        Self {
            cw: f.cw,
            ccw: f.ccw,
            e_max_syst_m: f.e_max_syst_m,
            alpha_deg: f.alpha_deg,
            beta_deg: f.beta_deg,
            alpha_y_deg: f.alpha_y_deg,
            beta_y_deg: f.beta_y_deg,
            radius_m: f.radius_m,
            e_d: f.e_d,
            e_b: f.e_b,
            error_type: f.error_type,
            rotations: f.rotations,
        }
    }
}

/// Figures after correction.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct AfterReport {
    /// `E_max,syst` of the corrected dead reckoning, m.
    pub e_max_syst_m: f64,
    /// Clockwise runs.
    pub cw: DirectionFigures,
    /// Counter-clockwise runs.
    pub ccw: DirectionFigures,
}

/// Figures that do not flatter the correction.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HonestReport {
    /// How far from its start each lap returns with the correction fitted
    /// without it (mean distance, m), before, and the random floor; null
    /// with fewer than 2 laps a direction (absent in older reports).
    #[serde(default)]
    pub held_out: Option<HeldOut>,
    /// E_max,syst after correction by leave-one-out (each lap corrected with
    /// parameters fitted without it), m; null with fewer than 2 laps a
    /// direction. For UMBmark, built on means, this is the in-sample figure
    /// to first order: it cannot show over-fitting (`held_out` can).
    pub e_max_syst_after_loo_m: Option<f64>,
    /// Scatter of the corrected cw return positions (standard error of the mean).
    pub cw: Option<Scatter>,
    /// Scatter of the corrected ccw return positions.
    pub ccw: Option<Scatter>,
    /// Whether E_max,syst after correction exceeds 3 SEM (another round of
    /// calibration would help, as the paper iterates).
    pub another_round_advised: Option<bool>,
}

/// `A`, `B`, `A+B`, or `not measured`.
pub fn error_kind_label(kind: ErrorKind) -> &'static str {
    match kind {
        ErrorKind::A => "A",
        ErrorKind::B => "B",
        ErrorKind::Both => "A+B",
        ErrorKind::NotMeasured => "not measured",
    }
}

fn robot_report(robot: &RobotParams, square_side_m: f64, estimated: bool) -> RobotReport {
    RobotReport {
        wheelbase_m: robot.wheelbase_m,
        wheel_diameter_m: robot.wheel_diameter_m,
        ticks_per_rev: robot.ticks_per_rev,
        square_side_m,
        square_side_estimated: estimated,
        counter_bits: robot.counter_bits,
        ros2: robot.ros2.clone(),
    }
}

impl Report {
    /// The report of a calibration.
    pub fn new(calibration: &Calibration) -> Self {
        let umbmark = calibration.umbmark.as_ref().ok();
        Self {
            schema_version: SCHEMA_VERSION,
            input: calibration
                .run
                .recordings
                .iter()
                .map(|i| i.input.path.clone())
                .collect(),
            sources: calibration
                .run
                .recordings
                .iter()
                .map(SourceReport::of)
                .collect(),
            measured_returns: calibration.run.measured_returns.clone(),
            robot: robot_report(
                &calibration.run.robot,
                calibration.run.square_side_m,
                calibration.run.square_side_estimated,
            ),
            laps: calibration
                .laps
                .iter()
                .enumerate()
                .map(|(i, calibrated)| (i, &calibrated.measured, calibrated))
                .map(|(i, lap, calibrated)| LapReport {
                    index: i + 1,
                    error_after: Some(calibrated.after.error),
                    ellipse_95: calibrated.noise.map(|n| n.ellipse_95),
                    spread: calibrated.noise.and_then(|n| n.spread),
                    ..LapReport::measured(lap)
                })
                .chain(
                    calibration
                        .one_way_laps
                        .iter()
                        .enumerate()
                        .map(|(i, lap)| LapReport {
                            index: calibration.laps.len() + i + 1,
                            ..LapReport::measured(lap)
                        }),
                )
                .collect(),
            skipped: calibration
                .run
                .skipped
                .iter()
                .map(SkippedReport::of)
                .collect(),
            umbmark: umbmark.map(|u| UmbmarkReport::of(&u.figures)),
            umbmark_refused: calibration.umbmark.as_ref().err().cloned(),
            correction: calibration.correction(),
            correction_from: if umbmark.is_some() {
                "umbmark"
            } else {
                "drive"
            }
            .to_string(),
            after_correction: umbmark.map(|u| AfterReport {
                e_max_syst_m: u.after.figures.e_max_syst_m,
                cw: u.after.figures.cw,
                ccw: u.after.figures.ccw,
            }),
            honest: umbmark.map(|u| HonestReport {
                held_out: u.after.held_out,
                e_max_syst_after_loo_m: u.after.leave_one_out.map(|f| f.e_max_syst_m),
                cw: u.after.scatter.cw,
                ccw: u.after.scatter.ccw,
                another_round_advised: u.after.another_round,
            }),
            nonsystematic: umbmark.and_then(|u| u.nonsystematic),
            exact: match umbmark {
                Some(u) => ExactReport::of(&u.exact),
                None => ExactReport {
                    refused: Some("no laps: see the drive-wide calibration".to_string()),
                    ..ExactReport::default()
                },
            },
            random_error: umbmark
                .and_then(|u| u.wheel_noise.as_ref())
                .map(|fit| NoiseReport {
                    k_right_m: fit.noise.k_right_m,
                    k_left_m: fit.noise.k_left_m,
                    laps: fit.laps,
                    share_inside_95: fit.share_inside_95,
                }),
            drive: DriveReport::of(calibration),
            warnings: calibration
                .run
                .warnings
                .iter()
                .map(Diagnostic::notice)
                .collect(),
        }
    }

    /// The report of UMBmark from measured returns alone: the figures and
    /// the correction; nothing after correction (the robot has to drive
    /// the square again for that), no exact or drive-wide calibration.
    pub fn of_returns(returns: &ReturnsCalibration) -> Self {
        let none = |why: &str| Some(why.to_string());
        Self {
            schema_version: SCHEMA_VERSION,
            input: vec![returns.source.clone()],
            sources: Vec::new(),
            measured_returns: Some(returns.source.clone()),
            robot: robot_report(&returns.robot, returns.square_side_m, false),
            laps: returns
                .returns
                .iter()
                .enumerate()
                .map(|(i, (direction, error))| LapReport {
                    index: i + 1,
                    input: returns.source.clone(),
                    direction: *direction,
                    bumps: false,
                    start_time_ns: 0,
                    end_time_ns: 0,
                    rest_before_ns: 0,
                    rest_after_ns: 0,
                    error: *error,
                    error_after: None,
                    legs_m: [f64::NAN; 4],
                    turns_deg: [f64::NAN; 4],
                    heading_correction_deg: 0.0,
                    settled: Settled::default(),
                    ellipse_95: None,
                    spread: None,
                })
                .collect(),
            skipped: Vec::new(),
            umbmark: Some(UmbmarkReport::of(&returns.figures)),
            umbmark_refused: None,
            correction: returns.correction,
            correction_from: "umbmark".to_string(),
            after_correction: None,
            honest: None,
            nonsystematic: None,
            exact: ExactReport {
                refused: none("measured returns alone: no path to fit"),
                ..ExactReport::default()
            },
            random_error: None,
            drive: DriveReport {
                refused: none("measured returns alone: no drive recorded"),
                ..DriveReport::default()
            },
            warnings: if returns.headings_measured {
                Vec::new()
            } else {
                vec![Notice {
                    code: "headings_not_measured".to_string(),
                    message: "the returns file has no theta_rad for every row: the headings' figures (mean eps_theta) are not known".to_string(),
                }]
            },
        }
    }

    /// The report as pretty-printed JSON, newline-terminated.
    pub fn to_json(&self) -> String {
        let mut text = serde_json::to_string_pretty(self).expect("reports serialise");
        text.push('\n');
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reports_of_schema_version_1_read_with_their_messages_uncoded() {
        let text = include_str!("../../fixtures/reports/report-v1.json");
        let report: Report = serde_json::from_str(text).expect("a version 1 report reads");
        assert_eq!(report.schema_version, 1);
        assert_eq!(report.warnings.len(), 2);
        assert!(report.warnings.iter().all(|w| w.code == Notice::UNCODED));
        assert!(report.warnings[1].message.starts_with("only 4 ccw laps"));
        assert_eq!(report.skipped.len(), 1);
        assert_eq!(report.skipped[0].reason.code, Notice::UNCODED);
        assert!(
            report.skipped[0]
                .reason
                .message
                .contains("ends while the robot moves")
        );
    }

    #[test]
    fn notices_are_written_with_their_code_and_message() {
        let notice = Notice {
            code: "few_laps".into(),
            message: "only 4 ccw laps".into(),
        };
        let text = serde_json::to_string(&notice).unwrap();
        assert_eq!(text, r#"{"code":"few_laps","message":"only 4 ccw laps"}"#);
        assert_eq!(serde_json::from_str::<Notice>(&text).unwrap(), notice);
    }
}
