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
    OWN_TOPIC_PREFIX, POSE_IN_FRAME_SCHEMA, ReadError, Result, Role, WHEEL_ENCODERS_SCHEMA,
    decode::ODOM_FRAME,
    peek::{Peek, TF_PEEK_NS, peek},
    summary::{ChannelSummary, RecordingSummary},
};

/// The topic of static transforms, read beside a TF ground truth.
pub const TF_STATIC_TOPIC: &str = "/tf_static";
/// Topics of the odometry umbmark writes start with this.
const OWN_ODOMETRY_PREFIX: &str = "/umbmark/odom";
/// Why umbmark's own channels are not chosen unless named.
const OWN_OUTPUT: &str = "written by umbmark: read only when named";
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
            (Self::WheelEncoders | Self::JointState, Role::GroundTruth) => None,
            (_, Role::WheelEncoder) => None,
            (Self::Odometry, Role::GroundTruth) => Some(Self::Odometry),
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
    /// The ground-truth channel.
    pub ground_truth: SelectedChannel,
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
}

impl SelectOptions {
    fn odom_frame(&self) -> &str {
        self.odom_frame.as_deref().unwrap_or(ODOM_FRAME)
    }
}

/// Where a ground truth comes from, as its names tell; the rank of each.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, serde::Serialize)]
#[serde(rename_all = "kebab-case")]
pub enum Origin {
    /// A motion-capture system.
    MotionCapture,
    /// A simulator's ground truth.
    SimulatorTruth,
    /// Not told by its names.
    Unknown,
    /// A localiser (AMCL, SLAM, a localiser's `map -> odom`): it has errors
    /// of its own, and some fuse the odometry.
    Localisation,
}

impl Origin {
    fn rank(self) -> u8 {
        match self {
            Self::MotionCapture | Self::SimulatorTruth => 0,
            Self::Unknown => 1,
            Self::Localisation => 2,
        }
    }

    /// Tells the origin from the names of a channel: its topic and frames.
    fn of<'a>(names: impl IntoIterator<Item = &'a str>) -> Self {
        const MOCAP: &[&str] = &[
            "mocap",
            "motion_capture",
            "vicon",
            "optitrack",
            "qualisys",
            "vrpn",
            "natnet",
        ];
        const SIMULATOR: &[&str] = &["ground_truth", "groundtruth", "gazebo", "p3d", "truth"];
        const LOCALISER: &[&str] = &[
            "amcl",
            "localization",
            "localisation",
            "slam",
            "cartographer",
        ];
        let names: Vec<String> = names.into_iter().map(str::to_lowercase).collect();
        let any = |words: &[&str]| names.iter().any(|n| words.iter().any(|w| n.contains(w)));
        if any(MOCAP) {
            Self::MotionCapture
        } else if any(SIMULATOR) {
            Self::SimulatorTruth
        } else if any(LOCALISER) {
            Self::Localisation
        } else {
            Self::Unknown
        }
    }
}

impl std::fmt::Display for Origin {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::MotionCapture => "motion capture",
            Self::SimulatorTruth => "simulator ground truth",
            Self::Unknown => "origin not told by its names",
            Self::Localisation => "localisation",
        })
    }
}

/// One channel considered for a role.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Candidate {
    /// Topic name.
    pub topic: String,
    /// `topic (schema, message encoding)`.
    pub label: String,
    /// How it would be read, when it can be.
    pub kind: Option<ChannelKind>,
    /// What it is: the wheel source it gives, or the ground truth's origin.
    pub what: String,
    /// Lower is preferred; `None` when passed over.
    pub rank: Option<u8>,
    /// Why it is passed over.
    pub passed_over: Option<String>,
    /// Passed over because it is the wheel odometry: never a ground truth.
    #[serde(skip)]
    is_odometry: bool,
    /// The frames of a TF ground truth.
    pub tf_frames: Option<TfFrames>,
}

/// The candidates of a recording for both roles, best first.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Candidates {
    /// For the wheel source.
    pub wheels: Vec<Candidate>,
    /// For the ground truth (ranked against the wheel source chosen).
    pub ground_truth: Vec<Candidate>,
    /// The wheel source chosen, or why none could be.
    #[serde(skip)]
    wheel_choice: std::result::Result<SelectedChannel, String>,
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

/// Schema names umbmark reads in another encoding (ROS 1, JSON): listed
/// with the reason they are passed over.
fn known_elsewhere(channel: &ChannelSummary, role: Role) -> bool {
    let base = channel
        .schema_name
        .rsplit(['/', '.'])
        .next()
        .unwrap_or_default();
    let names: &[&str] = match role {
        Role::WheelEncoder => &["JointState", "WheelEncoders", "Odometry"],
        Role::GroundTruth => &[
            "PoseStamped",
            "PoseWithCovarianceStamped",
            "Odometry",
            "TFMessage",
            "PoseInFrame",
        ],
    };
    channel.kind().is_none() && names.contains(&base)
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
            wheel_choice: Err(String::new()),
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
        candidates.wheel_choice = candidates.choose_wheels();
        let wheel_topic = candidates
            .wheel_choice
            .as_ref()
            .ok()
            .map(|c| c.topic.clone());
        candidates.ground_truth = channels
            .iter()
            .filter_map(|c| truth_candidate(c, &looked, options, wheel_topic.as_deref()))
            .collect();
        sort(&mut candidates.ground_truth);
        Ok(candidates)
    }

    fn choose_wheels(&self) -> std::result::Result<SelectedChannel, String> {
        match self.choose(Role::WheelEncoder) {
            Ok(channel) => Ok(channel),
            Err(e) => Err(e.to_string()),
        }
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
        let ground_truth = self.choose(Role::GroundTruth)?;
        let is_tf = ground_truth.kind == ChannelKind::TfMessage;
        let tf_frames = is_tf.then(|| {
            self.ground_truth
                .iter()
                .find(|c| c.topic == ground_truth.topic)
                .and_then(|c| c.tf_frames.clone())
                .unwrap_or_else(|| self.configured_frames(None))
        });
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

fn configured_frames(options: &SelectOptions, root: Option<String>) -> TfFrames {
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

/// `label [what]: passed over because …`, for messages.
fn describe(c: &Candidate) -> String {
    match &c.passed_over {
        Some(reason) => format!("{}: {reason}", c.label),
        None => format!("{} [{}]", c.label, c.what),
    }
}

fn sort(candidates: &mut [Candidate]) {
    candidates.sort_by(|a, b| {
        (a.rank.is_none(), a.rank, &a.topic).cmp(&(b.rank.is_none(), b.rank, &b.topic))
    });
}

fn candidate(channel: &ChannelSummary, kind: Option<ChannelKind>, what: &str) -> Candidate {
    Candidate {
        topic: channel.topic.clone(),
        label: channel.label(),
        kind,
        what: what.to_string(),
        rank: None,
        passed_over: None,
        is_odometry: false,
        tf_frames: None,
    }
}

fn other_encoding(channel: &ChannelSummary, role: Role) -> Candidate {
    let mut c = candidate(channel, None, "");
    c.passed_over = Some(format!(
        "umbmark does not read {} messages encoded {:?} (schema encoding {:?}); it reads {}{}",
        channel.schema_name,
        channel.message_encoding,
        channel.schema_encoding,
        accepted(role),
        if channel.message_encoding == "ros1" {
            " (convert a ROS 1 bag to ROS 2 with `rosbags-convert`)"
        } else {
            ""
        }
    ));
    c
}

fn wheel_candidate(
    channel: &ChannelSummary,
    looked: &Peek,
    options: &SelectOptions,
) -> Option<Candidate> {
    let Some(kind) = channel.kind().and_then(|k| k.for_role(Role::WheelEncoder)) else {
        return known_elsewhere(channel, Role::WheelEncoder)
            .then(|| other_encoding(channel, Role::WheelEncoder));
    };
    if channel.topic.starts_with(OWN_TOPIC_PREFIX) {
        let mut c = candidate(channel, Some(kind), "umbmark's own output");
        c.passed_over = Some(OWN_OUTPUT.to_string());
        return Some(c);
    }
    let (what, rank) = match kind {
        ChannelKind::WheelEncoders => ("encoder counts", 0),
        ChannelKind::JointState => ("joint states", 1),
        _ => ("the wheel controller's odometry", 2),
    };
    let mut c = candidate(channel, Some(kind), what);
    c.passed_over = if channel.message_count == 0 {
        Some("no messages".to_string())
    } else if kind == ChannelKind::ControllerOdometry {
        match looked.frames.get(&channel.topic) {
            Some(_) if is_filter(&channel.topic) => Some(
                "an odometry filter's output (it fuses other sensors with the wheels), not the wheel controller's"
                    .to_string(),
            ),
            Some(frame) if frame == options.odom_frame() => None,
            Some(frame) => Some(format!(
                "its poses are in frame {frame:?}, not the odometry frame {:?}: not the wheels' odometry",
                options.odom_frame()
            )),
            None => Some("no message of it decodes".to_string()),
        }
    } else if kind == ChannelKind::JointState && !options.joints_named {
        match looked.joints_of(&channel.topic) {
            Some(names) => wheel_joints_problem(names),
            None => Some("no message of it decodes".to_string()),
        }
    } else {
        None
    };
    c.rank = c.passed_over.is_none().then_some(rank);
    Some(c)
}

/// Whether a topic's name says it is a state estimator's output
/// (`robot_localization`'s `/odometry/filtered`, an EKF), not a controller's.
fn is_filter(topic: &str) -> bool {
    const FILTERS: &[&str] = &[
        "filtered",
        "ekf",
        "ukf",
        "fused",
        "robot_localization",
        "combined",
    ];
    let topic = topic.to_lowercase();
    FILTERS.iter().any(|f| topic.contains(f))
}

/// Why a `JointState` with these joints cannot give the wheels unnamed:
/// exactly one name must contain "left" and one "right".
fn wheel_joints_problem(names: &[String]) -> Option<String> {
    let count = |side: &str| {
        names
            .iter()
            .filter(|n| n.to_lowercase().contains(side))
            .count()
    };
    match (count("left"), count("right")) {
        (1, 1) => None,
        (l, r) => Some(format!(
            "{} joint names contain \"left\" and {} \"right\" (joints: {}); name the wheel joints with left_joint and right_joint in the --robot file",
            l,
            r,
            names.join(", ")
        )),
    }
}

fn truth_candidate(
    channel: &ChannelSummary,
    looked: &Peek,
    options: &SelectOptions,
    wheel_topic: Option<&str>,
) -> Option<Candidate> {
    let Some(kind) = channel.kind().and_then(|k| k.for_role(Role::GroundTruth)) else {
        return known_elsewhere(channel, Role::GroundTruth)
            .then(|| other_encoding(channel, Role::GroundTruth));
    };
    let mut c = candidate(channel, Some(kind), "");
    let odom = options.odom_frame();
    let odometry = |c: &mut Candidate, reason: String| {
        c.is_odometry = true;
        c.passed_over = Some(reason);
    };
    if wheel_topic == Some(channel.topic.as_str()) {
        odometry(&mut c, "it is the wheel source".to_string());
        return Some(c);
    }
    if channel.topic.starts_with(OWN_ODOMETRY_PREFIX) {
        odometry(
            &mut c,
            "it is umbmark's dead-reckoned odometry of the wheels".to_string(),
        );
        return Some(c);
    }
    if channel.topic.starts_with(OWN_TOPIC_PREFIX) {
        c.passed_over = Some(OWN_OUTPUT.to_string());
        return Some(c);
    }
    if channel.message_count == 0 {
        c.passed_over = Some("no messages".to_string());
        return Some(c);
    }
    let form_rank;
    let origin = if kind == ChannelKind::TfMessage {
        form_rank = 1;
        let child = options
            .tf_child_frame
            .clone()
            .unwrap_or_else(|| DEFAULT_TF_CHILD_FRAME.to_string());
        let frames = configured_frames(options, looked.tf.fixed_frame_for(&child));
        let chain = looked.tf.chain(&frames.parent, &frames.child);
        c.tf_frames = Some(frames.clone());
        let Some(chain) = chain else {
            let links = looked.tf.links();
            c.passed_over = Some(format!(
                "no chain of transforms from {} to {} in its first {} s (links: {})",
                frames.parent,
                frames.child,
                TF_PEEK_NS / 1_000_000_000,
                if links.is_empty() {
                    "none".to_string()
                } else {
                    links
                        .iter()
                        .map(ToString::to_string)
                        .collect::<Vec<_>>()
                        .join(", ")
                }
            ));
            return Some(c);
        };
        let moving: Vec<String> = chain.moving().map(ToString::to_string).collect();
        if chain.is_odometry(odom) {
            odometry(
                &mut c,
                format!(
                    "the chain from {} to {} moves only by odometry links ({}): it is the wheel odometry",
                    frames.parent,
                    frames.child,
                    moving.join(", ")
                ),
            );
            return Some(c);
        }
        if moving.is_empty() {
            c.passed_over = Some(format!(
                "the chain from {} to {} has no moving link",
                frames.parent, frames.child
            ));
            return Some(c);
        }
        let localiser = chain.moving().any(|l| l.child == odom);
        let mut names: Vec<&str> = vec![channel.topic.as_str()];
        names.extend(
            chain
                .links
                .iter()
                .flat_map(|l| [l.parent.as_str(), l.child.as_str()]),
        );
        let origin = if localiser {
            Origin::Localisation
        } else {
            Origin::of(names)
        };
        c.what = format!("{origin}; chain {}", moving.join(", "));
        origin
    } else {
        form_rank = 0;
        let Some(frame) = looked.frames.get(&channel.topic) else {
            c.passed_over = Some("no message of it decodes".to_string());
            return Some(c);
        };
        if frame == odom {
            odometry(
                &mut c,
                format!(
                    "its poses are in frame {frame:?}, the odometry frame (REP 105): they are the wheel odometry"
                ),
            );
            return Some(c);
        }
        let origin = if is_filter(&channel.topic) {
            Origin::Localisation // a state estimator's output fuses the odometry
        } else {
            Origin::of([channel.topic.as_str(), frame.as_str()])
        };
        c.what = format!("{origin}; frame {frame}");
        origin
    };
    c.rank = Some(origin.rank() * 2 + form_rank);
    Some(c)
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

    #[test]
    fn origins_rank_motion_capture_before_unknown_before_localisation() {
        assert_eq!(
            Origin::of(["/vicon/robot/pose", "world"]),
            Origin::MotionCapture
        );
        assert_eq!(
            Origin::of(["/ground_truth/odom", "map"]),
            Origin::SimulatorTruth
        );
        assert_eq!(Origin::of(["/amcl_pose", "map"]), Origin::Localisation);
        assert_eq!(Origin::of(["/robot_pose", "world"]), Origin::Unknown);
        assert!(Origin::MotionCapture.rank() < Origin::Unknown.rank());
        assert!(Origin::Unknown.rank() < Origin::Localisation.rank());
        assert!(is_filter("/odometry/filtered") && !is_filter("/diff_drive_controller/odom"));
    }
}
