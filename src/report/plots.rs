//! SVG figures of a run, drawn with plotters' SVG backend (text as SVG
//! `<text>`, so no font files are needed to make them):
//! `return-errors.svg`, the return positions of the cw and ccw runs before
//! and after correction with their centres of gravity (Borenstein & Feng's
//! Fig. 5.10) and each lap's predicted 95% ellipse, `paths.svg`, the true,
//! raw and corrected paths, and `drive-errors.svg`, the drive-wide
//! calibration's held-out error against the distance travelled; and of a
//! fleet, `trends.svg`, each robot's `E_d`, `E_b` and `E_s` over time with
//! their standard errors.
//!
//! In: a [`Report`] and the laps' paths, or the robots' histories. Out: SVG
//! text.

use plotters::{coord::types::RangedCoordf64, prelude::*};

use super::json::Report;
use crate::{
    calibrate::umbmark::Direction,
    calibrate::{LapPaths, MAX_PATH_POINTS},
    fleet::{ErrorName, RobotHistory, seconds_of},
    math::thin,
};

const CW: RGBColor = RGBColor(230, 120, 20);
const CCW: RGBColor = RGBColor(20, 140, 200);
const TRUTH: RGBColor = RGBColor(40, 170, 70);
const RAW: RGBColor = RGBColor(220, 50, 40);
const CORRECTED: RGBColor = RGBColor(50, 100, 230);

/// The plotting library could not draw a figure.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{0}")]
pub struct PlotError(String);

type PlotResult<T> = Result<T, PlotError>;

fn err(e: impl std::fmt::Display) -> PlotError {
    PlotError(e.to_string())
}

/// A square range holding every point, with a margin, for an equal-aspect plot.
fn square_range(
    points: impl Iterator<Item = (f64, f64)>,
    min_half: f64,
) -> (std::ops::Range<f64>, std::ops::Range<f64>) {
    let (mut x0, mut x1, mut y0, mut y1) = (
        f64::INFINITY,
        f64::NEG_INFINITY,
        f64::INFINITY,
        f64::NEG_INFINITY,
    );
    for (x, y) in points.filter(|(x, y)| x.is_finite() && y.is_finite()) {
        (x0, x1, y0, y1) = (x0.min(x), x1.max(x), y0.min(y), y1.max(y));
    }
    if !x0.is_finite() {
        (x0, x1, y0, y1) = (0.0, 0.0, 0.0, 0.0);
    }
    let half = (0.5 * (x1 - x0).max(y1 - y0) * 1.15).max(min_half);
    let (cx, cy) = (0.5 * (x0 + x1), 0.5 * (y0 + y1));
    ((cx - half)..(cx + half), (cy - half)..(cy + half))
}

type Chart<'a, 'b> = ChartContext<'a, SVGBackend<'b>, Cartesian2d<RangedCoordf64, RangedCoordf64>>;

/// The frame every figure shares: a white chart with a caption, a light
/// grid, axis descriptions and a legend; `draw` adds the series.
fn figure(
    title: &str,
    (x_range, y_range): (std::ops::Range<f64>, std::ops::Range<f64>),
    (x_desc, y_desc): (&str, &str),
    legend: SeriesLabelPosition,
    draw: impl FnOnce(&mut Chart<'_, '_>) -> PlotResult<()>,
) -> PlotResult<String> {
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (780, 800)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let mut chart = ChartBuilder::on(&root)
            .caption(title, ("sans-serif", 20))
            .margin(16)
            .x_label_area_size(44)
            .y_label_area_size(64)
            .build_cartesian_2d(x_range, y_range)
            .map_err(err)?;
        chart
            .configure_mesh()
            .x_desc(x_desc)
            .y_desc(y_desc)
            .light_line_style(RGBColor(235, 235, 235))
            .draw()
            .map_err(err)?;
        draw(&mut chart)?;
        chart
            .configure_series_labels()
            .position(legend)
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .label_font(("sans-serif", 13))
            .draw()
            .map_err(err)?;
        root.present().map_err(err)?;
    }
    Ok(svg)
}

/// The return positions of every bump-free lap before and after correction,
/// in mm, with the centres of gravity; none for a report without UMBmark.
pub fn return_errors_svg(report: &Report, title: &str) -> Option<PlotResult<String>> {
    let u = report.umbmark.as_ref()?;
    Some(return_errors(
        report,
        u,
        report.after_correction.as_ref(),
        title,
    ))
}

fn return_errors(
    report: &Report,
    u: &crate::report::json::UmbmarkReport,
    after: Option<&crate::report::json::AfterReport>,
    title: &str,
) -> PlotResult<String> {
    // Without figures after correction (measured returns alone), only the
    // returns as measured, and the ellipses about the centres before.
    let as_measured = crate::report::json::AfterReport {
        e_max_syst_m: u.e_max_syst_m,
        cw: u.cw,
        ccw: u.ccw,
    };
    let a = after.unwrap_or(&as_measured);
    let laps: Vec<_> = report.laps.iter().filter(|l| !l.bumps).collect();
    let mm = |e: &crate::calibrate::umbmark::ReturnError| (e.x_m * 1e3, e.y_m * 1e3);
    let positions = |d: Direction, after: bool| -> Vec<(f64, f64)> {
        laps.iter()
            .filter(|l| l.direction == d)
            .filter_map(|l| {
                if after {
                    l.error_after.as_ref().map(mm)
                } else {
                    Some(mm(&l.error))
                }
            })
            .collect()
    };
    let centre = |f: &crate::calibrate::umbmark::DirectionFigures| (f.x_cg_m * 1e3, f.y_cg_m * 1e3);
    let series = [
        ("cw, before", positions(Direction::Cw, false), CW, true),
        ("ccw, before", positions(Direction::Ccw, false), CCW, true),
        (
            "cw, after correction",
            positions(Direction::Cw, true),
            CW,
            false,
        ),
        (
            "ccw, after correction",
            positions(Direction::Ccw, true),
            CCW,
            false,
        ),
    ];
    let series: Vec<_> = series.into_iter().filter(|s| !s.1.is_empty()).collect();
    let mut centres = vec![
        (
            centre(&u.cw),
            CW,
            format!("cw c.g. before: r = {:.1} mm", u.cw.r_cg_m * 1e3),
        ),
        (
            centre(&u.ccw),
            CCW,
            format!("ccw c.g. before: r = {:.1} mm", u.ccw.r_cg_m * 1e3),
        ),
    ];
    if after.is_some() {
        centres.extend([
            (
                centre(&a.cw),
                CW,
                format!("cw c.g. after: r = {:.1} mm", a.cw.r_cg_m * 1e3),
            ),
            (
                centre(&a.ccw),
                CCW,
                format!("ccw c.g. after: r = {:.1} mm", a.ccw.r_cg_m * 1e3),
            ),
        ]);
    }
    let extent = series
        .iter()
        .flat_map(|s| s.1.iter().copied())
        .chain(centres.iter().map(|c| c.0))
        .chain(laps.iter().flat_map(|l| {
            let cg = match l.direction {
                Direction::Cw => &a.cw,
                Direction::Ccw => &a.ccw,
            };
            let r = l.ellipse_95.map_or(0.0, |e| e.semi_major_m);
            [-r, r].map(|d| ((cg.x_cg_m + d) * 1e3, (cg.y_cg_m + d) * 1e3))
        }))
        .chain([(0.0, 0.0)]);
    figure(
        title,
        square_range(extent, 10.0),
        ("eps_x (mm), along the first leg", "eps_y (mm), to the left"),
        SeriesLabelPosition::UpperLeft,
        |chart| {
            chart
                .draw_series(std::iter::once(Cross::new(
                    (0.0, 0.0),
                    6,
                    BLACK.stroke_width(1),
                )))
                .map_err(err)?;
            for (label, points, color, filled) in &series {
                let style = if *filled {
                    color.filled()
                } else {
                    color.stroke_width(2)
                };
                chart
                    .draw_series(points.iter().map(|&p| Circle::new(p, 5, style)))
                    .map_err(err)?
                    .label(format!("{label} ({} runs)", points.len()))
                    .legend(move |(x, y)| Circle::new((x, y), 5, style));
            }
            // Each lap's predicted 95% ellipse, about its direction's centre
            // of gravity after correction: where its return should fall.
            for (direction, color, cg) in
                [(Direction::Cw, CW, &a.cw), (Direction::Ccw, CCW, &a.ccw)]
            {
                draw_ellipses(chart, &laps, direction, color, cg)?;
            }
            for (centre, color, label) in centres {
                chart
                    .draw_series(std::iter::once(Cross::new(
                        centre,
                        10,
                        color.stroke_width(3),
                    )))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| Cross::new((x, y), 6, color.stroke_width(3)));
            }
            Ok(())
        },
    )
}

/// The predicted 95% ellipses of the `direction` laps, each about the
/// centre of gravity `cg`, in mm.
fn draw_ellipses(
    chart: &mut Chart<'_, '_>,
    laps: &[&crate::report::json::LapReport],
    direction: Direction,
    color: RGBColor,
    cg: &crate::calibrate::umbmark::DirectionFigures,
) -> PlotResult<()> {
    let outlines: Vec<Vec<(f64, f64)>> = laps
        .iter()
        .filter(|l| l.direction == direction)
        .filter_map(|l| l.ellipse_95)
        .map(|e| {
            let mut points: Vec<(f64, f64)> = e
                .outline(nalgebra::Point2::new(cg.x_cg_m, cg.y_cg_m), 0.0, 72)
                .into_iter()
                .map(|p| (p.x * 1e3, p.y * 1e3))
                .collect();
            points.extend(points.first().copied());
            points
        })
        .collect();
    let any = !outlines.is_empty();
    let style = color.mix(0.6).stroke_width(1);
    let drawn = chart
        .draw_series(outlines.into_iter().map(|o| PathElement::new(o, style)))
        .map_err(err)?;
    if any {
        drawn
            .label(format!("{direction}: predicted 95% ellipses"))
            .legend(move |(x, y)| PathElement::new([(x, y), (x + 18, y)], style));
    }
    Ok(())
}

/// The drive-wide calibration's held-out RMS position error against the
/// distance travelled, with the nominal and with the fitted parameters;
/// none when the drive gives no held-out stretch.
pub fn drive_errors_svg(report: &Report, title: &str) -> Option<PlotResult<String>> {
    let rows = &report.drive.holdout.as_ref()?.by_length;
    if rows.is_empty() {
        return None;
    }
    let before: Vec<(f64, f64)> = rows
        .iter()
        .map(|r| (r.length_m, r.before_m * 1e3))
        .collect();
    let after: Vec<(f64, f64)> = rows.iter().map(|r| (r.length_m, r.after_m * 1e3)).collect();
    let x_max = rows.iter().map(|r| r.length_m).fold(0.0, f64::max) * 1.05;
    let y_max = before.iter().chain(&after).map(|p| p.1).fold(1.0, f64::max) * 1.1;
    Some(figure(
        title,
        (0.0..x_max, 0.0..y_max),
        (
            "distance travelled (m), held-out stretches",
            "RMS position error (mm)",
        ),
        SeriesLabelPosition::UpperLeft,
        |chart| {
            for (points, color, label) in [
                (&before, RAW, "nominal parameters"),
                (&after, CORRECTED, "fitted without the stretch's block"),
            ] {
                chart
                    .draw_series(LineSeries::new(
                        points.iter().copied(),
                        color.stroke_width(2),
                    ))
                    .map_err(err)?
                    .label(label)
                    .legend(move |(x, y)| {
                        PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2))
                    });
                chart
                    .draw_series(points.iter().map(|&p| Circle::new(p, 4, color.filled())))
                    .map_err(err)?;
            }
            Ok(())
        },
    ))
}

/// The true, raw and corrected paths of the laps, each in its start frame.
pub fn paths_svg(laps: &[&LapPaths], title: &str) -> PlotResult<String> {
    let extent = laps
        .iter()
        .flat_map(|l| l.truth.iter().chain(&l.raw).chain(&l.corrected))
        .copied();
    figure(
        title,
        square_range(extent, 0.5),
        (
            "x (m), lap-start frame: along the first leg",
            "y (m), lap-start frame: to the left",
        ),
        SeriesLabelPosition::LowerRight,
        |chart| {
            for (i, lap) in laps.iter().enumerate() {
                for (points, color, label) in [
                    (&lap.raw, RAW, "odometry, nominal parameters"),
                    (&lap.corrected, CORRECTED, "odometry, corrected parameters"),
                    (&lap.truth, TRUTH, "ground truth"),
                ] {
                    let drawn = chart
                        .draw_series(LineSeries::new(
                            thin(points, MAX_PATH_POINTS),
                            color.stroke_width(1),
                        ))
                        .map_err(err)?;
                    if i == 0 {
                        drawn.label(label).legend(move |(x, y)| {
                            PathElement::new([(x, y), (x + 18, y)], color.stroke_width(2))
                        });
                    }
                }
            }
            Ok(())
        },
    )
}

/// Each robot's `E_d`, `E_b` and `E_s` over time (one panel each), with
/// bars of one standard error; none when no robot has a dated calibration.
pub fn trends_svg(robots: &[RobotHistory<'_>]) -> Option<PlotResult<String>> {
    let series: Vec<(&str, Vec<(f64, &crate::fleet::Tracked)>)> = robots
        .iter()
        .map(|h| {
            let points = h
                .runs
                .iter()
                .filter_map(|r| Some((seconds_of(r.recorded.as_deref()?)?, r.tracked.as_ref()?)))
                .collect();
            (h.robot_id.as_str(), points)
        })
        .collect();
    let times: Vec<f64> = series
        .iter()
        .flat_map(|(_, points)| points.iter().map(|(t, _)| *t))
        .collect();
    let first = times.iter().copied().reduce(f64::min)?;
    let last = times.iter().copied().reduce(f64::max)?;
    Some(trends(&series, first, last))
}

const DAY_S: f64 = 86_400.0;

fn trends(
    series: &[(&str, Vec<(f64, &crate::fleet::Tracked)>)],
    first_s: f64,
    last_s: f64,
) -> PlotResult<String> {
    let span_days = ((last_s - first_s) / DAY_S).max(1.0);
    let x_range = -0.05 * span_days..span_days * 1.05;
    let date = |days: &f64| {
        chrono::DateTime::from_timestamp((first_s + days * DAY_S) as i64, 0)
            .map_or_else(String::new, |t| t.format("%Y-%m-%d").to_string())
    };
    let mut svg = String::new();
    {
        let root = SVGBackend::with_string(&mut svg, (900, 1000)).into_drawing_area();
        root.fill(&WHITE).map_err(err)?;
        let root = root
            .titled(
                "calibration over time (bars: one standard error)",
                ("sans-serif", 20),
            )
            .map_err(err)?;
        for (panel, error) in root.split_evenly((3, 1)).iter().zip(ErrorName::ALL) {
            let values = series.iter().flat_map(|(_, points)| {
                points.iter().filter_map(|(_, t)| {
                    let v = t.value(error)?;
                    let se = t.standard_error(error).unwrap_or(0.0);
                    Some([v - se, v + se])
                })
            });
            let (lo, hi) = values
                .flatten()
                .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), v| {
                    (lo.min(v), hi.max(v))
                });
            let (lo, hi) = if lo.is_finite() { (lo, hi) } else { (1.0, 1.0) };
            let pad = ((hi - lo) * 0.1).max(1e-4);
            let mut chart = ChartBuilder::on(panel)
                .margin(12)
                .x_label_area_size(36)
                .y_label_area_size(80)
                .build_cartesian_2d(x_range.clone(), (lo - pad)..(hi + pad))
                .map_err(err)?;
            chart
                .configure_mesh()
                .x_labels(6)
                .x_label_formatter(&date)
                .y_desc(error.to_string())
                .y_label_formatter(&|v| format!("{v:.5}"))
                .light_line_style(RGBColor(235, 235, 235))
                .draw()
                .map_err(err)?;
            for (i, (robot, points)) in series.iter().enumerate() {
                let color = Palette99::pick(i).to_rgba();
                let at: Vec<(f64, f64, Option<f64>)> = points
                    .iter()
                    .filter_map(|(t, tracked)| {
                        Some((
                            (t - first_s) / DAY_S,
                            tracked.value(error)?,
                            tracked.standard_error(error),
                        ))
                    })
                    .collect();
                if at.is_empty() {
                    continue;
                }
                chart
                    .draw_series(LineSeries::new(at.iter().map(|(x, y, _)| (*x, *y)), color))
                    .map_err(err)?
                    .label(*robot)
                    .legend(move |(x, y)| {
                        PathElement::new(vec![(x, y), (x + 16, y)], color.stroke_width(2))
                    });
                chart
                    .draw_series(
                        at.iter()
                            .map(|(x, y, _)| Circle::new((*x, *y), 3, color.filled())),
                    )
                    .map_err(err)?;
                chart
                    .draw_series(at.iter().filter_map(|(x, y, se)| {
                        let se = (*se)?;
                        Some(PathElement::new(vec![(*x, y - se), (*x, y + se)], color))
                    }))
                    .map_err(err)?;
            }
            chart
                .configure_series_labels()
                .position(SeriesLabelPosition::UpperLeft)
                .background_style(WHITE.mix(0.85))
                .border_style(BLACK)
                .label_font(("sans-serif", 12))
                .draw()
                .map_err(err)?;
        }
        root.present().map_err(err)?;
    }
    Ok(svg)
}
