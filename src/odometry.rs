//! Stage `odometry`: dead reckoning of a differential-drive robot over
//! encoder samples (Borenstein & Feng's model, midpoint integration).
//!
//! In: [`EncoderSample`]s and [`OdometryParams`]. Out: poses in the frame the
//! integration started in, and the cumulative (unwrapped) heading. Pure
//! functions and a small state machine; no I/O.

use crate::{
    config::RobotParams,
    math::{Pose2, pose2},
    samples::EncoderSample,
};

/// The parameters of the odometry model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct OdometryParams {
    /// Wheelbase b used in `dtheta = (dU_R - dU_L) / b`, m.
    pub wheelbase_m: f64,
    /// Distance the left wheel travels per encoder count, `c_L * c_m`, m.
    pub left_m_per_tick: f64,
    /// Distance the right wheel travels per encoder count, `c_R * c_m`, m.
    pub right_m_per_tick: f64,
    /// Width of the hardware counters in bits, when they wrap.
    pub counter_bits: Option<u32>,
}

impl OdometryParams {
    /// The robot's nominal odometry: `c_L = c_R = 1`, nominal wheelbase.
    pub fn nominal(robot: &RobotParams) -> Self {
        Self::corrected(robot, 1.0, 1.0, robot.wheelbase_m)
    }

    /// The odometry with correction factors `c_L`, `c_R` on the nominal
    /// conversion factor `c_m = pi D_n / ticks_per_rev`, and a wheelbase.
    pub fn corrected(robot: &RobotParams, c_l: f64, c_r: f64, wheelbase_m: f64) -> Self {
        let c_m = std::f64::consts::PI * robot.wheel_diameter_m / robot.ticks_per_rev;
        Self {
            wheelbase_m,
            left_m_per_tick: c_l * c_m,
            right_m_per_tick: c_r * c_m,
            counter_bits: robot.counter_bits,
        }
    }

    /// The wheel travels (left, right) in metres between two samples.
    pub fn wheel_travel_m(&self, from: &EncoderSample, to: &EncoderSample) -> (f64, f64) {
        let n_l = tick_delta(from.left_ticks, to.left_ticks, self.counter_bits);
        let n_r = tick_delta(from.right_ticks, to.right_ticks, self.counter_bits);
        (
            n_l as f64 * self.left_m_per_tick,
            n_r as f64 * self.right_m_per_tick,
        )
    }
}

/// The change of a cumulative count, modulo `2^bits` when the counter wraps:
/// the delta of smallest magnitude that explains the two readings.
pub fn tick_delta(from: i64, to: i64, counter_bits: Option<u32>) -> i64 {
    let delta = to.wrapping_sub(from);
    match counter_bits {
        Some(bits) if bits < 64 => {
            let modulus = 1_i128 << bits;
            let half = modulus / 2;
            ((i128::from(delta) + half).rem_euclid(modulus) - half) as i64
        }
        _ => delta,
    }
}

/// One integration step: how far the robot's centre moved and turned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Step {
    /// Left wheel travel, m.
    pub left_m: f64,
    /// Right wheel travel, m.
    pub right_m: f64,
    /// Travel of the centre, `(dU_R + dU_L) / 2`, m.
    pub distance_m: f64,
    /// Change of heading, `(dU_R - dU_L) / b`, rad.
    pub turn_rad: f64,
}

/// Dead reckoning, one encoder sample at a time.
#[derive(Debug, Clone)]
pub struct DeadReckoner {
    params: OdometryParams,
    x_m: f64,
    y_m: f64,
    heading_rad: f64,
    last: Option<EncoderSample>,
}

impl DeadReckoner {
    /// Starts at `start` (in whatever frame the caller wants poses in).
    pub fn new(params: OdometryParams, start: Pose2) -> Self {
        Self {
            params,
            x_m: start.translation.x,
            y_m: start.translation.y,
            heading_rad: start.rotation.angle(),
            last: None,
        }
    }

    /// Integrates up to `sample`; the first sample only sets the reference.
    pub fn update(&mut self, sample: &EncoderSample) -> Step {
        let Some(last) = self.last.replace(*sample) else {
            return Step::default();
        };
        let (left_m, right_m) = self.params.wheel_travel_m(&last, sample);
        let step = Step {
            left_m,
            right_m,
            distance_m: 0.5 * (right_m + left_m),
            turn_rad: (right_m - left_m) / self.params.wheelbase_m,
        };
        let (sin, cos) = (self.heading_rad + 0.5 * step.turn_rad).sin_cos();
        self.x_m += step.distance_m * cos;
        self.y_m += step.distance_m * sin;
        self.heading_rad += step.turn_rad;
        step
    }

    /// The current pose.
    pub fn pose(&self) -> Pose2 {
        pose2(self.x_m, self.y_m, self.heading_rad)
    }

    /// The heading accumulated since the start, not wrapped (a full ccw
    /// circle adds 2 pi).
    pub fn heading_rad(&self) -> f64 {
        self.heading_rad
    }

    /// The last sample integrated.
    pub fn last_sample(&self) -> Option<&EncoderSample> {
        self.last.as_ref()
    }
}

/// Dead reckoning over `samples` from the identity pose: the pose of the last
/// sample in the frame of the first, and the cumulative heading change.
pub fn integrate(params: OdometryParams, samples: &[EncoderSample]) -> (Pose2, f64) {
    let mut reckoner = DeadReckoner::new(params, Pose2::identity());
    for sample in samples {
        reckoner.update(sample);
    }
    (reckoner.pose(), reckoner.heading_rad())
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use std::f64::consts::PI;

    fn robot() -> RobotParams {
        RobotParams {
            wheelbase_m: 0.5,
            wheel_diameter_m: 1.0 / PI, // c_m = 1 / ticks_per_rev
            ticks_per_rev: 1000.0,
            square_side_m: Some(4.0),
            counter_bits: None,
            ros2: Default::default(),
            sources: Default::default(),
        }
    }

    fn sample(i: i64, left: i64, right: i64) -> EncoderSample {
        EncoderSample {
            time_ns: i * 10_000_000,
            left_ticks: left,
            right_ticks: right,
        }
    }

    #[test]
    fn equal_ticks_drive_straight_along_the_heading() {
        let samples: Vec<_> = (0..=10).map(|i| sample(i, 100 * i, 100 * i)).collect();
        let (pose, heading) = integrate(OdometryParams::nominal(&robot()), &samples);
        assert_abs_diff_eq!(pose.translation.x, 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.y, 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(heading, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn opposite_ticks_turn_on_the_spot() {
        // A quarter turn: each wheel travels (pi/2) * b/2.
        let ticks = (PI / 2.0 * 0.25 * 1000.0) as i64;
        let samples = [sample(0, 0, 0), sample(1, -ticks, ticks)];
        let (pose, heading) = integrate(OdometryParams::nominal(&robot()), &samples);
        assert_abs_diff_eq!(heading, ticks as f64 / 1000.0 * 2.0 / 0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.vector.norm(), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn midpoint_integration_of_an_arc_matches_the_chord() {
        // One step along an arc: the midpoint rule is exact for the chord direction.
        let samples = [sample(0, 0, 0), sample(1, 900, 1100)];
        let (pose, heading) = integrate(OdometryParams::nominal(&robot()), &samples);
        let (d, th) = (1.0, 0.2 / 0.5);
        assert_abs_diff_eq!(heading, th, epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.x, d * (th / 2.0).cos(), epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.y, d * (th / 2.0).sin(), epsilon = 1e-12);
    }

    #[test]
    fn counters_that_wrap_give_the_short_delta() {
        assert_eq!(tick_delta(65_530, 4, Some(16)), 10);
        assert_eq!(tick_delta(4, 65_530, Some(16)), -10);
        assert_eq!(tick_delta(-32_768, 32_767, Some(16)), -1);
        assert_eq!(tick_delta(i64::MAX, i64::MIN, None), 1);
        assert_eq!(tick_delta(100, 90, None), -10);
        let wrapped = [sample(0, 65_000, 65_000), sample(1, 536, 536)];
        let (pose, _) = integrate(
            OdometryParams::nominal(&RobotParams {
                counter_bits: Some(16),
                ..robot()
            }),
            &wrapped,
        );
        assert_abs_diff_eq!(pose.translation.x, 1.072, epsilon = 1e-12);
    }

    #[test]
    fn correction_factors_scale_each_wheel() {
        let params = OdometryParams::corrected(&robot(), 0.9, 1.1, 0.6);
        assert_abs_diff_eq!(params.left_m_per_tick, 0.9e-3, epsilon = 1e-15);
        assert_abs_diff_eq!(params.right_m_per_tick, 1.1e-3, epsilon = 1e-15);
        assert_eq!(params.wheelbase_m, 0.6);
    }
}
