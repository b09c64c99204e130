//! Stage `simulate`: a kinematic simulator of a differential-drive robot
//! driving the UMBmark square under its own nominal odometry, and driving
//! about at random (straights, arcs, turns on the spot, stops).
//!
//! In: a [`SimConfig`] (nominal robot, true errors `E_d`, `E_b`, `E_s`, the
//! laps, speeds, rates, noise, seed). Out: a [`Simulation`]: encoder and
//! ground-truth samples, and the [`Truth`] that made them. `write` turns it
//! into an MCAP recording that follows umbmark's input contract.
//!
//! The robot executes each leg by turning both wheels through the same angle
//! and each corner by turning them through opposite angles, so its *nominal*
//! odometry returns to the start; its true wheels (diameters `D_L`, `D_R`,
//! wheelbase `E_b b`) make it drift. Within one leg or turn the wheel angles
//! stay proportional, so the true path is an exact circular arc: no
//! integration error enters the truth.

mod parameters;
pub mod write;

pub use parameters::{
    LapSpec, PARAMETERS, Parameter, ParameterKind, Range, SimConfig, SimError, parse_laps,
};

use std::f64::consts::PI;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

use crate::{
    calibrate::umbmark::Direction,
    config::RobotParams,
    math::{Pose2, heading_rad, interpolate, pose2},
    samples::{EncoderSample, PoseSample},
};

/// The true parameters of a simulated robot.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Truth {
    /// `E_d = D_R / D_L`.
    pub e_d: f64,
    /// `E_b = b_actual / b_nominal`.
    pub e_b: f64,
    /// `E_s = (D_R + D_L) / 2 / D_nominal`.
    pub e_s: f64,
    /// True left wheel diameter, m.
    pub left_wheel_diameter_m: f64,
    /// True right wheel diameter, m.
    pub right_wheel_diameter_m: f64,
    /// True wheelbase, m.
    pub wheelbase_m: f64,
    /// The laps driven.
    pub laps: Vec<LapSpec>,
    /// The seed.
    pub seed: u64,
}

/// A simulated recording.
#[derive(Debug, Clone)]
pub struct Simulation {
    /// The robot's nominal parameters, as its `umbmark.robot` record states them.
    pub robot: RobotParams,
    /// The true parameters.
    pub truth: Truth,
    /// Encoder samples, by time.
    pub encoders: Vec<EncoderSample>,
    /// Ground-truth samples (with noise), by time.
    pub ground_truth: Vec<PoseSample>,
    /// Each lap's true motion: when the wheels set off and came to rest,
    /// and the true poses there.
    pub lap_motion: Vec<LapMotion>,
    /// What happened to the ground truth during the ordinary driving.
    pub drive: DriveEvents,
    /// The configuration that made it.
    pub config: SimConfig,
}

/// The ordinary driving's span and what happened to its ground truth.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct DriveEvents {
    /// When the ordinary driving started and ended, ns (none without it).
    pub span_ns: Option<(i64, i64)>,
    /// When the robot was carried (start, end), ns.
    pub carried_ns: Option<(i64, i64)>,
    /// When the ground truth jumped, ns, and by how much to the side
    /// (world y), m.
    pub jump: Option<(i64, f64)>,
    /// When the ground truth was missing (start, end), ns.
    pub truth_gap_ns: Option<(i64, i64)>,
}

impl DriveEvents {
    /// The ground truth as the jump and the gap leave it.
    fn apply(&self, truth: &mut Vec<PoseSample>) {
        if let Some((at_ns, offset_m)) = self.jump {
            for sample in truth.iter_mut().filter(|s| s.time_ns >= at_ns) {
                sample.pose_in_world.translation.y += offset_m;
            }
        }
        if let Some((from_ns, to_ns)) = self.truth_gap_ns {
            truth.retain(|s| !(from_ns..to_ns).contains(&s.time_ns));
        }
    }
}

/// One simulated lap's true motion, rest to rest.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LapMotion {
    /// When the wheels set off, ns.
    pub start_ns: i64,
    /// When they came to rest after the last turn, ns.
    pub end_ns: i64,
    /// The true pose at rest before the lap, world frame.
    pub start_in_world: Pose2,
    /// The true pose at rest after it, world frame.
    pub end_in_world: Pose2,
}

/// A stretch of the timeline with one kind of motion.
#[derive(Debug, Clone)]
struct Piece {
    start_ns: i64,
    duration_ns: i64,
    start_pose: Pose2,
    start_wheel_rad: [f64; 2],
    motion: Motion,
}

#[derive(Debug, Clone)]
enum Motion {
    /// Nothing moves.
    Still,
    /// The wheels turn through `wheel_rad` (left, right), following `profile`;
    /// `travel` gives the true ground travel (left, right) at knots of progress.
    Wheels {
        wheel_rad: [f64; 2],
        profile: Trapezoid,
        travel: Vec<Knot>,
    },
    /// The robot is carried to `to`; the wheels stand still.
    Carry { to: Pose2 },
}

/// True travel of both wheels (m) at a progress `s` in [0, 1].
#[derive(Debug, Clone, Copy)]
struct Knot {
    s: f64,
    left_m: f64,
    right_m: f64,
}

/// A trapezoidal (or triangular) velocity profile, normalised to progress 0..1.
#[derive(Debug, Clone, Copy)]
struct Trapezoid {
    accel_s: f64,
    total_s: f64,
}

impl Trapezoid {
    fn new(distance: f64, max_speed: f64, accel: f64) -> Self {
        if distance * accel <= max_speed * max_speed {
            let accel_s = (distance / accel).sqrt();
            Self {
                accel_s,
                total_s: 2.0 * accel_s,
            }
        } else {
            let accel_s = max_speed / accel;
            Self {
                accel_s,
                total_s: distance / max_speed + accel_s,
            }
        }
    }

    /// Progress in [0, 1] at `t` seconds into the motion.
    fn progress(&self, t: f64) -> f64 {
        let (ta, tt) = (self.accel_s, self.total_s);
        if tt <= 0.0 {
            return 1.0;
        }
        let t = t.clamp(0.0, tt);
        // Area under the normalised speed curve: peak speed v with
        // v * (tt - ta) = 1.
        let v = 1.0 / (tt - ta);
        let s = if t < ta {
            0.5 * v / ta * t * t
        } else if t <= tt - ta {
            0.5 * v * ta + v * (t - ta)
        } else {
            let r = tt - t;
            1.0 - 0.5 * v / ta * r * r
        };
        s.clamp(0.0, 1.0)
    }
}

/// The pose reached from `start` after the wheels travel `left_m`, `right_m`
/// in proportion (an exact arc) on wheelbase `b_m`.
fn arc(start: &Pose2, left_m: f64, right_m: f64, b_m: f64) -> Pose2 {
    let distance = 0.5 * (left_m + right_m);
    let turn = (right_m - left_m) / b_m;
    let half = 0.5 * turn;
    let chord = if half.abs() < 1e-9 {
        distance * (1.0 - half * half / 6.0)
    } else {
        distance * half.sin() / half
    };
    let heading = heading_rad(start);
    pose2(
        start.translation.x + chord * (heading + half).cos(),
        start.translation.y + chord * (heading + half).sin(),
        heading + turn,
    )
}

impl Piece {
    fn end_ns(&self) -> i64 {
        self.start_ns + self.duration_ns
    }

    /// True pose and wheel angles at `t_ns` (within the piece).
    fn state_at(&self, t_ns: i64, b_true_m: f64) -> (Pose2, [f64; 2]) {
        let t_s = (t_ns - self.start_ns) as f64 * 1e-9;
        match &self.motion {
            Motion::Still => (self.start_pose, self.start_wheel_rad),
            Motion::Carry { to } => {
                let total_s = self.duration_ns as f64 * 1e-9;
                let f = (t_s / total_s).clamp(0.0, 1.0);
                let smooth = f * f * (3.0 - 2.0 * f);
                (
                    interpolate(&self.start_pose, to, smooth),
                    self.start_wheel_rad,
                )
            }
            Motion::Wheels {
                wheel_rad,
                profile,
                travel,
            } => {
                let s = profile.progress(t_s);
                let wheels = [
                    self.start_wheel_rad[0] + s * wheel_rad[0],
                    self.start_wheel_rad[1] + s * wheel_rad[1],
                ];
                (pose_along(&self.start_pose, travel, s, b_true_m), wheels)
            }
        }
    }
}

/// The pose at progress `s` along piecewise-proportional wheel travel.
fn pose_along(start: &Pose2, knots: &[Knot], s: f64, b_true_m: f64) -> Pose2 {
    let mut pose = *start;
    for pair in knots.windows(2) {
        let (a, b) = (pair[0], pair[1]);
        if s <= a.s {
            break;
        }
        let f = if s >= b.s {
            1.0
        } else {
            (s - a.s) / (b.s - a.s)
        };
        pose = arc(
            &pose,
            f * (b.left_m - a.left_m),
            f * (b.right_m - a.right_m),
            b_true_m,
        );
        if s < b.s {
            break;
        }
    }
    pose
}

/// Length of the segments of the random walk of the wheel noise, m.
const NOISE_SEGMENT_M: f64 = 0.02;

/// The value at `s` of the piecewise-linear function through `points`
/// (sorted by their first element), `value` picking the coordinate.
fn piecewise_linear<T: Copy>(points: &[(f64, T)], s: f64, value: impl Fn(T) -> f64) -> f64 {
    let after = points.partition_point(|&(p, _)| p < s);
    match (
        after.checked_sub(1).map(|i| points[i]),
        points.get(after).copied(),
    ) {
        (Some((s0, v0)), Some((s1, v1))) if s1 > s0 => {
            let f = (s - s0) / (s1 - s0);
            value(v0) + f * (value(v1) - value(v0))
        }
        (_, Some((_, v))) | (Some((_, v)), None) => value(v),
        (None, None) => 0.0,
    }
}

struct Builder<'a> {
    config: &'a SimConfig,
    truth: &'a Truth,
    rng: ChaCha8Rng,
    pieces: Vec<Piece>,
    now_ns: i64,
    pose: Pose2,
    wheel_rad: [f64; 2],
}

fn seconds_ns(seconds: f64) -> i64 {
    (seconds * 1e9).round() as i64
}

impl Builder<'_> {
    fn push(&mut self, duration_ns: i64, motion: Motion) {
        let piece = Piece {
            start_ns: self.now_ns,
            duration_ns,
            start_pose: self.pose,
            start_wheel_rad: self.wheel_rad,
            motion,
        };
        let (end_pose, end_wheels) = piece.state_at(piece.end_ns(), self.truth.wheelbase_m);
        self.now_ns = piece.end_ns();
        self.pose = end_pose;
        self.wheel_rad = end_wheels;
        self.pieces.push(piece);
    }

    fn rest(&mut self, seconds: f64) {
        if seconds > 0.0 {
            self.push(seconds_ns(seconds), Motion::Still);
        }
    }

    /// Rests until `phase` of an encoder period after a sample time.
    fn rest_until_phase(&mut self, phase: f64) {
        let period_ns = 1e9 / self.config.encoder_hz;
        let since_ns = (self.now_ns - self.config.start_time_ns) as f64;
        let periods = ((since_ns / period_ns) - phase).ceil() + phase;
        let target_ns = self.config.start_time_ns + (periods * period_ns).round() as i64;
        if target_ns > self.now_ns {
            self.push(target_ns - self.now_ns, Motion::Still);
        }
    }

    fn slip(&mut self, sigma: f64) -> f64 {
        if sigma > 0.0 {
            1.0 + Normal::new(0.0, sigma)
                .expect("sigma checked positive")
                .sample(&mut self.rng)
        } else {
            1.0
        }
    }

    /// Turns the wheels through `wheel_rad`; bumps under `bump_wheel` (0 left, 1 right).
    fn drive(
        &mut self,
        wheel_rad: [f64; 2],
        max_wheel_speed: f64,
        slip_sigma: f64,
        bump_wheel: Option<usize>,
    ) {
        let c = self.config;
        let radii = [
            0.5 * self.truth.left_wheel_diameter_m,
            0.5 * self.truth.right_wheel_diameter_m,
        ];
        let slips = [self.slip(slip_sigma), self.slip(slip_sigma)];
        let full = [
            wheel_rad[0] * radii[0] * slips[0],
            wheel_rad[1] * radii[1] * slips[1],
        ];
        // Ground progress the bumps cost the wheel under them, as a
        // piecewise-linear function of progress: ten bumps spread evenly
        // along the leg, each costing `bump_loss_m` over the bump's width.
        let mut loss = vec![(0.0, 0.0)];
        if bump_wheel.is_some() {
            let width_s = 0.02 / c.square_side_m;
            for i in 0..10 {
                let centre = (i as f64 + 0.5) / 10.0;
                loss.push((centre - 0.5 * width_s, i as f64 * c.bump_loss_m));
                loss.push((centre + 0.5 * width_s, (i + 1) as f64 * c.bump_loss_m));
            }
        }
        let total_loss = loss.last().map_or(0.0, |&(_, l)| l);
        loss.push((1.0, total_loss));
        // Random wheel noise: a random walk of each wheel's travel about
        // the commanded one, variance k |ds|, on a grid of short segments.
        let noise = [c.wheel_noise_left_m, c.wheel_noise_right_m];
        let segments = if noise.iter().any(|&k| k > 0.0) {
            let longest = full[0].abs().max(full[1].abs());
            ((longest / NOISE_SEGMENT_M).ceil() as usize).max(1)
        } else {
            1
        };
        let mut walk = vec![(0.0, [0.0, 0.0])];
        for j in 1..=segments {
            let mut last = walk[j - 1].1;
            for wheel in 0..2 {
                let variance = noise[wheel] * full[wheel].abs() / segments as f64;
                if variance > 0.0 {
                    last[wheel] += self.slip(variance.sqrt()) - 1.0;
                }
            }
            walk.push((j as f64 / segments as f64, last));
        }
        let mut knots_s: Vec<f64> = loss
            .iter()
            .map(|&(s, _)| s)
            .chain(walk.iter().map(|&(s, _)| s))
            .collect();
        knots_s.sort_by(f64::total_cmp);
        knots_s.dedup();
        let travel = knots_s
            .into_iter()
            .map(|s| {
                let lost = piecewise_linear(&loss, s, |l| l);
                let mut wheels = [s * full[0], s * full[1]];
                for (wheel, value) in wheels.iter_mut().enumerate() {
                    *value += piecewise_linear(&walk, s, |w| w[wheel]);
                    if bump_wheel == Some(wheel) {
                        *value -= lost;
                    }
                }
                Knot {
                    s,
                    left_m: wheels[0],
                    right_m: wheels[1],
                }
            })
            .collect();
        let nominal_radius = 0.5 * c.wheel_diameter_m;
        let distance = wheel_rad[0].abs().max(wheel_rad[1].abs()) * nominal_radius;
        let profile = Trapezoid::new(distance, max_wheel_speed, c.accel_mps2);
        self.push(
            seconds_ns(profile.total_s),
            Motion::Wheels {
                wheel_rad,
                profile,
                travel,
            },
        );
    }

    /// A uniform random number in `[low, high)`.
    fn uniform(&mut self, low: f64, high: f64) -> f64 {
        low + (high - low)
            * Distribution::<f64>::sample(&rand_distr::StandardUniform, &mut self.rng)
    }

    /// `drive_s` of ordinary driving: random straights (one in ten in
    /// reverse), arcs of either hand, turns on the spot and stops, until
    /// the time is up; the carry, the jump and the gap of the ground truth
    /// at their places in it.
    fn ordinary_drive(&mut self) -> DriveEvents {
        let c = self.config;
        let mut events = DriveEvents::default();
        if c.drive_s <= 0.0 {
            return events;
        }
        let r = 0.5 * c.wheel_diameter_m;
        let half_b = 0.5 * c.wheelbase_m;
        let start_ns = self.now_ns;
        let end_ns = start_ns + seconds_ns(c.drive_s);
        let at = |share: f64| start_ns + seconds_ns(share * c.drive_s);
        let (carry_at, jump_at, gap_at) = (at(0.5), at(0.5), at(1.0 / 3.0));
        while self.now_ns < end_ns {
            if c.drive_carry && events.carried_ns.is_none() && self.now_ns >= carry_at {
                self.rest(0.5);
                let from = self.now_ns;
                let to = self.pose * pose2(0.0, 1.0, 0.0);
                self.push(seconds_ns(c.carry_s), Motion::Carry { to });
                events.carried_ns = Some((from, self.now_ns));
                self.rest(0.5);
            }
            let kind = self.uniform(0.0, 1.0);
            let sign = if self.uniform(0.0, 1.0) < 0.5 {
                -1.0
            } else {
                1.0
            };
            if kind < 0.3 {
                let length = self.uniform(0.5, 3.0);
                let length = if kind < 0.03 { -length } else { length };
                self.drive([length / r; 2], c.speed_mps, c.slip_per_leg, None);
            } else if kind < 0.65 {
                let radius = self.uniform(0.5, 3.0);
                let angle = self.uniform(30.0, 180.0).to_radians();
                let wheels = [
                    (radius - sign * half_b) * angle / r,
                    (radius + sign * half_b) * angle / r,
                ];
                self.drive(wheels, c.speed_mps, c.slip_per_leg, None);
            } else if kind < 0.9 {
                let angle = sign * self.uniform(20.0, 180.0).to_radians();
                let wheel = angle * half_b / r;
                let speed = c.turn_rate_dps.to_radians() * half_b;
                self.drive([-wheel, wheel], speed, c.slip_per_turn, None);
            } else {
                let pause = self.uniform(0.5, 2.0);
                self.rest(pause);
            }
        }
        events.span_ns = Some((start_ns, self.now_ns));
        if c.drive_jump_m > 0.0 {
            events.jump = Some((jump_at, c.drive_jump_m));
        }
        if c.drive_truth_gap_s > 0.0 {
            events.truth_gap_ns = Some((gap_at, gap_at + seconds_ns(c.drive_truth_gap_s)));
        }
        events
    }

    fn lap(&mut self, lap: LapSpec) {
        let c = self.config;
        let r = 0.5 * c.wheel_diameter_m;
        let leg_rad = c.square_side_m / r;
        // On the spot, each wheel travels (pi/2) * b/2 for a quarter turn.
        let turn_rad = 0.5 * PI * 0.5 * c.wheelbase_m / r;
        let turn = lap.direction.sign() * turn_rad;
        let turn_wheel_speed = c.turn_rate_dps.to_radians() * 0.5 * c.wheelbase_m;
        // The inside wheel: right for cw, left for ccw.
        let inside = match lap.direction {
            Direction::Cw => 1,
            Direction::Ccw => 0,
        };
        for corner in 0..4 {
            let bumps = (lap.bumps && corner == 0).then_some(inside);
            self.drive([leg_rad, leg_rad], c.speed_mps, c.slip_per_leg, bumps);
            self.rest(c.corner_pause_s);
            self.drive([-turn, turn], turn_wheel_speed, c.slip_per_turn, None);
            if corner < 3 {
                self.rest(c.corner_pause_s);
            }
        }
    }
}

/// Runs the simulation.
pub fn simulate(config: &SimConfig) -> Result<Simulation, SimError> {
    let laps = parameters::check(config)?;
    let mean_diameter_m = config.e_s * config.wheel_diameter_m;
    let truth = Truth {
        e_d: config.e_d,
        e_b: config.e_b,
        e_s: config.e_s,
        left_wheel_diameter_m: 2.0 / (config.e_d + 1.0) * mean_diameter_m,
        right_wheel_diameter_m: 2.0 / (1.0 / config.e_d + 1.0) * mean_diameter_m,
        wheelbase_m: config.e_b * config.wheelbase_m,
        laps: laps.clone(),
        seed: config.seed,
    };
    let [x, y, heading] = config.start_pose;
    let start_pose = pose2(x, y, heading);
    let mut builder = Builder {
        config,
        truth: &truth,
        rng: ChaCha8Rng::seed_from_u64(config.seed),
        pieces: Vec::new(),
        now_ns: config.start_time_ns,
        pose: start_pose,
        wheel_rad: [0.0, 0.0],
    };
    builder.rest(config.lap_pause_s.max(1.0));
    let mut lap_motion = Vec::with_capacity(laps.len());
    for (i, &lap) in laps.iter().enumerate() {
        if let Some(phase) = config.motion_phase {
            builder.rest_until_phase(phase);
        }
        let (start_ns, start_in_world) = (builder.now_ns, builder.pose);
        builder.lap(lap);
        lap_motion.push(LapMotion {
            start_ns,
            end_ns: builder.now_ns,
            start_in_world,
            end_in_world: builder.pose,
        });
        builder.rest(config.lap_pause_s);
        if config.carry_back && i + 1 < laps.len() {
            builder.push(seconds_ns(config.carry_s), Motion::Carry { to: start_pose });
            builder.rest(config.lap_pause_s);
        }
    }
    let events = builder.ordinary_drive();
    builder.rest(1.0);
    let end_ns = builder.now_ns;
    let Builder {
        pieces, mut rng, ..
    } = builder;

    let (encoders, mut ground_truth) = sample(config, &pieces, end_ns, truth.wheelbase_m, &mut rng);
    events.apply(&mut ground_truth);

    Ok(Simulation {
        robot: RobotParams {
            wheelbase_m: config.wheelbase_m,
            wheel_diameter_m: config.wheel_diameter_m,
            ticks_per_rev: config.ticks_per_rev,
            square_side_m: Some(config.square_side_m),
            counter_bits: config.counter_bits,
            ros2: Default::default(),
            sources: Default::default(),
        },
        truth,
        encoders,
        ground_truth,
        lap_motion,
        drive: events,
        config: config.clone(),
    })
}

/// The encoder and ground-truth samples of the motion `pieces` up to
/// `end_ns`, at the configured rates (counts floored and wrapped as the
/// counters would; ground-truth noise drawn from `rng`).
fn sample(
    config: &SimConfig,
    pieces: &[Piece],
    end_ns: i64,
    b_true: f64,
    rng: &mut ChaCha8Rng,
) -> (Vec<EncoderSample>, Vec<PoseSample>) {
    let ticks_per_rad = config.ticks_per_rev / (2.0 * PI);
    let wrap = |ticks: i64| match config.counter_bits {
        Some(bits) => ticks.rem_euclid(1_i64 << bits),
        None => ticks,
    };
    let mut cursor = 0;
    let mut state_at = |t_ns: i64| {
        while cursor + 1 < pieces.len() && pieces[cursor].end_ns() <= t_ns {
            cursor += 1;
        }
        pieces[cursor].state_at(t_ns, b_true)
    };

    let [ox, oy, oyaw] = config.truth_offset;
    let offset = pose2(ox, oy, oyaw);
    let encoder_times = sample_times(config.start_time_ns, end_ns, config.encoder_hz);
    let gt_times = sample_times(config.start_time_ns, end_ns, config.ground_truth_hz);
    let mut encoders = Vec::with_capacity(encoder_times.len());
    let mut ground_truth = Vec::with_capacity(gt_times.len());
    let noise = |sigma: f64, rng: &mut ChaCha8Rng| {
        if sigma > 0.0 {
            Normal::new(0.0, sigma).expect("sigma checked").sample(rng)
        } else {
            0.0
        }
    };
    // The ground truth stamped t shows the robot at t + offset.
    let clock_ns = (config.truth_clock_offset_s * 1e9).round() as i64;
    // Merge both clocks so the piece cursor only moves forward.
    let (mut i, mut j) = (0, 0);
    while i < encoder_times.len() || j < gt_times.len() {
        let take_encoder = j >= gt_times.len()
            || (i < encoder_times.len() && encoder_times[i] <= gt_times[j] + clock_ns);
        if take_encoder {
            let t_ns = encoder_times[i];
            let (_, wheels) = state_at(t_ns);
            encoders.push(EncoderSample {
                time_ns: t_ns,
                left_ticks: wrap(config.initial_ticks + (wheels[0] * ticks_per_rad).floor() as i64),
                right_ticks: wrap(
                    config.initial_ticks + (wheels[1] * ticks_per_rad).floor() as i64,
                ),
            });
            i += 1;
        } else {
            let t_ns = gt_times[j];
            let (pose, _) = state_at(t_ns + clock_ns);
            let pose = pose * offset;
            let noisy = pose2(
                pose.translation.x + noise(config.ground_truth_noise_m, rng),
                pose.translation.y + noise(config.ground_truth_noise_m, rng),
                heading_rad(&pose) + noise(config.ground_truth_noise_rad, rng),
            );
            ground_truth.push(PoseSample::at(t_ns, noisy));
            j += 1;
        }
    }
    (encoders, ground_truth)
}

/// Sample times `start + k / hz` (rounded to ns) up to `end`.
fn sample_times(start_ns: i64, end_ns: i64, hz: f64) -> Vec<i64> {
    let period_ns = 1e9 / hz;
    (0..)
        .map(|k| start_ns + (k as f64 * period_ns).round() as i64)
        .take_while(|&t| t <= end_ns)
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::wrap_angle_rad;
    use approx::assert_abs_diff_eq;

    fn noise_free(laps: &str) -> SimConfig {
        SimConfig {
            laps: laps.to_string(),
            ..SimConfig::default()
        }
    }

    /// The true pose at the end of each lap: the last ground-truth sample
    /// before the next motion.
    fn final_pose(sim: &Simulation) -> Pose2 {
        sim.ground_truth.last().unwrap().pose_in_world
    }

    #[test]
    fn parses_lap_programs() {
        let laps = parse_laps("2cw, ccw+bumps").unwrap();
        assert_eq!(laps.len(), 3);
        assert_eq!(
            laps[0],
            LapSpec {
                direction: Direction::Cw,
                bumps: false
            }
        );
        assert_eq!(
            laps[2],
            LapSpec {
                direction: Direction::Ccw,
                bumps: true
            }
        );
        assert!(parse_laps("5cv").is_err());
        assert!(parse_laps("").is_err());
    }

    #[test]
    fn trapezoid_progress_runs_from_zero_to_one_monotonically() {
        for profile in [
            Trapezoid::new(4.0, 0.5, 0.5),
            Trapezoid::new(0.01, 0.5, 0.5),
        ] {
            let mut last = 0.0;
            for k in 0..=1000 {
                let s = profile.progress(profile.total_s * k as f64 / 1000.0);
                assert!(s >= last - 1e-15);
                last = s;
            }
            assert_abs_diff_eq!(last, 1.0, epsilon = 1e-12);
            assert_abs_diff_eq!(
                profile.progress(0.5 * profile.total_s),
                0.5,
                epsilon = 1e-12
            );
        }
    }

    #[test]
    fn without_errors_the_true_return_pose_is_the_start_pose() {
        for laps in ["cw", "ccw"] {
            let sim = simulate(&noise_free(laps)).unwrap();
            let end = final_pose(&sim);
            assert_abs_diff_eq!(end.translation.x, 0.0, epsilon = 1e-9);
            assert_abs_diff_eq!(end.translation.y, 0.0, epsilon = 1e-9);
            assert_abs_diff_eq!(wrap_angle_rad(heading_rad(&end)), 0.0, epsilon = 1e-12);
        }
    }

    #[test]
    fn with_e_b_alone_every_corner_turns_90_over_e_b_degrees() {
        let config = SimConfig {
            e_b: 1.01,
            corner_pause_s: 1.0,
            ..noise_free("ccw")
        };
        let sim = simulate(&config).unwrap();
        // Headings while paused after each turn: k * 90 / E_b degrees.
        let expected: Vec<f64> = (1..=4).map(|k| k as f64 * 90.0 / 1.01).collect();
        let mut plateaus = Vec::new();
        let mut previous = f64::NAN;
        let mut unwrapped = 0.0;
        for sample in &sim.ground_truth {
            let h = heading_rad(&sample.pose_in_world);
            if previous.is_finite() {
                unwrapped += wrap_angle_rad(h - previous);
            }
            previous = h;
            let deg = unwrapped.to_degrees();
            if let Some(&target) = expected.get(plateaus.len())
                && (deg - target).abs() < 1e-9
            {
                plateaus.push(deg);
            }
        }
        assert_eq!(plateaus.len(), 4, "headings reached: {plateaus:?}");
    }

    #[test]
    fn the_nominal_odometry_closes_the_square() {
        let config = SimConfig {
            e_d: 1.001,
            e_b: 1.01,
            ..noise_free("cw")
        };
        let sim = simulate(&config).unwrap();
        let (pose, heading) = crate::odometry::integrate(
            crate::odometry::OdometryParams::nominal(&sim.robot),
            &sim.encoders,
        );
        // Only tick quantisation separates it from the start.
        let tick_m = PI * 0.15 / 8192.0;
        assert!(pose.translation.vector.norm() < 5.0 * tick_m, "{pose}");
        assert_abs_diff_eq!(heading, -2.0 * PI, epsilon = 4.0 * tick_m / 0.34);
    }

    #[test]
    fn the_same_seed_gives_the_same_samples() {
        let config = SimConfig {
            ground_truth_noise_m: 0.001,
            slip_per_leg: 0.001,
            ..noise_free("cw,ccw")
        };
        let a = simulate(&config).unwrap();
        let b = simulate(&config).unwrap();
        assert_eq!(a.encoders, b.encoders);
        assert_eq!(a.ground_truth, b.ground_truth);
        let c = simulate(&SimConfig { seed: 2, ..config }).unwrap();
        assert_ne!(a.ground_truth, c.ground_truth);
    }

    #[test]
    fn counters_wrap_when_asked() {
        let config = SimConfig {
            counter_bits: Some(16),
            initial_ticks: 65_000,
            ..noise_free("cw")
        };
        let sim = simulate(&config).unwrap();
        assert!(
            sim.encoders
                .iter()
                .all(|s| (0..65_536).contains(&s.left_ticks))
        );
        assert!(
            sim.encoders
                .windows(2)
                .any(|w| w[1].left_ticks < w[0].left_ticks)
        );
    }

    #[test]
    fn carrying_moves_the_truth_while_the_encoders_stand_still() {
        let config = SimConfig {
            e_b: 1.05,
            carry_back: true,
            ..noise_free("cw,cw")
        };
        let sim = simulate(&config).unwrap();
        let end = final_pose(&sim);
        // Back at the start after each lap, up to the last lap's own error.
        let one_lap = simulate(
            &SimConfig {
                carry_back: false,
                ..noise_free("cw")
            }
            .clone_with_e_b(1.05),
        )
        .unwrap();
        let one = final_pose(&one_lap);
        assert_abs_diff_eq!(end.translation.x, one.translation.x, epsilon = 1e-9);
        assert_abs_diff_eq!(end.translation.y, one.translation.y, epsilon = 1e-9);
    }

    impl SimConfig {
        fn clone_with_e_b(mut self, e_b: f64) -> Self {
            self.e_b = e_b;
            self
        }
    }
}
