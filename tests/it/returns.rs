//! UMBmark from measured returns alone (`calibrate --returns`), against the
//! method's published test vectors.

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
