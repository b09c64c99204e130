//! Stage `laps`: finds the cw and ccw square laps in a stream of encoder
//! samples, and says why every other stretch of motion was skipped.
//!
//! In: [`EncoderSample`]s in time order, the nominal [`OdometryParams`] and
//! the side L (when known). Out: [`LapWindow`]s (start, end, direction, the
//! lap's encoder samples) and [`Skipped`] stretches with their reason.
//!
//! A lap is the motion between two rests of the robot that the odometry sees
//! as four legs of about L, each followed by a turn of about 90 deg, all
//! turns the same way, ending near where it started. Rests inside a lap (at
//! the corners) do not split it: the motion between rests is collected until
//! it forms a lap, and when it cannot become one the oldest movement is
//! given up as skipped and the rest is tried again. The segmenter keeps only
//! the samples of the lap it is assembling.
//!
//! The encoders cannot tell the rest that ends a lap from a pause at a
//! corner: a recording that starts in the middle of a lap may pair that
//! lap's second half with the next lap's first half (it is a square too).
//! Start recordings at rest before the first lap.

use std::collections::VecDeque;

use nalgebra::{Translation2, UnitComplex};

use crate::{
    math::{Pose2, small_sin_cos},
    odometry::OdometryParams,
    samples::EncoderSample,
    umbmark::Direction,
};

/// Tolerances of the segmentation.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LapOptions {
    /// Shortest stillness that counts as a rest, s.
    pub min_rest_s: f64,
    /// Wheel speed below which a wheel counts as still, m/s.
    pub still_speed_mps: f64,
    /// Largest deviation of a corner from 90 deg, deg.
    pub turn_tolerance_deg: f64,
    /// Largest deviation of a leg from L, as a share of L.
    pub leg_tolerance: f64,
    /// Largest distance between a lap's odometric start and end, as a share of L.
    pub closure_tolerance: f64,
    /// Motion below this (m of travel, or deg of turn) merges into its neighbours.
    pub min_primitive_share: f64,
}

impl Default for LapOptions {
    fn default() -> Self {
        Self {
            min_rest_s: 0.3,
            still_speed_mps: 0.005,
            turn_tolerance_deg: 20.0,
            leg_tolerance: 0.2,
            closure_tolerance: 0.2,
            min_primitive_share: 0.05,
        }
    }
}

/// A lap found in the stream.
#[derive(Debug, Clone, PartialEq)]
pub struct LapWindow {
    /// Time the robot started moving, ns.
    pub start_time_ns: i64,
    /// Time the robot came to rest after the last turn, ns.
    pub end_time_ns: i64,
    /// The lap's direction.
    pub direction: Direction,
    /// Length of each leg as the nominal odometry saw it, m.
    pub legs_m: [f64; 4],
    /// Each corner's turn as the nominal odometry saw it, rad.
    pub turns_rad: [f64; 4],
    /// The encoder samples from start to end, both included.
    pub encoders: Vec<EncoderSample>,
}

/// A stretch of motion that is not a lap.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Skipped {
    /// Start of the stretch, ns.
    pub start_time_ns: i64,
    /// End of the stretch, ns.
    pub end_time_ns: i64,
    /// Why it is not a lap.
    pub reason: String,
}

/// What the segmenter found.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    /// A lap.
    Lap(LapWindow),
    /// A stretch that is not one.
    Skipped(Skipped),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    Leg,
    Turn,
}

/// A run of intervals of one kind of motion.
#[derive(Debug, Clone, Copy)]
struct Primitive {
    kind: Kind,
    distance_m: f64,
    turn_rad: f64,
}

/// The motion between two rests.
#[derive(Debug, Clone)]
struct Movement {
    samples: Vec<EncoderSample>,
    primitives: Vec<Primitive>,
    /// Dead reckoning over the movement, from its start: for the closure
    /// check, which composes the movements instead of integrating again.
    end_in_start: Pose2,
}

impl Movement {
    /// Adds one interval's wheel travel to the primitive of its kind.
    fn add(&mut self, left_m: f64, right_m: f64, wheelbase_m: f64) {
        let distance_m = 0.5 * (left_m + right_m);
        let turn_rad = (right_m - left_m) / wheelbase_m;
        if distance_m == 0.0 && turn_rad == 0.0 {
            return;
        }
        let (sin, cos) = small_sin_cos(0.5 * turn_rad);
        let turn = UnitComplex::from_cos_sin_unchecked(cos * cos - sin * sin, 2.0 * sin * cos);
        self.end_in_start *=
            Pose2::from_parts(Translation2::new(distance_m * cos, distance_m * sin), turn);
        let kind = if (turn_rad * 0.5 * wheelbase_m).abs() > distance_m.abs() {
            Kind::Turn
        } else {
            Kind::Leg
        };
        match self.primitives.last_mut() {
            Some(p) if p.kind == kind => {
                p.distance_m += distance_m;
                p.turn_rad += turn_rad;
            }
            _ => self.primitives.push(Primitive {
                kind,
                distance_m,
                turn_rad,
            }),
        }
    }

    fn start_ns(&self) -> i64 {
        self.samples.first().map_or(0, |s| s.time_ns)
    }
    fn end_ns(&self) -> i64 {
        self.samples.last().map_or(0, |s| s.time_ns)
    }
}

/// How far a list of primitives is from being a lap.
enum Verdict {
    Lap {
        direction: Direction,
        legs_m: [f64; 4],
        turns_rad: [f64; 4],
    },
    Prefix,
    /// Not a lap: why, and the length of the leg that did not fit, if that was it.
    Not(String, Option<f64>),
}

/// Finds laps in encoder samples, one sample at a time.
#[derive(Debug)]
pub struct Segmenter {
    params: OdometryParams,
    side_m: Option<f64>,
    options: LapOptions,
    /// Movements since the candidate lap's start.
    candidate: VecDeque<Movement>,
    /// The movement under way, if the robot is moving.
    moving: Option<Movement>,
    /// Samples of the current stillness (the last one is where motion would start).
    still_since: Option<EncoderSample>,
    last: Option<EncoderSample>,
    found: Vec<Found>,
    /// Lengths of legs that did not fit L, for telling a wrong L.
    rejected_legs_m: Vec<f64>,
}

/// Rejected legs kept (enough for a median).
const MAX_REJECTED_LEGS: usize = 1000;

impl Segmenter {
    /// A segmenter for a robot with nominal odometry `params` and square side
    /// `side_m` (`None`: legs need only agree with each other).
    pub fn new(params: OdometryParams, side_m: Option<f64>, options: LapOptions) -> Self {
        Self {
            params,
            side_m,
            options,
            candidate: VecDeque::new(),
            moving: None,
            still_since: None,
            last: None,
            found: Vec::new(),
            rejected_legs_m: Vec::new(),
        }
    }

    /// Feeds the next sample (in time order).
    pub fn push(&mut self, sample: EncoderSample) {
        let Some(last) = self.last.replace(sample) else {
            self.still_since = Some(sample);
            return;
        };
        let dt_s = (sample.time_ns - last.time_ns) as f64 * 1e-9;
        let (left_m, right_m) = self.params.wheel_travel_m(&last, &sample);
        // At least one count of either wheel is jitter, not motion.
        let tick_m = self
            .params
            .left_m_per_tick
            .max(self.params.right_m_per_tick);
        let still_m = (self.options.still_speed_mps * dt_s).max(1.01 * tick_m);
        if left_m.abs() <= still_m && right_m.abs() <= still_m {
            let since = *self.still_since.get_or_insert(last);
            if let Some(movement) = &mut self.moving {
                movement.samples.push(sample);
                movement.add(left_m, right_m, self.params.wheelbase_m);
                if (sample.time_ns - since.time_ns) as f64 * 1e-9 >= self.options.min_rest_s {
                    self.end_movement(since.time_ns);
                }
            }
            return;
        }
        self.still_since = None;
        let moving = self.moving.get_or_insert_with(|| Movement {
            samples: vec![last],
            primitives: Vec::new(),
            end_in_start: Pose2::identity(),
        });
        moving.samples.push(sample);
        moving.add(left_m, right_m, self.params.wheelbase_m);
    }

    /// Ends the stream. Motion still under way cannot complete a lap: it
    /// and what it would have continued are skipped.
    pub fn finish(mut self) -> Vec<Found> {
        let still_moving = self.moving.is_some() && self.still_since.is_none();
        if let Some(mut movement) = self.moving.take() {
            if let Some(since) = self.still_since {
                movement.samples.retain(|s| s.time_ns <= since.time_ns);
            }
            movement.primitives = merge_small(
                &movement.primitives,
                self.min_leg_m(),
                self.options.min_primitive_share,
            );
            self.candidate.push_back(movement);
            if !still_moving {
                self.settle();
            }
        }
        if let Some(first) = self.candidate.front() {
            let start = first.start_ns();
            let end = self.candidate.back().map_or(start, Movement::end_ns);
            let reason = match (still_moving, self.judge()) {
                (false, Verdict::Not(reason, _)) => reason,
                (true, _) => "the recording ends while the robot moves, before the lap is complete"
                    .to_string(),
                _ => "the recording ends before the lap is complete".to_string(),
            };
            self.found.push(Found::Skipped(Skipped {
                start_time_ns: start,
                end_time_ns: end,
                reason,
            }));
        }
        self.found
    }

    /// Lengths of the legs that were not about L (a few hundred at most).
    pub fn rejected_legs_m(&self) -> &[f64] {
        &self.rejected_legs_m
    }

    /// Takes what was found so far.
    pub fn drain(&mut self) -> Vec<Found> {
        std::mem::take(&mut self.found)
    }

    /// The earliest time the segmenter may still report: callers keep the
    /// ground truth from then on.
    pub fn earliest_pending_ns(&self) -> Option<i64> {
        self.candidate
            .front()
            .or(self.moving.as_ref())
            .map(Movement::start_ns)
            .or(self.still_since.map(|s| s.time_ns))
    }

    /// Closes the movement under way at `end_ns`, where the robot came to rest.
    fn end_movement(&mut self, end_ns: i64) {
        let Some(mut movement) = self.moving.take() else {
            return;
        };
        movement.samples.retain(|s| s.time_ns <= end_ns);
        movement.primitives = merge_small(
            &movement.primitives,
            self.min_leg_m(),
            self.options.min_primitive_share,
        );
        self.candidate.push_back(movement);
        self.settle();
    }

    /// The scale against which a leg is too small to count: L, but never
    /// more than 2 m, so that a wrong L does not hide the real legs.
    fn min_leg_m(&self) -> f64 {
        self.side_m.unwrap_or(1.0).min(2.0)
    }

    /// Takes a lap if the candidate is one, gives up its oldest movements
    /// while it cannot become one.
    fn settle(&mut self) {
        loop {
            if self.candidate.is_empty() {
                return;
            }
            match self.judge() {
                Verdict::Prefix => return,
                Verdict::Lap {
                    direction,
                    legs_m,
                    turns_rad,
                } => {
                    let mut encoders: Vec<EncoderSample> = Vec::new();
                    for movement in self.candidate.drain(..) {
                        encoders.extend(movement.samples);
                    }
                    encoders.dedup_by_key(|s| s.time_ns);
                    self.found.push(Found::Lap(LapWindow {
                        start_time_ns: encoders.first().map_or(0, |s| s.time_ns),
                        end_time_ns: encoders.last().map_or(0, |s| s.time_ns),
                        direction,
                        legs_m,
                        turns_rad,
                        encoders,
                    }));
                    return;
                }
                Verdict::Not(reason, leg_m) => {
                    if let Some(leg_m) = leg_m
                        && self.rejected_legs_m.len() < MAX_REJECTED_LEGS
                    {
                        self.rejected_legs_m.push(leg_m);
                    }
                    let dropped = self.candidate.pop_front().expect("candidate not empty");
                    self.found.push(Found::Skipped(Skipped {
                        start_time_ns: dropped.start_ns(),
                        end_time_ns: dropped.end_ns(),
                        reason,
                    }));
                }
            }
        }
    }

    fn judge(&self) -> Verdict {
        let primitives: Vec<Primitive> = self
            .candidate
            .iter()
            .flat_map(|m| m.primitives.iter().copied())
            .collect();
        let primitives = merge_small(
            &primitives,
            self.min_leg_m(),
            self.options.min_primitive_share,
        );
        let o = &self.options;
        let quarter = std::f64::consts::FRAC_PI_2;
        let mut sign = 0.0;
        let mut first_leg_m = None;
        for (i, p) in primitives.iter().enumerate() {
            let expected = if i % 2 == 0 { Kind::Leg } else { Kind::Turn };
            if i >= 8 {
                return Verdict::Not(
                    format!(
                        "more motion than one lap: {} legs and turns without closing the square",
                        primitives.len()
                    ),
                    None,
                );
            }
            if p.kind != expected {
                return Verdict::Not(
                    match expected {
                        Kind::Leg => format!(
                            "a turn of {:.1} deg where a leg was expected (motion {} of the lap)",
                            p.turn_rad.to_degrees(),
                            i + 1
                        ),
                        Kind::Turn => format!(
                            "two legs without a turn between them (motion {} of the lap)",
                            i + 1
                        ),
                    },
                    None,
                );
            }
            match p.kind {
                Kind::Leg => {
                    let reference = self.side_m.or(first_leg_m).unwrap_or(p.distance_m);
                    first_leg_m.get_or_insert(p.distance_m);
                    if p.distance_m <= 0.0
                        || (p.distance_m - reference).abs() > o.leg_tolerance * reference
                    {
                        return Verdict::Not(
                            format!(
                                "leg {} is {:.3} m long, not about {reference:.3} m",
                                i / 2 + 1,
                                p.distance_m
                            ),
                            Some(p.distance_m),
                        );
                    }
                }
                Kind::Turn => {
                    let this_sign = p.turn_rad.signum();
                    if sign == 0.0 {
                        sign = this_sign;
                    } else if this_sign != sign {
                        return Verdict::Not(
                            format!(
                                "turn {} goes the other way ({:.1} deg)",
                                i / 2 + 1,
                                p.turn_rad.to_degrees()
                            ),
                            None,
                        );
                    }
                    if (p.turn_rad.abs() - quarter).abs() > o.turn_tolerance_deg.to_radians() {
                        return Verdict::Not(
                            format!(
                                "turn {} is {:.1} deg, not about 90 deg",
                                i / 2 + 1,
                                p.turn_rad.to_degrees()
                            ),
                            None,
                        );
                    }
                }
            }
        }
        if primitives.len() < 8 {
            return Verdict::Prefix;
        }
        // Closure: the odometry must end near where it started (the
        // movements composed; the rests between them do not move).
        let pose = self
            .candidate
            .iter()
            .fold(Pose2::identity(), |pose, m| pose * m.end_in_start);
        let legs: Vec<f64> = primitives.iter().step_by(2).map(|p| p.distance_m).collect();
        let side = self.side_m.unwrap_or(legs.iter().sum::<f64>() / 4.0);
        let gap = pose.translation.vector.norm();
        if gap > o.closure_tolerance * side {
            return Verdict::Not(
                format!(
                    "four legs and turns that do not close: the odometry ends {gap:.3} m from the start"
                ),
                None,
            );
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
        }
    }
}

/// Merges primitives too small to be a leg or a turn into their neighbours,
/// and neighbours of the same kind into one.
fn merge_small(primitives: &[Primitive], side_m: f64, share: f64) -> Vec<Primitive> {
    let significant = |p: &Primitive| match p.kind {
        Kind::Leg => p.distance_m.abs() >= share * side_m,
        Kind::Turn => p.turn_rad.abs() >= (share * 90.0).to_radians(),
    };
    let mut merged: Vec<Primitive> = Vec::new();
    let mut pending = Primitive {
        kind: Kind::Leg,
        distance_m: 0.0,
        turn_rad: 0.0,
    };
    for p in primitives {
        if !significant(p) {
            pending.distance_m += p.distance_m;
            pending.turn_rad += p.turn_rad;
            continue;
        }
        let mut p = *p;
        p.distance_m += pending.distance_m;
        p.turn_rad += pending.turn_rad;
        pending.distance_m = 0.0;
        pending.turn_rad = 0.0;
        match merged.last_mut() {
            Some(last) if last.kind == p.kind => {
                last.distance_m += p.distance_m;
                last.turn_rad += p.turn_rad;
            }
            _ => merged.push(p),
        }
    }
    if let Some(last) = merged.last_mut() {
        last.distance_m += pending.distance_m;
        last.turn_rad += pending.turn_rad;
    }
    merged
}

/// Segments a whole sequence of samples at once.
pub fn find_laps(
    params: OdometryParams,
    side_m: Option<f64>,
    options: LapOptions,
    samples: impl IntoIterator<Item = EncoderSample>,
) -> Vec<Found> {
    let mut segmenter = Segmenter::new(params, side_m, options);
    for sample in samples {
        segmenter.push(sample);
    }
    segmenter.finish()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::RobotParams;

    const SIDE_M: f64 = 2.0;
    const B_M: f64 = 0.4;

    fn params() -> OdometryParams {
        OdometryParams::nominal(&RobotParams {
            wheelbase_m: B_M,
            wheel_diameter_m: 0.1,
            ticks_per_rev: 2000.0,
            square_side_m: Some(SIDE_M),
            counter_bits: None,
            ros2: Default::default(),
            sources: Default::default(),
        })
    }

    enum Move {
        Leg(f64),
        Turn(f64),
        Rest(f64),
    }
    use Move::*;

    /// Encoder samples at 100 Hz for a program of moves at 0.5 m/s wheel speed.
    fn samples(moves: &[Move]) -> Vec<EncoderSample> {
        let p = params();
        let (mut left_m, mut right_m, mut t_ns) = (0.0_f64, 0.0_f64, 0_i64);
        let mut out = vec![EncoderSample {
            time_ns: 0,
            left_ticks: 0,
            right_ticks: 0,
        }];
        let mut emit = |dl: f64, dr: f64, left_m: &mut f64, right_m: &mut f64, t_ns: &mut i64| {
            *left_m += dl;
            *right_m += dr;
            *t_ns += 10_000_000;
            out.push(EncoderSample {
                time_ns: *t_ns,
                left_ticks: (*left_m / p.left_m_per_tick).round() as i64,
                right_ticks: (*right_m / p.right_m_per_tick).round() as i64,
            });
        };
        for m in moves {
            let (wheel_l, wheel_r, steps) = match *m {
                Leg(d) => (d, d, (d.abs() / 0.005).ceil()),
                Turn(deg) => {
                    let w = deg.to_radians() * 0.5 * B_M;
                    (-w, w, (w.abs() / 0.005).ceil())
                }
                Rest(s) => (0.0, 0.0, (s / 0.01).round()),
            };
            for _ in 0..steps as usize {
                emit(
                    wheel_l / steps,
                    wheel_r / steps,
                    &mut left_m,
                    &mut right_m,
                    &mut t_ns,
                );
            }
        }
        out
    }

    fn square(sign: f64, corner_pause_s: f64) -> Vec<Move> {
        let mut moves = Vec::new();
        for corner in 0..4 {
            moves.push(Leg(SIDE_M));
            moves.push(Rest(corner_pause_s));
            moves.push(Turn(sign * 90.0));
            if corner < 3 {
                moves.push(Rest(corner_pause_s));
            }
        }
        moves.push(Rest(1.0));
        moves
    }

    fn run(moves: &[Move]) -> (Vec<LapWindow>, Vec<Skipped>) {
        let mut laps = Vec::new();
        let mut skipped = Vec::new();
        for found in find_laps(
            params(),
            Some(SIDE_M),
            LapOptions::default(),
            samples(moves),
        ) {
            match found {
                Found::Lap(lap) => laps.push(lap),
                Found::Skipped(s) => skipped.push(s),
            }
        }
        (laps, skipped)
    }

    fn program(parts: Vec<Vec<Move>>) -> Vec<Move> {
        let mut moves = vec![Rest(1.0)];
        moves.extend(parts.into_iter().flatten());
        moves
    }

    #[test]
    fn finds_laps_with_and_without_corner_pauses() {
        let (laps, skipped) = run(&program(vec![
            square(-1.0, 0.0),
            square(1.0, 0.8),
            square(-1.0, 0.35),
        ]));
        assert!(skipped.is_empty(), "{skipped:?}");
        let directions: Vec<_> = laps.iter().map(|l| l.direction).collect();
        assert_eq!(directions, [Direction::Cw, Direction::Ccw, Direction::Cw]);
        for lap in &laps {
            for leg in lap.legs_m {
                assert!((leg - SIDE_M).abs() < 1e-3, "{leg}");
            }
            for turn in lap.turns_rad {
                assert!((turn.abs().to_degrees() - 90.0).abs() < 0.1, "{turn}");
            }
            assert_eq!(lap.encoders.first().unwrap().time_ns, lap.start_time_ns);
            assert_eq!(lap.encoders.last().unwrap().time_ns, lap.end_time_ns);
        }
    }

    #[test]
    fn a_lap_starts_where_motion_starts_and_ends_where_it_stops() {
        let (laps, _) = run(&program(vec![square(1.0, 0.0)]));
        let all = samples(&program(vec![square(1.0, 0.0)]));
        // The program rests 1 s (100 samples) first.
        assert_eq!(laps[0].start_time_ns, all[100].time_ns);
        let moving: Vec<_> = all
            .windows(2)
            .filter(|w| w[0].left_ticks != w[1].left_ticks)
            .collect();
        assert_eq!(laps[0].end_time_ns, moving.last().unwrap()[1].time_ns);
    }

    #[test]
    fn motion_that_is_not_a_lap_is_skipped_with_the_reason() {
        let (laps, skipped) = run(&program(vec![
            vec![Leg(1.0), Rest(1.0)],
            square(1.0, 0.0),
            vec![Turn(180.0), Rest(1.0)],
        ]));
        assert_eq!(laps.len(), 1);
        assert_eq!(skipped.len(), 2, "{skipped:?}");
        assert!(
            skipped[0].reason.contains("leg 1 is 1.000 m long"),
            "{}",
            skipped[0].reason
        );
        assert!(
            skipped[1].reason.contains("where a leg was expected"),
            "{}",
            skipped[1].reason
        );
        assert!(skipped[0].end_time_ns < laps[0].start_time_ns);
    }

    #[test]
    fn an_unfinished_lap_at_the_end_is_skipped() {
        let mut moves = program(vec![square(-1.0, 0.5)]);
        moves.extend([Leg(SIDE_M), Rest(0.5), Turn(-90.0), Rest(0.5), Leg(SIDE_M)]);
        let (laps, skipped) = run(&moves);
        assert_eq!(laps.len(), 1);
        assert_eq!(skipped.len(), 1);
        assert!(
            skipped[0].reason.contains("before the lap is complete"),
            "{skipped:?}"
        );
    }

    #[test]
    fn a_recording_that_starts_mid_lap_finds_the_next_full_lap() {
        // The last two legs of a cw lap (with corner pauses), then a full ccw
        // lap. (The tail of a lap in the same direction would, with the next
        // lap's first half, make a square too: the encoders cannot tell a
        // lap's end from a corner pause.)
        let tail = vec![
            Leg(SIDE_M),
            Rest(0.5),
            Turn(-90.0),
            Rest(0.5),
            Leg(SIDE_M),
            Rest(0.5),
            Turn(-90.0),
            Rest(1.0),
        ];
        let (laps, skipped) = run(&program(vec![tail, square(1.0, 0.5)]));
        assert_eq!(laps.len(), 1, "{skipped:?}");
        assert_eq!(laps[0].direction, Direction::Ccw);
        assert!(!skipped.is_empty());
        assert!(
            skipped
                .iter()
                .all(|s| s.end_time_ns <= laps[0].start_time_ns),
            "{skipped:?} {:?}",
            (laps[0].start_time_ns, laps[0].end_time_ns)
        );
    }

    #[test]
    fn a_square_that_does_not_close_is_not_a_lap() {
        // Four legs and four left turns of 75 deg: each turn is within the
        // tolerance, the figure does not close.
        let mut moves = vec![Rest(1.0)];
        for _ in 0..4 {
            moves.extend([Leg(SIDE_M), Turn(75.0)]);
        }
        moves.push(Rest(1.0));
        let (laps, skipped) = run(&moves);
        assert!(laps.is_empty());
        assert!(skipped[0].reason.contains("do not close"), "{skipped:?}");
    }

    #[test]
    fn turns_far_from_90_degrees_are_not_corners() {
        let mut moves = vec![Rest(1.0)];
        for _ in 0..4 {
            moves.extend([Leg(SIDE_M), Turn(60.0)]);
        }
        moves.push(Rest(1.0));
        let (laps, skipped) = run(&moves);
        assert!(laps.is_empty());
        assert!(
            skipped[0].reason.contains("turn 1 is 60.0 deg"),
            "{skipped:?}"
        );
    }

    #[test]
    fn without_a_side_length_legs_need_only_agree() {
        let moves = program(vec![square(1.0, 0.0)]);
        let found = find_laps(params(), None, LapOptions::default(), samples(&moves));
        assert!(matches!(found.as_slice(), [Found::Lap(_)]), "{found:?}");
    }

    #[test]
    fn holds_only_the_lap_being_assembled() {
        let mut segmenter = Segmenter::new(params(), Some(SIDE_M), LapOptions::default());
        let all = samples(&program(vec![
            square(1.0, 0.0),
            square(-1.0, 0.0),
            square(1.0, 0.0),
        ]));
        let mut held = 0;
        for sample in all {
            segmenter.push(sample);
            held = held.max(
                segmenter
                    .candidate
                    .iter()
                    .map(|m| m.samples.len())
                    .sum::<usize>()
                    + segmenter.moving.as_ref().map_or(0, |m| m.samples.len()),
            );
            segmenter.drain();
        }
        let one_lap = samples(&square(1.0, 0.0)).len();
        assert!(held <= one_lap + 1, "held {held}, a lap has {one_lap}");
    }
}
