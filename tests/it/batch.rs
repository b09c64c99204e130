//! Batches and CI use: folders of recordings, `--group`, the summary,
//! `umbmark check` with thresholds, exit codes and JUnit, the SVG figures.

use crate::common;
use crate::common::{text, umbmark};

use std::{path::Path, process::Command};

use umbmark::simulate::SimConfig;

fn json(path: &Path) -> serde_json::Value {
    serde_json::from_slice(
        &std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display())),
    )
    .unwrap()
}

fn small(seed: u64, laps: &str) -> SimConfig {
    SimConfig {
        laps: laps.into(),
        e_d: 1.002,
        e_b: 1.01,
        square_side_m: 1.0,
        encoder_hz: 20.0,
        ground_truth_hz: 10.0,
        lap_pause_s: 1.0,
        slip_per_leg: 0.0005,
        seed,
        ..SimConfig::default()
    }
}

/// A batch of 20 recordings with one broken among them finishes
/// with the 19 reported and exit 3.
#[test]
fn a_batch_with_one_broken_recording_reports_the_others_and_exits_3() {
    let dir = tempfile::tempdir().unwrap();
    let shelf = dir.path().join("shelf");
    for i in 0..19 {
        // Nested folders: the search is recursive.
        let sub = shelf.join(format!("day{}", i % 3));
        std::fs::create_dir_all(&sub).unwrap();
        common::simulated(&sub, &format!("run{i:02}.mcap"), &small(i, "cw,ccw"));
    }
    std::fs::write(
        shelf.join("day1/broken.mcap"),
        b"\x89MCAP0\r\n this file was cut short",
    )
    .unwrap();
    std::fs::write(shelf.join("notes.txt"), b"not a recording").unwrap();
    let out = dir.path().join("out");
    let output = umbmark(&[
        "calibrate",
        shelf.to_str().unwrap(),
        "--report-only",
        "--out",
        out.to_str().unwrap(),
    ]);
    common::assert_exit(&output, 3);
    let stderr = text(&output.stderr);
    assert!(stderr.contains("broken.mcap"), "{stderr}");
    let summary = json(&out.join("summary.json"));
    let runs = summary["runs"].as_array().unwrap();
    assert_eq!(runs.len(), 20);
    let ok: Vec<_> = runs.iter().filter(|r| r["status"] == "ok").collect();
    assert_eq!(ok.len(), 19);
    for run in ok {
        assert_eq!(
            (run["laps_cw"].as_u64(), run["laps_ccw"].as_u64()),
            (Some(1), Some(1))
        );
        assert!(
            out.join(run["name"].as_str().unwrap())
                .join("report.json")
                .is_file()
        );
    }
    let failed: Vec<_> = runs.iter().filter(|r| r["status"] == "failed").collect();
    assert_eq!(failed.len(), 1);
    assert_eq!(failed[0]["name"], "broken");
    let md = std::fs::read_to_string(out.join("summary.md")).unwrap();
    assert_eq!(md.lines().filter(|l| l.starts_with("| run")).count(), 20);
}

#[test]
fn group_pools_the_laps_of_all_inputs_into_one_run() {
    let dir = tempfile::tempdir().unwrap();
    let mut paths = Vec::new();
    for i in 0..10 {
        let laps = if i < 5 { "cw" } else { "ccw" };
        let (_, path) =
            common::simulated(dir.path(), &format!("lap{i}.mcap"), &small(100 + i, laps));
        paths.push(path.to_str().unwrap().to_string());
    }
    let out = dir.path().join("out");
    let mut args = vec![
        "calibrate",
        "--group",
        "robot7",
        "--report-only",
        "--out",
        out.to_str().unwrap(),
    ];
    args.extend(paths.iter().map(String::as_str));
    let output = umbmark(&args);
    common::assert_exit(&output, 0);
    let report = json(&out.join("robot7/report.json"));
    assert_eq!(report["input"].as_array().unwrap().len(), 10);
    assert_eq!(report["umbmark"]["cw"]["runs"], 5);
    assert_eq!(report["umbmark"]["ccw"]["runs"], 5);
    assert!(report["warnings"].as_array().unwrap().is_empty());
    let summary = json(&out.join("summary.json"));
    assert_eq!(summary["runs"].as_array().unwrap().len(), 1);
}

#[test]
fn a_folder_without_recordings_is_one_clear_error() {
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("readme.txt"), b"nothing here").unwrap();
    let output = common::calibrate_into(dir.path(), &dir.path().join("o"));
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    assert_eq!(stderr.lines().count(), 1, "{stderr}");
    assert!(stderr.contains("no recordings in this folder"), "{stderr}");
}

fn check(out: &Path, extra: &[&str]) -> std::process::Output {
    let mut args = vec![
        "check".to_string(),
        common::fixture("umbmark-noisy.mcap")
            .to_str()
            .unwrap()
            .to_string(),
        common::fixture("umbmark-clean.mcap")
            .to_str()
            .unwrap()
            .to_string(),
        "--report-only".to_string(),
        "--out".to_string(),
        out.to_str().unwrap().to_string(),
    ];
    args.extend(extra.iter().map(|s| s.to_string()));
    Command::new(env!("CARGO_BIN_EXE_umbmark"))
        .args(&args)
        .output()
        .unwrap()
}

/// `umbmark check` passes and fails exactly at the thresholds.
#[test]
fn check_passes_at_the_threshold_and_fails_just_below_it() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    // The figures themselves, from a first run.
    let first = check(&out, &[]);
    common::assert_exit(&first, 0);
    let noisy = json(&out.join("umbmark-noisy/report.json"));
    let clean = json(&out.join("umbmark-clean/report.json"));
    let worst = |f: &dyn Fn(&serde_json::Value) -> f64| f(&noisy).max(f(&clean));
    let limits = [
        (
            "--max-e-max-syst-m",
            worst(&|r| r["umbmark"]["e_max_syst_m"].as_f64().unwrap()),
        ),
        (
            "--max-e-max-syst-after-m",
            worst(&|r| r["after_correction"]["e_max_syst_m"].as_f64().unwrap()),
        ),
        (
            "--max-ed-deviation",
            worst(&|r| (r["umbmark"]["e_d"].as_f64().unwrap() - 1.0).abs()),
        ),
        (
            "--max-eb-deviation",
            worst(&|r| (r["umbmark"]["e_b"].as_f64().unwrap() - 1.0).abs()),
        ),
    ];
    for (flag, limit) in limits {
        let at = check(&out, &[flag, &format!("{limit:?}")]);
        assert_eq!(
            at.status.code(),
            Some(0),
            "{flag} = {limit:?}: {}",
            text(&at.stdout)
        );
        let below = limit - limit * 1e-12;
        let junit = dir.path().join("junit.xml");
        let over = check(
            &out,
            &[
                flag,
                &format!("{below:?}"),
                "--junit",
                junit.to_str().unwrap(),
            ],
        );
        assert_eq!(over.status.code(), Some(1), "{flag} = {below:?}");
        let stdout = text(&over.stdout);
        let key = flag.trim_start_matches("--").replace('-', "_");
        assert!(stdout.contains(&format!("exceeds {key}")), "{stdout}");
        let xml = std::fs::read_to_string(&junit).unwrap();
        let doc = roxmltree::Document::parse(&xml).expect("valid XML");
        let cases: Vec<_> = doc
            .descendants()
            .filter(|n| n.has_tag_name("testcase"))
            .collect();
        assert_eq!(cases.len(), 2, "one case per run and threshold");
        assert_eq!(
            cases
                .iter()
                .filter(|c| c.children().any(|n| n.has_tag_name("failure")))
                .count(),
            1
        );
    }
    let laps = check(&out, &["--min-laps-per-direction", "5"]);
    assert_eq!(laps.status.code(), Some(0));
    let laps = check(&out, &["--min-laps-per-direction", "6"]);
    assert_eq!(laps.status.code(), Some(1));
}

#[test]
fn check_reads_thresholds_from_the_config_and_flags_override_them() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let config = dir.path().join("ci.toml");
    std::fs::write(
        &config,
        "[check]\nmax_e_max_syst_after_m = 0.001\nmin_laps_per_direction = 5\n",
    )
    .unwrap();
    let strict = check(&out, &["--config", config.to_str().unwrap()]);
    assert_eq!(strict.status.code(), Some(1));
    assert!(text(&strict.stdout).contains("FAIL: umbmark-noisy: E_max,syst after correction"));
    let relaxed = check(
        &out,
        &[
            "--config",
            config.to_str().unwrap(),
            "--max-e-max-syst-after-m",
            "0.05",
        ],
    );
    assert_eq!(relaxed.status.code(), Some(0), "{}", text(&relaxed.stdout));
    std::fs::write(&config, "[check]\nmax_e_max = 1\n").unwrap();
    let bad = check(&out, &["--config", config.to_str().unwrap()]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(text(&bad.stderr).contains("max_e_max"));
    assert_eq!(
        check(&out, &["--max-ed-deviation", "lots"]).status.code(),
        Some(2)
    );
}

#[test]
fn check_exits_3_when_a_recording_cannot_be_processed() {
    let dir = tempfile::tempdir().unwrap();
    let broken = dir.path().join("broken.mcap");
    std::fs::write(&broken, b"not an mcap").unwrap();
    let junit = dir.path().join("j.xml");
    let output = check(
        &dir.path().join("out"),
        &[broken.to_str().unwrap(), "--junit", junit.to_str().unwrap()],
    );
    assert_eq!(output.status.code(), Some(3), "{}", text(&output.stdout));
    let xml = std::fs::read_to_string(&junit).unwrap();
    let doc = roxmltree::Document::parse(&xml).unwrap();
    assert!(doc.descendants().any(|n| n.has_tag_name("error")), "{xml}");
}

/// The figures are valid SVG and show every lap.
#[test]
fn the_figures_are_svg_and_show_every_lap() {
    let dir = tempfile::tempdir().unwrap();
    let output = umbmark(&[
        "calibrate",
        common::fixture("umbmark-noisy.mcap").to_str().unwrap(),
        "--report-only",
        "--out",
        dir.path().to_str().unwrap(),
    ]);
    assert_eq!(output.status.code(), Some(0));
    let folder = dir.path().join("umbmark-noisy");
    let svg = std::fs::read_to_string(folder.join("return-errors.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
    assert!(doc.root_element().has_tag_name("svg"));
    // 10 laps before and after, and 4 legend markers.
    let circles = doc
        .descendants()
        .filter(|n| n.has_tag_name("circle"))
        .count();
    assert_eq!(circles, 10 * 2 + 4);
    let texts: String = doc
        .descendants()
        .filter(|n| n.has_tag_name("text"))
        .filter_map(|n| n.text())
        .collect();
    assert!(
        texts.contains("eps_x (mm)") && texts.contains("cw c.g. before"),
        "{texts}"
    );
    let svg = std::fs::read_to_string(folder.join("paths.svg")).unwrap();
    let doc = roxmltree::Document::parse(&svg).expect("well-formed SVG");
    let lines = doc
        .descendants()
        .filter(|n| n.has_tag_name("polyline"))
        .count();
    assert!(lines >= 10 * 3, "{lines} paths");
    let md = std::fs::read_to_string(folder.join("report.md")).unwrap();
    let lap_rows = md
        .lines()
        .filter(|l| l.starts_with("| ") && l.contains("| umbmark-noisy.mcap |"))
        .count();
    assert_eq!(lap_rows, 10, "{md}");
}

/// The Markdown report's text, for the noise-free fixture.
#[test]
fn markdown_report_snapshot() {
    let calibration = common::calibrate(&common::fixture("umbmark-clean.mcap"));
    let mut report = umbmark::report::json::Report::new(&calibration);
    let relative = |p: &std::path::PathBuf| std::path::PathBuf::from(p.file_name().unwrap());
    report.input = report.input.iter().map(relative).collect();
    for lap in &mut report.laps {
        lap.input = relative(&lap.input);
    }
    let mut md = Vec::new();
    umbmark::report::markdown::render(&report, "umbmark-clean", &mut md).unwrap();
    insta::assert_snapshot!(String::from_utf8(md).unwrap());
}
