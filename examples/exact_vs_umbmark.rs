//! Compares the exact calibration with UMBmark's out of sample: each
//! correction is fitted on one simulated recording (5 cw + 5 ccw laps) and
//! judged on the next one, a fresh recording of the same robot.
//!
//! `cargo run --release --example exact_vs_umbmark -- [pairs] [noise] [e_s]`
//! where noise is `slip` (per-leg and per-turn slip and motion-capture noise,
//! as the noisy fixture), `wheel` (random wheel noise of the per-wheel model)
//! or `none`; `e_s` is the true scale error (default 0.997; UMBmark
//! assumes 1).

use umbmark::{
    calibrate::{self, CalibrateOptions, Calibration, Input},
    odometry::OdometryParams,
    simulate::{SimConfig, simulate},
};

fn config(noise: &str, e_s: f64, seed: u64) -> SimConfig {
    let base = SimConfig {
        e_d: 1.0015,
        e_b: 1.012,
        e_s,
        seed,
        ..SimConfig::default()
    };
    match noise {
        "slip" => SimConfig {
            ground_truth_noise_m: 0.0003,
            ground_truth_noise_rad: 0.001,
            slip_per_leg: 0.0005,
            slip_per_turn: 0.002,
            ..base
        },
        "wheel" => SimConfig {
            wheel_noise_right_m: 2e-6,
            wheel_noise_left_m: 1e-6,
            ground_truth_noise_m: 0.001,
            ..base
        },
        "none" => base,
        other => panic!("unknown noise {other:?}: slip, wheel or none"),
    }
}

/// E_max,syst of `judged`'s laps dead-reckoned with `params`.
fn e_max_syst(judged: &Calibration, params: OdometryParams) -> f64 {
    calibrate::figures_with(judged, params)
        .expect("laps read back")
        .e_max_syst_m
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let pairs: u64 = args.first().map_or(50, |a| a.parse().expect("pairs"));
    let noise = args.get(1).map_or("slip", String::as_str);
    let e_s: f64 = args.get(2).map_or(0.997, |a| a.parse().expect("e_s"));
    let dir = tempfile::tempdir().expect("temp dir");
    let run = |seed: u64| {
        let simulation = simulate(&config(noise, e_s, seed)).expect("valid config");
        let path = dir.path().join(format!("{seed}.mcap"));
        simulation.write(&path).expect("written");
        calibrate::calibrate(
            &[Input { path, bumps: false }],
            &CalibrateOptions::default(),
        )
        .expect("calibrated")
    };
    let truth = config(noise, e_s, 0);
    let (mut umbmark_sum, mut exact_sum, mut exact_better) = (0.0, 0.0, 0);
    let mut worst_relative = [0.0_f64; 3];
    // E_s - 1 = 0 has no relative error; its absolute error is shown then.
    for pair in 0..pairs {
        let fitted = run(2 * pair + 1);
        let judged = run(2 * pair + 2);
        let exact = fitted
            .umbmark
            .as_ref()
            .expect("UMBmark")
            .exact
            .as_ref()
            .expect("an exact fit");
        let umbmark_m = e_max_syst(&judged, fitted.corrected_params());
        let exact_m = e_max_syst(&judged, exact.fit.errors.odometry(&fitted.run.robot));
        umbmark_sum += umbmark_m;
        exact_sum += exact_m;
        exact_better += usize::from(exact_m <= umbmark_m);
        let e = exact.fit.errors;
        for (worst, (fitted, true_value)) in worst_relative.iter_mut().zip([
            (e.e_d, truth.e_d),
            (e.e_b, truth.e_b),
            (e.e_s, truth.e_s),
        ]) {
            let error = if true_value == 1.0 {
                fitted - 1.0
            } else {
                (fitted - 1.0) / (true_value - 1.0) - 1.0
            };
            *worst = worst.max(error.abs());
        }
    }
    let n = pairs as f64;
    println!(
        "{pairs} pairs, noise {noise}, E_s {e_s}: out-of-sample E_max,syst mean UMBmark {:.2} mm, exact {:.2} mm; exact no worse in {exact_better} of {pairs}",
        umbmark_sum / n * 1e3,
        exact_sum / n * 1e3
    );
    println!(
        "exact fit, worst relative error of E_d - 1, E_b - 1, E_s - 1 (absolute when the true value is 1): {:.2}%, {:.2}%, {:.2}%",
        worst_relative[0] * 100.0,
        worst_relative[1] * 100.0,
        worst_relative[2] * 100.0
    );
}
