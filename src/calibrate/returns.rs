//! Stage `umbmark`, from measured returns alone: the paper's procedure for
//! a robot without ground truth. It drove the square under its own
//! odometry, so its odometry says every lap ended at the start; where it
//! really stopped, measured by hand, is the return error.
//!
//! In: the measured returns ([`crate::input::returns`]) and the robot's
//! nominal parameters (with the side L). Out: a [`ReturnsCalibration`]:
//! the UMBmark figures and the correction, or why the returns cannot give
//! them.

use std::path::{Path, PathBuf};

use super::umbmark::{Correction, Direction, Figures, PerDirection, ReturnError};
use crate::{
    config::RobotParams,
    input::returns::{MeasuredReturn, ReturnsError, read_returns},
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
    let distance_m = measured.x_m.hypot(measured.y_m);
    if distance_m > side_m {
        return Err(ReturnsRunError::TooFar {
            path: path.to_path_buf(),
            row,
            distance_m,
            side_m,
        });
    }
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
