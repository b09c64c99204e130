//! The exact calibration of the whole laps, next to UMBmark's, on
//! simulated recordings whose true errors are known.

use crate::common;
use crate::common::WithLaps;
use umbmark::{calibrate::figures_with, simulate::SimConfig};

/// Noise-free laps: E_d - 1, E_b - 1 and E_s - 1 each within 1% of the
/// truth (UMBmark's small-angle formulas miss them by several percent and
/// cannot see E_s at all).
#[test]
fn noise_free_recordings_give_the_true_errors() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        e_d: 1.001,
        e_b: 1.01,
        e_s: 0.995,
        ..SimConfig::default()
    };
    let (_, path) = common::simulated(dir.path(), "noise-free.mcap", &config);
    let calibration = common::calibrate(&path);
    let exact = calibration.u().exact.as_ref().expect("an exact fit");
    let e = exact.fit.errors;
    for (name, fitted, truth) in [
        ("E_d", e.e_d, config.e_d),
        ("E_b", e.e_b, config.e_b),
        ("E_s", e.e_s, config.e_s),
    ] {
        let relative = (fitted - 1.0) / (truth - 1.0) - 1.0;
        assert!(relative.abs() < 0.01, "{name} - 1 off by {relative:e}");
    }
    // The corrected odometry closes the laps to well under a millimetre,
    // in sample and out of sample.
    assert!(exact.figures_after.e_max_syst_m < 1e-3);
    assert!(exact.figures_loo.e_max_syst_m < 1e-3);
    // The standard errors are small but not zero (the laps differ by where
    // the samples fall).
    let se = exact.fit.standard_errors;
    assert!(se.e_d > 0.0 && se.e_d < 1e-5 && se.e_b < 1e-4 && se.e_s < 1e-4);
}

/// With slip and motion-capture noise, each correction is fitted on one
/// recording and judged on a fresh one of the same robot: the exact
/// calibration's E_max,syst is no worse than UMBmark's, on average over
/// three pairs. (`examples/exact_vs_umbmark.rs` measures more pairs and
/// noise models; the numbers are in ACCURACY.md.)
#[test]
fn out_of_sample_the_exact_calibration_is_no_worse_than_umbmark() {
    let dir = tempfile::tempdir().unwrap();
    let noisy = |seed| SimConfig {
        e_d: 1.0015,
        e_b: 1.012,
        ground_truth_noise_m: 0.0003,
        ground_truth_noise_rad: 0.001,
        slip_per_leg: 0.0005,
        slip_per_turn: 0.002,
        seed,
        ..SimConfig::default()
    };
    let (mut umbmark_m, mut exact_m) = (0.0, 0.0);
    for pair in 0..3 {
        let run = |seed| {
            let (_, path) = common::simulated(dir.path(), &format!("{seed}.mcap"), &noisy(seed));
            common::calibrate(&path)
        };
        let (fitted, judged) = (run(2 * pair + 1), run(2 * pair + 2));
        let exact = fitted.u().exact.as_ref().expect("an exact fit");
        umbmark_m += figures_with(&judged, fitted.corrected_params())
            .unwrap()
            .e_max_syst_m;
        exact_m += figures_with(&judged, exact.fit.errors.odometry(&fitted.run.robot))
            .unwrap()
            .e_max_syst_m;
    }
    assert!(
        exact_m <= umbmark_m,
        "mean out-of-sample E_max,syst: exact {:.1} mm, UMBmark {:.1} mm",
        exact_m / 3.0 * 1e3,
        umbmark_m / 3.0 * 1e3
    );
}
