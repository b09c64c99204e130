//! How each channel is judged for a role (part of stage `input`): what it
//! is (the wheel source it gives; the ground truth's origin, told by its
//! names and its first messages), its rank, or why it is passed over (the
//! wheel odometry, a state estimator, joints that do not name the wheels,
//! an encoding umbmark does not read).
//!
//! In: a [`ChannelSummary`] and what the [`Peek`] saw. Out: a [`Candidate`].

use super::{
    OWN_TOPIC_PREFIX, Role,
    peek::{Peek, TF_PEEK_NS},
    select::{
        ChannelKind, DEFAULT_TF_CHILD_FRAME, SelectOptions, TfFrames, accepted, configured_frames,
    },
    summary::ChannelSummary,
};

/// Topics of the odometry umbmark writes start with this.
const OWN_ODOMETRY_PREFIX: &str = "/umbmark/odom";
/// Why umbmark's own channels are not chosen unless named.
const OWN_OUTPUT: &str = "written by umbmark: read only when named";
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
    pub(super) fn rank(self) -> u8 {
        match self {
            Self::MotionCapture | Self::SimulatorTruth => 0,
            Self::Unknown => 1,
            Self::Localisation => 2,
        }
    }

    /// Tells the origin from the names of a channel: its topic and frames.
    pub(super) fn of<'a>(names: impl IntoIterator<Item = &'a str>) -> Self {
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
    pub(super) is_odometry: bool,
    /// The frames of a TF ground truth.
    pub tf_frames: Option<TfFrames>,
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

/// `label [what]: passed over because …`, for messages.
pub(super) fn describe(c: &Candidate) -> String {
    match &c.passed_over {
        Some(reason) => format!("{}: {reason}", c.label),
        None => format!("{} [{}]", c.label, c.what),
    }
}

pub(super) fn sort(candidates: &mut [Candidate]) {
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

pub(super) fn wheel_candidate(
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

/// How a channel is judged as the ground truth: its rank, or why it is
/// passed over. `wheel_topic` is the wheel source chosen.
pub(super) fn truth_candidate(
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
    let judged = if wheel_topic == Some(channel.topic.as_str()) {
        Judged::Odometry("it is the wheel source".to_string())
    } else if channel.topic.starts_with(OWN_ODOMETRY_PREFIX) {
        Judged::Odometry("it is umbmark's dead-reckoned odometry of the wheels".to_string())
    } else if channel.topic.starts_with(OWN_TOPIC_PREFIX) {
        Judged::PassedOver(OWN_OUTPUT.to_string())
    } else if channel.message_count == 0 {
        Judged::PassedOver("no messages".to_string())
    } else if kind == ChannelKind::TfMessage {
        tf_truth(channel, looked, options, &mut c)
    } else {
        pose_truth(channel, looked, options)
    };
    match judged {
        Judged::Ranked { origin, form, what } => {
            c.rank = Some(origin.rank() * 2 + form);
            c.what = what;
        }
        Judged::Odometry(reason) => {
            c.is_odometry = true;
            c.passed_over = Some(reason);
        }
        Judged::PassedOver(reason) => c.passed_over = Some(reason),
    }
    Some(c)
}

/// What a ground-truth channel was judged to be.
enum Judged {
    /// A ground truth of this origin; `form` 0 for a pose message, 1 for a
    /// TF chain (of the same origin, a pose message is preferred).
    Ranked {
        origin: Origin,
        form: u8,
        what: String,
    },
    /// The wheel odometry: never a ground truth, refused when named.
    Odometry(String),
    /// Not usable, for this reason.
    PassedOver(String),
}

/// A TF channel as the ground truth: the chain between the frames in the
/// first seconds of `/tf` (its frames are noted in `c`).
fn tf_truth(
    channel: &ChannelSummary,
    looked: &Peek,
    options: &SelectOptions,
    c: &mut Candidate,
) -> Judged {
    let odom = options.odom_frame();
    let child = options
        .tf_child_frame
        .clone()
        .unwrap_or_else(|| DEFAULT_TF_CHILD_FRAME.to_string());
    let frames = configured_frames(options, looked.tf.fixed_frame_for(&child));
    c.tf_frames = Some(frames.clone());
    let between = format!("from {} to {}", frames.parent, frames.child);
    let Some(chain) = looked.tf.chain(&frames.parent, &frames.child) else {
        let links: Vec<String> = looked.tf.links().iter().map(ToString::to_string).collect();
        return Judged::PassedOver(format!(
            "no chain of transforms {between} in its first {} s (links: {})",
            TF_PEEK_NS / 1_000_000_000,
            if links.is_empty() {
                "none".to_string()
            } else {
                links.join(", ")
            }
        ));
    };
    let moving: Vec<String> = chain.moving().map(ToString::to_string).collect();
    if chain.is_odometry(odom) {
        return Judged::Odometry(format!(
            "the chain {between} moves only by odometry links ({}): it is the wheel odometry",
            moving.join(", ")
        ));
    }
    if moving.is_empty() {
        return Judged::PassedOver(format!("the chain {between} has no moving link"));
    }
    let origin = if chain.moving().any(|l| l.child == odom) {
        Origin::Localisation // a localiser's map -> odom
    } else {
        let frames = chain
            .links
            .iter()
            .flat_map(|l| [l.parent.as_str(), l.child.as_str()]);
        Origin::of(std::iter::once(channel.topic.as_str()).chain(frames))
    };
    Judged::Ranked {
        origin,
        form: 1,
        what: format!("{origin}; chain {}", moving.join(", ")),
    }
}

/// A pose channel as the ground truth, by the frame of its first message.
fn pose_truth(channel: &ChannelSummary, looked: &Peek, options: &SelectOptions) -> Judged {
    let Some(frame) = looked.frames.get(&channel.topic) else {
        return Judged::PassedOver("no message of it decodes".to_string());
    };
    if frame == options.odom_frame() {
        return Judged::Odometry(format!(
            "its poses are in frame {frame:?}, the odometry frame (REP 105): they are the wheel odometry"
        ));
    }
    let origin = if is_filter(&channel.topic) {
        Origin::Localisation // a state estimator's output fuses the odometry
    } else {
        Origin::of([channel.topic.as_str(), frame.as_str()])
    };
    Judged::Ranked {
        origin,
        form: 0,
        what: format!("{origin}; frame {frame}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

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
