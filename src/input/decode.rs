//! Messages of the selected channels into samples, streaming: protobuf
//! (`umbmark.WheelEncoders`, `foxglove.PoseInFrame`) and ROS 2 CDR
//! (`JointState`, `PoseStamped`, `Odometry`, `TFMessage` with the static
//! transforms of `/tf_static`).
//!
//! In: a recording's files and a [`Selection`]. Out: [`Sample`]s in file
//! order and [`SampleStats`] counting what could not be used.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion};

use super::{
    MessageError, ReadError, Result, protobuf,
    ros2::{self, JointState, Odometry, PoseStamped, TfMessage},
    scan::{Cut, Flow, scan_records_skipping},
    select::{ChannelKind, SelectedChannel, Selection},
    summary::RecordingSummary,
};
use crate::{
    math::planar_from_3d,
    samples::{EncoderSample, PoseSample, Sample},
};

/// Counts per wheel revolution at which `JointState` positions (rad) are
/// read: fine enough (3.7e-7 rad) that the rounding is far below any
/// encoder's resolution, and, since positions are cumulative, it does not
/// accumulate.
pub const JOINT_TICKS_PER_REV: f64 = 16_777_216.0;

/// What decoding needs besides the messages.
#[derive(Debug, Clone, PartialEq)]
pub struct DecodeOptions {
    /// Name of the left wheel joint in `JointState` messages.
    pub left_joint: Option<String>,
    /// Name of the right wheel joint in `JointState` messages.
    pub right_joint: Option<String>,
    /// Parent frame of the TF ground truth (the fixed world).
    pub tf_parent_frame: String,
    /// Child frame of the TF ground truth (the robot).
    pub tf_child_frame: String,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            left_joint: None,
            right_joint: None,
            tf_parent_frame: "world".to_string(),
            tf_child_frame: "base_link".to_string(),
        }
    }
}

/// Counts of what a sample pass read and could not use.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct SampleStats {
    /// Encoder samples decoded.
    pub encoder_messages: u64,
    /// Ground-truth samples decoded.
    pub pose_messages: u64,
    /// Messages on the selected channels that did not decode, skipped.
    pub undecodable_messages: u64,
    /// The first of those: what was wrong, with its log time.
    pub first_undecodable: Option<String>,
    /// `JointState` messages without one of the wheel joints, or with
    /// `name` and `position` of different lengths, skipped.
    pub skipped_joint_states: u64,
    /// TF ground-truth messages without the configured parent -> child chain.
    pub unresolved_transforms: u64,
    /// Bytes read.
    pub bytes_read: u64,
    /// Set when a file is damaged or unfinished: where reading stopped.
    pub cut: Option<Cut>,
    /// Chunks skipped because they were corrupt.
    pub corrupt_chunks: Vec<Cut>,
    /// The world frame the ground truth is given in.
    pub ground_truth_frame: Option<String>,
}

enum Issue {
    Undecodable(MessageError),
    SkippedJointState,
    UnresolvedTransform,
}

/// Decodes messages of the selected channels, keeping what it needs across
/// messages (the wheel joints' names, the static transform tree).
#[derive(Debug)]
pub struct SampleDecoder {
    path: PathBuf,
    options: DecodeOptions,
    joints: Option<(String, String)>,
    /// child frame -> (parent frame, parent_from_child)
    static_tree: HashMap<String, (String, Isometry3<f64>)>,
}

fn iso(t: &ros2::Transform) -> Option<Isometry3<f64>> {
    let q = &t.rotation;
    let v = &t.translation;
    let values = [v.x, v.y, v.z, q.x, q.y, q.z, q.w];
    let quaternion = NQuaternion::new(q.w, q.x, q.y, q.z);
    (values.iter().all(|x| x.is_finite()) && quaternion.norm() > 1e-6).then(|| {
        Isometry3::from_parts(
            Translation3::new(v.x, v.y, v.z),
            UnitQuaternion::from_quaternion(quaternion),
        )
    })
}

fn stamp_or(time: &ros2::Time, log_time_ns: i64) -> i64 {
    time.ns().unwrap_or(log_time_ns)
}

impl SampleDecoder {
    /// A decoder for the recording at `path`.
    pub fn new(path: &Path, options: DecodeOptions) -> Self {
        Self {
            path: path.to_path_buf(),
            options,
            joints: None,
            static_tree: HashMap::new(),
        }
    }

    /// `ancestor_from_descendant` along static transforms (identity when equal).
    fn static_path(&self, ancestor: &str, descendant: &str) -> Option<Isometry3<f64>> {
        let mut transform = Isometry3::identity();
        let mut frame = descendant;
        for _ in 0..=self.static_tree.len() {
            if frame == ancestor {
                return Some(transform);
            }
            let (parent, parent_from_frame) = self.static_tree.get(frame)?;
            transform = parent_from_frame * transform;
            frame = parent;
        }
        None
    }

    fn wheel_joints(&mut self, topic: &str, message: &JointState) -> Result<(String, String)> {
        if let Some(joints) = &self.joints {
            return Ok(joints.clone());
        }
        let pick =
            |configured: &Option<String>, side: &str| -> std::result::Result<String, String> {
                if let Some(name) = configured {
                    return Ok(name.clone());
                }
                let matching: Vec<&String> = message
                    .name
                    .iter()
                    .filter(|n| n.to_lowercase().contains(side))
                    .collect();
                match matching.as_slice() {
                    [one] => Ok((*one).clone()),
                    [] => Err(format!("no joint name contains {side:?}")),
                    _ => Err(format!("several joint names contain {side:?}")),
                }
            };
        let joints = pick(&self.options.left_joint, "left")
            .and_then(|left| pick(&self.options.right_joint, "right").map(|right| (left, right)))
            .map_err(|reason| ReadError::Joints {
                path: self.path.clone(),
                topic: topic.to_string(),
                names: message.name.clone(),
                reason,
            })?;
        self.joints = Some(joints.clone());
        Ok(joints)
    }

    fn decode(
        &mut self,
        channel: &SelectedChannel,
        is_static: bool,
        data: &[u8],
        log_time_ns: i64,
    ) -> Result<std::result::Result<Option<Sample>, Issue>> {
        let pose = |time_ns: i64, pose: &ros2::Pose| {
            ros2::planar(&pose.position, &pose.orientation)
                .map_err(MessageError::from)
                .map(|pose_in_world| {
                    Some(Sample::Pose(PoseSample {
                        time_ns,
                        pose_in_world,
                    }))
                })
        };
        Ok(match channel.kind {
            ChannelKind::WheelEncoders | ChannelKind::PoseInFrame => {
                protobuf::decode(channel.kind, data, log_time_ns)
                    .map(Some)
                    .map_err(Issue::Undecodable)
            }
            ChannelKind::PoseStamped => ros2::decode::<PoseStamped>(data)
                .and_then(|m| pose(stamp_or(&m.header.stamp, log_time_ns), &m.pose))
                .map_err(Issue::Undecodable),
            ChannelKind::Odometry => ros2::decode::<Odometry>(data)
                .and_then(|m| pose(stamp_or(&m.header.stamp, log_time_ns), &m.pose.pose))
                .map_err(Issue::Undecodable),
            ChannelKind::JointState => match ros2::decode::<JointState>(data) {
                Err(reason) => Err(Issue::Undecodable(reason)),
                Ok(message) => {
                    let (left, right) = self.wheel_joints(&channel.topic, &message)?;
                    let at = |name: &str| message.name.iter().position(|n| n == name);
                    match (at(&left), at(&right)) {
                        (Some(l), Some(r)) if message.name.len() == message.position.len() => {
                            let (a_l, a_r) = (message.position[l], message.position[r]);
                            if a_l.is_finite() && a_r.is_finite() {
                                let ticks = |rad: f64| {
                                    (rad / std::f64::consts::TAU * JOINT_TICKS_PER_REV).round()
                                        as i64
                                };
                                Ok(Some(Sample::Encoder(EncoderSample {
                                    time_ns: stamp_or(&message.header.stamp, log_time_ns),
                                    left_ticks: ticks(a_l),
                                    right_ticks: ticks(a_r),
                                })))
                            } else {
                                Err(Issue::Undecodable(MessageError::JointPositions(a_l, a_r)))
                            }
                        }
                        _ => Err(Issue::SkippedJointState),
                    }
                }
            },
            ChannelKind::TfMessage => match ros2::decode::<TfMessage>(data) {
                Err(reason) => Err(Issue::Undecodable(reason)),
                Ok(message) if is_static => {
                    for t in &message.transforms {
                        if let Some(transform) = iso(&t.transform) {
                            self.static_tree.insert(
                                t.child_frame_id.clone(),
                                (t.header.frame_id.clone(), transform),
                            );
                        }
                    }
                    Ok(None)
                }
                Ok(message) => {
                    let (parent, child) =
                        (&self.options.tf_parent_frame, &self.options.tf_child_frame);
                    let found = message.transforms.iter().find_map(|t| {
                        let above = self.static_path(parent, &t.header.frame_id)?;
                        let below = self.static_path(&t.child_frame_id, child)?;
                        let world_from_robot = above * iso(&t.transform)? * below;
                        let p = world_from_robot.translation.vector;
                        Some(PoseSample {
                            time_ns: stamp_or(&t.header.stamp, log_time_ns),
                            pose_in_world: planar_from_3d(p.x, p.y, &world_from_robot.rotation),
                        })
                    });
                    found
                        .map(|s| Some(Sample::Pose(s)))
                        .ok_or(Issue::UnresolvedTransform)
                }
            },
        })
    }
}

/// Streams the samples of the selected channels, in file order, to
/// `on_sample`.
///
/// Messages on other channels are not decoded. A message on a selected
/// channel that cannot be used is skipped and counted in the stats.
pub fn read_samples(
    recording: &RecordingSummary,
    selection: &Selection,
    options: &DecodeOptions,
    mut on_sample: impl FnMut(Sample),
) -> Result<SampleStats> {
    let mut decoder = SampleDecoder::new(&recording.path, options.clone());
    let mut stats = SampleStats {
        ground_truth_frame: (selection.ground_truth.kind == ChannelKind::TfMessage)
            .then(|| options.tf_parent_frame.clone()),
        ..SampleStats::default()
    };
    let wanted: Vec<(&SelectedChannel, bool)> = [
        (&selection.encoders, false),
        (&selection.ground_truth, false),
    ]
    .into_iter()
    .chain(selection.static_transforms.iter().map(|c| (c, true)))
    .collect();
    for (index, file) in recording.files.iter().enumerate() {
        // Chunks whose index lists none of the wanted topics are not opened.
        let empty = std::collections::BTreeMap::new();
        let chunk_topics = recording.chunk_topics.get(index).unwrap_or(&empty);
        let skip = |offset: u64| {
            chunk_topics.get(&offset).is_some_and(|topics| {
                !topics
                    .iter()
                    .any(|t| wanted.iter().any(|(s, _)| &s.topic == t))
            })
        };
        // Channel ids are per file: match them by topic and schema as they come.
        let mut schemas: HashMap<u16, (String, String)> = HashMap::new();
        let mut channels: HashMap<u16, (&SelectedChannel, bool)> = HashMap::new();
        let end = scan_records_skipping(file, skip, |record| {
            match record {
                mcap::records::Record::Schema { header, .. } => {
                    schemas.insert(header.id, (header.name, header.encoding));
                }
                mcap::records::Record::Channel(channel) => {
                    let (name, encoding) =
                        schemas.get(&channel.schema_id).cloned().unwrap_or_default();
                    let kind = ChannelKind::of(&name, &encoding, &channel.message_encoding);
                    if let Some(&(selected, is_static)) = wanted
                        .iter()
                        .find(|(s, _)| s.topic == channel.topic && Some(s.kind) == kind)
                    {
                        channels.insert(channel.id, (selected, is_static));
                    }
                }
                mcap::records::Record::Message { header, data } => {
                    let Some(&(channel, is_static)) = channels.get(&header.channel_id) else {
                        return Ok(Flow::Continue);
                    };
                    let log_time_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
                    match decoder.decode(channel, is_static, &data, log_time_ns)? {
                        Ok(None) => {}
                        Ok(Some(sample)) => {
                            match sample {
                                Sample::Encoder(_) => stats.encoder_messages += 1,
                                Sample::Pose(_) => {
                                    stats.pose_messages += 1;
                                    if stats.ground_truth_frame.is_none() {
                                        stats.ground_truth_frame =
                                            protobuf::frame_id(channel.kind, &data)
                                                .or_else(|| ros2_frame(channel.kind, &data));
                                    }
                                }
                            }
                            on_sample(sample);
                        }
                        Err(Issue::SkippedJointState) => stats.skipped_joint_states += 1,
                        Err(Issue::UnresolvedTransform) => stats.unresolved_transforms += 1,
                        Err(Issue::Undecodable(reason)) => {
                            stats.undecodable_messages += 1;
                            if stats.first_undecodable.is_none() {
                                stats.first_undecodable = Some(format!(
                                    "{} at log time {log_time_ns} ns: {reason}",
                                    channel.topic
                                ));
                            }
                        }
                    }
                }
                _ => {}
            }
            Ok::<_, ReadError>(Flow::Continue)
        })?;
        stats.bytes_read += end.bytes_read;
        stats.cut = stats.cut.take().or(end.cut);
        stats.corrupt_chunks.extend(end.corrupt_chunks);
    }
    Ok(stats)
}

/// The frame of a ROS 2 pose message's header.
fn ros2_frame(kind: ChannelKind, data: &[u8]) -> Option<String> {
    match kind {
        ChannelKind::PoseStamped => ros2::decode::<PoseStamped>(data)
            .ok()
            .map(|m| m.header.frame_id),
        ChannelKind::Odometry => ros2::decode::<Odometry>(data)
            .ok()
            .map(|m| m.header.frame_id),
        _ => None,
    }
}

impl SampleDecoder {
    /// Decodes one message of a selected channel for a copying pass: the
    /// sample, or `None` when the message gives none.
    pub fn sample(
        &mut self,
        channel: &SelectedChannel,
        data: &[u8],
        log_time_ns: i64,
    ) -> Option<Sample> {
        self.decode(channel, false, data, log_time_ns).ok()?.ok()?
    }
}
