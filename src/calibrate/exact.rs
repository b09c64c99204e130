//! Stage `umbmark`, exact part: the wheel diameters and the wheelbase fitted
//! to the whole laps, without UMBmark's small-angle approximations.
//!
//! In: the robot's nominal parameters and, per lap, its encoder samples and
//! its ground truth in the lap-start frame ([`LapTrack`]). Out: `E_d`, `E_b`
//! and the scale error `E_s` (which UMBmark cannot see) with standard
//! errors, or the reason the laps cannot tell them ([`ExactError`]).
//!
//! The fit is non-linear least squares (Levenberg-Marquardt, the
//! `levenberg-marquardt` crate). Its residuals are, for each pair of
//! consecutive ground-truth samples of a lap (up to
//! [`ExactOptions::max_points_per_lap`] a lap), the dead-reckoned motion
//! between them minus the true one: motions carry independent noise, where
//! positions along a lap carry every earlier error and would let the end of
//! each lap outweigh the rest. Dead reckoning runs over a subset of the
//! encoder samples ([`LapTrack::new`]) with exact arcs, so that a fit costs
//! a few hundred steps a lap whatever the encoder rate. The residuals of a
//! lap are still not independent (slip, a ground truth that lags), so the
//! textbook `(J^T J)^-1` standard errors would flatter the fit; they are
//! the jackknife's over laps instead (groups of laps when they are many),
//! whose fits also give each lap parameters fitted without it.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DVector, Dyn, Matrix3, OMatrix, Owned, U3, Vector3};
use rayon::prelude::*;

use crate::{
    calibrate::umbmark::Direction,
    config::RobotParams,
    math::{Pose2, pose2, wrap_angle_rad},
    odometry::{DeadReckoner, OdometryParams},
    samples::EncoderSample,
};

/// A stretch of driving as the exact fit sees it: ground-truth poses and
/// the encoder samples the dead reckoning needs between them. Its
/// residuals are the motions between consecutive poses.
#[derive(Debug, Clone)]
pub struct Track {
    /// Encoder samples, from the first pose's time to the last's: the two
    /// around each ground-truth pose used, and enough between them that
    /// dead reckoning over these alone stays within
    /// [`ExactOptions::merge_tolerance_m`] of dead reckoning over all.
    pub encoders: Vec<EncoderSample>,
    /// Ground-truth poses within the encoders' time span, by time, in any
    /// one frame (a lap's start frame, the world).
    pub points: Vec<(i64, Pose2)>,
}

impl Track {
    /// The track over `encoders` of the ground-truth poses `points` (by
    /// time, within the encoders' span); `nominal` is the odometry the
    /// merging of samples is judged with.
    pub fn new(
        encoders: &[EncoderSample],
        points: Vec<(i64, Pose2)>,
        nominal: OdometryParams,
        merge_tolerance_m: f64,
    ) -> Self {
        let times: Vec<i64> = points.iter().map(|(t, _)| *t).collect();
        Self {
            encoders: keep_samples(encoders, &times, nominal, merge_tolerance_m),
            points,
        }
    }

    /// The dead-reckoned motion between consecutive points, each in the
    /// frame of the first of its pair.
    pub fn reckoned_motions(&self, odometry: OdometryParams) -> Vec<Pose2> {
        poses_at(odometry, self, &self.points)
            .windows(2)
            .map(|w| w[0].inverse() * w[1])
            .collect()
    }

    /// The pose at the end in the frame of the first encoder sample, and the
    /// cumulative heading change, dead-reckoned over the kept samples with
    /// `odometry`.
    pub fn end(&self, odometry: OdometryParams) -> (Pose2, f64) {
        let mut reckoner = DeadReckoner::with_exact_arcs(odometry, Pose2::identity());
        for sample in &self.encoders {
            reckoner.update(sample);
        }
        (reckoner.pose(), reckoner.heading_rad())
    }
}

/// One lap as the exact fit sees it: a few hundred ground-truth poses in
/// the lap-start frame and the encoder samples between them.
#[derive(Debug, Clone)]
pub struct LapTrack {
    /// Its direction.
    pub direction: Direction,
    /// Its poses (at most [`ExactOptions::max_points_per_lap`], evenly
    /// spread) and encoder samples.
    pub track: Track,
}

impl LapTrack {
    /// The track of a lap from all its encoder samples and ground truth
    /// (lap-start frame, by time); `nominal` is the odometry the merging of
    /// samples is judged with.
    pub fn new(
        direction: Direction,
        encoders: &[EncoderSample],
        truth_in_lap: &[(i64, Pose2)],
        nominal: OdometryParams,
        options: &ExactOptions,
    ) -> Self {
        let points = thin(truth_in_lap, encoders, options);
        Self {
            direction,
            track: Track::new(encoders, points, nominal, options.merge_tolerance_m),
        }
    }

    /// The lap's end pose in its start frame and its cumulative heading
    /// change, dead-reckoned over the kept samples with `odometry`.
    pub fn end(&self, odometry: OdometryParams) -> (Pose2, f64) {
        self.track.end(odometry)
    }
}

/// The samples of `encoders` to keep: the first and the last, the two
/// around each of `times`, and between them as few as keep dead reckoning
/// within `tolerance_m` of its result over every sample (merging samples
/// turns several integration steps into one).
fn keep_samples(
    encoders: &[EncoderSample],
    times: &[i64],
    odometry: OdometryParams,
    tolerance_m: f64,
) -> Vec<EncoderSample> {
    let n = encoders.len();
    if n < 3 {
        return encoders.to_vec();
    }
    let mut must_keep = vec![false; n];
    must_keep[0] = true;
    must_keep[n - 1] = true;
    for &t in times {
        let after = encoders.partition_point(|s| s.time_ns < t).min(n - 1);
        must_keep[after] = true;
        must_keep[after.saturating_sub(1)] = true;
    }
    let start_at = |i: usize| {
        let mut reckoner = DeadReckoner::with_exact_arcs(odometry, Pose2::identity());
        reckoner.update(&encoders[i]);
        reckoner
    };
    let merged_to = |from: usize, to: usize| {
        let mut reckoner = start_at(from);
        reckoner.update(&encoders[to]);
        reckoner.position_m()
    };
    let mut kept = vec![encoders[0]];
    let mut run_start = 0;
    let mut stepwise = start_at(0);
    for j in 1..n {
        stepwise.update(&encoders[j]);
        if j - run_start >= 2 {
            let drift = (stepwise.position_m() - merged_to(run_start, j)).norm();
            if drift > tolerance_m {
                kept.push(encoders[j - 1]);
                run_start = j - 1;
                stepwise = start_at(j - 1);
                stepwise.update(&encoders[j]);
            }
        }
        if must_keep[j] {
            kept.push(encoders[j]);
            run_start = j;
            stepwise = start_at(j);
        }
    }
    kept
}

/// The three errors of a differential-drive robot's odometry.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WheelErrors {
    /// `E_d = D_R / D_L`.
    pub e_d: f64,
    /// `E_b = b_actual / b_nominal`.
    pub e_b: f64,
    /// `E_s = (D_R + D_L) / 2 / D_nominal`.
    pub e_s: f64,
}

impl WheelErrors {
    /// No error: the nominal robot.
    pub const NONE: Self = Self {
        e_d: 1.0,
        e_b: 1.0,
        e_s: 1.0,
    };

    /// Left and right correction factors on the nominal conversion factor:
    /// `c_L = D_L / D_n = 2 E_s / (E_d + 1)`, `c_R = E_d c_L`.
    pub fn factors(&self) -> (f64, f64) {
        let c_l = 2.0 * self.e_s / (self.e_d + 1.0);
        (c_l, self.e_d * c_l)
    }

    /// The odometry of a robot with these errors.
    pub fn odometry(&self, robot: &RobotParams) -> OdometryParams {
        let (c_l, c_r) = self.factors();
        OdometryParams::corrected(robot, c_l, c_r, self.e_b * robot.wheelbase_m)
    }

    fn vector(&self) -> Vector3<f64> {
        Vector3::new(self.e_d, self.e_b, self.e_s)
    }

    fn from_vector(v: &Vector3<f64>) -> Self {
        Self {
            e_d: v.x,
            e_b: v.y,
            e_s: v.z,
        }
    }
}

/// Fewest ground-truth samples a lap gives the fit, however many laps.
pub const MIN_POINTS_PER_LAP: usize = 40;

impl ExactOptions {
    /// The options for a fit over `laps` laps: the points per lap cut so that
    /// all laps together stay within [`ExactOptions::max_points`].
    pub fn for_laps(self, laps: usize) -> Self {
        let share = self.max_points / laps.max(1);
        Self {
            max_points_per_lap: share.clamp(
                MIN_POINTS_PER_LAP,
                self.max_points_per_lap.max(MIN_POINTS_PER_LAP),
            ),
            ..self
        }
    }
}

/// Options of the exact fit.
#[derive(Debug, Clone, Copy)]
pub struct ExactOptions {
    /// Ground-truth samples used per lap, evenly spread.
    pub max_points_per_lap: usize,
    /// Ground-truth samples used over all laps: with many laps, each gets
    /// fewer (at least [`MIN_POINTS_PER_LAP`]), so that the fit's memory and
    /// time stay bounded (its Jacobian holds three numbers per sample).
    pub max_points: usize,
    /// The fit is refused when the condition number of its normal equations
    /// is above this: the laps do not tell the three errors apart.
    pub max_condition: f64,
    /// Encoder samples are merged while dead reckoning over the merged ones
    /// stays this close to dead reckoning over all, m.
    pub merge_tolerance_m: f64,
    /// Most fits for the jackknife: with more laps, they are dealt into
    /// this many groups and a group is left out at a time.
    pub max_jackknife_groups: usize,
}

impl Default for ExactOptions {
    fn default() -> Self {
        Self {
            max_points_per_lap: 200,
            max_points: 20_000,
            max_condition: 1e8,
            merge_tolerance_m: 1e-5,
            max_jackknife_groups: 10,
        }
    }
}

/// Why the exact fit gives no numbers.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ExactError {
    /// Laps of one direction only.
    #[error(
        "laps in one direction only ({only}): a wheelbase error and unequal diameters curve such laps alike, so the fit cannot tell them apart"
    )]
    OneDirection {
        /// The direction present.
        only: Direction,
    },
    /// Too few laps to estimate standard errors.
    #[error(
        "{laps} laps; the exact fit needs at least 3 (2 in each direction) for its standard errors"
    )]
    TooFewLaps {
        /// Laps given.
        laps: usize,
    },
    /// The laps have (almost) no ground truth between their ends.
    #[error(
        "{points} ground-truth samples within the laps; the exact fit needs the path, not only its ends"
    )]
    NoPath {
        /// Samples within the laps.
        points: usize,
    },
    /// The normal equations are (nearly) singular.
    #[error(
        "the laps do not tell E_d, E_b and E_s apart (condition number {condition:.3e} > {max:.0e}, or a fitted error far from 1)"
    )]
    IllConditioned {
        /// Condition number of the normal equations.
        condition: f64,
        /// The limit.
        max: f64,
    },
    /// The solver did not converge.
    #[error("the least-squares fit did not converge: {reason}")]
    NoConvergence {
        /// The solver's reason.
        reason: String,
    },
}

/// The exact calibration.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ExactFit {
    /// The errors that fit the laps best.
    pub errors: WheelErrors,
    /// Jackknife standard errors over laps.
    pub standard_errors: WheelErrors,
    /// Root-mean-square position residual at the optimum, m.
    pub rms_residual_m: f64,
    /// Laps used.
    pub laps: usize,
    /// Ground-truth samples used.
    pub points: usize,
    /// Condition number of the normal equations at the optimum.
    pub condition: f64,
    /// Per lap, in the order given: the errors fitted without it (without
    /// its jackknife group, when the laps are many).
    pub leave_one_out: Vec<WheelErrors>,
    /// Jackknife groups (the number of laps, up to
    /// [`ExactOptions::max_jackknife_groups`]).
    pub jackknife_groups: usize,
}

/// Errors outside this range are no calibration of a working robot (a
/// wheel twice the size of the other, say) but a fit that ran off.
const PLAUSIBLE_ERROR: (f64, f64) = (0.5, 2.0);

/// Relative step of the forward differences of the Jacobian (the
/// residuals are smooth in the parameters, and of order 1e-3 m: the
/// truncation error of 1e-6 in a column is far below what moves the fit).
const JACOBIAN_STEP: f64 = 1e-6;

/// The least-squares problem over a set of tracks.
struct Problem<'a> {
    robot: &'a RobotParams,
    tracks: Vec<&'a Track>,
    params: Vector3<f64>,
    residuals: Option<DVector<f64>>,
}

impl<'a> Problem<'a> {
    fn new(robot: &'a RobotParams, tracks: Vec<&'a Track>) -> Self {
        Self {
            robot,
            tracks,
            params: WheelErrors::NONE.vector(),
            residuals: None,
        }
    }

    fn points(&self) -> usize {
        self.tracks.iter().map(|t| t.points.len()).sum()
    }

    /// Residuals: three per motion between consecutive points.
    fn residual_count(&self) -> usize {
        self.tracks
            .iter()
            .map(|t| 3 * t.points.len().saturating_sub(1))
            .sum()
    }

    fn evaluate(&self, params: &Vector3<f64>) -> DVector<f64> {
        let odometry = WheelErrors::from_vector(params).odometry(self.robot);
        let mut out = Vec::with_capacity(self.residual_count());
        for track in &self.tracks {
            track_residuals(odometry, track, 0.5 * self.robot.wheelbase_m, &mut out);
        }
        DVector::from_vec(out)
    }

    /// The residuals at the optimum.
    fn residuals_at_optimum(&self) -> DVector<f64> {
        self.residuals.clone().unwrap_or_default()
    }
}

/// Up to `max_points_per_lap` ground-truth samples within the encoder
/// samples' time span, evenly spread.
fn thin(
    truth: &[(i64, Pose2)],
    encoders: &[EncoderSample],
    options: &ExactOptions,
) -> Vec<(i64, Pose2)> {
    let (Some(first), Some(last)) = (encoders.first(), encoders.last()) else {
        return Vec::new();
    };
    let within: Vec<_> = truth
        .iter()
        .filter(|(t, _)| (first.time_ns..=last.time_ns).contains(t))
        .copied()
        .collect();
    let step = within
        .len()
        .div_ceil(options.max_points_per_lap.max(1))
        .max(1);
    within.into_iter().step_by(step).collect()
}

/// The dead-reckoned pose at each of `points`' times, interpolated linearly
/// between encoder samples (the heading unwrapped).
fn poses_at(odometry: OdometryParams, track: &Track, points: &[(i64, Pose2)]) -> Vec<Pose2> {
    let mut reckoner = DeadReckoner::with_exact_arcs(odometry, Pose2::identity());
    let mut previous: Option<(i64, Vector3<f64>)> = None;
    let mut next = points.iter().peekable();
    let mut out = Vec::with_capacity(points.len());
    for sample in &track.encoders {
        reckoner.update(sample);
        let p = reckoner.position_m();
        let (t1, q1) = (
            sample.time_ns,
            Vector3::new(p.x, p.y, reckoner.heading_rad()),
        );
        while let Some(&&(time_ns, _)) = next.peek() {
            if time_ns > t1 {
                break;
            }
            let q = match previous {
                Some((t0, q0)) if time_ns > t0 => {
                    q0 + (q1 - q0) * ((time_ns - t0) as f64 / (t1 - t0) as f64)
                }
                _ => q1,
            };
            out.push(pose2(q.x, q.y, q.z));
            next.next();
        }
        previous = Some((t1, q1));
    }
    out
}

/// The relative-motion residuals of a track: for each pair of consecutive
/// ground-truth samples, the dead-reckoned motion between them minus the
/// true one, in the frame of the first (x, y, and the heading times `b/2`,
/// the wheels' share of it, so that all three are wheel travel in metres).
/// Motions between samples carry independent noise, where positions along
/// a lap carry every earlier error.
fn track_residuals(odometry: OdometryParams, track: &Track, half_b: f64, out: &mut Vec<f64>) {
    let points = &track.points;
    let reckoned = poses_at(odometry, track, points);
    for (truth, reckoned) in points.windows(2).zip(reckoned.windows(2)) {
        let true_motion = truth[0].1.inverse() * truth[1].1;
        let reckoned_motion = reckoned[0].inverse() * reckoned[1];
        let d = reckoned_motion.translation.vector - true_motion.translation.vector;
        let turn = wrap_angle_rad(reckoned_motion.rotation.angle() - true_motion.rotation.angle());
        out.extend([d.x, d.y, turn * half_b]);
    }
}

impl LeastSquaresProblem<f64, Dyn, U3> for Problem<'_> {
    type ResidualStorage = Owned<f64, Dyn>;
    type JacobianStorage = Owned<f64, Dyn, U3>;
    type ParameterStorage = Owned<f64, U3>;

    fn set_params(&mut self, x: &Vector3<f64>) {
        self.params = *x;
        self.residuals = Some(self.evaluate(x));
    }

    fn params(&self) -> Vector3<f64> {
        self.params
    }

    fn residuals(&self) -> Option<DVector<f64>> {
        // Parameters that make no odometry (a zero wheelbase) end the fit.
        self.residuals
            .clone()
            .filter(|r| r.iter().all(|v| v.is_finite()))
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let at = self
            .residuals
            .clone()
            .unwrap_or_else(|| self.evaluate(&self.params));
        // Sized by the residuals themselves, so that a lap whose samples
        // give fewer motions than expected cannot break the shapes.
        let mut jacobian = OMatrix::<f64, Dyn, U3>::zeros(at.len());
        for k in 0..3 {
            let h = JACOBIAN_STEP * self.params[k].abs().max(1.0);
            let mut up = self.params;
            up[k] += h;
            let column = (self.evaluate(&up) - &at) / h;
            jacobian.set_column(k, &column);
        }
        jacobian.iter().all(|v| v.is_finite()).then_some(jacobian)
    }
}

/// Condition number of `J^T J`. The parameters are ratios near 1, so the
/// columns are left as they are: a column that is small next to the others
/// is an error the laps hardly show, which is what the number is to catch.
fn condition_number(jacobian: &OMatrix<f64, Dyn, U3>) -> f64 {
    let normal: Matrix3<f64> = jacobian.transpose() * jacobian;
    let eigen = normal.symmetric_eigenvalues();
    let (min, max) = (eigen.min(), eigen.max());
    if min <= 0.0 { f64::INFINITY } else { max / min }
}

/// Minimises from `start` over `tracks`; the errors and the problem at the
/// optimum.
fn solve<'a>(
    robot: &'a RobotParams,
    tracks: Vec<&'a Track>,
    start: WheelErrors,
) -> Result<(WheelErrors, Problem<'a>), ExactError> {
    let count = tracks.len();
    let mut problem = Problem::new(robot, tracks);
    problem.set_params(&start.vector());
    // Parameters to 1e-10 relative are far beyond what any recording
    // tells; the crate's default (30 machine epsilons) only adds iterations.
    let (problem, report) = LevenbergMarquardt::new()
        .with_xtol(1e-10)
        .with_ftol(1e-12)
        .minimize(problem);
    log::trace!(
        "exact fit over {count} tracks: {} evaluations, {:?}",
        report.number_of_evaluations,
        report.termination
    );
    if !report.termination.was_successful() {
        return Err(ExactError::NoConvergence {
            reason: format!("{:?}", report.termination),
        });
    }
    Ok((WheelErrors::from_vector(&problem.params), problem))
}

/// Whether each error is within what a working robot can have.
pub(crate) fn plausible(errors: &WheelErrors) -> bool {
    [errors.e_d, errors.e_b, errors.e_s]
        .iter()
        .all(|e| (PLAUSIBLE_ERROR.0..=PLAUSIBLE_ERROR.1).contains(e))
}

/// The jackknife standard error of an estimate from its values in the fits
/// each made without one group: `sqrt((g - 1) / g * sum (v - mean)^2)`.
pub(crate) fn jackknife_spread(values: &[f64]) -> f64 {
    let g = values.len() as f64;
    let mean = values.iter().sum::<f64>() / g;
    ((g - 1.0) / g * values.iter().map(|v| (v - mean).powi(2)).sum::<f64>()).sqrt()
}

/// The jackknife standard errors of the fits each made without one group.
fn jackknife(group_fits: &[WheelErrors]) -> WheelErrors {
    let spread = |f: fn(&WheelErrors) -> f64| {
        jackknife_spread(&group_fits.iter().map(f).collect::<Vec<_>>())
    };
    WheelErrors {
        e_d: spread(|e| e.e_d),
        e_b: spread(|e| e.e_b),
        e_s: spread(|e| e.e_s),
    }
}

/// Fits `E_d`, `E_b`, `E_s` to `laps`, starting from `start` (UMBmark's
/// estimate, say).
pub fn fit(
    robot: &RobotParams,
    laps: &[LapTrack],
    start: WheelErrors,
    options: &ExactOptions,
) -> Result<ExactFit, ExactError> {
    let count = |d| laps.iter().filter(|l| l.direction == d).count();
    match (count(Direction::Cw), count(Direction::Ccw)) {
        (_, 0) if !laps.is_empty() => {
            return Err(ExactError::OneDirection {
                only: Direction::Cw,
            });
        }
        (0, _) if !laps.is_empty() => {
            return Err(ExactError::OneDirection {
                only: Direction::Ccw,
            });
        }
        _ => {}
    }
    if laps.len() < 3 {
        return Err(ExactError::TooFewLaps { laps: laps.len() });
    }
    let all: Vec<&Track> = laps.iter().map(|l| &l.track).collect();
    let probe = Problem::new(robot, all.clone());
    let points = probe.points();
    // A path needs several samples per leg, not only the two ends.
    if points < 10 * laps.len() {
        return Err(ExactError::NoPath { points });
    }
    let (errors, problem) = solve(robot, all, start)?;
    let jacobian = problem
        .jacobian()
        .ok_or_else(|| ExactError::NoConvergence {
            reason: "no Jacobian at the optimum".to_string(),
        })?;
    let condition = condition_number(&jacobian);
    // An error the laps cannot see may also wander off while the others fit.
    if !plausible(&errors) || condition.is_nan() || condition > options.max_condition {
        return Err(ExactError::IllConditioned {
            condition,
            max: options.max_condition,
        });
    }
    let residuals = problem.residuals_at_optimum();
    let rms_residual_m = (residuals.norm_squared() / (residuals.len() / 3).max(1) as f64).sqrt();

    // Jackknife over groups of laps (each lap its own group when there are
    // few): the fit without each group; the spread of those fits gives the
    // standard errors, and each lap's group-out fit is out of sample for it.
    let groups = laps.len().min(options.max_jackknife_groups.max(2));
    let group_fits: Vec<WheelErrors> = (0..groups)
        .into_par_iter()
        .map(|group| {
            let others: Vec<&Track> = laps
                .iter()
                .enumerate()
                .filter(|(i, _)| i % groups != group)
                .map(|(_, l)| &l.track)
                .collect();
            solve(robot, others, errors).map(|(e, _)| e)
        })
        .collect::<Result<_, _>>()?;
    let leave_one_out: Vec<WheelErrors> = (0..laps.len()).map(|i| group_fits[i % groups]).collect();
    Ok(ExactFit {
        errors,
        standard_errors: jackknife(&group_fits),
        rms_residual_m,
        laps: laps.len(),
        points,
        condition,
        leave_one_out,
        jackknife_groups: groups,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::simulate::{SimConfig, simulate};

    /// One simulated lap as a track: its whole recording, the truth in the
    /// frame of its first pose.
    fn track(direction: &str, config: &SimConfig) -> (RobotParams, LapTrack) {
        let sim = simulate(&SimConfig {
            laps: direction.to_string(),
            lap_pause_s: 0.5,
            ..config.clone()
        })
        .unwrap();
        let start = sim.ground_truth[0].pose_in_world.inverse();
        let truth: Vec<_> = sim
            .ground_truth
            .iter()
            .map(|s| (s.time_ns, start * s.pose_in_world))
            .collect();
        let lap = LapTrack::new(
            sim.truth.laps[0].direction,
            &sim.encoders,
            &truth,
            OdometryParams::nominal(&sim.robot),
            &ExactOptions::default(),
        );
        (sim.robot, lap)
    }

    fn laps(directions: &[&str], config: &SimConfig) -> (RobotParams, Vec<LapTrack>) {
        let mut robot = None;
        let tracks = directions
            .iter()
            .map(|d| {
                let (r, t) = track(d, config);
                robot = Some(r);
                t
            })
            .collect();
        (robot.unwrap(), tracks)
    }

    #[test]
    fn noise_free_laps_give_the_true_errors_within_one_percent() {
        let config = SimConfig {
            e_d: 1.001,
            e_b: 1.01,
            e_s: 0.995,
            ..SimConfig::default()
        };
        let (robot, tracks) = laps(&["cw", "cw", "ccw", "ccw"], &config);
        let fit = fit(&robot, &tracks, WheelErrors::NONE, &ExactOptions::default()).unwrap();
        let e = fit.errors;
        for (name, fitted, truth) in [
            ("E_d", e.e_d, 1.001),
            ("E_b", e.e_b, 1.01),
            ("E_s", e.e_s, 0.995),
        ] {
            let relative = (fitted - 1.0) / (truth - 1.0) - 1.0;
            assert!(relative.abs() < 0.01, "{name} - 1 off by {relative:e}");
        }
        assert_eq!(fit.leave_one_out.len(), 4);
        assert!(fit.condition < 1e3, "condition {}", fit.condition);
    }

    #[test]
    fn merged_samples_dead_reckon_like_all_of_them() {
        let config = SimConfig {
            e_d: 1.001,
            e_b: 1.01,
            encoder_hz: 1000.0,
            wheel_noise_right_m: 1e-6,
            wheel_noise_left_m: 1e-6,
            ..SimConfig::default()
        };
        let sim = simulate(&SimConfig {
            laps: "cw".into(),
            ..config
        })
        .unwrap();
        let truth: Vec<_> = sim
            .ground_truth
            .iter()
            .map(|s| (s.time_ns, s.pose_in_world))
            .collect();
        let nominal = OdometryParams::nominal(&sim.robot);
        let options = ExactOptions::default();
        let track = LapTrack::new(Direction::Cw, &sim.encoders, &truth, nominal, &options);
        // Judged with other parameters than the merging was.
        let other = WheelErrors {
            e_d: 1.002,
            e_b: 0.99,
            e_s: 1.01,
        }
        .odometry(&sim.robot);
        let end = |samples: &[EncoderSample]| {
            let mut reckoner = DeadReckoner::with_exact_arcs(other, Pose2::identity());
            for sample in samples {
                reckoner.update(sample);
            }
            reckoner.pose().translation.vector
        };
        let gap = (end(&sim.encoders) - end(&track.track.encoders)).norm();
        // The midpoint rule over every sample agrees with the arcs too.
        let (midpoint, _) = crate::odometry::integrate(other, &sim.encoders);
        assert!((midpoint.translation.vector - end(&sim.encoders)).norm() < 1e-6);
        assert!(
            track.track.encoders.len() * 10 < sim.encoders.len(),
            "{} of {} samples kept",
            track.track.encoders.len(),
            sim.encoders.len()
        );
        // Step by step, the integer counts of an on-the-spot turn alternate
        // (9 and -10 ticks, then 10 and -9) and make the centre wobble by
        // half a tick; merged steps do not follow the wobble. That, not the
        // merge tolerance, sets the 0.1 mm between the two (a hundredth of
        // the tolerance leaves it as it is).
        assert!(gap < 2e-4, "lap ends {gap:e} m apart");
        let points = track.track.points.len();
        assert!((options.max_points_per_lap / 2..=options.max_points_per_lap).contains(&points));
    }

    #[test]
    fn many_laps_give_fewer_points_each() {
        let options = ExactOptions::default();
        assert_eq!(options.for_laps(10).max_points_per_lap, 200);
        assert_eq!(options.for_laps(200).max_points_per_lap, 100);
        assert_eq!(
            options.for_laps(100_000).max_points_per_lap,
            MIN_POINTS_PER_LAP
        );
    }

    #[test]
    fn laps_of_one_direction_are_refused() {
        let (robot, tracks) = laps(&["cw", "cw", "cw"], &SimConfig::default());
        assert_eq!(
            fit(&robot, &tracks, WheelErrors::NONE, &ExactOptions::default()),
            Err(ExactError::OneDirection {
                only: Direction::Cw
            })
        );
    }

    #[test]
    fn straight_runs_cannot_show_the_wheelbase() {
        // Straight runs only: the wheelbase never acts, E_b is free.
        let config = SimConfig {
            e_d: 1.001,
            ..SimConfig::default()
        };
        let (robot, mut tracks) = laps(&["cw", "ccw", "cw", "ccw"], &config);
        for LapTrack { track, .. } in &mut tracks {
            let first = track.encoders[0];
            for s in &mut track.encoders {
                s.right_ticks = first.right_ticks + (s.left_ticks - first.left_ticks);
            }
            let mut x = 0.0;
            let mut last = first;
            track.points = track
                .encoders
                .iter()
                .map(|s| {
                    x += (s.left_ticks - last.left_ticks) as f64 * 1e-4;
                    last = *s;
                    (s.time_ns, pose2(x, 0.0, 0.0))
                })
                .collect();
        }
        let result = fit(&robot, &tracks, WheelErrors::NONE, &ExactOptions::default());
        assert!(
            matches!(result, Err(ExactError::IllConditioned { .. })),
            "{result:?}"
        );
    }

    #[test]
    fn laps_without_a_path_are_refused() {
        let (robot, mut tracks) = laps(&["cw", "ccw", "ccw"], &SimConfig::default());
        for LapTrack { track, .. } in &mut tracks {
            let (first, last) = (track.points[0], *track.points.last().unwrap());
            track.points = vec![first, last];
        }
        assert_eq!(
            fit(&robot, &tracks, WheelErrors::NONE, &ExactOptions::default()),
            Err(ExactError::NoPath { points: 6 })
        );
    }
}
