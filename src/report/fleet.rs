//! `fleet.md`: the runs of each robot in time order, the calibration
//! followed from run to run with its standard errors, and how far it moved
//! since the run before.
//!
//! In: the robots' histories ([`RobotHistory`]) and the runs that name no
//! robot. Out: Markdown text.

use std::io::Write;

use crate::{
    batch::{RunRow, Status},
    fleet::{ErrorName, RobotHistory, Tracked},
};

/// Writes `fleet.md`.
pub fn render(
    robots: &[RobotHistory<'_>],
    unnamed: &[&RunRow],
    out: &mut impl Write,
) -> std::io::Result<()> {
    let runs: usize = robots
        .iter()
        .map(|h| h.runs.len() + h.undated_or_failed.len())
        .sum();
    writeln!(out, "# Fleet\n")?;
    writeln!(
        out,
        "{} robots, {} runs; {} runs name no robot.\n",
        robots.len(),
        runs,
        unnamed.len()
    )?;
    writeln!(
        out,
        "Each run's calibration is its laps' exact calibration, else its drive-wide calibration, else UMBmark's E_d and E_b (no E_s); ± one standard error.\n"
    )?;
    writeln!(
        out,
        "| robot | runs | last run | recorded | calibration | E_d | E_b | E_s |"
    )?;
    writeln!(out, "|---|---:|---|---|---|---:|---:|---:|")?;
    for history in robots {
        let count = history.runs.len() + history.undated_or_failed.len();
        match history.latest() {
            Some(row) => writeln!(
                out,
                "| {} | {count} | {} | {} | {} |",
                history.robot_id,
                row.name,
                row.recorded.as_deref().unwrap_or(""),
                cells(row.tracked.as_ref()),
            )?,
            None => writeln!(
                out,
                "| {} | {count} | - | - | - | - | - | - |",
                history.robot_id
            )?,
        }
    }
    for history in robots {
        writeln!(out, "\n## {}\n", history.robot_id)?;
        if !history.runs.is_empty() {
            writeln!(
                out,
                "| run | recorded | calibration | E_d | E_b | E_s | change since the run before | status |"
            )?;
            writeln!(out, "|---|---|---|---:|---:|---:|---|---|")?;
            let mut before: Option<&Tracked> = None;
            for row in &history.runs {
                let tracked = row.tracked.as_ref();
                let change = match (before, tracked) {
                    (Some(b), Some(t)) => change(b, t),
                    _ => "-".to_string(),
                };
                writeln!(
                    out,
                    "| {} | {} | {} | {change} | {} |",
                    row.name,
                    row.recorded.as_deref().unwrap_or(""),
                    cells(tracked),
                    status(row),
                )?;
                before = tracked;
            }
        }
        if !history.undated_or_failed.is_empty() {
            writeln!(out, "\nNot in the history (no date or no calibration):\n")?;
            for row in &history.undated_or_failed {
                writeln!(out, "- {}", described(row))?;
            }
        }
    }
    if !unnamed.is_empty() {
        writeln!(out, "\n## Runs that name no robot\n")?;
        for row in unnamed {
            writeln!(out, "- {}", described(row))?;
        }
    }
    Ok(())
}

/// The cells of a calibration: where it comes from, `E_d`, `E_b`, `E_s`.
fn cells(tracked: Option<&Tracked>) -> String {
    match tracked {
        Some(t) => format!(
            "{} | {} | {} | {}",
            t.source,
            value(t, ErrorName::Ed),
            value(t, ErrorName::Eb),
            value(t, ErrorName::Es)
        ),
        None => "- | - | - | -".to_string(),
    }
}

/// A value with its standard error, or `-`.
fn value(tracked: &Tracked, error: ErrorName) -> String {
    match (tracked.value(error), tracked.standard_error(error)) {
        (Some(v), Some(se)) => format!("{v:.6} ± {se:.6}"),
        (Some(v), None) => format!("{v:.6}"),
        _ => "-".to_string(),
    }
}

/// The change of each error both calibrations have.
fn change(before: &Tracked, after: &Tracked) -> String {
    let parts: Vec<String> = ErrorName::ALL
        .iter()
        .filter_map(|&e| Some(format!("{e} {:+.6}", after.value(e)? - before.value(e)?)))
        .collect();
    if parts.is_empty() {
        "-".to_string()
    } else {
        parts.join(", ")
    }
}

fn status(row: &RunRow) -> &'static str {
    match row.status {
        Status::Ok => "ok",
        Status::Partial => "partial",
        Status::Failed => "failed",
    }
}

/// A run in a list: its name, date and status, and why it failed.
fn described(row: &RunRow) -> String {
    let mut text = format!("{} ({}", row.name, status(row));
    if let Some(recorded) = &row.recorded {
        text.push_str(&format!(", recorded {recorded}"));
    }
    text.push(')');
    if row.status == Status::Failed
        && let Some(note) = &row.note
    {
        text.push_str(&format!(": {note}"));
    }
    text
}
