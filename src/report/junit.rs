//! JUnit XML of `umbmark check`: one test case per run and threshold, as CI
//! systems display them.
//!
//! In: [`Verdict`]s. Out: XML text (quick-junit).

use quick_junit::{NonSuccessKind, Report, TestCase, TestCaseStatus, TestSuite};

use crate::check::Verdict;

/// The JUnit XML of a check.
pub fn render(verdicts: &[Verdict]) -> String {
    let mut suite = TestSuite::new("umbmark check");
    for verdict in verdicts {
        // A run that could not be calibrated is one error case.
        let name = verdict.key().unwrap_or("calibrate");
        let message = verdict.to_string();
        let status = if verdict.passed() {
            TestCaseStatus::success()
        } else {
            let kind = match verdict.threshold {
                None => NonSuccessKind::Error,
                Some(_) => NonSuccessKind::Failure,
            };
            let mut status = TestCaseStatus::non_success(kind);
            status.set_message(message.as_str());
            status.set_type(name);
            status
        };
        let mut case = TestCase::new(name, status);
        case.set_classname(verdict.run.as_str());
        case.set_system_out(message.as_str());
        suite.add_test_case(case);
    }
    let mut report = Report::new("umbmark");
    report.add_test_suite(suite);
    report.to_string().expect("JUnit reports serialise")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::check::Finding;

    #[test]
    fn failures_carry_the_message() {
        let verdict = |value| Verdict {
            run: "r1".into(),
            threshold: crate::check::threshold("max_e_max_syst_m"),
            limit: 0.1,
            finding: if value <= 0.1 {
                Finding::Within { value }
            } else {
                Finding::Beyond { value }
            },
            counted: None,
            drift: None,
        };
        let xml = render(&[verdict(0.05), verdict(0.2)]);
        assert!(
            xml.contains(r#"tests="2""#) && xml.contains(r#"failures="1""#),
            "{xml}"
        );
        assert!(xml.contains(r#"classname="r1""#), "{xml}");
        assert!(xml.contains("exceeds max_e_max_syst_m"), "{xml}");
    }
}
