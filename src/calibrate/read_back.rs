//! Stage `read_back`: each lap's samples read back once from disk, in
//! parallel, and dead-reckoned with every set of parameters a later figure
//! needs: the correction (return error, covariance, plotted paths), the
//! leave-one-out corrections, and the nominal odometry's track for the
//! exact fit.
//!
//! In: the [`MeasuredLap`]s and a [`ReadBackPlan`]. Out: one [`ReadBack`]
//! per lap, in their order.

use nalgebra::Point2;
use rayon::prelude::*;

use super::{Calibration, Lap, MeasuredLap, Result, lap_sets};
use crate::{
    calibrate::exact::{ExactOptions, LapTrack},
    calibrate::umbmark::{Figures, ReturnError, return_error},
    calibrate::uncertainty::{Ellipse, ellipse_95},
    math::{Pose2, thin},
    odometry::{
        DeadReckoner, NoiseBasis, OdometryParams, UncertainReckoner, WheelNoise, integrate,
    },
    samples::EncoderSample,
};

/// The parameters each lap is read back with.
#[derive(Debug, Clone)]
pub struct ReadBackPlan {
    /// The nominal odometry (plotted raw path, exact fit's track).
    pub nominal: OdometryParams,
    /// UMBmark's corrected odometry.
    pub corrected: OdometryParams,
    /// For each lap, the correction fitted without it; `None` altogether
    /// when a direction has fewer than two laps.
    pub leave_one_out: Option<Vec<Option<OdometryParams>>>,
    /// The drive-wide calibration's odometry, judged on the bump-free laps.
    pub drive: Option<OdometryParams>,
    /// How the exact fit's tracks are sampled.
    pub exact: ExactOptions,
    /// Points kept per plotted path.
    pub path_points: usize,
    /// Travel between the covariances kept along a lap (for the ellipses
    /// drawn along it), m.
    pub ellipse_spacing_m: f64,
}

/// A lap dead-reckoned with the corrected parameters from its true start.
#[derive(Debug, Clone)]
pub struct AfterCorrection {
    /// The return error.
    pub error: ReturnError,
    /// The covariance basis propagated along it, in the lap-start frame.
    pub noise_basis: NoiseBasis,
    /// The lap's paths for plotting.
    pub paths: LapPaths,
    /// The dead-reckoned position and covariance basis every
    /// [`ReadBackPlan::ellipse_spacing_m`] of travel and at the end, in the
    /// lap-start frame.
    pub along: Vec<(Point2<f64>, NoiseBasis)>,
}

/// What reading a lap back gave.
#[derive(Debug, Clone)]
pub struct ReadBack {
    /// With the corrected parameters.
    pub after: AfterCorrection,
    /// The return error with the correction fitted without this lap.
    pub leave_one_out: Option<ReturnError>,
    /// The nominal odometry's track for the exact fit (bump-free laps).
    pub track: Option<LapTrack>,
    /// The return error with the drive-wide calibration (bump-free laps).
    pub drive: Option<ReturnError>,
}

/// Reads every lap back once, in parallel.
pub fn read_back(laps: &[MeasuredLap], plan: &ReadBackPlan) -> Result<Vec<ReadBack>> {
    laps.par_iter()
        .enumerate()
        .map(|(i, lap)| read_back_lap(lap, plan, plan.leave_one_out.as_ref().and_then(|p| p[i])))
        .collect()
}

fn read_back_lap(
    lap: &MeasuredLap,
    plan: &ReadBackPlan,
    leave_one_out: Option<OdometryParams>,
) -> Result<ReadBack> {
    let encoders = lap.encoders()?;
    let to_lap = lap.start_in_world.inverse();
    let truth_in_lap: Vec<_> = lap
        .truth_path()?
        .iter()
        .map(|s| (s.time_ns, to_lap * s.pose_in_world))
        .collect();
    let mut uncertain =
        UncertainReckoner::chunked(plan.corrected, Pose2::identity(), COVARIANCE_CHUNK_M);
    let mut along = Vec::new();
    let (mut travelled_m, mut next_m) = (0.0, plan.ellipse_spacing_m);
    let corrected_path: Vec<Point2<f64>> = encoders
        .iter()
        .map(|s| {
            let step = uncertain.update(s);
            let at = uncertain.reckoner().position_m().into();
            travelled_m += step.distance_m.abs();
            if travelled_m >= next_m {
                along.push((at, uncertain.basis_so_far()));
                next_m = travelled_m + plan.ellipse_spacing_m;
            }
            at
        })
        .collect();
    let reckoner = uncertain.reckoner();
    let error = return_error(
        &lap.absolute_in_lap,
        &reckoner.pose(),
        reckoner.heading_rad(),
    );
    let truth_path: Vec<Point2<f64>> = truth_in_lap
        .iter()
        .map(|(_, p)| p.translation.vector.into())
        .collect();
    let per_path = plan.path_points;
    let paths = LapPaths {
        truth: plotted(&truth_path, per_path),
        raw: plotted(
            &positions(plan.nominal, Pose2::identity(), &encoders),
            per_path,
        ),
        corrected: plotted(&corrected_path, per_path),
    };
    let returned = |params| {
        let (calculated, turn) = integrate(params, &encoders);
        return_error(&lap.absolute_in_lap, &calculated, turn)
    };
    let leave_one_out = leave_one_out.map(returned);
    let drive = plan.drive.filter(|_| !lap.bumps).map(returned);
    let track = (!lap.bumps).then(|| {
        LapTrack::new(
            lap.window.direction,
            &encoders,
            &truth_in_lap,
            plan.nominal,
            &plan.exact,
        )
    });
    let noise_basis = uncertain.basis();
    along.push((uncertain.reckoner().position_m().into(), noise_basis));
    Ok(ReadBack {
        after: AfterCorrection {
            error,
            noise_basis,
            paths,
            along,
        },
        leave_one_out,
        track,
        drive,
    })
}

/// Points per plotted path for `laps` laps: the total stays bounded
/// however many laps there are.
pub fn path_points(laps: usize) -> usize {
    (MAX_TOTAL_PATH_POINTS / (3 * laps.max(1))).clamp(100, MAX_PATH_POINTS)
}

/// One lap's paths in its start frame (x along the first leg), thinned for
/// plotting, m.
#[derive(Debug, Clone, Default)]
pub struct LapPaths {
    /// The ground truth.
    pub truth: Vec<(f64, f64)>,
    /// Dead reckoning with the nominal parameters, from the true start.
    pub raw: Vec<(f64, f64)>,
    /// Dead reckoning with the corrected parameters, from the true start.
    pub corrected: Vec<(f64, f64)>,
}

/// Most points kept per plotted path.
pub const MAX_PATH_POINTS: usize = 1500;
/// Most points kept over all plotted paths (memory and file size stay
/// bounded however many laps there are).
pub const MAX_TOTAL_PATH_POINTS: usize = 300_000;

/// A lap's plotted paths (ground truth, nominal and corrected dead
/// reckoning from its true start) in the world frame.
pub fn world_paths(lap: &Lap) -> [Vec<Point2<f64>>; 3] {
    let start = lap.measured.start_in_world;
    let paths = &lap.after.paths;
    [&paths.truth, &paths.raw, &paths.corrected].map(|path| {
        path.iter()
            .map(|&(x, y)| start * Point2::new(x, y))
            .collect()
    })
}

/// The dead-reckoned position at each of `encoders` from `start`.
fn positions(params: OdometryParams, start: Pose2, encoders: &[EncoderSample]) -> Vec<Point2<f64>> {
    let mut reckoner = DeadReckoner::new(params, start);
    encoders
        .iter()
        .map(|s| {
            reckoner.update(s);
            reckoner.position_m().into()
        })
        .collect()
}

/// `(x, y)` of at most `max` of `points`, for plotting.
fn plotted(points: &[Point2<f64>], max: usize) -> Vec<(f64, f64)> {
    thin(points, max).iter().map(|p| (p.x, p.y)).collect()
}

/// Predicted 95% ellipses of a lap's corrected dead reckoning from its
/// true start for the wheel noise `noise`, world frame: one each
/// [`ReadBackPlan::ellipse_spacing_m`] of travel and one at the end (the
/// lap's own, the report's, when it has one), each centred on the
/// dead-reckoned position.
pub fn lap_ellipses(lap: &Lap, noise: WheelNoise) -> Vec<(Point2<f64>, Ellipse)> {
    let start = lap.measured.start_in_world;
    let last = lap.after.along.len().saturating_sub(1);
    lap.after
        .along
        .iter()
        .enumerate()
        .map(|(i, (at, basis))| {
            let own = lap.noise.map(|n| n.ellipse_95).filter(|_| i == last);
            let mut ellipse = own.unwrap_or_else(|| ellipse_95(basis, noise));
            ellipse.angle_rad += start.rotation.angle();
            (start * at, ellipse)
        })
        .collect()
}

/// Travel between the predicted 95% ellipses drawn along a lap, m.
pub const ELLIPSE_SPACING_M: f64 = 0.5;

/// Wheel travel over which the covariance takes one step, m (see
/// [`UncertainReckoner::chunked`]).
const COVARIANCE_CHUNK_M: f64 = 0.02;

/// UMBmark figures of a calibration's bump-free laps dead-reckoned with
/// `params`: how another correction (fitted on other runs, say) does on
/// these laps.
pub fn figures_with(calibration: &Calibration, params: OdometryParams) -> Result<Figures> {
    let errors = |laps: &Vec<&super::Lap>| -> Result<Vec<ReturnError>> {
        laps.iter()
            .map(|l| {
                let l = &l.measured;
                let (calculated, turn) = integrate(params, &l.encoders()?);
                Ok(return_error(&l.absolute_in_lap, &calculated, turn))
            })
            .collect()
    };
    let sets = lap_sets(&calibration.laps, false);
    Ok(Figures::compute(
        &errors(&sets.cw)?,
        &errors(&sets.ccw)?,
        calibration.run.square_side_m,
        params.wheelbase_m,
    ))
}
