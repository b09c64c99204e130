//! A look at the first messages of the candidate channels (part of stage
//! `input`): the frame each pose channel gives its poses in, and the TF
//! links of the first seconds of `/tf` and `/tf_static`, so that channels
//! can be told apart before a run reads them (the wheel controller's
//! odometry from a ground truth, a localiser's TF chain from the wheels').
//!
//! In: a [`RecordingSummary`] and the topics to look at. Out: a [`Peek`].
//! Chunks that hold none of the topics are not opened; reading stops once
//! every pose topic has shown its frame and the TF window has passed.

use std::collections::{BTreeMap, BTreeSet, HashMap};

use super::{
    ReadError, Result,
    decode::stamped_pose,
    ros2::{self, TfMessage},
    scan::{Flow, scan_records_skipping},
    select::ChannelKind,
    summary::RecordingSummary,
    tf::TfTree,
};

/// How much of `/tf` is looked at, from its first message (log time).
pub const TF_PEEK_NS: i64 = 10_000_000_000;

/// What the first messages of the candidate channels showed.
#[derive(Debug, Default)]
pub struct Peek {
    /// Topic -> the frame of its first pose message (`header.frame_id`).
    pub frames: BTreeMap<String, String>,
    /// Topic -> the joint names of its first `JointState` message.
    pub joints: BTreeMap<String, Vec<String>>,
    /// The TF links of the window, on every TF topic looked at.
    pub tf: TfTree,
}

impl Peek {
    /// The joint names of a `JointState` topic's first message.
    pub fn joints_of(&self, topic: &str) -> Option<&[String]> {
        self.joints.get(topic).map(Vec::as_slice)
    }

    fn has_seen(&self, topic: &str) -> bool {
        self.frames.contains_key(topic) || self.joints.contains_key(topic)
    }
}

/// Reads the first message of each topic in `pose_topics` (pose and
/// `JointState` channels) and the
/// first [`TF_PEEK_NS`] of `tf_topics` (with all of `static_topics`
/// within that time).
pub fn peek(
    summary: &RecordingSummary,
    pose_topics: &BTreeSet<String>,
    tf_topics: &BTreeSet<String>,
    static_topics: &BTreeSet<String>,
) -> Result<Peek> {
    let mut result = Peek::default();
    let wanted = |topic: &str| {
        pose_topics.contains(topic) || tf_topics.contains(topic) || static_topics.contains(topic)
    };
    if pose_topics.is_empty() && tf_topics.is_empty() {
        return Ok(result);
    }
    let mut tf_start: Option<i64> = None;
    let mut tf_done = tf_topics.is_empty();
    for (index, file) in summary.files.iter().enumerate() {
        let skip = |offset: u64| summary.chunk_lacks(index, offset, wanted);
        let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
        let mut channels: HashMap<u16, (String, ChannelKind)> = HashMap::new();
        scan_records_skipping(file, skip, |record| {
            match record {
                mcap::records::Record::Schema { header, .. } => {
                    schemas.insert(header.id, (header.name, header.encoding));
                }
                mcap::records::Record::Channel(channel) if wanted(&channel.topic) => {
                    let (name, encoding) =
                        schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                    if let Some(kind) = ChannelKind::of(&name, &encoding, &channel.message_encoding)
                    {
                        channels.insert(channel.id, (channel.topic, kind));
                    }
                }
                mcap::records::Record::Message { header, data } => {
                    let Some((topic, kind)) = channels.get(&header.channel_id) else {
                        return Ok(Flow::Continue);
                    };
                    let log_time_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
                    let data = if kind.is_ros2() {
                        match ros2::message_bytes(&data) {
                            Ok(data) => data,
                            Err(_) => return Ok(Flow::Continue),
                        }
                    } else {
                        std::borrow::Cow::Borrowed(&data[..])
                    };
                    if *kind == ChannelKind::TfMessage {
                        let is_static = static_topics.contains(topic);
                        if !is_static {
                            let start = *tf_start.get_or_insert(log_time_ns);
                            if log_time_ns - start > TF_PEEK_NS {
                                tf_done = true;
                            }
                        }
                        if !tf_done || is_static {
                            add_links(&mut result.tf, &data, is_static, log_time_ns);
                        }
                    } else if pose_topics.contains(topic) && !result.has_seen(topic) {
                        if *kind == ChannelKind::JointState {
                            if let Ok(m) = ros2::decode::<ros2::JointState>(&data) {
                                result.joints.insert(topic.clone(), m.name);
                            }
                        } else if let Some(frame) = frame_of(*kind, &data) {
                            result.frames.insert(topic.clone(), frame);
                        }
                    }
                    let poses_done = pose_topics.iter().all(|t| result.has_seen(t));
                    if poses_done && tf_done {
                        return Ok(Flow::Stop);
                    }
                }
                _ => {}
            }
            Ok::<_, ReadError>(Flow::Continue)
        })?;
        let poses_done = pose_topics.iter().all(|t| result.has_seen(t));
        if poses_done && tf_done {
            break;
        }
    }
    Ok(result)
}

fn add_links(tree: &mut TfTree, data: &[u8], is_static: bool, log_time_ns: i64) {
    let Ok(message) = ros2::decode::<TfMessage>(data) else {
        return;
    };
    for t in &message.transforms {
        let Some(transform) = ros2::isometry(&t.transform) else {
            continue;
        };
        if is_static {
            tree.add_static(&t.header.frame_id, &t.child_frame_id, transform);
        } else {
            let time_ns = t.header.stamp.ns().unwrap_or(log_time_ns);
            tree.add_moving(&t.header.frame_id, &t.child_frame_id, time_ns, transform);
        }
    }
}

/// The frame of a pose message's header.
fn frame_of(kind: ChannelKind, data: &[u8]) -> Option<String> {
    match kind {
        ChannelKind::PoseInFrame => super::protobuf::frame_id(kind, data),
        _ => stamped_pose(kind, data)
            .ok()
            .map(|(header, _)| header.frame_id),
    }
}
