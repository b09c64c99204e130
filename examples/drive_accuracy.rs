//! Measures the drive-wide calibration on simulated ordinary driving: how
//! close `E_d`, `E_b`, `E_s` come to the truth, and how often the truth
//! lies within 2 and 4 of the reported standard errors.
//!
//! `cargo run --release --example drive_accuracy -- [drives] [seconds] [first_seed] [clock_offset_s]`
//!
//! With a clock offset, the ground truth stamped t shows the robot at the
//! encoders' t + offset, and the offset the fit found is judged as well.
//!
//! Each drive is its own seed: its true errors are drawn at random (E_d
//! within 1 +- 0.005, E_b within 1 +- 0.03, E_s within 1 +- 0.01), and so
//! is the driving (straights, arcs, turns on the spot, stops). Two
//! conditions: noise-free, and with 1 mm of ground-truth noise (0.5 mrad
//! in heading) and slip on every straight, arc and turn (0.2% and 0.5%
//! of each wheel's travel). Printed: the worst relative error of each
//! parameter per condition, and for the noisy drives the share of
//! parameters within 2 and within 4 standard errors of the truth.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Uniform};
use rayon::prelude::*;
use umbmark::{
    calibrate::drive::{self, DriveData, DriveOptions},
    calibrate::exact::WheelErrors,
    simulate::{SimConfig, simulate},
};

/// One drive's relative errors and their ratios to the standard errors.
struct Outcome {
    relative: [f64; 3],
    z: [f64; 3],
    /// The clock offset found, its standard error, and whether it was used.
    clock: Option<(f64, f64, bool)>,
}

fn run(seed: u64, seconds: f64, noisy: bool, clock_offset_s: f64) -> Outcome {
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5eed);
    let around = |width: f64, rng: &mut ChaCha8Rng| {
        Uniform::new(1.0 - width, 1.0 + width)
            .expect("a range")
            .sample(rng)
    };
    let truth = [
        around(0.005, &mut rng),
        around(0.03, &mut rng),
        around(0.01, &mut rng),
    ];
    let mut config = SimConfig {
        laps: "none".into(),
        drive_s: seconds,
        e_d: truth[0],
        e_b: truth[1],
        e_s: truth[2],
        seed,
        truth_clock_offset_s: clock_offset_s,
        ..SimConfig::default()
    };
    if noisy {
        config.ground_truth_noise_m = 0.001;
        config.ground_truth_noise_rad = 0.0005;
        config.slip_per_leg = 0.002;
        config.slip_per_turn = 0.005;
    }
    let sim = simulate(&config).expect("a valid configuration");
    let data = DriveData::new(sim.encoders, sim.ground_truth);
    let fit = drive::calibrate(
        &sim.robot,
        &[data],
        WheelErrors::NONE,
        &DriveOptions::default(),
    )
    .expect("a drive-wide calibration");
    let e = [fit.errors.e_d, fit.errors.e_b, fit.errors.e_s];
    let se = [
        fit.standard_errors.e_d,
        fit.standard_errors.e_b,
        fit.standard_errors.e_s,
    ];
    Outcome {
        relative: [0, 1, 2].map(|k| e[k] / truth[k] - 1.0),
        z: [0, 1, 2].map(|k| (e[k] - truth[k]) / se[k]),
        clock: fit
            .clock
            .offset_s
            .zip(fit.clock.standard_error_s)
            .map(|(offset, se)| (offset, se, fit.clock.used)),
    }
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let drives: u64 = args.first().map_or(100, |a| a.parse().expect("drives"));
    let seconds: f64 = args.get(1).map_or(600.0, |a| a.parse().expect("seconds"));
    let first: u64 = args.get(2).map_or(1000, |a| a.parse().expect("first seed"));
    let clock_offset_s: f64 = args
        .get(3)
        .map_or(0.0, |a| a.parse().expect("clock offset"));
    let names = ["E_d", "E_b", "E_s"];
    for noisy in [false, true] {
        let outcomes: Vec<Outcome> = (first..first + drives)
            .into_par_iter()
            .map(|seed| run(seed, seconds, noisy, clock_offset_s))
            .collect();
        println!(
            "{} drives of {seconds} s{}, {}:",
            drives,
            if clock_offset_s != 0.0 {
                format!(", clock offset {:.0} ms", clock_offset_s * 1e3)
            } else {
                String::new()
            },
            if noisy {
                "1 mm / 0.5 mrad ground-truth noise, slip 0.2% (legs, arcs) and 0.5% (turns)"
            } else {
                "noise-free"
            }
        );
        for (k, name) in names.iter().enumerate() {
            let worst = outcomes
                .iter()
                .map(|o| o.relative[k].abs())
                .fold(0.0, f64::max);
            let within = |limit: f64| {
                outcomes.iter().filter(|o| o.z[k].abs() <= limit).count() as f64
                    / outcomes.len() as f64
            };
            let worst_z = outcomes.iter().map(|o| o.z[k].abs()).fold(0.0, f64::max);
            let n = outcomes.len() as f64;
            let mean_z = outcomes.iter().map(|o| o.z[k]).sum::<f64>() / n;
            let sd_z = (outcomes
                .iter()
                .map(|o| (o.z[k] - mean_z).powi(2))
                .sum::<f64>()
                / (n - 1.0))
                .sqrt();
            println!(
                "  {name}: worst relative error {:.4}%; truth within 2 SE {:.1}%, within 4 SE {:.1}% (worst {:.2} SE); error over SE: mean {:+.2}, sd {:.2}",
                worst * 100.0,
                within(2.0) * 100.0,
                within(4.0) * 100.0,
                worst_z,
                mean_z,
                sd_z
            );
        }
        clock_line(&outcomes, clock_offset_s);
    }
}

/// How the clock offsets found compare with the truth.
fn clock_line(outcomes: &[Outcome], truth_s: f64) {
    let found: Vec<(f64, f64, bool)> = outcomes.iter().filter_map(|o| o.clock).collect();
    if found.is_empty() {
        println!("  clock offset: not estimated");
        return;
    }
    let z: Vec<f64> = found.iter().map(|(f, se, _)| (f - truth_s) / se).collect();
    let within = |limit: f64| z.iter().filter(|z| z.abs() <= limit).count() as f64 / z.len() as f64;
    let worst_ms = found
        .iter()
        .map(|(f, _, _)| (f - truth_s).abs() * 1e3)
        .fold(0.0, f64::max);
    let median_se_ms = {
        let mut se: Vec<f64> = found.iter().map(|(_, se, _)| se * 1e3).collect();
        se.sort_by(f64::total_cmp);
        se[se.len() / 2]
    };
    println!(
        "  clock offset: worst error {worst_ms:.2} ms, median SE {median_se_ms:.2} ms; truth within 2 SE {:.1}%, within 4 SE {:.1}%; used in {:.1}% of drives",
        within(2.0) * 100.0,
        within(4.0) * 100.0,
        found.iter().filter(|(_, _, used)| *used).count() as f64 / found.len() as f64 * 100.0
    );
}
