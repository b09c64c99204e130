//! The messages umbmark writes, encoded: Foxglove `PoseInFrame`, ROS 2
//! `nav_msgs/msg/Odometry` (CDR), umbmark's protobuf messages, and the
//! schemas (FileDescriptorSets) that describe them (part of stage `output`).
//!
//! In: samples and times. Out: messages and schema bytes.

use crate::{
    math::{heading_rad, quaternion_from_yaw},
    proto,
    samples::{EncoderSample, PoseSample},
};

/// Self-contained FileDescriptorSet of `umbmark.WheelEncoders`.
pub const WHEEL_ENCODERS_FDS: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/umbmark_WheelEncoders.fds"));

/// Self-contained FileDescriptorSet of `umbmark.Calibration`.
pub const CALIBRATION_FDS: &[u8] =
    include_bytes!(concat!(env!("OUT_DIR"), "/umbmark_Calibration.fds"));

/// Nanoseconds since the epoch as a protobuf timestamp.
pub fn timestamp(time_ns: i64) -> prost_types::Timestamp {
    prost_types::Timestamp {
        seconds: time_ns.div_euclid(1_000_000_000),
        nanos: time_ns.rem_euclid(1_000_000_000) as i32,
    }
}

/// Nanoseconds since the epoch as a Foxglove timestamp (saturating).
pub fn foxglove_timestamp(time_ns: i64) -> foxglove::messages::Timestamp {
    let sec = time_ns
        .div_euclid(1_000_000_000)
        .clamp(0, i64::from(u32::MAX)) as u32;
    foxglove::messages::Timestamp::new(sec, time_ns.rem_euclid(1_000_000_000) as u32)
}

/// A ground-truth sample as a `foxglove.PoseInFrame`.
pub fn pose_in_frame(sample: &PoseSample, frame_id: &str) -> foxglove::messages::PoseInFrame {
    let [x, y, z, w] = quaternion_from_yaw(heading_rad(&sample.pose_in_world));
    foxglove::messages::PoseInFrame {
        timestamp: Some(foxglove_timestamp(sample.time_ns)),
        frame_id: frame_id.to_string(),
        pose: Some(foxglove::messages::Pose {
            position: Some(foxglove::messages::Vector3 {
                x: sample.pose_in_world.translation.x,
                y: sample.pose_in_world.translation.y,
                z: 0.0,
            }),
            orientation: Some(foxglove::messages::Quaternion { x, y, z, w }),
        }),
    }
}

/// A pose as a CDR-encoded `nav_msgs/msg/Odometry` (pose only, zero
/// covariance and twist), child frame `base_link`.
pub fn ros2_odometry(sample: &PoseSample, frame_id: &str) -> Vec<u8> {
    use crate::input::ros2;
    let [x, y, z, w] = quaternion_from_yaw(heading_rad(&sample.pose_in_world));
    let message = ros2::Odometry {
        header: ros2::Header {
            stamp: ros2::Time::from_ns(sample.time_ns),
            frame_id: frame_id.to_string(),
        },
        child_frame_id: "base_link".to_string(),
        pose: ros2::PoseWithCovariance {
            pose: ros2::Pose {
                position: ros2::Vector3 {
                    x: sample.pose_in_world.translation.x,
                    y: sample.pose_in_world.translation.y,
                    z: 0.0,
                },
                orientation: ros2::Quaternion { x, y, z, w },
            },
            covariance: [[0.0; 6]; 6],
        },
        twist: ros2::TwistWithCovariance {
            twist: ros2::Twist::default(),
            covariance: [[0.0; 6]; 6],
        },
    };
    cdr::serialize::<_, _, cdr::CdrLe>(&message, cdr::Infinite)
        .expect("CDR serialises plain structs")
}

/// An encoder sample as a `umbmark.WheelEncoders`.
pub fn wheel_encoders(sample: &EncoderSample) -> proto::WheelEncoders {
    proto::WheelEncoders {
        timestamp: Some(timestamp(sample.time_ns)),
        left_ticks: sample.left_ticks,
        right_ticks: sample.right_ticks,
    }
}
