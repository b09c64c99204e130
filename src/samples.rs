//! What the stages pass on: typed samples, free of any file format.
//!
//! In: nothing (leaf module). Out: [`EncoderSample`] and [`PoseSample`], made
//! by `read` (and `simulate`), consumed by `odometry`, `laps` and `umbmark`.

use crate::math::Pose2;

/// One reading of both wheel encoders.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct EncoderSample {
    /// Sample time, nanoseconds since the Unix epoch.
    pub time_ns: i64,
    /// Cumulative count of the left wheel's encoder (may wrap, see `counter_bits`).
    pub left_ticks: i64,
    /// Cumulative count of the right wheel's encoder (may wrap, see `counter_bits`).
    pub right_ticks: i64,
}

/// One ground-truth pose of the robot in the fixed world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PoseSample {
    /// Sample time, nanoseconds since the Unix epoch.
    pub time_ns: i64,
    /// The robot's planar pose in the world frame (`world_from_robot`).
    pub pose_in_world: Pose2,
    /// The times of the earliest and the latest measurement the pose was
    /// made of: both `time_ns` for a pose measured at once; for a TF chain,
    /// those of the link samples interpolated. Kept while reading (rest
    /// poses prefer poses measured inside the rest), not spilled.
    pub measured_ns: [i64; 2],
}

impl PoseSample {
    /// A pose measured at once at `time_ns`.
    pub fn at(time_ns: i64, pose_in_world: Pose2) -> Self {
        Self {
            time_ns,
            pose_in_world,
            measured_ns: [time_ns; 2],
        }
    }
}

/// A sample of either kind, in the order the recording holds them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Sample {
    /// A wheel-encoder reading.
    Encoder(EncoderSample),
    /// A ground-truth pose.
    Pose(PoseSample),
}
