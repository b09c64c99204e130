//! The `umbmark` binary: commands, files, exit codes.

use crate::common;
use crate::common::{text, umbmark};

use std::{path::Path, process::Command};

#[test]
fn calibrate_writes_the_report_with_the_documented_keys() {
    let out = tempfile::tempdir().unwrap();
    let fixture = common::fixture("umbmark-noisy.mcap");
    let output = common::calibrate_into(&fixture, out.path());
    common::assert_exit(&output, 0);
    let stdout = text(&output.stdout);
    assert!(stdout.contains("E_max,syst"), "{stdout}");
    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.path().join("umbmark-noisy/report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["schema_version"], 3);
    for key in [
        "input",
        "robot",
        "laps",
        "skipped",
        "umbmark",
        "correction",
        "after_correction",
        "nonsystematic",
        "drive",
    ] {
        assert!(report.get(key).is_some(), "missing {key}");
    }
    assert_eq!(report["correction_from"], "umbmark");
    // The square test is a drive too: its drive-wide calibration.
    for key in ["e_d", "e_b", "e_s"] {
        assert!(
            report["drive"]["errors"][key].is_number(),
            "drive.errors.{key}"
        );
    }
    assert!(report["drive"]["holdout"]["after_m"].is_number());
    for key in [
        "wheelbase_m",
        "wheel_diameter_m",
        "ticks_per_rev",
        "square_side_m",
    ] {
        assert!(report["robot"][key].is_number(), "robot.{key}");
    }
    let lap = &report["laps"][0];
    for key in [
        "index",
        "direction",
        "bumps",
        "start_time_ns",
        "end_time_ns",
    ] {
        assert!(lap.get(key).is_some(), "laps[0].{key}");
    }
    for key in ["x_m", "y_m", "theta_rad"] {
        assert!(lap["error"][key].is_number(), "laps[0].error.{key}");
    }
    let u = &report["umbmark"];
    for direction in ["cw", "ccw"] {
        for key in ["runs", "x_cg_m", "y_cg_m", "r_cg_m", "theta_avg_rad"] {
            assert!(u[direction][key].is_number(), "umbmark.{direction}.{key}");
        }
    }
    for key in [
        "e_max_syst_m",
        "alpha_deg",
        "beta_deg",
        "alpha_y_deg",
        "beta_y_deg",
        "radius_m",
        "e_d",
        "e_b",
    ] {
        assert!(u[key].is_number(), "umbmark.{key}");
    }
    assert!(["A", "B", "A+B"].contains(&u["error_type"].as_str().unwrap()));
    for key in [
        "wheelbase_m",
        "left_wheel_diameter_m",
        "right_wheel_diameter_m",
        "c_l",
        "c_r",
    ] {
        assert!(report["correction"][key].is_number(), "correction.{key}");
    }
    assert!(report["after_correction"]["e_max_syst_m"].is_number());
    assert!(report["nonsystematic"].is_null());
}

#[test]
fn calibrate_with_bumps_reports_the_nonsystematic_figure() {
    let out = tempfile::tempdir().unwrap();
    let output = umbmark(&[
        "calibrate",
        common::fixture("umbmark-noisy.mcap").to_str().unwrap(),
        "--bumps",
        common::fixture("umbmark-bumps.mcap").to_str().unwrap(),
        "--out",
        out.path().to_str().unwrap(),
    ]);
    common::assert_exit(&output, 0);
    let report: serde_json::Value = serde_json::from_slice(
        &std::fs::read(out.path().join("umbmark-noisy/report.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(report["nonsystematic"]["runs"], 10);
    assert!(
        report["nonsystematic"]["e_theta_nonsys_avrg_rad"]
            .as_f64()
            .unwrap()
            > 0.0
    );
    assert_eq!(report["laps"].as_array().unwrap().len(), 20);
}

#[test]
fn usage_errors_exit_2_and_bad_files_exit_1() {
    assert_eq!(umbmark(&["calibrate"]).status.code(), Some(2));
    assert_eq!(umbmark(&["frobnicate"]).status.code(), Some(2));
    let dir = tempfile::tempdir().unwrap();
    let not_mcap = dir.path().join("notes.mcap");
    std::fs::write(&not_mcap, b"hello, this is not an MCAP file").unwrap();
    let empty = dir.path().join("empty.mcap");
    std::fs::write(&empty, b"").unwrap();
    for (path, expected) in [
        (&not_mcap, "is not an MCAP file"),
        (&empty, "the file is empty"),
    ] {
        let output = common::calibrate_into(path, dir.path());
        assert_eq!(output.status.code(), Some(1));
        let stderr = text(&output.stderr);
        assert!(
            stderr.contains(expected) && stderr.contains(path.to_str().unwrap()),
            "{stderr}"
        );
    }
    let output = umbmark(&["info", not_mcap.to_str().unwrap()]);
    assert_eq!(output.status.code(), Some(1));
}

#[test]
fn bad_parameters_name_the_key_and_the_file() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    std::fs::write(&robot, "wheelbase_m = 0\n").unwrap();
    let output = umbmark(&[
        "calibrate",
        common::fixture("umbmark-clean.mcap").to_str().unwrap(),
        "--robot",
        robot.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("wheelbase_m") && stderr.contains("robot.toml"),
        "{stderr}"
    );
    only_the_failure_is_recorded(&dir.path().join("umbmark-clean"));
}

/// A run that failed leaves its record (`run.json`, which says why) and
/// nothing else.
fn only_the_failure_is_recorded(folder: &std::path::Path) {
    let files: Vec<_> = std::fs::read_dir(folder)
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert_eq!(files, ["run.json"], "{}", folder.display());
    let record = crate::common::json(&folder.join("run.json"));
    assert_eq!(record["row"]["status"], "failed", "{record}");
}

#[test]
fn info_shows_channels_metadata_and_the_channels_used() {
    let output = umbmark(&[
        "info",
        common::fixture("umbmark-clean.mcap").to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0));
    let stdout = text(&output.stdout);
    for expected in [
        "/wheel_encoders  umbmark.WheelEncoders [protobuf]  protobuf",
        "/ground_truth  foxglove.PoseInFrame [protobuf]  protobuf",
        "50.00 Hz",
        "20.00 Hz",
        "umbmark.robot: square_side_m, ticks_per_rev, wheel_diameter_m, wheelbase_m",
        "umbmark.truth",
        "encoders: /wheel_encoders",
        "ground truth: /ground_truth",
    ] {
        assert!(
            stdout.contains(expected),
            "missing {expected:?} in\n{stdout}"
        );
    }
}

/// `umbmark info` takes folders as `calibrate` does, gives plain JSON fields,
/// and keeps an entry, with the error, for a path it cannot read.
#[test]
fn info_searches_folders_and_keeps_an_entry_for_what_it_cannot_read() {
    let folder = common::fixture("real/optiodom/231220200029");
    let missing = common::root().join("no-such-recording.mcap");
    let output = umbmark(&[
        "info",
        "--json",
        folder.to_str().unwrap(),
        missing.to_str().unwrap(),
    ]);
    common::assert_exit(&output, 1);
    let info: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    let entries = info.as_array().unwrap();
    assert_eq!(entries.len(), 7, "six runs and the missing file");
    for entry in &entries[..6] {
        assert_eq!(entry["encoders"], "/wheels");
        assert_eq!(entry["ground_truth"], "/mocap");
        assert!(entry["encoders_reason"].is_null());
    }
    assert!(
        entries[0]["path"]
            .as_str()
            .unwrap()
            .ends_with("run-01.mcap")
    );
    assert_eq!(entries[6]["path"], missing.to_str().unwrap());
    assert!(
        entries[6]["error"]
            .as_str()
            .unwrap()
            .contains("no-such-recording.mcap"),
        "{}",
        entries[6]
    );
    assert!(text(&output.stderr).contains("no-such-recording.mcap"));
}

/// `umbmark info` reads every layout another MCAP writer produces, and
/// `calibrate` refuses each of them (no encoder channel) with exit 1.
#[test]
fn info_reads_every_layout_variant_and_calibrate_refuses_them() {
    let Some(dir) = common::variants_dir() else {
        return;
    };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    files.sort();
    assert_eq!(files.len(), 168, "variants in {}", dir.display());
    let out = tempfile::tempdir().unwrap();
    for path in &files {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        let output = umbmark(&["info", "--json", path.to_str().unwrap()]);
        assert_eq!(
            output.status.code(),
            Some(0),
            "{name}: {}",
            text(&output.stderr)
        );
        let info: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
        let summary = &info[0]["summary"];
        let expected_messages = match name.split('-').next().unwrap() {
            "empty" => 0,
            "one" => 1,
            _ => 13,
        };
        assert_eq!(summary["message_count"], expected_messages, "{name}");
        if name.starts_with("mixed") {
            assert_eq!(
                summary["attachments"].as_array().unwrap().len(),
                1,
                "{name}"
            );
            assert_eq!(summary["metadata"].as_array().unwrap().len(), 1, "{name}");
            assert_eq!(summary["channels"].as_array().unwrap().len(), 2, "{name}");
        }
        let output = common::calibrate_into(path, out.path());
        assert_eq!(output.status.code(), Some(1), "{name}");
        let stderr = text(&output.stderr);
        assert!(
            stderr.contains("no wheel-encoder channel")
                && stderr.contains(&name)
                && stderr.contains("umbmark reads umbmark.WheelEncoders (protobuf), sensor_msgs/msg/JointState (cdr"),
            "{name}: {stderr}"
        );
        assert_eq!(stderr.lines().count(), 1, "{name}: one line: {stderr}");
    }
}

/// Every fixture regenerates byte for byte from the command in fixtures/README.md.
#[test]
fn fixtures_regenerate_byte_identically() {
    let dir = tempfile::tempdir().unwrap();
    let mut checked = 0;
    for entry in std::fs::read_dir(common::root().join("fixtures")).unwrap() {
        let config = entry.unwrap().path();
        if config.extension().is_none_or(|e| e != "toml") {
            continue;
        }
        let committed = config.with_extension("mcap");
        let fresh = dir.path().join(committed.file_name().unwrap());
        // The recording is named after its configuration file.
        let output = umbmark(&[
            "simulate",
            "--config",
            config.to_str().unwrap(),
            "--out",
            dir.path().to_str().unwrap(),
        ]);
        common::assert_exit(&output, 0);
        assert!(
            same_bytes(&committed, &fresh),
            "{} differs from a fresh run",
            committed.display()
        );
        assert!(std::fs::metadata(&committed).unwrap().len() < 2_000_000);
        checked += 1;
    }
    assert!(checked >= 3, "fixtures checked: {checked}");
}

fn same_bytes(a: &Path, b: &Path) -> bool {
    std::fs::read(a).unwrap() == std::fs::read(b).unwrap()
}

#[test]
fn simulate_prints_the_truth_as_json() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().to_str().unwrap();
    let output = umbmark(&[
        "simulate", "--out", out, "--name", "s", "--laps", "cw,ccw", "--e-b", "1.02",
    ]);
    assert_eq!(output.status.code(), Some(0));
    assert!(dir.path().join("s.mcap").is_file());
    let printed: serde_json::Value = serde_json::from_slice(&output.stdout).unwrap();
    assert_eq!(printed["truth"]["e_b"], 1.02);
    assert_eq!(printed["truth"]["laps"].as_array().unwrap().len(), 2);
    let bad = umbmark(&["simulate", "--out", out, "--laps", "sideways"]);
    assert_eq!(bad.status.code(), Some(1));
    // One configuration file for every subcommand: simulate reads its
    // [simulate] table, and a table no subcommand reads is an error.
    let config = dir.path().join("both.toml");
    std::fs::write(
        &config,
        "[check]\nmax_ed_deviation = 0.1\n[simulate]\nlaps = \"cw\"\n",
    )
    .unwrap();
    let both = umbmark(&[
        "simulate",
        "--out",
        out,
        "--config",
        config.to_str().unwrap(),
    ]);
    common::assert_exit(&both, 0);
    let printed: serde_json::Value = serde_json::from_slice(&both.stdout).unwrap();
    assert_eq!(printed["truth"]["laps"].as_array().unwrap().len(), 1);
    assert!(dir.path().join("both.mcap").is_file());
    std::fs::write(&config, "[simulat]\nlaps = \"cw\"\n").unwrap();
    let typo = umbmark(&[
        "simulate",
        "--out",
        out,
        "--config",
        config.to_str().unwrap(),
    ]);
    assert_eq!(typo.status.code(), Some(1));
    assert!(
        text(&typo.stderr).contains("\"simulat\""),
        "{}",
        text(&typo.stderr)
    );
}

fn write_cut(
    dir: &Path,
    name: &str,
    config: &umbmark::simulate::SimConfig,
    keep: f64,
) -> std::path::PathBuf {
    let mut simulation = umbmark::simulate::simulate(config).unwrap();
    let (first, last) = (
        simulation.encoders[0].time_ns,
        simulation.encoders.last().unwrap().time_ns,
    );
    let cut = first + ((last - first) as f64 * keep) as i64;
    simulation.encoders.retain(|s| s.time_ns <= cut);
    simulation.ground_truth.retain(|s| s.time_ns <= cut);
    let path = dir.join(name);
    simulation.write(&path).unwrap();
    path
}

#[test]
fn a_stretch_that_is_not_a_lap_gives_exit_3_and_is_listed() {
    let dir = tempfile::tempdir().unwrap();
    let config = umbmark::simulate::SimConfig {
        laps: "2cw,2ccw".into(),
        e_b: 1.01,
        ..Default::default()
    };
    // Stop the recording in the middle of the last lap.
    let path = write_cut(dir.path(), "cut.mcap", &config, 0.9);
    let output = common::calibrate_into(&path, dir.path());
    common::assert_exit(&output, 3);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("cut/report.json")).unwrap())
            .unwrap();
    assert_eq!(report["laps"].as_array().unwrap().len(), 3);
    let skipped = report["skipped"].as_array().unwrap();
    assert_eq!(skipped.len(), 1);
    assert_eq!(skipped[0]["reason"]["code"], "ends_in_motion");
    let reason = skipped[0]["reason"]["message"].as_str().unwrap();
    assert!(reason.contains("before the lap is complete"), "{reason}");
    // Exit 3 says why on stderr.
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("1 stretch of motion skipped") && stderr.contains(reason),
        "{stderr}"
    );
    assert!(!text(&output.stdout).contains("warning"));
    assert!(skipped[0]["input"].as_str().unwrap().ends_with("cut.mcap"));
    let warnings = report["warnings"].as_array().unwrap();
    assert!(
        warnings.iter().any(|w| w["code"] == "few_laps"
            && w["message"].as_str().unwrap().contains("only 1 ccw lap (")),
        "{warnings:?}"
    );
}

#[test]
fn a_direction_without_laps_is_an_error() {
    let dir = tempfile::tempdir().unwrap();
    let config = umbmark::simulate::SimConfig {
        laps: "2cw".into(),
        ..Default::default()
    };
    let (_, path) = common::simulated(dir.path(), "cw-only.mcap", &config);
    let output = common::calibrate_into(&path, dir.path());
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("no ccw lap found") && stderr.contains("cw-only.mcap"),
        "{stderr}"
    );
    only_the_failure_is_recorded(&dir.path().join("cw-only"));
}

#[test]
fn the_report_does_not_depend_on_the_scheduling() {
    let dir = tempfile::tempdir().unwrap();
    let inputs = [
        common::fixture("umbmark-noisy.mcap"),
        common::fixture("umbmark-clean.mcap"),
    ];
    let mut reports = Vec::new();
    for threads in ["1", "2", "7"] {
        let out = dir.path().join(threads);
        let output = Command::new(env!("CARGO_BIN_EXE_umbmark"))
            .env("RAYON_NUM_THREADS", threads)
            .args([
                "calibrate",
                inputs[0].to_str().unwrap(),
                inputs[1].to_str().unwrap(),
            ])
            .args([
                "--bumps",
                common::fixture("umbmark-bumps.mcap").to_str().unwrap(),
            ])
            .args(["--out", out.to_str().unwrap()])
            .output()
            .unwrap();
        common::assert_exit(&output, 0);
        reports.push((
            std::fs::read(out.join("umbmark-noisy/report.json")).unwrap(),
            std::fs::read(out.join("umbmark-clean/report.json")).unwrap(),
            text(&output.stdout).replace(out.to_str().unwrap(), "OUT"),
        ));
    }
    assert!(reports.windows(2).all(|w| w[0] == w[1]));
}
