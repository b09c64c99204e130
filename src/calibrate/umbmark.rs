//! Stage `umbmark`: the method of Borenstein & Feng (1996), on plain data.
//!
//! In: the return errors of cw and ccw laps, the side L and the nominal
//! wheelbase and diameter. Out: centres of gravity, `E_max,syst`, alpha and
//! beta, `E_d`, `E_b`, the error type, the corrected parameters, and the
//! extended UMBmark's non-systematic figure. Equation numbers refer to the
//! T-RA paper and chapter 5 of "Where am I?".

use std::fmt;

use crate::math::{Pose2, heading_rad, wrap_angle_rad};

/// The direction a lap was driven in.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, serde::Serialize, serde::Deserialize,
)]
#[serde(rename_all = "lowercase")]
pub enum Direction {
    /// Clockwise: the robot turns right, heading decreases.
    Cw,
    /// Counter-clockwise: the robot turns left, heading increases.
    Ccw,
}

impl Direction {
    /// +1 for ccw, -1 for cw: the sign of the heading change of a lap.
    pub fn sign(self) -> f64 {
        match self {
            Direction::Cw => -1.0,
            Direction::Ccw => 1.0,
        }
    }
}

impl Direction {
    /// Both directions, cw first (the paper's order).
    pub const BOTH: [Direction; 2] = [Direction::Cw, Direction::Ccw];
}

/// One value per direction: the paper's cw and ccw halves of every figure.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct PerDirection<T> {
    /// The clockwise half.
    pub cw: T,
    /// The counter-clockwise half.
    pub ccw: T,
}

impl<T> PerDirection<T> {
    /// The value of each direction made by `f`.
    pub fn from_fn(mut f: impl FnMut(Direction) -> T) -> Self {
        Self {
            cw: f(Direction::Cw),
            ccw: f(Direction::Ccw),
        }
    }

    /// The value of `direction`.
    pub fn get(&self, direction: Direction) -> &T {
        match direction {
            Direction::Cw => &self.cw,
            Direction::Ccw => &self.ccw,
        }
    }

    /// The value of `direction`, to change.
    pub fn get_mut(&mut self, direction: Direction) -> &mut T {
        match direction {
            Direction::Cw => &mut self.cw,
            Direction::Ccw => &mut self.ccw,
        }
    }

    /// Each value turned into another by `f`.
    pub fn map<U>(self, mut f: impl FnMut(T) -> U) -> PerDirection<U> {
        PerDirection {
            cw: f(self.cw),
            ccw: f(self.ccw),
        }
    }

    /// References to both values.
    pub fn as_ref(&self) -> PerDirection<&T> {
        PerDirection {
            cw: &self.cw,
            ccw: &self.ccw,
        }
    }

    /// The directions with their values, cw first.
    pub fn iter(&self) -> impl Iterator<Item = (Direction, &T)> {
        [(Direction::Cw, &self.cw), (Direction::Ccw, &self.ccw)].into_iter()
    }
}

impl<T> PerDirection<Vec<T>> {
    /// `items` split by the direction `direction_of` gives each, in order.
    pub fn split(
        items: impl IntoIterator<Item = T>,
        direction_of: impl Fn(&T) -> Direction,
    ) -> Self {
        let mut split = PerDirection {
            cw: Vec::new(),
            ccw: Vec::new(),
        };
        for item in items {
            match direction_of(&item) {
                Direction::Cw => split.cw.push(item),
                Direction::Ccw => split.ccw.push(item),
            }
        }
        split
    }
}

impl fmt::Display for Direction {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Direction::Cw => "cw",
            Direction::Ccw => "ccw",
        })
    }
}

/// A lap's return error `absolute - calculated`, in the lap-start frame
/// (x along the initial heading, y to the left).
#[derive(Debug, Clone, Copy, PartialEq, Default, serde::Serialize, serde::Deserialize)]
pub struct ReturnError {
    /// `eps_x`, m.
    pub x_m: f64,
    /// `eps_y`, m.
    pub y_m: f64,
    /// `eps_theta`, rad, counter-clockwise positive.
    pub theta_rad: f64,
}

/// The figures of one direction's runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct DirectionFigures {
    /// Number of runs.
    pub runs: usize,
    /// Centre of gravity, x, m.
    pub x_cg_m: f64,
    /// Centre of gravity, y, m.
    pub y_cg_m: f64,
    /// Distance of the centre of gravity from the origin, m.
    pub r_cg_m: f64,
    /// Mean orientation error, rad.
    pub theta_avg_rad: f64,
}

impl DirectionFigures {
    /// The centre of gravity of `errors` (SPIE eqs. 1-2).
    pub fn of(errors: &[ReturnError]) -> Self {
        let n = errors.len() as f64;
        let mean = |f: fn(&ReturnError) -> f64| {
            if errors.is_empty() {
                0.0
            } else {
                errors.iter().map(f).sum::<f64>() / n
            }
        };
        let (x_cg_m, y_cg_m) = (mean(|e| e.x_m), mean(|e| e.y_m));
        Self {
            runs: errors.len(),
            x_cg_m,
            y_cg_m,
            r_cg_m: x_cg_m.hypot(y_cg_m),
            theta_avg_rad: mean(|e| e.theta_rad),
        }
    }
}

/// Which of the two systematic errors the orientation errors show (Book p. 140).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub enum ErrorKind {
    /// Total rotation reduced (or increased) in both directions: a wrong wheelbase.
    #[serde(rename = "A")]
    A,
    /// Reduced in one direction and increased in the other: unequal diameters.
    #[serde(rename = "B")]
    B,
    /// Both are of comparable size.
    #[serde(rename = "A+B")]
    Both,
    /// The headings were not measured (returns measured by hand without
    /// `theta_rad`): the rotations cannot show the type.
    #[serde(rename = "not_measured")]
    NotMeasured,
}

/// The total rotations that show the error type.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Rotations {
    /// Mean true total rotation of the cw laps, deg (nominal -360).
    pub total_rotation_cw_deg: f64,
    /// Mean true total rotation of the ccw laps, deg (nominal +360).
    pub total_rotation_ccw_deg: f64,
    /// Part of the orientation error alike in magnitude in both directions
    /// (reduced or increased rotation both ways), deg.
    pub type_a_deg: f64,
    /// Part of the orientation error that turns both directions the same way, deg.
    pub type_b_deg: f64,
}

/// One error type counts as present beside the other when it is at least
/// this share of the other's size.
const COMPARABLE_SHARE: f64 = 0.25;

impl Rotations {
    /// The rotations of the two directions, from their mean orientation errors.
    pub fn of(cw: &DirectionFigures, ccw: &DirectionFigures) -> Self {
        // A wheelbase error under-turns both ways: eps_theta > 0 on cw, < 0 on
        // ccw. A diameter error curves every leg the same way: same sign both.
        let type_a = 0.5 * (cw.theta_avg_rad - ccw.theta_avg_rad);
        let type_b = 0.5 * (cw.theta_avg_rad + ccw.theta_avg_rad);
        Self {
            total_rotation_cw_deg: -360.0 + cw.theta_avg_rad.to_degrees(),
            total_rotation_ccw_deg: 360.0 + ccw.theta_avg_rad.to_degrees(),
            type_a_deg: type_a.to_degrees(),
            type_b_deg: type_b.to_degrees(),
        }
    }

    /// The error type these rotations show: one type when the other is
    /// less than a quarter of its size, else both.
    pub fn kind(&self) -> ErrorKind {
        let (a, b) = (self.type_a_deg.abs(), self.type_b_deg.abs());
        if a.is_nan() || b.is_nan() {
            ErrorKind::NotMeasured
        } else if b < COMPARABLE_SHARE * a {
            ErrorKind::A
        } else if a < COMPARABLE_SHARE * b {
            ErrorKind::B
        } else {
            ErrorKind::Both
        }
    }
}

/// The systematic-error figures of a set of cw and ccw runs.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Figures {
    /// Clockwise runs.
    pub cw: DirectionFigures,
    /// Counter-clockwise runs.
    pub ccw: DirectionFigures,
    /// `E_max,syst = max(r_cg,cw, r_cg,ccw)`, m.
    pub e_max_syst_m: f64,
    /// alpha (x-based, T-RA 4.24a), deg: the wheelbase error's angle.
    pub alpha_deg: f64,
    /// beta (x-based, T-RA 4.20a), deg: the curvature error's angle.
    pub beta_deg: f64,
    /// alpha from the y coordinates (T-RA 4.24b), deg: a cross-check.
    pub alpha_y_deg: f64,
    /// beta from the y coordinates (T-RA 4.20b), deg: a cross-check.
    pub beta_y_deg: f64,
    /// Radius of the curved "straight" legs, `(L/2) / sin(beta/2)`, m;
    /// `None` when beta is 0 (straight legs).
    pub radius_m: Option<f64>,
    /// `E_d = D_R / D_L`.
    pub e_d: f64,
    /// `E_b = b_actual / b_nominal`.
    pub e_b: f64,
    /// The error type (Book p. 140).
    pub error_type: ErrorKind,
    /// The total rotations that show the error type.
    pub rotations: Rotations,
}

impl Figures {
    /// The figures of the return errors of both directions (see
    /// [`Figures::compute`]).
    pub fn of(errors: &PerDirection<Vec<ReturnError>>, side_m: f64, wheelbase_m: f64) -> Self {
        Self::compute(&errors.cw, &errors.ccw, side_m, wheelbase_m)
    }

    /// Computes the figures from the return errors (x_cg, y_cg: SPIE eqs.
    /// 1-4; alpha, beta, R, E_d, E_b: T-RA 4.20-4.24 and Book 5.9-5.15).
    /// `side_m` is the side L of the square; `wheelbase_m` the *nominal* b.
    pub fn compute(cw: &[ReturnError], ccw: &[ReturnError], side_m: f64, wheelbase_m: f64) -> Self {
        let (cw, ccw) = (DirectionFigures::of(cw), DirectionFigures::of(ccw));
        let to_deg = 180.0 / std::f64::consts::PI;
        let alpha_deg = (cw.x_cg_m + ccw.x_cg_m) / (-4.0 * side_m) * to_deg;
        let beta_deg = (cw.x_cg_m - ccw.x_cg_m) / (-4.0 * side_m) * to_deg;
        let alpha_y_deg = (cw.y_cg_m - ccw.y_cg_m) / (-4.0 * side_m) * to_deg;
        let beta_y_deg = (cw.y_cg_m + ccw.y_cg_m) / (-4.0 * side_m) * to_deg;
        let half_beta = 0.5 * beta_deg.to_radians();
        let radius_m = (half_beta != 0.0).then(|| 0.5 * side_m / half_beta.sin());
        // E_d = (R + b/2) / (R - b/2), written with b / 2R = b sin(beta/2) / L
        // so that beta = 0 gives exactly 1.
        let k = wheelbase_m * half_beta.sin() / side_m;
        let rotations = Rotations::of(&cw, &ccw);
        Self {
            cw,
            ccw,
            e_max_syst_m: cw.r_cg_m.max(ccw.r_cg_m),
            alpha_deg,
            beta_deg,
            alpha_y_deg,
            beta_y_deg,
            radius_m,
            e_d: (1.0 + k) / (1.0 - k),
            e_b: 90.0 / (90.0 - alpha_deg),
            error_type: rotations.kind(),
            rotations,
        }
    }
}

/// The corrected odometry parameters.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Correction {
    /// Corrected wheelbase `E_b * b`, m.
    pub wheelbase_m: f64,
    /// Corrected left wheel diameter `c_L * D_a`, m.
    pub left_wheel_diameter_m: f64,
    /// Corrected right wheel diameter `c_R * D_a`, m.
    pub right_wheel_diameter_m: f64,
    /// Left correction factor `2 / (E_d + 1)`.
    pub c_l: f64,
    /// Right correction factor `2 / (1/E_d + 1)`.
    pub c_r: f64,
}

impl Correction {
    /// The correction that makes the odometry a robot with `errors`
    /// (diameters relative to the nominal one, so they carry `E_s`).
    pub fn of(
        robot: &crate::config::RobotParams,
        errors: &crate::calibrate::exact::WheelErrors,
    ) -> Self {
        let (c_l, c_r) = errors.factors();
        Self {
            wheelbase_m: errors.e_b * robot.wheelbase_m,
            left_wheel_diameter_m: c_l * robot.wheel_diameter_m,
            right_wheel_diameter_m: c_r * robot.wheel_diameter_m,
            c_l,
            c_r,
        }
    }

    /// The correction for `E_d`, `E_b`, keeping the average diameter `D_a`
    /// (the nominal one) fixed (Book 5.13-5.15).
    pub fn from_errors(e_d: f64, e_b: f64, wheelbase_m: f64, wheel_diameter_m: f64) -> Self {
        let c_l = 2.0 / (e_d + 1.0);
        let c_r = 2.0 / (1.0 / e_d + 1.0);
        Self {
            wheelbase_m: e_b * wheelbase_m,
            left_wheel_diameter_m: c_l * wheel_diameter_m,
            right_wheel_diameter_m: c_r * wheel_diameter_m,
            c_l,
            c_r,
        }
    }

    /// `E_d` of this correction, `c_R / c_L`.
    pub fn e_d(&self) -> f64 {
        self.c_r / self.c_l
    }

    /// Applies a further round of calibration on top of this one: diameter
    /// ratios multiply (`E_d,total = E_d,old * E_d,new`), the wheelbase is
    /// scaled by the new `E_b`, the mean diameter stays.
    pub fn then(&self, e_d_new: f64, e_b_new: f64) -> Self {
        let mean_diameter_m = 0.5 * (self.left_wheel_diameter_m + self.right_wheel_diameter_m);
        let e_d = self.e_d() * e_d_new;
        let mut next = Self::from_errors(e_d, e_b_new, self.wheelbase_m, mean_diameter_m);
        // c_L, c_R stay relative to the nominal diameter the robot started from.
        let nominal_m = self.left_wheel_diameter_m / self.c_l;
        next.c_l = next.left_wheel_diameter_m / nominal_m;
        next.c_r = next.right_wheel_diameter_m / nominal_m;
        next
    }
}

/// The extended UMBmark's measure of non-systematic errors (SPIE).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Nonsystematic {
    /// `E_theta,nonsys,avrg`, rad.
    pub e_theta_nonsys_avrg_rad: f64,
    /// Bump runs used (cw + ccw).
    pub runs: usize,
}

impl Nonsystematic {
    /// `(1/n) sum |eps_theta,i,cw,nonsys - eps_theta,avrg,cw,sys| + (same for ccw)`,
    /// the averages taken over the bump-free runs of each direction.
    pub fn compute(
        bump_cw: &[ReturnError],
        bump_ccw: &[ReturnError],
        systematic: &Figures,
    ) -> Self {
        let spread = |runs: &[ReturnError], mean_rad: f64| {
            if runs.is_empty() {
                0.0
            } else {
                runs.iter()
                    .map(|e| (e.theta_rad - mean_rad).abs())
                    .sum::<f64>()
                    / runs.len() as f64
            }
        };
        Self {
            e_theta_nonsys_avrg_rad: spread(bump_cw, systematic.cw.theta_avg_rad)
                + spread(bump_ccw, systematic.ccw.theta_avg_rad),
            runs: bump_cw.len() + bump_ccw.len(),
        }
    }
}

/// The return error `absolute - calculated` of a lap, in the lap-start frame.
pub fn return_error(
    absolute_in_lap: &Pose2,
    calculated_in_lap: &Pose2,
    calculated_turn_rad: f64,
) -> ReturnError {
    ReturnError {
        x_m: absolute_in_lap.translation.x - calculated_in_lap.translation.x,
        y_m: absolute_in_lap.translation.y - calculated_in_lap.translation.y,
        theta_rad: wrap_angle_rad(heading_rad(absolute_in_lap) - calculated_turn_rad),
    }
}

#[cfg(test)]
mod tests {
    //! The test vectors of `umbmark-method.md` (noise-free simulation,
    //! L = 4 m, b = 0.34 m).
    use super::*;
    use approx::assert_abs_diff_eq;

    fn at(x_m: f64, y_m: f64) -> ReturnError {
        ReturnError {
            x_m,
            y_m,
            theta_rad: 0.0,
        }
    }

    #[test]
    fn test_vector_both_errors() {
        let f = Figures::compute(
            &[at(-0.209948, -0.230509)],
            &[at(-0.031341, 0.031342)],
            4.0,
            0.34,
        );
        assert_abs_diff_eq!(f.e_max_syst_m, 0.311789, epsilon = 1e-6);
        assert_abs_diff_eq!(f.alpha_deg, 0.864052, epsilon = 1e-6);
        assert_abs_diff_eq!(f.beta_deg, 0.639590, epsilon = 1e-6);
        // R = (L/2) / sin(beta/2) amplifies the 1e-6 m rounding of the published
        // centres of gravity (dR/R = -dbeta/beta, |dbeta/beta| <= 6e-6): 2 mm.
        assert_abs_diff_eq!(f.radius_m.unwrap(), 358.33018, epsilon = 2e-3);
        assert_abs_diff_eq!(f.e_d, 1.000949, epsilon = 1e-6);
        assert_abs_diff_eq!(f.e_b, 1.009694, epsilon = 1e-6);
        let c = Correction::from_errors(f.e_d, f.e_b, 0.34, 0.15);
        assert_abs_diff_eq!(c.wheelbase_m, 0.3432958, epsilon = 1e-7);
        assert_abs_diff_eq!(c.c_l, 0.999526, epsilon = 1e-6);
        assert_abs_diff_eq!(c.c_r, 1.000474, epsilon = 1e-6);
        assert_abs_diff_eq!(c.left_wheel_diameter_m, 0.999526 * 0.15, epsilon = 1e-7);
    }

    #[test]
    fn test_vector_wheelbase_only() {
        let f = Figures::compute(
            &[at(-0.122419, -0.128269)],
            &[at(-0.122419, 0.128269)],
            4.0,
            0.34,
        );
        assert_abs_diff_eq!(f.alpha_deg, 0.87676, epsilon = 1e-5);
        assert_abs_diff_eq!(f.e_b, 1.00984, epsilon = 1e-5);
        assert_eq!(f.beta_deg, 0.0);
        assert_eq!(f.radius_m, None);
        assert_eq!(f.e_d, 1.0);
    }

    #[test]
    fn test_vector_diameters_only() {
        let f = Figures::compute(
            &[at(-0.092365, -0.096821)],
            &[at(0.095689, -0.091285)],
            4.0,
            0.34,
        );
        assert_abs_diff_eq!(f.beta_deg, 0.67342, epsilon = 1e-5);
        assert_abs_diff_eq!(f.e_d, 1.001000, epsilon = 1e-6);
    }

    #[test]
    fn centres_of_gravity_average_over_the_runs_of_each_direction() {
        let cw = [at(1.0, 2.0), at(3.0, 4.0)];
        let f = DirectionFigures::of(&cw);
        assert_eq!((f.runs, f.x_cg_m, f.y_cg_m), (2, 2.0, 3.0));
        assert_abs_diff_eq!(f.r_cg_m, 13.0_f64.sqrt(), epsilon = 1e-12);
    }

    #[test]
    fn error_types_follow_the_orientation_errors() {
        let dir = |theta_avg_rad: f64| DirectionFigures {
            runs: 5,
            x_cg_m: 0.0,
            y_cg_m: 0.0,
            r_cg_m: 0.0,
            theta_avg_rad,
        };
        // Under-turning both ways (wheelbase too long): type A.
        assert_eq!(Rotations::of(&dir(0.06), &dir(-0.06)).kind(), ErrorKind::A);
        // Curved legs turn both directions the same way: type B.
        assert_eq!(Rotations::of(&dir(0.05), &dir(0.05)).kind(), ErrorKind::B);
        let both = Rotations::of(&dir(0.109), &dir(-0.015));
        assert_eq!(both.kind(), ErrorKind::Both);
        let unmeasured = Rotations::of(&dir(f64::NAN), &dir(f64::NAN));
        assert_eq!(unmeasured.kind(), ErrorKind::NotMeasured);
        assert_abs_diff_eq!(
            both.total_rotation_cw_deg,
            -360.0 + 0.109_f64.to_degrees(),
            epsilon = 1e-9
        );
    }

    #[test]
    fn corrections_compose_as_the_method_says() {
        let first = Correction::from_errors(1.002, 1.01, 0.34, 0.15);
        let second = first.then(1.001, 0.995);
        assert_abs_diff_eq!(second.e_d(), 1.002 * 1.001, epsilon = 1e-12);
        assert_abs_diff_eq!(second.wheelbase_m, 0.34 * 1.01 * 0.995, epsilon = 1e-12);
        let mean = 0.5 * (second.left_wheel_diameter_m + second.right_wheel_diameter_m);
        assert_abs_diff_eq!(mean, 0.15, epsilon = 1e-12);
        assert_abs_diff_eq!(
            second.c_l * 0.15,
            second.left_wheel_diameter_m,
            epsilon = 1e-12
        );
    }

    #[test]
    fn nonsystematic_error_measures_spread_against_the_bump_free_mean() {
        let systematic = Figures::compute(
            &[ReturnError {
                theta_rad: 0.01,
                ..at(0.0, 0.0)
            }],
            &[ReturnError {
                theta_rad: -0.02,
                ..at(0.0, 0.0)
            }],
            4.0,
            0.34,
        );
        let bump = |theta_rad| ReturnError {
            theta_rad,
            ..at(0.0, 0.0)
        };
        let n = Nonsystematic::compute(&[bump(0.05), bump(0.03)], &[bump(-0.06)], &systematic);
        assert_abs_diff_eq!(n.e_theta_nonsys_avrg_rad, 0.03 + 0.04, epsilon = 1e-12);
        assert_eq!(n.runs, 3);
    }
}

/// The scatter of a direction's return positions about their centre of gravity.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Scatter {
    /// Sample standard deviation of eps_x, m.
    pub sigma_x_m: f64,
    /// Sample standard deviation of eps_y, m.
    pub sigma_y_m: f64,
    /// Standard error of the mean position, `sqrt((s_x^2 + s_y^2) / n)`, m.
    pub sem_m: f64,
}

impl Scatter {
    /// The scatter of `errors`; `None` for fewer than two runs.
    pub fn of(errors: &[ReturnError]) -> Option<Self> {
        let n = errors.len();
        if n < 2 {
            return None;
        }
        let cg = DirectionFigures::of(errors);
        let var = |f: fn(&ReturnError) -> f64, mean: f64| {
            errors.iter().map(|e| (f(e) - mean).powi(2)).sum::<f64>() / (n - 1) as f64
        };
        let (vx, vy) = (var(|e| e.x_m, cg.x_cg_m), var(|e| e.y_m, cg.y_cg_m));
        Some(Self {
            sigma_x_m: vx.sqrt(),
            sigma_y_m: vy.sqrt(),
            sem_m: ((vx + vy) / n as f64).sqrt(),
        })
    }
}

#[cfg(test)]
mod scatter_tests {
    use super::*;

    #[test]
    fn standard_error_of_the_mean() {
        let at = |x_m, y_m| ReturnError {
            x_m,
            y_m,
            theta_rad: 0.0,
        };
        let s = Scatter::of(&[at(1.0, 0.0), at(3.0, 0.0), at(2.0, 2.0), at(2.0, -2.0)]).unwrap();
        // var_x = 2/3, var_y = 8/3; sem = sqrt((2/3 + 8/3) / 4).
        assert!((s.sem_m - (10.0_f64 / 12.0).sqrt()).abs() < 1e-12);
        assert!(Scatter::of(&[at(1.0, 1.0)]).is_none());
    }
}
