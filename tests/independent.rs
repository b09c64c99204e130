//! Recordings written by an independent simulator and MCAP writer
//! (`fixtures/independent/make_recordings.py`: Python `mcap` and `protobuf`,
//! a closed-loop robot): every lap is found with its direction, the lap
//! errors agree with the script's own rest-to-rest computation to 1e-9 m and 1e-9 rad,
//! and E_d, E_b agree to 1e-9. One recording sets each motion off and stops
//! it between encoder samples.

mod common;

use approx::assert_abs_diff_eq;
use umbmark::umbmark::Direction;

#[test]
fn laps_and_figures_agree_with_the_independent_computation() {
    let dir = common::fixture("independent");
    let mut checked = 0;
    for name in [
        "independent-chunked",
        "independent-unindexed",
        "independent-between-samples",
    ] {
        let expected: serde_json::Value = serde_json::from_slice(
            &std::fs::read(dir.join(format!("{name}.expected.json"))).unwrap(),
        )
        .unwrap();
        let calibration = common::calibrate(&dir.join(format!("{name}.mcap")));
        assert!(
            calibration.skipped.is_empty(),
            "{name}: {:?}",
            calibration.skipped
        );
        let laps = expected["laps"].as_array().unwrap();
        assert_eq!(calibration.laps.len(), laps.len(), "{name}");
        for (lap, want) in calibration.laps.iter().zip(laps) {
            let direction = match want["direction"].as_str().unwrap() {
                "cw" => Direction::Cw,
                _ => Direction::Ccw,
            };
            assert_eq!(lap.window.direction, direction, "{name}");
            assert_eq!(
                lap.window.start_time_ns,
                want["start_time_ns"].as_i64().unwrap(),
                "{name}"
            );
            assert_eq!(
                lap.window.end_time_ns,
                want["end_time_ns"].as_i64().unwrap(),
                "{name}"
            );
            let e = &want["error"];
            assert_abs_diff_eq!(lap.error.x_m, e["x_m"].as_f64().unwrap(), epsilon = 1e-9);
            assert_abs_diff_eq!(lap.error.y_m, e["y_m"].as_f64().unwrap(), epsilon = 1e-9);
            assert_abs_diff_eq!(
                lap.error.theta_rad,
                e["theta_rad"].as_f64().unwrap(),
                epsilon = 1e-9
            );
            checked += 1;
        }
        let u = &expected["umbmark"];
        let f = &calibration.figures;
        assert_abs_diff_eq!(f.e_d, u["e_d"].as_f64().unwrap(), epsilon = 1e-9);
        assert_abs_diff_eq!(f.e_b, u["e_b"].as_f64().unwrap(), epsilon = 1e-9);
        assert_abs_diff_eq!(
            f.alpha_deg,
            u["alpha_deg"].as_f64().unwrap(),
            epsilon = 1e-9
        );
        assert_abs_diff_eq!(f.beta_deg, u["beta_deg"].as_f64().unwrap(), epsilon = 1e-9);
        assert_abs_diff_eq!(
            f.e_max_syst_m,
            u["e_max_syst_m"].as_f64().unwrap(),
            epsilon = 1e-9
        );
    }
    assert_eq!(checked, 20);
}

/// Issue 9: the exact calibration recovers the true errors the independent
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
