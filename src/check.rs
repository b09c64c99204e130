//! The thresholds of `umbmark check`: each run's figures against the limits,
//! one verdict per run and threshold.
//!
//! In: [`RunRow`]s and [`Thresholds`]. Out: [`Verdict`]s, which say which
//! limit a run exceeded and by how much. A value equal to its limit passes.
//! [`THRESHOLDS`] is the one list of the thresholds: the `[check]` table,
//! the command line's flags, the verdicts, JUnit and the README's table
//! (kept in step by a test) are made from it.

use std::{collections::BTreeMap, path::Path};

use crate::{batch::RunRow, config::ConfigError};

/// The outcome of one threshold for one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Verdict {
    /// The run.
    pub run: String,
    /// The threshold's key, e.g. `max_e_max_syst_m`; `None` when the run
    /// could not be calibrated at all.
    pub threshold: Option<&'static str>,
    /// The limit.
    pub limit: f64,
    /// The run's value.
    pub value: Option<f64>,
    /// Whether the run is within the limit.
    pub passed: bool,
    /// What a person reads.
    pub message: String,
}

/// Which side of its limit a value must stay on.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bound {
    /// The run fails above the limit.
    AtMost,
    /// The run fails below the limit.
    AtLeast,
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
    /// The run's value, or why the run has none.
    pub read: fn(&RunRow) -> Result<f64, String>,
}

impl Threshold {
    /// The command-line flag, without its dashes.
    pub fn flag(&self) -> String {
        self.key.replace('_', "-")
    }

    /// Checks a limit against the threshold's range.
    pub fn validate(&self, limit: f64) -> Result<(), String> {
        let ok = limit.is_finite()
            && match self.range {
                Range::NonNegative => limit >= 0.0,
                Range::Share => (0.0..=1.0).contains(&limit),
                Range::Count => limit >= 0.0 && limit.fract() == 0.0,
            };
        if ok {
            Ok(())
        } else {
            Err(format!(
                "{} = {limit}: must be {}",
                self.key,
                match self.range {
                    Range::NonNegative => "a number >= 0",
                    Range::Share => "from 0 to 1",
                    Range::Count => "a whole number >= 0",
                }
            ))
        }
    }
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
pub const THRESHOLDS: [Threshold; 10] = [
    Threshold {
        key: "max_e_max_syst_m",
        unit: "M",
        what: "E_max,syst (m)",
        fails_when: "E_max,syst > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| row.e_max_syst_m.map_or_else(|| missing("E_max,syst"), Ok),
    },
    Threshold {
        key: "max_e_max_syst_after_m",
        unit: "M",
        what: "E_max,syst after correction (m)",
        fails_when: "E_max,syst after correction > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| {
            row.e_max_syst_after_m
                .map_or_else(|| missing("figure after correction"), Ok)
        },
    },
    Threshold {
        key: "max_e_max_syst_after_loo_m",
        unit: "M",
        what: "E_max,syst after correction, leave-one-out (m)",
        fails_when: "E_max,syst after correction by leave-one-out > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| {
            row.e_max_syst_after_loo_m.map_or_else(
                || missing("leave-one-out figure (fewer than 2 laps a direction)"),
                Ok,
            )
        },
    },
    Threshold {
        key: "max_ed_deviation",
        unit: "X",
        what: "|E_d - 1|",
        fails_when: "\\|E_d - 1\\| > limit",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| {
            row.e_d
                .map(|e| (e - 1.0).abs())
                .map_or_else(|| missing("E_d"), Ok)
        },
    },
    Threshold {
        key: "max_eb_deviation",
        unit: "X",
        what: "|E_b - 1|",
        fails_when: "\\|E_b - 1\\| > limit",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| {
            row.e_b
                .map(|e| (e - 1.0).abs())
                .map_or_else(|| missing("E_b"), Ok)
        },
    },
    Threshold {
        key: "max_exact_e_max_syst_after_loo_m",
        unit: "M",
        what: "E_max,syst after the exact calibration, leave-one-out (m)",
        fails_when: "E_max,syst after the exact calibration by leave-one-out > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| exact(row, row.exact_e_max_syst_after_loo_m),
    },
    Threshold {
        key: "max_es_deviation",
        unit: "X",
        what: "|E_s - 1| (exact calibration)",
        fails_when: "\\|E_s - 1\\| of the exact calibration > limit",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| exact(row, row.exact_e_s.map(|e| (e - 1.0).abs())),
    },
    Threshold {
        key: "max_wheel_noise_m",
        unit: "M",
        what: "wheel noise max(k_r, k_l) (m)",
        fails_when: "the larger fitted wheel noise k_r, k_l > limit (m)",
        bound: Bound::AtMost,
        range: Range::NonNegative,
        read: |row| noise(row.wheel_noise_m),
    },
    Threshold {
        key: "min_share_inside_95",
        unit: "SHARE",
        what: "share of laps inside their 95% ellipse",
        fails_when: "fewer laps than this share (0 to 1) inside their predicted 95% ellipse",
        bound: Bound::AtLeast,
        range: Range::Share,
        read: |row| noise(row.share_inside_95),
    },
    Threshold {
        key: "min_laps_per_direction",
        unit: "N",
        what: "fewest laps in a direction",
        fails_when: "fewer cw or ccw laps than this",
        bound: Bound::AtLeast,
        range: Range::Count,
        read: |row| Ok(row.laps_cw.min(row.laps_ccw) as f64),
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
    pub fn set(&mut self, key: &str, limit: f64) -> Result<(), String> {
        let t = threshold(key).ok_or_else(|| {
            let known: Vec<&str> = THRESHOLDS.iter().map(|t| t.key).collect();
            format!("unknown threshold {key} (known: {})", known.join(", "))
        })?;
        t.validate(limit)?;
        self.limits.insert(t.key, limit);
        Ok(())
    }

    /// The `[check]` table of a TOML file (absent: no thresholds).
    pub fn from_toml(path: &Path, text: &str) -> crate::config::Result<Self> {
        let error = |reason: String| ConfigError::Toml {
            path: path.to_path_buf(),
            reason,
        };
        // Other tables and keys (robot parameters) belong to other readers.
        let table: toml::Table = text
            .parse()
            .map_err(|e: toml::de::Error| error(e.to_string()))?;
        let mut thresholds = Self::default();
        let Some(check) = table.get("check") else {
            return Ok(thresholds);
        };
        let check = check
            .as_table()
            .ok_or_else(|| error("[check] must be a table".to_string()))?;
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

/// The verdict of one threshold; a figure the run cannot give fails it.
fn verdict(row: &RunRow, t: &'static Threshold, limit: f64) -> Verdict {
    let (run, key, what) = (&row.name, t.key, t.what);
    let value = (t.read)(row);
    let (passed, message) = match (&value, t.bound) {
        (Err(reason), _) => (
            false,
            format!("{run}: {what} is not available ({reason}), so {key} = {limit} fails"),
        ),
        (Ok(value), _) if t.key == "min_laps_per_direction" => {
            let passed = *value >= limit;
            let laps = format!("{} cw and {} ccw laps", row.laps_cw, row.laps_ccw);
            let message = if passed {
                format!("{run}: {laps}, at least {limit} each")
            } else {
                format!(
                    "{run}: {laps}, fewer than {key} = {limit} by {}",
                    limit - value
                )
            };
            (passed, message)
        }
        (Ok(value), Bound::AtMost) if *value <= limit => (
            true,
            format!("{run}: {what} = {value} is within {key} = {limit}"),
        ),
        (Ok(value), Bound::AtMost) => (
            false,
            format!(
                "{run}: {what} = {value} exceeds {key} = {limit} by {}",
                value - limit
            ),
        ),
        (Ok(value), Bound::AtLeast) if *value >= limit => (
            true,
            format!("{run}: {what} = {value} is at least {key} = {limit}"),
        ),
        (Ok(value), Bound::AtLeast) => (
            false,
            format!(
                "{run}: {what} = {value} is below {key} = {limit} by {}",
                limit - value
            ),
        ),
    };
    Verdict {
        run: run.to_string(),
        threshold: Some(key),
        limit,
        value: value.ok(),
        passed,
        message,
    }
}

/// Checks one run against the thresholds set.
pub fn evaluate(row: &RunRow, thresholds: &Thresholds) -> Vec<Verdict> {
    if row.e_max_syst_m.is_none() {
        return vec![Verdict {
            run: row.name.clone(),
            threshold: None,
            limit: 0.0,
            value: None,
            passed: false,
            message: format!(
                "{} could not be calibrated: {}",
                row.name,
                row.note.as_deref().unwrap_or("unknown error")
            ),
        }];
    }
    THRESHOLDS
        .iter()
        .filter_map(|t| Some(verdict(row, t, thresholds.limit(t.key)?)))
        .collect()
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
            status: Status::Ok,
            note: None,
            laps_cw: 5,
            laps_ccw: 4,
            e_max_syst_m: Some(0.3),
            e_max_syst_after_m: Some(0.02),
            e_max_syst_after_loo_m: Some(0.03),
            e_d: Some(1.001),
            e_b: Some(0.99),
            exact_e_s: Some(0.997),
            exact_e_max_syst_after_loo_m: Some(0.01),
            exact_refused: None,
            wheel_noise_m: Some(2e-6),
            share_inside_95: Some(0.9),
            report: None,
        }
    }

    #[test]
    fn a_value_at_its_limit_passes_and_just_above_fails() {
        let at = limits(&[("max_e_max_syst_m", 0.3)]);
        assert!(evaluate(&row(), &at)[0].passed);
        let below = limits(&[("max_e_max_syst_m", 0.3 - 1e-12)]);
        let verdict = &evaluate(&row(), &below)[0];
        assert!(!verdict.passed);
        assert!(
            verdict.message.contains("exceeds max_e_max_syst_m"),
            "{}",
            verdict.message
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
            .map(|v| (v.threshold.unwrap_or("-"), v.passed))
            .collect();
        assert_eq!(
            passed,
            [
                ("max_ed_deviation", true),
                ("max_eb_deviation", false),
                ("min_laps_per_direction", false)
            ]
        );
        assert!(
            verdicts[2].message.contains("by 1"),
            "{}",
            verdicts[2].message
        );
    }

    #[test]
    fn figures_of_issue_9_have_thresholds_and_a_missing_one_fails() {
        let t = limits(&[
            ("max_exact_e_max_syst_after_loo_m", 0.01),
            ("max_es_deviation", 0.002),
            ("max_wheel_noise_m", 1e-6),
            ("min_share_inside_95", 0.9),
        ]);
        let passed: Vec<_> = evaluate(&row(), &t)
            .iter()
            .map(|v| (v.threshold.unwrap_or("-"), v.passed))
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
        assert!(!verdicts[0].passed && verdicts[0].message.contains("one direction only"));
        assert!(!verdicts[3].passed && verdicts[3].message.contains("below min_share_inside_95"));
        // A leave-one-out threshold on a run without that figure fails.
        let no_loo = RunRow {
            e_max_syst_after_loo_m: None,
            ..row()
        };
        let loo = limits(&[("max_e_max_syst_after_loo_m", 1.0)]);
        assert!(!evaluate(&no_loo, &loo)[0].passed);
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
        assert!(!verdicts[0].passed && verdicts[0].message.contains("no ccw lap"));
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

    #[test]
    fn reads_the_check_table_and_lets_flags_win() {
        let text =
            "wheelbase_m = 0.3\n[check]\nmax_e_max_syst_m = 0.3\nmin_laps_per_direction = 5\n";
        let file = Thresholds::from_toml("ci.toml".as_ref(), text).unwrap();
        assert_eq!(file.limit("max_e_max_syst_m"), Some(0.3));
        assert_eq!(file.limit("min_laps_per_direction"), Some(5.0));
        let merged = file.overridden_by(limits(&[("max_e_max_syst_m", 0.2)]));
        assert_eq!(merged.limit("max_e_max_syst_m"), Some(0.2));
        assert_eq!(merged.limit("min_laps_per_direction"), Some(5.0));
        assert!(
            Thresholds::from_toml("ci.toml".as_ref(), "")
                .unwrap()
                .is_empty()
        );
    }

    #[test]
    fn unknown_or_bad_thresholds_name_the_key_and_file() {
        let e = Thresholds::from_toml("ci.toml".as_ref(), "[check]\nmax_emax = 1\n").unwrap_err();
        assert!(
            e.to_string().contains("max_emax") && e.to_string().contains("ci.toml"),
            "{e}"
        );
        let e = Thresholds::from_toml("ci.toml".as_ref(), "[check]\nmax_ed_deviation = -1\n")
            .unwrap_err();
        assert!(e.to_string().contains("max_ed_deviation"), "{e}");
        let e = Thresholds::from_toml("ci.toml".as_ref(), "[check]\nmin_share_inside_95 = 95\n")
            .unwrap_err();
        assert!(e.to_string().contains("from 0 to 1"), "{e}");
        let e = Thresholds::from_toml(
            "ci.toml".as_ref(),
            "[check]\nmin_laps_per_direction = 2.5\n",
        )
        .unwrap_err();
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
