//! Laps from rest to rest. The simulator sets each lap off between two
//! encoder samples (`motion_phase`), so first and last steps hold single
//! counts, at encoder rates from 20 Hz to 1 kHz, with and without corner
//! pauses, with counters that wrap. Every lap's return error must agree to
//! 1e-9 with a second computation written here: dead reckoning over every
//! encoder sample from the last one before the wheels set off to the first
//! one after they stopped (times the simulator reports), against the true
//! poses at rest.

use crate::common;
use umbmark::{
    math::{Pose2, heading_rad, wrap_angle_rad},
    samples::EncoderSample,
    simulate::{LapMotion, SimConfig, Simulation},
};

/// The change of a count from `a` to `b`, modulo `2^bits` when they wrap.
fn tick_delta(a: i64, b: i64, bits: Option<u32>) -> i64 {
    match bits {
        Some(bits) => {
            let m = 1_i64 << bits;
            (b - a + m / 2).rem_euclid(m) - m / 2
        }
        None => b - a,
    }
}

/// Midpoint dead reckoning over `samples` from the identity pose.
fn reckon(samples: &[EncoderSample], config: &SimConfig) -> (f64, f64, f64) {
    let m_per_tick = std::f64::consts::PI * config.wheel_diameter_m / config.ticks_per_rev;
    let bits = config.counter_bits;
    let (mut x, mut y, mut th) = (0.0_f64, 0.0_f64, 0.0_f64);
    for w in samples.windows(2) {
        let dl = tick_delta(w[0].left_ticks, w[1].left_ticks, bits) as f64 * m_per_tick;
        let dr = tick_delta(w[0].right_ticks, w[1].right_ticks, bits) as f64 * m_per_tick;
        let d = 0.5 * (dl + dr);
        let dth = (dr - dl) / config.wheelbase_m;
        x += d * (th + 0.5 * dth).cos();
        y += d * (th + 0.5 * dth).sin();
        th += dth;
    }
    (x, y, th)
}

/// The return error of `lap` computed rest to rest from the simulation.
fn expected_error(encoders: &[EncoderSample], lap: &LapMotion, config: &SimConfig) -> [f64; 3] {
    let first = encoders.partition_point(|s| s.time_ns <= lap.start_ns) - 1;
    let last = encoders.partition_point(|s| s.time_ns < lap.end_ns);
    let (x, y, th) = reckon(&encoders[first..=last], config);
    let absolute: Pose2 = lap.start_in_world.inverse() * lap.end_in_world;
    [
        absolute.translation.x - x,
        absolute.translation.y - y,
        wrap_angle_rad(heading_rad(&absolute) - th),
    ]
}

fn check(name: &str, config: SimConfig) {
    let dir = tempfile::tempdir().unwrap();
    let (simulation, path) = common::simulated(dir.path(), "run.mcap", &config);
    check_recording(name, &path, &simulation, &config);
}

fn check_recording(
    name: &str,
    path: &std::path::Path,
    simulation: &Simulation,
    config: &SimConfig,
) {
    let calibration = common::calibrate(path);
    assert!(
        calibration.run.skipped.is_empty(),
        "{name}: {:?}",
        calibration.run.skipped
    );
    assert_eq!(
        calibration.laps.len(),
        simulation.lap_motion.len(),
        "{name}"
    );
    let mut single_count_ends = 0;
    for (i, (lap, motion)) in calibration
        .laps
        .iter()
        .zip(&simulation.lap_motion)
        .enumerate()
    {
        let want = expected_error(&simulation.encoders, motion, config);
        let got = [
            lap.measured.error.x_m,
            lap.measured.error.y_m,
            lap.measured.error.theta_rad,
        ];
        for (g, w) in got.iter().zip(want) {
            assert!(
                (g - w).abs() < 1e-9,
                "{name}, lap {}: {got:?}, rest to rest {want:?}",
                i + 1
            );
        }
        assert!(
            lap.measured.window.settled.start && lap.measured.window.settled.end,
            "{name} lap {}",
            i + 1
        );
        // The motion starts and stops between samples: count the laps whose
        // first or last step is a single count, the case this is about.
        let at = |t: i64| {
            simulation
                .encoders
                .partition_point(|s| s.time_ns <= t)
                .saturating_sub(1)
        };
        let (s, e) = (at(motion.start_ns), at(motion.end_ns) + 1);
        let small = |a: &EncoderSample, b: &EncoderSample| {
            let bits = config.counter_bits;
            let step = tick_delta(a.left_ticks, b.left_ticks, bits)
                .abs()
                .max(tick_delta(a.right_ticks, b.right_ticks, bits).abs());
            step == 1
        };
        let enc = &simulation.encoders;
        if small(&enc[s], &enc[s + 1]) || (e < enc.len() && small(&enc[e - 1], &enc[e])) {
            single_count_ends += 1;
        }
    }
    eprintln!(
        "{name}: {} laps agree rest to rest, {single_count_ends} with a first or last step of one count",
        calibration.laps.len()
    );
}

fn base() -> SimConfig {
    SimConfig {
        laps: "2cw,2ccw".into(),
        square_side_m: 1.5,
        e_d: 1.002,
        e_b: 0.995,
        e_s: 1.001,
        ground_truth_hz: 120.0,
        lap_pause_s: 1.0,
        ..SimConfig::default()
    }
}

#[test]
fn laps_agree_rest_to_rest_at_20_hz() {
    for phase in [0.1, 0.5, 0.93] {
        check(
            &format!("20 Hz, phase {phase}"),
            SimConfig {
                encoder_hz: 20.0,
                ground_truth_hz: 10.0,
                motion_phase: Some(phase),
                corner_pause_s: 0.5,
                ..base()
            },
        );
    }
}

#[test]
fn laps_agree_rest_to_rest_at_50_hz_without_corner_pauses_and_wrapping_counters() {
    for phase in [0.05, 0.5, 0.97] {
        check(
            &format!("50 Hz, phase {phase}"),
            SimConfig {
                encoder_hz: 50.0,
                motion_phase: Some(phase),
                counter_bits: Some(16),
                initial_ticks: 65_000,
                ..base()
            },
        );
    }
}

#[test]
fn laps_agree_rest_to_rest_at_100_hz_with_corner_pauses() {
    check(
        "100 Hz",
        SimConfig {
            encoder_hz: 100.0,
            motion_phase: Some(0.61),
            corner_pause_s: 0.4,
            start_pose: [3.0, -2.0, 2.5],
            ..base()
        },
    );
}

#[test]
fn laps_agree_rest_to_rest_at_1_khz() {
    check(
        "1 kHz",
        SimConfig {
            laps: "cw,ccw".into(),
            encoder_hz: 1000.0,
            motion_phase: Some(0.5),
            counter_bits: Some(16),
            ..base()
        },
    );
}

#[test]
fn the_phase_sets_each_lap_off_between_samples() {
    let config = SimConfig {
        encoder_hz: 50.0,
        motion_phase: Some(0.25),
        ..base()
    };
    let simulation = umbmark::simulate::simulate(&config).unwrap();
    let period_ns = 20_000_000;
    for lap in &simulation.lap_motion {
        let offset = (lap.start_ns - config.start_time_ns).rem_euclid(period_ns);
        assert_eq!(offset, period_ns / 4, "{lap:?}");
    }
    // Without a phase the laps set off on a sample.
    let simulation = umbmark::simulate::simulate(&base()).unwrap();
    let first = simulation.lap_motion[0];
    let offset = (first.start_ns - config.start_time_ns).rem_euclid(1_000_000_000 / 100);
    assert_eq!(offset, 0);
}

#[test]
fn the_committed_fixture_agrees_rest_to_rest() {
    let toml_path = common::fixture("umbmark-between-samples.toml");
    let mut file: toml::Table = std::fs::read_to_string(&toml_path)
        .unwrap()
        .parse()
        .unwrap();
    let config: SimConfig = file.remove("simulate").unwrap().try_into().unwrap();
    let simulation = umbmark::simulate::simulate(&config).unwrap();
    check_recording(
        "umbmark-between-samples.mcap",
        &common::fixture("umbmark-between-samples.mcap"),
        &simulation,
        &config,
    );
}
