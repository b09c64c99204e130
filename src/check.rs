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

/// A threshold's key, what it limits, its limit if set, the run's value
/// (or why it has none) and the side the value must stay on.
type Limit = (
    &'static str,
    &'static str,
    Option<f64>,
    Result<f64, String>,
    Bound,
);

/// Which side of its limit a value must stay on.
#[derive(Debug, Clone, Copy)]
enum Bound {
    AtMost,
    AtLeast,
}

/// The verdict of one threshold; a figure the run cannot give fails it.
fn verdict(
    run: &str,
    threshold: &'static str,
    what: &str,
    limit: f64,
    value: Result<f64, String>,
    bound: Bound,
) -> Verdict {
    let (passed, message) = match (&value, bound) {
        (Err(reason), _) => (
            false,
            format!("{run}: {what} is not available ({reason}), so {threshold} = {limit} fails"),
        ),
        (Ok(value), Bound::AtMost) if *value <= limit => (
            true,
            format!("{run}: {what} = {value} is within {threshold} = {limit}"),
        ),
        (Ok(value), Bound::AtMost) => (
            false,
            format!(
                "{run}: {what} = {value} exceeds {threshold} = {limit} by {}",
                value - limit
            ),
        ),
        (Ok(value), Bound::AtLeast) if *value >= limit => (
            true,
            format!("{run}: {what} = {value} is at least {threshold} = {limit}"),
        ),
        (Ok(value), Bound::AtLeast) => (
            false,
            format!(
                "{run}: {what} = {value} is below {threshold} = {limit} by {}",
                limit - value
            ),
        ),
    };
    Verdict {
        run: run.to_string(),
        threshold,
        limit,
        value: value.ok(),
        passed,
        message,
    }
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
    let t = thresholds;
    let missing = |what: &str| Err(format!("the run has no {what}"));
    let loo = row.e_max_syst_after_loo_m.map_or_else(
        || missing("leave-one-out figure (fewer than 2 laps a direction)"),
        Ok,
    );
    let exact = |value: Option<f64>| {
        value.ok_or_else(|| {
            row.exact_refused
                .clone()
                .unwrap_or_else(|| "the run has no exact calibration".to_string())
        })
    };
    let noise = |value: Option<f64>| {
        value.map_or_else(
            || missing("wheel-noise fit (fewer than 2 laps a direction)"),
            Ok,
        )
    };
    let limits: [Limit; 9] = [
        (
            "max_e_max_syst_m",
            "E_max,syst (m)",
            t.max_e_max_syst_m,
            Ok(e_max),
            Bound::AtMost,
        ),
        (
            "max_e_max_syst_after_m",
            "E_max,syst after correction (m)",
            t.max_e_max_syst_after_m,
            row.e_max_syst_after_m
                .map_or_else(|| missing("figure after correction"), Ok),
            Bound::AtMost,
        ),
        (
            "max_e_max_syst_after_loo_m",
            "E_max,syst after correction, leave-one-out (m)",
            t.max_e_max_syst_after_loo_m,
            loo,
            Bound::AtMost,
        ),
        (
            "max_ed_deviation",
            "|E_d - 1|",
            t.max_ed_deviation,
            row.e_d
                .map(|e| (e - 1.0).abs())
                .map_or_else(|| missing("E_d"), Ok),
            Bound::AtMost,
        ),
        (
            "max_eb_deviation",
            "|E_b - 1|",
            t.max_eb_deviation,
            row.e_b
                .map(|e| (e - 1.0).abs())
                .map_or_else(|| missing("E_b"), Ok),
            Bound::AtMost,
        ),
        (
            "max_exact_e_max_syst_after_loo_m",
            "E_max,syst after the exact calibration, leave-one-out (m)",
            t.max_exact_e_max_syst_after_loo_m,
            exact(row.exact_e_max_syst_after_loo_m),
            Bound::AtMost,
        ),
        (
            "max_es_deviation",
            "|E_s - 1| (exact calibration)",
            t.max_es_deviation,
            exact(row.exact_e_s.map(|e| (e - 1.0).abs())),
            Bound::AtMost,
        ),
        (
            "max_wheel_noise_m",
            "wheel noise max(k_r, k_l) (m)",
            t.max_wheel_noise_m,
            noise(row.wheel_noise_m),
            Bound::AtMost,
        ),
        (
            "min_share_inside_95",
            "share of laps inside their 95% ellipse",
            t.min_share_inside_95,
            noise(row.share_inside_95),
            Bound::AtLeast,
        ),
    ];
    let mut verdicts: Vec<Verdict> = limits
        .into_iter()
        .filter_map(|(threshold, what, limit, value, bound)| {
            Some(verdict(&row.name, threshold, what, limit?, value, bound))
        })
        .collect();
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
    fn figures_of_issue_9_have_thresholds_and_a_missing_one_fails() {
        let t = Thresholds {
            max_exact_e_max_syst_after_loo_m: Some(0.01),
            max_es_deviation: Some(0.002),
            max_wheel_noise_m: Some(1e-6),
            min_share_inside_95: Some(0.9),
            ..Thresholds::default()
        };
        let passed: Vec<_> = evaluate(&row(), &t)
            .iter()
            .map(|v| (v.threshold, v.passed))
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
        let loo = Thresholds {
            max_e_max_syst_after_loo_m: Some(1.0),
            ..Thresholds::default()
        };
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
