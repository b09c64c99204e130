//! The verdict on a candidate lap: whether the legs and turns of the
//! movements collected so far are a lap, may still become one, or cannot
//! (and why).
//!
//! In: the candidate's [`Movement`]s, the side L and the tolerances. Out: a
//! [`Verdict`].

use std::collections::VecDeque;

use super::{
    LapOptions,
    motion::{Kind, Movement, Primitive, merge_small},
};
use crate::{calibrate::umbmark::Direction, diagnostics::SkipReason, math::Pose2};

/// How far a list of primitives is from being a lap.
pub(super) enum Verdict {
    Lap {
        direction: Direction,
        legs_m: [f64; 4],
        turns_rad: [f64; 4],
        heading_correction_rad: f64,
    },
    Prefix,
    /// Not a lap: why, and the length of the leg that did not fit, if that was it.
    Not(SkipReason, Option<f64>),
}

/// Judges the candidate lap made of `movements`; `side_m` is L when known,
/// `min_leg_m` the scale below which a motion is too small to count.
pub(super) fn judge(
    movements: &VecDeque<Movement>,
    side_m: Option<f64>,
    min_leg_m: f64,
    options: &LapOptions,
) -> Verdict {
    let primitives: Vec<Primitive> = movements
        .iter()
        .flat_map(|m| m.primitives.iter().copied())
        .collect();
    let mut primitives = merge_small(&primitives, min_leg_m, options.min_primitive_share);
    // A small turn on the spot before the first leg corrects the heading: it
    // is part of the lap, which is still measured from rest.
    let heading_correction_rad = match primitives.first() {
        Some(p)
            if p.kind == Kind::Turn
                && p.turn_rad.abs() <= options.max_heading_correction_deg.to_radians() =>
        {
            primitives.remove(0).turn_rad
        }
        _ => 0.0,
    };
    let sign = match sequence(&primitives, side_m, options) {
        Ok(sign) => sign,
        Err(not) => return not,
    };
    if primitives.len() < 8 {
        return Verdict::Prefix;
    }
    // Closure: the odometry must end near where it started (the movements
    // composed; the rests between them hardly move).
    let pose = movements
        .iter()
        .fold(Pose2::identity(), |pose, m| pose * m.end_in_start);
    let legs: Vec<f64> = primitives.iter().step_by(2).map(|p| p.distance_m).collect();
    let side = side_m.unwrap_or(legs.iter().sum::<f64>() / 4.0);
    let gap = pose.translation.vector.norm();
    if gap > options.closure_tolerance * side {
        return Verdict::Not(SkipReason::NotClosed { gap_m: gap }, None);
    }
    let turns: Vec<f64> = primitives
        .iter()
        .skip(1)
        .step_by(2)
        .map(|p| p.turn_rad)
        .collect();
    Verdict::Lap {
        direction: if sign > 0.0 {
            Direction::Ccw
        } else {
            Direction::Cw
        },
        legs_m: [legs[0], legs[1], legs[2], legs[3]],
        turns_rad: [turns[0], turns[1], turns[2], turns[3]],
        heading_correction_rad,
    }
}

/// Checks that `primitives` alternate legs of about L and turns of about
/// 90 deg the same way, at most a lap of them; the sign of the turns (0
/// before the first).
fn sequence(primitives: &[Primitive], side_m: Option<f64>, o: &LapOptions) -> Result<f64, Verdict> {
    let not = |reason, leg_m| Err(Verdict::Not(reason, leg_m));
    let quarter = std::f64::consts::FRAC_PI_2;
    let mut sign = 0.0;
    let mut first_leg_m = None;
    for (i, p) in primitives.iter().enumerate() {
        let expected = if i % 2 == 0 { Kind::Leg } else { Kind::Turn };
        if i >= 8 {
            let motions = primitives.len();
            return not(SkipReason::TooMuchMotion { motions }, None);
        }
        if p.kind != expected {
            let reason = match expected {
                Kind::Leg => SkipReason::TurnForLeg {
                    turn_deg: p.turn_rad.to_degrees(),
                    motion: i + 1,
                },
                Kind::Turn => SkipReason::LegForTurn { motion: i + 1 },
            };
            return not(reason, None);
        }
        match p.kind {
            Kind::Leg => {
                let reference = side_m.or(first_leg_m).unwrap_or(p.distance_m);
                first_leg_m.get_or_insert(p.distance_m);
                if p.distance_m <= 0.0
                    || (p.distance_m - reference).abs() > o.leg_tolerance * reference
                {
                    let reason = SkipReason::LegLength {
                        leg: i / 2 + 1,
                        length_m: p.distance_m,
                        expected_m: reference,
                    };
                    return not(reason, Some(p.distance_m));
                }
            }
            Kind::Turn => {
                let (turn, turn_deg) = (i / 2 + 1, p.turn_rad.to_degrees());
                let this_sign = p.turn_rad.signum();
                if sign == 0.0 {
                    sign = this_sign;
                } else if this_sign != sign {
                    return not(SkipReason::TurnAgainst { turn, turn_deg }, None);
                }
                if (p.turn_rad.abs() - quarter).abs() > o.turn_tolerance_deg.to_radians() {
                    return not(SkipReason::TurnAngle { turn, turn_deg }, None);
                }
            }
        }
    }
    Ok(sign)
}
