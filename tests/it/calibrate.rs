//! End-to-end calibration through the library: simulated recordings in,
//! laps, return errors and UMBmark figures out.

use crate::common;
use crate::common::WithLaps;
use approx::assert_abs_diff_eq;
use umbmark::{
    calibrate::umbmark::Direction,
    diagnostics::Warning,
    math::pose2,
    simulate::{SimConfig, simulate},
};

fn directions(calibration: &umbmark::calibrate::Calibration) -> Vec<Direction> {
    calibration
        .laps
        .iter()
        .map(|l| l.measured.window.direction)
        .collect()
}

/// A noise-free simulation with E_d = 1.001, E_b = 1.01, L = 4 m,
/// b = 0.34 m gives the first test vector's centres of gravity within 0.5 mm.
#[test]
fn clean_fixture_matches_the_first_test_vector() {
    let calibration = common::calibrate(&common::fixture("umbmark-clean.mcap"));
    let f = &calibration.u().figures;
    assert_eq!((f.cw.runs, f.ccw.runs), (5, 5));
    for (got, expected) in [
        (f.cw.x_cg_m, -0.209948),
        (f.cw.y_cg_m, -0.230509),
        (f.ccw.x_cg_m, -0.031341),
        (f.ccw.y_cg_m, 0.031342),
    ] {
        assert_abs_diff_eq!(got, expected, epsilon = 0.5e-3);
    }
    assert_abs_diff_eq!(f.e_max_syst_m, 0.311789, epsilon = 0.5e-3);
    assert_abs_diff_eq!(f.e_d, 1.000949, epsilon = 2e-6);
    assert_abs_diff_eq!(f.e_b, 1.009694, epsilon = 2e-5);
}

/// On a noise-free recording with E_d = 1.001 and E_b = 1.01 the
/// after-correction E_max,syst is at least 10 times smaller than before.
#[test]
fn correction_shrinks_the_systematic_error_tenfold() {
    let calibration = common::calibrate(&common::fixture("umbmark-clean.mcap"));
    let before = calibration.u().figures.e_max_syst_m;
    let after = calibration.u().after.figures.e_max_syst_m;
    assert!(after * 10.0 <= before, "before {before} m, after {after} m");
    assert!(
        calibration.run.warnings.is_empty(),
        "{:?}",
        calibration.run.warnings
    );
    assert!(!calibration.lost_something());
}

#[test]
fn every_lap_is_found_with_its_direction_with_or_without_pauses() {
    let dir = tempfile::tempdir().unwrap();
    for (name, config) in [
        (
            "plain.mcap",
            SimConfig {
                laps: "2cw,ccw,cw,2ccw".into(),
                e_b: 1.02,
                ..SimConfig::default()
            },
        ),
        (
            "paused.mcap",
            SimConfig {
                laps: "cw,2ccw,cw".into(),
                e_d: 1.003,
                corner_pause_s: 1.5,
                lap_pause_s: 0.5,
                ..SimConfig::default()
            },
        ),
        (
            "carried.mcap",
            SimConfig {
                laps: "ccw,cw,ccw,cw".into(),
                e_b: 0.97,
                carry_back: true,
                corner_pause_s: 0.4,
                ..SimConfig::default()
            },
        ),
    ] {
        let (simulation, path) = common::simulated(dir.path(), name, &config);
        let calibration = common::calibrate(&path);
        let expected: Vec<Direction> = simulation.truth.laps.iter().map(|l| l.direction).collect();
        assert_eq!(directions(&calibration), expected, "{name}");
        assert!(
            calibration.run.skipped.is_empty(),
            "{name}: {:?}",
            calibration.run.skipped
        );
    }
}

/// Moving and rotating the whole recording in the world frame changes nothing.
#[test]
fn results_do_not_depend_on_the_world_frame() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        laps: "2cw,2ccw".into(),
        e_d: 1.002,
        e_b: 1.01,
        ground_truth_noise_m: 0.0005,
        ground_truth_noise_rad: 0.002,
        slip_per_leg: 0.001,
        ..SimConfig::default()
    };
    let (simulation, path) = common::simulated(dir.path(), "a.mcap", &config);
    let reference = common::calibrate(&path);
    let world_from_old = pose2(-12.5, 40.25, 2.3);
    let mut moved = simulation.clone();
    for sample in &mut moved.ground_truth {
        sample.pose_in_world = world_from_old * sample.pose_in_world;
    }
    let moved_path = dir.path().join("moved.mcap");
    moved.write(&moved_path).unwrap();
    let calibration = common::calibrate(&moved_path);
    assert_eq!(calibration.laps.len(), reference.laps.len());
    for (a, b) in reference.laps.iter().zip(&calibration.laps) {
        assert_abs_diff_eq!(a.measured.error.x_m, b.measured.error.x_m, epsilon = 1e-9);
        assert_abs_diff_eq!(a.measured.error.y_m, b.measured.error.y_m, epsilon = 1e-9);
        assert_abs_diff_eq!(
            a.measured.error.theta_rad,
            b.measured.error.theta_rad,
            epsilon = 1e-9
        );
    }
    assert_abs_diff_eq!(
        reference.u().figures.e_d,
        calibration.u().figures.e_d,
        epsilon = 1e-12
    );
    assert_abs_diff_eq!(
        reference.u().figures.e_b,
        calibration.u().figures.e_b,
        epsilon = 1e-12
    );
}

/// The return error is expressed in the lap-start frame: x along the first
/// leg, y to the left, whatever the start heading.
#[test]
fn return_errors_are_in_the_lap_start_frame() {
    let dir = tempfile::tempdir().unwrap();
    let mut headings = Vec::new();
    for heading in [0.0, 1.0, -2.5] {
        let config = SimConfig {
            laps: "cw,ccw".into(),
            e_b: 1.01,
            start_pose: [3.0, -4.0, heading],
            ..SimConfig::default()
        };
        let (_, path) = common::simulated(dir.path(), &format!("h{heading}.mcap"), &config);
        let calibration = common::calibrate(&path);
        headings.push(
            calibration
                .laps
                .iter()
                .map(|l| l.measured.error)
                .collect::<Vec<_>>(),
        );
    }
    for other in &headings[1..] {
        for (a, b) in headings[0].iter().zip(other) {
            assert_abs_diff_eq!(a.x_m, b.x_m, epsilon = 1e-9);
            assert_abs_diff_eq!(a.y_m, b.y_m, epsilon = 1e-9);
        }
    }
    // E_b > 1 under-turns: a cw lap ends behind and to the right of its start.
    let cw = headings[0][0];
    assert!(cw.x_m < 0.0 && cw.y_m < 0.0, "{cw:?}");
}

#[test]
fn a_missing_side_length_is_estimated_from_the_legs_and_said() {
    let dir = tempfile::tempdir().unwrap();
    let mut simulation = simulate(&SimConfig {
        laps: "cw,ccw".into(),
        square_side_m: 3.0,
        e_b: 1.01,
        ..SimConfig::default()
    })
    .unwrap();
    simulation.robot.square_side_m = None;
    let path = dir.path().join("no-side.mcap");
    simulation.write(&path).unwrap();
    let calibration = common::calibrate(&path);
    assert!(calibration.run.square_side_estimated);
    assert_abs_diff_eq!(calibration.run.square_side_m, 3.0, epsilon = 1e-3);
    assert!(
        calibration.run.warnings.iter().any(
            |w| matches!(w, Warning::SideEstimated { side_m, .. } if (side_m - 3.0).abs() < 1e-3)
        ),
        "{:?}",
        calibration.run.warnings
    );
}

#[test]
fn without_laps_a_missing_side_length_is_not_estimated_from_nothing() {
    let dir = tempfile::tempdir().unwrap();
    let mut simulation = simulate(&SimConfig {
        laps: "cw".into(),
        ..SimConfig::default()
    })
    .unwrap();
    simulation.robot.square_side_m = None;
    // Half a lap: motion, but no lap.
    let half = simulation.encoders.len() / 2;
    simulation.encoders.truncate(half);
    let path = dir.path().join("half.mcap");
    simulation.write(&path).unwrap();
    let error = umbmark::calibrate::calibrate(
        &[umbmark::calibrate::Input { path, bumps: false }],
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(error.contains("no cw lap found"), "{error}");
    assert!(
        !error.contains("NaN") && !error.contains("square_side_m is not given"),
        "{error}"
    );
}

#[test]
fn bump_runs_give_the_nonsystematic_figure_and_stay_out_of_the_systematic_one() {
    use umbmark::calibrate::{CalibrateOptions, Input, calibrate};
    let inputs = [
        Input {
            path: common::fixture("umbmark-noisy.mcap"),
            bumps: false,
        },
        Input {
            path: common::fixture("umbmark-bumps.mcap"),
            bumps: false,
        }, // its umbmark.test record says so
    ];
    let with_bumps = calibrate(&inputs, &CalibrateOptions::default()).unwrap();
    let without = common::calibrate(&common::fixture("umbmark-noisy.mcap"));
    assert_eq!(with_bumps.u().figures, without.u().figures);
    let nonsys = with_bumps.u().nonsystematic.expect("bump runs present");
    assert_eq!(nonsys.runs, 10);
    // Ten 2 mm bumps under one wheel on b = 0.34 m turn the robot by about
    // 10 * 0.002 / 0.34 rad in each direction.
    let expected = 2.0 * 10.0 * 0.002 / (1.012 * 0.34);
    assert!(
        (nonsys.e_theta_nonsys_avrg_rad - expected).abs() < 0.25 * expected,
        "{nonsys:?} vs {expected}"
    );
    assert!(without.u().nonsystematic.is_none());
}

#[test]
fn wrapping_counters_and_carrying_give_the_same_errors_as_plain_counters() {
    let dir = tempfile::tempdir().unwrap();
    let base = SimConfig {
        laps: "cw,ccw".into(),
        e_d: 1.002,
        carry_back: true,
        ..SimConfig::default()
    };
    let (_, plain) = common::simulated(dir.path(), "plain.mcap", &base);
    let (_, wrapped) = common::simulated(
        dir.path(),
        "wrapped.mcap",
        &SimConfig {
            counter_bits: Some(12),
            initial_ticks: 4000,
            ..base.clone()
        },
    );
    let (a, b) = (common::calibrate(&plain), common::calibrate(&wrapped));
    assert_eq!(a.laps.len(), 2);
    for (x, y) in a.laps.iter().zip(&b.laps) {
        assert_abs_diff_eq!(x.measured.error.x_m, y.measured.error.x_m, epsilon = 1e-12);
        assert_abs_diff_eq!(
            x.measured.error.theta_rad,
            y.measured.error.theta_rad,
            epsilon = 1e-12
        );
    }
}
