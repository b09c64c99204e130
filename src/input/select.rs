//! Which channels a run reads: the wheel source and the ground truth,
//! ranked from what the channels are and what their first messages show,
//! or chosen by topic. A ground truth that is the wheel odometry itself is
//! never chosen, and refused when asked for.
//!
//! In: a [`RecordingSummary`] and [`SelectOptions`]. Out: the
//! [`Candidates`] for each role, each ranked or passed over with the
//! reason, and the [`Selection`] made from them, or an error listing them.

use std::collections::BTreeSet;

use super::{
    POSE_IN_FRAME_SCHEMA, ReadError, Result, Role, WHEEL_ENCODERS_SCHEMA,
    decode::ODOM_FRAME,
    peek::peek,
    rank::{Candidate, describe, sort, truth_candidate, wheel_candidate},
    summary::{ChannelSummary, RecordingSummary},
};

/// The topic of static transforms, read beside a TF ground truth.
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// The child frame of a TF ground truth when none is configured.
pub const DEFAULT_TF_CHILD_FRAME: &str = "base_link";

/// How a selected channel's messages are decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum ChannelKind {
    /// `umbmark.WheelEncoders`, protobuf.
    WheelEncoders,
    /// `foxglove.PoseInFrame`, protobuf.
    PoseInFrame,
    /// `sensor_msgs/msg/JointState`, ROS 2 CDR (positions, or velocities).
    JointState,
    /// `geometry_msgs/msg/PoseStamped`, ROS 2 CDR.
    PoseStamped,
    /// `geometry_msgs/msg/PoseWithCovarianceStamped`, ROS 2 CDR.
    PoseWithCovarianceStamped,
    /// `nav_msgs/msg/Odometry` as a ground truth, ROS 2 CDR (its `pose.pose`).
    Odometry,
    /// `nav_msgs/msg/Odometry` of the wheel controller, as the wheel source.
    ControllerOdometry,
    /// `tf2_msgs/msg/TFMessage`, ROS 2 CDR (a chain from a parent to a child frame).
    TfMessage,
}

/// The wheel sources umbmark reads, with their encodings: what messages list.
const ACCEPTED_WHEELS: &str = "umbmark.WheelEncoders (protobuf), sensor_msgs/msg/JointState (cdr; positions or velocities), nav_msgs/msg/Odometry of the wheel controller (cdr, in the odometry frame)";
/// The ground truths umbmark reads, with their encodings.
const ACCEPTED_GROUND_TRUTH: &str = "foxglove.PoseInFrame (protobuf), geometry_msgs/msg/PoseStamped, geometry_msgs/msg/PoseWithCovarianceStamped, nav_msgs/msg/Odometry (cdr, not in the odometry frame), tf2_msgs/msg/TFMessage (cdr, on /tf with /tf_static)";

/// The schemas umbmark reads for `role`, for messages.
pub fn accepted(role: Role) -> &'static str {
    match role {
        Role::WheelEncoder => ACCEPTED_WHEELS,
        Role::GroundTruth => ACCEPTED_GROUND_TRUTH,
    }
}

impl ChannelKind {
    /// The kind of a channel with this schema and these encodings, as its
    /// schema says (`Odometry` for every `nav_msgs/msg/Odometry`).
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
                "geometry_msgs/msg/PoseWithCovarianceStamped" => {
                    Some(Self::PoseWithCovarianceStamped)
                }
                "nav_msgs/msg/Odometry" => Some(Self::Odometry),
                "tf2_msgs/msg/TFMessage" => Some(Self::TfMessage),
                _ => None,
            },
            _ => None,
        }
    }

    /// The kind as the schema gives it (a controller's odometry is an
    /// `Odometry` channel).
    pub fn schema_kind(self) -> Self {
        match self {
            Self::ControllerOdometry => Self::Odometry,
            other => other,
        }
    }

    /// How a channel of this schema kind is read in `role`, if it can be.
    pub fn for_role(self, role: Role) -> Option<Self> {
        match (self.schema_kind(), role) {
            (Self::WheelEncoders | Self::JointState, Role::WheelEncoder) => Some(self),
            (Self::Odometry, Role::WheelEncoder) => Some(Self::ControllerOdometry),
            (_, Role::WheelEncoder)
            | (Self::WheelEncoders | Self::JointState, Role::GroundTruth) => None,
            (other, Role::GroundTruth) => Some(other),
        }
    }

    /// The role channels of this kind play.
    pub fn role(self) -> Role {
        match self {
            Self::WheelEncoders | Self::JointState | Self::ControllerOdometry => Role::WheelEncoder,
            _ => Role::GroundTruth,
        }
    }

    /// Whether messages of this kind are ROS 2 CDR.
    pub fn is_ros2(self) -> bool {
        !matches!(self, Self::WheelEncoders | Self::PoseInFrame)
    }

    /// Whether messages of this kind carry a pose with a header frame.
    fn is_pose(self) -> bool {
        matches!(
            self,
            Self::PoseInFrame
                | Self::PoseStamped
                | Self::PoseWithCovarianceStamped
                | Self::Odometry
        )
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

/// The frames of a TF ground truth.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct TfFrames {
    /// The fixed frame.
    pub parent: String,
    /// The robot's frame.
    pub child: String,
}

/// The wheel and ground-truth channels a run reads.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Selection {
    /// The wheel source.
    pub encoders: SelectedChannel,
    /// The ground-truth channel; none when measured returns replace it
    /// ([`SelectOptions::without_ground_truth`]).
    pub ground_truth: Option<SelectedChannel>,
    /// Static transforms read with a TF ground truth (`/tf_static`), if any.
    pub static_transforms: Option<SelectedChannel>,
    /// The frames of a TF ground truth.
    pub tf_frames: Option<TfFrames>,
}

/// Which topics and frames to use.
#[derive(Debug, Clone, Default)]
pub struct SelectOptions {
    /// Topic of the wheel source.
    pub encoders_topic: Option<String>,
    /// Topic of the ground-truth channel.
    pub ground_truth_topic: Option<String>,
    /// Parent frame of a TF ground truth; by default the root of the tree
    /// above the child frame.
    pub tf_parent_frame: Option<String>,
    /// Child frame of a TF ground truth; by default `base_link`.
    pub tf_child_frame: Option<String>,
    /// The odometry frame; by default `odom` (REP 105).
    pub odom_frame: Option<String>,
    /// Whether the `JointState` wheel joints are named (in the robot file).
    pub joints_named: bool,
    /// Whether the run is measured without a ground-truth channel (its
    /// returns measured by hand): only the wheel source is chosen.
    pub without_ground_truth: bool,
}

impl SelectOptions {
    pub(super) fn odom_frame(&self) -> &str {
        self.odom_frame.as_deref().unwrap_or(ODOM_FRAME)
    }
}

/// The candidates of a recording for both roles, best first.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Candidates {
    /// For the wheel source.
    pub wheels: Vec<Candidate>,
    /// For the ground truth (ranked against the wheel source chosen).
    pub ground_truth: Vec<Candidate>,
    /// `/tf_static`, when the recording has it.
    #[serde(skip)]
    static_transforms: Option<SelectedChannel>,
    #[serde(skip)]
    path: std::path::PathBuf,
    #[serde(skip)]
    all: Vec<String>,
    #[serde(skip)]
    options: SelectOptions,
}

impl Candidates {
    /// Ranks the channels of `summary` for both roles, looking at their
    /// first messages.
    pub fn of(summary: &RecordingSummary, options: &SelectOptions) -> Result<Self> {
        let listed = |c: &&ChannelSummary| c.topic != TF_STATIC_TOPIC;
        let mut pose_topics = BTreeSet::new();
        let mut tf_topics = BTreeSet::new();
        // Channels without messages are not looked for: that would read the
        // whole recording.
        for c in summary
            .channels
            .iter()
            .filter(listed)
            .filter(|c| c.message_count > 0)
        {
            match c.kind() {
                Some(k) if k.is_pose() => {
                    pose_topics.insert(c.topic.clone());
                }
                Some(ChannelKind::JointState) => {
                    pose_topics.insert(c.topic.clone());
                }
                Some(ChannelKind::TfMessage) => {
                    tf_topics.insert(c.topic.clone());
                }
                _ => {}
            }
        }
        let static_channel = summary
            .channels
            .iter()
            .find(|c| c.topic == TF_STATIC_TOPIC && c.kind() == Some(ChannelKind::TfMessage));
        let statics: BTreeSet<String> = static_channel.iter().map(|c| c.topic.clone()).collect();
        let looked = peek(summary, &pose_topics, &tf_topics, &statics)?;
        let mut candidates = Self {
            wheels: Vec::new(),
            ground_truth: Vec::new(),
            static_transforms: static_channel.map(|c| SelectedChannel {
                topic: c.topic.clone(),
                kind: ChannelKind::TfMessage,
            }),
            path: summary.path.clone(),
            all: summary.channels.iter().map(ChannelSummary::label).collect(),
            options: options.clone(),
        };
        let channels: Vec<&ChannelSummary> = {
            let mut seen = BTreeSet::new();
            summary
                .channels
                .iter()
                .filter(listed)
                .filter(|c| seen.insert((c.topic.clone(), c.kind())))
                .collect()
        };
        candidates.wheels = channels
            .iter()
            .filter_map(|c| wheel_candidate(c, &looked, options))
            .collect();
        sort(&mut candidates.wheels);
        let wheel_topic = candidates.choose(Role::WheelEncoder).ok().map(|c| c.topic);
        candidates.ground_truth = channels
            .iter()
            .filter_map(|c| truth_candidate(c, &looked, options, wheel_topic.as_deref()))
            .collect();
        sort(&mut candidates.ground_truth);
        Ok(candidates)
    }

    fn of_role(&self, role: Role) -> &[Candidate] {
        match role {
            Role::WheelEncoder => &self.wheels,
            Role::GroundTruth => &self.ground_truth,
        }
    }

    /// The channel for `role`: the one on the requested topic, else the
    /// best-ranked one, if only one has that rank.
    pub fn choose(&self, role: Role) -> Result<SelectedChannel> {
        let topic = match role {
            Role::WheelEncoder => self.options.encoders_topic.as_deref(),
            Role::GroundTruth => self.options.ground_truth_topic.as_deref(),
        };
        let candidates = self.of_role(role);
        if let Some(topic) = topic {
            return self.requested(role, topic);
        }
        let ranked: Vec<&Candidate> = candidates.iter().filter(|c| c.rank.is_some()).collect();
        let Some(best) = ranked.first() else {
            return Err(ReadError::NoChannel {
                path: self.path.clone(),
                role,
                topic: None,
                expected: accepted(role),
                passed_over: candidates.iter().map(describe).collect(),
                candidates: self.all.clone(),
            });
        };
        let tied: Vec<&&Candidate> = ranked.iter().filter(|c| c.rank == best.rank).collect();
        if tied.len() > 1 {
            return Err(ReadError::AmbiguousChannel {
                path: self.path.clone(),
                role,
                candidates: tied
                    .iter()
                    .map(|c| format!("{} [{}]", c.label, c.what))
                    .collect(),
            });
        }
        Ok(SelectedChannel {
            topic: best.topic.clone(),
            kind: best.kind.expect("ranked candidates can be read"),
        })
    }

    /// The channel on `topic` for `role`, refused when it cannot serve.
    fn requested(&self, role: Role, topic: &str) -> Result<SelectedChannel> {
        let candidates = self.of_role(role);
        let matching: Vec<&Candidate> = candidates.iter().filter(|c| c.topic == topic).collect();
        if let Some(c) = matching.iter().find(|c| c.is_odometry) {
            return Err(ReadError::OdometryAsGroundTruth {
                path: self.path.clone(),
                topic: topic.to_string(),
                reason: c.passed_over.clone().unwrap_or_default(),
                odom_frame: self.options.odom_frame().to_string(),
            });
        }
        if let Some(c) = matching.iter().find(|c| c.kind.is_some()) {
            return Ok(SelectedChannel {
                topic: topic.to_string(),
                kind: c.kind.expect("checked"),
            });
        }
        if let Some(c) = matching.first() {
            return Err(ReadError::UnsupportedSchema {
                path: self.path.clone(),
                topic: topic.to_string(),
                schema: c.label.clone(),
                role,
                expected: format!(
                    "{}; {}",
                    accepted(role),
                    c.passed_over.clone().unwrap_or_default()
                ),
            });
        }
        // On the topic, but of a schema that cannot serve the role at all.
        let prefix = format!("{topic} (");
        if let Some(label) = self.all.iter().find(|l| l.starts_with(&prefix)) {
            return Err(ReadError::UnsupportedSchema {
                path: self.path.clone(),
                topic: topic.to_string(),
                schema: label.clone(),
                role,
                expected: accepted(role).to_string(),
            });
        }
        Err(ReadError::NoChannel {
            path: self.path.clone(),
            role,
            topic: Some(topic.to_string()),
            expected: accepted(role),
            passed_over: Vec::new(),
            candidates: self.all.clone(),
        })
    }

    /// The selection: the wheel source and the ground truth.
    pub fn selection(&self) -> Result<Selection> {
        let encoders = self.choose(Role::WheelEncoder)?;
        if self.options.without_ground_truth {
            return Ok(Selection {
                encoders,
                ground_truth: None,
                static_transforms: None,
                tf_frames: None,
            });
        }
        let ground_truth = self.choose(Role::GroundTruth)?;
        let is_tf = ground_truth.kind == ChannelKind::TfMessage;
        let tf_frames = is_tf.then(|| {
            self.ground_truth
                .iter()
                .find(|c| c.topic == ground_truth.topic)
                .and_then(|c| c.tf_frames.clone())
                .unwrap_or_else(|| self.configured_frames(None))
        });
        let ground_truth = Some(ground_truth);
        Ok(Selection {
            encoders,
            ground_truth,
            static_transforms: self.static_transforms.clone().filter(|_| is_tf),
            tf_frames,
        })
    }

    /// The TF frames as configured, with `root` for an unset parent.
    fn configured_frames(&self, root: Option<String>) -> TfFrames {
        configured_frames(&self.options, root)
    }
}

pub(super) fn configured_frames(options: &SelectOptions, root: Option<String>) -> TfFrames {
    TfFrames {
        parent: options
            .tf_parent_frame
            .clone()
            .or(root)
            .unwrap_or_else(|| "world".to_string()),
        child: options
            .tf_child_frame
            .clone()
            .unwrap_or_else(|| DEFAULT_TF_CHILD_FRAME.to_string()),
    }
}

/// Chooses the wheel source and the ground truth of a recording.
pub fn select_channels(summary: &RecordingSummary, options: &SelectOptions) -> Result<Selection> {
    Candidates::of(summary, options)?.selection()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn channel(topic: &str, schema: &str, schema_encoding: &str, encoding: &str) -> ChannelSummary {
        ChannelSummary {
            id: 1,
            topic: topic.to_string(),
            schema_name: schema.to_string(),
            schema_encoding: schema_encoding.to_string(),
            message_encoding: encoding.to_string(),
            message_count: 10,
            first_log_time_ns: None,
            last_log_time_ns: None,
        }
    }

    #[test]
    fn channels_of_encodings_umbmark_does_not_read_are_passed_over_with_why() {
        let mut summary =
            RecordingSummary::empty(std::path::Path::new("run.mcap"), Vec::new(), None);
        summary.channels = vec![
            channel("/joint_states", "sensor_msgs/JointState", "ros1msg", "ros1"),
            channel("/odom", "nav_msgs/Odometry", "ros1msg", "ros1"),
            channel("/pose", "foxglove.PoseInFrame", "jsonschema", "json"),
            channel("/camera", "sensor_msgs/Image", "ros1msg", "ros1"),
        ];
        let candidates = Candidates::of(&summary, &SelectOptions::default()).unwrap();
        let truth: Vec<&str> = candidates
            .ground_truth
            .iter()
            .map(|c| c.topic.as_str())
            .collect();
        assert_eq!(truth, ["/odom", "/pose"], "an image is no candidate");
        let odom = &candidates.ground_truth[0];
        let reason = odom.passed_over.as_deref().unwrap();
        assert!(
            reason.contains("encoded \"ros1\"") && reason.contains("rosbags-convert"),
            "{reason}"
        );
        assert!(candidates.wheels.iter().all(|c| c.rank.is_none()));
        let error = candidates
            .choose(Role::GroundTruth)
            .unwrap_err()
            .to_string();
        assert!(
            error.contains("passed over: /odom (nav_msgs/Odometry, ros1): umbmark does not read"),
            "{error}"
        );
        assert!(
            error.contains("/pose (foxglove.PoseInFrame, json)"),
            "{error}"
        );
    }
}
