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

mod judge;
mod motion;

use std::collections::VecDeque;

use crate::{
    calibrate::umbmark::Direction, diagnostics::SkipReason, math::Pose2, odometry::OdometryParams,
    samples::EncoderSample,
};
use judge::{Verdict, judge};
use motion::{Movement, Stillness, append};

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
    /// Shortest stand-still of the counts at a lap's start or end, s: the
    /// boundary is the last (first) sample of such a run, so counts of creep
    /// or of a slow start between single samples of no change stay in the lap.
    pub settle_s: f64,
    /// Largest turn before the first leg that is a heading correction
    /// (part of the lap) rather than a turn out of place, deg.
    pub max_heading_correction_deg: f64,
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
            settle_s: 0.15,
            max_heading_correction_deg: 10.0,
        }
    }
}

/// Whether the counts stood still at a lap's boundaries. Where a wheel
/// dithers at rest and never repeats a count, the boundary is where the
/// dithering began (`false` here).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
pub struct Settled {
    /// At the start: the counts stood still before the robot moved off.
    pub start: bool,
    /// At the end: the counts stood still after the robot stopped.
    pub end: bool,
}

impl Default for Settled {
    fn default() -> Self {
        Self {
            start: true,
            end: true,
        }
    }
}

/// A lap found in the stream, from rest to rest.
#[derive(Debug, Clone, PartialEq)]
pub struct LapWindow {
    /// The last sample at which the counts stood still before the robot
    /// moved off, ns.
    pub start_time_ns: i64,
    /// The first sample from which the counts stood still after the last
    /// turn, ns.
    pub end_time_ns: i64,
    /// The robot was at rest from here to the start (at most
    /// [`LapOptions::min_rest_s`] before it), ns.
    pub rest_before_ns: i64,
    /// The robot was at rest from the end to here (at most
    /// [`LapOptions::min_rest_s`] after it), ns.
    pub rest_after_ns: i64,
    /// Whether the counts stood still at the start and at the end.
    pub settled: Settled,
    /// A turn on the spot before the first leg (a heading correction), as
    /// the nominal odometry saw it, rad; 0 when the lap starts with its leg.
    pub heading_correction_rad: f64,
    /// The lap's direction.
    pub direction: Direction,
    /// Length of each leg as the nominal odometry saw it, m.
    pub legs_m: [f64; 4],
    /// Each corner's turn as the nominal odometry saw it, rad.
    pub turns_rad: [f64; 4],
    /// The encoder samples from start to end, both included; of a run of
    /// samples with equal counts only its first and last (the samples
    /// between move nothing).
    pub encoders: Vec<EncoderSample>,
}

/// A stretch of motion that is not a lap.
#[derive(Debug, Clone, PartialEq)]
pub struct Skipped {
    /// Start of the stretch, ns.
    pub start_time_ns: i64,
    /// End of the stretch, ns.
    pub end_time_ns: i64,
    /// Why it is not a lap.
    pub reason: SkipReason,
}

/// What the segmenter found.
#[derive(Debug, Clone, PartialEq)]
pub enum Found {
    /// A lap.
    Lap(LapWindow),
    /// A stretch that is not one.
    Skipped(Skipped),
}

/// Finds laps in encoder samples, one sample at a time.
#[derive(Debug)]
pub struct Segmenter {
    params: OdometryParams,
    side_m: Option<f64>,
    options: LapOptions,
    /// Movements since the candidate lap's start.
    candidate: VecDeque<Movement>,
    /// The movement under way, if the robot is moving (or pausing for less
    /// than a rest).
    moving: Option<Movement>,
    /// The stillness under way, if the robot is still.
    still: Option<Stillness>,
    /// A lap found, held until the rest after it is known.
    closing: Option<LapWindow>,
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
            still: None,
            closing: None,
            last: None,
            found: Vec::new(),
            rejected_legs_m: Vec::new(),
        }
    }

    fn min_rest_ns(&self) -> i64 {
        (self.options.min_rest_s * 1e9) as i64
    }

    fn settle_ns(&self) -> i64 {
        (self.options.settle_s * 1e9) as i64
    }

    /// Feeds the next sample (in time order).
    pub fn push(&mut self, sample: EncoderSample) {
        let Some(last) = self.last.replace(sample) else {
            self.still = Some(Stillness::new(sample, true, self.settle_ns()));
            return;
        };
        let dt_s = (sample.time_ns - last.time_ns) as f64 * 1e-9;
        let (left_m, right_m) = self.params.wheel_travel_m(&last, &sample);
        // A count of either wheel is jitter, not motion: it tells rest from
        // motion, while the boundaries snap to where the counts stand still.
        let tick_m = self
            .params
            .left_m_per_tick
            .max(self.params.right_m_per_tick);
        let still_m = (self.options.still_speed_mps * dt_s).max(1.01 * tick_m);
        if left_m.abs() <= still_m && right_m.abs() <= still_m {
            let (min_rest_ns, settle_ns) = (self.min_rest_ns(), self.settle_ns());
            let still = self
                .still
                .get_or_insert_with(|| Stillness::new(last, false, settle_ns));
            still.push(sample);
            let still_ns = sample.time_ns - still.since.time_ns;
            if self.moving.is_some() && still_ns >= min_rest_ns {
                // A rest: the movement ends where the counts came to a
                // standstill; a wheel that dithers on ends it where the
                // dithering began.
                match still.end_index(false) {
                    Some(end) => self.end_movement(end, true),
                    None if still_ns >= 2 * min_rest_ns => self.end_movement(0, false),
                    None => {}
                }
            }
            if let Some(closing) = &self.closing
                && sample.time_ns >= closing.end_time_ns + min_rest_ns
            {
                self.release(sample.time_ns);
            }
            return;
        }
        let still = self.still.take();
        match (&mut self.moving, still) {
            // A pause shorter than a rest: part of the movement.
            (Some(movement), Some(still)) => {
                movement.samples.extend_from_slice(&still.samples[1..])
            }
            (Some(_), None) => {}
            (None, still) => {
                let still = still.unwrap_or_else(|| Stillness::new(last, false, self.settle_ns()));
                self.start_movement(still);
            }
        }
        if let Some(movement) = &mut self.moving {
            movement.samples.push(sample);
        }
    }

    /// Hands on the lap found, whose rest after it lasted to `until_ns`.
    fn release(&mut self, until_ns: i64) {
        if let Some(mut lap) = self.closing.take() {
            lap.rest_after_ns = until_ns
                .min(lap.end_time_ns + self.min_rest_ns())
                .max(lap.end_time_ns);
            self.found.push(Found::Lap(lap));
        }
    }

    /// Starts a movement after `still`, where its counts last stood still.
    fn start_movement(&mut self, still: Stillness) {
        let (anchor, settled) = still.start_index();
        let start = still.samples[anchor];
        self.release(start.time_ns);
        if let Some(previous) = self.candidate.back_mut() {
            previous.after = still.samples[..=anchor].to_vec();
        }
        self.moving = Some(Movement {
            samples: still.samples[anchor..].to_vec(),
            after: Vec::new(),
            rest_before_ns: still.samples[0]
                .time_ns
                .max(start.time_ns - self.min_rest_ns()),
            settled: Settled {
                start: settled,
                end: true,
            },
            primitives: Vec::new(),
            end_in_start: Pose2::identity(),
        });
    }

    /// Closes the movement under way at sample `end` of the stillness that
    /// follows it; `settled` when the counts stood still there.
    fn end_movement(&mut self, end: usize, settled: bool) {
        let (Some(mut movement), Some(still)) = (self.moving.take(), self.still.as_mut()) else {
            return;
        };
        movement.samples.extend_from_slice(&still.samples[1..=end]);
        movement.settled.end = settled;
        still.drop_before(end);
        self.push_movement(movement);
        self.settle();
    }

    fn push_movement(&mut self, mut movement: Movement) {
        movement.close(
            &self.params,
            self.min_leg_m(),
            self.options.min_primitive_share,
        );
        self.candidate.push_back(movement);
    }

    /// Ends the stream. Motion still under way cannot complete a lap: it
    /// and what it would have continued are skipped.
    pub fn finish(mut self) -> Vec<Found> {
        let still_moving = self.moving.is_some() && self.still.is_none();
        if still_moving {
            if let Some(mut movement) = self.moving.take() {
                movement.settled.end = false;
                self.push_movement(movement);
            }
        } else if self.moving.is_some()
            && let Some(still) = &self.still
        {
            // The stream ends during a stillness shorter than a rest: it
            // ends the movement as a rest would.
            let end = still.end_index(true);
            self.end_movement(end.unwrap_or(0), end.is_some());
        }
        if let Some(last) = self.last {
            self.release(last.time_ns);
        }
        if let Some(first) = self.candidate.front() {
            let start = first.start_ns();
            let end = self.candidate.back().map_or(start, Movement::end_ns);
            let verdict = judge(
                &self.candidate,
                self.side_m,
                self.min_leg_m(),
                &self.options,
            );
            let reason = match (still_moving, verdict) {
                (false, Verdict::Not(reason, _)) => reason,
                (true, _) => SkipReason::EndsInMotion,
                _ => SkipReason::EndsEarly,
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

    /// The earliest time the segmenter may still report, a lap's rest
    /// before its start included: callers keep the ground truth from then on.
    pub fn earliest_pending_ns(&self) -> Option<i64> {
        self.closing
            .as_ref()
            .map(|lap| lap.rest_before_ns)
            .or(self.candidate.front().map(|m| m.rest_before_ns))
            .or(self.moving.as_ref().map(|m| m.rest_before_ns))
            .or_else(|| {
                self.still
                    .as_ref()
                    .map(|s| s.earliest_rest_ns(self.min_rest_ns()))
            })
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
            match judge(
                &self.candidate,
                self.side_m,
                self.min_leg_m(),
                &self.options,
            ) {
                Verdict::Prefix => return,
                Verdict::Lap {
                    direction,
                    legs_m,
                    turns_rad,
                    heading_correction_rad,
                } => {
                    let movements: Vec<Movement> = self.candidate.drain(..).collect();
                    let mut encoders: Vec<EncoderSample> = Vec::new();
                    for (i, movement) in movements.iter().enumerate() {
                        append(&mut encoders, &movement.samples);
                        if i + 1 < movements.len() {
                            append(&mut encoders, &movement.after);
                        }
                    }
                    let (first, last) = (&movements[0], &movements[movements.len() - 1]);
                    self.closing = Some(LapWindow {
                        start_time_ns: first.start_ns(),
                        end_time_ns: last.end_ns(),
                        rest_before_ns: first.rest_before_ns,
                        rest_after_ns: last.end_ns(),
                        settled: Settled {
                            start: first.settled.start,
                            end: last.settled.end,
                        },
                        heading_correction_rad,
                        direction,
                        legs_m,
                        turns_rad,
                        encoders,
                    });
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
    use super::motion::{MAX_STILL_SAMPLES, same_counts};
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
        laps_of(&samples(moves))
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
            skipped[0]
                .reason
                .to_string()
                .contains("leg 1 is 1.000 m long"),
            "{}",
            skipped[0].reason
        );
        assert!(
            skipped[1]
                .reason
                .to_string()
                .contains("where a leg was expected"),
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
            skipped[0]
                .reason
                .to_string()
                .contains("before the lap is complete"),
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
        assert!(
            skipped[0].reason.to_string().contains("do not close"),
            "{skipped:?}"
        );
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
            skipped[0].reason.to_string().contains("turn 1 is 60.0 deg"),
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

    /// 100 Hz samples from per-step count changes (left, right), from zero.
    fn from_steps(steps: &[(i64, i64)]) -> Vec<EncoderSample> {
        let mut sample = EncoderSample {
            time_ns: 0,
            left_ticks: 0,
            right_ticks: 0,
        };
        let mut out = vec![sample];
        for &(left, right) in steps {
            sample.time_ns += 10_000_000;
            sample.left_ticks += left;
            sample.right_ticks += right;
            out.push(sample);
        }
        out
    }

    /// The per-step count changes of `moves`, up to their last change.
    fn steps(moves: &[Move]) -> Vec<(i64, i64)> {
        let mut steps: Vec<(i64, i64)> = samples(moves)
            .windows(2)
            .map(|w| {
                (
                    w[1].left_ticks - w[0].left_ticks,
                    w[1].right_ticks - w[0].right_ticks,
                )
            })
            .collect();
        while steps.last() == Some(&(0, 0)) {
            steps.pop();
        }
        steps
    }

    fn rest(steps: usize) -> Vec<(i64, i64)> {
        vec![(0, 0); steps]
    }

    fn laps_of(all: &[EncoderSample]) -> (Vec<LapWindow>, Vec<Skipped>) {
        let mut laps = Vec::new();
        let mut skipped = Vec::new();
        for found in find_laps(
            params(),
            Some(SIDE_M),
            LapOptions::default(),
            all.iter().copied(),
        ) {
            match found {
                Found::Lap(lap) => laps.push(lap),
                Found::Skipped(s) => skipped.push(s),
            }
        }
        (laps, skipped)
    }

    /// Dead reckoning over every one of `samples`.
    fn reckon(samples: &[EncoderSample]) -> Pose2 {
        let (pose, _) = crate::odometry::integrate(params(), samples);
        pose
    }

    /// A lap whose motion begins with `first` and ends with `last`, between
    /// rests of 1 s: it starts at the sample before `first` and ends at the
    /// sample after `last`, and holds every count between.
    fn check_single_count_ends(first: (i64, i64), last: (i64, i64)) {
        let mut program = rest(100);
        program.push(first);
        program.extend(steps(&square(1.0, 0.0)));
        program.push(last);
        program.extend(rest(100));
        let all = from_steps(&program);
        let (laps, skipped) = laps_of(&all);
        assert!(skipped.is_empty(), "{skipped:?}");
        assert_eq!(laps.len(), 1);
        let lap = &laps[0];
        assert_eq!(
            lap.start_time_ns, all[100].time_ns,
            "the sample before the first count"
        );
        let last_change = all
            .windows(2)
            .rposition(|w| !same_counts(&w[0], &w[1]))
            .unwrap()
            + 1;
        assert_eq!(
            lap.end_time_ns, all[last_change].time_ns,
            "the sample of the last count"
        );
        assert_eq!(lap.settled, Settled::default());
        assert_eq!(lap.encoders.first(), Some(&all[100]));
        assert_eq!(lap.encoders.last(), Some(&all[last_change]));
        let whole = reckon(&all[100..=last_change]);
        let lap_pose = reckon(&lap.encoders);
        assert!(
            (whole.translation.vector - lap_pose.translation.vector).norm() < 1e-12,
            "{whole} {lap_pose}"
        );
    }

    #[test]
    fn a_first_and_a_last_step_of_one_count_are_in_the_lap() {
        check_single_count_ends((1, 1), (1, 1));
    }

    #[test]
    fn a_first_and_a_last_step_of_one_count_on_one_wheel_are_in_the_lap() {
        check_single_count_ends((0, 1), (1, 0));
    }

    #[test]
    fn creep_between_single_samples_of_no_change_stays_in_the_lap() {
        // Single counts, each followed by one sample of no change, before
        // the motion and after it, as real robots creep.
        let creep = [(0, 1), (0, 0), (1, 0), (0, 0), (0, 1)];
        let mut program = rest(100);
        program.extend(creep);
        program.extend(steps(&square(-1.0, 0.0)));
        program.extend(creep);
        program.extend(rest(100));
        let all = from_steps(&program);
        let (laps, skipped) = laps_of(&all);
        assert!(skipped.is_empty(), "{skipped:?}");
        assert_eq!(laps[0].start_time_ns, all[100].time_ns);
        assert_eq!(laps[0].end_time_ns, all[all.len() - 101].time_ns);
        assert_eq!(laps[0].settled, Settled::default());
    }

    #[test]
    fn counts_that_dither_at_rest_give_the_boundary_where_the_dithering_began() {
        // A lap, a rest during which the right wheel dithers by one count
        // at every sample, a second lap, a quiet rest.
        let dither: Vec<(i64, i64)> = (0..200)
            .map(|i| (0, if i % 2 == 0 { 1 } else { -1 }))
            .collect();
        let mut program = rest(100);
        program.extend(steps(&square(1.0, 0.0)));
        let first_end = program.len();
        program.extend(&dither);
        let second_start = program.len();
        program.extend(steps(&square(1.0, 0.0)));
        program.extend(rest(100));
        let all = from_steps(&program);
        let (laps, skipped) = laps_of(&all);
        assert!(skipped.is_empty(), "{skipped:?}");
        assert_eq!(laps.len(), 2);
        assert_eq!(
            laps[0].settled,
            Settled {
                start: true,
                end: false
            }
        );
        assert_eq!(laps[0].end_time_ns, all[first_end].time_ns);
        assert_eq!(
            laps[1].settled,
            Settled {
                start: false,
                end: true
            }
        );
        assert_eq!(laps[1].start_time_ns, laps[0].end_time_ns);
        assert!(laps[1].start_time_ns < all[second_start].time_ns);
        // The dithering cancels: the second lap's dead reckoning is its own.
        let lap_pose = reckon(&laps[1].encoders);
        assert!(
            lap_pose.translation.vector.norm() < 0.2 * SIDE_M,
            "{lap_pose}"
        );
    }

    #[test]
    fn a_small_turn_before_the_first_leg_is_part_of_the_lap() {
        let mut moves = vec![Rest(1.0), Turn(-5.5)];
        moves.extend(square(-1.0, 0.0));
        let (laps, skipped) = run(&moves);
        assert!(skipped.is_empty(), "{skipped:?}");
        assert_eq!(laps.len(), 1);
        assert!(
            (laps[0].heading_correction_rad.to_degrees() + 5.5).abs() < 0.1,
            "{}",
            laps[0].heading_correction_rad.to_degrees()
        );
        // Rest to rest: the lap starts before the correction.
        assert_eq!(laps[0].start_time_ns, samples(&moves)[100].time_ns);

        let mut moves = vec![Rest(1.0), Turn(-30.0), Rest(1.0)];
        moves.extend(square(-1.0, 0.0));
        let (laps, skipped) = run(&moves);
        assert_eq!(laps.len(), 1, "the square after it is still a lap");
        assert!(
            skipped[0]
                .reason
                .to_string()
                .contains("a turn of -30.0 deg where a leg was expected"),
            "{skipped:?}"
        );
    }

    #[test]
    fn a_small_turn_after_the_last_turn_is_part_of_the_lap() {
        // The last corner over- or under-shot and corrected on the spot,
        // either way, before the rest.
        for correction in [4.0, -6.0] {
            let mut moves = vec![Rest(1.0)];
            moves.extend(square(-1.0, 0.0));
            let rest = moves.pop();
            moves.push(Turn(correction));
            moves.extend(rest);
            let (laps, skipped) = run(&moves);
            assert!(skipped.is_empty(), "{correction}: {skipped:?}");
            assert_eq!(laps.len(), 1);
            let last = laps[0].turns_rad[3].to_degrees();
            assert!((last - (-90.0 + correction)).abs() < 0.1, "{last}");
        }
    }

    #[test]
    fn a_lap_is_held_until_the_rest_after_it_is_known() {
        let moves = program(vec![square(1.0, 0.0)]);
        let all = samples(&moves);
        let (laps, _) = laps_of(&all);
        let lap = &laps[0];
        let min_rest_ns = (LapOptions::default().min_rest_s * 1e9) as i64;
        assert_eq!(lap.rest_after_ns, lap.end_time_ns + min_rest_ns);
        assert_eq!(lap.rest_before_ns, lap.start_time_ns - min_rest_ns);
    }

    #[test]
    fn a_long_rest_holds_few_samples_even_when_a_wheel_dithers() {
        let mut segmenter = Segmenter::new(params(), Some(SIDE_M), LapOptions::default());
        let quiet = from_steps(&rest(100_000));
        for sample in &quiet {
            segmenter.push(*sample);
        }
        assert_eq!(segmenter.still.as_ref().map(|s| s.samples.len()), Some(2));
        let dither: Vec<(i64, i64)> = (0..200_000)
            .map(|i| (if i % 2 == 0 { 1 } else { -1 }, 0))
            .collect();
        for sample in from_steps(&dither) {
            segmenter.push(EncoderSample {
                time_ns: sample.time_ns + quiet[quiet.len() - 1].time_ns,
                ..sample
            });
        }
        let held = segmenter.still.as_ref().map_or(0, |s| s.samples.len());
        assert!(held <= MAX_STILL_SAMPLES, "{held}");
        assert!(segmenter.found.is_empty());
    }
}
