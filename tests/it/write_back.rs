//! The MCAP copies `calibrate` and `correct` write. (The independent check
//! of their content, with the Python readers and `pymcap-cli doctor`, is
//! `tests/python/check_written.py`, run by `.ci/python-checks`.)

use crate::common;
use crate::common::WithLaps;
use crate::common::umbmark;

use std::{collections::BTreeMap, path::Path};

use umbmark::input;

fn topics(path: &Path) -> BTreeMap<String, u64> {
    input::summarize(path)
        .unwrap()
        .channels
        .into_iter()
        .map(|c| (c.topic, c.message_count))
        .collect()
}

#[test]
fn calibrate_writes_the_input_plus_the_new_channels_byte_identically_each_time() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture("umbmark-clean.mcap");
    let mut outputs = Vec::new();
    for run in ["a", "b"] {
        let out = dir.path().join(run);
        let output = common::calibrate_into(&fixture, &out);
        common::assert_exit(&output, 0);
        outputs.push(out.join("umbmark-clean/umbmark-clean.umbmark.mcap"));
    }
    assert_eq!(
        std::fs::read(&outputs[0]).unwrap(),
        std::fs::read(&outputs[1]).unwrap()
    );
    let input = topics(&fixture);
    let written = topics(&outputs[0]);
    for (topic, count) in &input {
        assert_eq!(written.get(topic), Some(count), "{topic}");
    }
    let encoders = input["/wheel_encoders"];
    assert_eq!(written["/umbmark/odometry/raw"], encoders); // 50 Hz < 100 Hz
    assert_eq!(written["/umbmark/odometry/corrected"], encoders);
    assert_eq!(written["/umbmark/laps"], 11); // ten laps and the centres of gravity
    assert_eq!(written["/umbmark/calibration"], 1);
    let summary = input::summarize(&outputs[0]).unwrap();
    assert!(summary.metadata_record("umbmark.calibration").is_some());
    assert!(summary.metadata_record("umbmark.robot").is_some());
    assert_eq!(summary.attachments[0].name, "umbmark-report.json");
    assert_eq!(summary.attachments[0].media_type, "application/json");
    // No temporary files are left beside the outputs.
    let leftovers: Vec<_> = std::fs::read_dir(outputs[0].parent().unwrap())
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".partial"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn the_odometry_rate_is_capped_but_every_lap_start_and_end_is_kept() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture("umbmark-clean.mcap");
    let out = dir.path();
    let output = umbmark(&[
        "calibrate",
        fixture.to_str().unwrap(),
        "--odometry-hz",
        "5",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0));
    let written = out.join("umbmark-clean/umbmark-clean.umbmark.mcap");
    let count = topics(&written)["/umbmark/odometry/raw"];
    let summary = input::summarize(&fixture).unwrap();
    let span_s = (summary.end_time_ns.unwrap() - summary.start_time_ns.unwrap()) as f64 * 1e-9;
    // 5 Hz over the span, plus the 20 lap starts and ends.
    assert!(
        count as f64 <= span_s * 5.0 + 21.0 + 1.0,
        "{count} messages over {span_s} s"
    );
    assert!(count as f64 >= span_s * 5.0 * 0.9, "{count}");
}

#[test]
fn report_only_writes_no_recording() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture("umbmark-clean.mcap");
    let output = umbmark(&[
        "calibrate",
        fixture.to_str().unwrap(),
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0));
    let mut files: Vec<_> = std::fs::read_dir(dir.path().join("umbmark-clean"))
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    files.sort();
    assert_eq!(
        files,
        [
            "controller-exact.yaml",
            "controller.yaml",
            "drive-errors.svg",
            "paths.svg",
            "report.json",
            "report.md",
            "return-errors.svg",
            "run.json"
        ]
    );
}

#[test]
fn correct_applies_an_earlier_calibration_to_another_recording() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let calibrated = umbmark(&[
        "calibrate",
        common::fixture("umbmark-noisy.mcap").to_str().unwrap(),
        "--report-only",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert_eq!(calibrated.status.code(), Some(0));
    let report = out.join("umbmark-noisy/report.json");
    let target = common::fixture("umbmark-bumps.mcap");
    let output = umbmark(&[
        "correct",
        "--calibration",
        report.to_str().unwrap(),
        target.to_str().unwrap(),
        "--out",
        out.join("corrected").to_str().unwrap(),
    ]);
    common::assert_exit(&output, 0);
    let written = out.join("corrected/umbmark-bumps/umbmark-bumps.umbmark.mcap");
    let t = topics(&written);
    assert_eq!(t["/umbmark/odometry/raw"], t["/wheel_encoders"]);
    assert_eq!(t["/umbmark/odometry/corrected"], t["/wheel_encoders"]);
    assert!(!t.contains_key("/umbmark/laps"));
    // A file that is not a report is refused with its name.
    let bad = umbmark(&[
        "correct",
        "--calibration",
        target.to_str().unwrap(),
        target.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("umbmark-bumps.mcap"));

    // `--exact` applies the exact calibration instead, a report
    // without one is refused with its reason.
    let exact = umbmark(&[
        "correct",
        "--exact",
        "--calibration",
        report.to_str().unwrap(),
        target.to_str().unwrap(),
        "--out",
        out.join("exact").to_str().unwrap(),
    ]);
    assert_eq!(exact.status.code(), Some(0));
    let exact_written = out.join("exact/umbmark-bumps/umbmark-bumps.umbmark.mcap");
    assert_ne!(
        std::fs::read(&exact_written).unwrap(),
        std::fs::read(&written).unwrap()
    );
    let mut json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
    json["exact"] = serde_json::json!({ "refused": "laps in one direction only (cw)" });
    let refused = out.join("refused.json");
    std::fs::write(&refused, json.to_string()).unwrap();
    let none = umbmark(&[
        "correct",
        "--exact",
        "--calibration",
        refused.to_str().unwrap(),
        target.to_str().unwrap(),
        "--out",
        out.join("none").to_str().unwrap(),
    ]);
    assert_eq!(none.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&none.stderr);
    assert!(
        stderr.contains("no exact calibration") && stderr.contains("one direction only"),
        "{stderr}"
    );
    assert!(
        !out.join("none").exists() || std::fs::read_dir(out.join("none")).unwrap().count() == 0
    );
}

#[test]
fn a_written_copy_calibrates_like_its_input() {
    let dir = tempfile::tempdir().unwrap();
    let fixture = common::fixture("umbmark-carried.mcap");
    let output = common::calibrate_into(&fixture, dir.path());
    assert_eq!(output.status.code(), Some(0));
    let copy = dir
        .path()
        .join("umbmark-carried/umbmark-carried.umbmark.mcap");
    let (a, b) = (common::calibrate(&fixture), common::calibrate(&copy));
    assert_eq!(a.u().figures, b.u().figures);
    assert_eq!(a.correction(), b.correction());
}

#[test]
fn the_foxglove_layout_shows_the_channels_umbmark_writes() {
    let text =
        std::fs::read_to_string(common::root().join("foxglove/umbmark.layout.json")).unwrap();
    let layout: serde_json::Value = serde_json::from_str(&text).unwrap();
    let panels = layout["configById"].as_object().unwrap();
    let three_d = panels
        .iter()
        .find(|(id, _)| id.starts_with("3D!"))
        .expect("a 3D panel")
        .1;
    for topic in [
        umbmark::output::annotated::LAPS_TOPIC,
        umbmark::output::annotated::RAW_ODOMETRY_TOPIC,
        umbmark::output::annotated::CORRECTED_ODOMETRY_TOPIC,
    ] {
        assert_eq!(three_d["topics"][topic]["visible"], true, "{topic}");
    }
    let plotted: Vec<&str> = panels
        .iter()
        .filter(|(id, _)| id.starts_with("Plot!"))
        .flat_map(|(_, p)| {
            p["paths"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v["value"].as_str().unwrap())
        })
        .collect();
    for topic in [
        umbmark::output::annotated::RAW_ODOMETRY_TOPIC,
        umbmark::output::annotated::CORRECTED_ODOMETRY_TOPIC,
    ] {
        assert!(
            plotted
                .iter()
                .any(|p| p.starts_with(&format!("{topic}.pose.position.x"))),
            "{topic}"
        );
    }
    let raw = panels
        .iter()
        .find(|(id, _)| id.starts_with("RawMessages!"))
        .expect("a Raw Messages panel")
        .1;
    assert_eq!(
        raw["topicPath"],
        umbmark::output::annotated::CALIBRATION_TOPIC
    );
}

/// The written odometry is re-anchored at each lap's rest-to-rest start, so
/// at the lap's end it stands where the lap's own dead reckoning ends; the
/// scene marks the rest poses. Laps set off between encoder samples, as
/// they do on real robots.
#[test]
fn the_written_odometry_is_anchored_at_each_laps_rest_to_rest_start() {
    use umbmark::{
        calibrate::{self, CalibrateOptions, Input},
        math::{Pose2, pose2},
        samples::Sample,
        simulate::SimConfig,
    };
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        laps: "cw,ccw".into(),
        square_side_m: 1.5,
        e_d: 1.003,
        e_b: 0.99,
        encoder_hz: 50.0,
        motion_phase: Some(0.5),
        start_pose: [2.0, 1.0, 0.4],
        ..SimConfig::default()
    };
    let (_, path) = common::simulated(dir.path(), "run.mcap", &config);
    let calibration = calibrate::calibrate(
        &[Input {
            path: path.clone(),
            bumps: false,
        }],
        &CalibrateOptions::default(),
    )
    .unwrap();
    let out = dir.path().join("out");
    let output = common::calibrate_into(&path, &out);
    common::assert_exit(&output, 0);
    let written = out.join("run/run.umbmark.mcap");
    let summary = input::quick_summary(&written).unwrap();
    // umbmark's odometry is never chosen as a ground truth: it is read here
    // by a selection made by hand.
    let mut selection = input::select_channels(&summary, &input::SelectOptions::default()).unwrap();
    selection.ground_truth = Some(input::SelectedChannel {
        topic: "/umbmark/odometry/raw".into(),
        kind: input::ChannelKind::PoseInFrame,
    });
    let mut raw: Vec<(i64, Pose2)> = Vec::new();
    input::read_samples(&summary, &selection, &Default::default(), |sample| {
        if let Sample::Pose(p) = sample {
            raw.push((p.time_ns, p.pose_in_world));
        }
    })
    .unwrap();
    assert_eq!(calibration.laps.len(), 2);
    for lap in &calibration.laps {
        let at = |t: i64| raw.iter().find(|(time, _)| *time == t).map(|(_, p)| *p);
        let start = at(lap.measured.window.start_time_ns).expect("a pose at the lap's start");
        assert!(
            (start.translation.vector - lap.measured.start_in_world.translation.vector).norm()
                < 1e-9,
            "{start} {}",
            lap.measured.start_in_world
        );
        let absolute = lap.measured.absolute_in_lap;
        let calculated = pose2(
            absolute.translation.x - lap.measured.error.x_m,
            absolute.translation.y - lap.measured.error.y_m,
            absolute.rotation.angle() - lap.measured.error.theta_rad,
        );
        let end = at(lap.measured.window.end_time_ns).expect("a pose at the lap's end");
        let want = lap.measured.start_in_world * calculated;
        assert!(
            (end.translation.vector - want.translation.vector).norm() < 1e-9,
            "{end} {want}"
        );
    }
}

/// `correct` plans its inputs as `calibrate` does: a folder is searched for
/// recordings, each written to its own folder.
#[test]
fn correct_takes_folders_as_calibrate_does() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path();
    let set = common::fixture("real/optiodom/230620202042");
    let calibrated = umbmark(&[
        "calibrate",
        set.to_str().unwrap(),
        "--group",
        "set",
        "--report-only",
        "--out",
        out.to_str().unwrap(),
    ]);
    common::assert_exit(&calibrated, 0);
    let output = umbmark(&[
        "correct",
        "--calibration",
        out.join("set/report.json").to_str().unwrap(),
        set.to_str().unwrap(),
        "--out",
        out.join("corrected").to_str().unwrap(),
    ]);
    common::assert_exit(&output, 0);
    for run in 1..=6 {
        let copy = out.join(format!("corrected/run-{run:02}/run-{run:02}.umbmark.mcap"));
        assert!(copy.is_file(), "{}", copy.display());
        assert!(topics(&copy)["/umbmark/odometry/corrected"] > 1000);
    }
    let empty = out.join("empty");
    std::fs::create_dir(&empty).unwrap();
    let output = umbmark(&[
        "correct",
        "--calibration",
        out.join("set/report.json").to_str().unwrap(),
        empty.to_str().unwrap(),
        "--out",
        out.join("none").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        common::text(&output.stderr).contains("empty"),
        "{}",
        common::text(&output.stderr)
    );
}
