//! Measures how well the predicted 95% ellipses of the return positions
//! cover the laps of simulated recordings with random wheel noise.
//!
//! `cargo run --release --example coverage -- [runs] [k_right_m] [k_left_m]`
//!
//! Each run is a fresh recording (5 cw + 5 ccw laps, its own seed). Two
//! shares are printed: in-sample (each run's laps against the ellipses fitted
//! on that run, about its own centres of gravity) and held-out (each run's
//! laps against the previous run's fit: its centres of gravity and its wheel
//! noise, the ellipse widened by `1 + 1/n` for the uncertainty of a centre
//! of gravity of n laps).

use nalgebra::Vector2;
use umbmark::{
    calibrate::umbmark::{Direction, DirectionFigures},
    calibrate::uncertainty::CHI2_2DOF_95,
    calibrate::{self, CalibrateOptions, Calibration, Input},
    odometry::position_block,
    simulate::{SimConfig, simulate},
};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let runs: u64 = args.first().map_or(100, |a| a.parse().expect("runs"));
    let k_right: f64 = args.get(1).map_or(2e-6, |a| a.parse().expect("k_right_m"));
    let k_left: f64 = args.get(2).map_or(1e-6, |a| a.parse().expect("k_left_m"));
    let dir = tempfile::tempdir().expect("temp dir");
    let mut in_sample = (0, 0);
    let mut held_out = (0, 0);
    let mut fitted_sum = Vec::new();
    let mut right_share = Vec::new();
    let mut previous: Option<Calibration> = None;
    for seed in 1..=runs {
        let config = SimConfig {
            e_d: 1.001,
            e_b: 1.01,
            wheel_noise_right_m: k_right,
            wheel_noise_left_m: k_left,
            ground_truth_noise_m: 0.001,
            seed,
            ..SimConfig::default()
        };
        let simulation = simulate(&config).expect("valid config");
        let path = dir.path().join(format!("run-{seed}.mcap"));
        simulation.write(&path).expect("written");
        let calibration = calibrate::calibrate(
            &[Input { path, bumps: false }],
            &CalibrateOptions::default(),
        )
        .expect("calibrated");
        let fit = calibration
            .umbmark
            .as_ref()
            .expect("UMBmark")
            .wheel_noise
            .as_ref()
            .expect("a noise fit");
        fitted_sum.push(fit.noise.k_right_m + fit.noise.k_left_m);
        right_share.push(fit.noise.k_right_m / (fit.noise.k_right_m + fit.noise.k_left_m));
        for lap in &calibration.laps {
            let spread = lap
                .noise
                .and_then(|n| n.spread)
                .expect("bump-free laps have a spread");
            in_sample.0 += usize::from(spread.inside_95);
            in_sample.1 += 1;
        }
        if let Some(before) = &previous {
            let noise = before
                .umbmark
                .as_ref()
                .expect("UMBmark")
                .wheel_noise
                .as_ref()
                .expect("a noise fit")
                .noise;
            for lap in &calibration.laps {
                let cg: &DirectionFigures = match lap.measured.window.direction {
                    Direction::Cw => &before.umbmark.as_ref().expect("UMBmark").figures.cw,
                    Direction::Ccw => &before.umbmark.as_ref().expect("UMBmark").figures.ccw,
                };
                let r = Vector2::new(
                    lap.measured.error.x_m - cg.x_cg_m,
                    lap.measured.error.y_m - cg.y_cg_m,
                );
                let basis = lap.after.noise_basis;
                let covariance =
                    position_block(&basis.covariance(noise)) * (1.0 + 1.0 / cg.runs as f64);
                let inverse = covariance.try_inverse().expect("invertible");
                let d2 = (r.transpose() * inverse * r)[0];
                held_out.0 += usize::from(d2 <= CHI2_2DOF_95);
                held_out.1 += 1;
            }
        }
        previous = Some(calibration);
    }
    fitted_sum.sort_by(f64::total_cmp);
    right_share.sort_by(f64::total_cmp);
    let quartile = |q: usize| right_share[(right_share.len() - 1) * q / 4];
    let share = |(inside, all): (usize, usize)| inside as f64 / all as f64 * 100.0;
    println!(
        "{runs} runs, k_r {k_right:e} m, k_l {k_left:e} m; fitted k_r + k_l: median {:.3e} m (true {:.3e})",
        fitted_sum[fitted_sum.len() / 2],
        k_right + k_left
    );
    println!(
        "share of the fitted noise on the right wheel: quartiles {:.2}, {:.2}, {:.2} (true {:.2})",
        quartile(1),
        quartile(2),
        quartile(3),
        k_right / (k_right + k_left)
    );
    println!(
        "inside their 95% ellipse: in-sample {:.1}% of {} laps, held-out {:.1}% of {} laps",
        share(in_sample),
        in_sample.1,
        share(held_out),
        held_out.1
    );
}
