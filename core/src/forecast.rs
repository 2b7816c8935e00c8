//! What a predictor says about one person's future: a point prediction per step, optionally a
//! Gaussian of the position and sampled trajectories; and the summary of samples into those.

use nalgebra::{Matrix2, Vector2};

use crate::pose::{Pose, wrap_angle};
use crate::region::RegionRadii;

/// A 2-D Gaussian of a future position (metres, metres²).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Gaussian2 {
    pub mean: Vector2<f64>,
    pub cov: Matrix2<f64>,
}

impl Gaussian2 {
    /// Squared Mahalanobis distance of `p` from the mean; infinite if the covariance is singular
    /// and `p` is off the mean.
    pub fn mahalanobis2(&self, p: Vector2<f64>) -> f64 {
        crate::region::mahalanobis2(self.cov, p - self.mean)
    }
}

/// One predicted step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepForecast {
    /// Absolute time of the step (s).
    pub t: f64,
    /// The point prediction of the position.
    pub x: f64,
    pub y: f64,
    /// The point prediction of the yaw, if the predictor gives one.
    pub yaw: Option<f64>,
    /// Circular standard deviation of the yaw (rad), from samples.
    pub yaw_spread: Option<f64>,
    /// The predicted position distribution, if the predictor gives one.
    pub position: Option<Gaussian2>,
    /// How far out in `position`'s Mahalanobis units its 1σ and 2σ regions lie: the Gaussian's
    /// 1 and 2, or the model's calibrated radii.
    pub regions: RegionRadii,
}

/// A prediction of one person's next `horizon` steps.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Forecast {
    pub steps: Vec<StepForecast>,
    /// Sampled trajectories, `samples[k][h]`; empty for deterministic predictors.
    pub samples: Vec<Vec<Pose>>,
    /// Whether a model's jitter gate smoothed the history's base (the class of its fitted
    /// regions), as decided when it was observed; false for the baselines.
    pub smoothed: bool,
}

impl Forecast {
    /// A rollout as a forecast: in sampled mode the samples' per-step mean and covariance, the
    /// regions `radii(step)` (the model's fitted ones); otherwise the one trajectory with the
    /// model's accumulated covariance and a Gaussian's 1σ / 2σ regions, no samples.
    pub fn of_rollout(
        r: crate::rollout::TrackRollout,
        mode: crate::rollout::RolloutMode,
        radii: impl Fn(usize) -> RegionRadii,
        smoothed: bool,
    ) -> Forecast {
        use crate::rollout::RolloutMode;
        match mode {
            RolloutMode::Sampled { .. } => {
                let mut steps = summarize(&r.trajectories);
                for (h, s) in steps.iter_mut().enumerate() {
                    s.regions = radii(h);
                }
                Forecast {
                    steps,
                    samples: r.trajectories,
                    smoothed,
                }
            }
            RolloutMode::Paper { .. } | RolloutMode::Mean => {
                let steps = r
                    .trajectories
                    .first()
                    .map(|t| {
                        t.iter()
                            .zip(&r.accumulated_cov)
                            .map(|(p, c)| StepForecast {
                                t: p.t,
                                x: p.x,
                                y: p.y,
                                yaw: Some(p.yaw),
                                yaw_spread: None,
                                position: Some(Gaussian2 {
                                    mean: Vector2::new(p.x, p.y),
                                    cov: *c,
                                }),
                                regions: RegionRadii::GAUSSIAN,
                            })
                            .collect()
                    })
                    .unwrap_or_default();
                Forecast {
                    steps,
                    samples: Vec::new(),
                    smoothed,
                }
            }
        }
    }
}

/// Per-step sample mean and covariance of positions, circular mean and spread of yaw.
/// `samples[k][h]`; every trajectory has the same length and at least one sample is given.
pub fn summarize(samples: &[Vec<Pose>]) -> Vec<StepForecast> {
    let k = samples.len();
    let horizon = samples.first().map_or(0, Vec::len);
    (0..horizon)
        .map(|h| {
            let n = k as f64;
            let mean = samples
                .iter()
                .fold(Vector2::zeros(), |m, s| m + Vector2::new(s[h].x, s[h].y))
                / n;
            let mut cov = Matrix2::zeros();
            for s in samples {
                let d = Vector2::new(s[h].x, s[h].y) - mean;
                cov += d * d.transpose();
            }
            // Unbiased estimate; one sample has no spread.
            let cov = if k > 1 { cov / (n - 1.0) } else { cov };
            let (sin, cos) = samples.iter().fold((0.0, 0.0), |(s, c), p| {
                (s + p[h].yaw.sin(), c + p[h].yaw.cos())
            });
            let r = (sin.hypot(cos) / n).clamp(1e-12, 1.0);
            StepForecast {
                t: samples[0][h].t,
                x: mean.x,
                y: mean.y,
                yaw: Some(wrap_angle(sin.atan2(cos))),
                yaw_spread: Some((-2.0 * r.ln()).sqrt()),
                position: Some(Gaussian2 { mean, cov }),
                regions: RegionRadii::GAUSSIAN,
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_of_symmetric_samples() {
        let s = |x: f64, y: f64, yaw: f64| vec![Pose::new(1.0, x, y, yaw)];
        let samples = vec![
            s(1.0, 0.0, 0.1),
            s(-1.0, 0.0, -0.1),
            s(0.0, 1.0, 0.1),
            s(0.0, -1.0, -0.1),
        ];
        let st = &summarize(&samples)[0];
        assert!(st.x.abs() < 1e-12 && st.y.abs() < 1e-12);
        let g = st.position.unwrap_or_else(|| panic!("no gaussian"));
        assert!((g.cov[(0, 0)] - 2.0 / 3.0).abs() < 1e-12);
        assert!(g.cov[(0, 1)].abs() < 1e-12);
        assert!(st.yaw.unwrap_or(1.0).abs() < 1e-12);
        let spread = st.yaw_spread.unwrap_or(0.0);
        assert!((spread - 0.1).abs() < 1e-3, "{spread}");
    }

    #[test]
    fn mahalanobis_of_a_diagonal_gaussian() {
        let g = Gaussian2 {
            mean: Vector2::new(1.0, 1.0),
            cov: Matrix2::new(4.0, 0.0, 0.0, 1.0),
        };
        assert!((g.mahalanobis2(Vector2::new(3.0, 1.0)) - 1.0).abs() < 1e-12);
        assert!((g.mahalanobis2(Vector2::new(1.0, 3.0)) - 4.0).abs() < 1e-12);
        let singular = Gaussian2 {
            mean: Vector2::zeros(),
            cov: Matrix2::zeros(),
        };
        assert_eq!(singular.mahalanobis2(Vector2::new(0.1, 0.0)), f64::INFINITY);
    }
}
