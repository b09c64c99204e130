//! ROS 2 on the input side: rosbag2 folders (`metadata.yaml` plus MCAP
//! files) and CDR messages (`sensor_msgs/msg/JointState`,
//! `geometry_msgs/msg/PoseStamped`, `geometry_msgs/msg/PoseWithCovarianceStamped`,
//! `nav_msgs/msg/Odometry`, `tf2_msgs/msg/TFMessage`), decoded with the
//! `cdr` crate into serde types.
//!
//! In: a folder's `metadata.yaml`; one message's bytes. Out: the bag's file
//! list and facts; the planar pose or the wheel angles a message holds.

use std::{
    borrow::Cow,
    path::{Path, PathBuf},
};

use nalgebra::{Isometry3, Quaternion as NQuaternion, Translation3, UnitQuaternion};
use serde::{Deserialize, Serialize};

use super::MessageError;
use crate::math::{Pose2, PoseError, planar_pose};

/// `builtin_interfaces/msg/Time`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Time {
    /// Seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

impl Time {
    /// Nanoseconds since the epoch; `None` for the zero (unset) stamp.
    pub fn ns(&self) -> Option<i64> {
        (self.sec != 0 || self.nanosec != 0)
            .then(|| i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec))
    }

    /// The stamp of `time_ns`.
    pub fn from_ns(time_ns: i64) -> Self {
        Self {
            sec: time_ns
                .div_euclid(1_000_000_000)
                .clamp(0, i64::from(i32::MAX)) as i32,
            nanosec: time_ns.rem_euclid(1_000_000_000) as u32,
        }
    }
}

/// `std_msgs/msg/Header`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

/// `geometry_msgs/msg/Point` and `Vector3`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/msg/Quaternion`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Default for Quaternion {
    fn default() -> Self {
        Self {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }
    }
}

/// `geometry_msgs/msg/Pose`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/msg/PoseStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct PoseStamped {
    /// Header.
    pub header: Header,
    /// Pose.
    pub pose: Pose,
}

/// `geometry_msgs/msg/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Row-major 6x6 covariance.
    pub covariance: [[f64; 6]; 6],
}

/// `geometry_msgs/msg/PoseWithCovarianceStamped`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PoseWithCovarianceStamped {
    /// Header.
    pub header: Header,
    /// Pose and covariance.
    pub pose: PoseWithCovariance,
}

/// `geometry_msgs/msg/Twist`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Twist {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
}

/// `geometry_msgs/msg/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TwistWithCovariance {
    /// Twist.
    pub twist: Twist,
    /// Row-major 6x6 covariance.
    pub covariance: [[f64; 6]; 6],
}

/// `nav_msgs/msg/Odometry`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Odometry {
    /// Header.
    pub header: Header,
    /// Frame of the twist.
    pub child_frame_id: String,
    /// Pose in the header's frame.
    pub pose: PoseWithCovariance,
    /// Twist in the child frame.
    pub twist: TwistWithCovariance,
}

/// `sensor_msgs/msg/JointState`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct JointState {
    /// Header.
    pub header: Header,
    /// Joint names.
    pub name: Vec<String>,
    /// Joint positions (rad for revolute joints).
    pub position: Vec<f64>,
    /// Joint velocities.
    pub velocity: Vec<f64>,
    /// Joint efforts.
    pub effort: Vec<f64>,
}

/// `geometry_msgs/msg/Transform`.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/msg/TransformStamped`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TransformStamped {
    /// Header: the parent frame.
    pub header: Header,
    /// The child frame.
    pub child_frame_id: String,
    /// `parent_from_child`.
    pub transform: Transform,
}

/// `tf2_msgs/msg/TFMessage`.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct TfMessage {
    /// The transforms.
    pub transforms: Vec<TransformStamped>,
}

/// Decodes a CDR message, refusing encapsulations the `cdr` crate does not
/// read (XCDR2 and other extended representations) with their name.
pub fn decode<'de, T: Deserialize<'de>>(data: &[u8]) -> Result<T, MessageError> {
    let Some(header) = data.get(..2) else {
        return Err(MessageError::CdrHeader);
    };
    match header {
        [0, 0] | [0, 1] => {}
        [0, 2] | [0, 3] => return Err(MessageError::ParameterList),
        [0, id @ 6..=11] => return Err(MessageError::Xcdr2(*id)),
        other => return Err(MessageError::Representation([other[0], other[1]])),
    }
    cdr::deserialize(data).map_err(|e| MessageError::Cdr(e.to_string()))
}

/// The magic number that starts a zstd frame.
const ZSTD_MAGIC: [u8; 4] = [0x28, 0xB5, 0x2F, 0xFD];

/// A message's CDR bytes: as recorded, or decompressed when rosbag2
/// compressed each message (`compression_mode: message`; a CDR message
/// never starts with the zstd magic number).
pub fn message_bytes(data: &[u8]) -> Result<Cow<'_, [u8]>, MessageError> {
    if data.starts_with(&ZSTD_MAGIC) {
        zstd::stream::decode_all(data)
            .map(Cow::Owned)
            .map_err(|e| MessageError::Zstd(e.to_string()))
    } else {
        Ok(Cow::Borrowed(data))
    }
}

/// A transform as an isometry; `None` when it holds a non-finite value or
/// a (near) zero quaternion.
pub fn isometry(t: &Transform) -> Option<Isometry3<f64>> {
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

/// The planar pose of a ROS pose, with the quaternion normalised (rejected
/// when near zero) and non-finite values refused.
pub fn planar(position: &Vector3, q: &Quaternion) -> Result<Pose2, PoseError> {
    planar_pose([position.x, position.y], [q.x, q.y, q.z, q.w])
}

/// What a rosbag2 folder's `metadata.yaml` says.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct BagInfo {
    /// The folder.
    pub folder: PathBuf,
    /// The bag's files, in recording order.
    pub files: Vec<PathBuf>,
    /// Storage plugin (`mcap`, `sqlite3`).
    pub storage_identifier: String,
    /// rosbag2 metadata version.
    pub version: u32,
    /// Messages in the bag.
    pub message_count: u64,
    /// Start, ns since the epoch.
    pub starting_time_ns: i64,
    /// Duration, ns.
    pub duration_ns: i64,
    /// Topics: name, type and message count.
    pub topics: Vec<(String, String, u64)>,
}

#[derive(Deserialize)]
struct MetadataFile {
    rosbag2_bagfile_information: BagFile,
}

#[derive(Deserialize)]
struct BagFile {
    #[serde(default)]
    version: u32,
    storage_identifier: String,
    #[serde(default)]
    relative_file_paths: Vec<String>,
    #[serde(default)]
    duration: Option<Nanoseconds>,
    #[serde(default)]
    starting_time: Option<StartingTime>,
    #[serde(default)]
    message_count: u64,
    #[serde(default)]
    topics_with_message_count: Vec<TopicCount>,
}

#[derive(Deserialize)]
struct Nanoseconds {
    nanoseconds: i64,
}

#[derive(Deserialize)]
struct StartingTime {
    nanoseconds_since_epoch: i64,
}

#[derive(Deserialize)]
struct TopicCount {
    topic_metadata: TopicMetadata,
    #[serde(default)]
    message_count: u64,
}

#[derive(Deserialize)]
struct TopicMetadata {
    name: String,
    #[serde(rename = "type")]
    type_name: String,
}

/// Reads a rosbag2 folder's `metadata.yaml`.
pub(super) fn bag_info(folder: &Path, text: &str) -> Result<BagInfo, String> {
    let file: MetadataFile = serde_yaml_ng::from_str(text).map_err(|e| e.to_string())?;
    let bag = file.rosbag2_bagfile_information;
    if bag.storage_identifier != "mcap" {
        return Err(format!(
            "the bag's storage is {:?}; umbmark reads MCAP storage (convert with `ros2 bag convert`)",
            bag.storage_identifier
        ));
    }
    if bag.relative_file_paths.is_empty() {
        return Err("metadata.yaml lists no files (relative_file_paths)".to_string());
    }
    Ok(BagInfo {
        folder: folder.to_path_buf(),
        files: bag
            .relative_file_paths
            .iter()
            .map(|f| folder.join(f))
            .collect(),
        storage_identifier: bag.storage_identifier,
        version: bag.version,
        message_count: bag.message_count,
        starting_time_ns: bag.starting_time.map_or(0, |s| s.nanoseconds_since_epoch),
        duration_ns: bag.duration.map_or(0, |d| d.nanoseconds),
        topics: bag
            .topics_with_message_count
            .into_iter()
            .map(|t| {
                (
                    t.topic_metadata.name,
                    t.topic_metadata.type_name,
                    t.message_count,
                )
            })
            .collect(),
    })
}

/// The full `ros2msg` definition of `nav_msgs/msg/Odometry`, with its
/// dependencies, as rosbag2 stores schema data.
pub const ODOMETRY_DEFINITION: &str = "\
# This represents an estimate of a position and velocity in free space.
# The pose in this message should be specified in the coordinate frame given by header.frame_id
# The twist in this message should be specified in the coordinate frame given by the child_frame_id

# Includes the frame id of the pose parent.
std_msgs/Header header

# Frame id the pose points to. The twist is in this coordinate frame.
string child_frame_id

# Estimated pose that is typically relative to a fixed world frame.
geometry_msgs/PoseWithCovariance pose

# Estimated linear and angular velocity relative to child_frame_id.
geometry_msgs/TwistWithCovariance twist

================================================================================
MSG: std_msgs/Header
# Standard metadata for higher-level stamped data types.
builtin_interfaces/Time stamp
string frame_id

================================================================================
MSG: builtin_interfaces/Time
int32 sec
uint32 nanosec

================================================================================
MSG: geometry_msgs/PoseWithCovariance
Pose pose
float64[36] covariance

================================================================================
MSG: geometry_msgs/Pose
Point position
Quaternion orientation

================================================================================
MSG: geometry_msgs/Point
float64 x
float64 y
float64 z

================================================================================
MSG: geometry_msgs/Quaternion
float64 x 0
float64 y 0
float64 z 0
float64 w 1

================================================================================
MSG: geometry_msgs/TwistWithCovariance
Twist twist
float64[36] covariance

================================================================================
MSG: geometry_msgs/Twist
Vector3  linear
Vector3  angular

================================================================================
MSG: geometry_msgs/Vector3
float64 x
float64 y
float64 z
";

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_an_odometry_message_through_cdr() {
        let message = Odometry {
            header: Header {
                stamp: Time {
                    sec: 12,
                    nanosec: 34,
                },
                frame_id: "world".into(),
            },
            child_frame_id: "base_link".into(),
            pose: PoseWithCovariance {
                pose: Pose {
                    position: Vector3 {
                        x: 1.0,
                        y: 2.0,
                        z: 0.0,
                    },
                    orientation: Quaternion::default(),
                },
                covariance: [[0.5; 6]; 6],
            },
            twist: TwistWithCovariance {
                twist: Twist::default(),
                covariance: [[0.0; 6]; 6],
            },
        };
        for bytes in [
            cdr::serialize::<_, _, cdr::CdrLe>(&message, cdr::Infinite).unwrap(),
            cdr::serialize::<_, _, cdr::CdrBe>(&message, cdr::Infinite).unwrap(),
        ] {
            let back: Odometry = decode(&bytes).unwrap();
            assert_eq!(back, message);
        }
    }

    #[test]
    fn xcdr2_and_short_messages_are_refused_by_name() {
        let e = decode::<Odometry>(&[0, 7, 0, 0, 1, 2, 3]).unwrap_err();
        assert_eq!(e, MessageError::Xcdr2(7));
        assert!(e.to_string().contains("XCDR2"), "{e}");
        assert_eq!(
            decode::<Odometry>(&[0]).unwrap_err(),
            MessageError::CdrHeader
        );
        assert!(matches!(
            decode::<Odometry>(&[0, 1, 0, 0, 1]).unwrap_err(),
            MessageError::Cdr(_)
        ));
    }

    #[test]
    fn reads_a_rosbag2_metadata_file() {
        let text = r#"
rosbag2_bagfile_information:
  version: 5
  storage_identifier: mcap
  duration:
    nanoseconds: 2000000000
  starting_time:
    nanoseconds_since_epoch: 1767225600000000000
  message_count: 3
  topics_with_message_count:
    - topic_metadata:
        name: /joint_states
        type: sensor_msgs/msg/JointState
        serialization_format: cdr
        offered_qos_profiles: ""
      message_count: 3
  compression_format: ""
  compression_mode: ""
  relative_file_paths:
    - bag_0.mcap
    - bag_1.mcap
  files: []
"#;
        let info = bag_info(Path::new("/bags/run"), text).unwrap();
        assert_eq!(
            info.files,
            [
                PathBuf::from("/bags/run/bag_0.mcap"),
                PathBuf::from("/bags/run/bag_1.mcap")
            ]
        );
        assert_eq!(info.topics[0].1, "sensor_msgs/msg/JointState");
        let sqlite = text.replace("storage_identifier: mcap", "storage_identifier: sqlite3");
        assert!(
            bag_info(Path::new("/b"), &sqlite)
                .unwrap_err()
                .contains("sqlite3")
        );
    }
}
