//! A forecast as served after online correction: each step's mean is the cell's mix of the
//! model's mean, constant velocity and the gated baseline; the samples and the Gaussian move
//! with it (every sample of a step shifted by the same offset, so their mean is the served mean
//! and their covariance, the regions' shape, is the model's); the regions' radii are the fitted
//! ones times the cell's scales.

use nalgebra::{Matrix2, Vector2};

use super::cell::Served;
use super::experts::ExpertWeights;
use crate::forecast::StepForecast;
use crate::pose::Pose;

/// What one step served, for the answer and for scoring later.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ServedStep {
    pub model: [f64; 2],
    pub served: [f64; 2],
    pub cov: Matrix2<f64>,
    pub fitted: [f64; 2],
    pub scale: [f64; 2],
    pub weights: [f64; 3],
}

/// Corrects `steps` (the model's forecast, its regions the fitted radii; the covariance that of
/// `position`, zero without one) and `samples` (`samples[k][h]`, possibly none) in place, step
/// `h` by `served[h]` (missing: [`Served::FITTED`]); `from` is the last observed pose and
/// `cv` / `gated` the baselines' per-step displacements. The model's mean that the cells mix is
/// `model_mean[h]` where given (the mean rollout beside the samples), else the step's own.
pub fn correct(
    steps: &mut [StepForecast],
    samples: &mut [Vec<Pose>],
    from: &Pose,
    (cv, gated): ([f64; 2], [f64; 2]),
    served: &[Served],
    model_mean: &[Pose],
) -> Vec<ServedStep> {
    steps
        .iter_mut()
        .enumerate()
        .map(|(h, s)| {
            let c = served.get(h).copied().unwrap_or(Served::FITTED);
            let lead = (h + 1) as f64;
            let model = model_mean.get(h).map_or([s.x, s.y], |p| [p.x, p.y]);
            let means = [
                model,
                [from.x + lead * cv[0], from.y + lead * cv[1]],
                [from.x + lead * gated[0], from.y + lead * gated[1]],
            ];
            let p = ExpertWeights::mix(&c.weights, &means);
            let shift = Vector2::new(p[0] - s.x, p[1] - s.y);
            if shift != Vector2::zeros() {
                s.x = p[0];
                s.y = p[1];
                if let Some(g) = &mut s.position {
                    g.mean += shift;
                }
                for traj in samples.iter_mut() {
                    if let Some(q) = traj.get_mut(h) {
                        q.x += shift.x;
                        q.y += shift.y;
                    }
                }
            }
            let fitted = [s.regions.inner, s.regions.outer];
            s.regions.inner *= c.scale[0];
            s.regions.outer *= c.scale[1];
            ServedStep {
                model,
                served: [s.x, s.y],
                cov: s.position.map_or_else(Matrix2::zeros, |g| g.cov),
                fitted,
                scale: c.scale,
                weights: c.weights,
            }
        })
        .collect()
}

/// The per-step displacements of constant velocity (the last one) and of the gated baseline
/// (the model's base alone: `base` as the model computed it) after `recent` grid poses.
pub fn baselines(recent: &[Pose], base: (f64, f64)) -> ([f64; 2], [f64; 2]) {
    let cv = match recent {
        [.., a, b] => [b.x - a.x, b.y - a.y],
        _ => [0.0, 0.0],
    };
    (cv, [base.0, base.1])
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::forecast::Gaussian2;
    use crate::region::RegionRadii;

    /// The model's step: at (1, 0), unit covariance, fitted radii 1 and 2.
    fn model_step() -> StepForecast {
        StepForecast {
            t: 0.4,
            x: 1.0,
            y: 0.0,
            yaw: Some(0.0),
            yaw_spread: None,
            position: Some(Gaussian2 {
                mean: Vector2::new(1.0, 0.0),
                cov: Matrix2::identity(),
            }),
            regions: RegionRadii {
                inner: 1.0,
                outer: 2.0,
            },
        }
    }

    /// Two samples of that step, at (0, 0) and (2, 0).
    fn two_samples() -> Vec<Vec<Pose>> {
        vec![
            vec![Pose::new(0.4, 0.0, 0.0, 0.0)],
            vec![Pose::new(0.4, 2.0, 0.0, 0.0)],
        ]
    }

    #[test]
    fn the_samples_and_gaussian_follow_the_served_mean_and_radii_scale() {
        let from = Pose::new(0.0, 0.0, 0.0, 0.0);
        let mut steps = vec![model_step()];
        let mut samples = two_samples();
        let served = [Served {
            scale: [1.5, 2.0],
            weights: [0.5, 0.5, 0.0],
        }];
        let out = correct(
            &mut steps,
            &mut samples,
            &from,
            ([0.5, 0.0], [0.0, 0.0]),
            &served,
            &[],
        );
        // Half the model (1.0) and half constant velocity (0.5).
        assert!((steps[0].x - 0.75).abs() < 1e-12);
        let mean_of_samples = (samples[0][0].x + samples[1][0].x) / 2.0;
        assert!((mean_of_samples - 0.75).abs() < 1e-12);
        assert_eq!(steps[0].position.map(|g| g.mean.x), Some(0.75));
        assert_eq!((steps[0].regions.inner, steps[0].regions.outer), (1.5, 4.0));
        assert_eq!(out[0].fitted, [1.0, 2.0]);
        assert_eq!(out[0].model, [1.0, 0.0]);
    }

    #[test]
    fn a_mean_rollout_is_the_model_mean_mixed_and_the_samples_follow_it() {
        let from = Pose::new(0.0, 0.0, 0.0, 0.0);
        let step = model_step();
        let mut steps = vec![step];
        let mut samples = two_samples();
        let served = [Served {
            scale: [1.0, 1.0],
            weights: [0.5, 0.5, 0.0],
        }];
        // The mean rollout says 1.5, the samples' mean 1.0, constant velocity 0.5.
        let rollout = [Pose::new(0.4, 1.5, 0.0, 0.0)];
        let out = correct(
            &mut steps,
            &mut samples,
            &from,
            ([0.5, 0.0], [0.0, 0.0]),
            &served,
            &rollout,
        );
        assert!((steps[0].x - 1.0).abs() < 1e-12, "{}", steps[0].x);
        assert_eq!(out[0].model, [1.5, 0.0]);
        let mean_of_samples = (samples[0][0].x + samples[1][0].x) / 2.0;
        assert!((mean_of_samples - 1.0).abs() < 1e-12);
        // Served all on the model: the mean rollout, samples moved by +0.5 to centre on it.
        let mut samples = two_samples();
        let mut steps = vec![step];
        let _ = correct(
            &mut steps,
            &mut samples,
            &from,
            ([0.5, 0.0], [0.0, 0.0]),
            &[Served::FITTED],
            &rollout,
        );
        assert!((steps[0].x - 1.5).abs() < 1e-12 && (samples[0][0].x - 0.5).abs() < 1e-12);
    }
}
