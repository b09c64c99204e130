//! Which channels a run reads: the wheel encoders and the ground truth,
//! found by schema, or chosen by topic.
//!
//! In: a [`RecordingSummary`] and [`SelectOptions`]. Out: a [`Selection`],
//! or an error listing the candidates.

use std::collections::BTreeMap;

use super::{
    OWN_TOPIC_PREFIX, POSE_IN_FRAME_SCHEMA, ReadError, Result, Role, WHEEL_ENCODERS_SCHEMA,
    summary::{ChannelSummary, RecordingSummary},
};

/// The topic of static transforms, read beside a TF ground truth.
pub const TF_STATIC_TOPIC: &str = "/tf_static";

/// How a selected channel's messages are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChannelKind {
    /// `umbmark.WheelEncoders`, protobuf.
    WheelEncoders,
    /// `foxglove.PoseInFrame`, protobuf.
    PoseInFrame,
    /// `sensor_msgs/msg/JointState`, ROS 2 CDR.
    JointState,
    /// `geometry_msgs/msg/PoseStamped`, ROS 2 CDR.
    PoseStamped,
    /// `nav_msgs/msg/Odometry`, ROS 2 CDR (its `pose.pose`).
    Odometry,
    /// `tf2_msgs/msg/TFMessage`, ROS 2 CDR (a configured parent -> child).
    TfMessage,
}

impl ChannelKind {
    /// The kind of a channel with this schema and these encodings.
    pub fn of(schema_name: &str, schema_encoding: &str, message_encoding: &str) -> Option<Self> {
        match (schema_encoding, message_encoding) {
            ("protobuf", "protobuf") => match schema_name {
                WHEEL_ENCODERS_SCHEMA => Some(Self::WheelEncoders),
                POSE_IN_FRAME_SCHEMA => Some(Self::PoseInFrame),
                _ => None,
            },
            ("ros2msg" | "ros2idl", "cdr") => match schema_name {
                "sensor_msgs/msg/JointState" => Some(Self::JointState),
                "geometry_msgs/msg/PoseStamped" => Some(Self::PoseStamped),
                "nav_msgs/msg/Odometry" => Some(Self::Odometry),
                "tf2_msgs/msg/TFMessage" => Some(Self::TfMessage),
                _ => None,
            },
            _ => None,
        }
    }

    /// The role channels of this kind play.
    pub fn role(self) -> Role {
        match self {
            Self::WheelEncoders | Self::JointState => Role::WheelEncoder,
            _ => Role::GroundTruth,
        }
    }

    /// Whether messages of this kind are ROS 2 CDR.
    pub fn is_ros2(self) -> bool {
        !matches!(self, Self::WheelEncoders | Self::PoseInFrame)
    }

    fn expected(role: Role) -> &'static str {
        match role {
            Role::WheelEncoder => {
                "umbmark.WheelEncoders (protobuf) or sensor_msgs/msg/JointState (cdr)"
            }
            Role::GroundTruth => {
                "foxglove.PoseInFrame (protobuf), geometry_msgs/msg/PoseStamped, nav_msgs/msg/Odometry or tf2_msgs/msg/TFMessage (cdr)"
            }
        }
    }
}

/// A channel chosen for a role.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct SelectedChannel {
    /// Topic name.
    pub topic: String,
    /// How its messages decode.
    pub kind: ChannelKind,
}

/// The encoder and ground-truth channels a run reads.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Selection {
    /// The wheel-encoder channel.
    pub encoders: SelectedChannel,
    /// The ground-truth channel.
    pub ground_truth: SelectedChannel,
    /// Static transforms read with a TF ground truth (`/tf_static`), if any.
    pub static_transforms: Option<SelectedChannel>,
}

/// Which topics to use when a file holds several candidates.
#[derive(Debug, Clone, Default)]
pub struct SelectOptions {
    /// Topic of the wheel-encoder channel.
    pub encoders_topic: Option<String>,
    /// Topic of the ground-truth channel.
    pub ground_truth_topic: Option<String>,
}

/// Chooses the encoder and ground-truth channels of a recording.
pub fn select_channels(summary: &RecordingSummary, options: &SelectOptions) -> Result<Selection> {
    let encoders = select_role(
        summary,
        Role::WheelEncoder,
        options.encoders_topic.as_deref(),
    )?;
    let ground_truth = select_role(
        summary,
        Role::GroundTruth,
        options.ground_truth_topic.as_deref(),
    )?;
    let static_transforms = (ground_truth.kind == ChannelKind::TfMessage)
        .then(|| {
            summary
                .channels
                .iter()
                .find(|c| c.topic == TF_STATIC_TOPIC && c.kind() == Some(ChannelKind::TfMessage))
                .map(|c| SelectedChannel {
                    topic: c.topic.clone(),
                    kind: ChannelKind::TfMessage,
                })
        })
        .flatten();
    Ok(Selection {
        encoders,
        ground_truth,
        static_transforms,
    })
}

/// Chooses the channel for one role: by topic when one is given, else the one
/// topic whose schema fits (never umbmark's own output topics or
/// `/tf_static`, which only completes a TF ground truth).
pub fn select_role(
    summary: &RecordingSummary,
    role: Role,
    topic: Option<&str>,
) -> Result<SelectedChannel> {
    let all = || summary.channels.iter().map(ChannelSummary::label).collect();
    let fits = |c: &&ChannelSummary| c.kind().is_some_and(|k| k.role() == role);
    if let Some(topic) = topic {
        let on_topic: Vec<_> = summary
            .channels
            .iter()
            .filter(|c| c.topic == topic)
            .collect();
        let Some(first) = on_topic.first() else {
            return Err(ReadError::NoChannel {
                path: summary.path.clone(),
                role,
                topic: Some(topic.to_string()),
                expected: ChannelKind::expected(role),
                candidates: all(),
            });
        };
        let Some(channel) = on_topic.iter().find(|c| fits(c)) else {
            return Err(ReadError::UnsupportedSchema {
                path: summary.path.clone(),
                topic: topic.to_string(),
                schema: format!("{} / {}", first.schema_name, first.message_encoding),
                role,
                expected: ChannelKind::expected(role).to_string(),
            });
        };
        return Ok(SelectedChannel {
            topic: topic.to_string(),
            kind: channel.kind().expect("filtered on kind"),
        });
    }
    let automatic =
        |c: &&ChannelSummary| !c.topic.starts_with(OWN_TOPIC_PREFIX) && c.topic != TF_STATIC_TOPIC;
    let mut by_topic: BTreeMap<&str, &ChannelSummary> = BTreeMap::new();
    for channel in summary.channels.iter().filter(fits).filter(automatic) {
        by_topic.entry(&channel.topic).or_insert(channel);
    }
    match by_topic.len() {
        0 => Err(ReadError::NoChannel {
            path: summary.path.clone(),
            role,
            topic: None,
            expected: ChannelKind::expected(role),
            candidates: all(),
        }),
        1 => {
            let channel = by_topic.into_values().next().expect("one");
            Ok(SelectedChannel {
                topic: channel.topic.clone(),
                kind: channel.kind().expect("filtered on kind"),
            })
        }
        _ => Err(ReadError::AmbiguousChannel {
            path: summary.path.clone(),
            role,
            candidates: by_topic.values().map(|c| c.label()).collect(),
        }),
    }
}
