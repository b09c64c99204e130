//! Recordings written by an independent simulator and MCAP writer
//! (`fixtures/independent/make_recordings.py`: Python `mcap` and `protobuf`,
//! a closed-loop robot): every lap is found with its direction, the lap
//! errors agree with the script's own rest-to-rest computation to 1e-9 m and 1e-9 rad,
//! and E_d, E_b agree to 1e-9. One recording sets each motion off and stops
//! it between encoder samples.

use crate::common;
use crate::common::WithLaps;
use approx::assert_abs_diff_eq;

#[test]
fn laps_and_figures_agree_with_the_independent_computation() {
    let dir = common::fixture("independent");
    let mut checked = 0;
    for name in [
        "independent-chunked",
        "independent-unindexed",
        "independent-between-samples",
    ] {
        let expected = common::json(&dir.join(format!("{name}.expected.json")));
        let calibration = common::calibrate(&dir.join(format!("{name}.mcap")));
        checked += common::assert_agrees(&calibration, &expected, name);
    }
    assert_eq!(checked, 20);
}

/// The exact calibration recovers the true errors the independent
/// simulator drove with (its parameters; it has no scale error) within 1%,
/// from recordings whose truth was integrated in 1 ms steps by other code.
#[test]
fn exact_calibration_recovers_the_independent_simulators_errors() {
    let dir = common::fixture("independent");
    for name in [
        "independent-chunked",
        "independent-unindexed",
        "independent-between-samples",
    ] {
        let expected: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dir.join(format!("{name}.expected.json"))).unwrap(),
        )
        .unwrap();
        let truth = &expected["parameters"];
        let calibration = common::calibrate(&dir.join(format!("{name}.mcap")));
        let exact = calibration
            .u()
            .exact
            .as_ref()
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        let e = exact.fit.errors;
        for (what, fitted, true_value) in [
            ("E_d", e.e_d, truth["e_d"].as_f64().unwrap()),
            ("E_b", e.e_b, truth["e_b"].as_f64().unwrap()),
        ] {
            let relative = (fitted - 1.0) / (true_value - 1.0) - 1.0;
            assert!(
                relative.abs() < 0.01,
                "{name}: {what} - 1 off by {relative:e}"
            );
        }
        assert_abs_diff_eq!(e.e_s, 1.0, epsilon = 1e-4);
    }
}

/// Ordinary driving from the independent simulator (open-loop manoeuvres
/// integrated in 1 ms steps, slip on each, a motion-capture body off the
/// axle, ground-truth noise): no laps, so no UMBmark, and the drive-wide
/// calibration finds the errors it drove with and the body's place.
#[test]
fn the_drive_wide_calibration_recovers_the_independent_drive() {
    let dir = common::fixture("independent");
    let expected: serde_json::Value = serde_json::from_slice(
        &std::fs::read(dir.join("independent-drive.expected.json")).unwrap(),
    )
    .unwrap();
    let truth = &expected["parameters"];
    let calibration = common::calibrate(&dir.join("independent-drive.mcap"));
    assert!(calibration.umbmark.is_err());
    let drive = calibration
        .drive
        .as_ref()
        .expect("a drive-wide calibration");
    let (e, se) = (drive.errors, drive.standard_errors);
    let offset: Vec<f64> = truth["truth_offset"]
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap())
        .collect();
    let (f, fse) = (drive.frame, drive.frame_standard_errors);
    for (what, fitted, se, true_value) in [
        ("E_d", e.e_d, se.e_d, truth["e_d"].as_f64().unwrap()),
        ("E_b", e.e_b, se.e_b, truth["e_b"].as_f64().unwrap()),
        ("E_s", e.e_s, se.e_s, truth["e_s"].as_f64().unwrap()),
        ("frame x", f.x_m, fse.x_m, offset[0]),
        ("frame y", f.y_m, fse.y_m, offset[1]),
        ("frame yaw", f.yaw_rad, fse.yaw_rad, offset[2]),
        // The Python writer stamps both channels on one clock.
        (
            "clock offset",
            drive.clock.offset_s.unwrap(),
            drive.clock.standard_error_s.unwrap(),
            0.0,
        ),
    ] {
        assert!(
            (fitted - true_value).abs() < 4.0 * se,
            "{what}: {fitted} ± {se} against {true_value}"
        );
    }
    for (what, fitted, true_value) in [
        ("E_d", e.e_d, truth["e_d"].as_f64().unwrap()),
        ("E_b", e.e_b, truth["e_b"].as_f64().unwrap()),
        ("E_s", e.e_s, truth["e_s"].as_f64().unwrap()),
    ] {
        assert!(
            (fitted / true_value - 1.0).abs() < 0.004,
            "{what}: {fitted} against {true_value}"
        );
    }
    let holdout = &drive.holdout;
    assert!(holdout.after_m.unwrap() < 0.5 * holdout.before_m.unwrap());
}
