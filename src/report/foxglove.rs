//! Foxglove renderings of a calibration: the `/umbmark/laps` scene (paths,
//! start and end points, centres of gravity with labels), the
//! `/umbmark/calibration` message and the `umbmark.calibration` metadata.
//!
//! In: a [`Calibration`] and the paths the pipeline dead-reckoned. Out:
//! Foxglove and umbmark protobuf messages, ready to encode.

use std::collections::BTreeMap;

use foxglove::messages::{
    Color, LinePrimitive, Point3, Pose, Quaternion, SceneEntity, SceneUpdate, SpherePrimitive,
    TextPrimitive, Vector3,
};
use nalgebra::Point2;

use crate::{
    calibrate::umbmark::Direction,
    calibrate::uncertainty::Ellipse,
    calibrate::{Calibration, Lap, LapCalibration, lap_sets},
    output::encode::{foxglove_timestamp, timestamp},
    proto,
    report::json::error_kind_label,
};

/// Colour of the ground-truth path.
pub const TRUTH_COLOR: [f64; 4] = [0.25, 0.85, 0.35, 1.0];
/// Colour of the nominal (raw) odometry.
pub const RAW_COLOR: [f64; 4] = [0.95, 0.3, 0.25, 1.0];
/// Colour of the corrected odometry.
pub const CORRECTED_COLOR: [f64; 4] = [0.3, 0.6, 1.0, 1.0];

/// Most points drawn per path.
const MAX_POINTS: usize = 2000;

fn color([r, g, b, a]: [f64; 4]) -> Option<Color> {
    Some(Color { r, g, b, a })
}

fn point(p: Point2<f64>) -> Point3 {
    Point3 {
        x: p.x,
        y: p.y,
        z: 0.0,
    }
}

fn at(p: Point2<f64>) -> Option<Pose> {
    Some(Pose {
        position: Some(Vector3 {
            x: p.x,
            y: p.y,
            z: 0.0,
        }),
        orientation: Some(Quaternion {
            x: 0.0,
            y: 0.0,
            z: 0.0,
            w: 1.0,
        }),
    })
}

fn line(path: &[Point2<f64>], rgba: [f64; 4]) -> LinePrimitive {
    let step = path.len().div_ceil(MAX_POINTS).max(1);
    let mut points: Vec<Point3> = path.iter().step_by(step).map(|&p| point(p)).collect();
    if let Some(&last) = path.last()
        && !(path.len() - 1).is_multiple_of(step)
    {
        points.push(point(last));
    }
    LinePrimitive {
        r#type: foxglove::messages::line_primitive::Type::LineStrip as i32,
        pose: at(Point2::origin()),
        thickness: 0.015,
        scale_invariant: false,
        points,
        color: color(rgba),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

fn sphere(p: Point2<f64>, size_m: f64, rgba: [f64; 4]) -> SpherePrimitive {
    SpherePrimitive {
        pose: at(p),
        size: Some(Vector3 {
            x: size_m,
            y: size_m,
            z: size_m,
        }),
        color: color(rgba),
    }
}

fn text(p: Point2<f64>, text: String, rgba: [f64; 4]) -> TextPrimitive {
    TextPrimitive {
        pose: at(p),
        billboard: true,
        font_size: 14.0,
        scale_invariant: true,
        color: color(rgba),
        text,
    }
}

fn end(path: &[Point2<f64>]) -> Point2<f64> {
    path.last().copied().unwrap_or_else(Point2::origin)
}

/// Colour of the predicted 95% ellipses.
pub const ELLIPSE_COLOR: [f64; 4] = [0.55, 0.75, 1.0, 0.8];

/// Points on the outline of a drawn ellipse.
const ELLIPSE_POINTS: usize = 48;

/// An ellipse (world frame) as a closed line.
fn ellipse_line(centre: Point2<f64>, ellipse: &Ellipse, thickness: f64) -> LinePrimitive {
    LinePrimitive {
        r#type: foxglove::messages::line_primitive::Type::LineLoop as i32,
        pose: at(Point2::origin()),
        thickness,
        scale_invariant: false,
        points: ellipse
            .outline(centre, 0.0, ELLIPSE_POINTS)
            .into_iter()
            .map(point)
            .collect(),
        color: color(ELLIPSE_COLOR),
        colors: Vec::new(),
        indices: Vec::new(),
    }
}

/// The scene entity of one lap: its true, raw and corrected paths, its start
/// and the three end points, and the predicted 95% ellipses along the
/// corrected path (world frame, the last one at its end).
pub fn lap_entity(
    index: usize,
    lap: &Lap,
    [truth, raw_path, corrected_path]: [&[Point2<f64>]; 3],
    ellipses: &[(Point2<f64>, Ellipse)],
    frame_id: &str,
) -> SceneUpdate {
    let mut lines = vec![
        line(truth, TRUTH_COLOR),
        line(raw_path, RAW_COLOR),
        line(corrected_path, CORRECTED_COLOR),
    ];
    let last = ellipses.len().saturating_sub(1);
    lines.extend(ellipses.iter().enumerate().map(|(i, (centre, ellipse))| {
        ellipse_line(*centre, ellipse, if i == last { 0.012 } else { 0.005 })
    }));
    let after_mm = lap.after.error.x_m.hypot(lap.after.error.y_m) * 1e3;
    let lap = &lap.measured;
    let start: Point2<f64> = lap.start_in_world.translation.vector.into();
    let error_mm = lap.error.x_m.hypot(lap.error.y_m) * 1e3;
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![SceneEntity {
            timestamp: Some(foxglove_timestamp(lap.window.end_time_ns)),
            frame_id: frame_id.to_string(),
            id: format!("lap-{index}"),
            lifetime: None,
            frame_locked: false,
            metadata: Vec::new(),
            lines,
            spheres: vec![
                sphere(start, 0.06, [1.0, 0.85, 0.2, 1.0]),
                sphere(
                    lap.end_in_world.translation.vector.into(),
                    0.05,
                    TRUTH_COLOR,
                ),
                sphere(end(raw_path), 0.05, RAW_COLOR),
                sphere(end(corrected_path), 0.05, CORRECTED_COLOR),
            ],
            texts: vec![text(
                end(raw_path),
                format!(
                    "lap {index} {}: {error_mm:.1} mm -> {after_mm:.1} mm",
                    lap.window.direction
                ),
                RAW_COLOR,
            )],
            ..Default::default()
        }],
    }
}

/// The scene entity of the centres of gravity: each direction's centre of
/// gravity of the return positions, drawn from that direction's first lap
/// start, labelled with the figures.
pub fn centres_entity(
    umbmark: &LapCalibration,
    laps: &[&Lap],
    frame_id: &str,
    time_ns: i64,
) -> SceneUpdate {
    let f = &umbmark.figures;
    let mut entity = SceneEntity {
        timestamp: Some(foxglove_timestamp(time_ns)),
        frame_id: frame_id.to_string(),
        id: "centres-of-gravity".to_string(),
        ..Default::default()
    };
    let firsts = lap_sets(laps, false).map(|set| set.first().map(|l| &l.measured));
    for (direction, figures, rgba) in [
        (Direction::Cw, &f.cw, [1.0, 0.6, 0.1, 1.0]),
        (Direction::Ccw, &f.ccw, [0.2, 0.9, 0.9, 1.0]),
    ] {
        let Some(first) = firsts.get(direction) else {
            continue;
        };
        let cg = first.start_in_world * Point2::new(figures.x_cg_m, figures.y_cg_m);
        entity.spheres.push(sphere(cg, 0.08, rgba));
        entity.texts.push(text(
            cg,
            format!(
                "{direction} centre of gravity ({:+.1}, {:+.1}) mm, r {:.1} mm",
                figures.x_cg_m * 1e3,
                figures.y_cg_m * 1e3,
                figures.r_cg_m * 1e3
            ),
            rgba,
        ));
    }
    if let Some(first) = laps.first() {
        entity.texts.push(text(
            first.measured.start_in_world.translation.vector.into(),
            format!(
                "E_max,syst {:.1} mm -> {:.1} mm, E_d {:.6}, E_b {:.6}",
                f.e_max_syst_m * 1e3,
                umbmark.after.figures.e_max_syst_m * 1e3,
                f.e_d,
                f.e_b
            ),
            [1.0, 1.0, 1.0, 1.0],
        ));
    }
    SceneUpdate {
        deletions: Vec::new(),
        entities: vec![entity],
    }
}

/// The `/umbmark/calibration` message.
pub fn calibration_message(calibration: &Calibration, time_ns: i64) -> proto::Calibration {
    let umbmark = calibration.umbmark.as_ref().ok();
    let c = calibration.correction();
    let robot = &calibration.run.robot;
    let drive = calibration.drive.as_ref();
    let message = proto::Calibration {
        timestamp: Some(timestamp(time_ns)),
        nominal_wheelbase_m: robot.wheelbase_m,
        nominal_wheel_diameter_m: robot.wheel_diameter_m,
        wheelbase_m: c.wheelbase_m,
        left_wheel_diameter_m: c.left_wheel_diameter_m,
        right_wheel_diameter_m: c.right_wheel_diameter_m,
        c_l: c.c_l,
        c_r: c.c_r,
        square_side_m: calibration.run.square_side_m,
        umbmark_refused: calibration
            .umbmark
            .as_ref()
            .err()
            .cloned()
            .unwrap_or_default(),
        drive_refused: drive.err().map(ToString::to_string).unwrap_or_default(),
        drive_e_d: drive.map_or(0.0, |d| d.errors.e_d),
        drive_e_b: drive.map_or(0.0, |d| d.errors.e_b),
        drive_e_s: drive.map_or(0.0, |d| d.errors.e_s),
        drive_e_d_se: drive.map_or(0.0, |d| d.standard_errors.e_d),
        drive_e_b_se: drive.map_or(0.0, |d| d.standard_errors.e_b),
        drive_e_s_se: drive.map_or(0.0, |d| d.standard_errors.e_s),
        drive_holdout_before_m: drive.ok().and_then(|d| d.holdout.before_m).unwrap_or(0.0),
        drive_holdout_after_m: drive.ok().and_then(|d| d.holdout.after_m).unwrap_or(0.0),
        drive_clock_offset_s: drive.ok().and_then(|d| d.clock.offset_s).unwrap_or(0.0),
        drive_clock_offset_se_s: drive
            .ok()
            .and_then(|d| d.clock.standard_error_s)
            .unwrap_or(0.0),
        drive_clock_offset_used: drive.is_ok_and(|d| d.clock.used),
        measured_returns: calibration
            .run
            .measured_returns
            .as_ref()
            .map(|p| p.display().to_string())
            .unwrap_or_default(),
        ..Default::default()
    };
    match umbmark {
        Some(u) => with_umbmark(message, u),
        None => message,
    }
}

/// The message's UMBmark fields.
fn with_umbmark(message: proto::Calibration, umbmark: &LapCalibration) -> proto::Calibration {
    let f = &umbmark.figures;
    let exact = umbmark.exact.as_ref();
    let fit = exact.ok().map(|e| &e.fit);
    let noise = umbmark.wheel_noise.as_ref();
    proto::Calibration {
        laps_cw: f.cw.runs as u32,
        laps_ccw: f.ccw.runs as u32,
        x_cg_cw_m: f.cw.x_cg_m,
        y_cg_cw_m: f.cw.y_cg_m,
        x_cg_ccw_m: f.ccw.x_cg_m,
        y_cg_ccw_m: f.ccw.y_cg_m,
        r_cg_cw_m: f.cw.r_cg_m,
        r_cg_ccw_m: f.ccw.r_cg_m,
        e_max_syst_m: f.e_max_syst_m,
        e_max_syst_after_m: umbmark.after.figures.e_max_syst_m,
        alpha_deg: f.alpha_deg,
        beta_deg: f.beta_deg,
        alpha_y_deg: f.alpha_y_deg,
        beta_y_deg: f.beta_y_deg,
        e_d: f.e_d,
        e_b: f.e_b,
        error_type: error_kind_label(f.error_type).to_string(),
        e_theta_nonsys_avrg_rad: umbmark
            .nonsystematic
            .map_or(0.0, |n| n.e_theta_nonsys_avrg_rad),
        bump_runs: umbmark.nonsystematic.map_or(0, |n| n.runs as u32),
        e_max_syst_after_loo_m: umbmark.after.leave_one_out.map_or(0.0, |f| f.e_max_syst_m),
        exact_refused: exact.err().map(ToString::to_string).unwrap_or_default(),
        exact_e_d: fit.map_or(0.0, |f| f.errors.e_d),
        exact_e_b: fit.map_or(0.0, |f| f.errors.e_b),
        exact_e_s: fit.map_or(0.0, |f| f.errors.e_s),
        exact_e_d_se: fit.map_or(0.0, |f| f.standard_errors.e_d),
        exact_e_b_se: fit.map_or(0.0, |f| f.standard_errors.e_b),
        exact_e_s_se: fit.map_or(0.0, |f| f.standard_errors.e_s),
        exact_e_max_syst_after_loo_m: exact.ok().map_or(0.0, |e| e.figures_loo.e_max_syst_m),
        k_right_m: noise.map_or(0.0, |n| n.noise.k_right_m),
        k_left_m: noise.map_or(0.0, |n| n.noise.k_left_m),
        share_inside_95: noise.map_or(0.0, |n| n.share_inside_95),
        ..message
    }
}

/// The `umbmark.calibration` metadata record.
pub fn calibration_metadata(calibration: &Calibration) -> BTreeMap<String, String> {
    let c = calibration.correction();
    let umbmark = calibration.umbmark.as_ref().ok();
    [
        ("wheelbase_m", c.wheelbase_m),
        ("left_wheel_diameter_m", c.left_wheel_diameter_m),
        ("right_wheel_diameter_m", c.right_wheel_diameter_m),
        ("c_l", c.c_l),
        ("c_r", c.c_r),
    ]
    .into_iter()
    .chain(umbmark.into_iter().flat_map(|u| {
        [
            ("e_d", u.figures.e_d),
            ("e_b", u.figures.e_b),
            ("e_max_syst_m", u.figures.e_max_syst_m),
            ("e_max_syst_after_m", u.after.figures.e_max_syst_m),
        ]
    }))
    .chain(
        umbmark
            .and_then(|u| u.exact.as_ref().ok())
            .into_iter()
            .flat_map(|e| {
                [
                    ("exact_e_d", e.fit.errors.e_d),
                    ("exact_e_b", e.fit.errors.e_b),
                    ("exact_e_s", e.fit.errors.e_s),
                ]
            }),
    )
    .chain(calibration.drive.as_ref().ok().into_iter().flat_map(|d| {
        [
            ("drive_e_d", d.errors.e_d),
            ("drive_e_b", d.errors.e_b),
            ("drive_e_s", d.errors.e_s),
        ]
    }))
    .map(|(k, v)| (k.to_string(), v.to_string()))
    .collect()
}
