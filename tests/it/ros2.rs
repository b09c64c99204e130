//! ROS 2 recordings written by an independent writer (`rosbags`, see
//! fixtures/ros2/make_bags.py) from the motion of fixtures/umbmark-short.mcap:
//! rosbag2 folders (one split into two files) and a single file, with each
//! kind of ground truth. Their calibration agrees with the protobuf one.

use crate::common;
use crate::common::WithLaps;
use crate::common::{text, umbmark};
use approx::assert_abs_diff_eq;
use umbmark::{
    calibrate::{self, CalibrateOptions, Input},
    input,
};

const BAGS: [&str; 3] = [
    "ros2/short-pose-stamped",
    "ros2/short-odometry",
    "ros2/short-tf.mcap",
];

fn ros2_options() -> CalibrateOptions {
    CalibrateOptions {
        robot_file: Some(common::fixture("ros2/robot.toml")),
        ..CalibrateOptions::default()
    }
}

#[test]
fn every_ground_truth_kind_gives_the_protobuf_calibration() {
    let reference = common::calibrate(&common::fixture("umbmark-short.mcap"));
    assert_eq!(reference.laps.len(), 4);
    for bag in BAGS {
        let input = Input {
            path: common::fixture(bag),
            bumps: false,
        };
        let calibration = calibrate::calibrate(&[input], &ros2_options())
            .unwrap_or_else(|e| panic!("{bag}: {e}"));
        assert_eq!(calibration.run.warnings, reference.run.warnings, "{bag}");
        assert_eq!(calibration.laps.len(), reference.laps.len(), "{bag}");
        for (lap, want) in calibration.laps.iter().zip(&reference.laps) {
            assert_eq!(
                lap.measured.window.direction,
                want.measured.window.direction
            );
            assert_eq!(
                lap.measured.window.start_time_ns, want.measured.window.start_time_ns,
                "{bag}"
            );
            assert_abs_diff_eq!(
                lap.measured.error.x_m,
                want.measured.error.x_m,
                epsilon = 1e-6
            );
            assert_abs_diff_eq!(
                lap.measured.error.y_m,
                want.measured.error.y_m,
                epsilon = 1e-6
            );
            assert_abs_diff_eq!(
                lap.measured.error.theta_rad,
                want.measured.error.theta_rad,
                epsilon = 1e-6
            );
        }
        assert_abs_diff_eq!(
            calibration.u().figures.e_d,
            reference.u().figures.e_d,
            epsilon = 1e-7
        );
        assert_abs_diff_eq!(
            calibration.u().figures.e_b,
            reference.u().figures.e_b,
            epsilon = 1e-7
        );
        assert_abs_diff_eq!(
            calibration.correction().wheelbase_m,
            reference.correction().wheelbase_m,
            epsilon = 1e-9
        );
    }
}

#[test]
fn a_rosbag2_folder_reads_its_files_in_order_as_one_recording() {
    let summary = input::summarize(&common::fixture("ros2/short-pose-stamped")).unwrap();
    assert_eq!(summary.files.len(), 2);
    let bag = summary.bag.as_ref().expect("metadata.yaml read");
    assert_eq!(bag.storage_identifier, "mcap");
    assert_eq!(summary.message_count, bag.message_count);
    let joints = summary
        .channels
        .iter()
        .find(|c| c.topic == "/joint_states")
        .unwrap();
    assert_eq!(joints.schema_name, "sensor_msgs/msg/JointState");
    assert_eq!(
        (
            joints.schema_encoding.as_str(),
            joints.message_encoding.as_str()
        ),
        ("ros2msg", "cdr")
    );
    assert_eq!(summary.channels.len(), 2, "the files' channels are one");
}

#[test]
fn info_calibrate_check_and_correct_work_on_ros2_inputs() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let robot = common::fixture("ros2/robot.toml");
    let robot = robot.to_str().unwrap();
    for bag in BAGS {
        let path = common::fixture(bag);
        let path = path.to_str().unwrap();
        let info = umbmark(&["info", path]);
        assert_eq!(info.status.code(), Some(0), "{bag}");
        assert!(
            text(&info.stdout).contains("encoders: /joint_states"),
            "{}",
            text(&info.stdout)
        );
        let check = umbmark(&[
            "check",
            path,
            "--robot",
            robot,
            "--out",
            out,
            "--max-e-max-syst-after-m",
            "0.01",
        ]);
        assert_eq!(
            check.status.code(),
            Some(0),
            "{bag}: {}{}",
            text(&check.stdout),
            text(&check.stderr)
        );
    }
    let info = umbmark(&[
        "info",
        common::fixture("ros2/short-pose-stamped").to_str().unwrap(),
    ]);
    assert!(
        text(&info.stdout).contains("rosbag2 (metadata.yaml version 9): storage mcap"),
        "{}",
        text(&info.stdout)
    );

    // The calibrated copy of a ROS 2 input carries nav_msgs/msg/Odometry too.
    let written = dir
        .path()
        .join("short-pose-stamped/short-pose-stamped.umbmark.mcap");
    let summary = input::summarize(&written).unwrap();
    assert_eq!(
        summary.profile, "ros2",
        "the copy keeps the input's profile"
    );
    let topic = |name: &str| summary.channels.iter().find(|c| c.topic == name).cloned();
    let joints = topic("/joint_states").unwrap().message_count;
    for name in ["/umbmark/odom", "/umbmark/odom_raw"] {
        let channel = topic(name).unwrap_or_else(|| panic!("{name} missing"));
        assert_eq!(channel.schema_name, "nav_msgs/msg/Odometry");
        assert_eq!(
            (
                channel.schema_encoding.as_str(),
                channel.message_encoding.as_str()
            ),
            ("ros2msg", "cdr")
        );
        assert_eq!(channel.message_count, joints);
    }
    assert_eq!(topic("/mocap/pose").unwrap().message_count, 1347);

    // correct, on a bag, with the protobuf run's calibration.
    let report = dir.path().join("short-pose-stamped/report.json");
    let corrected = umbmark(&[
        "correct",
        "--calibration",
        report.to_str().unwrap(),
        common::fixture("ros2/short-odometry").to_str().unwrap(),
        "--out",
        dir.path().join("corrected").to_str().unwrap(),
    ]);
    common::assert_exit(&corrected, 0);
    let copy = dir
        .path()
        .join("corrected/short-odometry/short-odometry.umbmark.mcap");
    let summary = input::summarize(&copy).unwrap();
    assert!(summary.channels.iter().any(|c| c.topic == "/umbmark/odom"));
    assert_eq!(summary.profile, "ros2");
}

#[test]
fn wheel_joints_that_are_not_there_are_an_error_that_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    std::fs::write(
        &robot,
        "wheelbase_m = 0.34\nwheel_diameter_m = 0.15\nleft_joint = \"left_wheel\"\n",
    )
    .unwrap();
    let output = umbmark(&[
        "calibrate",
        common::fixture("ros2/short-tf.mcap").to_str().unwrap(),
        "--robot",
        robot.to_str().unwrap(),
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("JointState messages lacked a wheel joint"),
        "{stderr}"
    );
}

#[test]
fn tf_frames_come_from_the_robot_file() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    let base = std::fs::read_to_string(common::fixture("ros2/robot.toml")).unwrap();
    std::fs::write(
        &robot,
        format!("{base}ground_truth_child_frame = \"mocap_marker\"\n"),
    )
    .unwrap();
    // The marker itself is tracked too: its laps differ from base_link's by the lever arm.
    let input = Input {
        path: common::fixture("ros2/short-tf.mcap"),
        bumps: false,
    };
    let options = CalibrateOptions {
        robot_file: Some(robot),
        ..CalibrateOptions::default()
    };
    let marker = calibrate::calibrate(std::slice::from_ref(&input), &options).unwrap();
    let base_link = calibrate::calibrate(&[input], &ros2_options()).unwrap();
    assert_eq!(marker.laps.len(), base_link.laps.len());
    let dx = (marker.laps[0].measured.error.x_m - base_link.laps[0].measured.error.x_m).abs();
    assert!(
        dx > 1e-4,
        "the marker's return error differs from base_link's: {dx}"
    );
    // Orientation errors are the same: both are fixed to the robot.
    assert_abs_diff_eq!(
        marker.laps[0].measured.error.theta_rad,
        base_link.laps[0].measured.error.theta_rad,
        epsilon = 1e-9
    );
}
