//! Stage `report`: renders a [`crate::calibrate::Calibration`]
//! for people and programs.
//!
//! In: a calibration. Out: the JSON report ([`json`]) and a short text
//! summary ([`summary`]); renderers write to `impl Write` or return values,
//! so they are tested without files.

pub mod controller;
pub mod fleet;
pub mod foxglove;
pub mod info;
pub mod json;
pub mod junit;
pub mod markdown;
pub mod plots;

use std::io::{self, Write};

use crate::calibrate::{Calibration, LapCalibration, exact::WheelErrors};

/// Writes the short human summary of a run.
pub fn summary(calibration: &Calibration, out: &mut impl Write) -> io::Result<()> {
    let count = |direction, bumps: bool| calibration.laps_in(direction, bumps);
    use crate::calibrate::umbmark::Direction::{Ccw, Cw};
    let inputs: Vec<String> = calibration
        .run
        .recordings
        .iter()
        .map(|i| i.input.path.display().to_string())
        .collect();
    writeln!(out, "{}", inputs.join(", "))?;
    match &calibration.umbmark {
        Ok(umbmark) => {
            writeln!(
                out,
                "  laps: {} cw, {} ccw{}; {} skipped",
                count(Cw, false),
                count(Ccw, false),
                match count(Cw, true) + count(Ccw, true) {
                    0 => String::new(),
                    n => format!(", {n} bump runs"),
                },
                calibration.run.skipped.len()
            )?;
            umbmark_summary(umbmark, out)?;
        }
        Err(reason) => writeln!(out, "  UMBmark: none, {reason}")?,
    }
    match &calibration.drive {
        Ok(drive) => {
            writeln!(
                out,
                "  drive-wide: {} over {} stretches ({:.0} m){}{}",
                with_errors(&drive.errors, &drive.standard_errors),
                drive.stretches,
                drive.motion.travel_m,
                match (drive.holdout.before_m, drive.holdout.after_m) {
                    (Some(before), Some(after)) => format!(
                        "; held out, RMS error per 10 m {:.1} mm -> {:.1} mm",
                        before * 1e3,
                        after * 1e3
                    ),
                    _ => String::new(),
                },
                calibration
                    .drive_on_laps
                    .map_or_else(String::new, |f| format!(
                        "; the laps' E_max,syst {:.1} mm after",
                        f.e_max_syst_m * 1e3
                    ))
            )?;
        }
        Err(reason) => writeln!(out, "  drive-wide: none, {reason}")?,
    }
    let c = calibration.correction();
    writeln!(
        out,
        "  corrected{}: wheelbase {:.2} mm, D_L {:.3} mm, D_R {:.3} mm (c_L {:.6}, c_R {:.6})",
        if calibration.umbmark.is_ok() {
            ""
        } else {
            " (drive-wide)"
        },
        c.wheelbase_m * 1e3,
        c.left_wheel_diameter_m * 1e3,
        c.right_wheel_diameter_m * 1e3,
        c.c_l,
        c.c_r
    )?;
    Ok(())
}

/// `E_d`, `E_b`, `E_s` with their standard errors, for the summary.
fn with_errors(e: &WheelErrors, se: &WheelErrors) -> String {
    format!(
        "E_d {:.6} ± {:.6}, E_b {:.6} ± {:.6}, E_s {:.6} ± {:.6}",
        e.e_d, se.e_d, e.e_b, se.e_b, e.e_s, se.e_s
    )
}

/// The UMBmark lines of the summary.
fn umbmark_summary(umbmark: &LapCalibration, out: &mut impl Write) -> io::Result<()> {
    let f = &umbmark.figures;
    writeln!(
        out,
        "  centres of gravity: cw ({:+.1}, {:+.1}) mm, ccw ({:+.1}, {:+.1}) mm",
        f.cw.x_cg_m * 1e3,
        f.cw.y_cg_m * 1e3,
        f.ccw.x_cg_m * 1e3,
        f.ccw.y_cg_m * 1e3
    )?;
    writeln!(
        out,
        "  E_max,syst {:.1} mm -> {:.1} mm after correction",
        f.e_max_syst_m * 1e3,
        umbmark.after.figures.e_max_syst_m * 1e3
    )?;
    if let Some(held) = umbmark.after.held_out {
        writeln!(
            out,
            "  a held-out lap returns {:.1} mm from its start -> {:.1} mm with the correction fitted without it (random floor {:.1} mm)",
            held.before_m * 1e3,
            held.after_m * 1e3,
            held.random_floor_m * 1e3
        )?;
    }
    writeln!(
        out,
        "  alpha {:.4} deg, beta {:.4} deg; E_d {:.6}, E_b {:.6}; error type {}",
        f.alpha_deg,
        f.beta_deg,
        f.e_d,
        f.e_b,
        json::error_kind_label(f.error_type)
    )?;
    if let Some(n) = &umbmark.nonsystematic {
        writeln!(
            out,
            "  E_theta,nonsys,avrg {:.3} deg over {} bump runs",
            n.e_theta_nonsys_avrg_rad.to_degrees(),
            n.runs
        )?;
    }
    match &umbmark.exact {
        Ok(exact) => {
            let held_out = exact.held_out.map_or_else(String::new, |held| {
                format!(
                    "; a held-out lap returns {:.1} mm from its start",
                    held.after_m * 1e3
                )
            });
            writeln!(
                out,
                "  exact: {}; E_max,syst {:.1} mm after{held_out}",
                with_errors(&exact.fit.errors, &exact.fit.standard_errors),
                exact.figures_after.e_max_syst_m * 1e3,
            )?;
        }
        Err(reason) => writeln!(out, "  exact: none, {reason}")?,
    }
    if let Some(fit) = &umbmark.wheel_noise {
        writeln!(
            out,
            "  wheel noise: k_r {:.3e} m, k_l {:.3e} m; {:.0}% of {} laps inside their 95% ellipse",
            fit.noise.k_right_m,
            fit.noise.k_left_m,
            fit.share_inside_95 * 100.0,
            fit.laps
        )?;
    }
    Ok(())
}

/// What a run's user should know beyond its figures, one line each (for
/// stderr): the stretches that are not laps, and the warnings.
pub fn diagnostics(calibration: &Calibration) -> Vec<String> {
    let mut lines = Vec::new();
    if let Some(first) = calibration
        .run
        .skipped
        .first()
        .filter(|_| calibration.umbmark.is_ok())
    {
        let n = calibration.run.skipped.len();
        lines.push(format!(
            "{n} {} of motion skipped as not laps (listed in report.md), the first: {}",
            if n == 1 { "stretch" } else { "stretches" },
            first.stretch.reason
        ));
    }
    lines.extend(calibration.run.warnings.iter().map(ToString::to_string));
    if let Ok(drive) = &calibration.drive {
        let left = &drive.left_out;
        let (jumps, carried, gaps) = (left.jumps.len(), left.carried.len(), left.gaps.len());
        let count =
            |n: usize, one: &str, many: &str| format!("{n} {}", if n == 1 { one } else { many });
        if jumps + carried + gaps > 0 {
            lines.push(format!(
                "the drive-wide calibration left out {} of the ground truth, {} and {} ({:.2} m of wheel travel; listed in report.json, drive.left_out)",
                count(jumps, "jump", "jumps"),
                count(carried, "carry", "carries"),
                count(gaps, "gap", "gaps"),
                left.travel_m
            ));
        }
    }
    lines
}
