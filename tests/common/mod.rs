//! Helpers shared by the integration tests.
#![allow(dead_code)]

use std::{
    path::{Path, PathBuf},
    process::{Command, Output},
};

use umbmark::{
    pipeline::{self, CalibrateOptions, Calibration, Input},
    simulate::{SimConfig, Simulation, simulate},
    write,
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
    write::write_simulation(&simulation, &path).expect("written");
    (simulation, path)
}

/// Calibrates one recording with default options.
pub fn calibrate(path: &Path) -> Calibration {
    pipeline::calibrate(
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
