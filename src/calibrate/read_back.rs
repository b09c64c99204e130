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

use super::{Calibration, MeasuredLap, Result, lap_sets};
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
    /// How the exact fit's tracks are sampled.
    pub exact: ExactOptions,
    /// Points kept per plotted path.
    pub path_points: usize,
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
    let corrected_path: Vec<Point2<f64>> = encoders
        .iter()
        .map(|s| {
            uncertain.update(s);
            uncertain.reckoner().position_m().into()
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
    let leave_one_out = leave_one_out.map(|params| {
        let (calculated, turn) = integrate(params, &encoders);
        return_error(&lap.absolute_in_lap, &calculated, turn)
    });
    let track = (!lap.bumps).then(|| {
        LapTrack::new(
            lap.window.direction,
            &encoders,
            &truth_in_lap,
            plan.nominal,
            &plan.exact,
        )
    });
    Ok(ReadBack {
        after: AfterCorrection {
            error,
            noise_basis: uncertain.basis(),
            paths,
        },
        leave_one_out,
        track,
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

/// The dead-reckoned positions of a lap over its `encoders` from its true
/// start (world frame), one path per set of parameters.
pub fn lap_paths_over<const N: usize>(
    params: [OdometryParams; N],
    lap: &MeasuredLap,
    encoders: &[EncoderSample],
) -> [Vec<Point2<f64>>; N] {
    params.map(|params| positions(params, lap.start_in_world, encoders))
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

/// Predicted 95% ellipses of a lap's dead reckoning with `params` from its
/// true start, world frame: one each `spacing_m` of travel and one at the
/// end (`own_ellipse`, the lap's own in its start frame, when it has one), each
/// centred on the dead-reckoned position.
pub fn lap_ellipses(
    params: OdometryParams,
    lap: &MeasuredLap,
    encoders: &[EncoderSample],
    noise: WheelNoise,
    own_ellipse: Option<Ellipse>,
    spacing_m: f64,
) -> Vec<(Point2<f64>, Ellipse)> {
    let start = lap.start_in_world;
    let mut reckoner = UncertainReckoner::chunked(params, Pose2::identity(), COVARIANCE_CHUNK_M);
    let place = |reckoner: &mut UncertainReckoner| {
        let at = start * Point2::from(reckoner.reckoner().position_m());
        let mut ellipse = ellipse_95(&reckoner.basis(), noise);
        ellipse.angle_rad += start.rotation.angle();
        (at, ellipse)
    };
    let mut ellipses = Vec::new();
    let (mut travelled_m, mut next_m) = (0.0, spacing_m);
    for sample in encoders {
        let step = reckoner.update(sample);
        travelled_m += step.distance_m.abs();
        if travelled_m >= next_m {
            ellipses.push(place(&mut reckoner));
            next_m = travelled_m + spacing_m;
        }
    }
    // The end's ellipse is the lap's own (the report's).
    let (at, mut ellipse) = place(&mut reckoner);
    if let Some(own) = own_ellipse {
        ellipse = Ellipse {
            angle_rad: own.angle_rad + start.rotation.angle(),
            ..own
        };
    }
    ellipses.push((at, ellipse));
    ellipses
}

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
