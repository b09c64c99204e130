//! Stage `odometry`: dead reckoning of a differential-drive robot over
//! encoder samples (Borenstein & Feng's model, midpoint integration).
//!
//! In: [`EncoderSample`]s and [`OdometryParams`]. Out: poses in the frame the
//! integration started in, the cumulative (unwrapped) heading, and the pose
//! covariance under the per-wheel noise model of Siegwart & Nourbakhsh
//! (sec. 5.2.4). Pure functions and small state machines; no I/O.

use nalgebra::{Matrix3, Matrix3x2, Vector2};

use crate::{
    config::RobotParams,
    math::{Covariance3, Pose2, pose2, small_sin_cos},
    samples::EncoderSample,
};

/// The parameters of the odometry model.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct OdometryParams {
    /// Wheelbase b used in `dtheta = (dU_R - dU_L) / b`, m.
    pub wheelbase_m: f64,
    /// Distance the left wheel travels per encoder count, `c_L * c_m`, m.
    pub left_m_per_tick: f64,
    /// Distance the right wheel travels per encoder count, `c_R * c_m`, m.
    pub right_m_per_tick: f64,
    /// Width of the hardware counters in bits, when they wrap.
    pub counter_bits: Option<u32>,
}

impl OdometryParams {
    /// The robot's nominal odometry: `c_L = c_R = 1`, nominal wheelbase.
    pub fn nominal(robot: &RobotParams) -> Self {
        Self::corrected(robot, 1.0, 1.0, robot.wheelbase_m)
    }

    /// The odometry with correction factors `c_L`, `c_R` on the nominal
    /// conversion factor `c_m = pi D_n / ticks_per_rev`, and a wheelbase.
    pub fn corrected(robot: &RobotParams, c_l: f64, c_r: f64, wheelbase_m: f64) -> Self {
        let c_m = std::f64::consts::PI * robot.wheel_diameter_m / robot.ticks_per_rev;
        Self {
            wheelbase_m,
            left_m_per_tick: c_l * c_m,
            right_m_per_tick: c_r * c_m,
            counter_bits: robot.counter_bits,
        }
    }

    /// The wheel travels (left, right) in metres between two samples.
    pub fn wheel_travel_m(&self, from: &EncoderSample, to: &EncoderSample) -> (f64, f64) {
        let n_l = tick_delta(from.left_ticks, to.left_ticks, self.counter_bits);
        let n_r = tick_delta(from.right_ticks, to.right_ticks, self.counter_bits);
        (
            n_l as f64 * self.left_m_per_tick,
            n_r as f64 * self.right_m_per_tick,
        )
    }
}

/// The change of a cumulative count, modulo `2^bits` when the counter wraps:
/// the delta of smallest magnitude that explains the two readings.
pub fn tick_delta(from: i64, to: i64, counter_bits: Option<u32>) -> i64 {
    let delta = to.wrapping_sub(from);
    match counter_bits {
        Some(bits) if bits < 64 => {
            let modulus = 1_i128 << bits;
            let half = modulus / 2;
            ((i128::from(delta) + half).rem_euclid(modulus) - half) as i64
        }
        _ => delta,
    }
}

/// One integration step: how far the robot's centre moved and turned.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Step {
    /// Left wheel travel, m.
    pub left_m: f64,
    /// Right wheel travel, m.
    pub right_m: f64,
    /// Travel of the centre, `(dU_R + dU_L) / 2`, m.
    pub distance_m: f64,
    /// Change of heading, `(dU_R - dU_L) / b`, rad.
    pub turn_rad: f64,
}

/// Dead reckoning, one encoder sample at a time.
#[derive(Debug, Clone)]
pub struct DeadReckoner {
    params: OdometryParams,
    x_m: f64,
    y_m: f64,
    heading_rad: f64,
    /// The sine and cosine of `heading_rad`, rotated along with it step by
    /// step and taken afresh every [`RESYNC_STEPS`] steps.
    sin_cos: (f64, f64),
    /// Steps since they were last taken afresh.
    steps: u32,
    last: Option<EncoderSample>,
    exact_arcs: bool,
}

/// Steps after which the dead reckoning recomputes the sine and cosine of its
/// heading, so the rounding of the step rotations cannot build up (a few
/// hundred ulp at most in between).
const RESYNC_STEPS: u32 = 256;

/// `(sin, cos)` of `a + b` from those of `a` and `b`.
fn rotate((sin_a, cos_a): (f64, f64), (sin_b, cos_b): (f64, f64)) -> (f64, f64) {
    (sin_a * cos_b + cos_a * sin_b, cos_a * cos_b - sin_a * sin_b)
}

impl DeadReckoner {
    /// Starts at `start` (in whatever frame the caller wants poses in).
    pub fn new(params: OdometryParams, start: Pose2) -> Self {
        Self {
            params,
            x_m: start.translation.x,
            y_m: start.translation.y,
            heading_rad: start.rotation.angle(),
            sin_cos: (start.rotation.im, start.rotation.re),
            steps: 0,
            last: None,
            exact_arcs: false,
        }
    }

    /// Like [`DeadReckoner::new`], but each step moves along the exact
    /// circular arc its wheel travels describe (chord `ds sinc(dtheta/2)`
    /// instead of the midpoint rule's `ds`). Steps whose wheels travel in the
    /// same ratio then compose exactly: one step over many samples of an arc
    /// gives what the samples give.
    pub fn with_exact_arcs(params: OdometryParams, start: Pose2) -> Self {
        Self {
            exact_arcs: true,
            ..Self::new(params, start)
        }
    }

    /// Integrates up to `sample`; the first sample only sets the reference.
    pub fn update(&mut self, sample: &EncoderSample) -> Step {
        let Some(last) = self.last.replace(*sample) else {
            return Step::default();
        };
        let (left_m, right_m) = self.params.wheel_travel_m(&last, sample);
        let step = Step {
            left_m,
            right_m,
            distance_m: 0.5 * (right_m + left_m),
            turn_rad: (right_m - left_m) / self.params.wheelbase_m,
        };
        let half = 0.5 * step.turn_rad;
        let half_sin_cos = small_sin_cos(half);
        let (sin, cos) = rotate(self.sin_cos, half_sin_cos);
        let chord_m = if !self.exact_arcs {
            step.distance_m
        } else if half.abs() < 1e-4 {
            step.distance_m * (1.0 - half * half / 6.0)
        } else {
            step.distance_m * half_sin_cos.0 / half
        };
        self.x_m += chord_m * cos;
        self.y_m += chord_m * sin;
        self.heading_rad += step.turn_rad;
        self.steps = (self.steps + 1) % RESYNC_STEPS;
        self.sin_cos = if self.steps == 0 {
            self.heading_rad.sin_cos()
        } else {
            rotate((sin, cos), half_sin_cos)
        };
        step
    }

    /// The current pose.
    pub fn pose(&self) -> Pose2 {
        pose2(self.x_m, self.y_m, self.heading_rad)
    }

    /// The current position, cheaper than [`DeadReckoner::pose`].
    pub fn position_m(&self) -> Vector2<f64> {
        Vector2::new(self.x_m, self.y_m)
    }

    /// The heading accumulated since the start, not wrapped (a full ccw
    /// circle adds 2 pi).
    pub fn heading_rad(&self) -> f64 {
        self.heading_rad
    }

    /// The last sample integrated.
    pub fn last_sample(&self) -> Option<&EncoderSample> {
        self.last.as_ref()
    }
}

/// The per-wheel noise of the odometry: each wheel's travel has a variance
/// that grows by `k |ds|` over a travel `ds`
/// (`Sigma_D = diag(k_r |ds_r|, k_l |ds_l|)`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct WheelNoise {
    /// `k_r`, variance of the right wheel's travel per metre travelled, m.
    pub k_right_m: f64,
    /// `k_l`, variance of the left wheel's travel per metre travelled, m.
    pub k_left_m: f64,
}

/// The pose covariance of a dead reckoning that started with none, split by
/// its source: `Sigma = k_r * right + k_l * left`. The propagation is linear
/// in `Sigma` and `Sigma_D`, so one pass gives the covariance for every
/// `(k_r, k_l)`, which is what fitting them needs.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct NoiseBasis {
    /// Covariance of (x, y, theta) for `k_r = 1`, `k_l = 0`.
    pub right: Covariance3,
    /// Covariance of (x, y, theta) for `k_r = 0`, `k_l = 1`.
    pub left: Covariance3,
}

impl NoiseBasis {
    /// The covariance for the wheel noise `noise`.
    pub fn covariance(&self, noise: WheelNoise) -> Covariance3 {
        self.right * noise.k_right_m + self.left * noise.k_left_m
    }

    /// Propagates the covariance over `step`, taken from heading
    /// `heading_rad` (before the step) on wheelbase `wheelbase_m`:
    /// `Sigma' = F_p Sigma F_p^T + F_rl Sigma_D F_rl^T`.
    pub fn propagate(&mut self, heading_rad: f64, step: &Step, wheelbase_m: f64) {
        let ds = step.distance_m;
        let (sin, cos) = (heading_rad + 0.5 * step.turn_rad).sin_cos();
        let f_p = Matrix3::new(1.0, 0.0, -ds * sin, 0.0, 1.0, ds * cos, 0.0, 0.0, 1.0);
        let (half_b, inv_b) = (0.5 / wheelbase_m, 1.0 / wheelbase_m);
        // Columns: d(x, y, theta) / d(ds_r), d(x, y, theta) / d(ds_l).
        let f_rl = Matrix3x2::new(
            0.5 * cos - ds * sin * half_b,
            0.5 * cos + ds * sin * half_b,
            0.5 * sin + ds * cos * half_b,
            0.5 * sin - ds * cos * half_b,
            inv_b,
            -inv_b,
        );
        let wheel = |column: usize, travel_m: f64| {
            let f = f_rl.column(column);
            f * f.transpose() * travel_m.abs()
        };
        let f_p_t = f_p.transpose();
        self.right = f_p * self.right * f_p_t + wheel(0, step.right_m);
        self.left = f_p * self.left * f_p_t + wheel(1, step.left_m);
    }
}

/// Dead reckoning with its covariance, one encoder sample at a time.
///
/// The covariance may be propagated over chunks of wheel travel rather than
/// per sample ([`UncertainReckoner::chunked`]): the noise a chunk adds is
/// linear in its travel, so chunks short next to the lap change the result
/// by a fraction of a percent (see the tests) at a fraction of the cost.
#[derive(Debug, Clone)]
pub struct UncertainReckoner {
    reckoner: DeadReckoner,
    basis: NoiseBasis,
    chunk_m: f64,
    pending: Step,
    pending_heading_rad: f64,
}

impl UncertainReckoner {
    /// Starts at `start`, with no uncertainty; one covariance step per sample.
    pub fn new(params: OdometryParams, start: Pose2) -> Self {
        Self::chunked(params, start, 0.0)
    }

    /// Like [`UncertainReckoner::new`], one covariance step per `chunk_m`
    /// of travel of either wheel.
    pub fn chunked(params: OdometryParams, start: Pose2, chunk_m: f64) -> Self {
        Self {
            reckoner: DeadReckoner::new(params, start),
            basis: NoiseBasis::default(),
            chunk_m,
            pending: Step::default(),
            pending_heading_rad: start.rotation.angle(),
        }
    }

    /// Integrates up to `sample`, propagating the covariance.
    pub fn update(&mut self, sample: &EncoderSample) -> Step {
        if self.pending == Step::default() {
            self.pending_heading_rad = self.reckoner.heading_rad();
        }
        let step = self.reckoner.update(sample);
        self.pending.left_m += step.left_m;
        self.pending.right_m += step.right_m;
        if self.pending.left_m.abs().max(self.pending.right_m.abs()) >= self.chunk_m {
            self.flush();
        }
        step
    }

    fn flush(&mut self) {
        if self.pending == Step::default() {
            return;
        }
        let b = self.reckoner.params.wheelbase_m;
        let mut chunk = std::mem::take(&mut self.pending);
        chunk.distance_m = 0.5 * (chunk.left_m + chunk.right_m);
        chunk.turn_rad = (chunk.right_m - chunk.left_m) / b;
        self.basis.propagate(self.pending_heading_rad, &chunk, b);
    }

    /// The dead reckoning.
    pub fn reckoner(&self) -> &DeadReckoner {
        &self.reckoner
    }

    /// The covariance so far, as [`UncertainReckoner::basis`] gives it,
    /// leaving the steps of the covariance as they were (the travel not yet
    /// stepped is stepped in a copy).
    pub fn basis_so_far(&self) -> NoiseBasis {
        self.clone().basis()
    }

    /// The covariance so far, in the frame the integration started in.
    pub fn basis(&mut self) -> NoiseBasis {
        self.flush();
        self.basis
    }
}

/// The position block (x, y) of a pose covariance.
pub fn position_block(covariance: &Covariance3) -> nalgebra::Matrix2<f64> {
    covariance.fixed_view::<2, 2>(0, 0).into_owned()
}

/// Dead reckoning over `samples` from the identity pose: the pose of the last
/// sample in the frame of the first, and the cumulative heading change.
pub fn integrate(params: OdometryParams, samples: &[EncoderSample]) -> (Pose2, f64) {
    let mut reckoner = DeadReckoner::new(params, Pose2::identity());
    for sample in samples {
        reckoner.update(sample);
    }
    (reckoner.pose(), reckoner.heading_rad())
}

/// [`integrate`] with the covariance of the last pose, in the frame of the
/// first sample, propagated per `chunk_m` of wheel travel (0: per sample).
pub fn integrate_uncertain(
    params: OdometryParams,
    samples: &[EncoderSample],
    chunk_m: f64,
) -> (Pose2, f64, NoiseBasis) {
    let mut reckoner = UncertainReckoner::chunked(params, Pose2::identity(), chunk_m);
    for sample in samples {
        reckoner.update(sample);
    }
    let basis = reckoner.basis();
    let dead = reckoner.reckoner();
    (dead.pose(), dead.heading_rad(), basis)
}

#[cfg(test)]
mod tests {
    use super::*;
    use approx::assert_abs_diff_eq;
    use std::f64::consts::PI;

    fn robot() -> RobotParams {
        RobotParams {
            wheelbase_m: 0.5,
            wheel_diameter_m: 1.0 / PI, // c_m = 1 / ticks_per_rev
            ticks_per_rev: 1000.0,
            square_side_m: Some(4.0),
            counter_bits: None,
            ros2: Default::default(),
            sources: Default::default(),
        }
    }

    fn sample(i: i64, left: i64, right: i64) -> EncoderSample {
        EncoderSample {
            time_ns: i * 10_000_000,
            left_ticks: left,
            right_ticks: right,
        }
    }

    #[test]
    fn equal_ticks_drive_straight_along_the_heading() {
        let samples: Vec<_> = (0..=10).map(|i| sample(i, 100 * i, 100 * i)).collect();
        let (pose, heading) = integrate(OdometryParams::nominal(&robot()), &samples);
        assert_abs_diff_eq!(pose.translation.x, 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.y, 0.0, epsilon = 1e-12);
        assert_abs_diff_eq!(heading, 0.0, epsilon = 1e-12);
    }

    #[test]
    fn opposite_ticks_turn_on_the_spot() {
        // A quarter turn: each wheel travels (pi/2) * b/2.
        let ticks = (PI / 2.0 * 0.25 * 1000.0) as i64;
        let samples = [sample(0, 0, 0), sample(1, -ticks, ticks)];
        let (pose, heading) = integrate(OdometryParams::nominal(&robot()), &samples);
        assert_abs_diff_eq!(heading, ticks as f64 / 1000.0 * 2.0 / 0.5, epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.vector.norm(), 0.0, epsilon = 1e-12);
    }

    #[test]
    fn rotated_heading_agrees_with_the_trigonometric_functions() {
        // Many steps of varying curvature, both ways: the sine and cosine
        // carried from step to step against a plain midpoint rule.
        let params = OdometryParams::nominal(&robot());
        let samples: Vec<_> = (0..20_000_i64)
            .scan((0, 0), |(left, right), i| {
                *left += 3 + (i / 700) % 5;
                *right += 3 + (i / 1100) % 7 - if (i / 3000) % 2 == 0 { 0 } else { 6 };
                Some(sample(i, *left, *right))
            })
            .collect();
        let mut reckoner = DeadReckoner::new(params, pose2(1.0, -2.0, 2.5));
        let (mut x, mut y, mut heading) = (1.0, -2.0, 2.5_f64);
        reckoner.update(&samples[0]);
        for pair in samples.windows(2) {
            let step = reckoner.update(&pair[1]);
            let (sin, cos) = (heading + 0.5 * step.turn_rad).sin_cos();
            x += step.distance_m * cos;
            y += step.distance_m * sin;
            heading += step.turn_rad;
        }
        let pose = reckoner.pose();
        assert_abs_diff_eq!(pose.translation.x, x, epsilon = 1e-11);
        assert_abs_diff_eq!(pose.translation.y, y, epsilon = 1e-11);
        assert_abs_diff_eq!(reckoner.heading_rad(), heading, epsilon = 1e-12);
        assert!(x.abs() + y.abs() > 1.0, "the test path goes somewhere");
    }

    #[test]
    fn midpoint_integration_of_an_arc_matches_the_chord() {
        // One step along an arc: the midpoint rule is exact for the chord direction.
        let samples = [sample(0, 0, 0), sample(1, 900, 1100)];
        let (pose, heading) = integrate(OdometryParams::nominal(&robot()), &samples);
        let (d, th) = (1.0, 0.2 / 0.5);
        assert_abs_diff_eq!(heading, th, epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.x, d * (th / 2.0).cos(), epsilon = 1e-12);
        assert_abs_diff_eq!(pose.translation.y, d * (th / 2.0).sin(), epsilon = 1e-12);
    }

    #[test]
    fn counters_that_wrap_give_the_short_delta() {
        assert_eq!(tick_delta(65_530, 4, Some(16)), 10);
        assert_eq!(tick_delta(4, 65_530, Some(16)), -10);
        assert_eq!(tick_delta(-32_768, 32_767, Some(16)), -1);
        assert_eq!(tick_delta(i64::MAX, i64::MIN, None), 1);
        assert_eq!(tick_delta(100, 90, None), -10);
        let wrapped = [sample(0, 65_000, 65_000), sample(1, 536, 536)];
        let (pose, _) = integrate(
            OdometryParams::nominal(&RobotParams {
                counter_bits: Some(16),
                ..robot()
            }),
            &wrapped,
        );
        assert_abs_diff_eq!(pose.translation.x, 1.072, epsilon = 1e-12);
    }

    #[test]
    fn straight_line_covariance_matches_the_closed_form() {
        // theta performs a random walk of 2k/b^2 per metre; y = integral of
        // theta ds gives var(y) = (2k/b^2) D^3 / 3; var(x) = k D / 2.
        let (k, b, steps) = (1e-4, 0.5, 4000_i64);
        let robot = robot();
        let samples: Vec<_> = (0..=steps).map(|i| sample(i, i, i)).collect();
        let (_, _, basis) = integrate_uncertain(OdometryParams::nominal(&robot), &samples, 0.0);
        let cov = basis.covariance(WheelNoise {
            k_right_m: k,
            k_left_m: k,
        });
        let d = steps as f64 / 1000.0;
        assert_abs_diff_eq!(cov[(0, 0)], k * d / 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(cov[(2, 2)], 2.0 * k * d / (b * b), epsilon = 1e-12);
        let var_y = 2.0 * k / (b * b) * d.powi(3) / 3.0;
        assert!((cov[(1, 1)] / var_y - 1.0).abs() < 1e-3, "{cov}");
        // The split by wheel: the left wheel alone gives half the variance.
        let left = basis.covariance(WheelNoise {
            k_right_m: 0.0,
            k_left_m: k,
        });
        assert_abs_diff_eq!(left[(1, 1)], 0.5 * cov[(1, 1)], epsilon = 1e-15);
        assert_abs_diff_eq!(left[(1, 2)], 0.5 * cov[(1, 2)], epsilon = 1e-15);
    }

    #[test]
    fn propagated_covariance_matches_monte_carlo_on_a_square() {
        use rand::SeedableRng;
        use rand_distr::{Distribution, StandardNormal};
        // A 2 m square with on-the-spot corners, unequal noise on the wheels.
        let noise = WheelNoise {
            k_right_m: 4e-5,
            k_left_m: 1e-5,
        };
        let mut samples = vec![sample(0, 0, 0)];
        let (mut left, mut right) = (0, 0);
        let quarter = (PI / 2.0 * 0.25 * 1000.0).round() as i64;
        for _ in 0..4 {
            for _ in 0..40 {
                left += 50;
                right += 50;
                samples.push(sample(samples.len() as i64, left, right));
            }
            for _ in 0..10 {
                left -= quarter / 10;
                right += quarter / 10;
                samples.push(sample(samples.len() as i64, left, right));
            }
        }
        let params = OdometryParams::nominal(&robot());
        let (end, _, basis) = integrate_uncertain(params, &samples, 0.0);
        let predicted = basis.covariance(noise);

        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let trials = 4000;
        let mut errors = Vec::with_capacity(trials);
        for _ in 0..trials {
            // The true wheels travel what the encoders say, plus noise.
            let (mut x, mut y, mut th) = (0.0, 0.0, 0.0);
            for pair in samples.windows(2) {
                let (l, r) = params.wheel_travel_m(&pair[0], &pair[1]);
                let n: f64 = StandardNormal.sample(&mut rng);
                let m: f64 = StandardNormal.sample(&mut rng);
                let r = r + n * (noise.k_right_m * r.abs()).sqrt();
                let l = l + m * (noise.k_left_m * l.abs()).sqrt();
                let (ds, dth) = (0.5 * (r + l), (r - l) / 0.5);
                x += ds * (th + 0.5 * dth).cos();
                y += ds * (th + 0.5 * dth).sin();
                th += dth;
            }
            errors.push(nalgebra::Vector3::new(
                x - end.translation.x,
                y - end.translation.y,
                th - end.rotation.angle(),
            ));
        }
        let mean = errors.iter().sum::<nalgebra::Vector3<f64>>() / trials as f64;
        let sample_cov = errors
            .iter()
            .map(|e| (e - mean) * (e - mean).transpose())
            .sum::<Covariance3>()
            / (trials - 1) as f64;
        // Each entry within 5 sampling standard errors (about 2.2% of the
        // diagonal scale for 4000 trials).
        for i in 0..3 {
            for j in 0..3 {
                let scale = (predicted[(i, i)] * predicted[(j, j)]).sqrt();
                let diff = (sample_cov[(i, j)] - predicted[(i, j)]).abs() / scale;
                assert!(
                    diff < 5.0 * (2.0 / trials as f64).sqrt(),
                    "entry ({i}, {j}): predicted {}, sampled {}",
                    predicted[(i, j)],
                    sample_cov[(i, j)]
                );
            }
        }
    }

    #[test]
    fn covariance_over_short_chunks_matches_covariance_per_sample() {
        // A 4 m square at 1 mm steps, the covariance in 2 cm chunks.
        let mut samples = vec![sample(0, 0, 0)];
        let (mut left, mut right) = (0, 0);
        let quarter = (PI / 2.0 * 0.25 * 1000.0).round() as i64;
        for _ in 0..4 {
            for _ in 0..4000 {
                (left, right) = (left + 1, right + 1);
                samples.push(sample(samples.len() as i64, left, right));
            }
            for _ in 0..quarter {
                (left, right) = (left - 1, right + 1);
                samples.push(sample(samples.len() as i64, left, right));
            }
        }
        let params = OdometryParams::nominal(&robot());
        let noise = WheelNoise {
            k_right_m: 2e-6,
            k_left_m: 1e-6,
        };
        let per_sample = integrate_uncertain(params, &samples, 0.0)
            .2
            .covariance(noise);
        let chunked = integrate_uncertain(params, &samples, 0.02)
            .2
            .covariance(noise);
        for i in 0..3 {
            for j in 0..3 {
                let scale = (per_sample[(i, i)] * per_sample[(j, j)]).sqrt();
                let diff = (chunked[(i, j)] - per_sample[(i, j)]).abs() / scale;
                assert!(diff < 5e-3, "entry ({i}, {j}) off by {diff:e} of its scale");
            }
        }
    }

    #[test]
    fn correction_factors_scale_each_wheel() {
        let params = OdometryParams::corrected(&robot(), 0.9, 1.1, 0.6);
        assert_abs_diff_eq!(params.left_m_per_tick, 0.9e-3, epsilon = 1e-15);
        assert_abs_diff_eq!(params.right_m_per_tick, 1.1e-3, epsilon = 1e-15);
        assert_eq!(params.wheelbase_m, 0.6);
    }
}
