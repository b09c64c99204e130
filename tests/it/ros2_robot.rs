//! ROS 2 bags laid out as robots record them, written by `rosbags`
//! (fixtures/ros2/make_robot_bags.py) from the motion of
//! fixtures/umbmark-robot.mcap: joint states among other joints, with
//! positions and velocities or velocities only; the wheel controller's
//! odometry and TF; a localiser's `map -> odom` and `/amcl_pose`; motion
//! capture as PoseStamped and PoseWithCovarianceStamped; compressed per
//! file and per message. Each wheel source, ground truth and compression
//! gives the protobuf recording's calibration (to what each source can
//! give), and the wheel odometry is never taken as ground truth.

use crate::common::WithLaps;
use std::path::{Path, PathBuf};

use crate::common::{self, text, umbmark};
use umbmark::{
    calibrate::{self, CalibrateOptions, Calibration, Input},
    input::{self, ReadError, WheelSource},
    samples::Sample,
};

fn bag(name: &str) -> PathBuf {
    common::fixture("ros2/robot").join(name)
}

fn controller_toml() -> PathBuf {
    bag("controller.toml")
}

fn options_with(robot: PathBuf, ground_truth: Option<&str>) -> CalibrateOptions {
    let mut options = CalibrateOptions {
        robot_file: Some(robot),
        ..CalibrateOptions::default()
    };
    options.select.ground_truth_topic = ground_truth.map(str::to_string);
    options
}

fn calibrate_bag(path: &Path, ground_truth: Option<&str>) -> Calibration {
    calibrate::calibrate(
        &[Input {
            path: path.to_path_buf(),
            bumps: false,
        }],
        &options_with(controller_toml(), ground_truth),
    )
    .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The largest difference of the laps' return errors (x, y in m; theta in
/// rad), laps matched one to one with the same windows.
fn largest_difference(a: &Calibration, b: &Calibration) -> (f64, f64) {
    assert_eq!(a.laps.len(), 4);
    assert_eq!(a.laps.len(), b.laps.len());
    let mut position: f64 = 0.0;
    let mut heading: f64 = 0.0;
    for (x, y) in a.laps.iter().zip(&b.laps) {
        assert_eq!(x.measured.window.direction, y.measured.window.direction);
        let (e, f) = (x.measured.error, y.measured.error);
        position = position
            .max((e.x_m - f.x_m).abs())
            .max((e.y_m - f.y_m).abs());
        heading = heading.max((e.theta_rad - f.theta_rad).abs());
    }
    (position, heading)
}

fn reference() -> Calibration {
    common::calibrate(&common::fixture("umbmark-robot.mcap"))
}

#[test]
fn joint_positions_plain_or_file_compressed_give_the_protobuf_calibration() {
    let reference = reference();
    for name in ["full", "file-compressed"] {
        let calibration = calibrate_bag(&bag(name), None);
        let recording = &calibration.run.recordings[0];
        assert_eq!(recording.selection.encoders.topic, "/joint_states");
        assert_eq!(
            recording.selection.ground_truth.as_ref().unwrap().topic,
            "/mocap/pose"
        );
        assert_eq!(
            recording.stats.wheel_source,
            Some(WheelSource::JointPositions)
        );
        // Counts of 8192 per revolution are whole counts of 2^24 per
        // revolution: the same dead reckoning, to rounding.
        let (position, heading) = largest_difference(&calibration, &reference);
        assert!(
            position < 1e-9 && heading < 1e-9,
            "{name}: {position} m, {heading} rad"
        );
        assert!((calibration.u().figures.e_d - reference.u().figures.e_d).abs() < 1e-9);
        assert!((calibration.u().figures.e_b - reference.u().figures.e_b).abs() < 1e-9);
    }
}

#[test]
fn per_message_compression_reads_as_the_plain_messages() {
    // The message-compressed bag holds every other message of the full
    // bag's joint states and motion capture, each a zstd frame.
    let read = |path: &Path| {
        let summary = input::quick_summary(path).unwrap();
        let selection = input::select_channels(&summary, &Default::default()).unwrap();
        let mut samples = Vec::new();
        input::read_samples(&summary, &selection, &Default::default(), |s| {
            samples.push(s)
        })
        .unwrap();
        samples
    };
    let compressed = read(&bag("message-compressed"));
    let plain = read(&bag("full"));
    let encoders = |samples: &[Sample]| -> Vec<_> {
        samples
            .iter()
            .filter_map(|s| match s {
                Sample::Encoder(e) => Some(*e),
                Sample::Pose(_) => None,
            })
            .collect()
    };
    let every_other: Vec<_> = encoders(&plain).into_iter().step_by(2).collect();
    assert!(every_other.len() > 2000);
    assert_eq!(encoders(&compressed), every_other);
    let poses = |samples: &[Sample]| {
        samples
            .iter()
            .filter(|s| matches!(s, Sample::Pose(_)))
            .count()
    };
    assert_eq!(poses(&compressed), poses(&plain).div_ceil(2));
    let calibration = calibrate_bag(&bag("message-compressed"), None);
    assert_eq!(calibration.laps.len(), 4);
}

#[test]
fn the_controllers_odometry_gives_the_encoders_travel_back() {
    let reference = reference();
    let calibration = calibrate_bag(&bag("odometry"), None);
    let recording = &calibration.run.recordings[0];
    assert_eq!(recording.selection.encoders.topic, "/odom");
    assert_eq!(
        recording.stats.wheel_source,
        Some(WheelSource::ControllerOdometry)
    );
    // The controller integrated the joint positions with multiplied wheels;
    // undoing it with the same wheels gives the encoders' travel, and the
    // calibration relative to the nominal robot.
    let (position, heading) = largest_difference(&calibration, &reference);
    assert!(
        position < 1e-9 && heading < 1e-9,
        "{position} m, {heading} rad"
    );
    assert!((calibration.u().figures.e_b - reference.u().figures.e_b).abs() < 1e-9);
    assert!(
        calibration
            .run
            .warnings
            .iter()
            .any(|w| w.to_string().contains("the wheel controller's odometry")),
        "{:?}",
        calibration.run.warnings
    );

    // Without the multipliers the controller ran with, the travel is off by them.
    let dir = tempfile::tempdir().unwrap();
    let nominal = dir.path().join("nominal.toml");
    std::fs::write(
        &nominal,
        "wheelbase_m = 0.34\nwheel_diameter_m = 0.15\nsquare_side_m = 1.0\n",
    )
    .unwrap();
    let wrong = calibrate::calibrate(
        &[Input {
            path: bag("odometry"),
            bumps: false,
        }],
        &options_with(nominal, None),
    )
    .unwrap();
    assert!((wrong.u().figures.e_b - reference.u().figures.e_b).abs() > 1e-3);
}

#[test]
fn integrated_joint_velocities_come_close_and_say_they_are_less_exact() {
    let reference = reference();
    let calibration = calibrate_bag(&bag("velocities"), None);
    let recording = &calibration.run.recordings[0];
    assert_eq!(
        recording.selection.ground_truth.as_ref().unwrap().topic,
        "/mocap/pose_cov"
    );
    assert_eq!(
        recording.stats.wheel_source,
        Some(WheelSource::JointVelocities)
    );
    // Velocities are each sample's travel over its period: integrated, each
    // step is the mean of two, a lag of half a sample. From rest to rest
    // each wheel's travel is the same, so is the heading at the end; the
    // path between moves by less than half a sample's travel at full speed
    // (0.5 m/s * 20 ms / 2 = 5 mm).
    let (position, heading) = largest_difference(&calibration, &reference);
    assert!(position < 0.005, "{position} m");
    assert!(heading < 1e-12, "{heading} rad");
    eprintln!("velocities against positions: {position:e} m, {heading:e} rad");
    assert!((calibration.u().figures.e_d - reference.u().figures.e_d).abs() < 1e-4);
    assert!((calibration.u().figures.e_b - reference.u().figures.e_b).abs() < 1e-4);
    let report = umbmark::report::json::Report::new(&calibration);
    let source = &report.sources[0];
    assert_eq!(source.wheels_source.as_deref(), Some("joint-velocities"));
    assert!(!source.wheels_exact);
    assert!(
        report
            .warnings
            .iter()
            .any(|w| w.code == "wheels_rebuilt" && w.message.contains("less exact")),
        "{:?}",
        report.warnings
    );
}

#[test]
fn a_localisers_tf_chain_and_pose_are_ground_truths_too() {
    let reference = reference();
    let mut localised = Vec::new();
    for topic in ["/tf", "/amcl_pose"] {
        let calibration = calibrate_bag(&bag("full"), Some(topic));
        let recording = &calibration.run.recordings[0];
        assert_eq!(
            recording.selection.ground_truth.as_ref().unwrap().topic,
            topic
        );
        // The localiser gives the motion capture's pose at its 5 Hz stamps:
        // a rest pose is the median of the one or two of those inside the
        // rest's 0.3 s, where the motion capture's is the median of 15, each
        // sample with 0.1 mm of noise (the heading has none). The poses
        // between the localiser's stamps, interpolated, are not used.
        let (position, heading) = largest_difference(&calibration, &reference);
        eprintln!("{topic} against the motion capture: {position:e} m, {heading:e} rad");
        assert!(
            position < 5.0 * 0.0001 && heading < 1e-12,
            "{topic}: {position} m, {heading} rad"
        );
        if topic == "/tf" {
            let chain: Vec<String> = recording
                .stats
                .tf_chain
                .iter()
                .map(|l| l.to_string())
                .collect();
            assert_eq!(chain, ["map -> odom", "odom -> base_link"]);
        }
        localised.push(calibration);
    }
    // The chain map -> odom -> base_link at the localiser's stamps is the
    // localiser's own pose: the two give the same laps.
    let (position, heading) = largest_difference(&localised[0], &localised[1]);
    assert!(
        position < 1e-9 && heading < 1e-12,
        "{position} m, {heading} rad"
    );
}

#[test]
fn the_wheel_odometry_is_never_the_ground_truth() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let run = |path: &Path, robot: &Path, topic: &str| {
        umbmark(&[
            "calibrate",
            path.to_str().unwrap(),
            "--robot",
            robot.to_str().unwrap(),
            "--ground-truth",
            topic,
            "--report-only",
            "--out",
            out,
        ])
    };
    // The controller's odometry, in frame odom.
    let output = run(&bag("full"), &controller_toml(), "/odom");
    common::assert_exit(&output, 1);
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("/odom cannot be the ground truth")
            && stderr.contains("the odometry frame")
            && stderr.contains("compare the odometry with itself"),
        "{stderr}"
    );
    // The topic that is the wheel source.
    let output = run(&bag("odometry"), &controller_toml(), "/odom");
    common::assert_exit(&output, 1);
    assert!(text(&output.stderr).contains("it is the wheel source"));
    // A TF chain from odom: only the controller's link moves.
    let robot = dir.path().join("odom-parent.toml");
    let base = std::fs::read_to_string(controller_toml()).unwrap();
    std::fs::write(
        &robot,
        format!("{base}ground_truth_parent_frame = \"odom\"\n"),
    )
    .unwrap();
    let output = run(&bag("full"), &robot, "/tf");
    common::assert_exit(&output, 1);
    assert!(
        text(&output.stderr).contains("moves only by odometry links (odom -> base_link)"),
        "{}",
        text(&output.stderr)
    );
    // Automatically, the odometry is passed over, with why.
    let info = umbmark(&["info", bag("full").to_str().unwrap()]);
    let stdout = text(&info.stdout);
    assert!(stdout.contains("ground truth: /mocap/pose"), "{stdout}");
    assert!(
        stdout.contains(
            "/odom (nav_msgs/msg/Odometry, cdr): passed over: its poses are in frame \"odom\""
        ),
        "{stdout}"
    );
}

#[test]
fn the_decoder_refuses_the_odometry_whatever_chose_it() {
    let summary = input::quick_summary(&bag("full")).unwrap();
    let mut selection = input::select_channels(&summary, &Default::default()).unwrap();
    selection.ground_truth = Some(input::SelectedChannel {
        topic: "/odom".into(),
        kind: input::ChannelKind::Odometry,
    });
    let error = input::read_samples(&summary, &selection, &Default::default(), |_| {}).unwrap_err();
    assert!(
        matches!(error, ReadError::OdometryAsGroundTruth { ref topic, .. } if topic == "/odom"),
        "{error}"
    );
}

#[test]
fn correct_reads_every_wheel_source_and_refuses_an_empty_copy() {
    let dir = tempfile::tempdir().unwrap();
    let calibrated = umbmark(&[
        "calibrate",
        bag("full").to_str().unwrap(),
        "--robot",
        controller_toml().to_str().unwrap(),
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    common::assert_exit(&calibrated, 0);
    let report = dir.path().join("full/report.json");
    let correct = |input: &Path, robot: &Path, out: &str| {
        umbmark(&[
            "correct",
            "--calibration",
            report.to_str().unwrap(),
            input.to_str().unwrap(),
            "--robot",
            robot.to_str().unwrap(),
            "--out",
            dir.path().join(out).to_str().unwrap(),
        ])
    };
    for name in ["velocities", "odometry"] {
        let output = correct(&bag(name), &controller_toml(), name);
        common::assert_exit(&output, 0);
        let copy = dir
            .path()
            .join(format!("{name}/{name}/{name}.umbmark.mcap"));
        let summary = input::summarize(&copy).unwrap();
        let odom = summary
            .channels
            .iter()
            .find(|c| c.topic == "/umbmark/odom")
            .unwrap();
        assert!(odom.message_count > 1000, "{name}: {}", odom.message_count);
    }
    // Joints that are not in the bag: no wheel sample, no copy, exit 1.
    let robot = dir.path().join("no-joints.toml");
    let base = std::fs::read_to_string(controller_toml()).unwrap();
    std::fs::write(
        &robot,
        format!("{base}left_joint = \"nope\"\nright_joint = \"nada\"\n"),
    )
    .unwrap();
    let output = correct(&bag("velocities"), &robot, "empty");
    common::assert_exit(&output, 1);
    assert!(
        text(&output.stderr).contains("no wheel sample could be read from /joint_states"),
        "{}",
        text(&output.stderr)
    );
    assert!(
        !dir.path()
            .join("empty/velocities/velocities.umbmark.mcap")
            .exists()
    );
    // Another robot than the calibration's: said.
    let other = dir.path().join("other.toml");
    std::fs::write(&other, "wheelbase_m = 0.233\nwheel_diameter_m = 0.066\n").unwrap();
    let output = correct(&bag("velocities"), &other, "other");
    common::assert_exit(&output, 0);
    assert!(
        text(&output.stderr).contains("the calibration was made for a robot of wheelbase 0.34 m"),
        "{}",
        text(&output.stderr)
    );
}

#[test]
fn info_explains_a_husky_bag_and_a_turtlebot4_bag() {
    let info = |name: &str, robot: Option<&Path>| {
        let path = bag(name);
        let mut args = vec!["info".to_string(), path.to_str().unwrap().to_string()];
        if let Some(robot) = robot {
            args.extend(["--robot".to_string(), robot.to_str().unwrap().to_string()]);
        }
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        let output = umbmark(&args);
        common::assert_exit(&output, 0);
        text(&output.stdout)
    };
    // Four wheel joints, the controller's odometry, an EKF's, TF from odom
    // only: the wheels from the controller, and no ground truth at all.
    let husky = info("husky-like", None);
    for expected in [
        "encoders: /husky_velocity_controller/odom",
        "/joint_states (sensor_msgs/msg/JointState, cdr): passed over: 2 joint names contain \"left\"",
        "/odometry/filtered (nav_msgs/msg/Odometry, cdr): passed over: an odometry filter's output",
        "ground truth: none (no channel umbmark can use",
        "/odometry/filtered (nav_msgs/msg/Odometry, cdr): passed over: its poses are in frame \"odom\"",
        "/tf (tf2_msgs/msg/TFMessage, cdr): passed over: the chain from odom to base_link moves only by odometry links",
    ] {
        assert!(husky.contains(expected), "missing {expected:?} in\n{husky}");
    }
    // A TurtleBot 4 under nav2: the Create 3's wheel-drop joints hide the
    // wheels; AMCL before the localiser's TF chain.
    let tb4 = info("turtlebot4-like", None);
    for expected in [
        "encoders: /odom",
        "ground truth: /amcl_pose",
        "1. /amcl_pose (geometry_msgs/msg/PoseWithCovarianceStamped, cdr) [localisation; frame map]",
        "2. /tf (tf2_msgs/msg/TFMessage, cdr) [localisation; chain map -> odom, odom -> base_link]",
    ] {
        assert!(tb4.contains(expected), "missing {expected:?} in\n{tb4}");
    }
    // Naming the wheel joints makes them the wheel source.
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("tb4.toml");
    std::fs::write(
        &robot,
        "wheelbase_m = 0.233\nwheel_diameter_m = 0.072\nleft_joint = \"left_wheel_joint\"\nright_joint = \"right_wheel_joint\"\n",
    )
    .unwrap();
    let named = info("turtlebot4-like", Some(&robot));
    assert!(named.contains("encoders: /joint_states"), "{named}");
}

#[test]
fn a_tf_ground_truth_without_the_chain_says_which_links_there_are() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    let base = std::fs::read_to_string(controller_toml()).unwrap();
    std::fs::write(
        &robot,
        format!("{base}ground_truth_child_frame = \"base_footprint\"\n"),
    )
    .unwrap();
    let full = bag("full");
    let run = |args: &[&str]| {
        let mut all = vec![
            "calibrate",
            full.to_str().unwrap(),
            "--robot",
            robot.to_str().unwrap(),
            "--report-only",
            "--out",
            dir.path().to_str().unwrap(),
        ];
        all.extend(args);
        umbmark(&all)
    };
    let output = run(&["--ground-truth", "/tf"]);
    common::assert_exit(&output, 1);
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains(
            "no ground-truth pose from /tf: no chain of transforms from map to base_footprint"
        ),
        "{stderr}"
    );
    assert!(
        stderr.contains("map -> odom") && stderr.contains("odom -> base_link"),
        "{stderr}"
    );
    assert!(!stderr.contains("no cw lap"), "{stderr}");
}

#[test]
fn a_topic_named_for_a_role_it_cannot_play_is_refused_with_what_would_do() {
    let dir = tempfile::tempdir().unwrap();
    let output = umbmark(&[
        "calibrate",
        bag("full").to_str().unwrap(),
        "--robot",
        controller_toml().to_str().unwrap(),
        "--encoders",
        "/mocap/pose",
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    common::assert_exit(&output, 1);
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("/mocap/pose (geometry_msgs/msg/PoseStamped, cdr) cannot be read as the wheel-encoder channel; umbmark reads umbmark.WheelEncoders (protobuf), sensor_msgs/msg/JointState"),
        "{stderr}"
    );
}
