//! The predicted 95% ellipses of the return positions, on
//! simulated recordings with random wheel noise of the per-wheel model.

use crate::common;
use crate::common::WithLaps;
use umbmark::{odometry::WheelNoise, simulate::SimConfig};

fn noisy(seed: u64) -> SimConfig {
    SimConfig {
        e_d: 1.001,
        e_b: 1.01,
        wheel_noise_right_m: 2e-6,
        wheel_noise_left_m: 1e-6,
        ground_truth_noise_m: 0.001,
        seed,
        ..SimConfig::default()
    }
}

/// Over 80 laps of 8 recordings, between 85% and 100% of the return
/// positions fall inside their predicted 95% ellipse, and the fitted noise
/// is of the size that made the scatter. (`examples/coverage.rs` measures
/// the same over many more laps; the numbers are in ACCURACY.md.)
#[test]
fn return_positions_fall_inside_their_95_percent_ellipses() {
    let dir = tempfile::tempdir().unwrap();
    let (mut inside, mut laps) = (0, 0);
    let mut fitted: Vec<WheelNoise> = Vec::new();
    for seed in 1..=8 {
        let (_, path) = common::simulated(dir.path(), &format!("{seed}.mcap"), &noisy(seed));
        let calibration = common::calibrate(&path);
        let fit = calibration.u().wheel_noise.as_ref().expect("a noise fit");
        assert_eq!(fit.laps, 10);
        fitted.push(fit.noise);
        for lap in &calibration.laps {
            let spread = lap
                .noise
                .and_then(|n| n.spread)
                .expect("bump-free laps have a spread");
            let ellipse = lap.noise.map(|n| n.ellipse_95).expect("an ellipse");
            assert!(ellipse.semi_major_m >= ellipse.semi_minor_m && ellipse.semi_minor_m > 0.0);
            inside += usize::from(spread.inside_95);
            laps += 1;
        }
    }
    let share = inside as f64 / laps as f64;
    assert!((0.85..=1.0).contains(&share), "{inside} of {laps} inside");
    // Ten laps per recording leave the variance uncertain by about 35%;
    // the mean of eight fits is within 25% of the truth.
    let mean_sum =
        fitted.iter().map(|n| n.k_right_m + n.k_left_m).sum::<f64>() / fitted.len() as f64;
    assert!(
        (mean_sum / 3e-6 - 1.0).abs() < 0.25,
        "mean fitted k_r + k_l {mean_sum:e} m"
    );
}

/// Noise-free laps have no scatter: no noise is fitted.
#[test]
fn noise_free_laps_fit_no_noise() {
    let calibration = common::calibrate(&common::fixture("umbmark-clean.mcap"));
    let fit = calibration.u().wheel_noise.as_ref().expect("a noise fit");
    let k = fit.noise.k_right_m + fit.noise.k_left_m;
    // The clean fixture's laps differ only by where the encoder samples
    // fall along the path (micrometres): a fit below 1e-10 m is 30 000
    // times under the noise of the noisy test.
    assert!(k < 1e-10, "k_r + k_l {k:e} m");
}
