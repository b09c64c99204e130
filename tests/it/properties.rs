//! Property tests of the math: results invariant under moving or
//! rotating the recording in the world; E_d, E_b of 1 for error-free
//! motion; corrections compose as the method says; cleaning undoes any
//! shuffle within its window.

use crate::common;
use crate::common::WithLaps;
use proptest::prelude::*;
use umbmark::{
    calibrate::umbmark::Correction,
    calibrate::umbmark::return_error,
    input::clean::{CleanOptions, EncoderCleaner},
    math::{heading_rad, pose2},
    samples::EncoderSample,
    simulate::SimConfig,
};

proptest! {
    #[test]
    fn return_errors_do_not_depend_on_the_world_frame(
        (sx, sy, sh) in (-50.0..50.0f64, -50.0..50.0f64, -3.1..3.1f64),
        (ex, ey, eh) in (-5.0..5.0f64, -5.0..5.0f64, -3.1..3.1f64),
        (cx, cy, ch) in (-0.5..0.5f64, -0.5..0.5f64, -0.3..0.3f64),
        (wx, wy, wh) in (-1e3..1e3f64, -1e3..1e3f64, -3.0..3.0f64),
    ) {
        let (start, end) = (pose2(sx, sy, sh), pose2(ex, ey, eh));
        let calculated = pose2(cx, cy, ch);
        let world_from_old = pose2(wx, wy, wh);
        let before = return_error(&(start.inverse() * end), &calculated, heading_rad(&calculated));
        let moved = (world_from_old * start).inverse() * (world_from_old * end);
        let after = return_error(&moved, &calculated, heading_rad(&calculated));
        prop_assert!((before.x_m - after.x_m).abs() < 1e-9);
        prop_assert!((before.y_m - after.y_m).abs() < 1e-9);
        prop_assert!((before.theta_rad - after.theta_rad).abs() < 1e-9);
    }

    #[test]
    fn corrections_compose_multiplicatively(
        e_d1 in 0.99..1.01f64, e_b1 in 0.95..1.05f64,
        e_d2 in 0.99..1.01f64, e_b2 in 0.95..1.05f64,
        b in 0.1..1.0f64, d in 0.05..0.5f64,
    ) {
        let first = Correction::from_errors(e_d1, e_b1, b, d);
        let second = first.then(e_d2, e_b2);
        prop_assert!((second.e_d() - e_d1 * e_d2).abs() < 1e-12);
        prop_assert!((second.wheelbase_m - b * e_b1 * e_b2).abs() < 1e-12);
        prop_assert!((0.5 * (second.left_wheel_diameter_m + second.right_wheel_diameter_m) - d).abs() < 1e-12);
        prop_assert!((second.c_l * d - second.left_wheel_diameter_m).abs() < 1e-12);
    }

    #[test]
    fn cleaning_undoes_any_shuffle_within_its_window(
        swaps in proptest::collection::vec((0usize..200, 1usize..5), 0..40),
    ) {
        let ordered: Vec<EncoderSample> = (0..200)
            .map(|i| EncoderSample { time_ns: i * 10_000_000, left_ticks: 7 * i, right_ticks: 5 * i })
            .collect();
        let mut shuffled = ordered.clone();
        for (at, by) in swaps {
            let other = (at + by).min(199);
            shuffled.swap(at, other);
        }
        let mut cleaner = EncoderCleaner::new(CleanOptions::new(1e-4, None));
        let mut out: Vec<_> = shuffled.iter().flat_map(|s| cleaner.push(*s)).collect();
        let (rest, stats) = cleaner.finish();
        out.extend(rest);
        prop_assert_eq!(out, ordered);
        prop_assert!(!stats.lost_something());
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 6, ..ProptestConfig::default() })]

    /// Error-free motion (with the simulator's tick quantisation only) gives
    /// E_d and E_b of 1, whatever the robot.
    #[test]
    fn error_free_motion_gives_e_d_and_e_b_of_one(
        b in 0.2..0.8f64,
        d in 0.08..0.3f64,
        side in 1.0..5.0f64,
        corner_pause_s in prop_oneof![Just(0.0), 0.3..1.0f64],
        seed in 0u64..1000,
    ) {
        let dir = tempfile::tempdir().unwrap();
        let config = SimConfig {
            laps: "cw,ccw".into(),
            wheelbase_m: b,
            wheel_diameter_m: d,
            square_side_m: side,
            corner_pause_s,
            seed,
            ..SimConfig::default()
        };
        let (_, path) = common::simulated(dir.path(), "free.mcap", &config);
        let calibration = common::calibrate(&path);
        prop_assert_eq!(calibration.laps.len(), 2);
        prop_assert!((calibration.u().figures.e_d - 1.0).abs() < 1e-4, "E_d {}", calibration.u().figures.e_d);
        prop_assert!((calibration.u().figures.e_b - 1.0).abs() < 1e-4, "E_b {}", calibration.u().figures.e_b);
        prop_assert!(calibration.u().figures.e_max_syst_m < 1e-3);
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// The exact fit and the noise fit take any laps (random ticks,
    /// random ground truth, repeated times) without panicking; whatever the
    /// exact fit returns is finite.
    #[test]
    fn the_exact_and_noise_fits_take_any_laps(
        laps in proptest::collection::vec(
            (
                any::<bool>(),
                proptest::collection::vec((0i64..5, -300i64..300, -300i64..300), 0..40),
                proptest::collection::vec((0i64..5, -5.0..5.0f64, -5.0..5.0f64, -3.1..3.1f64), 0..30),
            ),
            0..6,
        ),
    ) {
        use umbmark::{
            calibrate::exact::{self, ExactOptions, LapTrack, WheelErrors},
            odometry::{OdometryParams, integrate_uncertain},
            calibrate::umbmark::{Direction, ReturnError},
            calibrate::uncertainty::{LapScatter, fit_wheel_noise},
        };
        let robot = SimConfig::default();
        let robot = umbmark::simulate::simulate(&SimConfig { laps: "cw".into(), ..robot })
            .unwrap()
            .robot;
        let nominal = OdometryParams::nominal(&robot);
        let mut tracks = Vec::new();
        let mut scatter = Vec::new();
        for (cw, steps, truth) in &laps {
            let (mut t, mut l, mut r) = (0, 0, 0);
            let encoders: Vec<EncoderSample> = steps
                .iter()
                .map(|&(dt, dl, dr)| {
                    (t, l, r) = (t + dt * 10_000_000, l + dl, r + dr);
                    EncoderSample { time_ns: t, left_ticks: l, right_ticks: r }
                })
                .collect();
            let mut t = 0;
            let truth: Vec<_> = truth
                .iter()
                .map(|&(dt, x, y, h)| {
                    t += dt * 10_000_000;
                    (t, pose2(x, y, h))
                })
                .collect();
            let direction = if *cw { Direction::Cw } else { Direction::Ccw };
            let track = LapTrack::new(direction, &encoders, &truth, nominal, &ExactOptions::default());
            let (end, turn, basis) = integrate_uncertain(nominal, &encoders, 0.02);
            scatter.push(LapScatter {
                direction,
                error: ReturnError { x_m: end.translation.x, y_m: end.translation.y, theta_rad: turn },
                basis,
            });
            tracks.push(track);
        }
        if let Ok(fit) = exact::fit(&robot, &tracks, WheelErrors::NONE, &ExactOptions::default()) {
            let e = fit.errors;
            prop_assert!(e.e_d.is_finite() && e.e_b.is_finite() && e.e_s.is_finite());
            prop_assert_eq!(fit.leave_one_out.len(), tracks.len());
        }
        if let Some(fit) = fit_wheel_noise(&scatter) {
            prop_assert!(fit.noise.k_right_m >= 0.0 && fit.noise.k_left_m >= 0.0);
            prop_assert!((0.0..=1.0).contains(&fit.share_inside_95));
        }
    }
}
