//! `report.md`: the report of one run for people — laps and their return
//! errors, centres of gravity, alpha/beta, E_d, E_b, the error type, the
//! corrections, before and after; the exact and the drive-wide calibration.
//!
//! In: a [`Report`]. Out: Markdown text.

use std::io::{self, Write};

use super::json::{AfterReport, HonestReport, Report, UmbmarkReport, error_kind_label};
use crate::{
    calibrate::drive::MotionShares,
    calibrate::umbmark::{Direction, DirectionFigures, ErrorKind},
    calibrate::uncertainty::{Ellipse, LapSpread},
};

fn mm(m: f64) -> String {
    format!("{:.1}", m * 1e3)
}

fn deg(rad: f64) -> String {
    degrees(rad.to_degrees())
}

/// An angle in degrees to three decimals; headings measured by hand may be
/// missing (NaN).
fn degrees(deg: f64) -> String {
    if deg.is_nan() {
        return "not measured".to_string();
    }
    format!("{deg:.3}")
}

/// Writes the Markdown report of a run named `name`.
pub fn render(report: &Report, name: &str, out: &mut impl Write) -> io::Result<()> {
    header(report, name, out)?;
    match (&report.umbmark, &report.after_correction, &report.honest) {
        (Some(u), Some(after), Some(honest)) => {
            let umbmark = Umbmark { u, after, honest };
            result(report, &umbmark, out)?;
            exact(report, &umbmark, out)?;
            drive(report, out)?;
            random_error(report, out)?;
            centres(&umbmark, out)?;
        }
        (Some(u), None, _) => returns_only(report, u, out)?,
        _ => {
            no_umbmark(report, out)?;
            drive(report, out)?;
        }
    }
    laps(report, out)?;
    Ok(())
}

/// The UMBmark parts of a report that has them.
struct Umbmark<'a> {
    u: &'a UmbmarkReport,
    after: &'a AfterReport,
    honest: &'a HonestReport,
}

/// The parameters before and after the correction applied.
fn parameter_rows(report: &Report, out: &mut impl Write) -> io::Result<()> {
    let c = &report.correction;
    let r = &report.robot;
    writeln!(
        out,
        "| wheelbase (mm) | {:.2} | {:.2} |",
        r.wheelbase_m * 1e3,
        c.wheelbase_m * 1e3
    )?;
    writeln!(
        out,
        "| left wheel diameter (mm) | {:.3} | {:.3} |",
        r.wheel_diameter_m * 1e3,
        c.left_wheel_diameter_m * 1e3
    )?;
    writeln!(
        out,
        "| right wheel diameter (mm) | {:.3} | {:.3} |",
        r.wheel_diameter_m * 1e3,
        c.right_wheel_diameter_m * 1e3
    )?;
    writeln!(out, "| c_L, c_R | 1, 1 | {:.6}, {:.6} |\n", c.c_l, c.c_r)
}

/// UMBmark from measured returns alone: the figures and the correction
/// (what it does shows when the robot drives the square again).
fn returns_only(report: &Report, u: &UmbmarkReport, out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "## Result\n")?;
    writeln!(
        out,
        "From measured returns: the robot drove the square under its own odometry; \
         each row is where it stopped. Drive the square again with the corrected \
         parameters to measure E_max,syst after correction.\n"
    )?;
    writeln!(out, "| | nominal | corrected |")?;
    writeln!(out, "|---|---:|---:|")?;
    writeln!(out, "| E_max,syst (mm) | {} | |", mm(u.e_max_syst_m))?;
    parameter_rows(report, out)?;
    writeln!(
        out,
        "E_d = {:.6}, E_b = {:.6}; error type {}; alpha {:.4} deg, beta {:.4} deg.\n",
        u.e_d,
        u.e_b,
        error_kind_label(u.error_type),
        u.alpha_deg,
        u.beta_deg
    )?;
    writeln!(out, "## Centres of gravity\n")?;
    writeln!(
        out,
        "| direction | runs | x_cg (mm) | y_cg (mm) | r_cg (mm) |"
    )?;
    writeln!(out, "|---|---:|---:|---:|---:|")?;
    for (direction, f) in [(Direction::Cw, &u.cw), (Direction::Ccw, &u.ccw)] {
        writeln!(
            out,
            "| {direction} | {} | {} | {} | {} |",
            f.runs,
            mm(f.x_cg_m),
            mm(f.y_cg_m),
            mm(f.r_cg_m)
        )?;
    }
    writeln!(out)
}

/// A run without UMBmark: why, and the drive-wide correction.
fn no_umbmark(report: &Report, out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "## Result\n")?;
    writeln!(
        out,
        "No UMBmark: {}. The correction is the drive-wide calibration's.\n",
        report.umbmark_refused.as_deref().unwrap_or("no laps")
    )?;
    writeln!(out, "| | nominal | corrected |")?;
    writeln!(out, "|---|---:|---:|")?;
    parameter_rows(report, out)
}

/// The exact calibration over the whole drive.
fn drive(report: &Report, out: &mut impl Write) -> io::Result<()> {
    let d = &report.drive;
    writeln!(out, "## Drive-wide calibration\n")?;
    let (Some(e), Some(se), Some(holdout)) = (d.errors, d.standard_errors, &d.holdout) else {
        writeln!(out, "None: {}.\n", d.refused.as_deref().unwrap_or("no fit"))?;
        if let Some(m) = &d.motion {
            motion(m, out)?;
        }
        return Ok(());
    };
    writeln!(
        out,
        "Relative motions over stretches of the whole drive against the ground truth, \
         with the ground truth's frame on the robot (lever arm and yaw) and the clock offset fitted alongside, \
         Huber-weighted; standard errors from {} blocks of the drive in time, each left out in turn; \
         condition number {:.1}.\n",
        d.blocks.unwrap_or(0),
        d.condition.unwrap_or(f64::NAN)
    )?;
    writeln!(out, "| | drive-wide | standard error |")?;
    writeln!(out, "|---|---:|---:|")?;
    writeln!(out, "| E_d | {:.6} | {:.1e} |", e.e_d, se.e_d)?;
    writeln!(out, "| E_b | {:.6} | {:.1e} |", e.e_b, se.e_b)?;
    writeln!(out, "| E_s | {:.6} | {:.1e} |", e.e_s, se.e_s)?;
    if let (Some(f), Some(fse)) = (&d.frame, &d.frame_standard_errors) {
        writeln!(
            out,
            "| ground-truth frame on the robot: x, y (mm) | {:.1}, {:.1} | {:.1}, {:.1} |",
            f.x_m * 1e3,
            f.y_m * 1e3,
            fse.x_m * 1e3,
            fse.y_m * 1e3
        )?;
        writeln!(
            out,
            "| ground-truth frame on the robot: yaw (mrad) | {:.2} | {:.2} |",
            f.yaw_rad * 1e3,
            fse.yaw_rad * 1e3
        )?;
    }
    if let Some(clock) = &d.clock {
        match (clock.offset_s, clock.standard_error_s) {
            (Some(offset), Some(se)) => writeln!(
                out,
                "| clock offset: ground truth at t shows the robot at encoder time t + (ms){} | {:.1} | {:.1} |",
                if clock.used {
                    ""
                } else {
                    "; within 2 standard errors of zero, so the errors are fitted with the clocks taken as equal"
                },
                offset * 1e3,
                se * 1e3
            )?,
            _ => writeln!(
                out,
                "| clock offset | not estimated: {} | |",
                clock.not_estimated.as_deref().unwrap_or("")
            )?,
        }
    }
    if let Some(after) = d.e_max_syst_after_m {
        writeln!(
            out,
            "| E_max,syst of the laps after (mm) | {} | |",
            mm(after)
        )?;
    }
    if let Some(c) = &d.correction {
        writeln!(out, "| wheelbase (mm) | {:.2} | |", c.wheelbase_m * 1e3)?;
        writeln!(
            out,
            "| D_L, D_R (mm) | {:.3}, {:.3} | |",
            c.left_wheel_diameter_m * 1e3,
            c.right_wheel_diameter_m * 1e3
        )?;
    }
    writeln!(out)?;
    if holdout.by_length.is_empty() {
        writeln!(out, "No held-out stretch: the blocks are too short.\n")?;
    } else {
        writeln!(
            out,
            "Held out: each block of the drive dead-reckoned with the fit made without it.\n"
        )?;
        writeln!(
            out,
            "| stretch length (m) | stretches | RMS position error, nominal (mm) | fitted (mm) |"
        )?;
        writeln!(out, "|---:|---:|---:|---:|")?;
        for row in &holdout.by_length {
            writeln!(
                out,
                "| {} | {} | {} | {} |",
                row.length_m,
                row.stretches,
                mm(row.before_m),
                mm(row.after_m)
            )?;
        }
        writeln!(out)?;
    }
    if let Some(m) = &d.motion {
        motion(m, out)?;
    }
    if let (Some(robust), Some(stretches)) = (&d.robust, d.stretches) {
        writeln!(
            out,
            "{stretches} stretches; {} down-weighted by the robust loss (residual above {} mm; {:.1}% of the weight).",
            robust.down_weighted,
            mm(robust.threshold_m),
            robust.weight_lost * 100.0
        )?;
    }
    if let Some(left) = &d.left_out {
        writeln!(
            out,
            "Left out: {} jumps of the ground truth, {} times carried, {} gaps; {:.2} m of wheel travel.\n",
            left.jumps.len(),
            left.carried.len(),
            left.gaps.len(),
            left.travel_m
        )?;
    }
    Ok(())
}

/// The kinds of motion of a drive.
fn motion(m: &MotionShares, out: &mut impl Write) -> io::Result<()> {
    writeln!(
        out,
        "Motion: {:.1} m of wheel travel; {:.1} m straight ({:.1} m in reverse), {:.1} m along arcs; \
         turned left {:.0} deg ({:.0} on the spot), right {:.0} deg ({:.0} on the spot).\n",
        m.travel_m,
        m.straight_m,
        m.reverse_m,
        m.arc_m,
        m.left_rad().to_degrees(),
        m.spot_left_rad.to_degrees(),
        m.right_rad().to_degrees(),
        m.spot_right_rad.to_degrees()
    )
}

/// Where a recording's ground truth came from: its channel, or the returns
/// measured by hand.
fn truth_source(source: &super::json::SourceReport, returns: Option<&std::path::Path>) -> String {
    match (&source.ground_truth_topic, returns) {
        (Some(topic), _) => format!(
            "ground truth `{topic}` ({}{})",
            source.ground_truth_kind.as_deref().unwrap_or("?"),
            match (&source.ground_truth_frame, source.tf_chain.is_empty()) {
                (_, false) => format!(", chain {}", source.tf_chain.join(", ")),
                (Some(frame), true) => format!(", frame {frame}"),
                (None, true) => String::new(),
            }
        ),
        (None, Some(returns)) => format!("returns measured by hand, `{}`", returns.display()),
        (None, None) => "no ground truth".to_string(),
    }
}

/// The title, the inputs and the robot.
fn header(report: &Report, name: &str, out: &mut impl Write) -> io::Result<()> {
    let r = &report.robot;
    writeln!(out, "# UMBmark calibration: {name}\n")?;
    for input in &report.input {
        writeln!(out, "- input: `{}`", input.display())?;
        for source in report.sources.iter().filter(|s| &s.input == input) {
            writeln!(
                out,
                "  - wheels `{}` ({}{}); {}",
                source.wheels_topic,
                source.wheels_source.as_deref().unwrap_or("nothing read"),
                if source.wheels_exact {
                    ""
                } else {
                    ", rebuilt: less exact"
                },
                truth_source(source, report.measured_returns.as_deref()),
            )?;
        }
    }
    writeln!(
        out,
        "- robot: wheelbase {:.2} mm, wheel diameter {:.3} mm, {} counts per revolution, square side {:.3} m{}\n",
        r.wheelbase_m * 1e3,
        r.wheel_diameter_m * 1e3,
        r.ticks_per_rev,
        r.square_side_m,
        if r.square_side_estimated {
            " (estimated from the odometry)"
        } else {
            ""
        }
    )?;
    Ok(())
}

/// The headline figures before and after correction.
fn result(report: &Report, umbmark: &Umbmark, out: &mut impl Write) -> io::Result<()> {
    let Umbmark { u, after, honest } = umbmark;
    writeln!(out, "## Result\n")?;
    writeln!(out, "| | before | after correction |")?;
    writeln!(out, "|---|---:|---:|")?;
    writeln!(
        out,
        "| E_max,syst (mm) | {} | {} |",
        mm(u.e_max_syst_m),
        mm(after.e_max_syst_m)
    )?;
    if let Some(held) = honest.held_out {
        writeln!(
            out,
            "| a held-out lap's return from its start, mean (mm; each lap corrected without itself; random floor {}) | {} | {} |",
            mm(held.random_floor_m),
            mm(held.before_m),
            mm(held.after_m)
        )?;
    }
    if let Some(loo) = honest.e_max_syst_after_loo_m {
        writeln!(
            out,
            "| E_max,syst, each lap corrected without itself (mm; the in-sample figure to first order) | | {} |",
            mm(loo)
        )?;
    }
    parameter_rows(report, out)?;
    writeln!(
        out,
        "E_d = {:.6}, E_b = {:.6}; error type {}.\n",
        u.e_d,
        u.e_b,
        match u.error_type {
            ErrorKind::NotMeasured => "not known: the headings were not measured".to_string(),
            kind => format!(
                "{} (total rotation cw {} deg, ccw {} deg)",
                error_kind_label(kind),
                degrees(u.rotations.total_rotation_cw_deg),
                degrees(u.rotations.total_rotation_ccw_deg)
            ),
        }
    )?;
    writeln!(out, "| angle | from x (used) | from y (cross-check) |")?;
    writeln!(out, "|---|---:|---:|")?;
    writeln!(
        out,
        "| alpha (deg) | {:.4} | {:.4} |",
        u.alpha_deg, u.alpha_y_deg
    )?;
    writeln!(
        out,
        "| beta (deg) | {:.4} | {:.4} |",
        u.beta_deg, u.beta_y_deg
    )?;
    if let (Some(cw), Some(ccw), Some(again)) =
        (&honest.cw, &honest.ccw, honest.another_round_advised)
    {
        writeln!(
            out,
            "Standard error of the mean return position after correction: cw {} mm, ccw {} mm; {}.\n",
            mm(cw.sem_m),
            mm(ccw.sem_m),
            if again {
                "E_max,syst is above 3 SEM: another round of calibration would help"
            } else {
                "E_max,syst is within 3 SEM: the calibration is as good as the scatter allows"
            }
        )?;
    }
    match u.radius_m {
        Some(radius) => writeln!(out, "\nRadius of the curved legs R = {radius:.2} m.\n")?,
        None => writeln!(out, "\nThe legs are straight (beta = 0).\n")?,
    }
    if let Some(n) = &report.nonsystematic {
        writeln!(
            out,
            "Extended UMBmark: E_theta,nonsys,avrg = {} deg over {} bump runs.\n",
            deg(n.e_theta_nonsys_avrg_rad),
            n.runs
        )?;
    }
    Ok(())
}

/// The exact calibration next to UMBmark's.
fn exact(report: &Report, umbmark: &Umbmark, out: &mut impl Write) -> io::Result<()> {
    let Umbmark { u, after, honest } = umbmark;
    writeln!(out, "## Exact calibration\n")?;
    let x = &report.exact;
    match (&x.refused, x.errors, x.standard_errors, x.correction) {
        (None, Some(e), Some(se), Some(c)) => {
            writeln!(
                out,
                "Non-linear least squares of the laps' motions against the ground truth \
                 (no small-angle approximation; standard errors by jackknife over laps).\n"
            )?;
            writeln!(out, "| | UMBmark | exact | standard error |")?;
            writeln!(out, "|---|---:|---:|---:|")?;
            writeln!(
                out,
                "| E_d | {:.6} | {:.6} | {:.1e} |",
                u.e_d, e.e_d, se.e_d
            )?;
            writeln!(
                out,
                "| E_b | {:.6} | {:.6} | {:.1e} |",
                u.e_b, e.e_b, se.e_b
            )?;
            writeln!(out, "| E_s | (not seen) | {:.6} | {:.1e} |", e.e_s, se.e_s)?;
            writeln!(
                out,
                "| wheelbase (mm) | {:.2} | {:.2} | |",
                report.correction.wheelbase_m * 1e3,
                c.wheelbase_m * 1e3
            )?;
            writeln!(
                out,
                "| D_L, D_R (mm) | {:.3}, {:.3} | {:.3}, {:.3} | |",
                report.correction.left_wheel_diameter_m * 1e3,
                report.correction.right_wheel_diameter_m * 1e3,
                c.left_wheel_diameter_m * 1e3,
                c.right_wheel_diameter_m * 1e3
            )?;
            writeln!(
                out,
                "| E_max,syst after (mm) | {} | {} | |",
                mm(after.e_max_syst_m),
                x.e_max_syst_after_m.map_or_else(String::new, mm)
            )?;
            writeln!(
                out,
                "| a held-out lap's return from its start, mean (mm) | {} | {} | |",
                honest.held_out.map_or_else(String::new, |h| mm(h.after_m)),
                x.held_out.map_or_else(String::new, |h| mm(h.after_m))
            )?;
            writeln!(
                out,
                "| E_max,syst after, leave-one-out (mm; built on means, it equals the in-sample figure to first order, so it cannot show over-fitting) | {} | {} | |\n",
                honest.e_max_syst_after_loo_m.map_or_else(String::new, mm),
                x.e_max_syst_after_loo_m.map_or_else(String::new, mm)
            )?;
        }
        _ => writeln!(out, "None: {}.\n", x.refused.as_deref().unwrap_or("no fit"))?,
    }
    Ok(())
}

/// The wheel noise and the laps inside their ellipses.
fn random_error(report: &Report, out: &mut impl Write) -> io::Result<()> {
    if let Some(noise) = &report.random_error {
        writeln!(out, "## Random error\n")?;
        writeln!(
            out,
            "Wheel noise fitted to the scatter of {} laps (variance of a wheel's travel per metre, \
             Siegwart & Nourbakhsh's model): k_r = {} m, k_l = {} m. \
             {:.0}% of the return positions fell inside their predicted 95% ellipse.\n",
            noise.laps,
            Sci(noise.k_right_m),
            Sci(noise.k_left_m),
            noise.share_inside_95 * 100.0
        )?;
    }
    Ok(())
}

/// Each direction's centre of gravity before and after correction.
fn centres(umbmark: &Umbmark, out: &mut impl Write) -> io::Result<()> {
    let Umbmark { u, after, .. } = umbmark;
    writeln!(out, "## Centres of gravity\n")?;
    writeln!(
        out,
        "| direction | runs | x_cg (mm) | y_cg (mm) | r_cg (mm) | mean eps_theta (deg) | after: x_cg (mm) | y_cg (mm) | r_cg (mm) |"
    )?;
    writeln!(out, "|---|---:|---:|---:|---:|---:|---:|---:|---:|")?;
    let row = |direction: Direction, before: &DirectionFigures, after: &DirectionFigures| {
        format!(
            "| {direction} | {} | {} | {} | {} | {} | {} | {} | {} |",
            before.runs,
            mm(before.x_cg_m),
            mm(before.y_cg_m),
            mm(before.r_cg_m),
            deg(before.theta_avg_rad),
            mm(after.x_cg_m),
            mm(after.y_cg_m),
            mm(after.r_cg_m)
        )
    };
    writeln!(out, "{}", row(Direction::Cw, &u.cw, &after.cw))?;
    writeln!(out, "{}\n", row(Direction::Ccw, &u.ccw, &after.ccw))?;
    Ok(())
}

/// Every lap, the skipped stretches and the warnings; the closing note.
fn laps(report: &Report, out: &mut impl Write) -> io::Result<()> {
    writeln!(out, "## Laps\n")?;
    writeln!(
        out,
        "| lap | input | direction | bumps | start (s) | duration (s) | eps_x (mm) | eps_y (mm) | eps_theta (deg) | after: eps_x (mm) | eps_y (mm) | eps_theta (deg) | 95% ellipse (mm) |"
    )?;
    writeln!(
        out,
        "|---:|---|---|---|---:|---:|---:|---:|---:|---:|---:|---:|---|"
    )?;
    let t0 = report
        .laps
        .iter()
        .map(|l| l.start_time_ns)
        .min()
        .unwrap_or(0);
    for lap in &report.laps {
        // No figures after correction: the returns alone, or laps without
        // UMBmark.
        let after = lap.error_after.map_or_else(
            || [String::new(), String::new(), String::new()],
            |a| [mm(a.x_m), mm(a.y_m), deg(a.theta_rad)],
        );
        writeln!(
            out,
            "| {} | {} | {} | {} | {:.2} | {:.2} | {} | {} | {} | {} | {} | {} | {} |",
            lap.index,
            lap.input
                .file_name()
                .map_or_else(String::new, |n| n.to_string_lossy().into_owned()),
            lap.direction,
            if lap.bumps { "yes" } else { "" },
            (lap.start_time_ns - t0) as f64 * 1e-9,
            (lap.end_time_ns - lap.start_time_ns) as f64 * 1e-9,
            mm(lap.error.x_m),
            mm(lap.error.y_m),
            deg(lap.error.theta_rad),
            after[0],
            after[1],
            after[2],
            ellipse_cell(lap.ellipse_95, lap.spread)
        )?;
    }
    writeln!(out)?;
    let corrections: Vec<String> = report
        .laps
        .iter()
        .filter(|l| l.heading_correction_deg != 0.0)
        .map(|l| format!("lap {} {:+.1} deg", l.index, l.heading_correction_deg))
        .collect();
    if !corrections.is_empty() {
        writeln!(
            out,
            "Turns on the spot before the first leg (heading corrections, part of the lap): {}.\n",
            corrections.join(", ")
        )?;
    }
    if !report.skipped.is_empty() {
        writeln!(out, "## Skipped\n")?;
        writeln!(out, "| input | start (s) | end (s) | reason |")?;
        writeln!(out, "|---|---:|---:|---|")?;
        for s in &report.skipped {
            writeln!(
                out,
                "| {} | {:.2} | {:.2} | {} |",
                s.input.display(),
                (s.start_time_ns - t0) as f64 * 1e-9,
                (s.end_time_ns - t0) as f64 * 1e-9,
                s.reason
            )?;
        }
        writeln!(out)?;
    }
    if !report.warnings.is_empty() {
        writeln!(out, "## Warnings\n")?;
        for warning in &report.warnings {
            writeln!(out, "- {warning}")?;
        }
        writeln!(out)?;
    }
    writeln!(
        out,
        "Times are seconds from the first lap's start; laps run from rest to rest; errors are `absolute - calculated` in each lap's start frame (the pose at rest before it: x along its heading, y to the left)."
    )
}

/// A lap's ellipse: its semi-axes, and whether the return fell inside.
fn ellipse_cell(ellipse: Option<Ellipse>, spread: Option<LapSpread>) -> String {
    let Some(e) = ellipse else {
        return String::new();
    };
    let axes = format!("{:.1} x {:.1}", e.semi_major_m * 1e3, e.semi_minor_m * 1e3);
    match spread {
        Some(s) if s.inside_95 => format!("{axes}, inside"),
        Some(_) => format!("{axes}, outside"),
        None => axes,
    }
}

/// A number in scientific notation with four digits, and 0 as `0`.
struct Sci(f64);

impl std::fmt::Display for Sci {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        if self.0 == 0.0 {
            f.write_str("0")
        } else {
            write!(f, "{:.3e}", self.0)
        }
    }
}
