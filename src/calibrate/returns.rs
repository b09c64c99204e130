//! Stage `umbmark`, from measured returns: the paper's procedure for a
//! robot without ground truth, where the return positions are measured by
//! hand.
//!
//! - **Returns alone** ([`calibrate_returns`]): the robot drove the square
//!   under its own odometry, so its odometry says every lap ended at the
//!   start; where it really stopped is the return error.
//! - **With a recording** ([`MeasuredReturns::apply`]): the laps are found
//!   in the encoders as always; row k of the file is where lap k (in time
//!   order) really stopped, in its lap-start frame, and takes the place of
//!   the ground truth at the lap's end.
//!
//! In: the measured returns ([`crate::input::returns`]), the robot's nominal
//! parameters (with the side L), and for a recording its laps. Out: a
//! [`ReturnsCalibration`] (the UMBmark figures and the correction), or the
//! laps measured by the rows, or why the returns cannot give them.

use std::path::{Path, PathBuf};

use super::{
    MeasuredLap,
    umbmark::{Correction, Direction, Figures, PerDirection, ReturnError, return_error},
};
use crate::{
    config::RobotParams,
    input::returns::{MeasuredReturn, ReturnsError, read_returns},
    math::pose2,
    odometry::{OdometryParams, integrate},
};

/// UMBmark from measured returns.
#[derive(Debug, Clone)]
pub struct ReturnsCalibration {
    /// The returns file.
    pub source: PathBuf,
    /// The robot's nominal parameters.
    pub robot: RobotParams,
    /// The side L.
    pub square_side_m: f64,
    /// Each row's direction and return error, in file order.
    pub returns: Vec<(Direction, ReturnError)>,
    /// Whether the file gave headings (`theta_rad`); without them the
    /// headings' figures are not known.
    pub headings_measured: bool,
    /// The UMBmark figures.
    pub figures: Figures,
    /// The corrected parameters.
    pub correction: Correction,
}

/// Why measured returns give no calibration.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum ReturnsRunError {
    /// The file cannot be read.
    #[error(transparent)]
    Read(#[from] ReturnsError),
    /// A row has no direction.
    #[error(
        "{path}, row {row}: no direction; returns measured without a recording need a direction column (cw or ccw)"
    )]
    NoDirection { path: PathBuf, row: usize },
    /// A return farther from the start than a side of the square.
    #[error(
        "{path}, row {row}, columns x_m, y_m: the return is {distance_m:.3} m from the start, farther than the side L = {side_m} m (not a return error in metres?)"
    )]
    TooFar {
        path: PathBuf,
        row: usize,
        distance_m: f64,
        side_m: f64,
    },
    /// No side L.
    #[error("the robot parameters give no square_side_m: measured returns need the side L")]
    NoSide,
    /// A direction without returns.
    #[error("{path}: no {direction} return; UMBmark needs both directions (5 each)")]
    NoLaps { path: PathBuf, direction: Direction },
    /// Not one row per lap found.
    #[error(
        "{path} has {rows} {} ({}), the recordings {} {} ({}): one row per lap, in time order",
        if *.rows == 1 { "row" } else { "rows" },
        .row_list,
        .laps.len(),
        if .laps.len() == 1 { "lap" } else { "laps" },
        if .laps.is_empty() { "none".to_string() } else { .laps.join(", ") }
    )]
    CountMismatch {
        path: PathBuf,
        rows: usize,
        row_list: String,
        /// The laps found, each as `cw at 12.3 s in FILE`.
        laps: Vec<String>,
    },
    /// A row's direction is not its lap's.
    #[error(
        "{path}, row {row}, column direction: {given}, but lap {lap} (in time order) is {found}: {found_at}"
    )]
    WrongDirection {
        path: PathBuf,
        row: usize,
        lap: usize,
        given: Direction,
        found: Direction,
        found_at: String,
    },
    /// Lap numbers out of order.
    #[error(
        "{path}, row {row}, column lap: lap {lap} after lap {previous}; the rows must be in time order"
    )]
    LapOrder {
        path: PathBuf,
        row: usize,
        lap: u64,
        previous: u64,
    },
    /// The recording's laps cannot be read back.
    #[error("cannot read lap {lap} back: {reason}")]
    LapData { lap: usize, reason: String },
}

/// The measured returns of a run recorded without ground truth, read before
/// its recordings so a bad file stops the run at once.
#[derive(Debug, Clone)]
pub struct MeasuredReturns {
    /// The returns file.
    pub path: PathBuf,
    /// Its rows, in file order.
    pub rows: Vec<MeasuredReturn>,
}

impl MeasuredReturns {
    /// Reads `path`; lap numbers, where given, must increase.
    pub fn read(path: &Path) -> Result<Self, ReturnsRunError> {
        let rows = read_returns(path)?;
        let mut previous = None;
        for (i, lap) in rows
            .iter()
            .enumerate()
            .filter_map(|(i, r)| Some((i, r.lap?)))
        {
            if let Some(previous) = previous.filter(|&p| lap <= p) {
                return Err(ReturnsRunError::LapOrder {
                    path: path.to_path_buf(),
                    row: i + 2,
                    lap,
                    previous,
                });
            }
            previous = Some(lap);
        }
        Ok(Self {
            path: path.to_path_buf(),
            rows,
        })
    }

    /// Whether every row gives the heading.
    pub fn headings_measured(&self) -> bool {
        self.rows.iter().all(|r| r.theta_rad.is_some())
    }

    /// Measures `laps` (of one run, found in its encoders) by the rows: row
    /// k is where the k-th lap in time order stopped, in its lap-start frame.
    /// Without headings, the laps' heading errors are not known (NaN).
    pub fn apply(
        &self,
        laps: &mut [MeasuredLap],
        side_m: f64,
        nominal: OdometryParams,
    ) -> Result<(), ReturnsRunError> {
        let mut order: Vec<usize> = (0..laps.len()).collect();
        order.sort_by_key(|&i| (laps[i].window.start_time_ns, i));
        let describe = |lap: &MeasuredLap| {
            format!(
                "{} at {:.1} s in {}",
                lap.window.direction,
                lap.window.start_time_ns as f64 * 1e-9,
                lap.source.display()
            )
        };
        if order.len() != self.rows.len() {
            return Err(ReturnsRunError::CountMismatch {
                path: self.path.clone(),
                rows: self.rows.len(),
                row_list: self
                    .rows
                    .iter()
                    .enumerate()
                    .map(|(i, r)| match (r.lap, r.direction) {
                        (Some(lap), Some(d)) => format!("lap {lap} {d}"),
                        (Some(lap), None) => format!("lap {lap}"),
                        (None, Some(d)) => format!("row {} {d}", i + 2),
                        (None, None) => format!("row {}", i + 2),
                    })
                    .collect::<Vec<_>>()
                    .join(", "),
                laps: order.iter().map(|&i| describe(&laps[i])).collect(),
            });
        }
        let headings = self.headings_measured();
        for (k, (&i, row)) in order.iter().zip(&self.rows).enumerate() {
            let lap = &mut laps[i];
            let line = k + 2;
            let found = lap.window.direction;
            if let Some(given) = row.direction.filter(|&d| d != found) {
                return Err(ReturnsRunError::WrongDirection {
                    path: self.path.clone(),
                    row: line,
                    lap: k + 1,
                    given,
                    found,
                    found_at: describe(lap),
                });
            }
            check_distance(&self.path, line, row, side_m)?;
            let heading = if headings {
                row.theta_rad.unwrap_or(0.0)
            } else {
                f64::NAN
            };
            let absolute = pose2(row.x_m, row.y_m, heading);
            let encoders = lap.encoders().map_err(|e| ReturnsRunError::LapData {
                lap: k + 1,
                reason: e.to_string(),
            })?;
            let (calculated, turn) = integrate(nominal, &encoders);
            lap.end_in_world = lap.start_in_world * absolute;
            lap.absolute_in_lap = absolute;
            lap.error = return_error(&absolute, &calculated, turn);
        }
        Ok(())
    }
}

/// UMBmark of the returns in `path` of `robot`.
pub fn calibrate_returns(
    path: &Path,
    robot: &RobotParams,
) -> Result<ReturnsCalibration, ReturnsRunError> {
    let rows = read_returns(path)?;
    let side_m = robot.square_side_m.ok_or(ReturnsRunError::NoSide)?;
    let headings_measured = rows.iter().all(|r| r.theta_rad.is_some());
    let returns = rows
        .iter()
        .enumerate()
        .map(|(i, row)| checked(path, i + 2, row, side_m, headings_measured))
        .collect::<Result<Vec<_>, _>>()?;
    let errors = PerDirection::split(returns.iter().copied(), |(d, _)| *d)
        .map(|set| set.into_iter().map(|(_, e)| e).collect::<Vec<_>>());
    for (direction, set) in errors.iter() {
        if set.is_empty() {
            return Err(ReturnsRunError::NoLaps {
                path: path.to_path_buf(),
                direction,
            });
        }
    }
    let figures = Figures::of(&errors, side_m, robot.wheelbase_m);
    let correction = Correction::from_errors(
        figures.e_d,
        figures.e_b,
        robot.wheelbase_m,
        robot.wheel_diameter_m,
    );
    Ok(ReturnsCalibration {
        source: path.to_path_buf(),
        robot: robot.clone(),
        square_side_m: side_m,
        returns,
        headings_measured,
        figures,
        correction,
    })
}

/// A row's direction and return error: the odometry said the start, so the
/// measured position is the error (`eps = abs - calc`, calc = 0).
fn checked(
    path: &Path,
    row: usize,
    measured: &MeasuredReturn,
    side_m: f64,
    headings: bool,
) -> Result<(Direction, ReturnError), ReturnsRunError> {
    let direction = measured.direction.ok_or(ReturnsRunError::NoDirection {
        path: path.to_path_buf(),
        row,
    })?;
    check_distance(path, row, measured, side_m)?;
    Ok((
        direction,
        ReturnError {
            x_m: measured.x_m,
            y_m: measured.y_m,
            theta_rad: if headings {
                measured.theta_rad.unwrap_or(0.0)
            } else {
                f64::NAN
            },
        },
    ))
}

/// A return farther from the start than a side of the square is no return
/// (a unit or a column mistaken).
fn check_distance(
    path: &Path,
    row: usize,
    measured: &MeasuredReturn,
    side_m: f64,
) -> Result<(), ReturnsRunError> {
    let distance_m = measured.x_m.hypot(measured.y_m);
    if distance_m > side_m {
        return Err(ReturnsRunError::TooFar {
            path: path.to_path_buf(),
            row,
            distance_m,
            side_m,
        });
    }
    Ok(())
}
