//! Wheel travel rebuilt where a bag records no counts or angles (part of
//! stage `input`): joint velocities integrated between stamps, and each
//! wheel's travel recovered from a `diff_drive_controller`'s odometry.
//!
//! In: stamped wheel velocities, or stamped planar poses of the
//! controller. Out: cumulative wheel angles (rad), or why a message cannot
//! be used.

use super::MessageError;
use crate::math::{Pose2, heading_rad, wrap_angle_rad};

/// The wheel radii and separation a `diff_drive_controller` ran with (its
/// nominal parameters times its multipliers): what recovers each wheel's
/// travel from the controller's odometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ControllerWheels {
    /// `wheel_separation * wheel_separation_multiplier`, m.
    pub separation_m: f64,
    /// `wheel_radius * left_wheel_radius_multiplier`, m.
    pub left_radius_m: f64,
    /// `wheel_radius * right_wheel_radius_multiplier`, m.
    pub right_radius_m: f64,
}

/// What the wheel travel was read from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum WheelSource {
    /// Encoder counts (`umbmark.WheelEncoders`).
    EncoderCounts,
    /// `JointState` positions: the wheel angles.
    JointPositions,
    /// `JointState` velocities integrated between stamps (positions empty).
    JointVelocities,
    /// The wheel controller's `nav_msgs/Odometry`, each wheel's travel
    /// recovered from consecutive poses.
    ControllerOdometry,
}

impl WheelSource {
    /// Whether the travel is exactly what the encoders gave (up to the
    /// messages' rounding), rather than rebuilt from rates or poses.
    pub fn is_exact(self) -> bool {
        matches!(self, Self::EncoderCounts | Self::JointPositions)
    }
}

impl std::fmt::Display for WheelSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::EncoderCounts => "encoder counts",
            Self::JointPositions => "joint positions",
            Self::JointVelocities => "joint velocities, integrated between stamps",
            Self::ControllerOdometry => {
                "the wheel controller's odometry, wheel travel recovered from its poses"
            }
        })
    }
}

/// Joint velocities integrated with the trapezoidal rule between stamps.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub(super) struct VelocityIntegrator {
    /// The previous stamp and velocities.
    last: Option<(i64, [f64; 2])>,
    angles: [f64; 2],
}

impl VelocityIntegrator {
    /// The wheel angles at `time_ns`, given the velocities there (rad/s).
    pub(super) fn push(
        &mut self,
        time_ns: i64,
        velocities: [f64; 2],
    ) -> Result<[f64; 2], MessageError> {
        if !velocities.iter().all(|v| v.is_finite()) {
            return Err(MessageError::JointVelocities(velocities[0], velocities[1]));
        }
        if let Some((previous_ns, before)) = self.last {
            if time_ns <= previous_ns {
                return Err(MessageError::NotAfterPrevious {
                    stamp_ns: time_ns,
                    previous_ns,
                });
            }
            let dt = (time_ns - previous_ns) as f64 * 1e-9;
            self.angles = [0, 1].map(|w| self.angles[w] + 0.5 * (before[w] + velocities[w]) * dt);
        }
        self.last = Some((time_ns, velocities));
        Ok(self.angles)
    }
}

/// Each wheel's travel between consecutive poses of a wheel controller's
/// odometry, as the controller integrated it: a path of constant curvature,
/// `(right - left) / separation` its turn.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct ControllerRecovery {
    wheels: ControllerWheels,
    /// The previous stamp and pose (x, y, heading).
    last: Option<(i64, [f64; 3])>,
    angles: [f64; 2],
}

impl ControllerRecovery {
    pub(super) fn new(wheels: ControllerWheels) -> Self {
        Self {
            wheels,
            last: None,
            angles: [0.0; 2],
        }
    }

    /// The wheel angles at `time_ns`, given the controller's pose there.
    pub(super) fn push(&mut self, time_ns: i64, pose: &Pose2) -> Result<[f64; 2], MessageError> {
        let now = [pose.translation.x, pose.translation.y, heading_rad(pose)];
        if let Some((previous_ns, before)) = self.last {
            if time_ns <= previous_ns {
                return Err(MessageError::NotAfterPrevious {
                    stamp_ns: time_ns,
                    previous_ns,
                });
            }
            let turn = wrap_angle_rad(now[2] - before[2]);
            let mean = before[2] + 0.5 * turn;
            let chord = (now[0] - before[0]) * mean.cos() + (now[1] - before[1]) * mean.sin();
            let travel = arc_length(chord, turn);
            let half_turn = 0.5 * turn * self.wheels.separation_m;
            self.angles[0] += (travel - half_turn) / self.wheels.left_radius_m;
            self.angles[1] += (travel + half_turn) / self.wheels.right_radius_m;
        }
        self.last = Some((time_ns, now));
        Ok(self.angles)
    }
}

/// The distance travelled along an arc of heading change `turn_rad` whose
/// chord, projected on the mean heading, is `chord_m`: what
/// `diff_drive_controller` integrated (exactly on an arc; as a chord below
/// 1e-6 rad, where the two differ by less than 1e-13).
fn arc_length(chord_m: f64, turn_rad: f64) -> f64 {
    let half = 0.5 * turn_rad;
    if half.abs() < 1e-4 {
        chord_m * (1.0 + half * half / 6.0)
    } else {
        chord_m * half / half.sin()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::pose2;

    #[test]
    fn the_controllers_arcs_give_back_each_wheels_travel() {
        let wheels = ControllerWheels {
            separation_m: 0.35,
            left_radius_m: 0.07,
            right_radius_m: 0.071,
        };
        // Integrate known wheel travel as diff_drive_controller does
        // (exact arcs), then recover it.
        let steps = [
            (0.01, 0.01),
            (0.012, 0.008),
            (-0.005, 0.005),
            (0.0, 0.0),
            (0.02, 0.019),
        ];
        let (mut x, mut y, mut heading) = (1.0, -2.0, 0.3);
        let mut recovery = ControllerRecovery::new(wheels);
        recovery.push(0, &pose2(x, y, heading)).unwrap();
        let mut want = [0.0_f64; 2];
        for (i, (left, right)) in steps.into_iter().enumerate() {
            let (linear, angular) = ((left + right) / 2.0, (right - left) / wheels.separation_m);
            if angular == 0.0 {
                x += linear * heading.cos();
                y += linear * heading.sin();
            } else {
                let r = linear / angular;
                let old = heading;
                heading += angular;
                x += r * (heading.sin() - old.sin());
                y -= r * (heading.cos() - old.cos());
            }
            want[0] += left / wheels.left_radius_m;
            want[1] += right / wheels.right_radius_m;
            let got = recovery
                .push((i as i64 + 1) * 20_000_000, &pose2(x, y, heading))
                .unwrap();
            assert!(
                (got[0] - want[0]).abs() < 1e-12 && (got[1] - want[1]).abs() < 1e-12,
                "{got:?} {want:?}"
            );
        }
        assert!(
            recovery.push(0, &pose2(x, y, heading)).is_err(),
            "stamps must increase"
        );
    }

    #[test]
    fn velocities_are_integrated_by_the_trapezoidal_rule() {
        let mut integrator = VelocityIntegrator::default();
        assert_eq!(integrator.push(0, [0.0, 1.0]).unwrap(), [0.0, 0.0]);
        assert_eq!(
            integrator.push(500_000_000, [2.0, 1.0]).unwrap(),
            [0.5, 0.5]
        );
        assert!(integrator.push(500_000_000, [2.0, 1.0]).is_err());
        assert!(integrator.push(600_000_000, [f64::NAN, 1.0]).is_err());
    }
}
