//! Messages of the selected channels into samples, streaming: protobuf
//! (`umbmark.WheelEncoders`, `foxglove.PoseInFrame`) and ROS 2 CDR, plain
//! or zstd-compressed per message: wheels from `JointState` positions or
//! velocities or from a wheel controller's `nav_msgs/Odometry`; ground truth
//! from `PoseStamped`, `PoseWithCovarianceStamped`, `Odometry` or a TF chain
//! (`TFMessage` on `/tf` and `/tf_static`, see [`super::tf`]). A ground
//! truth that is the wheel odometry itself is refused here, whatever chose
//! it.
//!
//! In: a recording's files and a [`Selection`]. Out: [`Sample`]s in file
//! order and [`SampleStats`] counting what could not be used.

use std::collections::HashMap;
use std::path::{Path, PathBuf};

use super::{
    MessageError, ReadError, Result, chunks, protobuf,
    ros2::{self, JointState, Odometry, PoseStamped, PoseWithCovarianceStamped, TfMessage},
    scan::{Cut, Flow, scan_records_skipping},
    select::{ChannelKind, SelectedChannel, Selection},
    summary::RecordingSummary,
    tf::{TfLink, TfPoses},
    wheels::{ControllerRecovery, ControllerWheels, VelocityIntegrator, WheelSource},
};
use crate::samples::{EncoderSample, PoseSample, Sample};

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
    /// The odometry frame (REP 105): a ground truth given in it, or a TF
    /// chain moved only by links from it, is the wheel odometry itself.
    pub odom_frame: String,
    /// The controller's wheels, for a `nav_msgs/Odometry` wheel source.
    pub controller: Option<ControllerWheels>,
}

impl Default for DecodeOptions {
    fn default() -> Self {
        Self {
            left_joint: None,
            right_joint: None,
            tf_parent_frame: "world".to_string(),
            tf_child_frame: "base_link".to_string(),
            odom_frame: ODOM_FRAME.to_string(),
            controller: None,
        }
    }
}

/// The odometry frame of REP 105.
pub const ODOM_FRAME: &str = "odom";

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
    /// `JointState` messages without one of the wheel joints, or without
    /// positions (or velocities) for every name, skipped.
    pub skipped_joint_states: u64,
    /// TF ground-truth lookups that could not be made (a link without a
    /// sample before the time, or samples too far apart).
    pub unresolved_transforms: u64,
    /// Bytes read.
    pub bytes_read: u64,
    /// Set when a file is damaged or unfinished: where reading stopped.
    pub cut: Option<Cut>,
    /// Chunks skipped because they were corrupt.
    pub corrupt_chunks: Vec<Cut>,
    /// The world frame the ground truth is given in.
    pub ground_truth_frame: Option<String>,
    /// What the wheel travel was read from.
    pub wheel_source: Option<WheelSource>,
    /// For a TF ground truth: the links of the chain used.
    pub tf_chain: Vec<TfLink>,
    /// For a recording in object storage, what its calibration fetched.
    pub fetched: Option<super::remote::Fetched>,
}

enum Issue {
    Undecodable(MessageError),
    SkippedJointState,
}

/// How a `JointState` stream gives the wheels, decided on its first usable
/// message.
#[derive(Debug, Clone, Copy, PartialEq)]
enum JointMode {
    Positions,
    Velocities(VelocityIntegrator),
}

/// Decodes messages of the selected channels, keeping what it needs across
/// messages (the wheel joints' names, the integration of velocities or of a
/// controller's poses, the TF tree).
#[derive(Debug)]
pub struct SampleDecoder {
    path: PathBuf,
    options: DecodeOptions,
    joints: Option<(String, String)>,
    joint_mode: Option<JointMode>,
    controller: Option<ControllerRecovery>,
    tf: TfPoses,
    /// The ground truth's frame was checked against the odometry frame.
    frame_checked: bool,
    /// The world frame the ground truth is given in, once seen.
    ground_truth_frame: Option<String>,
}

fn stamp_or(time: &ros2::Time, log_time_ns: i64) -> i64 {
    time.ns().unwrap_or(log_time_ns)
}

/// A wheel angle (rad, cumulative) in counts of [`JOINT_TICKS_PER_REV`].
fn angle_ticks(rad: f64) -> i64 {
    (rad / std::f64::consts::TAU * JOINT_TICKS_PER_REV).round() as i64
}

fn encoder_at(time_ns: i64, [left, right]: [f64; 2]) -> Sample {
    Sample::Encoder(EncoderSample {
        time_ns,
        left_ticks: angle_ticks(left),
        right_ticks: angle_ticks(right),
    })
}

impl SampleDecoder {
    /// A decoder for the recording at `path`.
    pub fn new(path: &Path, options: DecodeOptions) -> Self {
        let tf = TfPoses::new(&options.tf_parent_frame, &options.tf_child_frame);
        Self {
            path: path.to_path_buf(),
            options,
            joints: None,
            joint_mode: None,
            controller: None,
            tf,
            frame_checked: false,
            ground_truth_frame: None,
        }
    }

    /// What the wheel travel is read from, once known.
    pub fn wheel_source(&self, kind: ChannelKind) -> Option<WheelSource> {
        match kind {
            ChannelKind::WheelEncoders => Some(WheelSource::EncoderCounts),
            ChannelKind::ControllerOdometry => Some(WheelSource::ControllerOdometry),
            ChannelKind::JointState => self.joint_mode.map(|mode| match mode {
                JointMode::Positions => WheelSource::JointPositions,
                JointMode::Velocities(_) => WheelSource::JointVelocities,
            }),
            _ => None,
        }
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

    /// The wheels of one `JointState`: positions as they are, velocities
    /// integrated (trapezoidal rule between stamps).
    fn joint_state(
        &mut self,
        topic: &str,
        message: &JointState,
        log_time_ns: i64,
    ) -> Result<std::result::Result<Option<Sample>, Issue>> {
        let (left, right) = self.wheel_joints(topic, message)?;
        let at = |name: &str| message.name.iter().position(|n| n == name);
        let (Some(l), Some(r)) = (at(&left), at(&right)) else {
            return Ok(Err(Issue::SkippedJointState));
        };
        let n = message.name.len();
        let has_positions = message.position.len() == n;
        let has_velocities = message.velocity.len() == n;
        let mode = self
            .joint_mode
            .get_or_insert(if has_positions || !has_velocities {
                JointMode::Positions
            } else {
                JointMode::Velocities(VelocityIntegrator::default())
            });
        let time_ns = stamp_or(&message.header.stamp, log_time_ns);
        Ok(match mode {
            JointMode::Positions if has_positions => {
                let angles = [message.position[l], message.position[r]];
                if angles.iter().all(|a| a.is_finite()) {
                    Ok(Some(encoder_at(time_ns, angles)))
                } else {
                    Err(Issue::Undecodable(MessageError::JointPositions(
                        angles[0], angles[1],
                    )))
                }
            }
            JointMode::Velocities(integrator) if has_velocities => integrator
                .push(time_ns, [message.velocity[l], message.velocity[r]])
                .map(|angles| Some(encoder_at(time_ns, angles)))
                .map_err(Issue::Undecodable),
            _ => Err(Issue::SkippedJointState),
        })
    }

    /// The wheels from a wheel controller's odometry (see [`ControllerRecovery`]).
    fn controller_odometry(
        &mut self,
        message: &Odometry,
        log_time_ns: i64,
    ) -> std::result::Result<Option<Sample>, Issue> {
        let Some(wheels) = self.options.controller else {
            return Err(Issue::Undecodable(MessageError::Missing(
                "the controller's wheel radius and separation (wheelbase_m and wheel_diameter_m in --robot)",
            )));
        };
        let pose = ros2::planar(&message.pose.pose.position, &message.pose.pose.orientation)
            .map_err(|e| Issue::Undecodable(e.into()))?;
        let time_ns = stamp_or(&message.header.stamp, log_time_ns);
        self.controller
            .get_or_insert_with(|| ControllerRecovery::new(wheels))
            .push(time_ns, &pose)
            .map(|angles| Some(encoder_at(time_ns, angles)))
            .map_err(Issue::Undecodable)
    }

    /// Refuses a ground truth given in the odometry frame: it is the wheel
    /// odometry, and a calibration against it would measure nothing.
    fn check_frame(&mut self, topic: &str, frame: &str) -> Result<()> {
        if self.frame_checked {
            return Ok(());
        }
        self.frame_checked = true;
        self.ground_truth_frame = Some(frame.to_string());
        if frame == self.options.odom_frame {
            return Err(ReadError::OdometryAsGroundTruth {
                path: self.path.clone(),
                topic: topic.to_string(),
                reason: format!(
                    "its poses are in frame {frame:?}, the odometry frame (REP 105): they are the wheel odometry"
                ),
                odom_frame: self.options.odom_frame.clone(),
            });
        }
        Ok(())
    }

    fn decode(
        &mut self,
        channel: &SelectedChannel,
        is_static: bool,
        data: &[u8],
        log_time_ns: i64,
        out: &mut Vec<Sample>,
    ) -> Result<std::result::Result<(), Issue>> {
        let decompressed;
        let data = if channel.kind.is_ros2() {
            match ros2::message_bytes(data) {
                Ok(bytes) => {
                    decompressed = bytes;
                    &decompressed[..]
                }
                Err(e) => return Ok(Err(Issue::Undecodable(e))),
            }
        } else {
            data
        };
        let pose = |time_ns: i64, pose: &ros2::Pose| {
            ros2::planar(&pose.position, &pose.orientation)
                .map_err(MessageError::from)
                .map(|pose_in_world| Some(Sample::Pose(PoseSample::at(time_ns, pose_in_world))))
        };
        let one = match channel.kind {
            ChannelKind::WheelEncoders | ChannelKind::PoseInFrame => {
                let sample = protobuf::decode(channel.kind, data, log_time_ns);
                self.protobuf_sample(channel, data, sample)?
            }
            ChannelKind::PoseStamped
            | ChannelKind::PoseWithCovarianceStamped
            | ChannelKind::Odometry => match stamped_pose(channel.kind, data) {
                Ok((header, p)) => {
                    self.check_frame(&channel.topic, &header.frame_id)?;
                    pose(stamp_or(&header.stamp, log_time_ns), &p).map_err(Issue::Undecodable)
                }
                Err(e) => Err(Issue::Undecodable(e)),
            },
            ChannelKind::ControllerOdometry => match ros2::decode::<Odometry>(data) {
                Ok(m) => self.controller_odometry(&m, log_time_ns),
                Err(e) => Err(Issue::Undecodable(e)),
            },
            ChannelKind::JointState => match ros2::decode::<JointState>(data) {
                Ok(m) => self.joint_state(&channel.topic, &m, log_time_ns)?,
                Err(e) => Err(Issue::Undecodable(e)),
            },
            ChannelKind::TfMessage => match ros2::decode::<TfMessage>(data) {
                Err(e) => Err(Issue::Undecodable(e)),
                Ok(message) => {
                    self.transforms(&channel.topic, &message, is_static, log_time_ns, out)?;
                    Ok(None)
                }
            },
        };
        Ok(one.map(|sample| out.extend(sample)))
    }

    /// A protobuf message's sample, decoded (perhaps on another thread):
    /// the first pose's frame is checked against the odometry frame.
    fn protobuf_sample(
        &mut self,
        channel: &SelectedChannel,
        data: &[u8],
        sample: std::result::Result<Sample, MessageError>,
    ) -> Result<std::result::Result<Option<Sample>, Issue>> {
        if !self.frame_checked && matches!(sample, Ok(Sample::Pose(_))) {
            let frame = protobuf::frame_id(channel.kind, data).unwrap_or_default();
            self.check_frame(&channel.topic, &frame)?;
        }
        Ok(sample.map(Some).map_err(Issue::Undecodable))
    }

    /// [`Self::decode`] of a message that [`decode_alone`] may have decoded
    /// already.
    fn decode_predecoded(
        &mut self,
        channel: &SelectedChannel,
        is_static: bool,
        message: (&[u8], i64),
        decoded: Option<std::result::Result<Sample, MessageError>>,
        out: &mut Vec<Sample>,
    ) -> Result<std::result::Result<(), Issue>> {
        let (data, log_time_ns) = message;
        match decoded {
            Some(sample) => Ok(self
                .protobuf_sample(channel, data, sample)?
                .map(|sample| out.extend(sample))),
            None => self.decode(channel, is_static, data, log_time_ns, out),
        }
    }

    /// Adds a `TFMessage`'s transforms to the tree; the poses they complete
    /// go to `out`.
    fn transforms(
        &mut self,
        topic: &str,
        message: &TfMessage,
        is_static: bool,
        log_time_ns: i64,
        out: &mut Vec<Sample>,
    ) -> Result<()> {
        for t in &message.transforms {
            let Some(transform) = ros2::isometry(&t.transform) else {
                continue;
            };
            let (parent, child) = (&t.header.frame_id, &t.child_frame_id);
            if is_static {
                self.tf.add_static(parent, child, transform);
            } else {
                let time_ns = stamp_or(&t.header.stamp, log_time_ns);
                self.tf.add_moving(parent, child, time_ns, transform);
            }
        }
        if let Some(chain) = self.tf.chain().filter(|_| !self.frame_checked).cloned() {
            if chain.is_odometry(&self.options.odom_frame) {
                return Err(ReadError::OdometryAsGroundTruth {
                    path: self.path.clone(),
                    topic: topic.to_string(),
                    reason: format!(
                        "the chain from {} to {} moves only by odometry links ({}): it is the wheel odometry",
                        self.options.tf_parent_frame,
                        self.options.tf_child_frame,
                        chain
                            .moving()
                            .map(ToString::to_string)
                            .collect::<Vec<_>>()
                            .join(", ")
                    ),
                    odom_frame: self.options.odom_frame.clone(),
                });
            }
            if chain.moving().next().is_some() {
                self.frame_checked = true;
                self.ground_truth_frame = Some(self.options.tf_parent_frame.clone());
            }
        }
        out.extend(self.tf.drain(false).into_iter().map(Sample::Pose));
        Ok(())
    }

    /// The samples still held at the end of the stream (TF lookups that
    /// waited for a later sample).
    pub fn finish(&mut self) -> Vec<Sample> {
        self.tf.drain(true).into_iter().map(Sample::Pose).collect()
    }

    /// TF lookups that could not be made.
    pub fn unresolved_transforms(&self) -> u64 {
        self.tf.unresolved()
    }

    /// The TF chain used, and every link seen.
    pub fn tf_links(&self) -> (Vec<TfLink>, Vec<TfLink>) {
        (
            self.tf.chain().map(|c| c.links.clone()).unwrap_or_default(),
            self.tf.links(),
        )
    }
}

/// A message decoded without the messages before it, where its kind allows
/// (our protobuf messages): what the threads reading indexed chunks do.
fn decode_alone(
    kind: ChannelKind,
    data: &[u8],
    log_time_ns: i64,
) -> Option<std::result::Result<Sample, MessageError>> {
    matches!(kind, ChannelKind::WheelEncoders | ChannelKind::PoseInFrame)
        .then(|| protobuf::decode(kind, data, log_time_ns))
}

/// The header and pose of a ROS 2 pose message (`PoseStamped`,
/// `PoseWithCovarianceStamped`, `Odometry`'s `pose.pose`).
pub(super) fn stamped_pose(
    kind: ChannelKind,
    data: &[u8],
) -> std::result::Result<(ros2::Header, ros2::Pose), MessageError> {
    match kind.schema_kind() {
        ChannelKind::PoseStamped => ros2::decode::<PoseStamped>(data).map(|m| (m.header, m.pose)),
        ChannelKind::PoseWithCovarianceStamped => {
            ros2::decode::<PoseWithCovarianceStamped>(data).map(|m| (m.header, m.pose.pose))
        }
        ChannelKind::Odometry => ros2::decode::<Odometry>(data).map(|m| (m.header, m.pose.pose)),
        other => Err(MessageError::NotPose(other)),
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
    read_samples_until(recording, selection, options, |sample| {
        on_sample(sample);
        true
    })
}

/// [`read_samples`], until `on_sample` returns `false`: the rest of the
/// recording is not read (its stats count what was read).
pub fn read_samples_until(
    recording: &RecordingSummary,
    selection: &Selection,
    options: &DecodeOptions,
    mut on_sample: impl FnMut(Sample) -> bool,
) -> Result<SampleStats> {
    let mut decoder = SampleDecoder::new(&recording.path, options.clone());
    let mut stats = SampleStats::default();
    let wanted: Vec<(&SelectedChannel, bool)> = std::iter::once(&selection.encoders)
        .chain(&selection.ground_truth)
        .map(|c| (c, false))
        .chain(selection.static_transforms.iter().map(|c| (c, true)))
        .collect();
    let mut samples = Vec::new();
    let mut stopped = false;
    let mut count = |stats: &mut SampleStats, samples: &mut Vec<Sample>| -> bool {
        for sample in samples.drain(..) {
            match sample {
                Sample::Encoder(_) => stats.encoder_messages += 1,
                Sample::Pose(_) => stats.pose_messages += 1,
            }
            if !on_sample(sample) {
                return false;
            }
        }
        true
    };
    // One message of a selected channel, in file order, whichever way the
    // file is read.
    let mut on_message = |stats: &mut SampleStats,
                          (channel, is_static): (&SelectedChannel, bool),
                          message: (&[u8], i64),
                          decoded|
     -> Result<Flow> {
        let log_time_ns = message.1;
        match decoder.decode_predecoded(channel, is_static, message, decoded, &mut samples)? {
            Ok(()) => {}
            Err(Issue::SkippedJointState) => stats.skipped_joint_states += 1,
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
        Ok(if count(stats, &mut samples) {
            Flow::Continue
        } else {
            Flow::Stop
        })
    };
    for (index, file) in recording.files.iter().enumerate() {
        if stopped {
            break;
        }
        let is_wanted = |topic: &str, kind: Option<ChannelKind>| {
            wanted
                .iter()
                .position(|(s, _)| s.topic == topic && Some(s.kind.schema_kind()) == kind)
        };
        // With a chunk index, the chunks holding the wanted channels are
        // read apart and decoded on all cores.
        let plan = recording
            .indexes
            .get(index)
            .and_then(Option::as_ref)
            .and_then(|index| {
                chunks::plan(file, index, |c| {
                    let kind =
                        ChannelKind::of(&c.schema_name, &c.schema_encoding, &c.message_encoding);
                    is_wanted(&c.topic, kind)
                })
            });
        if let Some(plan) = plan {
            let decode_slot = |slot: usize, data: &[u8], log_time_ns| {
                decode_alone(wanted[slot].0.kind, data, log_time_ns)
            };
            let bytes_read = chunks::read_chunks(&plan, decode_slot, |chunk| {
                if let Some(reason) = chunk.corrupt {
                    stats.corrupt_chunks.push(Cut {
                        file: file.clone(),
                        offset: chunk.offset,
                        reason,
                    });
                }
                for message in chunk.messages {
                    let data = &chunk.arena[message.data];
                    let flow = on_message(
                        &mut stats,
                        wanted[message.slot],
                        (data, message.log_time_ns),
                        message.decoded,
                    )?;
                    if flow == Flow::Stop {
                        stopped = true;
                        return Ok(Flow::Stop);
                    }
                }
                Ok::<_, ReadError>(Flow::Continue)
            })?;
            stats.bytes_read += bytes_read;
            continue;
        }
        // Chunks whose index lists none of the wanted topics are not opened.
        let skip = |offset: u64| {
            recording.chunk_lacks(index, offset, |topic| {
                wanted.iter().any(|(s, _)| s.topic == topic)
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
                    if let Some(at) = is_wanted(&channel.topic, kind) {
                        channels.insert(channel.id, wanted[at]);
                    }
                }
                mcap::records::Record::Message { header, data } => {
                    let Some(&channel) = channels.get(&header.channel_id) else {
                        return Ok(Flow::Continue);
                    };
                    let log_time_ns = i64::try_from(header.log_time).unwrap_or(i64::MAX);
                    if on_message(&mut stats, channel, (&data, log_time_ns), None)? == Flow::Stop {
                        stopped = true;
                        return Ok(Flow::Stop);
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
    if !stopped {
        samples.extend(decoder.finish());
        count(&mut stats, &mut samples);
    }
    stats.ground_truth_frame = decoder.ground_truth_frame.clone();
    stats.unresolved_transforms = decoder.unresolved_transforms();
    stats.wheel_source = decoder.wheel_source(selection.encoders.kind);
    if let Some(truth) = selection
        .ground_truth
        .as_ref()
        .filter(|c| c.kind == ChannelKind::TfMessage)
    {
        let (chain, seen) = decoder.tf_links();
        if stats.pose_messages == 0 {
            return Err(ReadError::NoTransform {
                path: recording.path.clone(),
                topic: truth.topic.clone(),
                frames: format!(
                    "from {} to {}",
                    options.tf_parent_frame, options.tf_child_frame
                ),
                links: seen.iter().map(ToString::to_string).collect(),
                found_chain: !chain.is_empty(),
            });
        }
        stats.tf_chain = chain;
    }
    Ok(stats)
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
        self.decode_one(channel, data, log_time_ns).ok().flatten()
    }

    /// [`Self::sample`], with why a message gives none when it cannot be used.
    pub fn decode_one(
        &mut self,
        channel: &SelectedChannel,
        data: &[u8],
        log_time_ns: i64,
    ) -> std::result::Result<Option<Sample>, String> {
        let mut out = Vec::new();
        match self.decode(channel, false, data, log_time_ns, &mut out) {
            Ok(Ok(())) => Ok(out.into_iter().next()),
            Ok(Err(Issue::Undecodable(reason))) => Err(reason.to_string()),
            Ok(Err(Issue::SkippedJointState)) => {
                Err("the message lacks a wheel joint, or its positions or velocities".to_string())
            }
            Err(error) => Err(error.to_string()),
        }
    }
}
