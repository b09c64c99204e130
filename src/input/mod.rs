//! Stage `input`: recordings in, typed samples out, the encoder stream
//! cleaned ([`clean`]).
//!
//! In: the path of a recording: an MCAP file, or a rosbag2 folder
//! (`metadata.yaml` and MCAP files, read in order as one recording). Out: a
//! [`RecordingSummary`] (channels, metadata, attachments; what `umbmark info`
//! prints), the [`Selection`] of the encoder and ground-truth channels, and a
//! stream of [`Sample`](crate::samples::Sample)s from them. This is the only stage that knows MCAP
//! records and message encodings (protobuf, ROS 2 CDR) on the input side; it
//! streams, never loading a whole file.

mod chunks;
pub mod clean;
mod decode;
mod file;
mod peek;
mod protobuf;
mod rank;
pub mod remote;
pub mod returns;
pub mod ros2;
mod scan;
mod select;
mod summary;
pub mod tf;
mod wheels;

use std::{fmt, path::PathBuf};

pub use decode::{
    DecodeOptions, JOINT_TICKS_PER_REV, ODOM_FRAME, SampleDecoder, SampleStats, read_samples,
    read_samples_until,
};
pub use file::{read_small, read_text};
pub use rank::{Candidate, Origin};
pub use scan::Cut;
pub use select::{
    Candidates, ChannelKind, DEFAULT_TF_CHILD_FRAME, SelectOptions, SelectedChannel, Selection,
    TfFrames, accepted, select_channels,
};
pub use summary::{
    AttachmentSummary, ChannelSummary, Damage, ROSBAG2_METADATA, RecordingSummary, find_recordings,
    for_each_record, quick_summary, recording_files, recording_stem, summarize,
};
pub use wheels::{ControllerWheels, WheelSource};

/// Schema name of the wheel-encoder messages of umbmark's input contract.
pub const WHEEL_ENCODERS_SCHEMA: &str = "umbmark.WheelEncoders";
/// Schema name of the ground-truth messages of umbmark's input contract.
pub const POSE_IN_FRAME_SCHEMA: &str = "foxglove.PoseInFrame";

/// Topics umbmark writes start with this; they are never chosen as inputs
/// unless asked for by name.
pub const OWN_TOPIC_PREFIX: &str = "/umbmark/";

/// Why one message cannot be used (the message is skipped and counted).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum MessageError {
    /// The protobuf bytes do not decode.
    #[error("{0}")]
    Protobuf(String),
    /// A field the message needs is absent.
    #[error("{0}")]
    Missing(&'static str),
    /// A timestamp outside the nanoseconds an i64 holds.
    #[error("timestamp {seconds} s {nanos} ns is out of range")]
    Timestamp {
        /// Its seconds.
        seconds: i64,
        /// Its nanoseconds.
        nanos: i64,
    },
    /// A channel kind without a protobuf schema.
    #[error("{0:?} messages are not protobuf")]
    NotProtobuf(ChannelKind),
    /// A channel kind that carries no pose.
    #[error("{0:?} messages carry no pose")]
    NotPose(ChannelKind),
    /// Shorter than the CDR encapsulation header.
    #[error("the message is shorter than the CDR encapsulation header")]
    CdrHeader,
    /// Parameter-list CDR.
    #[error("parameter-list CDR (PL_CDR) is not a ROS 2 message encoding")]
    ParameterList,
    /// Extended CDR, version 2.
    #[error(
        "the message uses XCDR2 (representation id {0:#04x}), which umbmark cannot decode; record with plain CDR (XCDR1)"
    )]
    Xcdr2(u8),
    /// Another CDR representation.
    #[error("unknown CDR representation id {0:02x?}")]
    Representation([u8; 2]),
    /// The CDR bytes do not decode as the message type.
    #[error("CDR decoding failed: {0}")]
    Cdr(String),
    /// The pose cannot be used.
    #[error(transparent)]
    Pose(#[from] crate::math::PoseError),
    /// Non-finite wheel joint positions, rad.
    #[error("non-finite joint positions {0}, {1}")]
    JointPositions(f64, f64),
    /// Non-finite wheel joint velocities, rad/s.
    #[error("non-finite joint velocities {0}, {1}")]
    JointVelocities(f64, f64),
    /// A message to integrate whose stamp does not follow the previous one's.
    #[error(
        "stamp {stamp_ns} ns is not after the previous message's ({previous_ns} ns); integrating needs them in order"
    )]
    NotAfterPrevious { stamp_ns: i64, previous_ns: i64 },
    /// A per-message zstd frame that does not decompress.
    #[error("the message's zstd compression does not decompress: {0}")]
    Zstd(String),
}

/// What can go wrong while reading a recording.
#[derive(Debug, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum ReadError {
    /// The file could not be opened or read.
    #[error("cannot read {path}: {source}")]
    Io {
        path: PathBuf,
        source: std::io::Error,
    },
    /// The file is not an MCAP file at all.
    #[error("{path} is not an MCAP file: {reason}")]
    NotMcap { path: PathBuf, reason: String },
    /// The file's first records could not be read.
    #[error("{path}: unreadable MCAP at byte {offset}: {reason}")]
    Mcap {
        path: PathBuf,
        /// Bytes read before the problem.
        offset: u64,
        /// What was wrong.
        reason: String,
    },
    /// No channel (or no channel on the requested topic) can serve the role.
    #[error("{path}: no {role} channel{}; umbmark reads {expected}{}; channels in the file: {}", topic_note(.topic), passed_over_note(.passed_over), list(.candidates))]
    NoChannel {
        path: PathBuf,
        /// `wheel-encoder` or `ground-truth`.
        role: Role,
        /// The topic asked for, if any.
        topic: Option<String>,
        /// The schemas umbmark reads for the role.
        expected: &'static str,
        /// The channels of a fitting schema passed over, each with why.
        passed_over: Vec<String>,
        /// Every channel of the file, as `topic (schema, message encoding)`.
        candidates: Vec<String>,
    },
    /// Several channels could serve the role and none was chosen.
    #[error("{path}: {} channels could be the {role} channel, choose one with {}: {}", .candidates.len(), .role.flag(), list(.candidates))]
    AmbiguousChannel {
        path: PathBuf,
        /// `wheel-encoder` or `ground-truth`.
        role: Role,
        /// The matching channels, as `topic (schema)`.
        candidates: Vec<String>,
    },
    /// Reading was interrupted (Ctrl-C).
    #[error("interrupted")]
    Interrupted,
    /// A folder given as input holds no recording.
    #[error(
        "{path}: no recordings in this folder (looked for *.mcap files and rosbag2 folders with metadata.yaml)"
    )]
    NoRecordings { path: PathBuf },
    /// A rosbag2 folder's metadata.yaml is unusable.
    #[error("{path}: {reason}")]
    Bag {
        /// The metadata.yaml.
        path: PathBuf,
        reason: String,
    },
    /// The wheel joints of a JointState channel cannot be chosen.
    #[error("{path}: {reason}; joints in {topic}: {}; name them with left_joint and right_joint in the --robot file", list(.names))]
    Joints {
        path: PathBuf,
        /// The JointState topic.
        topic: String,
        /// The joint names of its first message.
        names: Vec<String>,
        reason: String,
    },
    /// The ground truth chosen is the wheel odometry itself.
    #[error(
        "{path}: {topic} cannot be the ground truth: {reason}; a calibration against it would compare the odometry with itself and measure nothing. Give a ground truth from outside the wheels (motion capture, a localiser, a simulator's truth) with --ground-truth TOPIC, or name the odometry frame with odom_frame in the --robot file if it is not {odom_frame:?}"
    )]
    OdometryAsGroundTruth {
        path: PathBuf,
        topic: String,
        reason: String,
        odom_frame: String,
    },
    /// A TF ground truth gave no pose at all.
    #[error("{path}: no ground-truth pose from {topic}: {}; links seen on /tf and /tf_static: {}; set ground_truth_parent_frame and ground_truth_child_frame in the --robot file", if *.found_chain { format!("the chain {frames} was found but none of its lookups could be made") } else { format!("no chain of transforms {frames}") }, list(.links))]
    NoTransform {
        path: PathBuf,
        topic: String,
        /// `from PARENT to CHILD`.
        frames: String,
        /// Every link seen, as `parent -> child`.
        links: Vec<String>,
        /// Whether the chain existed (its lookups all failed).
        found_chain: bool,
    },
    /// The requested topic exists but its schema is not one umbmark reads for the role.
    #[error("{path}: {schema} cannot be read as the {role} channel; umbmark reads {expected}")]
    UnsupportedSchema {
        path: PathBuf,
        topic: String,
        /// The channel, as `topic (schema, message encoding)`.
        schema: String,
        /// `wheel-encoder` or `ground-truth`.
        role: Role,
        /// The schemas umbmark reads for the role.
        expected: String,
    },
}

fn topic_note(topic: &Option<String>) -> String {
    topic
        .as_ref()
        .map(|t| format!(" on topic {t}"))
        .unwrap_or_default()
}

fn passed_over_note(passed_over: &[String]) -> String {
    if passed_over.is_empty() {
        String::new()
    } else {
        format!("; passed over: {}", passed_over.join("; "))
    }
}

fn list(items: &[String]) -> String {
    if items.is_empty() {
        "none".to_string()
    } else {
        items.join(", ")
    }
}

/// `pub type Result` of the read stage.
pub type Result<T> = std::result::Result<T, ReadError>;

/// The part a channel plays for umbmark.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Role {
    /// Wheel-encoder readings.
    WheelEncoder,
    /// Ground-truth poses.
    GroundTruth,
}

impl Role {
    /// The flag that chooses the channel of this role.
    pub fn flag(self) -> &'static str {
        match self {
            Role::WheelEncoder => "--encoders TOPIC",
            Role::GroundTruth => "--ground-truth TOPIC",
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Role::WheelEncoder => "wheel-encoder",
            Role::GroundTruth => "ground-truth",
        })
    }
}
