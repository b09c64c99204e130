//! ROS 2 parameters for `diff_drive_controller` (ros2_controllers) from a
//! calibration: the wheel separation and wheel radius multipliers that make
//! the controller's odometry the corrected one.
//!
//! In: the robot's nominal parameters (the controller's `wheel_separation`
//! and `2 * wheel_radius`), the multipliers it ran with, a correction.
//! Out: a parameter file (`controller.yaml`), YAML written by
//! `serde_yaml_ng` under a comment that says where each value comes from.

use std::collections::BTreeMap;

use crate::{
    calibrate::{Calibration, umbmark::Correction},
    config::{ControllerMultipliers, RobotParams},
};

/// The node name the parameters are for, unless another is given.
pub const DEFAULT_CONTROLLER_NODE: &str = "diff_drive_controller";

/// The multipliers that give `correction`: each corrected parameter over
/// the nominal one.
pub fn multipliers(robot: &RobotParams, correction: &Correction) -> ControllerMultipliers {
    ControllerMultipliers {
        wheel_separation: correction.wheelbase_m / robot.wheelbase_m,
        left_wheel_radius: correction.left_wheel_diameter_m / robot.wheel_diameter_m,
        right_wheel_radius: correction.right_wheel_diameter_m / robot.wheel_diameter_m,
    }
}

/// The parameter file for `node`, of the correction `method` made
/// (`"UMBmark"`, `"the exact calibration"`).
pub fn parameter_file(
    robot: &RobotParams,
    correction: &Correction,
    method: &str,
    node: &str,
    file_name: &str,
) -> String {
    let new = multipliers(robot, correction);
    let ran = robot.ros2.multipliers;
    let parameters = BTreeMap::from([
        ("left_wheel_radius_multiplier", new.left_wheel_radius),
        ("right_wheel_radius_multiplier", new.right_wheel_radius),
        ("wheel_separation_multiplier", new.wheel_separation),
    ]);
    let file = BTreeMap::from([(node, BTreeMap::from([("ros__parameters", parameters)]))]);
    let yaml = serde_yaml_ng::to_string(&file).expect("maps of numbers serialise");
    let change = |new: f64, ran: f64| format!("{ran} x {:.9}", new / ran);
    format!(
        "# diff_drive_controller parameters from {method}: wheelbase {:.6} m, wheel\n\
         # diameters {:.6} m (left) and {:.6} m (right), over the nominal wheel_separation\n\
         # {} m and wheel_radius {} m.\n\
         # Each is the multiplier the robot ran with times the change to its odometry:\n\
         # separation {}, left radius {}, right radius {}.\n\
         # Load: as a parameter file of the controller at launch, or\n\
         # `ros2 param load /{node} {file_name}` and configure the controller again.\n\
         {yaml}",
        correction.wheelbase_m,
        correction.left_wheel_diameter_m,
        correction.right_wheel_diameter_m,
        robot.wheelbase_m,
        0.5 * robot.wheel_diameter_m,
        change(new.wheel_separation, ran.wheel_separation),
        change(new.left_wheel_radius, ran.left_wheel_radius),
        change(new.right_wheel_radius, ran.right_wheel_radius),
    )
}

/// `controller.yaml` of a correction that did not come from a recording
/// (UMBmark of measured returns).
pub fn correction_file(
    robot: &RobotParams,
    correction: &Correction,
    from: &str,
    node: &str,
) -> (&'static str, String) {
    let name = "controller.yaml";
    (name, parameter_file(robot, correction, from, node, name))
}

/// `controller.yaml` (the correction applied: UMBmark's, or without laps
/// the drive-wide calibration's) and `controller-exact.yaml` (the exact
/// calibration's, E_s included: of the laps when they give one, else of the
/// drive).
pub fn parameter_files(calibration: &Calibration, node: &str) -> Vec<(&'static str, String)> {
    let robot = &calibration.run.robot;
    let (applied, exact) = ("controller.yaml", "controller-exact.yaml");
    let applied_from = if calibration.umbmark.is_ok() {
        "UMBmark"
    } else {
        "the drive-wide calibration"
    };
    let mut files = vec![(
        applied,
        parameter_file(
            robot,
            &calibration.correction(),
            applied_from,
            node,
            applied,
        ),
    )];
    let laps_exact = calibration
        .umbmark
        .as_ref()
        .ok()
        .and_then(|u| u.exact.as_ref().ok())
        .map(|fit| (fit.correction, "the exact calibration"));
    let drive = calibration.drive.as_ref().ok().map(|d| {
        (
            Correction::of(robot, &d.errors),
            "the drive-wide calibration",
        )
    });
    if let Some((correction, from)) = laps_exact.or(drive) {
        files.push((exact, parameter_file(robot, &correction, from, node, exact)));
    }
    files
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_multipliers_are_the_corrected_parameters_over_the_nominal_ones() {
        let mut robot: RobotParams = serde_json::from_str(
            r#"{"wheelbase_m": 0.34, "wheel_diameter_m": 0.15, "ticks_per_rev": 4096, "square_side_m": 4}"#,
        )
        .unwrap();
        robot.ros2.multipliers.wheel_separation = 1.02;
        let correction = Correction::from_errors(1.002, 0.99, 0.34, 0.15);
        let text = parameter_file(
            &robot,
            &correction,
            "UMBmark",
            "/robot1/diff_drive_controller",
            "controller.yaml",
        );
        assert!(text.starts_with("# diff_drive_controller parameters from UMBmark"));
        let parsed: BTreeMap<String, BTreeMap<String, BTreeMap<String, f64>>> =
            serde_yaml_ng::from_str(&text).unwrap();
        let p = &parsed["/robot1/diff_drive_controller"]["ros__parameters"];
        let close = |a: f64, b: f64| (a - b).abs() < 1e-15;
        assert!(close(
            p["wheel_separation_multiplier"],
            correction.wheelbase_m / 0.34
        ));
        assert!(close(p["left_wheel_radius_multiplier"], correction.c_l));
        assert!(close(p["right_wheel_radius_multiplier"], correction.c_r));
        // The multiplier it ran with enters the comment's decomposition only.
        let change = correction.wheelbase_m / 0.34 / 1.02;
        assert!(
            text.contains(&format!("separation 1.02 x {change:.9}")),
            "{text}"
        );
    }
}
