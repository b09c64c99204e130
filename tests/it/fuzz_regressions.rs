//! Replays the inputs the fuzzer (fuzz/) once crashed on, and its seeds:
//! each must give an error or a calibration, never a panic.

use crate::common;
use umbmark::calibrate::{self, CalibrateOptions, Input};

#[test]
fn fuzz_regressions_and_seeds_do_not_panic() {
    let mut replayed = 0;
    for folder in ["fuzz/regressions", "fuzz/seeds"] {
        let dir = common::root().join(folder);
        let Ok(entries) = std::fs::read_dir(&dir) else {
            continue;
        };
        let mut paths: Vec<_> = entries
            .map(|e| e.unwrap().path())
            .filter(|p| p.is_file())
            .collect();
        paths.sort();
        for path in paths {
            if path.extension().is_some_and(|e| e == "md") {
                continue;
            }
            let input = Input {
                path: path.clone(),
                bumps: false,
            };
            let result = std::panic::catch_unwind(|| {
                calibrate::calibrate(&[input], &CalibrateOptions::default())
            });
            assert!(result.is_ok(), "{} panicked", path.display());
            replayed += 1;
        }
    }
    assert!(replayed >= 2, "replayed {replayed} inputs");
}
