//! Stage `figures`: what the methods make of the laps. UMBmark's figures
//! and correction from the nominal return errors; then, from the laps read
//! back, the figures after correction and out of sample, the wheel noise and
//! each lap's predicted ellipse, the exact calibration measured as UMBmark's
//! is, and the extended UMBmark of the bump runs.
//!
//! In: [`MeasuredLap`]s, and their [`ReadBack`](super::ReadBack)s for the later figures.
//! Out: one immutable result per method.

use rayon::prelude::*;

use super::{MeasuredLap, lap_sets, read_back::AfterCorrection};
use crate::{
    calibrate::exact::{self, ExactError, ExactFit, ExactOptions, LapTrack, WheelErrors},
    calibrate::umbmark::{
        Correction, Figures, Nonsystematic, PerDirection, ReturnError, Scatter, return_error,
    },
    calibrate::uncertainty::{
        Ellipse, LapScatter, LapSpread, NoiseFit, ellipse_95, fit_wheel_noise,
    },
    config::RobotParams,
    odometry::OdometryParams,
};

/// UMBmark on the bump-free laps' nominal return errors.
#[derive(Debug, Clone)]
pub struct Umbmark {
    /// The figures.
    pub figures: Figures,
    /// The corrected parameters.
    pub correction: Correction,
    /// The odometry with them.
    pub corrected: OdometryParams,
}

/// The correction of the bump-free `errors`.
fn correct(
    errors: &PerDirection<Vec<ReturnError>>,
    robot: &RobotParams,
    side_m: f64,
) -> (Figures, Correction, OdometryParams) {
    let figures = Figures::of(errors, side_m, robot.wheelbase_m);
    let correction = Correction::from_errors(
        figures.e_d,
        figures.e_b,
        robot.wheelbase_m,
        robot.wheel_diameter_m,
    );
    let corrected = OdometryParams::corrected(
        robot,
        correction.c_l,
        correction.c_r,
        correction.wheelbase_m,
    );
    (figures, correction, corrected)
}

/// The nominal return errors of the bump-free (or the bump) laps.
fn nominal_errors(laps: &[MeasuredLap], bumps: bool) -> PerDirection<Vec<ReturnError>> {
    lap_sets(laps, bumps).map(|set| set.iter().map(|l| l.error).collect())
}

impl Umbmark {
    /// UMBmark on `laps` of a robot on a square of side `side_m`.
    pub fn of(laps: &[MeasuredLap], robot: &RobotParams, side_m: f64) -> Self {
        let (figures, correction, corrected) = correct(&nominal_errors(laps, false), robot, side_m);
        Self {
            figures,
            correction,
            corrected,
        }
    }
}

/// For each lap, the odometry corrected on the other bump-free laps
/// (leave-one-out); `None` for bump laps, and altogether when a direction
/// has fewer than two laps.
pub fn leave_one_out_params(
    laps: &[MeasuredLap],
    robot: &RobotParams,
    side_m: f64,
) -> Option<Vec<Option<OdometryParams>>> {
    let errors = nominal_errors(laps, false);
    if errors.cw.len() < 2 || errors.ccw.len() < 2 {
        return None;
    }
    let mut seen = PerDirection::<usize>::default();
    let params = laps
        .iter()
        .map(|lap| {
            if lap.bumps {
                return None;
            }
            let direction = lap.window.direction;
            let own = seen.get_mut(direction);
            let mut others = errors.clone();
            others.get_mut(direction).remove(*own);
            *own += 1;
            Some(correct(&others, robot, side_m).2)
        })
        .collect();
    Some(params)
}

/// How far from its start a lap returns when the correction was fitted
/// without it: what a user wants to know of a new lap. E_max,syst out of
/// sample cannot show it: for an estimator built on means, the centre of
/// gravity of the leave-one-out returns is the in-sample one to first order.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct HeldOut {
    /// Mean distance from the start of the laps' returns with the nominal
    /// parameters, m.
    pub before_m: f64,
    /// Mean distance from the start of each lap's return with the
    /// correction fitted on the other laps, m.
    pub after_m: f64,
    /// The random floor no correction removes: the mean distance of the
    /// corrected returns from their direction's centre of gravity (times
    /// `sqrt(n / (n - 1))` for the centre fitted on them), m.
    pub random_floor_m: f64,
    /// Laps held out in turn.
    pub laps: usize,
}

impl HeldOut {
    /// From the bump-free laps' `(direction, nominal, held out, in-sample
    /// corrected)` return errors; `None` without any.
    fn of(
        laps: &[(
            crate::calibrate::umbmark::Direction,
            ReturnError,
            ReturnError,
            ReturnError,
        )],
    ) -> Option<Self> {
        if laps.is_empty() {
            return None;
        }
        let n = laps.len() as f64;
        let distance = |e: &ReturnError| e.x_m.hypot(e.y_m);
        let mean = |f: &dyn Fn(&(_, ReturnError, ReturnError, ReturnError)) -> f64| {
            laps.iter().map(f).sum::<f64>() / n
        };
        let corrected = PerDirection::split(laps.iter(), |l| l.0)
            .map(|set| set.iter().map(|l| l.3).collect::<Vec<_>>());
        let mut floor = 0.0;
        let mut counted = 0;
        for (_, errors) in corrected.iter() {
            let k = errors.len();
            if k < 2 {
                continue;
            }
            let (cx, cy) = (
                errors.iter().map(|e| e.x_m).sum::<f64>() / k as f64,
                errors.iter().map(|e| e.y_m).sum::<f64>() / k as f64,
            );
            let scale = (k as f64 / (k - 1) as f64).sqrt();
            floor += errors
                .iter()
                .map(|e| (e.x_m - cx).hypot(e.y_m - cy) * scale)
                .sum::<f64>();
            counted += k;
        }
        Some(Self {
            before_m: mean(&|l| distance(&l.1)),
            after_m: mean(&|l| distance(&l.2)),
            random_floor_m: if counted > 0 {
                floor / counted as f64
            } else {
                f64::NAN
            },
            laps: laps.len(),
        })
    }
}

/// The laps dead-reckoned with the correction: in sample, out of sample,
/// and against their own scatter.
#[derive(Debug, Clone)]
pub struct AfterFigures {
    /// UMBmark figures of the bump-free laps with the correction.
    pub figures: Figures,
    /// The same with each lap corrected by the fit without it; `None` with
    /// fewer than two laps in a direction. Its E_max,syst is the in-sample
    /// one to first order (the centres of gravity of means); see `held_out`.
    pub leave_one_out: Option<Figures>,
    /// The held-out laps' distances from their start, before and after.
    pub held_out: Option<HeldOut>,
    /// Scatter of the corrected return positions.
    pub scatter: PerDirection<Option<Scatter>>,
    /// Whether E_max,syst after correction is above 3 SEM: the systematic
    /// error still stands out of the scatter, and another round of
    /// calibration would help (as the paper iterates).
    pub another_round: Option<bool>,
}

impl AfterFigures {
    /// The figures of `laps` from their corrected and leave-one-out return
    /// errors (`after`, `leave_one_out`: one per lap). The leave-one-out
    /// figures are computed with the nominal wheelbase, as each lap's own
    /// correction has another.
    pub fn of(
        laps: &[MeasuredLap],
        after: &[AfterCorrection],
        leave_one_out: &[Option<ReturnError>],
        side_m: f64,
        robot: &RobotParams,
        correction: &Correction,
    ) -> Self {
        let systematic = |errors: Vec<Option<ReturnError>>| {
            PerDirection::split(
                laps.iter().zip(errors).filter(|(l, _)| !l.bumps),
                |(l, _)| l.window.direction,
            )
            .map(|set| set.into_iter().filter_map(|(_, e)| e).collect::<Vec<_>>())
        };
        let corrected = systematic(after.iter().map(|a| Some(a.error)).collect());
        let figures = Figures::of(&corrected, side_m, correction.wheelbase_m);
        let any_loo = leave_one_out.iter().any(Option::is_some);
        let loo_figures = any_loo.then(|| {
            let loo = systematic(leave_one_out.to_vec());
            Figures::of(&loo, side_m, robot.wheelbase_m)
        });
        let scatter = corrected.as_ref().map(|errors| Scatter::of(errors));
        let another_round = match (scatter.cw, scatter.ccw) {
            (Some(cw), Some(ccw)) => Some(figures.e_max_syst_m > 3.0 * cw.sem_m.max(ccw.sem_m)),
            _ => None,
        };
        let held: Vec<_> = laps
            .iter()
            .zip(after)
            .zip(leave_one_out)
            .filter(|((l, _), _)| !l.bumps)
            .filter_map(|((l, a), loo)| Some((l.window.direction, l.error, (*loo)?, a.error)))
            .collect();
        Self {
            figures,
            leave_one_out: loo_figures,
            held_out: HeldOut::of(&held),
            scatter,
            another_round,
        }
    }
}

/// A lap against the wheel noise fitted to the scatter.
#[derive(Debug, Clone, Copy)]
pub struct LapNoise {
    /// The predicted 95% ellipse of its return position (lap-start frame).
    pub ellipse_95: Ellipse,
    /// Where its return position fell against the predicted scatter (the
    /// bump-free laps the noise was fitted on).
    pub spread: Option<LapSpread>,
}

/// Fits the wheel noise to the scatter of the bump-free laps' corrected
/// return errors, and gives every lap its predicted ellipse; `None` when a
/// direction has fewer than two such laps.
pub fn lap_noise(
    laps: &[MeasuredLap],
    after: &[AfterCorrection],
) -> Option<(NoiseFit, Vec<LapNoise>)> {
    let scatter: Vec<LapScatter> = laps
        .iter()
        .zip(after)
        .filter(|(l, _)| !l.bumps)
        .map(|(l, a)| LapScatter {
            direction: l.window.direction,
            error: a.error,
            basis: a.noise_basis,
        })
        .collect();
    let fit = fit_wheel_noise(&scatter)?;
    let mut spreads = fit.spreads.iter();
    let noise = laps
        .iter()
        .zip(after)
        .map(|(l, a)| LapNoise {
            ellipse_95: ellipse_95(&a.noise_basis, fit.noise),
            spread: if l.bumps {
                None
            } else {
                *spreads.next().expect("one spread per fitted lap")
            },
        })
        .collect();
    Some((fit, noise))
}

/// The exact calibration and its figures, next to UMBmark's.
#[derive(Debug, Clone)]
pub struct ExactCalibration {
    /// The fit: `E_d`, `E_b`, `E_s` with standard errors.
    pub fit: ExactFit,
    /// The corrected parameters it gives.
    pub correction: Correction,
    /// UMBmark figures of the laps dead-reckoned with it.
    pub figures_after: Figures,
    /// UMBmark figures of each lap dead-reckoned with the fit made without
    /// it (leave-one-out).
    pub figures_loo: Figures,
    /// The held-out laps' distances from their start, before and after.
    pub held_out: Option<HeldOut>,
}

/// Fits the exact calibration to the bump-free laps' `tracks` (one per lap,
/// `None` for bump laps), starting from UMBmark's `figures`, and measures it
/// as UMBmark's is measured.
pub fn exact_calibration<'a>(
    robot: &RobotParams,
    laps: &'a [MeasuredLap],
    tracks: Vec<Option<LapTrack>>,
    figures: &Figures,
    side_m: f64,
) -> Result<ExactCalibration, ExactError> {
    let start = WheelErrors {
        e_d: figures.e_d,
        e_b: figures.e_b,
        e_s: 1.0,
    };
    let (used, tracks): (Vec<&'a MeasuredLap>, Vec<LapTrack>) = laps
        .iter()
        .zip(tracks)
        .filter_map(|(lap, track)| Some((lap, track?)))
        .unzip();
    let fit = exact::fit(robot, &tracks, start, &ExactOptions::default())?;
    let correction = Correction::of(robot, &fit.errors);
    let error_with = |lap: &'a MeasuredLap, track: &LapTrack, errors: &WheelErrors| {
        let (calculated, turn) = track.end(errors.odometry(robot));
        (lap, return_error(&lap.absolute_in_lap, &calculated, turn))
    };
    let figures_of = |errors: Vec<(&'a MeasuredLap, ReturnError)>| {
        let split = PerDirection::split(errors, |(lap, _)| lap.window.direction)
            .map(|set| set.into_iter().map(|(_, e)| e).collect());
        Figures::of(&split, side_m, correction.wheelbase_m)
    };
    let after: Vec<_> = used
        .par_iter()
        .zip(&tracks)
        .map(|(lap, track)| error_with(lap, track, &fit.errors))
        .collect();
    let loo: Vec<_> = used
        .par_iter()
        .zip(&tracks)
        .zip(&fit.leave_one_out)
        .map(|((lap, track), errors)| error_with(lap, track, errors))
        .collect();
    let held: Vec<_> = after
        .iter()
        .zip(&loo)
        .map(|((lap, after), (_, loo))| (lap.window.direction, lap.error, *loo, *after))
        .collect();
    Ok(ExactCalibration {
        held_out: HeldOut::of(&held),
        figures_after: figures_of(after),
        figures_loo: figures_of(loo),
        fit,
        correction,
    })
}

/// The extended UMBmark's figure of the bump runs against the bump-free
/// `figures`; `None` without bump runs.
pub fn nonsystematic(laps: &[MeasuredLap], figures: &Figures) -> Option<Nonsystematic> {
    let bumps = nominal_errors(laps, true);
    (!bumps.cw.is_empty() || !bumps.ccw.is_empty())
        .then(|| Nonsystematic::compute(&bumps.cw, &bumps.ccw, figures))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::calibrate::umbmark::Direction::{Ccw, Cw};

    fn e(x_m: f64, y_m: f64) -> ReturnError {
        ReturnError {
            x_m,
            y_m,
            theta_rad: 0.0,
        }
    }

    #[test]
    fn held_out_distances_are_means_and_the_floor_the_scatter_about_each_centre() {
        // (direction, nominal, held out, in-sample corrected)
        let laps = [
            (Cw, e(3.0, 4.0), e(0.0, 1.0), e(0.0, 1.0)),
            (Cw, e(6.0, 8.0), e(0.0, -2.0), e(0.0, -1.0)),
            (Ccw, e(0.0, 2.0), e(1.0, 0.0), e(2.0, 5.0)),
            (Ccw, e(0.0, 4.0), e(-3.0, 0.0), e(4.0, 5.0)),
        ];
        let held = HeldOut::of(&laps).unwrap();
        assert_eq!(held.laps, 4);
        assert!((held.before_m - (5.0 + 10.0 + 2.0 + 4.0) / 4.0).abs() < 1e-12);
        assert!((held.after_m - (1.0 + 2.0 + 1.0 + 3.0) / 4.0).abs() < 1e-12);
        // Each corrected return is 1 from its direction's centre; two laps a
        // direction scale it by sqrt(2).
        assert!((held.random_floor_m - 2.0_f64.sqrt()).abs() < 1e-12);
        assert!(HeldOut::of(&[]).is_none());
    }
}
