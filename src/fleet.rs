//! Stage `fleet`: runs as calibrations of robots over time. Which robot a
//! run calibrated and when it was recorded, the calibration followed from
//! run to run, the runs of each robot in time order, and the drift of each
//! robot's calibration since its last one.
//!
//! In: per run its recordings' paths, their metadata and start time (or a
//! summary's rows). Out: a robot id and date per run ([`RunIdentity`]),
//! [`Tracked`] calibrations, [`RobotHistory`]s and [`Drift`]s.

use std::collections::BTreeMap;

use crate::{
    batch::RunRow,
    calibrate::{Calibration, exact::WheelErrors},
};

/// How a run's robot is named: `--robot-id`, else the first capture group
/// (or the whole match) of `--robot-id-pattern` in a recording's path,
/// else a key of a recording's metadata record.
#[derive(Debug, Clone)]
pub struct RobotIdOptions {
    /// The id of every run (`--robot-id`).
    pub id: Option<String>,
    /// A pattern over the recording's path (`--robot-id-pattern`).
    pub pattern: Option<regex::Regex>,
    /// The metadata record and key that name the robot
    /// (`--robot-id-key RECORD.KEY`).
    pub metadata: (String, String),
}

/// The metadata record whose key names the robot, by default.
pub const ROBOT_ID_RECORD: &str = crate::config::ROBOT_RECORD;
/// The key of [`ROBOT_ID_RECORD`] that names the robot, by default.
pub const ROBOT_ID_KEY: &str = "robot_id";

impl Default for RobotIdOptions {
    fn default() -> Self {
        Self {
            id: None,
            pattern: None,
            metadata: (ROBOT_ID_RECORD.to_string(), ROBOT_ID_KEY.to_string()),
        }
    }
}

impl PartialEq for RobotIdOptions {
    fn eq(&self, other: &Self) -> bool {
        self.id == other.id
            && self.pattern.as_ref().map(regex::Regex::as_str)
                == other.pattern.as_ref().map(regex::Regex::as_str)
            && self.metadata == other.metadata
    }
}

impl RobotIdOptions {
    /// The robot of a recording at `path` whose metadata records are
    /// `metadata` (the last record of a name counts).
    pub fn robot_of(
        &self,
        path: &str,
        metadata: &[(String, BTreeMap<String, String>)],
    ) -> Option<String> {
        if let Some(id) = &self.id {
            return Some(id.clone());
        }
        if let Some(pattern) = &self.pattern {
            let captures = pattern.captures(path)?;
            let found = captures.get(1).or_else(|| captures.get(0))?;
            return Some(found.as_str().to_string()).filter(|s| !s.is_empty());
        }
        let (record, key) = &self.metadata;
        metadata
            .iter()
            .rev()
            .find(|(name, _)| name == record)
            .and_then(|(_, values)| values.get(key))
            .map(|id| id.trim().to_string())
            .filter(|id| !id.is_empty())
    }
}

/// Which robot a run calibrated, and when it was recorded.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RunIdentity {
    /// The robot, when the run names one.
    pub robot_id: Option<String>,
    /// The first message's log time, UTC, RFC 3339 (seconds), when it is a
    /// wall-clock time.
    pub recorded: Option<String>,
    /// Why the identity is incomplete or ambiguous, for the run's notes.
    pub warnings: Vec<String>,
}

/// Log times before this are not wall-clock times (simulated time, time
/// since boot): 2000-01-01T00:00:00Z, ns.
const EARLIEST_WALL_CLOCK_NS: u64 = 946_684_800_000_000_000;

/// The date of a log time, UTC, RFC 3339 to the second; `None` before 2000
/// (not a wall-clock time).
pub fn recorded_at(log_time_ns: u64) -> Option<String> {
    if log_time_ns < EARLIEST_WALL_CLOCK_NS {
        return None;
    }
    let seconds = i64::try_from(log_time_ns / 1_000_000_000).ok()?;
    let time = chrono::DateTime::from_timestamp(seconds, 0)?;
    Some(time.to_rfc3339_opts(chrono::SecondsFormat::Secs, true))
}

/// Seconds since 1970 of an RFC 3339 date (as [`recorded_at`] writes them).
pub fn seconds_of(recorded: &str) -> Option<f64> {
    chrono::DateTime::parse_from_rfc3339(recorded)
        .ok()
        .map(|t| t.timestamp() as f64)
}

/// The identity of a run over `recordings` (path, metadata records, first
/// log time): the first recording's robot and time; recordings that name
/// other robots are a warning and leave the robot unnamed.
pub fn identify<'a>(
    options: &RobotIdOptions,
    recordings: impl IntoIterator<
        Item = (
            &'a str,
            &'a [(String, BTreeMap<String, String>)],
            Option<u64>,
        ),
    >,
) -> RunIdentity {
    let mut robots = Vec::new();
    let mut first_time = None;
    for (path, metadata, start_ns) in recordings {
        robots.push((path, options.robot_of(path, metadata)));
        if let Some(start_ns) = start_ns {
            first_time = Some(first_time.map_or(start_ns, |t: u64| t.min(start_ns)));
        }
    }
    let mut identity = RunIdentity {
        recorded: first_time.and_then(recorded_at),
        ..RunIdentity::default()
    };
    if first_time.is_some() && identity.recorded.is_none() {
        identity.warnings.push(
            "the log times are not wall-clock times (before 2000): the run has no date".to_string(),
        );
    }
    let named: Vec<&String> = robots.iter().filter_map(|(_, r)| r.as_ref()).collect();
    match named.first() {
        Some(first) if named.iter().all(|r| r == first) => {
            identity.robot_id = Some((*first).clone());
        }
        Some(_) => identity.warnings.push(format!(
            "the recordings name different robots ({}): the run has no robot id",
            robots
                .iter()
                .map(|(path, robot)| format!("{path}: {}", robot.as_deref().unwrap_or("none")))
                .collect::<Vec<_>>()
                .join(", ")
        )),
        None => {}
    }
    identity
}

/// The calibration of a run followed over time: the exact calibration of
/// its laps when there is one, else the drive-wide calibration, else
/// UMBmark's figures (no `E_s`, no standard errors).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Tracked {
    /// Where it comes from.
    pub source: TrackedSource,
    /// `E_d`.
    pub e_d: f64,
    /// `E_b`.
    pub e_b: f64,
    /// `E_s`, when the calibration fits it.
    pub e_s: Option<f64>,
    /// Standard errors of `E_d`, `E_b`, `E_s`, when the calibration has them.
    pub standard_errors: Option<WheelErrors>,
}

/// Which calibration a [`Tracked`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrackedSource {
    /// The exact calibration of the laps.
    Exact,
    /// The drive-wide calibration.
    Drive,
    /// UMBmark's `E_d` and `E_b`.
    Umbmark,
}

impl std::fmt::Display for TrackedSource {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            TrackedSource::Exact => "exact",
            TrackedSource::Drive => "drive-wide",
            TrackedSource::Umbmark => "UMBmark",
        })
    }
}

impl Tracked {
    /// The calibration a run is followed by.
    pub fn of(calibration: &Calibration) -> Option<Self> {
        let umbmark = calibration.umbmark.as_ref().ok();
        let fitted = |source, errors: WheelErrors, standard_errors| Self {
            source,
            e_d: errors.e_d,
            e_b: errors.e_b,
            e_s: Some(errors.e_s),
            standard_errors: Some(standard_errors),
        };
        if let Some(exact) = umbmark.and_then(|u| u.exact.as_ref().ok()) {
            return Some(fitted(
                TrackedSource::Exact,
                exact.fit.errors,
                exact.fit.standard_errors,
            ));
        }
        if let Ok(drive) = &calibration.drive {
            return Some(fitted(
                TrackedSource::Drive,
                drive.errors,
                drive.standard_errors,
            ));
        }
        umbmark.map(|u| Self {
            source: TrackedSource::Umbmark,
            e_d: u.figures.e_d,
            e_b: u.figures.e_b,
            e_s: None,
            standard_errors: None,
        })
    }

    /// The value of one of the errors.
    pub fn value(&self, error: ErrorName) -> Option<f64> {
        match error {
            ErrorName::Ed => Some(self.e_d),
            ErrorName::Eb => Some(self.e_b),
            ErrorName::Es => self.e_s,
        }
    }

    /// The standard error of one of the errors.
    pub fn standard_error(&self, error: ErrorName) -> Option<f64> {
        self.standard_errors.map(|se| match error {
            ErrorName::Ed => se.e_d,
            ErrorName::Eb => se.e_b,
            ErrorName::Es => se.e_s,
        })
    }
}

/// One of the three errors followed over time.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
pub enum ErrorName {
    /// `E_d`, the ratio of the wheel diameters.
    Ed,
    /// `E_b`, the wheelbase's.
    Eb,
    /// `E_s`, the scale's.
    Es,
}

impl ErrorName {
    /// All three, in the order reports list them.
    pub const ALL: [ErrorName; 3] = [ErrorName::Ed, ErrorName::Eb, ErrorName::Es];
}

impl std::fmt::Display for ErrorName {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            ErrorName::Ed => "E_d",
            ErrorName::Eb => "E_b",
            ErrorName::Es => "E_s",
        })
    }
}

/// The calibrated runs of one robot, by date (then name).
#[derive(Debug, Clone)]
pub struct RobotHistory<'a> {
    /// The robot.
    pub robot_id: String,
    /// Its runs that have a date and a tracked calibration, oldest first.
    pub runs: Vec<&'a RunRow>,
    /// Its runs without a date or without a calibration.
    pub undated_or_failed: Vec<&'a RunRow>,
}

impl<'a> RobotHistory<'a> {
    /// The last calibration of the robot.
    pub fn latest(&self) -> Option<&'a RunRow> {
        self.runs.last().copied()
    }
}

/// The runs of `rows` grouped by robot (by robot id), and the runs that
/// name no robot.
pub fn by_robot<'a>(
    rows: impl IntoIterator<Item = &'a RunRow>,
) -> (Vec<RobotHistory<'a>>, Vec<&'a RunRow>) {
    let mut robots: BTreeMap<&str, RobotHistory<'a>> = BTreeMap::new();
    let mut unnamed = Vec::new();
    for row in rows {
        let Some(robot_id) = row.robot_id.as_deref() else {
            unnamed.push(row);
            continue;
        };
        let history = robots.entry(robot_id).or_insert_with(|| RobotHistory {
            robot_id: robot_id.to_string(),
            runs: Vec::new(),
            undated_or_failed: Vec::new(),
        });
        if row.recorded.is_some() && row.tracked.is_some() {
            history.runs.push(row);
        } else {
            history.undated_or_failed.push(row);
        }
    }
    let mut robots: Vec<_> = robots.into_values().collect();
    for history in &mut robots {
        history
            .runs
            .sort_by(|a, b| (&a.recorded, &a.name).cmp(&(&b.recorded, &b.name)));
        history
            .undated_or_failed
            .sort_by(|a, b| a.name.cmp(&b.name));
    }
    unnamed.sort_by(|a, b| a.name.cmp(&b.name));
    (robots, unnamed)
}

/// How far a robot's calibration moved from its last one before.
#[derive(Debug, Clone, PartialEq)]
pub struct Drift {
    /// The robot.
    pub robot_id: String,
    /// The error.
    pub error: ErrorName,
    /// The earlier run: name, date, value.
    pub before: (String, String, f64),
    /// The later run: name, date, value.
    pub after: (String, String, f64),
}

impl Drift {
    /// The change, later minus earlier.
    pub fn change(&self) -> f64 {
        self.after.2 - self.before.2
    }
}

/// For each robot of `current`, its latest calibration against its last
/// calibration in `baseline` recorded before it (or, when none is, the last
/// in `baseline`, the same run excepted); one entry per error that both
/// have. Robots without one in `baseline` are listed apart.
pub fn drifts(current: &[RunRow], baseline: &[RunRow]) -> (Vec<Drift>, Vec<String>) {
    let (now, _) = by_robot(current);
    let (then, _) = by_robot(baseline);
    let then: BTreeMap<&str, &RobotHistory<'_>> =
        then.iter().map(|h| (h.robot_id.as_str(), h)).collect();
    let mut drifts = Vec::new();
    let mut new_robots = Vec::new();
    for history in &now {
        let Some(latest) = history.latest() else {
            continue;
        };
        let earlier = then.get(history.robot_id.as_str()).and_then(|h| {
            h.runs
                .iter()
                .rev()
                .find(|r| r.recorded < latest.recorded && r.name != latest.name)
                .or_else(|| h.runs.iter().rev().find(|r| r.name != latest.name))
        });
        let Some(earlier) = earlier else {
            new_robots.push(history.robot_id.clone());
            continue;
        };
        let (Some(a), Some(b)) = (&earlier.tracked, &latest.tracked) else {
            continue;
        };
        for error in ErrorName::ALL {
            if let (Some(x), Some(y)) = (a.value(error), b.value(error)) {
                drifts.push(Drift {
                    robot_id: history.robot_id.clone(),
                    error,
                    before: (
                        earlier.name.clone(),
                        earlier.recorded.clone().unwrap_or_default(),
                        x,
                    ),
                    after: (
                        latest.name.clone(),
                        latest.recorded.clone().unwrap_or_default(),
                        y,
                    ),
                });
            }
        }
    }
    (drifts, new_robots)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn metadata(id: &str) -> Vec<(String, BTreeMap<String, String>)> {
        vec![(
            ROBOT_ID_RECORD.to_string(),
            BTreeMap::from([(ROBOT_ID_KEY.to_string(), id.to_string())]),
        )]
    }

    #[test]
    fn the_flag_wins_then_the_pattern_then_the_metadata() {
        let path = "s3://bags/robot-7/2026-12-01.mcap";
        let mut options = RobotIdOptions::default();
        assert_eq!(options.robot_of(path, &metadata("r9")), Some("r9".into()));
        assert_eq!(options.robot_of(path, &[]), None);
        options.pattern = Some(regex::Regex::new(r"(robot-\d+)/").unwrap());
        assert_eq!(
            options.robot_of(path, &metadata("r9")),
            Some("robot-7".into())
        );
        assert_eq!(options.robot_of("other.mcap", &metadata("r9")), None);
        options.id = Some("given".into());
        assert_eq!(options.robot_of(path, &[]), Some("given".into()));
    }

    #[test]
    fn dates_are_utc_seconds_and_only_wall_clock() {
        assert_eq!(
            recorded_at(1_765_000_000_123_456_789).as_deref(),
            Some("2025-12-06T05:46:40Z")
        );
        assert_eq!(seconds_of("2025-12-06T05:46:40Z"), Some(1_765_000_000.0));
        assert_eq!(recorded_at(5_000_000_000), None);
        let identity = identify(
            &RobotIdOptions::default(),
            [("a.mcap", &metadata("r1")[..], Some(5_000_000_000))],
        );
        assert_eq!(identity.robot_id.as_deref(), Some("r1"));
        assert_eq!(identity.recorded, None);
        assert_eq!(identity.warnings.len(), 1, "{:?}", identity.warnings);
    }

    #[test]
    fn recordings_of_different_robots_name_none() {
        let (a, b) = (metadata("r1"), metadata("r2"));
        let identity = identify(
            &RobotIdOptions::default(),
            [
                ("a.mcap", &a[..], Some(EARLIEST_WALL_CLOCK_NS + 10)),
                ("b.mcap", &b[..], Some(EARLIEST_WALL_CLOCK_NS)),
            ],
        );
        assert_eq!(identity.robot_id, None);
        assert!(identity.warnings[0].contains("a.mcap: r1"), "{identity:?}");
        assert_eq!(identity.recorded.as_deref(), Some("2000-01-01T00:00:00Z"));
    }
}
