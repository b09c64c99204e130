//! Real square tests: the two OptiOdom sets (a real robot, OptiTrack ground
//! truth, 20 Hz encoders), converted by `fixtures/real/optiodom/make_fixtures.py`,
//! which also computes the rest-to-rest windows, return errors and UMBmark
//! figures on its own. Every run is found as one lap, whole (creep, a
//! heading correction before the first leg, ground truth that settles), and
//! agrees with that computation.

use crate::common;
use crate::common::WithLaps;
use std::path::PathBuf;

use approx::assert_abs_diff_eq;
use umbmark::calibrate::{self, CalibrateOptions, Input};

fn runs(set: &str) -> Vec<PathBuf> {
    let dir = common::fixture("real/optiodom").join(set);
    let mut runs: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "mcap"))
        .collect();
    runs.sort();
    runs
}

fn check_set(set: &str) {
    let expected = common::json(
        &common::fixture("real/optiodom")
            .join(set)
            .join("expected.json"),
    );
    let inputs: Vec<Input> = runs(set)
        .into_iter()
        .map(|path| Input { path, bumps: false })
        .collect();
    assert_eq!(inputs.len(), 6, "{set}");
    let calibration = calibrate::calibrate(&inputs, &CalibrateOptions::default()).unwrap();
    assert_eq!(common::assert_agrees(&calibration, &expected, set), 6);
    for (lap, input) in calibration.laps.iter().zip(&inputs) {
        assert_eq!(
            lap.measured.source, input.path,
            "{set}: one lap per run, in order"
        );
    }
}

#[test]
fn every_run_of_the_plain_square_set_is_one_lap_and_agrees() {
    check_set("230620202042");
}

#[test]
fn every_run_of_the_set_with_heading_corrections_is_one_lap_and_agrees() {
    check_set("231220200029");
    // Runs 2 to 4 begin with a turn on the spot of about -5 deg, which is
    // part of the lap.
    let inputs: Vec<Input> = runs("231220200029")
        .into_iter()
        .map(|path| Input { path, bumps: false })
        .collect();
    let calibration = calibrate::calibrate(&inputs, &CalibrateOptions::default()).unwrap();
    let corrections: Vec<f64> = calibration
        .laps
        .iter()
        .map(|l| l.measured.window.heading_correction_rad.to_degrees())
        .collect();
    assert!(
        corrections[1..4].iter().all(|d| (-8.0..-3.0).contains(d)),
        "{corrections:?}"
    );
}

#[test]
fn the_plain_set_gives_the_original_authors_e_d() {
    // Their MATLAB UMBmark over the same runs, first to last sample:
    // E_d 0.998895, E_b 1.007290 (published). The rest-to-rest windows hold
    // the same counts; the rest poses differ by the median of the rests.
    let inputs: Vec<Input> = runs("230620202042")
        .into_iter()
        .map(|path| Input { path, bumps: false })
        .collect();
    let f = calibrate::calibrate(&inputs, &CalibrateOptions::default())
        .unwrap()
        .u()
        .figures;
    assert_abs_diff_eq!(f.e_d, 0.998895, epsilon = 5e-7);
    assert_abs_diff_eq!(f.e_b, 1.007290, epsilon = 5e-5);
}

#[test]
fn held_out_laps_show_what_the_leave_one_out_e_max_syst_cannot() {
    for set in ["230620202042", "231220200029"] {
        let inputs: Vec<Input> = runs(set)
            .into_iter()
            .map(|path| Input { path, bumps: false })
            .collect();
        let calibration = calibrate::calibrate(&inputs, &CalibrateOptions::default()).unwrap();
        let after = calibration.u().after.figures.e_max_syst_m;
        let loo = calibration.u().after.leave_one_out.unwrap().e_max_syst_m;
        // Built on means, the leave-one-out centres of gravity are the
        // in-sample ones to first order.
        assert!(
            (loo - after).abs() < 0.001 * after,
            "{set}: {loo} against {after}"
        );
        // A held-out lap ends farther from its start than the laps the
        // correction was fitted on, and no nearer than the random floor.
        let held = calibration.u().after.held_out.unwrap();
        let in_sample = calibration
            .laps
            .iter()
            .map(|l| l.after.error.x_m.hypot(l.after.error.y_m))
            .sum::<f64>()
            / calibration.laps.len() as f64;
        assert_eq!(held.laps, 6);
        assert!(
            held.after_m > in_sample * 1.05,
            "{set}: {held:?}, in sample {in_sample}"
        );
        assert!(
            held.after_m > held.random_floor_m && held.after_m < held.before_m,
            "{set}: {held:?}"
        );
    }
}
