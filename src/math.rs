//! Geometry shared by every stage: planar poses, angles, quaternions.
//!
//! In: nothing (leaf module). Out: [`Pose2`] and helpers that convert
//! between planar poses and the 3D poses recordings carry.

use nalgebra::{Isometry2, UnitQuaternion, Vector2};

/// A rigid planar transform; `a_from_b * p_in_b = p_in_a`.
pub type Pose2 = Isometry2<f64>;

/// The covariance of a planar pose (x, y, theta): m^2, m rad, rad^2.
pub type Covariance3 = nalgebra::Matrix3<f64>;

/// Builds a pose from a position and a heading (counter-clockwise positive).
pub fn pose2(x_m: f64, y_m: f64, heading_rad: f64) -> Pose2 {
    Pose2::new(Vector2::new(x_m, y_m), heading_rad)
}

/// The heading of a pose in radians, in (-pi, pi].
pub fn heading_rad(pose: &Pose2) -> f64 {
    pose.rotation.angle()
}

/// Wraps an angle into (-pi, pi].
pub fn wrap_angle_rad(angle_rad: f64) -> f64 {
    let wrapped = angle_rad.rem_euclid(std::f64::consts::TAU);
    if wrapped > std::f64::consts::PI {
        wrapped - std::f64::consts::TAU
    } else {
        wrapped
    }
}

/// The planar pose of a 3D pose: its position's x and y and its yaw about z.
pub fn planar_from_3d(x_m: f64, y_m: f64, orientation: &UnitQuaternion<f64>) -> Pose2 {
    let (_roll, _pitch, yaw) = orientation.euler_angles();
    pose2(x_m, y_m, yaw)
}

/// Why a pose from a recording cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// A coordinate (x, y, then the quaternion's x, y, z, w) is not finite.
    #[error("the pose holds a non-finite value: {0:?}")]
    NonFinite([f64; 6]),
    /// The orientation quaternion `[x, y, z, w]` has (nearly) zero length.
    #[error("the orientation quaternion is (near) zero: {0:?}")]
    ZeroQuaternion([f64; 4]),
}

/// Quaternions shorter than this are rejected rather than normalised.
const MIN_QUATERNION_NORM: f64 = 1e-6;

/// The planar pose of a 3D position and orientation quaternion
/// `[x, y, z, w]` from a recording: non-finite values are refused, the
/// quaternion is normalised, a (near) zero one rejected.
pub fn planar_pose(position: [f64; 2], [qx, qy, qz, qw]: [f64; 4]) -> Result<Pose2, PoseError> {
    let values = [position[0], position[1], qx, qy, qz, qw];
    if values.iter().any(|v| !v.is_finite()) {
        return Err(PoseError::NonFinite(values));
    }
    let quaternion = nalgebra::Quaternion::new(qw, qx, qy, qz);
    if quaternion.norm() < MIN_QUATERNION_NORM {
        return Err(PoseError::ZeroQuaternion([qx, qy, qz, qw]));
    }
    Ok(planar_from_3d(
        position[0],
        position[1],
        &UnitQuaternion::from_quaternion(quaternion),
    ))
}

/// The unit quaternion (x, y, z, w) of a rotation by `yaw_rad` about z.
pub fn quaternion_from_yaw(yaw_rad: f64) -> [f64; 4] {
    let half = 0.5 * yaw_rad;
    [0.0, 0.0, half.sin(), half.cos()]
}

/// Below this angle (rad), [`small_sin_cos`] sums the Taylor series, whose
/// first term left out is then under 1e-18 of the value.
const SMALL_ANGLE_RAD: f64 = 0.1;

/// The sine and cosine of `angle_rad`, as `f64::sin_cos` gives them but
/// several times faster for the small angles of one step of dead
/// reckoning (the series to the 9th and 10th power).
pub fn small_sin_cos(angle_rad: f64) -> (f64, f64) {
    if angle_rad.abs() >= SMALL_ANGLE_RAD {
        return angle_rad.sin_cos();
    }
    // 1/3!, 1/5!, ... and 1/2!, 1/4!, ..., the signs alternating.
    const SIN: [f64; 4] = [-1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362_880.0];
    const COS: [f64; 5] = [
        -1.0 / 2.0,
        1.0 / 24.0,
        -1.0 / 720.0,
        1.0 / 40_320.0,
        -1.0 / 3_628_800.0,
    ];
    let a2 = angle_rad * angle_rad;
    let series = |terms: &[f64]| terms.iter().rev().fold(0.0, |sum, term| term + a2 * sum);
    let sin = angle_rad + angle_rad * a2 * series(&SIN);
    let cos = 1.0 + a2 * series(&COS);
    (sin, cos)
}

/// Every n-th of `points`, n the smallest that leaves at most `max` (2 or
/// more), and the last point: at most `max + 1` points.
pub fn thin<T: Copy + PartialEq>(points: &[T], max: usize) -> Vec<T> {
    let step = points.len().div_ceil(max.max(2)).max(1);
    let mut out: Vec<_> = points.iter().step_by(step).copied().collect();
    if let Some(&last) = points.last()
        && out.last() != Some(&last)
    {
        out.push(last);
    }
    out
}

/// Interpolates between two poses: linear in position, shortest way in heading.
pub fn interpolate(a: &Pose2, b: &Pose2, fraction: f64) -> Pose2 {
    let position = a.translation.vector.lerp(&b.translation.vector, fraction);
    let turn = wrap_angle_rad(heading_rad(b) - heading_rad(a));
    Pose2::new(position, heading_rad(a) + fraction * turn)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use std::f64::consts::PI;

    #[test]
    fn wraps_angles_into_half_open_interval() {
        assert_abs_diff_eq!(wrap_angle_rad(3.0 * PI), PI, epsilon = 1e-12);
        assert_abs_diff_eq!(wrap_angle_rad(-PI), PI, epsilon = 1e-12);
        assert_abs_diff_eq!(wrap_angle_rad(0.5), 0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(wrap_angle_rad(-0.5 - 2.0 * PI), -0.5, epsilon = 1e-12);
    }

    #[test]
    fn yaw_survives_the_round_trip_through_a_quaternion() {
        for yaw in [-3.0, -1.0, 0.0, 0.7, 3.1] {
            let [x, y, z, w] = quaternion_from_yaw(yaw);
            let q = UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(w, x, y, z));
            assert_abs_diff_eq!(
                heading_rad(&planar_from_3d(0.0, 0.0, &q)),
                yaw,
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn small_angle_sine_and_cosine_agree_with_the_library() {
        for i in -1000..=1000 {
            let angle = f64::from(i) * 1.3e-4;
            let (sin, cos) = small_sin_cos(angle);
            let (lib_sin, lib_cos) = angle.sin_cos();
            assert!(
                (sin - lib_sin).abs() <= 2.0 * f64::EPSILON * lib_sin.abs(),
                "{angle}"
            );
            assert!((cos - lib_cos).abs() <= 2.0 * f64::EPSILON, "{angle}");
        }
        assert_eq!(small_sin_cos(2.0), 2.0_f64.sin_cos());
    }

    #[test]
    fn thinning_keeps_the_ends_and_the_budget() {
        let points: Vec<i32> = (0..11).collect();
        assert_eq!(thin(&points, 4), [0, 3, 6, 9, 10]);
        assert_eq!(thin(&points[..10], 4), [0, 3, 6, 9]);
        assert_eq!(thin(&points, 100), points);
        assert_eq!(thin(&points, 0), [0, 6, 10]);
        assert!(thin::<i32>(&[], 5).is_empty());
    }

    #[test]
    fn interpolation_takes_the_short_way_round() {
        let a = pose2(0.0, 0.0, 3.0);
        let b = pose2(2.0, 0.0, -3.0);
        let mid = interpolate(&a, &b, 0.5);
        assert_abs_diff_eq!(mid.translation.x, 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(wrap_angle_rad(heading_rad(&mid)), PI, epsilon = 1e-9);
    }
}
