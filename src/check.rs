//! The thresholds of `umbmark check`: each run's figures against the limits,
//! one verdict per run and threshold.
//!
//! In: [`RunRow`]s and [`Thresholds`]. Out: [`Verdict`]s, which say which
//! limit a run exceeded and by how much. A value equal to its limit passes.

use crate::{batch::RunRow, config::Thresholds};

/// The outcome of one threshold for one run.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct Verdict {
    /// The run.
    pub run: String,
    /// The threshold's key, e.g. `max_e_max_syst_m`; `calibrate` when the
    /// run could not be calibrated at all.
    pub threshold: &'static str,
    /// The limit.
    pub limit: f64,
    /// The run's value.
    pub value: Option<f64>,
    /// Whether the run is within the limit.
    pub passed: bool,
    /// What a person reads.
    pub message: String,
}

/// Checks one run against the thresholds set.
pub fn evaluate(row: &RunRow, thresholds: &Thresholds) -> Vec<Verdict> {
    let Some(e_max) = row.e_max_syst_m else {
        return vec![Verdict {
            run: row.name.clone(),
            threshold: "calibrate",
            limit: 0.0,
            value: None,
            passed: false,
            message: format!(
                "{} could not be calibrated: {}",
                row.name,
                row.note.as_deref().unwrap_or("unknown error")
            ),
        }];
    };
    let mut verdicts = Vec::new();
    let mut at_most = |threshold: &'static str, what: &str, limit: Option<f64>, value: f64| {
        let Some(limit) = limit else { return };
        let passed = value <= limit;
        let message = if passed {
            format!(
                "{}: {what} = {value} is within {threshold} = {limit}",
                row.name
            )
        } else {
            format!(
                "{}: {what} = {value} exceeds {threshold} = {limit} by {}",
                row.name,
                value - limit
            )
        };
        verdicts.push(Verdict {
            run: row.name.clone(),
            threshold,
            limit,
            value: Some(value),
            passed,
            message,
        });
    };
    at_most(
        "max_e_max_syst_m",
        "E_max,syst (m)",
        thresholds.max_e_max_syst_m,
        e_max,
    );
    if let Some(after) = row.e_max_syst_after_m {
        at_most(
            "max_e_max_syst_after_m",
            "E_max,syst after correction (m)",
            thresholds.max_e_max_syst_after_m,
            after,
        );
    }
    if let Some(loo) = row.e_max_syst_after_loo_m {
        at_most(
            "max_e_max_syst_after_loo_m",
            "E_max,syst after correction, leave-one-out (m)",
            thresholds.max_e_max_syst_after_loo_m,
            loo,
        );
    }
    if let Some(e_d) = row.e_d {
        at_most(
            "max_ed_deviation",
            "|E_d - 1|",
            thresholds.max_ed_deviation,
            (e_d - 1.0).abs(),
        );
    }
    if let Some(e_b) = row.e_b {
        at_most(
            "max_eb_deviation",
            "|E_b - 1|",
            thresholds.max_eb_deviation,
            (e_b - 1.0).abs(),
        );
    }
    if let Some(min) = thresholds.min_laps_per_direction {
        let fewest = row.laps_cw.min(row.laps_ccw);
        let passed = fewest >= min as usize;
        verdicts.push(Verdict {
            run: row.name.clone(),
            threshold: "min_laps_per_direction",
            limit: f64::from(min),
            value: Some(fewest as f64),
            passed,
            message: if passed {
                format!(
                    "{}: {} cw and {} ccw laps, at least {min} each",
                    row.name, row.laps_cw, row.laps_ccw
                )
            } else {
                format!(
                    "{}: {} cw and {} ccw laps, fewer than min_laps_per_direction = {min} by {}",
                    row.name,
                    row.laps_cw,
                    row.laps_ccw,
                    min as usize - fewest
                )
            },
        });
    }
    verdicts
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::batch::Status;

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
            report: None,
        }
    }

    #[test]
    fn a_value_at_its_limit_passes_and_just_above_fails() {
        let at = Thresholds {
            max_e_max_syst_m: Some(0.3),
            ..Thresholds::default()
        };
        assert!(evaluate(&row(), &at)[0].passed);
        let below = Thresholds {
            max_e_max_syst_m: Some(0.3 - 1e-12),
            ..Thresholds::default()
        };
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
        let t = Thresholds {
            max_ed_deviation: Some(0.002),
            max_eb_deviation: Some(0.005),
            min_laps_per_direction: Some(5),
            ..Thresholds::default()
        };
        let verdicts = evaluate(&row(), &t);
        let passed: Vec<_> = verdicts.iter().map(|v| (v.threshold, v.passed)).collect();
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
