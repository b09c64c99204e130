//! UMBmark from measured returns (`calibrate --returns`): alone, against
//! the method's published test vectors; with a recording that has no
//! ground truth, against a robot simulated and measured by hand in Python
//! (`fixtures/independent/independent-tape.*`).

use std::path::Path;

use crate::common::{self, text};

fn write(dir: &Path, name: &str, text: &str) -> String {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    path.to_str().unwrap().to_string()
}

const ROBOT: &str = "wheelbase_m = 0.34\nwheel_diameter_m = 0.15\nsquare_side_m = 4.0\n";

#[test]
fn measured_returns_give_the_published_figures() {
    let dir = tempfile::tempdir().unwrap();
    // The test vector E_d = 1.001, E_b = 1.01 of the method (L = 4 m,
    // b = 0.34 m): each direction's returns about its centre of gravity.
    let mut rows = String::from("lap,direction,x_m,y_m,theta_rad\n");
    for (i, (x, y)) in [(-0.209948, -0.230509), (-0.031341, 0.031342)]
        .iter()
        .enumerate()
    {
        let direction = if i == 0 { "cw" } else { "ccw" };
        for (k, d) in [-0.004, 0.001, 0.0, -0.001, 0.004].iter().enumerate() {
            rows.push_str(&format!(
                "{},{direction},{},{},0.01\n",
                5 * i + k + 1,
                x + d,
                y - d
            ));
        }
    }
    let returns = write(dir.path(), "tape.csv", &rows);
    let robot = write(dir.path(), "robot.toml", ROBOT);
    let out = dir.path().join("out");
    let output = common::umbmark(&[
        "calibrate",
        "--returns",
        &returns,
        "--robot",
        &robot,
        "--out",
        out.to_str().unwrap(),
    ]);
    common::assert_exit(&output, 0);
    let report = common::json(&out.join("tape/report.json"));
    let u = &report["umbmark"];
    for (key, expected, tolerance) in [
        ("e_max_syst_m", 0.311789, 1e-6),
        ("alpha_deg", 0.864052, 1e-6),
        ("beta_deg", 0.639590, 1e-6),
        ("e_d", 1.000949, 1e-6),
        ("e_b", 1.009694, 1e-6),
    ] {
        let value = u[key].as_f64().unwrap();
        assert!(
            (value - expected).abs() < tolerance,
            "{key}: {value} against {expected}"
        );
    }
    let c = &report["correction"];
    assert!((c["wheelbase_m"].as_f64().unwrap() - 0.3432958).abs() < 1e-7);
    assert!((c["c_l"].as_f64().unwrap() - 0.999526).abs() < 1e-6);
    assert!((c["c_r"].as_f64().unwrap() - 1.000474).abs() < 1e-6);
    assert!(report["after_correction"].is_null());
    assert_eq!(report["laps"].as_array().unwrap().len(), 10);
    for file in ["report.md", "return-errors.svg", "controller.yaml"] {
        assert!(out.join("tape").join(file).is_file(), "{file}");
    }
}

#[test]
fn bad_returns_files_name_the_row_and_the_column() {
    let dir = tempfile::tempdir().unwrap();
    let robot = write(dir.path(), "robot.toml", ROBOT);
    for (name, rows, message) in [
        (
            "words.csv",
            "lap,direction,x_m,y_m\n1,cw,0.01,0.02\n2,ccw,ten,0.02\n",
            "row 3, column x_m: \"ten\" is not a number of metres",
        ),
        (
            "columns.csv",
            "lap,direction,x_m\n1,cw,0.01\n",
            "no column y_m in the header",
        ),
        (
            "millimetres.csv",
            "lap,direction,x_mm,y_mm\n1,cw,10,20\n",
            "column x_mm is in millimetres",
        ),
        (
            "far.csv",
            "lap,direction,x_m,y_m\n1,cw,0.01,0.02\n2,ccw,3.5,2.5\n",
            "row 3, columns x_m, y_m: the return is 4.301 m from the start, farther than the side L = 4 m",
        ),
        (
            "one-way.csv",
            "lap,direction,x_m,y_m\n1,cw,0.01,0.02\n",
            "no ccw return",
        ),
    ] {
        let returns = write(dir.path(), name, rows);
        let out = dir.path().join("out");
        let output = common::umbmark(&[
            "calibrate",
            "--returns",
            &returns,
            "--robot",
            &robot,
            "--out",
            out.to_str().unwrap(),
        ]);
        common::assert_exit(&output, 1);
        let stderr = text(&output.stderr);
        assert!(stderr.contains(message), "{name}: {stderr}");
        assert!(stderr.contains(name), "{name}: {stderr}");
        let stem = name.trim_end_matches(".csv");
        assert!(!out.join(stem).join("report.json").exists(), "{name}");
    }
    // Without --robot there is no L to judge the returns by.
    let returns = write(
        dir.path(),
        "plain.csv",
        "lap,direction,x_m,y_m\n1,cw,0.01,0.02\n",
    );
    let output = common::umbmark(&["calibrate", "--returns", &returns]);
    common::assert_exit(&output, 1);
    assert!(text(&output.stderr).contains("needs --robot FILE"));
}

fn tape_fixture() -> (String, String, serde_json::Value) {
    let dir = common::fixture("independent");
    let expected = common::json(&dir.join("independent-tape.expected.json"));
    let path = |name: &str| dir.join(name).to_str().unwrap().to_string();
    (
        path("independent-tape.mcap"),
        path("independent-tape.returns.csv"),
        expected,
    )
}

#[test]
fn returns_measured_by_hand_measure_the_laps_of_a_recording_without_ground_truth() {
    let (recording, returns, expected) = tape_fixture();
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("out");
    let output = common::umbmark(&[
        "calibrate",
        &recording,
        "--returns",
        &returns,
        "--out",
        out.to_str().unwrap(),
    ]);
    common::assert_exit(&output, 0);
    let report = common::json(&out.join("independent-tape/report.json"));
    assert_eq!(report["measured_returns"].as_str(), Some(returns.as_str()));
    assert!(report["sources"][0]["ground_truth_topic"].is_null());
    let laps = report["laps"].as_array().unwrap();
    let wanted = expected["laps"].as_array().unwrap();
    assert_eq!(laps.len(), wanted.len());
    for (lap, want) in laps.iter().zip(wanted) {
        assert_eq!(lap["direction"], want["direction"]);
        assert_eq!(lap["start_time_ns"], want["start_time_ns"]);
        for key in ["x_m", "y_m"] {
            let (got, want) = (
                lap["error"][key].as_f64().unwrap(),
                want["error"][key].as_f64().unwrap(),
            );
            assert!((got - want).abs() < 1e-9, "{key}: {got} against {want}");
        }
        assert!(lap["error"]["theta_rad"].is_null(), "no heading measured");
    }
    let (u, want) = (&report["umbmark"], &expected["umbmark"]);
    for key in ["e_max_syst_m", "alpha_deg", "beta_deg", "e_d", "e_b"] {
        let (got, want) = (u[key].as_f64().unwrap(), want[key].as_f64().unwrap());
        assert!((got - want).abs() < 1e-9, "{key}: {got} against {want}");
    }
    assert_eq!(u["error_type"], "not_measured");
    // Driven with E_d 1.0018, E_b 0.994; the tape's millimetres blur little.
    assert!((u["e_d"].as_f64().unwrap() - 1.0018).abs() < 2e-4);
    assert!((u["e_b"].as_f64().unwrap() - 0.994).abs() < 1e-3);
    let after = report["after_correction"]["e_max_syst_m"].as_f64().unwrap();
    assert!(after < 0.1 * u["e_max_syst_m"].as_f64().unwrap(), "{after}");
    let drive = report["drive"]["refused"].as_str().unwrap();
    assert!(drive.contains("measured by hand"), "{drive}");
    assert!(report["exact"]["refused"].as_str().is_some());
    let codes: Vec<&str> = report["warnings"]
        .as_array()
        .unwrap()
        .iter()
        .map(|w| w["code"].as_str().unwrap())
        .collect();
    assert!(codes.contains(&"headings_not_measured"), "{codes:?}");
    let markdown = std::fs::read_to_string(out.join("independent-tape/report.md")).unwrap();
    assert!(markdown.contains("returns measured by hand"), "{markdown}");
    assert!(!markdown.contains("NaN"), "{markdown}");
    assert!(
        out.join("independent-tape/independent-tape.umbmark.mcap")
            .is_file()
    );
}

#[test]
fn returns_that_do_not_match_the_laps_are_refused_with_both_lists() {
    let (recording, returns, _) = tape_fixture();
    let text_of = std::fs::read_to_string(&returns).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mut lines: Vec<&str> = text_of.lines().collect();
    let fewer = write(dir.path(), "fewer.csv", &(lines[..10].join("\n") + "\n"));
    // Lap 2 is ccw (the laps alternate, cw first).
    lines[2] = "2,0.299,-0.263,cw";
    lines[0] = "lap,x_m,y_m,direction";
    let mut turned: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    for (i, line) in turned.iter_mut().enumerate().skip(1) {
        if i != 2 {
            line.push_str(if i % 2 == 1 { ",cw" } else { ",ccw" });
        }
    }
    let turned = write(dir.path(), "turned.csv", &(turned.join("\n") + "\n"));
    for (name, returns, messages) in [
        (
            "fewer.csv",
            &fewer,
            &[
                "has 9 rows (lap 1, lap 2",
                "the recordings 10 laps (cw at ",
                "one row per lap, in time order",
            ][..],
        ),
        (
            "turned.csv",
            &turned,
            &["row 3, column direction: cw, but lap 2 (in time order) is ccw"][..],
        ),
    ] {
        let out = dir.path().join("out");
        let output = common::umbmark(&[
            "calibrate",
            &recording,
            "--returns",
            returns,
            "--out",
            out.to_str().unwrap(),
        ]);
        common::assert_exit(&output, 1);
        let stderr = text(&output.stderr);
        for message in messages {
            assert!(stderr.contains(message), "{name}: {stderr}");
        }
        assert!(stderr.contains(name), "{name}: {stderr}");
        assert!(!out.join("independent-tape/report.json").exists(), "{name}");
    }
    // One file of returns is one run's.
    let output = common::umbmark(&[
        "calibrate",
        &recording,
        common::fixture("independent/independent-chunked.mcap")
            .to_str()
            .unwrap(),
        "--returns",
        &returns,
        "--out",
        dir.path().join("two").to_str().unwrap(),
    ]);
    common::assert_exit(&output, 1);
    let stderr = text(&output.stderr);
    assert!(stderr.contains("measures the laps of one run"), "{stderr}");
}
