//! The thresholds of `umbmark check`: each run's figures against the limits,
//! one verdict per run and threshold.
//!
//! In: [`RunRow`]s and [`Thresholds`]. Out: [`Verdict`]s, which say which
//! limit a run exceeded and by how much. A value equal to its limit passes.
//! [`THRESHOLDS`] is the one list of the thresholds: the `[check]` table,
//! the command line's flags, the verdicts, JUnit and the README's table
//! (kept in step by a test) are made from it.

use std::{collections::BTreeMap, fmt, path::Path};

use crate::{
    batch::RunRow,
    config::ConfigError,
    diagnostics::Diagnostic,
    fleet::{Drift, ErrorName},
};

/// The outcome of one threshold for one run. Its `Display` is what a
/// person reads; its [`Diagnostic::code`] what a machine does.
#[derive(Debug, Clone)]
pub struct Verdict {
    /// The run.
    pub run: String,
    /// The threshold; `None` when the run could not be calibrated at all.
    pub threshold: Option<&'static Threshold>,
    /// The limit.
    pub limit: f64,
    /// What the run's value did against it.
    pub finding: Finding,
    /// The counts behind a counted value, in words (see
    /// [`Threshold::counted`]).
    pub counted: Option<String>,
    /// For a drift threshold, the two calibrations compared (`run` is
    /// then the robot).
    pub drift: Option<Drift>,
}

/// What a run's value did against a limit.
#[derive(Debug, Clone, PartialEq)]
pub enum Finding {
    /// The value is within the limit (equal to it included).
    Within {
        /// The value.
        value: f64,
    },
    /// The value is on the failing side of the limit.
    Beyond {
        /// The value.
        value: f64,
    },
    /// The run cannot give the figure: the threshold fails.
    Unavailable {
        /// Why not.
        reason: String,
    },
    /// The run could not be calibrated.
    NotCalibrated {
        /// Why not.
        error: String,
    },
}

impl Verdict {
    /// Whether the run passes.
    pub fn passed(&self) -> bool {
        matches!(self.finding, Finding::Within { .. })
    }

    /// The run's value, when it has one.
    pub fn value(&self) -> Option<f64> {
        match self.finding {
            Finding::Within { value } | Finding::Beyond { value } => Some(value),
            _ => None,
        }
    }

    /// The threshold's key, e.g. `max_e_max_syst_m`.
    pub fn key(&self) -> Option<&'static str> {
        self.threshold.map(|t| t.key)
    }
}

impl Diagnostic for Verdict {
    fn code(&self) -> &'static str {
        match self.finding {
            Finding::Within { .. } => "within_limit",
            Finding::Beyond { .. } => "limit_exceeded",
            Finding::Unavailable { .. } => "figure_unavailable",
            Finding::NotCalibrated { .. } => "run_failed",
        }
    }
}

impl fmt::Display for Verdict {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let (run, limit) = (&self.run, self.limit);
        let Some(t) = self.threshold else {
            let error = match &self.finding {
                Finding::NotCalibrated { error } => error.as_str(),
                _ => "unknown error",
            };
            return write!(f, "{run} could not be calibrated: {error}");
        };
        let (key, what) = (t.key, t.what);
        let by = |value: f64| (value - limit).abs();
        if let (Some(d), Finding::Within { value } | Finding::Beyond { value }) =
            (&self.drift, &self.finding)
        {
            let ((run0, date0, v0), (run1, date1, v1)) = (&d.before, &d.after);
            write!(
                f,
                "robot {run}: {} moved by {:+.6} from {v0:.6} ({run0}, {date0}) to {v1:.6} ({run1}, {date1}), ",
                d.error,
                d.change()
            )?;
            return if self.passed() {
                write!(f, "within {key} = {limit}")
            } else {
                write!(f, "more than {key} = {limit} by {:.6}", by(*value))
            };
        }
        match (&self.finding, &self.counted, t.bound) {
            (Finding::Unavailable { reason }, _, _) => write!(
                f,
                "{run}: {what} is not available ({reason}), so {key} = {limit} fails"
            ),
            (Finding::NotCalibrated { error }, _, _) => {
                write!(f, "{run} could not be calibrated: {error}")
            }
            (Finding::Within { .. }, Some(counted), _) => {
                write!(f, "{run}: {counted}, at least {limit} each")
            }
            (Finding::Beyond { value }, Some(counted), _) => write!(
                f,
                "{run}: {counted}, fewer than {key} = {limit} by {}",
                by(*value)
            ),
            (Finding::Within { value }, None, Bound::AtMost) => {
                write!(f, "{run}: {what} = {value} is within {key} = {limit}")
            }
            (Finding::Beyond { value }, None, Bound::AtMost) => write!(
                f,
                "{run}: {what} = {value} exceeds {key} = {limit} by {}",
                by(*value)
            ),
            (Finding::Within { value }, None, Bound::AtLeast) => {
                write!(f, "{run}: {what} = {value} is at least {key} = {limit}")
            }
            (Finding::Beyond { value }, None, Bound::AtLeast) => write!(
                f,
                "{run}: {what} = {value} is below {key} = {limit} by {}",
                by(*value)
            ),
        }
    }
}

/// Which side of its limit a value must stay on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    /// The run fails above the limit.
    AtMost,
    /// The run fails below the limit.
    AtLeast,
}

/// What a threshold holds to its limit.
#[derive(Debug, Clone, Copy)]
pub enum Reading {
    /// A figure of each run: its value, or why the run has none.
    Run(fn(&RunRow) -> Result<f64, String>),
    /// How far a robot's calibration moved since its last one (`check
    /// --baseline`): the size of the change of this error.
    Drift(ErrorName),
}

/// The values a limit may take.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Range {
    /// A number >= 0.
    NonNegative,
    /// A share from 0 to 1.
    Share,
    /// A whole number >= 0.
    Count,
}

/// One threshold of `umbmark check`: the single place its key, flag, unit,
/// meaning and reading are written. The TOML table, the flags, the
/// verdicts, JUnit and the README's table are made from [`THRESHOLDS`].
#[derive(Debug, Clone, Copy)]
pub struct Threshold {
    /// The key in the `[check]` table; the flag is `--` and the key with
    /// dashes.
    pub key: &'static str,
    /// The flag's value name (its unit).
    pub unit: &'static str,
    /// What the run's value is, for verdicts and help.
    pub what: &'static str,
    /// When the run fails, for the README.
    pub fails_when: &'static str,
    /// Which side of the limit passes.
    pub bound: Bound,
    /// The values the limit may take.
    pub range: Range,
    /// What is held to the limit.
    pub read: Reading,
    /// For a value counted over the directions, the counts in words (the
    /// verdict says them instead of the value).
    pub counted: Option<fn(&RunRow) -> String>,
}

impl Threshold {
    /// The command-line flag, without its dashes.
    pub fn flag(&self) -> String {
        self.key.replace('_', "-")
    }

    /// Checks a limit against the threshold's range.
    pub fn validate(&self, limit: f64) -> Result<(), ThresholdError> {
        let ok = limit.is_finite()
            && match self.range {
                Range::NonNegative => limit >= 0.0,
                Range::Share => (0.0..=1.0).contains(&limit),
                Range::Count => limit >= 0.0 && limit.fract() == 0.0,
            };
        if ok {
            Ok(())
        } else {
            Err(ThresholdError::OutOfRange {
                key: self.key,
                limit,
                range: self.range,
            })
        }
    }
}

impl fmt::Display for Range {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Range::NonNegative => "a number >= 0",
            Range::Share => "from 0 to 1",
            Range::Count => "a whole number >= 0",
        })
    }
}

/// A threshold that cannot be set.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
// Variant fields are named in the messages; they need no documentation of their own.
#[allow(missing_docs)]
pub enum ThresholdError {
    /// No threshold has this key.
    #[error("unknown threshold {key} (known: {})", THRESHOLDS.map(|t| t.key).join(", "))]
    Unknown { key: String },
    /// The limit is outside the threshold's range.
    #[error("{key} = {limit}: must be {range}")]
    OutOfRange {
        key: &'static str,
        limit: f64,
        range: Range,
    },
}

fn missing(what: &str) -> Result<f64, String> {
    Err(format!("the run has no {what}"))
}

fn exact(row: &RunRow, value: Option<f64>) -> Result<f64, String> {
    value.ok_or_else(|| {
        row.exact_refused
            .clone()
            .unwrap_or_else(|| "the run has no exact calibration".to_string())
    })
}

fn noise(value: Option<f64>) -> Result<f64, String> {
    value.map_or_else(
        || missing("wheel-noise fit (fewer than 2 laps a direction)"),
        Ok,
    )
}

/// Every threshold, in the order verdicts, flags and the README list them.
pub const THRESHOLDS: [Threshold; 15] = [
    Threshold {
        key: "max_e_max_syst_m",
        unit: "M",
        what: "E_max,syst (m)",
        fails_when: "E_max,syst > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| row.e_max_syst_m.map_or_else(|| missing("E_max,syst"), Ok)),
        counted: None,
    },
    Threshold {
        key: "max_e_max_syst_after_m",
        unit: "M",
        what: "E_max,syst after correction (m)",
        fails_when: "E_max,syst after correction > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| {
            row.e_max_syst_after_m
                .map_or_else(|| missing("figure after correction"), Ok)
        }),
        counted: None,
    },
    Threshold {
        key: "max_e_max_syst_after_loo_m",
        unit: "M",
        what: "E_max,syst after correction, leave-one-out (m)",
        fails_when: "E_max,syst after correction by leave-one-out > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| {
            row.e_max_syst_after_loo_m.map_or_else(
                || missing("leave-one-out figure (fewer than 2 laps a direction)"),
                Ok,
            )
        }),
        counted: None,
    },
    Threshold {
        key: "max_drive_holdout_after_m",
        unit: "M",
        what: "held-out RMS position error per 10 m of the drive-wide calibration (m)",
        fails_when: "the drive-wide calibration's RMS position error over held-out 10 m stretches > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| {
            row.drive_holdout_after_m.ok_or_else(|| {
                row.drive_refused.clone().unwrap_or_else(|| {
                    "the run has no held-out 10 m stretch of the drive".to_string()
                })
            })
        }),
        counted: None,
    },
    Threshold {
        key: "max_held_out_after_m",
        unit: "M",
        what: "mean distance of the held-out laps' returns from their start after correction (m)",
        fails_when: "the held-out laps end farther than limit from their start, on average, with the correction fitted without each (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| {
            row.held_out_after_m.map_or_else(
                || missing("held-out figure (fewer than 2 laps a direction)"),
                Ok,
            )
        }),
        counted: None,
    },
    Threshold {
        key: "max_ed_deviation",
        unit: "X",
        what: "|E_d - 1|",
        fails_when: "\\|E_d - 1\\| > limit",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| {
            row.e_d
                .map(|e| (e - 1.0).abs())
                .map_or_else(|| missing("E_d"), Ok)
        }),
        counted: None,
    },
    Threshold {
        key: "max_eb_deviation",
        unit: "X",
        what: "|E_b - 1|",
        fails_when: "\\|E_b - 1\\| > limit",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| {
            row.e_b
                .map(|e| (e - 1.0).abs())
                .map_or_else(|| missing("E_b"), Ok)
        }),
        counted: None,
    },
    Threshold {
        key: "max_exact_e_max_syst_after_loo_m",
        unit: "M",
        what: "E_max,syst after the exact calibration, leave-one-out (m)",
        fails_when: "E_max,syst after the exact calibration by leave-one-out > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| exact(row, row.exact_e_max_syst_after_loo_m)),
        counted: None,
    },
    Threshold {
        key: "max_es_deviation",
        unit: "X",
        what: "|E_s - 1| (exact calibration)",
        fails_when: "\\|E_s - 1\\| of the exact calibration > limit",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| exact(row, row.exact_e_s.map(|e| (e - 1.0).abs()))),
        counted: None,
    },
    Threshold {
        key: "max_wheel_noise_m",
        unit: "M",
        what: "wheel noise max(k_r, k_l) (m)",
        fails_when: "the larger fitted wheel noise k_r, k_l > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Run(|row| noise(row.wheel_noise_m)),
        counted: None,
    },
    Threshold {
        key: "min_share_inside_95",
        unit: "SHARE",
        what: "share of laps inside their 95% ellipse",
        fails_when: "fewer laps than this share (0 to 1) inside their predicted 95% ellipse",
        bound: Bound::AtLeast,
        range: Range::Share,
        read: Reading::Run(|row| noise(row.share_inside_95)),
        counted: None,
    },
    Threshold {
        key: "min_laps_per_direction",
        unit: "N",
        what: "fewest laps in a direction",
        fails_when: "fewer cw or ccw laps than this",
        bound: Bound::AtLeast,
        range: Range::Count,
        read: Reading::Run(|row| Ok(row.laps_cw.min(row.laps_ccw) as f64)),
        counted: Some(|row| format!("{} cw and {} ccw laps", row.laps_cw, row.laps_ccw)),
    },
    Threshold {
        key: "max_ed_drift",
        unit: "X",
        what: "change of E_d since the robot's last calibration",
        fails_when: "a robot's E_d moved by more than limit since its last calibration in `--baseline` (robots by robot id; the exact, else the drive-wide, else UMBmark's calibration)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Drift(ErrorName::Ed),
        counted: None,
    },
    Threshold {
        key: "max_eb_drift",
        unit: "X",
        what: "change of E_b since the robot's last calibration",
        fails_when: "a robot's E_b moved by more than limit since its last calibration in `--baseline` (robots by robot id; the exact, else the drive-wide, else UMBmark's calibration)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Drift(ErrorName::Eb),
        counted: None,
    },
    Threshold {
        key: "max_es_drift",
        unit: "X",
        what: "change of E_s since the robot's last calibration",
        fails_when: "a robot's E_s moved by more than limit since its last calibration in `--baseline` (robots by robot id; the exact, else the drive-wide, else UMBmark's calibration)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: Reading::Drift(ErrorName::Es),
        counted: None,
    },
];

/// The threshold of `key`, if there is one.
pub fn threshold(key: &str) -> Option<&'static Threshold> {
    THRESHOLDS.iter().find(|t| t.key == key)
}

/// The README's table of thresholds, made from [`THRESHOLDS`].
pub fn markdown_table() -> String {
    let mut table = String::from("| key / flag | the run fails when |\n|---|---|\n");
    for t in &THRESHOLDS {
        table.push_str(&format!(
            "| `{}` / `--{}` | {} |\n",
            t.key,
            t.flag(),
            t.fails_when
        ));
    }
    table
}

/// The limits set for a check, by threshold (see [`THRESHOLDS`]): from
/// flags or a TOML file's `[check]` table.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Thresholds {
    limits: BTreeMap<&'static str, f64>,
}

impl Thresholds {
    /// The limit of the threshold `key`, if set.
    pub fn limit(&self, key: &str) -> Option<f64> {
        self.limits.get(key).copied()
    }

    /// Sets the limit of the threshold `key`, refusing unknown keys and
    /// limits out of the threshold's range.
    pub fn set(&mut self, key: &str, limit: f64) -> Result<(), ThresholdError> {
        let t = threshold(key).ok_or_else(|| ThresholdError::Unknown {
            key: key.to_string(),
        })?;
        t.validate(limit)?;
        self.limits.insert(t.key, limit);
        Ok(())
    }

    /// The thresholds of the `[check]` table `check` of the configuration
    /// file `path` (named in errors).
    pub fn from_table(path: &Path, check: &toml::Table) -> crate::config::Result<Self> {
        let error = |reason: String| ConfigError::Toml {
            path: path.to_path_buf(),
            reason,
        };
        let mut thresholds = Self::default();
        for (key, value) in check {
            let limit = match value {
                toml::Value::Integer(n) => *n as f64,
                toml::Value::Float(x) => *x,
                other => {
                    return Err(error(format!("[check] {key} = {other}: must be a number")));
                }
            };
            thresholds
                .set(key, limit)
                .map_err(|reason| error(format!("[check] {reason}")))?;
        }
        Ok(thresholds)
    }

    /// These thresholds, each replaced by `over`'s where that one is set.
    pub fn overridden_by(mut self, over: Thresholds) -> Self {
        self.limits.extend(over.limits);
        self
    }

    /// Whether any threshold is set.
    pub fn is_empty(&self) -> bool {
        self.limits.is_empty()
    }
}

/// What `value` does against `limit` on the side `bound` passes.
fn against(value: f64, bound: Bound, limit: f64) -> Finding {
    let within = match bound {
        Bound::AtMost => value <= limit,
        Bound::AtLeast => value >= limit,
    };
    if within {
        Finding::Within { value }
    } else {
        Finding::Beyond { value }
    }
}

/// The verdict of one threshold of a run; a figure the run cannot give
/// fails it.
fn verdict(
    row: &RunRow,
    t: &'static Threshold,
    read: fn(&RunRow) -> Result<f64, String>,
    limit: f64,
) -> Verdict {
    let finding = match read(row) {
        Err(reason) => Finding::Unavailable { reason },
        Ok(value) => against(value, t.bound, limit),
    };
    Verdict {
        run: row.name.clone(),
        threshold: Some(t),
        limit,
        finding,
        counted: t.counted.map(|counted| counted(row)),
        drift: None,
    }
}

/// Checks one run against the thresholds set.
pub fn evaluate(row: &RunRow, thresholds: &Thresholds) -> Vec<Verdict> {
    if row.e_max_syst_m.is_none() {
        return vec![Verdict {
            run: row.name.clone(),
            threshold: None,
            limit: 0.0,
            finding: Finding::NotCalibrated {
                error: row
                    .note
                    .clone()
                    .unwrap_or_else(|| "unknown error".to_string()),
            },
            counted: None,
            drift: None,
        }];
    }
    THRESHOLDS
        .iter()
        .filter_map(|t| match t.read {
            Reading::Run(read) => Some(verdict(row, t, read, thresholds.limit(t.key)?)),
            Reading::Drift(_) => None,
        })
        .collect()
}

/// The drift thresholds set among `thresholds`.
pub fn drift_thresholds(thresholds: &Thresholds) -> Vec<&'static str> {
    THRESHOLDS
        .iter()
        .filter(|t| matches!(t.read, Reading::Drift(_)) && thresholds.limit(t.key).is_some())
        .map(|t| t.key)
        .collect()
}

/// Holds each robot's drift (see [`crate::fleet::drifts`]) to the drift
/// thresholds set: one verdict per robot and threshold.
pub fn evaluate_drifts(drifts: &[Drift], thresholds: &Thresholds) -> Vec<Verdict> {
    let mut verdicts = Vec::new();
    for t in &THRESHOLDS {
        let (Reading::Drift(error), Some(limit)) = (t.read, thresholds.limit(t.key)) else {
            continue;
        };
        for drift in drifts.iter().filter(|d| d.error == error) {
            verdicts.push(Verdict {
                run: drift.robot_id.clone(),
                threshold: Some(t),
                limit,
                finding: against(drift.change().abs(), t.bound, limit),
                counted: None,
                drift: Some(drift.clone()),
            });
        }
    }
    verdicts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Status;

    fn limits(pairs: &[(&str, f64)]) -> Thresholds {
        let mut t = Thresholds::default();
        for (key, limit) in pairs {
            t.set(key, *limit).unwrap();
        }
        t
    }

    fn row() -> RunRow {
        RunRow {
            name: "run".into(),
            inputs: vec![],
            robot_id: None,
            recorded: None,
            tracked: None,
            status: Status::Ok,
            note: None,
            laps_cw: 5,
            laps_ccw: 4,
            e_max_syst_m: Some(0.3),
            e_max_syst_after_m: Some(0.02),
            e_max_syst_after_loo_m: Some(0.03),
            held_out_after_m: Some(0.004),
            e_d: Some(1.001),
            e_b: Some(0.99),
            exact_e_s: Some(0.997),
            exact_e_max_syst_after_loo_m: Some(0.01),
            exact_refused: None,
            wheel_noise_m: Some(2e-6),
            share_inside_95: Some(0.9),
            drive: None,
            drive_holdout_after_m: Some(0.006),
            drive_refused: None,
            report: None,
        }
    }

    #[test]
    fn a_value_at_its_limit_passes_and_just_above_fails() {
        let at = limits(&[("max_e_max_syst_m", 0.3)]);
        assert!(evaluate(&row(), &at)[0].passed());
        let below = limits(&[("max_e_max_syst_m", 0.3 - 1e-12)]);
        let verdict = &evaluate(&row(), &below)[0];
        assert!(!verdict.passed());
        assert!(
            verdict.to_string().contains("exceeds max_e_max_syst_m"),
            "{}",
            verdict
        );
    }

    #[test]
    fn deviations_are_absolute_and_laps_count_the_weaker_direction() {
        let t = limits(&[
            ("max_ed_deviation", 0.002),
            ("max_eb_deviation", 0.005),
            ("min_laps_per_direction", 5.0),
        ]);
        let verdicts = evaluate(&row(), &t);
        let passed: Vec<_> = verdicts
            .iter()
            .map(|v| (v.key().unwrap_or("-"), v.passed()))
            .collect();
        assert_eq!(
            passed,
            [
                ("max_ed_deviation", true),
                ("max_eb_deviation", false),
                ("min_laps_per_direction", false)
            ]
        );
        assert!(verdicts[2].to_string().contains("by 1"), "{}", verdicts[2]);
    }

    #[test]
    fn exact_and_noise_figures_have_thresholds_and_a_missing_one_fails() {
        let t = limits(&[
            ("max_exact_e_max_syst_after_loo_m", 0.01),
            ("max_es_deviation", 0.002),
            ("max_wheel_noise_m", 1e-6),
            ("min_share_inside_95", 0.9),
        ]);
        let passed: Vec<_> = evaluate(&row(), &t)
            .iter()
            .map(|v| (v.key().unwrap_or("-"), v.passed()))
            .collect();
        assert_eq!(
            passed,
            [
                ("max_exact_e_max_syst_after_loo_m", true),
                ("max_es_deviation", false),
                ("max_wheel_noise_m", false),
                ("min_share_inside_95", true)
            ]
        );
        let refused = RunRow {
            exact_e_s: None,
            exact_e_max_syst_after_loo_m: None,
            exact_refused: Some("laps in one direction only (cw)".into()),
            share_inside_95: Some(0.9 - 1e-12),
            ..row()
        };
        let verdicts = evaluate(&refused, &t);
        assert!(!verdicts[0].passed() && verdicts[0].to_string().contains("one direction only"));
        assert!(
            !verdicts[3].passed()
                && verdicts[3]
                    .to_string()
                    .contains("below min_share_inside_95")
        );
        // A leave-one-out threshold on a run without that figure fails.
        let no_loo = RunRow {
            e_max_syst_after_loo_m: None,
            ..row()
        };
        let loo = limits(&[("max_e_max_syst_after_loo_m", 1.0)]);
        assert!(!evaluate(&no_loo, &loo)[0].passed());
    }

    #[test]
    fn a_run_that_failed_fails_its_check() {
        let failed = RunRow {
            e_max_syst_m: None,
            status: Status::Failed,
            note: Some("no ccw lap found".into()),
            ..row()
        };
        let verdicts = evaluate(&failed, &Thresholds::default());
        assert_eq!(verdicts.len(), 1);
        assert!(!verdicts[0].passed() && verdicts[0].to_string().contains("no ccw lap"));
    }
}

#[cfg(test)]
mod threshold_tests {
    use super::*;

    fn limits(pairs: &[(&str, f64)]) -> Thresholds {
        let mut t = Thresholds::default();
        for (key, limit) in pairs {
            t.set(key, *limit).unwrap();
        }
        t
    }

    /// The thresholds of the `[check]` table of the TOML `text`.
    fn from_check(text: &str) -> crate::config::Result<Thresholds> {
        let file: toml::Table = text.parse().unwrap();
        let check = file
            .get("check")
            .and_then(|c| c.as_table())
            .cloned()
            .unwrap_or_default();
        Thresholds::from_table("ci.toml".as_ref(), &check)
    }

    #[test]
    fn reads_the_check_table_and_lets_flags_win() {
        let text =
            "wheelbase_m = 0.3\n[check]\nmax_e_max_syst_m = 0.3\nmin_laps_per_direction = 5\n";
        let file = from_check(text).unwrap();
        assert_eq!(file.limit("max_e_max_syst_m"), Some(0.3));
        assert_eq!(file.limit("min_laps_per_direction"), Some(5.0));
        let merged = file.overridden_by(limits(&[("max_e_max_syst_m", 0.2)]));
        assert_eq!(merged.limit("max_e_max_syst_m"), Some(0.2));
        assert_eq!(merged.limit("min_laps_per_direction"), Some(5.0));
        assert!(from_check("").unwrap().is_empty());
    }

    #[test]
    fn unknown_or_bad_thresholds_name_the_key_and_file() {
        let e = from_check("[check]\nmax_emax = 1\n").unwrap_err();
        assert!(
            e.to_string().contains("max_emax") && e.to_string().contains("ci.toml"),
            "{e}"
        );
        let e = from_check("[check]\nmax_ed_deviation = -1\n").unwrap_err();
        assert!(e.to_string().contains("max_ed_deviation"), "{e}");
        let e = from_check("[check]\nmin_share_inside_95 = 95\n").unwrap_err();
        assert!(e.to_string().contains("from 0 to 1"), "{e}");
        let e = from_check("[check]\nmin_laps_per_direction = 2.5\n").unwrap_err();
        assert!(e.to_string().contains("a whole number"), "{e}");
    }

    #[test]
    fn the_readme_lists_every_threshold() {
        let readme =
            std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"), "/README.md")).unwrap();
        // The table stands in a list item: compare without the indentation.
        let readme: String = readme
            .lines()
            .map(|l| format!("{}\n", l.trim_start()))
            .collect();
        assert!(
            readme.contains(&markdown_table()),
            "README.md's table of thresholds is not check::markdown_table():\n{}",
            markdown_table()
        );
    }
}
