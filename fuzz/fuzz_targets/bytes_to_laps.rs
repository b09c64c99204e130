//! Fuzz target: arbitrary bytes as a recording, through the whole path from
//! bytes to samples and laps (read, clean, odometry, laps, umbmark). It must
//! return an error or a calibration, never panic.
#![no_main]

use std::path::PathBuf;

use libfuzzer_sys::fuzz_target;
use umbmark::pipeline::{self, CalibrateOptions, Input};

fn scratch() -> PathBuf {
    let dir = std::env::temp_dir().join(format!("umbmark-fuzz-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a scratch folder");
    dir.join("input.mcap")
}

fuzz_target!(|data: &[u8]| {
    let path = scratch();
    std::fs::write(&path, data).expect("the scratch file is writable");
    let input = Input { path, bumps: false };
    let _ = pipeline::calibrate(&[input], &CalibrateOptions::default());
});
