//! Stage `umbmark`, random part: how large the odometry's random error is,
//! from the run-to-run scatter of the laps' return poses.
//!
//! In: each lap's direction, return error and the covariance basis the
//! odometry stage propagated along it ([`NoiseBasis`]). Out: the wheel noise
//! `k_r`, `k_l` of the per-wheel model (Siegwart & Nourbakhsh 5.2.4) that
//! explains the scatter best, each lap's predicted 95% ellipse and whether
//! its return position fell inside it. Pure math on plain data.
//!
//! The fit is maximum likelihood over the return positions' residuals about
//! their direction's centre of gravity: each residual is taken as Gaussian
//! with covariance `(n-1)/n (k_r A_r + k_l A_l)` (the propagated position
//! covariance, shrunk by the mean the residual is taken about). For a given
//! share `rho = k_l / (k_r + k_l)` the scale has a closed form; `rho` is
//! found on a grid and refined by golden section.

use nalgebra::{Matrix2, Point2, Vector2};

use crate::{
    calibrate::umbmark::{Direction, DirectionFigures, ReturnError},
    odometry::{NoiseBasis, WheelNoise, position_block},
};

/// The 0.95 quantile of the chi-square distribution with 2 degrees of
/// freedom, `-2 ln 0.05`: a 2D Gaussian falls inside the ellipse
/// `r^T Sigma^-1 r <= CHI2_2DOF_95` with probability 0.95.
pub const CHI2_2DOF_95: f64 = 5.991_464_547_107_979;

/// Steps of the coarse grid over `rho = k_l / (k_r + k_l)`.
const RHO_STEPS: usize = 50;

/// Golden-section steps that refine the best grid point (to about 1e-9).
const GOLDEN_ITERATIONS: usize = 30;

/// An ellipse `r^T Sigma^-1 r = chi2` of a position covariance.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Ellipse {
    /// Semi-major axis, m.
    pub semi_major_m: f64,
    /// Semi-minor axis, m.
    pub semi_minor_m: f64,
    /// Direction of the major axis, counter-clockwise from x, rad.
    pub angle_rad: f64,
}

impl Ellipse {
    /// The ellipse holding probability mass `chi2` quantile of `covariance`
    /// (use [`CHI2_2DOF_95`] for 95%).
    pub fn of(covariance: &Matrix2<f64>, chi2: f64) -> Self {
        let (a, b, c) = (covariance[(0, 0)], covariance[(0, 1)], covariance[(1, 1)]);
        // Eigenvalues of a symmetric 2x2 matrix in closed form.
        let mean = 0.5 * (a + c);
        let radius = (0.25 * (a - c).powi(2) + b * b).sqrt();
        let (major, minor) = (mean + radius, (mean - radius).max(0.0));
        Self {
            semi_major_m: (chi2 * major).sqrt(),
            semi_minor_m: (chi2 * minor).sqrt(),
            angle_rad: 0.5 * (2.0 * b).atan2(a - c),
        }
    }

    /// `count` points around the ellipse centred at `centre`, rotated by
    /// `rotation_rad` (to draw it in another frame).
    pub fn outline(
        &self,
        centre: Point2<f64>,
        rotation_rad: f64,
        count: usize,
    ) -> Vec<Point2<f64>> {
        let angle = self.angle_rad + rotation_rad;
        let (sin, cos) = angle.sin_cos();
        (0..count)
            .map(|i| {
                let t = std::f64::consts::TAU * i as f64 / count as f64;
                let (u, v) = (self.semi_major_m * t.cos(), self.semi_minor_m * t.sin());
                centre + Vector2::new(u * cos - v * sin, u * sin + v * cos)
            })
            .collect()
    }
}

/// One lap as the fit sees it.
#[derive(Debug, Clone, Copy)]
pub struct LapScatter {
    /// Its direction.
    pub direction: Direction,
    /// Its return error.
    pub error: ReturnError,
    /// The covariance basis propagated along it, in the lap-start frame.
    pub basis: NoiseBasis,
}

/// Where one lap's return position fell against its predicted scatter.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct LapSpread {
    /// Squared Mahalanobis distance of the residual about the direction's
    /// centre of gravity, under the residual's covariance.
    pub mahalanobis2: f64,
    /// Whether the return position lies inside its 95% ellipse.
    pub inside_95: bool,
}

/// The fitted wheel noise and how well it explains the scatter.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NoiseFit {
    /// The wheel noise that explains the scatter best.
    pub noise: WheelNoise,
    /// Laps the fit used (those of directions with two laps or more).
    pub laps: usize,
    /// Per lap in the order given: its spread, or `None` when its direction
    /// had fewer than two laps.
    pub spreads: Vec<Option<LapSpread>>,
    /// Share of the laps used whose return position fell inside its 95%
    /// ellipse.
    pub share_inside_95: f64,
}

/// Residual about the centre of gravity, and the factor `(n-1)/n` by which
/// the residual's covariance is smaller than the lap's.
fn residuals(laps: &[LapScatter]) -> Vec<Option<(Vector2<f64>, f64)>> {
    let figures = |direction| {
        let errors: Vec<ReturnError> = laps
            .iter()
            .filter(|l| l.direction == direction)
            .map(|l| l.error)
            .collect();
        DirectionFigures::of(&errors)
    };
    let (cw, ccw) = (figures(Direction::Cw), figures(Direction::Ccw));
    laps.iter()
        .map(|lap| {
            let cg = match lap.direction {
                Direction::Cw => &cw,
                Direction::Ccw => &ccw,
            };
            (cg.runs >= 2).then(|| {
                let n = cg.runs as f64;
                (
                    Vector2::new(lap.error.x_m - cg.x_cg_m, lap.error.y_m - cg.y_cg_m),
                    (n - 1.0) / n,
                )
            })
        })
        .collect()
}

/// `r^T (m B)^-1 r` and `ln det (m B)`, or `None` for a singular `B`.
fn quadratic_form(r: &Vector2<f64>, shrink: f64, b: &Matrix2<f64>) -> Option<(f64, f64)> {
    let covariance = b * shrink;
    let det = covariance.determinant();
    if !(det > 0.0 && det.is_finite()) {
        return None;
    }
    let inverse = covariance.try_inverse()?;
    Some(((r.transpose() * inverse * r)[0], det.ln()))
}

/// The predicted 95% ellipse of a return position, from the covariance
/// basis propagated along the lap and the wheel noise.
pub fn ellipse_95(basis: &NoiseBasis, noise: WheelNoise) -> Ellipse {
    Ellipse::of(&position_block(&basis.covariance(noise)), CHI2_2DOF_95)
}

/// Fits `k_r`, `k_l` to the scatter of `laps`; `None` when no direction has
/// two laps, or the propagated covariances are singular (a robot that never
/// moved).
pub fn fit_wheel_noise(laps: &[LapScatter]) -> Option<NoiseFit> {
    let residuals = residuals(laps);
    let used: Vec<(Vector2<f64>, f64, &NoiseBasis)> = residuals
        .iter()
        .zip(laps)
        .filter_map(|(r, lap)| r.map(|(r, m)| (r, m, &lap.basis)))
        .collect();
    if used.is_empty() {
        return None;
    }
    let dof = 2.0 * used.len() as f64;
    // For a share rho: the basis B_i(rho), the closed-form scale and the
    // negative log-likelihood (up to a constant).
    let evaluate = |rho: f64| -> Option<(f64, f64)> {
        let mut sum_q = 0.0;
        let mut sum_log_det = 0.0;
        for (r, m, basis) in &used {
            let b = position_block(&basis.right) * (1.0 - rho) + position_block(&basis.left) * rho;
            let (q, log_det) = quadratic_form(r, *m, &b)?;
            sum_q += q;
            sum_log_det += log_det;
        }
        let scale = sum_q / dof;
        Some((scale, dof * scale.ln() + sum_log_det))
    };
    let mut best: Option<(f64, f64, f64)> = None;
    for i in 0..=RHO_STEPS {
        let rho = i as f64 / RHO_STEPS as f64;
        let Some((scale, nll)) = evaluate(rho) else {
            continue;
        };
        // No scatter at all (noise-free data): no noise, shared evenly.
        if scale == 0.0 {
            best = Some((0.5, 0.0, f64::NEG_INFINITY));
            break;
        }
        if best.is_none_or(|(_, _, b)| nll < b) {
            best = Some((rho, scale, nll));
        }
    }
    let (mut rho, mut scale, nll) = best?;
    // Golden-section refinement within a grid step on either side.
    if nll.is_finite() {
        let step = 1.0 / RHO_STEPS as f64;
        let (mut lo, mut hi) = ((rho - step).max(0.0), (rho + step).min(1.0));
        let golden = 0.5 * (5f64.sqrt() - 1.0);
        let nll_at = |rho: f64| evaluate(rho).map_or(f64::INFINITY, |(_, nll)| nll);
        for _ in 0..GOLDEN_ITERATIONS {
            let (a, b) = (hi - golden * (hi - lo), lo + golden * (hi - lo));
            if nll_at(a) < nll_at(b) {
                hi = b;
            } else {
                lo = a;
            }
        }
        let refined = 0.5 * (lo + hi);
        if let Some((refined_scale, refined_nll)) = evaluate(refined)
            && refined_nll < nll
        {
            (rho, scale) = (refined, refined_scale);
        }
    }
    let noise = WheelNoise {
        k_right_m: scale * (1.0 - rho),
        k_left_m: scale * rho,
    };
    let spreads: Vec<Option<LapSpread>> = residuals
        .iter()
        .zip(laps)
        .map(|(r, lap)| {
            let (r, m) = (*r)?;
            let covariance = position_block(&lap.basis.covariance(noise));
            let mahalanobis2 = quadratic_form(&r, m, &covariance).map_or(
                if r.norm() == 0.0 { 0.0 } else { f64::INFINITY },
                |(q, _)| q,
            );
            Some(LapSpread {
                mahalanobis2,
                inside_95: mahalanobis2 <= CHI2_2DOF_95,
            })
        })
        .collect();
    let inside = spreads.iter().flatten().filter(|s| s.inside_95).count();
    Some(NoiseFit {
        noise,
        laps: used.len(),
        share_inside_95: inside as f64 / used.len() as f64,
        spreads,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::math::Covariance3;
    use approx::assert_abs_diff_eq;
    use rand::SeedableRng;
    use rand_distr::{Distribution, StandardNormal};

    #[test]
    fn ellipse_axes_are_the_scaled_eigenvalues() {
        let e = Ellipse::of(&Matrix2::new(4.0, 0.0, 0.0, 1.0), 1.0);
        assert_abs_diff_eq!(e.semi_major_m, 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(e.semi_minor_m, 1.0, epsilon = 1e-12);
        assert_abs_diff_eq!(e.angle_rad, 0.0, epsilon = 1e-12);
        // Rotated by 30 degrees.
        let (s, c) = 30f64.to_radians().sin_cos();
        let r = Matrix2::new(c, -s, s, c);
        let e = Ellipse::of(&(r * Matrix2::new(9.0, 0.0, 0.0, 1.0) * r.transpose()), 4.0);
        assert_abs_diff_eq!(e.semi_major_m, 6.0, epsilon = 1e-12);
        assert_abs_diff_eq!(e.semi_minor_m, 2.0, epsilon = 1e-12);
        assert_abs_diff_eq!(e.angle_rad, 30f64.to_radians(), epsilon = 1e-12);
        // Every outline point satisfies the ellipse's equation.
        let cov = r * Matrix2::new(9.0, 0.0, 0.0, 1.0) * r.transpose();
        let inverse = cov.try_inverse().unwrap();
        for p in e.outline(Point2::new(1.0, 2.0), 0.0, 12) {
            let d = p - Point2::new(1.0, 2.0);
            assert_abs_diff_eq!((d.transpose() * inverse * d)[0], 4.0, epsilon = 1e-9);
        }
    }

    fn basis(right: [f64; 3], left: [f64; 3]) -> NoiseBasis {
        let m = |[xx, yy, xy]: [f64; 3]| {
            let mut c = Covariance3::zeros();
            c[(0, 0)] = xx;
            c[(1, 1)] = yy;
            c[(0, 1)] = xy;
            c[(1, 0)] = xy;
            c[(2, 2)] = 1.0;
            c
        };
        NoiseBasis {
            right: m(right),
            left: m(left),
        }
    }

    #[test]
    fn recovers_the_noise_that_made_the_scatter() {
        // Laps whose residuals are drawn from k_r A_r + k_l A_l, with bases
        // that differ between directions (so the split is identifiable).
        let truth = WheelNoise {
            k_right_m: 3e-6,
            k_left_m: 1e-6,
        };
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let mut laps = Vec::new();
        for i in 0..4000 {
            let (direction, b) = if i % 2 == 0 {
                (
                    Direction::Cw,
                    basis([40.0, 300.0, 20.0], [60.0, 100.0, -10.0]),
                )
            } else {
                (
                    Direction::Ccw,
                    basis([60.0, 100.0, 10.0], [40.0, 300.0, -20.0]),
                )
            };
            let cov = position_block(&b.covariance(truth));
            let l = cov.cholesky().unwrap().l();
            let z = Vector2::new(
                StandardNormal.sample(&mut rng),
                StandardNormal.sample(&mut rng),
            );
            let e = l * z + Vector2::new(0.2, -0.1);
            laps.push(LapScatter {
                direction,
                error: ReturnError {
                    x_m: e.x,
                    y_m: e.y,
                    theta_rad: 0.0,
                },
                basis: b,
            });
        }
        let fit = fit_wheel_noise(&laps).unwrap();
        assert_eq!(fit.laps, 4000);
        let sum = fit.noise.k_right_m + fit.noise.k_left_m;
        assert!((sum / 4e-6 - 1.0).abs() < 0.05, "{:?}", fit.noise);
        assert!(
            (fit.noise.k_right_m / 3e-6 - 1.0).abs() < 0.15,
            "{:?}",
            fit.noise
        );
        // 95% inside, within 4 binomial standard errors.
        let se = (0.95 * 0.05 / 4000.0_f64).sqrt();
        assert!(
            (fit.share_inside_95 - 0.95).abs() < 4.0 * se,
            "{}",
            fit.share_inside_95
        );
    }

    #[test]
    fn one_lap_per_direction_cannot_show_a_scatter() {
        let lap = |direction| LapScatter {
            direction,
            error: ReturnError::default(),
            basis: basis([1.0, 1.0, 0.0], [1.0, 1.0, 0.0]),
        };
        assert!(fit_wheel_noise(&[lap(Direction::Cw), lap(Direction::Ccw)]).is_none());
        // No scatter at all: no noise, and every lap on its centre.
        let fit = fit_wheel_noise(&[lap(Direction::Cw), lap(Direction::Cw)]).unwrap();
        assert_eq!(fit.noise.k_right_m + fit.noise.k_left_m, 0.0);
        assert_eq!(fit.share_inside_95, 1.0);
    }
}
