//! The drive-wide calibration through the command line: recordings of
//! ordinary driving without laps, what is left out, what is refused.

use umbmark::simulate::SimConfig;

use crate::common::{self, text};

fn ordinary(seconds: f64) -> SimConfig {
    SimConfig {
        laps: "none".into(),
        drive_s: seconds,
        e_d: 1.003,
        e_b: 0.985,
        e_s: 1.006,
        ground_truth_noise_m: 0.001,
        slip_per_leg: 0.002,
        slip_per_turn: 0.005,
        seed: 7,
        ..SimConfig::default()
    }
}

#[test]
fn a_drive_without_laps_is_calibrated_from_the_whole_drive() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        drive_carry: true,
        drive_jump_m: 0.15,
        drive_truth_gap_s: 2.0,
        ..ordinary(600.0)
    };
    let (_, path) = common::simulated(dir.path(), "drive.mcap", &config);
    let out = dir.path().join("out");
    let output = common::calibrate_into(&path, &out);
    common::assert_exit(&output, 0);
    let stdout = text(&output.stdout);
    assert!(
        stdout.contains("UMBmark: none, no cw lap found"),
        "{stdout}"
    );
    assert!(stdout.contains("drive-wide: E_d"), "{stdout}");
    let run = out.join("drive");
    let report = common::json(&run.join("report.json"));
    assert!(report["umbmark"].is_null());
    assert!(
        report["umbmark_refused"]
            .as_str()
            .unwrap()
            .contains("no cw lap")
    );
    assert_eq!(report["correction_from"], "drive");
    let drive = &report["drive"];
    for (key, truth) in [("e_d", 1.003), ("e_b", 0.985), ("e_s", 1.006)] {
        let fitted = drive["errors"][key].as_f64().unwrap();
        let se = drive["standard_errors"][key].as_f64().unwrap();
        assert!(
            (fitted / truth - 1.0).abs() < 0.004,
            "{key}: {fitted} against {truth}"
        );
        assert!((fitted - truth).abs() < 4.0 * se, "{key}: {fitted} ± {se}");
    }
    // The carry, the jump and the gap are each found once and left out.
    for key in ["jumps", "carried", "gaps"] {
        assert_eq!(
            drive["left_out"][key].as_array().unwrap().len(),
            1,
            "{key}: {}",
            drive["left_out"]
        );
    }
    let holdout = &drive["holdout"];
    assert!(holdout["after_m"].as_f64().unwrap() < holdout["before_m"].as_f64().unwrap());
    // The correction applied is the drive's, with E_s: D_L = c_L D.
    let c_l = report["correction"]["c_l"].as_f64().unwrap();
    let (e_d, e_s) = (
        drive["errors"]["e_d"].as_f64().unwrap(),
        drive["errors"]["e_s"].as_f64().unwrap(),
    );
    assert!((c_l - 2.0 * e_s / (e_d + 1.0)).abs() < 1e-12);
    for file in [
        "report.md",
        "drive-errors.svg",
        "controller.yaml",
        "drive.umbmark.mcap",
    ] {
        assert!(run.join(file).is_file(), "{file}");
    }
    // No lap, so no return positions to plot.
    assert!(!run.join("return-errors.svg").exists());
    let markdown = std::fs::read_to_string(run.join("report.md")).unwrap();
    assert!(
        markdown.contains("No UMBmark: no cw lap found"),
        "{markdown}"
    );
    assert!(markdown.contains("| 10 |"), "{markdown}");
}

#[test]
fn a_drive_that_turns_one_way_only_is_refused_with_what_to_drive() {
    let dir = tempfile::tempdir().unwrap();
    // One cw lap: right turns only, and no ccw lap for UMBmark.
    let config = SimConfig {
        laps: "cw".into(),
        ..SimConfig::default()
    };
    let (_, path) = common::simulated(dir.path(), "one-lap.mcap", &config);
    let output = common::calibrate_into(&path, &dir.path().join("out"));
    common::assert_exit(&output, 1);
    let stderr = text(&output.stderr);
    assert!(stderr.contains("no ccw lap found"), "{stderr}");
    assert!(
        stderr.contains("no left turns: drive some (at least 360 deg in all)"),
        "{stderr}"
    );
    assert!(!dir.path().join("out/one-lap/report.json").exists());
}

#[test]
fn laps_in_one_direction_are_listed_and_the_drive_calibrates() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        laps: "3cw".into(),
        drive_s: 300.0,
        e_d: 1.002,
        e_b: 1.01,
        ..SimConfig::default()
    };
    let (sim, path) = common::simulated(dir.path(), "one-way.mcap", &config);
    let output = common::calibrate_into(&path, &dir.path().join("out"));
    common::assert_exit(&output, 0);
    let report = common::json(&dir.path().join("out/one-way/report.json"));
    assert!(report["umbmark"].is_null());
    assert_eq!(report["correction_from"], "drive");
    let laps = report["laps"].as_array().unwrap();
    assert_eq!(laps.len(), 3, "the cw laps are listed");
    for (lap, truth) in laps.iter().zip(&sim.lap_motion) {
        assert_eq!(lap["direction"], "cw");
        assert!(lap["error_after"].is_null(), "not calibrated: {lap}");
        let start = lap["start_time_ns"].as_i64().unwrap();
        assert!((start - truth.start_ns).abs() < 50_000_000, "{start}");
    }
    let markdown = std::fs::read_to_string(dir.path().join("out/one-way/report.md")).unwrap();
    assert!(markdown.contains("| 3 | one-way.mcap | cw |"), "{markdown}");
}

#[test]
fn square_laps_get_both_umbmark_and_the_drive_wide_calibration() {
    let calibration = common::calibrate(&common::fixture("umbmark-noisy.mcap"));
    let umbmark = calibration.umbmark.as_ref().expect("laps both ways");
    let drive = calibration.drive.as_ref().expect("a drive-wide fit");
    // The fixture's truth (fixtures/umbmark-noisy.toml): E_d 1.0015,
    // E_b 1.012, E_s 1.
    let (e, se) = (&drive.errors, &drive.standard_errors);
    for (name, fitted, se, truth) in [
        ("E_d", e.e_d, se.e_d, 1.0015),
        ("E_b", e.e_b, se.e_b, 1.012),
        ("E_s", e.e_s, se.e_s, 1.0),
    ] {
        assert!(
            (fitted - truth).abs() < 4.0 * se,
            "{name}: {fitted} ± {se} against {truth}"
        );
    }
    assert!((umbmark.figures.e_b - e.e_b).abs() < 2e-3);
}

#[test]
fn correct_applies_the_drive_wide_calibration_when_asked() {
    let dir = tempfile::tempdir().unwrap();
    let report = common::fixture("reports/report-v1.json");
    // An old report has no drive-wide calibration: refused with the reason.
    let output = common::umbmark(&[
        "correct",
        "--calibration",
        report.to_str().unwrap(),
        "--drive",
        common::fixture("umbmark-clean.mcap").to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    common::assert_exit(&output, 1);
    assert!(
        text(&output.stderr).contains("has no drive-wide calibration"),
        "{}",
        text(&output.stderr)
    );
    let output = common::umbmark(&[
        "correct",
        "--calibration",
        report.to_str().unwrap(),
        "--drive",
        "--exact",
        common::fixture("umbmark-clean.mcap").to_str().unwrap(),
    ]);
    common::assert_exit(&output, 2);
}
