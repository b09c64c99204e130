//! Stage `umbmark`, exact part: the wheel diameters and the wheelbase fitted
//! to the whole laps, without UMBmark's small-angle approximations.
//!
//! In: the robot's nominal parameters and, per lap, its encoder samples and
//! its ground truth in the lap-start frame ([`LapTrack`]). Out: `E_d`, `E_b`
//! and the scale error `E_s` (which UMBmark cannot see) with standard
//! errors, or the reason the laps cannot tell them ([`ExactError`]).
//!
//! The fit is non-linear least squares (Levenberg-Marquardt, the
//! `levenberg-marquardt` crate) of the dead-reckoned position against the
//! ground truth at up to [`ExactOptions::max_points_per_lap`] ground-truth
//! samples of every lap, each lap dead-reckoned from its true start. The
//! residuals of one lap are correlated (the error of a pose carries into
//! every later one), so the textbook `(J^T J)^-1` standard errors would be
//! far too small; the standard errors are the jackknife's over laps instead,
//! whose leave-one-lap-out fits also give out-of-sample parameters for
//! each lap.

use levenberg_marquardt::{LeastSquaresProblem, LevenbergMarquardt};
use nalgebra::{DVector, Dyn, Matrix3, OMatrix, Owned, U3, Vector3};
use rayon::prelude::*;

use crate::{
    config::RobotParams,
    math::{Pose2, pose2, wrap_angle_rad},
    odometry::{DeadReckoner, OdometryParams},
    samples::EncoderSample,
    umbmark::Direction,
};

/// One lap as the exact fit sees it.
#[derive(Debug, Clone)]
pub struct LapTrack {
    /// Its direction.
    pub direction: Direction,
    /// Its encoder samples, from its start to its end.
    pub encoders: Vec<EncoderSample>,
    /// Ground-truth poses in the lap-start frame, by time.
    pub truth_in_lap: Vec<(i64, Pose2)>,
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

/// Options of the exact fit.
#[derive(Debug, Clone, Copy)]
pub struct ExactOptions {
    /// Ground-truth samples used per lap, evenly spread.
    pub max_points_per_lap: usize,
    /// The fit is refused when the condition number of its normal equations
    /// (columns scaled to unit length) is above this: the laps do not tell
    /// the three errors apart.
    pub max_condition: f64,
}

impl Default for ExactOptions {
    fn default() -> Self {
        Self {
            max_points_per_lap: 300,
            max_condition: 1e8,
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
        "the laps do not tell E_d, E_b and E_s apart (condition number {condition:.3e} > {max:.0e})"
    )]
    IllConditioned {
        /// Condition number of the scaled normal equations.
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
    /// Condition number of the scaled normal equations at the optimum.
    pub condition: f64,
    /// Per lap, in the order given: the errors fitted without it.
    pub leave_one_out: Vec<WheelErrors>,
}

/// Relative step of the central differences of the Jacobian.
const JACOBIAN_STEP: f64 = 1e-6;

/// The least-squares problem over a set of laps.
struct Problem<'a> {
    robot: &'a RobotParams,
    laps: Vec<(&'a LapTrack, Vec<(i64, Pose2)>)>,
    params: Vector3<f64>,
    residuals: Option<DVector<f64>>,
}

impl<'a> Problem<'a> {
    fn new(robot: &'a RobotParams, laps: &[&'a LapTrack], options: &ExactOptions) -> Self {
        let laps = laps
            .iter()
            .map(|lap| (*lap, thin(&lap.truth_in_lap, &lap.encoders, options)))
            .collect();
        Self {
            robot,
            laps,
            params: WheelErrors::NONE.vector(),
            residuals: None,
        }
    }

    fn points(&self) -> usize {
        self.laps.iter().map(|(_, p)| p.len()).sum()
    }

    /// Residuals: three per motion between consecutive points.
    fn residual_count(&self) -> usize {
        self.laps
            .iter()
            .map(|(_, p)| 3 * p.len().saturating_sub(1))
            .sum()
    }

    fn evaluate(&self, params: &Vector3<f64>) -> DVector<f64> {
        let odometry = WheelErrors::from_vector(params).odometry(self.robot);
        let mut out = Vec::with_capacity(self.residual_count());
        for (lap, points) in &self.laps {
            lap_residuals(odometry, lap, points, &mut out);
        }
        DVector::from_vec(out)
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
fn poses_at(odometry: OdometryParams, lap: &LapTrack, points: &[(i64, Pose2)]) -> Vec<Pose2> {
    let mut reckoner = DeadReckoner::new(odometry, Pose2::identity());
    let mut previous: Option<(i64, Vector3<f64>)> = None;
    let mut next = points.iter().peekable();
    let mut out = Vec::with_capacity(points.len());
    for sample in &lap.encoders {
        reckoner.update(sample);
        let p = reckoner.pose().translation.vector;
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

/// The relative-motion residuals of a lap: for each pair of consecutive
/// ground-truth samples, the dead-reckoned motion between them minus the
/// true one, in the frame of the first (x, y, and the heading times `b/2`,
/// the wheels' share of it, so that all three are wheel travel in metres).
/// Motions between samples carry independent noise, where positions along
/// the lap carry every earlier error.
fn lap_residuals(
    odometry: OdometryParams,
    lap: &LapTrack,
    points: &[(i64, Pose2)],
    out: &mut Vec<f64>,
) {
    let reckoned = poses_at(odometry, lap, points);
    let half_b = 0.5 * odometry.wheelbase_m;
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
        self.residuals.clone()
    }

    fn jacobian(&self) -> Option<OMatrix<f64, Dyn, U3>> {
        let mut jacobian = OMatrix::<f64, Dyn, U3>::zeros(self.residual_count());
        for k in 0..3 {
            let h = JACOBIAN_STEP * self.params[k].abs().max(1.0);
            let mut up = self.params;
            let mut down = self.params;
            up[k] += h;
            down[k] -= h;
            let column = (self.evaluate(&up) - self.evaluate(&down)) / (2.0 * h);
            jacobian.set_column(k, &column);
        }
        Some(jacobian)
    }
}

/// Condition number of `J^T J` with the columns of `J` scaled to unit length.
fn condition_number(jacobian: &OMatrix<f64, Dyn, U3>) -> f64 {
    let mut scaled = jacobian.clone();
    for mut column in scaled.column_iter_mut() {
        let norm = column.norm();
        if norm > 0.0 {
            column /= norm;
        }
    }
    let normal: Matrix3<f64> = scaled.transpose() * &scaled;
    let eigen = normal.symmetric_eigenvalues();
    let (min, max) = (eigen.min(), eigen.max());
    if min <= 0.0 { f64::INFINITY } else { max / min }
}

/// Minimises from `start`; the errors and the problem at the optimum.
fn solve<'a>(
    robot: &'a RobotParams,
    laps: &[&'a LapTrack],
    start: WheelErrors,
    options: &ExactOptions,
) -> Result<(WheelErrors, Problem<'a>), ExactError> {
    let mut problem = Problem::new(robot, laps, options);
    problem.set_params(&start.vector());
    let (problem, report) = LevenbergMarquardt::new().minimize(problem);
    if !report.termination.was_successful() {
        return Err(ExactError::NoConvergence {
            reason: format!("{:?}", report.termination),
        });
    }
    Ok((WheelErrors::from_vector(&problem.params), problem))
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
    let all: Vec<&LapTrack> = laps.iter().collect();
    let probe = Problem::new(robot, &all, options);
    let points = probe.points();
    // A path needs several samples per leg, not only the two ends.
    if points < 10 * laps.len() {
        return Err(ExactError::NoPath { points });
    }
    let (errors, problem) = solve(robot, &all, start, options)?;
    let jacobian = problem
        .jacobian()
        .ok_or_else(|| ExactError::NoConvergence {
            reason: "no Jacobian at the optimum".to_string(),
        })?;
    let condition = condition_number(&jacobian);
    if condition.is_nan() || condition > options.max_condition {
        return Err(ExactError::IllConditioned {
            condition,
            max: options.max_condition,
        });
    }
    let residuals = problem.residuals.clone().unwrap_or_default();
    let rms_residual_m = (residuals.norm_squared() / (residuals.len() / 3).max(1) as f64).sqrt();

    let leave_one_out: Vec<WheelErrors> = (0..laps.len())
        .into_par_iter()
        .map(|skip| {
            let others: Vec<&LapTrack> = laps
                .iter()
                .enumerate()
                .filter(|(i, _)| *i != skip)
                .map(|(_, l)| l)
                .collect();
            solve(robot, &others, errors, options).map(|(e, _)| e)
        })
        .collect::<Result<_, _>>()?;
    let n = laps.len() as f64;
    let jackknife = |f: fn(&WheelErrors) -> f64| {
        let mean = leave_one_out.iter().map(f).sum::<f64>() / n;
        ((n - 1.0) / n
            * leave_one_out
                .iter()
                .map(|e| (f(e) - mean).powi(2))
                .sum::<f64>())
        .sqrt()
    };
    Ok(ExactFit {
        errors,
        standard_errors: WheelErrors {
            e_d: jackknife(|e| e.e_d),
            e_b: jackknife(|e| e.e_b),
            e_s: jackknife(|e| e.e_s),
        },
        rms_residual_m,
        laps: laps.len(),
        points,
        condition,
        leave_one_out,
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
        let lap = LapTrack {
            direction: sim.truth.laps[0].direction,
            encoders: sim.encoders.clone(),
            truth_in_lap: sim
                .ground_truth
                .iter()
                .map(|s| (s.time_ns, start * s.pose_in_world))
                .collect(),
        };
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
        for track in &mut tracks {
            let first = track.encoders[0];
            for s in &mut track.encoders {
                s.right_ticks = first.right_ticks + (s.left_ticks - first.left_ticks);
            }
            let mut x = 0.0;
            let mut last = first;
            track.truth_in_lap = track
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
        for track in &mut tracks {
            let (first, last) = (track.truth_in_lap[0], *track.truth_in_lap.last().unwrap());
            track.truth_in_lap = vec![first, last];
        }
        assert_eq!(
            fit(&robot, &tracks, WheelErrors::NONE, &ExactOptions::default()),
            Err(ExactError::NoPath { points: 6 })
        );
    }
}
