//! Decoding of the protobuf channels of umbmark's input contract:
//! `umbmark.WheelEncoders` and `foxglove.PoseInFrame`.
//!
//! In: one message's bytes and its log time. Out: a [`Sample`], or why the
//! message cannot be used. Transport types end here.

use prost::Message;

use super::{ChannelKind, MessageError};
use crate::{
    math::planar_pose,
    proto,
    samples::{EncoderSample, PoseSample, Sample},
};

pub(super) fn decode(
    kind: ChannelKind,
    data: &[u8],
    log_time_ns: i64,
) -> Result<Sample, MessageError> {
    let protobuf = |e: prost::DecodeError| MessageError::Protobuf(e.to_string());
    match kind {
        ChannelKind::WheelEncoders => {
            let message = proto::WheelEncoders::decode(data).map_err(protobuf)?;
            let time_ns = match message.timestamp {
                Some(t) => timestamp_ns(t.seconds, i64::from(t.nanos))?,
                None => log_time_ns,
            };
            Ok(Sample::Encoder(EncoderSample {
                time_ns,
                left_ticks: message.left_ticks,
                right_ticks: message.right_ticks,
            }))
        }
        ChannelKind::PoseInFrame => {
            let message = foxglove::messages::PoseInFrame::decode(data).map_err(protobuf)?;
            let time_ns = match message.timestamp {
                Some(t) => timestamp_ns(i64::from(t.sec()), i64::from(t.nsec()))?,
                None => log_time_ns,
            };
            let missing = MessageError::Missing;
            let pose = message.pose.ok_or(missing("the message has no pose"))?;
            let p = pose.position.ok_or(missing("the pose has no position"))?;
            let q = pose
                .orientation
                .ok_or(missing("the pose has no orientation"))?;
            let pose_in_world = planar_pose([p.x, p.y], [q.x, q.y, q.z, q.w])?;
            Ok(Sample::Pose(PoseSample::at(time_ns, pose_in_world)))
        }
        other => Err(MessageError::NotProtobuf(other)),
    }
}

fn timestamp_ns(seconds: i64, nanos: i64) -> Result<i64, MessageError> {
    seconds
        .checked_mul(1_000_000_000)
        .and_then(|ns| ns.checked_add(nanos))
        .ok_or(MessageError::Timestamp { seconds, nanos })
}

/// The frame of a ground-truth message.
pub(super) fn frame_id(kind: ChannelKind, data: &[u8]) -> Option<String> {
    match kind {
        ChannelKind::PoseInFrame => foxglove::messages::PoseInFrame::decode(data)
            .ok()
            .map(|m| m.frame_id),
        _ => None,
    }
}
