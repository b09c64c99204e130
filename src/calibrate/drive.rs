//! Stage `drive`: the exact calibration over a whole drive, laps or not.
//!
//! In: the robot's nominal parameters and, per recording, its cleaned
//! encoder samples and its ground truth along the path ([`DriveData`]).
//! Out: a [`DriveCalibration`] (`E_d`, `E_b`, `E_s` and the ground truth's
//! frame on the robot, with block standard errors; what was left out and
//! down-weighted, the kinds of motion, and held-out errors per stretch
//! length), or why the drive cannot give one ([`DriveError`]).
//!
//! The ground truth is first checked against the nominal odometry pose by
//! pose: a pose that moves far more than the wheels allow (a localiser's
//! correction, a glitch), ground truth that moves while the wheels stand
//! still (the robot carried) and a gap longer than
//! [`DriveOptions::max_gap_ns`] end a chain; the next starts after them.
//! Those are left out and counted. Each chain is cut into stretches of
//! about [`DriveOptions::stretch_m`] of wheel travel, or ending where the
//! robot comes to rest; the residual of a stretch is its dead-reckoned
//! motion minus the robot's true one (the ground truth's, moved from the
//! tracked body to the axle by the fitted [`FrameOffset`]). The fit is
//! Gauss-Newton over each stretch's linearisation in the six unknowns,
//! with Huber's weights on each stretch's residual (reweighted on the
//! linearisation until they settle), so a slip or a glitch that passed
//! the checks cannot steer it. The stretches are then dealt, in time order,
//! into contiguous blocks, and each block is left out in turn: the spread
//! of those fits gives the standard errors (correlated errors stay within a
//! block), and each fit, judged on the block it left out, gives the
//! held-out error over stretches of each length.

use nalgebra::{SMatrix, SVector, Vector3};
use rayon::prelude::*;

use crate::{
    calibrate::exact::{self, ExactError, Track, WheelErrors},
    config::RobotParams,
    math::{Pose2, heading_rad, wrap_angle_rad},
    odometry::{DeadReckoner, OdometryParams},
    samples::{EncoderSample, PoseSample},
};

/// One recording's drive: its cleaned encoder samples and its ground truth,
/// each by time. Held in memory while the recording streams, so each is
/// bounded: past [`MAX_ENCODER_SAMPLES`] (or [`MAX_TRUTH_POSES`]) every
/// other sample kept is dropped and from then on one in twice as many is
/// kept (a 100 Hz hour keeps its rate; a 1 kHz day is thinned to tens of
/// hertz, which the exact arcs of the dead reckoning follow).
#[derive(Debug, Clone, Default)]
pub struct DriveData {
    /// Encoder samples, cleaned, by time.
    pub encoders: Vec<EncoderSample>,
    /// Ground-truth poses, by time (the poses measured at once where the
    /// source has such).
    pub truth: Vec<PoseSample>,
    encoders_seen: u64,
    encoder_stride: u64,
    truth_seen: u64,
    truth_stride: u64,
}

/// Most encoder samples a recording's drive holds (10 MB).
pub const MAX_ENCODER_SAMPLES: usize = 400_000;
/// Most ground-truth poses a recording's drive holds (12 MB).
pub const MAX_TRUTH_POSES: usize = 200_000;

/// Keeps one in `stride` of the items offered, halving the kept ones and
/// doubling the stride whenever `max` are held.
fn keep_thinned<T>(items: &mut Vec<T>, seen: &mut u64, stride: &mut u64, item: T, max: usize) {
    let every = (*stride).max(1);
    if (*seen).is_multiple_of(every) {
        items.push(item);
        if items.len() >= max {
            let mut index = 0;
            items.retain(|_| {
                index += 1;
                index % 2 == 1
            });
            *stride = every * 2;
        }
    }
    *seen += 1;
}

impl DriveData {
    /// The drive of these samples, thinned and settled as when streamed.
    pub fn new(encoders: Vec<EncoderSample>, truth: Vec<PoseSample>) -> Self {
        let mut data = Self::default();
        encoders.into_iter().for_each(|s| data.push_encoder(s));
        truth.into_iter().for_each(|p| data.push_truth(p));
        data.settle();
        data
    }

    /// Adds a cleaned encoder sample (in time order).
    pub fn push_encoder(&mut self, sample: EncoderSample) {
        keep_thinned(
            &mut self.encoders,
            &mut self.encoders_seen,
            &mut self.encoder_stride,
            sample,
            MAX_ENCODER_SAMPLES,
        );
    }

    /// Adds a ground-truth pose.
    pub fn push_truth(&mut self, pose: PoseSample) {
        keep_thinned(
            &mut self.truth,
            &mut self.truth_seen,
            &mut self.truth_stride,
            pose,
            MAX_TRUTH_POSES,
        );
    }

    /// Puts the ground truth in order of time, one pose per time, and keeps
    /// the poses measured at once when the source has such (a TF chain's
    /// poses between its slow link's samples are interpolated).
    pub fn settle(&mut self) {
        self.truth.sort_by_key(|s| s.time_ns);
        self.truth.dedup_by_key(|s| s.time_ns);
        let measured = |s: &PoseSample| s.measured_ns == [s.time_ns; 2];
        if self.truth.iter().filter(|s| measured(s)).count() >= 2 {
            self.truth.retain(measured);
        }
        if self.encoder_stride > 1 || self.truth_stride > 1 {
            log::info!(
                "drive held at one encoder sample in {} and one ground-truth pose in {}",
                self.encoder_stride.max(1),
                self.truth_stride.max(1)
            );
        }
    }
}

/// Options of the drive-wide calibration.
#[derive(Debug, Clone)]
pub struct DriveOptions {
    /// Wheel travel (mean of both wheels' distances) after which a stretch
    /// ends, m.
    pub stretch_m: f64,
    /// Length a stretch's heading residual is weighted by, m: a heading
    /// error at a stretch's end moves the position by this much per radian
    /// over the next half stretch. (The wheels' share of the heading, b/2,
    /// which the fit of laps uses, makes heading errors cheap for a small
    /// robot: on the real sets the fit then traded them for position
    /// residuals, and the heading errors carried into the later stretches;
    /// see ACCURACY.md.)
    pub heading_weight_m: f64,
    /// Least wheel travel of a stretch that ends at a rest, m.
    pub min_stretch_m: f64,
    /// Longest time between two ground-truth poses inside a stretch, ns.
    pub max_gap_ns: i64,
    /// A ground-truth motion between two poses that differs from the
    /// odometry's by more than this plus [`DriveOptions::jump_share`] of the
    /// travel is a jump, m.
    pub jump_m: f64,
    /// The same for the heading, rad.
    pub jump_rad: f64,
    /// Share of the motion itself a jump must exceed besides.
    pub jump_share: f64,
    /// Blocks in time for the standard errors, at most.
    pub blocks: usize,
    /// Blocks in time for the held-out errors (longer, for long stretches).
    pub holdout_blocks: usize,
    /// Fewest stretches per block.
    pub min_stretches_per_block: usize,
    /// Fewest stretches starting or ending in motion for the clock offset
    /// to be fitted (elsewhere the clocks do not enter).
    pub min_moving_ends: usize,
    /// The clock offset is used when it is at least this many standard
    /// errors from zero.
    pub clock_significance: f64,
    /// Huber's threshold, in robust standard deviations of a residual.
    pub huber_k: f64,
    /// Gauss-Newton steps at most (each reweighted to convergence on the
    /// linearisation).
    pub max_rounds: usize,
    /// Least straight travel, m (the scale and the diameter ratio).
    pub min_straight_m: f64,
    /// Least turning each way, rad (the wheelbase, and the diameter ratio
    /// apart from it).
    pub min_turn_rad: f64,
    /// The fit is refused above this condition number.
    pub max_condition: f64,
    /// Encoder samples are merged while dead reckoning stays this close, m.
    pub merge_tolerance_m: f64,
    /// Stretch lengths of the held-out errors, m (10 m is the headline).
    pub holdout_lengths_m: Vec<f64>,
}

impl Default for DriveOptions {
    fn default() -> Self {
        Self {
            stretch_m: 1.0,
            heading_weight_m: 0.5,
            min_stretch_m: 0.02,
            max_gap_ns: 500_000_000,
            jump_m: 0.02,
            jump_rad: 0.05,
            jump_share: 0.2,
            blocks: 30,
            holdout_blocks: 10,
            min_stretches_per_block: 5,
            min_moving_ends: 20,
            clock_significance: 2.0,
            huber_k: 3.0,
            max_rounds: 12,
            min_straight_m: 10.0,
            min_turn_rad: 2.0 * std::f64::consts::PI,
            max_condition: 1e8,
            merge_tolerance_m: 1e-5,
            holdout_lengths_m: vec![1.0, 2.0, 5.0, 10.0, 20.0],
        }
    }
}

/// The held-out length of the headline figure, m.
pub const HOLDOUT_HEADLINE_M: f64 = 10.0;

/// Why a drive gives no calibration.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum DriveError {
    /// No ground truth along the drive.
    #[error(
        "no stretch of the drive has ground truth at both ends ({poses} ground-truth poses{})",
        if *.left_out > 0 { format!(", {} stretches of it left out", .left_out) } else { String::new() }
    )]
    NoStretches {
        /// Ground-truth poses in the drive.
        poses: usize,
        /// Chains ended by jumps, gaps or carrying.
        left_out: usize,
    },
    /// The run was read without ground truth (returns measured by hand).
    #[error(
        "the returns are measured by hand ({}): there is no ground truth along the drive",
        .returns.display()
    )]
    NoGroundTruth {
        /// The returns file.
        returns: std::path::PathBuf,
    },
    /// The drive cannot tell the errors apart.
    #[error("the drive cannot tell E_d, E_b and E_s apart: {}", .reasons.join("; "))]
    Unobservable {
        /// What is missing, and what to drive to fix it.
        reasons: Vec<String>,
        /// The kinds of motion it has.
        motion: MotionShares,
    },
    /// The fit failed or is ill-conditioned.
    #[error(transparent)]
    Fit(#[from] ExactError),
}

/// How much of each kind of motion the stretches used hold.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct MotionShares {
    /// Mean wheel travel of both wheels, m.
    pub travel_m: f64,
    /// Straight travel (turning radius above 5 wheelbases), forward and
    /// back, m.
    pub straight_m: f64,
    /// Of it, in reverse, m.
    pub reverse_m: f64,
    /// Travel along arcs (radius between b/8 and 5 b), m.
    pub arc_m: f64,
    /// Heading turned to the left along arcs, rad.
    pub arc_left_rad: f64,
    /// Heading turned to the right along arcs, rad.
    pub arc_right_rad: f64,
    /// Heading turned to the left on the spot (radius below b/8), rad.
    pub spot_left_rad: f64,
    /// Heading turned to the right on the spot, rad.
    pub spot_right_rad: f64,
}

impl MotionShares {
    /// Heading turned to the left, arcs and on the spot, rad.
    pub fn left_rad(&self) -> f64 {
        self.arc_left_rad + self.spot_left_rad
    }

    /// Heading turned to the right, rad.
    pub fn right_rad(&self) -> f64 {
        self.arc_right_rad + self.spot_right_rad
    }

    fn add_step(&mut self, left_m: f64, right_m: f64, half_b: f64) {
        let ds = 0.5 * (left_m + right_m);
        let turn = (right_m - left_m) / (2.0 * half_b);
        let travel = 0.5 * (left_m.abs() + right_m.abs());
        self.travel_m += travel;
        // Straight: the wheels' travels within 20% of each other (a turning
        // radius above 5 b), as a robot holding its heading drives.
        if turn.abs() * half_b <= 0.1 * ds.abs() {
            self.straight_m += ds.abs();
            if ds < 0.0 {
                self.reverse_m += ds.abs();
            }
        } else if ds.abs() * 8.0 < turn.abs() * 2.0 * half_b {
            if turn > 0.0 {
                self.spot_left_rad += turn;
            } else {
                self.spot_right_rad -= turn;
            }
        } else {
            self.arc_m += ds.abs();
            if turn > 0.0 {
                self.arc_left_rad += turn;
            } else {
                self.arc_right_rad -= turn;
            }
        }
    }

    /// What the drive lacks to tell the errors apart, each with what to
    /// drive.
    fn lacking(&self, options: &DriveOptions) -> Vec<String> {
        let mut reasons = Vec::new();
        let min_deg = options.min_turn_rad.to_degrees();
        for (side, turned) in [("left", self.left_rad()), ("right", self.right_rad())] {
            if turned < 1e-3 {
                reasons.push(format!(
                    "no {side} turns: drive some (at least {min_deg:.0} deg in all)"
                ));
            } else if turned < options.min_turn_rad {
                reasons.push(format!(
                    "only {:.0} deg of {side} turns: drive at least {min_deg:.0} deg",
                    turned.to_degrees()
                ));
            }
        }
        if self.straight_m < options.min_straight_m {
            reasons.push(format!(
                "only {:.1} m of straight travel: drive at least {:.0} m straight",
                self.straight_m, options.min_straight_m
            ));
        }
        reasons
    }
}

/// Where the ground truth could not be used.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LeftOut {
    /// Jumps of the ground truth against the odometry (a localiser's
    /// correction, a glitch).
    pub jumps: Vec<Event>,
    /// The ground truth moved while the wheels stood still (carried).
    pub carried: Vec<Event>,
    /// Gaps of the ground truth while the wheels turned.
    pub gaps: Vec<Event>,
    /// Wheel travel without a stretch (in gaps, after jumps until the next
    /// pose, or in the pieces too short to be one), m.
    pub travel_m: f64,
}

/// A place where the ground truth was left out.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Event {
    /// The recording (index in the run's order).
    pub recording: usize,
    /// Start, ns since the epoch.
    pub start_ns: i64,
    /// End, ns since the epoch.
    pub end_ns: i64,
    /// How far the ground truth moved from where the odometry says, m
    /// (for a gap, the wheel travel in it).
    pub size_m: f64,
}

/// How the robust loss treated the stretches.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Robust {
    /// Robust standard deviation of one coordinate of a stretch's residual
    /// (its median norm over 1.538), m.
    pub scale_m: f64,
    /// Residual norm above which a stretch is down-weighted, m.
    pub threshold_m: f64,
    /// Stretches down-weighted.
    pub down_weighted: usize,
    /// Share of the total weight they lost (0: none, 1: all).
    pub weight_lost: f64,
    /// Gauss-Newton steps (linearisations of the drive).
    pub rounds: usize,
}

/// The held-out errors over stretches of one length.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HoldoutRow {
    /// Path length of the stretches (centre distance travelled), m.
    pub length_m: f64,
    /// Stretches of it judged.
    pub stretches: usize,
    /// RMS position error with the nominal parameters, m.
    pub before_m: f64,
    /// RMS position error with the parameters fitted without the block, m.
    pub after_m: f64,
}

/// The held-out errors: each block judged with the fit made without it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Holdout {
    /// RMS position error per [`HOLDOUT_HEADLINE_M`] of travel with the
    /// nominal parameters, m (none when no block holds that much travel in
    /// one chain).
    pub before_m: Option<f64>,
    /// The same with the parameters fitted without the block, m.
    pub after_m: Option<f64>,
    /// Per stretch length.
    pub by_length: Vec<HoldoutRow>,
}

/// Where the ground truth's frame sits on the robot: its pose in the
/// robot's kinematic frame (x forward from the wheel axle's centre, y to
/// the left), so that `ground truth = robot * offset`. A motion-capture
/// body is seldom placed exactly over the axle, nor aligned with it.
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct FrameOffset {
    /// Forward, m.
    pub x_m: f64,
    /// To the left, m.
    pub y_m: f64,
    /// Yaw, rad.
    pub yaw_rad: f64,
}

impl FrameOffset {
    fn pose(&self) -> Pose2 {
        crate::math::pose2(self.x_m, self.y_m, self.yaw_rad)
    }

    /// The robot's motion between two ground-truth poses whose relative
    /// motion is `truth_motion`.
    fn robot_motion(&self, truth_motion: &Pose2) -> Pose2 {
        let offset = self.pose();
        offset * truth_motion * offset.inverse()
    }
}

/// Number of unknowns: `E_d`, `E_b`, `E_s`, the frame offset (x, y, yaw)
/// and the clock offset.
const UNKNOWNS: usize = 7;

/// Index of the clock offset among the unknowns.
const CLOCK: usize = 6;

/// The unknowns.
type Params = SVector<f64, UNKNOWNS>;

/// One point of the fit, by its parts.
#[derive(Debug, Clone, Copy)]
struct Fitted {
    errors: WheelErrors,
    frame: FrameOffset,
    /// The ground truth stamped t is the robot's pose at the encoders'
    /// time t + this, s.
    clock_offset_s: f64,
}

fn params(errors: &WheelErrors, frame: &FrameOffset, clock_offset_s: f64) -> Params {
    Params::from_column_slice(&[
        errors.e_d,
        errors.e_b,
        errors.e_s,
        frame.x_m,
        frame.y_m,
        frame.yaw_rad,
        clock_offset_s,
    ])
}

fn split(p: &Params) -> Fitted {
    Fitted {
        errors: WheelErrors {
            e_d: p[0],
            e_b: p[1],
            e_s: p[2],
        },
        frame: FrameOffset {
            x_m: p[3],
            y_m: p[4],
            yaw_rad: p[5],
        },
        clock_offset_s: p[CLOCK],
    }
}

/// The clock offset between the ground truth and the encoders, or why the
/// drive cannot give it.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ClockOffset {
    /// The ground truth stamped t is the robot's pose at the encoders' time
    /// t + this, s (null when not estimated).
    pub offset_s: Option<f64>,
    /// Its standard error, s.
    pub standard_error_s: Option<f64>,
    /// Whether the errors were fitted with it; else with the clocks taken
    /// as equal (it was within two standard errors of zero, or not
    /// estimated).
    pub used: bool,
    /// Stretches that start or end in motion (where the clocks enter).
    pub moving_ends: usize,
    /// Why it was not estimated (then taken as zero).
    pub not_estimated: Option<String>,
}

/// The drive-wide calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DriveCalibration {
    /// The errors that fit the drive best.
    pub errors: WheelErrors,
    /// Standard errors, from the fits each made without one block.
    pub standard_errors: WheelErrors,
    /// The ground truth's frame on the robot, fitted with the errors.
    pub frame: FrameOffset,
    /// Its standard errors.
    pub frame_standard_errors: FrameOffset,
    /// The clock offset between the ground truth and the encoders, fitted
    /// with the errors where stretches end in motion.
    pub clock: ClockOffset,
    /// Blocks in time.
    pub blocks: usize,
    /// Condition number of the normal equations at the optimum.
    pub condition: f64,
    /// RMS of a stretch's residual coordinate at the optimum (weighted), m.
    pub rms_residual_m: f64,
    /// Stretches used.
    pub stretches: usize,
    /// The kinds of motion in them.
    pub motion: MotionShares,
    /// Where the ground truth was left out.
    pub left_out: LeftOut,
    /// What the robust loss did.
    pub robust: Robust,
    /// Held-out errors.
    pub holdout: Holdout,
}

impl DriveCalibration {
    /// The odometry with the fitted errors.
    pub fn odometry(&self, robot: &RobotParams) -> OdometryParams {
        self.errors.odometry(robot)
    }
}

/// A stretch of the drive.
#[derive(Debug, Clone)]
struct Stretch {
    track: Track,
    /// Chain it belongs to: consecutive stretches of one chain share ends.
    chain: usize,
    /// Path length of the centre (nominal odometry), m.
    path_m: f64,
    /// The nominal odometry around the start and around the end, each in
    /// its own frame: where a clock offset moves the ends.
    ends: [LocalPath; 2],
}

/// How far around a stretch's end its local path reaches, ns: the largest
/// clock offset the fit can take.
const LOCAL_REACH_NS: i64 = 300_000_000;

/// The spacing of a local path's poses, ns.
const LOCAL_STEP_NS: i64 = 10_000_000;

/// Poses of a local path: -reach to +reach in steps.
const LOCAL_POSES: usize = (2 * LOCAL_REACH_NS / LOCAL_STEP_NS) as usize + 1;

/// The nominal odometry around one time, relative to its pose there, on a
/// grid of times (x, y, heading unwrapped): a clock offset of the ground
/// truth moves the stretch's end along it.
#[derive(Debug, Clone)]
struct LocalPath {
    poses: Box<[Vector3<f64>; LOCAL_POSES]>,
}

impl LocalPath {
    /// The local path of `encoders` around `time_ns`.
    fn around(encoders: &[EncoderSample], time_ns: i64, nominal: OdometryParams) -> Self {
        let from = encoders
            .partition_point(|s| s.time_ns <= time_ns - LOCAL_REACH_NS)
            .saturating_sub(1);
        let to = encoders
            .partition_point(|s| s.time_ns < time_ns + LOCAL_REACH_NS)
            .min(encoders.len().saturating_sub(1));
        // The odometry at the samples, then on the grid by one walk along
        // them (a grid time outside the samples takes the nearest end).
        let mut reckoner = DeadReckoner::new(nominal, Pose2::identity());
        let path: Vec<(i64, Vector3<f64>)> = encoders
            .get(from..=to)
            .unwrap_or(&[])
            .iter()
            .map(|sample| {
                reckoner.update(sample);
                let p = reckoner.position_m();
                (
                    sample.time_ns,
                    Vector3::new(p.x, p.y, reckoner.heading_rad()),
                )
            })
            .collect();
        let mut k = 0;
        let mut at = |t: i64| -> Vector3<f64> {
            while k < path.len() && path[k].0 <= t {
                k += 1;
            }
            match k {
                0 => path.first().map_or_else(Vector3::zeros, |p| p.1),
                k if k >= path.len() => path.last().map_or_else(Vector3::zeros, |p| p.1),
                k => {
                    let ((t0, q0), (t1, q1)) = (path[k - 1], path[k]);
                    q0 + (q1 - q0) * ((t - t0) as f64 / (t1 - t0) as f64)
                }
            }
        };
        let grid: Vec<Vector3<f64>> = (0..LOCAL_POSES)
            .map(|i| at(time_ns - LOCAL_REACH_NS + i as i64 * LOCAL_STEP_NS))
            .collect();
        // The grid's middle is the time itself.
        let origin = pose_of(&grid[LOCAL_POSES / 2]).inverse();
        let poses: Vec<Vector3<f64>> = grid
            .iter()
            .map(|q| {
                let pose = origin * pose_of(q);
                let t = pose.translation.vector;
                Vector3::new(t.x, t.y, q.z - grid[LOCAL_POSES / 2].z)
            })
            .collect();
        Self {
            poses: poses.try_into().expect("LOCAL_POSES poses"),
        }
    }

    /// The robot's motion from the time to `offset_s` later (interpolated;
    /// beyond the reach, the pose at its end).
    fn motion(&self, offset_s: f64) -> Pose2 {
        let k = (offset_s * 1e9 + LOCAL_REACH_NS as f64) / LOCAL_STEP_NS as f64;
        let k = k.clamp(0.0, (LOCAL_POSES - 1) as f64);
        let i = (k.floor() as usize).min(LOCAL_POSES - 2);
        let f = k - i as f64;
        pose_of(&(self.poses[i] + (self.poses[i + 1] - self.poses[i]) * f))
    }

    /// Whether the robot moves within a stride of the time.
    fn moving(&self) -> bool {
        let mid = LOCAL_POSES / 2;
        let (a, b) = (self.poses[mid - 1], self.poses[mid + 1]);
        (b.xy() - a.xy()).norm() > STILL_M || (b.z - a.z).abs() * 0.1 > STILL_M
    }
}

impl Stretch {
    /// Whether the stretch starts or ends in motion.
    fn ends_moving(&self) -> bool {
        self.ends.iter().any(LocalPath::moving)
    }

    /// The dead-reckoned motion `reckoned` (between the encoder times of
    /// the ground truth's ends) moved to the times a clock offset of
    /// `offset_s` says: `P(a + dt)^-1 P(b + dt)`.
    fn shifted(&self, reckoned: &Pose2, offset_s: f64) -> Pose2 {
        if offset_s == 0.0 {
            return *reckoned;
        }
        self.ends[0].motion(offset_s).inverse() * reckoned * self.ends[1].motion(offset_s)
    }
}

/// The nominal odometry interpolated at the ground-truth times.
struct Aligned {
    /// Index of the truth pose.
    truth: usize,
    /// Dead-reckoned pose (heading unwrapped), cumulative wheel travel and
    /// cumulative path length of the centre.
    odometry: Vector3<f64>,
    travel_m: f64,
    path_m: f64,
}

/// The nominal odometry at each ground-truth time inside the encoders'
/// span.
fn align(nominal: OdometryParams, data: &DriveData) -> Vec<Aligned> {
    let mut reckoner = DeadReckoner::with_exact_arcs(nominal, Pose2::identity());
    let (mut travel, mut path) = (0.0, 0.0);
    let mut out = Vec::with_capacity(data.truth.len());
    let mut next = data.truth.iter().enumerate().peekable();
    let mut previous: Option<(i64, Vector3<f64>, f64, f64)> = None;
    for sample in &data.encoders {
        let step = reckoner.update(sample);
        travel += 0.5 * (step.left_m.abs() + step.right_m.abs());
        path += step.distance_m.abs();
        let p = reckoner.position_m();
        let q1 = Vector3::new(p.x, p.y, reckoner.heading_rad());
        let t1 = sample.time_ns;
        while let Some(&(i, truth)) = next.peek() {
            if truth.time_ns > t1 {
                break;
            }
            next.next();
            let Some((t0, q0, travel0, path0)) = previous else {
                // Before the first encoder sample: outside the span.
                if truth.time_ns == t1 {
                    out.push(Aligned {
                        truth: i,
                        odometry: q1,
                        travel_m: travel,
                        path_m: path,
                    });
                }
                continue;
            };
            let f = if t1 > t0 {
                (truth.time_ns - t0) as f64 / (t1 - t0) as f64
            } else {
                1.0
            };
            out.push(Aligned {
                truth: i,
                odometry: q0 + (q1 - q0) * f,
                travel_m: travel0 + (travel - travel0) * f,
                path_m: path0 + (path - path0) * f,
            });
        }
        previous = Some((t1, q1, travel, path));
    }
    out
}

fn pose_of(q: &Vector3<f64>) -> Pose2 {
    crate::math::pose2(q.x, q.y, q.z)
}

/// Travel below which two poses are at rest, m (a tenth of a millimetre).
const STILL_M: f64 = 1e-4;

/// The stretches of one recording's drive, and what was left out.
fn stretches_of(
    recording: usize,
    data: &DriveData,
    nominal: OdometryParams,
    options: &DriveOptions,
    first_chain: usize,
    left_out: &mut LeftOut,
) -> Vec<Stretch> {
    let aligned = align(nominal, data);
    let truth = |a: &Aligned| &data.truth[a.truth];
    // Chains: runs of aligned poses with no jump, gap or carry between them.
    let mut chains: Vec<std::ops::Range<usize>> = Vec::new();
    let mut chain_start = 0;
    let mut still_since: Option<usize> = None;
    // How far each ground-truth motion is from the odometry's, in parallel
    // (each pair on its own).
    let offsets: Vec<(f64, f64)> = aligned
        .par_windows(2)
        .map(|w| {
            let (a, b) = (&w[0], &w[1]);
            let odometry = pose_of(&a.odometry).inverse() * pose_of(&b.odometry);
            let true_motion = truth(a).pose_in_world.inverse() * truth(b).pose_in_world;
            let off_m = (odometry.translation.vector - true_motion.translation.vector).norm();
            let turned = b.odometry.z - a.odometry.z;
            (
                off_m,
                wrap_angle_rad(turned - heading_rad(&true_motion)).abs(),
            )
        })
        .collect();
    for i in 1..aligned.len() {
        let (a, b) = (&aligned[i - 1], &aligned[i]);
        let (ta, tb) = (truth(a), truth(b));
        let travel = b.travel_m - a.travel_m;
        let (off_m, off_rad) = offsets[i - 1];
        let mut cut = false;
        if tb.time_ns - ta.time_ns > options.max_gap_ns {
            cut = true;
            if travel > STILL_M {
                left_out.gaps.push(Event {
                    recording,
                    start_ns: ta.time_ns,
                    end_ns: tb.time_ns,
                    size_m: travel,
                });
            }
        } else if off_m > options.jump_m + options.jump_share * travel
            || off_rad > options.jump_rad + options.jump_share * (b.odometry.z - a.odometry.z).abs()
        {
            cut = true;
            note(
                &mut left_out.jumps,
                Event {
                    recording,
                    start_ns: ta.time_ns,
                    end_ns: tb.time_ns,
                    size_m: off_m,
                },
            );
        }
        // Carried: the wheels still, the ground truth drifting away from
        // where the rest began.
        if travel <= STILL_M {
            let since = *still_since.get_or_insert(i - 1);
            let moved = (truth(&aligned[since]).pose_in_world.inverse() * tb.pose_in_world)
                .translation
                .vector
                .norm();
            if !cut && moved > options.jump_m {
                cut = true;
                note(
                    &mut left_out.carried,
                    Event {
                        recording,
                        start_ns: truth(&aligned[since]).time_ns,
                        end_ns: tb.time_ns,
                        size_m: moved,
                    },
                );
            }
        } else {
            still_since = None;
        }
        if cut {
            if i - 1 > chain_start {
                chains.push(chain_start..i);
            }
            left_out.travel_m += travel;
            chain_start = i;
        }
    }
    if aligned.len() > chain_start + 1 {
        chains.push(chain_start..aligned.len());
    }

    let mut ends = Vec::new();
    for (c, chain) in chains.into_iter().enumerate() {
        let at = &aligned[chain.clone()];
        let moving = |k: usize| k + 1 < at.len() && at[k + 1].travel_m - at[k].travel_m > STILL_M;
        let mut start = 0;
        let mut k = 0;
        while k + 1 < at.len() {
            k += 1;
            let travel = at[k].travel_m - at[start].travel_m;
            let rests = !moving(k);
            if travel >= options.stretch_m || (rests && travel >= options.min_stretch_m) {
                ends.push((&at[start], &at[k], first_chain + c));
                start = k;
            }
            if rests {
                // Too little motion for a stretch is dropped; the next
                // stretch starts where motion resumes (what creeps during
                // the rest is left out of both odometry and ground truth).
                left_out.travel_m += at[k].travel_m - at[start].travel_m;
                while k + 1 < at.len() && !moving(k) {
                    k += 1;
                }
                start = k;
            }
        }
    }
    // Merging each stretch's samples is most of the work: in parallel.
    ends.into_par_iter()
        .map(|(from, to, chain)| make_stretch(data, from, to, chain, nominal, options))
        .collect()
}

/// Adds `event` to `events`, or lengthens the last one when `event`
/// continues it (the poses of one carry, a glitch and its return).
fn note(events: &mut Vec<Event>, event: Event) {
    match events.last_mut() {
        Some(last) if last.recording == event.recording && last.end_ns >= event.start_ns => {
            last.end_ns = event.end_ns;
            last.size_m = last.size_m.max(event.size_m);
        }
        _ => events.push(event),
    }
}

fn make_stretch(
    data: &DriveData,
    from: &Aligned,
    to: &Aligned,
    chain: usize,
    nominal: OdometryParams,
    options: &DriveOptions,
) -> Stretch {
    let (a, b) = (data.truth[from.truth], data.truth[to.truth]);
    let encoders = &data.encoders;
    let first = encoders
        .partition_point(|s| s.time_ns <= a.time_ns)
        .saturating_sub(1);
    let last = encoders
        .partition_point(|s| s.time_ns < b.time_ns)
        .min(encoders.len() - 1);
    let points = vec![(a.time_ns, a.pose_in_world), (b.time_ns, b.pose_in_world)];
    let track = Track::new(
        &encoders[first..=last],
        points,
        nominal,
        options.merge_tolerance_m,
    );
    Stretch {
        track,
        chain,
        path_m: to.path_m - from.path_m,
        ends: [
            LocalPath::around(encoders, a.time_ns, nominal),
            LocalPath::around(encoders, b.time_ns, nominal),
        ],
    }
}

/// The kinds of motion in the stretches.
fn motion_of(stretches: &[Stretch], nominal: OdometryParams) -> MotionShares {
    let mut motion = MotionShares::default();
    for stretch in stretches {
        let mut reckoner = DeadReckoner::new(nominal, Pose2::identity());
        for sample in &stretch.track.encoders {
            let step = reckoner.update(sample);
            motion.add_step(step.left_m, step.right_m, 0.5 * nominal.wheelbase_m);
        }
    }
    motion
}

/// The stretches' residuals and their derivatives in the six unknowns at
/// one point: each stretch's residual is smooth in them, so the fit steps
/// from a linearisation (forward differences, as the exact fit's Jacobian)
/// instead of dead-reckoning the drive at every trial point.
struct Linearised {
    residuals: Vec<Vector3<f64>>,
    jacobians: Vec<SMatrix<f64, 3, UNKNOWNS>>,
    /// Whether the clock offset is fitted; else it stays where it is.
    clock: bool,
}

/// A stretch's residual: its dead-reckoned motion minus the robot's true
/// one, in the frame of its start (x, y, and the heading times
/// `heading_m`).
fn residual(reckoned: &Pose2, truth: &Pose2, heading_m: f64) -> Vector3<f64> {
    let d = reckoned.translation.vector - truth.translation.vector;
    let turn = wrap_angle_rad(heading_rad(reckoned) - heading_rad(truth));
    Vector3::new(d.x, d.y, turn * heading_m)
}

impl Stretch {
    /// The ground truth's motion over the stretch, in its own frame.
    fn truth_motion(&self) -> Pose2 {
        self.track.points[0].1.inverse() * self.track.points[1].1
    }
}

impl Linearised {
    /// The linearisation at `at`; the clock offset's column only when
    /// `clock` (else the offset stays as it is in `at`).
    fn at(
        robot: &RobotParams,
        stretches: &[Stretch],
        at: &Params,
        clock: bool,
        options: &DriveOptions,
    ) -> Self {
        let heading_m = options.heading_weight_m;
        let steps: Vec<f64> = (0..UNKNOWNS)
            .map(|k| {
                if k == CLOCK {
                    // Seconds: a microsecond.
                    1e-6
                } else {
                    JACOBIAN_STEP * at[k].abs().max(1.0)
                }
            })
            .collect();
        let points: Vec<Fitted> = std::iter::once(*at)
            .chain((0..UNKNOWNS).map(|k| {
                let mut up = *at;
                up[k] += steps[k];
                up
            }))
            .map(|p| split(&p))
            .collect();
        let odometry: Vec<OdometryParams> = points[..4]
            .iter()
            .map(|p| p.errors.odometry(robot))
            .collect();
        let (residuals, jacobians) = stretches
            .par_iter()
            .map(|s| {
                let reckoned: Vec<Pose2> = odometry
                    .iter()
                    .map(|o| s.track.reckoned_motions(*o)[0])
                    .collect();
                let truth = s.truth_motion();
                // Point p: its odometry (the wheels' errors moved only in
                // points 1 to 3), frame and clock.
                let at_point = |p: usize| {
                    let point = &points[p];
                    let odometry = if (1..=3).contains(&p) { p } else { 0 };
                    residual(
                        &s.shifted(&reckoned[odometry], point.clock_offset_s),
                        &point.frame.robot_motion(&truth),
                        heading_m,
                    )
                };
                let r = at_point(0);
                let mut j = SMatrix::<f64, 3, UNKNOWNS>::zeros();
                for k in (0..UNKNOWNS).filter(|&k| clock || k != CLOCK) {
                    j.set_column(k, &((at_point(k + 1) - r) / steps[k]));
                }
                (r, j)
            })
            .unzip();
        Self {
            residuals,
            jacobians,
            clock,
        }
    }

    /// The weighted normal equations over the stretches `keep` selects
    /// (with the clock offset held where it is when it is not fitted).
    fn normal(
        &self,
        weights: &[f64],
        keep: impl Fn(usize) -> bool,
    ) -> (SMatrix<f64, UNKNOWNS, UNKNOWNS>, Params) {
        let mut normal = SMatrix::<f64, UNKNOWNS, UNKNOWNS>::zeros();
        let mut gradient = Params::zeros();
        for (i, ((r, j), w)) in self
            .residuals
            .iter()
            .zip(&self.jacobians)
            .zip(weights)
            .enumerate()
        {
            if keep(i) {
                normal += *w * j.transpose() * j;
                gradient += *w * j.transpose() * r;
            }
        }
        if !self.clock {
            normal[(CLOCK, CLOCK)] = 1.0;
        }
        (normal, gradient)
    }

    /// The Gauss-Newton step over the stretches `keep` selects.
    fn step(&self, weights: &[f64], keep: impl Fn(usize) -> bool + Copy) -> Option<Params> {
        let (normal, gradient) = self.normal(weights, keep);
        normal.cholesky().map(|c| -c.solve(&gradient))
    }

    /// The Gauss-Newton step over the stretches `keep` selects, reweighted
    /// with Huber's weights (from the residuals the step leaves) until
    /// they settle, starting from `weights`.
    fn reweighted(
        &self,
        weights: &[f64],
        huber_k: f64,
        keep: impl Fn(usize) -> bool + Copy,
    ) -> Option<(Params, Settled)> {
        let mut weights = weights.to_vec();
        let mut step = self.step(&weights, keep)?;
        let mut robust = None;
        for _ in 0..100 {
            let norms: Vec<f64> = self
                .residuals
                .iter()
                .zip(&self.jacobians)
                .enumerate()
                .filter(|(i, _)| keep(*i))
                .map(|(_, (r, j))| (r + j * step).norm())
                .collect();
            let (kept, scale_m, threshold_m) = huber_weights(&norms, huber_k);
            let mut kept = kept.into_iter();
            let mut change: f64 = 0.0;
            for (i, w) in weights.iter_mut().enumerate() {
                if keep(i) {
                    let next = kept.next().unwrap_or(1.0);
                    change = change.max((next - *w).abs());
                    *w = next;
                }
            }
            let used: Vec<f64> = (0..weights.len())
                .filter(|&i| keep(i))
                .map(|i| weights[i])
                .collect();
            robust = Some(Robust {
                scale_m,
                threshold_m,
                down_weighted: used.iter().filter(|&&w| w < 1.0).count(),
                weight_lost: used.iter().map(|w| 1.0 - w).sum::<f64>() / used.len().max(1) as f64,
                rounds: 0,
            });
            step = self.step(&weights, keep)?;
            if change < 1e-6 {
                break;
            }
        }
        Some((
            step,
            Settled {
                weights,
                robust: robust?,
            },
        ))
    }

    /// Condition number of the weighted normal equations (of the unknowns
    /// fitted).
    fn condition(&self, weights: &[f64]) -> f64 {
        let (normal, _) = self.normal(weights, |_| true);
        let fitted = if self.clock { UNKNOWNS } else { CLOCK };
        let eigen = normal
            .view((0, 0), (fitted, fitted))
            .clone_owned()
            .symmetric_eigenvalues();
        let (min, max) = (eigen.min(), eigen.max());
        if min <= 0.0 { f64::INFINITY } else { max / min }
    }
}

/// Weights that settled, and what they did.
struct Settled {
    weights: Vec<f64>,
    robust: Robust,
}

/// Relative step of the forward differences.
const JACOBIAN_STEP: f64 = 1e-6;

/// Median norm of a 3-D standard normal vector: the robust scale is the
/// median norm over it.
const MEDIAN_CHI3: f64 = 1.538;

/// Huber's weights of residual norms `norms` with threshold `k * scale`.
fn huber_weights(norms: &[f64], k: f64) -> (Vec<f64>, f64, f64) {
    let mut sorted = norms.to_vec();
    sorted.sort_by(f64::total_cmp);
    let median = sorted[sorted.len() / 2];
    // Exact data give residuals at rounding level; no weight below that.
    let scale = (median / MEDIAN_CHI3).max(1e-9);
    let threshold = k * scale;
    let weights = norms
        .iter()
        .map(|&n| if n > threshold { threshold / n } else { 1.0 })
        .collect();
    (weights, scale, threshold)
}

/// Calibrates from the drives of a run's recordings.
pub fn calibrate(
    robot: &RobotParams,
    drives: &[DriveData],
    start: WheelErrors,
    options: &DriveOptions,
) -> Result<DriveCalibration, DriveError> {
    let t0 = std::time::Instant::now();
    let nominal = OdometryParams::nominal(robot);
    let mut left_out = LeftOut {
        jumps: Vec::new(),
        carried: Vec::new(),
        gaps: Vec::new(),
        travel_m: 0.0,
    };
    let mut stretches: Vec<Stretch> = Vec::new();
    for (i, data) in drives.iter().enumerate() {
        let first_chain = stretches.last().map_or(0, |s| s.chain + 1) + i;
        stretches.extend(stretches_of(
            i,
            data,
            nominal,
            options,
            first_chain,
            &mut left_out,
        ));
    }
    if stretches.is_empty() {
        return Err(DriveError::NoStretches {
            poses: drives.iter().map(|d| d.truth.len()).sum(),
            left_out: left_out.jumps.len() + left_out.carried.len() + left_out.gaps.len(),
        });
    }
    log::debug!(
        "drive: {} stretches cut in {:.3} s",
        stretches.len(),
        t0.elapsed().as_secs_f64()
    );
    let motion = motion_of(&stretches, nominal);
    let mut reasons = motion.lacking(options);
    let blocks = options
        .blocks
        .min(stretches.len() / options.min_stretches_per_block.max(1));
    if blocks < 2 {
        reasons.push(format!(
            "only {} stretches ({:.1} m of travel): drive at least {} stretches of {} m",
            stretches.len(),
            motion.travel_m,
            2 * options.min_stretches_per_block,
            options.stretch_m
        ));
    }
    if !reasons.is_empty() {
        return Err(DriveError::Unobservable { reasons, motion });
    }

    // The clocks enter only where a stretch starts or ends in motion. The
    // offset is fitted there; where the fit cannot tell it from zero (within
    // two of its standard errors) the errors are fitted again with the
    // clocks taken as equal: a free unknown the drive does not determine
    // only adds to the spread of E_b, which it correlates with in turns.
    let moving_ends = stretches.iter().filter(|s| s.ends_moving()).count();
    let estimated = moving_ends >= options.min_moving_ends;
    let mut solved = solve(robot, &stretches, start, estimated, blocks, options)?;
    let clock = if estimated {
        let (offset_s, standard_error_s) = (solved.at[CLOCK], solved.spread[CLOCK]);
        let used = offset_s.abs() >= options.clock_significance * standard_error_s;
        if !used {
            solved = solve(robot, &stretches, start, false, blocks, options)?;
        }
        ClockOffset {
            offset_s: Some(offset_s),
            standard_error_s: Some(standard_error_s),
            used,
            moving_ends,
            not_estimated: None,
        }
    } else {
        ClockOffset {
            offset_s: None,
            standard_error_s: None,
            used: false,
            moving_ends,
            not_estimated: Some(format!(
                "{moving_ends} of {} stretches start or end in motion, fewer than {}; the others end at rests, where the clocks do not enter: taken as zero",
                stretches.len(),
                options.min_moving_ends
            )),
        }
    };
    let Fitted { errors, frame, .. } = split(&solved.at);
    let Fitted {
        errors: standard_errors,
        frame: frame_standard_errors,
        ..
    } = split(&solved.spread);
    Ok(DriveCalibration {
        errors,
        standard_errors,
        frame,
        frame_standard_errors,
        clock,
        blocks,
        condition: solved.condition,
        rms_residual_m: solved.rms_residual_m,
        stretches: stretches.len(),
        motion,
        left_out,
        robust: solved.robust,
        holdout: solved.holdout,
    })
}

/// A fit of the stretches: the optimum, and what the blocks left out in
/// turn gave.
struct Solved {
    at: Params,
    /// The jackknife spread of each unknown over the blocks.
    spread: Params,
    condition: f64,
    rms_residual_m: f64,
    robust: Robust,
    holdout: Holdout,
}

/// Fits the stretches from `start` (the clock offset with them when
/// `clock`, else held at zero), with `blocks` blocks for the standard
/// errors.
fn solve(
    robot: &RobotParams,
    stretches: &[Stretch],
    start: WheelErrors,
    clock: bool,
    blocks: usize,
    options: &DriveOptions,
) -> Result<Solved, DriveError> {
    // Gauss-Newton over the stretches' linearisations, reweighted with
    // Huber's weights at each step (iteratively reweighted least squares).
    let mut at = params(&start, &FrameOffset::default(), 0.0);
    let mut robust = Robust {
        scale_m: 0.0,
        threshold_m: f64::INFINITY,
        down_weighted: 0,
        weight_lost: 0.0,
        rounds: 0,
    };
    let mut weights = vec![1.0; stretches.len()];
    let mut linear = Linearised::at(robot, stretches, &at, clock, options);
    let singular = || ExactError::IllConditioned {
        condition: f64::INFINITY,
        max: options.max_condition,
    };
    for round in 1..=options.max_rounds.max(1) {
        // Reweighting on the linearisation until the weights settle: each
        // round costs three-by-three solves, not a pass over the drive.
        let (step, settled) = linear
            .reweighted(&weights, options.huber_k, |_| true)
            .ok_or_else(singular)?;
        weights = settled.weights;
        robust = Robust {
            rounds: round,
            ..settled.robust
        };
        at += step;
        linear = Linearised::at(robot, stretches, &at, clock, options);
        if step.amax() < 1e-9 {
            break;
        }
    }
    if log::log_enabled!(log::Level::Trace) {
        for ((s, r), w) in stretches.iter().zip(&linear.residuals).zip(&weights) {
            let truth = s.truth_motion();
            log::trace!(
                "stretch {} +{:.2} s chain {}: path {:.3} m, true motion ({:.3}, {:.3}, {:.1} deg), residual ({:+.1}, {:+.1}, {:+.1}) mm, weight {:.2}",
                s.track.points[0].0,
                (s.track.points[1].0 - s.track.points[0].0) as f64 * 1e-9,
                s.chain,
                s.path_m,
                truth.translation.x,
                truth.translation.y,
                heading_rad(&truth).to_degrees(),
                r.x * 1e3,
                r.y * 1e3,
                r.z * 1e3,
                w
            );
        }
    }
    let errors = split(&at).errors;
    let condition = linear.condition(&weights);
    if !exact::plausible(&errors) || condition.is_nan() || condition > options.max_condition {
        return Err(ExactError::IllConditioned {
            condition,
            max: options.max_condition,
        }
        .into());
    }
    let weighted: f64 = linear
        .residuals
        .iter()
        .zip(&weights)
        .map(|(r, w)| w * r.norm_squared())
        .sum();
    let rms_residual_m = (weighted / (3 * stretches.len()) as f64).sqrt();

    // Blocks in time, each left out in turn, a Gauss-Newton step from the
    // optimum on the others (the fit's linearisation is exact to second
    // order in the step, far below its standard errors): many short blocks
    // for the standard errors (a jackknife of B blocks has B - 1 degrees of
    // freedom), fewer long ones for the held-out errors over long stretches.
    let count = stretches.len();
    let fits_without = |blocks: usize| {
        let block_of = move |i: usize| i * blocks / count;
        let fits = (0..blocks)
            .map(|block| {
                linear
                    .reweighted(&weights, options.huber_k, |i| block_of(i) != block)
                    .map(|(step, _)| at + step)
                    .ok_or_else(singular)
            })
            .collect::<Result<Vec<Params>, _>>();
        fits.map(|fits| (fits, block_of))
    };
    let (block_fits, _) = fits_without(blocks)?;
    let holdout_blocks = options.holdout_blocks.clamp(2, blocks);
    let (holdout_fits, holdout_block_of) = fits_without(holdout_blocks)?;
    let holdout_fits: Vec<Fitted> = holdout_fits.iter().map(split).collect();
    let holdout = holdout(
        robot,
        stretches,
        &holdout_fits,
        holdout_block_of,
        &options.holdout_lengths_m,
    );
    let spread = Params::from_fn(|k, _| {
        exact::jackknife_spread(&block_fits.iter().map(|p| p[k]).collect::<Vec<_>>())
    });
    Ok(Solved {
        at,
        spread,
        condition,
        rms_residual_m,
        robust,
        holdout,
    })
}

/// Each block judged with the fit made without it: per length, the RMS
/// position error of the held-out stretches of that path length (chains
/// of consecutive stretches inside one block), with the nominal parameters
/// and with the block's fit.
fn holdout(
    robot: &RobotParams,
    stretches: &[Stretch],
    block_fits: &[Fitted],
    block_of: impl Fn(usize) -> usize + Sync,
    lengths_m: &[f64],
) -> Holdout {
    let nominal = OdometryParams::nominal(robot);
    // The clock and frame offsets each block's fit found hold for both:
    // they are no odometry error.
    let motions = |odometry: &(dyn Fn(usize) -> OdometryParams + Sync)| -> Vec<Pose2> {
        stretches
            .par_iter()
            .enumerate()
            .map(|(i, s)| {
                let reckoned = s.track.reckoned_motions(odometry(i))[0];
                s.shifted(&reckoned, block_fits[block_of(i)].clock_offset_s)
            })
            .collect()
    };
    let before = motions(&|_| nominal);
    let after = motions(&|i| block_fits[block_of(i)].errors.odometry(robot));
    let truth: Vec<Pose2> = stretches
        .iter()
        .enumerate()
        .map(|(i, s)| {
            block_fits[block_of(i)]
                .frame
                .robot_motion(&s.truth_motion())
        })
        .collect();
    let by_length: Vec<HoldoutRow> = lengths_m
        .iter()
        .map(|&length_m| {
            let (mut count, mut sum_before, mut sum_after) = (0, 0.0, 0.0);
            for i in 0..stretches.len() {
                let mut path = 0.0;
                let (mut b, mut a, mut t) =
                    (Pose2::identity(), Pose2::identity(), Pose2::identity());
                for j in i..stretches.len() {
                    if stretches[j].chain != stretches[i].chain || block_of(j) != block_of(i) {
                        break;
                    }
                    b *= before[j];
                    a *= after[j];
                    t *= truth[j];
                    path += stretches[j].path_m;
                    if path >= length_m {
                        count += 1;
                        sum_before += (b.translation.vector - t.translation.vector).norm_squared();
                        sum_after += (a.translation.vector - t.translation.vector).norm_squared();
                        break;
                    }
                }
            }
            let rms = |sum: f64| (sum / count.max(1) as f64).sqrt();
            HoldoutRow {
                length_m,
                stretches: count,
                before_m: rms(sum_before),
                after_m: rms(sum_after),
            }
        })
        .filter(|row| row.stretches > 0)
        .collect();
    let headline = by_length
        .iter()
        .find(|row| (row.length_m - HOLDOUT_HEADLINE_M).abs() < 1e-9);
    Holdout {
        before_m: headline.map(|r| r.before_m),
        after_m: headline.map(|r| r.after_m),
        by_length,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::{SimConfig, simulate};

    fn drive(config: &SimConfig) -> (RobotParams, DriveData) {
        let sim = simulate(config).unwrap();
        (sim.robot, DriveData::new(sim.encoders, sim.ground_truth))
    }

    fn ordinary(seconds: f64) -> SimConfig {
        SimConfig {
            laps: "none".into(),
            drive_s: seconds,
            e_d: 1.002,
            e_b: 1.01,
            e_s: 0.995,
            ..SimConfig::default()
        }
    }

    fn relative(fitted: &WheelErrors, truth: (f64, f64, f64)) -> [f64; 3] {
        [
            fitted.e_d / truth.0 - 1.0,
            fitted.e_b / truth.1 - 1.0,
            fitted.e_s / truth.2 - 1.0,
        ]
    }

    #[test]
    fn long_drives_are_thinned_to_a_bounded_size() {
        let mut data = DriveData::default();
        for k in 0..(3 * MAX_ENCODER_SAMPLES as i64) {
            data.push_encoder(EncoderSample {
                time_ns: k,
                left_ticks: k,
                right_ticks: k,
            });
        }
        assert!(data.encoders.len() < MAX_ENCODER_SAMPLES);
        // Evenly spaced, from the first.
        assert_eq!(data.encoders[0].time_ns, 0);
        let step = data.encoders[1].time_ns - data.encoders[0].time_ns;
        assert!(
            data.encoders
                .windows(2)
                .all(|w| w[1].time_ns - w[0].time_ns == step)
        );
        assert_eq!(step, 4);
    }

    #[test]
    fn a_noise_free_drive_gives_the_true_errors() {
        let (robot, data) = drive(&ordinary(300.0));
        let fit = calibrate(&robot, &[data], WheelErrors::NONE, &DriveOptions::default()).unwrap();
        for r in relative(&fit.errors, (1.002, 1.01, 0.995)) {
            assert!(r.abs() < 1e-3, "{:?}", fit.errors);
        }
        assert!(fit.motion.left_rad() > 2.0 * std::f64::consts::PI);
        assert!(fit.motion.right_rad() > 2.0 * std::f64::consts::PI);
        let after = fit.holdout.after_m.unwrap();
        let before = fit.holdout.before_m.unwrap();
        assert!(after < 0.1 * before, "{before} -> {after}");
        assert!(fit.left_out.jumps.is_empty() && fit.left_out.gaps.is_empty());
    }

    #[test]
    fn the_ground_truth_frame_off_the_axle_is_found_with_the_errors() {
        let config = SimConfig {
            truth_offset: [0.12, -0.03, 0.02],
            ground_truth_noise_m: 0.0005,
            ..ordinary(600.0)
        };
        let (robot, data) = drive(&config);
        let fit = calibrate(&robot, &[data], WheelErrors::NONE, &DriveOptions::default()).unwrap();
        let (f, se) = (fit.frame, fit.frame_standard_errors);
        for (name, fitted, se, truth) in [
            ("x", f.x_m, se.x_m, 0.12),
            ("y", f.y_m, se.y_m, -0.03),
            ("yaw", f.yaw_rad, se.yaw_rad, 0.02),
        ] {
            assert!(
                (fitted - truth).abs() < 4.0 * se && se < 2e-3,
                "{name}: {fitted} ± {se} against {truth}"
            );
        }
        for r in relative(&fit.errors, (1.002, 1.01, 0.995)) {
            assert!(r.abs() < 1e-3, "{:?}", fit.errors);
        }
    }

    #[test]
    fn a_clock_offset_of_the_ground_truth_is_found_with_the_errors() {
        for offset_s in [0.04, -0.025] {
            let config = SimConfig {
                truth_clock_offset_s: offset_s,
                ..ordinary(600.0)
            };
            let (robot, data) = drive(&config);
            let fit =
                calibrate(&robot, &[data], WheelErrors::NONE, &DriveOptions::default()).unwrap();
            let clock = &fit.clock;
            let (found, se) = (clock.offset_s.unwrap(), clock.standard_error_s.unwrap());
            // Noise-free: what is left is the local paths' 10 ms grid.
            assert!(
                (found - offset_s).abs() < 5e-4 && se < 1e-3,
                "{found} ± {se} against {offset_s}"
            );
            for r in relative(&fit.errors, (1.002, 1.01, 0.995)) {
                assert!(r.abs() < 1e-4, "{:?}", fit.errors);
            }
        }
        // Unfitted, the same offset bends the errors.
        let config = SimConfig {
            truth_clock_offset_s: 0.04,
            ..ordinary(600.0)
        };
        let (robot, data) = drive(&config);
        let options = DriveOptions {
            min_moving_ends: usize::MAX,
            ..DriveOptions::default()
        };
        let fit = calibrate(&robot, &[data], WheelErrors::NONE, &options).unwrap();
        assert_eq!(fit.clock.offset_s, None);
        assert!(
            fit.clock
                .not_estimated
                .as_deref()
                .unwrap()
                .contains("taken as zero")
        );
        let worst = relative(&fit.errors, (1.002, 1.01, 0.995))
            .iter()
            .fold(0.0_f64, |m, r| m.max(r.abs()));
        assert!(worst > 1e-3, "{:?}", fit.errors);
    }

    #[test]
    fn jumps_carrying_and_gaps_are_left_out_and_counted() {
        let config = SimConfig {
            drive_carry: true,
            drive_jump_m: 0.3,
            drive_truth_gap_s: 3.0,
            ..ordinary(300.0)
        };
        let (robot, data) = drive(&config);
        let fit = calibrate(&robot, &[data], WheelErrors::NONE, &DriveOptions::default()).unwrap();
        assert_eq!(fit.left_out.jumps.len(), 1, "{:?}", fit.left_out);
        assert_eq!(fit.left_out.carried.len(), 1, "{:?}", fit.left_out);
        assert!(fit.left_out.gaps.len() <= 1, "{:?}", fit.left_out);
        for r in relative(&fit.errors, (1.002, 1.01, 0.995)) {
            assert!(r.abs() < 1e-3, "{:?}", fit.errors);
        }
    }

    #[test]
    fn straight_driving_is_refused_with_what_to_drive() {
        let (robot, mut data) = drive(&ordinary(200.0));
        // The right wheel made to follow the left: no turn at all.
        let first = data.encoders[0];
        for s in &mut data.encoders {
            s.right_ticks = first.right_ticks + (s.left_ticks - first.left_ticks);
        }
        let mut reckoner = DeadReckoner::new(OdometryParams::nominal(&robot), Pose2::identity());
        let mut poses = Vec::new();
        for s in &data.encoders {
            reckoner.update(s);
            poses.push(PoseSample::at(s.time_ns, reckoner.pose()));
        }
        data.truth = poses;
        let error =
            calibrate(&robot, &[data], WheelErrors::NONE, &DriveOptions::default()).unwrap_err();
        let text = error.to_string();
        assert!(text.contains("no left turns: drive some"), "{text}");
        assert!(text.contains("no right turns"), "{text}");
    }
}
