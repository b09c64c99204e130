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
