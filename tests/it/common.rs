//! Helpers shared by the integration tests.

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

use umbmark::{
    calibrate::{self, CalibrateOptions, Calibration, Input},
    simulate::{SimConfig, Simulation, simulate},
};

/// The repository's root.
pub fn root() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// A committed fixture.
pub fn fixture(name: &str) -> PathBuf {
    root().join("fixtures").join(name)
}

/// Simulates `config` and writes it to `dir/name`.
pub fn simulated(dir: &Path, name: &str, config: &SimConfig) -> (Simulation, PathBuf) {
    let simulation = simulate(config).expect("valid config");
    let path = dir.join(name);
    simulation.write(&path).expect("written");
    (simulation, path)
}

/// Calibrates one recording with default options.
pub fn calibrate(path: &Path) -> Calibration {
    calibrate::calibrate(
        &[Input {
            path: path.to_path_buf(),
            bumps: false,
        }],
        &CalibrateOptions::default(),
    )
    .unwrap_or_else(|e| panic!("calibrating {}: {e}", path.display()))
}

/// The folder of the shared MCAP layout variants, if it is there.
pub fn variants_dir() -> Option<PathBuf> {
    let dir = std::env::var_os("UMBMARK_MCAP_VARIANTS")
        .map(PathBuf::from)
        .unwrap_or_else(|| root().join("../shared/mcap-variants/data"));
    if dir.is_dir() {
        Some(dir)
    } else {
        eprintln!(
            "NOT CHECKED: the MCAP layout variants are not at {} (set UMBMARK_MCAP_VARIANTS)",
            dir.display()
        );
        None
    }
}

/// Runs the `umbmark` binary.
pub fn umbmark(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_umbmark"))
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Bytes as text, for assertions.
pub fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

/// Reads a JSON file.
pub fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(&std::fs::read(path).unwrap())
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Holds a calibration to what an independent computation expects of it
/// (the `expected.json` the fixture scripts write): no stretch skipped,
/// every lap with its direction, boundaries and return error, and the
/// UMBmark figures, each number within 1e-9. Returns the laps checked.
pub fn assert_agrees(calibration: &Calibration, expected: &serde_json::Value, name: &str) -> usize {
    let number = |v: &serde_json::Value| v.as_f64().unwrap();
    let close = |got: f64, want: f64, what: &str| {
        assert!(
            (got - want).abs() <= 1e-9,
            "{name}: {what} {got}, expected {want}"
        );
    };
    assert!(
        calibration.run.skipped.is_empty(),
        "{name}: {:?}",
        calibration.run.skipped
    );
    let laps = expected["laps"].as_array().unwrap();
    assert_eq!(calibration.laps.len(), laps.len(), "{name}: laps");
    for (i, (lap, want)) in calibration.laps.iter().zip(laps).enumerate() {
        let what = |field: &str| format!("lap {} {field}", i + 1);
        assert_eq!(
            lap.measured.window.direction.to_string(),
            want["direction"].as_str().unwrap(),
            "{name}: {}",
            what("direction")
        );
        assert_eq!(
            lap.measured.window.start_time_ns,
            want["start_time_ns"].as_i64().unwrap(),
            "{name}: {}",
            what("start")
        );
        assert_eq!(
            lap.measured.window.end_time_ns,
            want["end_time_ns"].as_i64().unwrap(),
            "{name}: {}",
            what("end")
        );
        let e = &want["error"];
        close(lap.measured.error.x_m, number(&e["x_m"]), &what("eps_x"));
        close(lap.measured.error.y_m, number(&e["y_m"]), &what("eps_y"));
        close(
            lap.measured.error.theta_rad,
            number(&e["theta_rad"]),
            &what("eps_theta"),
        );
    }
    let (f, u) = (&calibration.u().figures, &expected["umbmark"]);
    close(f.e_d, number(&u["e_d"]), "E_d");
    close(f.e_b, number(&u["e_b"]), "E_b");
    close(f.alpha_deg, number(&u["alpha_deg"]), "alpha");
    close(f.beta_deg, number(&u["beta_deg"]), "beta");
    close(f.e_max_syst_m, number(&u["e_max_syst_m"]), "E_max,syst");
    laps.len()
}

/// Runs `umbmark calibrate INPUT --out OUT`.
pub fn calibrate_into(input: &Path, out: &Path) -> Output {
    umbmark(&[
        "calibrate",
        input.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
    ])
}

/// Asserts the exit code of a run of the binary, showing its stderr if not.
pub fn assert_exit(output: &Output, code: i32) {
    assert_eq!(output.status.code(), Some(code), "{}", text(&output.stderr));
}

/// UMBmark's part of a calibration the test knows has laps both ways.
pub trait WithLaps {
    /// The laps' calibration.
    fn u(&self) -> &umbmark::calibrate::LapCalibration;
}

impl WithLaps for Calibration {
    fn u(&self) -> &umbmark::calibrate::LapCalibration {
        self.umbmark
            .as_ref()
            .expect("the run has laps in both directions")
    }
}
