//! Damaged recordings and bad input: every run ends with a
//! documented exit code and a message, never a panic; the input is not
//! modified; no partial output is left; unfinished recordings give the laps
//! completed before the cut.

use crate::common;
use std::{
    collections::BTreeMap,
    path::{Path, PathBuf},
};

use crate::common::{text, umbmark};
use umbmark::{diagnostics::Diagnostic, samples::EncoderSample, simulate::SimConfig};

/// Every file under `dir`, with its bytes.
fn tree(dir: &Path) -> BTreeMap<PathBuf, Vec<u8>> {
    let mut files = BTreeMap::new();
    if dir.exists() {
        for entry in walk(dir) {
            files.insert(entry.clone(), std::fs::read(&entry).unwrap());
        }
    }
    files
}

fn walk(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).unwrap() {
        let path = entry.unwrap().path();
        if path.is_dir() {
            out.extend(walk(&path));
        } else {
            out.push(path);
        }
    }
    out
}

/// Runs calibrate (with the MCAP copy) on `input` and checks what every run
/// must hold; returns the exit code and stderr.
fn run_and_check(input: &Path, out: &Path) -> (i32, String) {
    let before = std::fs::read(input).unwrap();
    let output = common::calibrate_into(input, out);
    let stderr = text(&output.stderr);
    let code = output.status.code().expect("exited, not killed");
    assert!(
        !stderr.contains("panicked"),
        "{}: {stderr}",
        input.display()
    );
    assert!(
        [0, 1, 3].contains(&code),
        "{}: exit {code}: {stderr}",
        input.display()
    );
    if code == 1 {
        assert!(
            stderr.starts_with("error: "),
            "{}: {stderr}",
            input.display()
        );
    }
    // Whatever was lost is said on stderr; stdout holds results only.
    if code == 3 {
        assert!(
            stderr.contains("warning: "),
            "{}: exit 3 without a reason: {stderr}",
            input.display()
        );
    }
    let stdout = text(&output.stdout);
    assert!(
        !stdout.contains("warning"),
        "{}: a warning on stdout: {stdout}",
        input.display()
    );
    assert_eq!(
        std::fs::read(input).unwrap(),
        before,
        "{} was modified",
        input.display()
    );
    for (path, bytes) in tree(out) {
        let name = path.file_name().unwrap().to_string_lossy().into_owned();
        assert!(
            !name.ends_with(".partial"),
            "partial output left: {}",
            path.display()
        );
        assert!(
            !bytes.is_empty() || name.ends_with(".md"),
            "empty output {}",
            path.display()
        );
        if name.ends_with(".mcap") {
            umbmark::input::summarize(&path)
                .unwrap_or_else(|e| panic!("{} unreadable: {e}", path.display()));
        }
    }
    (code, stderr)
}

/// A fixture truncated at many offsets.
#[test]
fn truncated_recordings_end_with_a_documented_code_and_keep_the_laps_before_the_cut() {
    let source = common::fixture("umbmark-short.mcap");
    let bytes = std::fs::read(&source).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let full = common::calibrate(&source);
    let mut offsets: Vec<usize> = (1..40).map(|i| bytes.len() * i / 40).collect();
    offsets.extend([
        0,
        4,
        8,
        9,
        20,
        100,
        bytes.len() - 1,
        bytes.len() - 8,
        bytes.len() - 30,
    ]);
    let mut with_laps = 0;
    for offset in offsets {
        let input = dir.path().join(format!("cut-{offset}.mcap"));
        std::fs::write(&input, &bytes[..offset]).unwrap();
        let out = dir.path().join(format!("out-{offset}"));
        let (code, stderr) = run_and_check(&input, &out);
        match code {
            // Cut within the summary: every lap is there, and the loss is said.
            3 => {
                let report = out.join(format!("cut-{offset}/report.json"));
                let report: serde_json::Value =
                    serde_json::from_slice(&std::fs::read(&report).unwrap()).unwrap();
                let warnings = report["warnings"].to_string();
                assert!(
                    warnings.contains("ends in the middle of a record")
                        || warnings.contains("the data ends"),
                    "{warnings}"
                );
                // The laps completed before the cut, as in the whole file.
                let laps = report["laps"].as_array().unwrap();
                for (lap, whole) in laps.iter().zip(&full.laps) {
                    assert_eq!(
                        lap["start_time_ns"].as_i64(),
                        Some(whole.measured.window.start_time_ns)
                    );
                    assert!(
                        (lap["error"]["x_m"].as_f64().unwrap() - whole.measured.error.x_m).abs()
                            < 1e-12
                    );
                }
                with_laps += 1;
            }
            1 => assert!(
                [
                    "not an MCAP file",
                    "unreadable MCAP",
                    "lap found",
                    "channel"
                ]
                .iter()
                .any(|m| stderr.contains(m)),
                "cut at {offset}: {stderr}"
            ),
            _ => panic!("cut at {offset}: exit {code} although the file is damaged"),
        }
    }
    assert!(with_laps >= 3, "only {with_laps} truncations kept laps");
}

/// Bytes flipped at many places.
#[test]
fn flipped_bytes_never_make_a_panic_or_a_partial_output() {
    let source = common::fixture("umbmark-short.mcap");
    let bytes = std::fs::read(&source).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut codes = BTreeMap::new();
    for i in 0..48 {
        let at = (i * 7919 + 13) % bytes.len();
        let mut damaged = bytes.clone();
        damaged[at] ^= 0x5a;
        let input = dir.path().join(format!("flip-{at}.mcap"));
        std::fs::write(&input, &damaged).unwrap();
        let (code, _) = run_and_check(&input, &dir.path().join(format!("out-{at}")));
        *codes.entry(code).or_insert(0) += 1;
    }
    // Most flips land in compressed chunk data: the chunk fails its CRC or
    // decompression and is skipped (exit 3), or no lap survives (exit 1).
    assert!(
        codes.get(&3).copied().unwrap_or(0) + codes.get(&1).copied().unwrap_or(0) > 0,
        "{codes:?}"
    );
}

/// A corrupt chunk is skipped with its offset and time range; the rest is used.
#[test]
fn a_corrupt_chunk_is_skipped_and_said() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        laps: "3cw,3ccw".into(),
        e_b: 1.01,
        ..SimConfig::default()
    };
    let (_, path) = common::simulated(dir.path(), "long.mcap", &config);
    let mut bytes = std::fs::read(&path).unwrap();
    // Damage the compressed data of the last chunk (the last lap's end).
    let summary = mcap::read::Summary::read(&bytes)
        .unwrap()
        .expect("a summary");
    assert!(
        summary.chunk_indexes.len() >= 2,
        "{} chunks",
        summary.chunk_indexes.len()
    );
    let chunk = summary.chunk_indexes.last().unwrap();
    let middle = (chunk.chunk_start_offset + chunk.chunk_length / 2) as usize;
    bytes[middle] ^= 0xff;
    bytes[middle + 1] ^= 0xff;
    let damaged = dir.path().join("damaged.mcap");
    std::fs::write(&damaged, &bytes).unwrap();
    let (code, _) = run_and_check(&damaged, &dir.path().join("out"));
    assert_eq!(code, 3);
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(dir.path().join("out/damaged/report.json")).unwrap())
            .unwrap();
    let warnings = report["warnings"].to_string();
    assert!(
        warnings.contains("corrupt chunk skipped") && warnings.contains("messages logged from"),
        "{warnings}"
    );
    let strict = umbmark(&[
        "calibrate",
        damaged.to_str().unwrap(),
        "--strict",
        "--report-only",
        "--out",
        dir.path().join("strict").to_str().unwrap(),
    ]);
    assert_eq!(strict.status.code(), Some(1));
    assert!(text(&strict.stderr).contains("--strict"));
}

/// Messages out of order, repeated, and a counter reset: ordered, dropped,
/// flagged, counted; the laps are those of the clean recording.
#[test]
fn out_of_order_duplicate_and_glitched_samples_are_handled_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    let config = SimConfig {
        laps: "cw,ccw".into(),
        e_d: 1.002,
        ..SimConfig::default()
    };
    let (clean_sim, clean_path) = common::simulated(dir.path(), "clean.mcap", &config);
    let mut messy = clean_sim.clone();
    let n = messy.encoders.len();
    // Swap neighbours here and there, repeat some samples.
    for i in (10..n - 10).step_by(97) {
        messy.encoders.swap(i, i + 1);
    }
    let repeats: Vec<EncoderSample> = messy.encoders.iter().step_by(501).copied().collect();
    for (k, sample) in repeats.into_iter().enumerate() {
        let at = (k * 501 + 3).min(messy.encoders.len());
        messy.encoders.insert(at, sample);
    }
    // A counter reset in a rest after the last lap: a jump no robot makes.
    let last = messy.encoders.len() - 20;
    for sample in &mut messy.encoders[last..] {
        sample.left_ticks -= 1_000_000;
    }
    let messy_path = dir.path().join("messy.mcap");
    messy.write(&messy_path).unwrap(); // keeps the list order
    let (a, b) = (
        common::calibrate(&clean_path),
        common::calibrate(&messy_path),
    );
    assert_eq!(a.laps.len(), b.laps.len());
    for (x, y) in a.laps.iter().zip(&b.laps) {
        assert_eq!(
            x.measured.window.start_time_ns,
            y.measured.window.start_time_ns
        );
        assert!((x.measured.error.x_m - y.measured.error.x_m).abs() < 1e-12);
    }
    let clean = &b.run.recordings[0].clean;
    assert!(
        clean.reordered > 0 && clean.duplicates > 0 && clean.glitches == 1,
        "{clean:?}"
    );
    let codes: Vec<&str> = b.run.warnings.iter().map(Diagnostic::code).collect();
    assert_eq!(
        codes,
        [
            "encoders_reordered",
            "encoder_duplicates",
            "encoder_glitches",
            "few_laps",
            "few_laps"
        ],
        "{:?}",
        b.run.warnings
    );
    let messages: Vec<String> = b.run.warnings.iter().map(ToString::to_string).collect();
    assert!(
        messages[0].contains("put in order") && messages[2].contains("not integrated"),
        "{messages:?}"
    );
    assert!(b.lost_something());
}

#[test]
fn ground_truth_that_never_moves_is_not_a_lap() {
    let dir = tempfile::tempdir().unwrap();
    let mut simulation = umbmark::simulate::simulate(&SimConfig {
        laps: "cw,ccw".into(),
        ..SimConfig::default()
    })
    .unwrap();
    let first = simulation.ground_truth[0].pose_in_world;
    for sample in &mut simulation.ground_truth {
        sample.pose_in_world = first;
    }
    let path = dir.path().join("frozen.mcap");
    simulation.write(&path).unwrap();
    let output = umbmark(&[
        "calibrate",
        path.to_str().unwrap(),
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        text(&output.stderr).contains("ground truth hardly moves"),
        "{}",
        text(&output.stderr)
    );
}

#[test]
fn a_side_length_off_by_orders_of_magnitude_names_the_key_and_file() {
    let dir = tempfile::tempdir().unwrap();
    let robot = dir.path().join("robot.toml");
    std::fs::write(&robot, "square_side_m = 400\n").unwrap();
    let output = umbmark(&[
        "calibrate",
        common::fixture("umbmark-short.mcap").to_str().unwrap(),
        "--robot",
        robot.to_str().unwrap(),
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("square_side_m")
            && stderr.contains("robot.toml")
            && stderr.contains("legs of one length, 2.0"),
        "{stderr}"
    );
}

#[test]
fn an_output_path_equal_to_an_input_is_refused() {
    let dir = tempfile::tempdir().unwrap();
    // The copy of x.mcap goes to <out>/x/x.umbmark.mcap: put an input there.
    let folder = dir.path().join("x");
    std::fs::create_dir_all(&folder).unwrap();
    let input = folder.join("x.umbmark.mcap");
    std::fs::copy(common::fixture("umbmark-short.mcap"), &input).unwrap();
    let source = dir.path().join("x.mcap");
    std::fs::copy(common::fixture("umbmark-short.mcap"), &source).unwrap();
    let before = std::fs::read(&input).unwrap();
    let output = umbmark(&[
        "calibrate",
        "--group",
        "x",
        source.to_str().unwrap(),
        input.to_str().unwrap(),
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    common::assert_exit(&output, 1);
    assert!(
        text(&output.stderr).contains("it is one of the inputs"),
        "{}",
        text(&output.stderr)
    );
    assert_eq!(std::fs::read(&input).unwrap(), before);
}
