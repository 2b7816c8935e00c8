//! Baselines: constant velocity (the last displacement repeated, or the mean of the last K),
//! and constant position, all with constant heading for yaw.

use super::{PredictOptions, Predictor};
use crate::error::{Error, Result};
use crate::features::base::gated_displacement;
use crate::forecast::{Forecast, StepForecast};
use crate::pose::Pose;
use crate::region::RegionRadii;

/// Repeats the last observed displacement; keeps the last heading.
#[derive(Debug, Clone, Copy, Default)]
pub struct ConstantVelocity;

/// Repeats the mean of the last `window` observed displacements (as many as the history has):
/// constant velocity that smooths annotation jitter, at the price of lagging real turns. With a
/// `gate`, only for histories the jitter gate calls jittery ([`crate::features::base`]), the
/// last displacement for the others.
#[derive(Debug, Clone, Copy)]
pub struct MeanVelocity {
    pub window: usize,
    pub gate: Option<f64>,
}

/// Stays where the person was last seen, facing the same way.
#[derive(Debug, Clone, Copy, Default)]
pub struct ConstantPosition;

impl Predictor for ConstantVelocity {
    fn name(&self) -> String {
        "cv".into()
    }

    fn predict(&self, histories: &[&[Pose]], opts: &PredictOptions) -> Result<Vec<Forecast>> {
        histories
            .iter()
            .map(|h| {
                let (prev, last) = last_two(h)?;
                let (vx, vy) = (last.x - prev.x, last.y - prev.y);
                Ok(extrapolate(last, vx, vy, opts))
            })
            .collect()
    }
}

impl Predictor for MeanVelocity {
    fn name(&self) -> String {
        match self.gate {
            Some(g) => format!("cv{}@{g}", self.window),
            None => format!("cv{}", self.window),
        }
    }

    fn predict(&self, histories: &[&[Pose]], opts: &PredictOptions) -> Result<Vec<Forecast>> {
        histories
            .iter()
            .map(|h| {
                let (_, last) = last_two(h)?;
                let (vx, vy) = gated_displacement(h, self.window, self.gate);
                Ok(extrapolate(last, vx, vy, opts))
            })
            .collect()
    }
}

impl Predictor for ConstantPosition {
    fn name(&self) -> String {
        "static".into()
    }

    fn min_history(&self) -> usize {
        1
    }

    fn predict(&self, histories: &[&[Pose]], opts: &PredictOptions) -> Result<Vec<Forecast>> {
        histories
            .iter()
            .map(|h| {
                let last = h
                    .last()
                    .ok_or_else(|| Error::InvalidArgument("empty history".into()))?;
                Ok(extrapolate(last, 0.0, 0.0, opts))
            })
            .collect()
    }
}

fn last_two(h: &[Pose]) -> Result<(&Pose, &Pose)> {
    match h {
        [.., a, b] => Ok((a, b)),
        _ => Err(Error::InvalidArgument(format!(
            "constant velocity needs 2 observed poses, got {}",
            h.len()
        ))),
    }
}

fn extrapolate(last: &Pose, vx: f64, vy: f64, opts: &PredictOptions) -> Forecast {
    let steps = (1..=opts.horizon)
        .map(|k| {
            let k = k as f64;
            StepForecast {
                t: last.t + k * opts.dt,
                x: last.x + k * vx,
                y: last.y + k * vy,
                yaw: Some(last.yaw),
                yaw_spread: None,
                position: None,
                regions: RegionRadii::GAUSSIAN,
            }
        })
        .collect();
    Forecast {
        steps,
        samples: Vec::new(),
        smoothed: false,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn constant_velocity_repeats_the_last_step() {
        let h = [Pose::new(0.0, 0.0, 0.0, 0.3), Pose::new(0.4, 1.0, 0.5, 0.3)];
        let opts = PredictOptions {
            horizon: 3,
            dt: 0.4,
            samples: 0,
            seed: 0,
            paper_samples: 0,
        };
        let f = &ConstantVelocity.predict(&[&h], &opts).unwrap_or_default()[0];
        assert_eq!(f.steps.len(), 3);
        let last = f.steps[2];
        assert!((last.x - 4.0).abs() < 1e-12 && (last.y - 2.0).abs() < 1e-12);
        assert!((last.t - 1.6).abs() < 1e-12);
        assert_eq!(last.yaw, Some(0.3));
        let s = &ConstantPosition.predict(&[&h], &opts).unwrap_or_default()[0];
        assert_eq!((s.steps[2].x, s.steps[2].y), (1.0, 0.5));
        assert!(ConstantVelocity.predict(&[&h[..1]], &opts).is_err());
    }

    #[test]
    fn mean_velocity_averages_the_last_displacements() {
        let h = [
            Pose::new(0.0, 0.0, 0.0, 0.0),
            Pose::new(0.4, 1.0, 0.0, 0.0),
            Pose::new(0.8, 1.0, 1.0, 0.0),
            Pose::new(1.2, 2.0, 1.0, 0.0),
        ];
        let opts = PredictOptions {
            horizon: 2,
            dt: 0.4,
            samples: 0,
            seed: 0,
            paper_samples: 0,
        };
        let two = &MeanVelocity {
            window: 2,
            gate: None,
        }
        .predict(&[&h], &opts)
        .unwrap_or_default()[0];
        assert!((two.steps[0].x - 2.5).abs() < 1e-12 && (two.steps[0].y - 1.5).abs() < 1e-12);
        // A window longer than the history uses all of it; a window of 1 is constant velocity.
        let all = &MeanVelocity {
            window: 9,
            gate: None,
        }
        .predict(&[&h], &opts)
        .unwrap_or_default()[0];
        assert!((all.steps[1].x - (2.0 + 2.0 * 2.0 / 3.0)).abs() < 1e-12);
        let one = &MeanVelocity {
            window: 1,
            gate: None,
        }
        .predict(&[&h], &opts)
        .unwrap_or_default()[0];
        let cv = &ConstantVelocity.predict(&[&h], &opts).unwrap_or_default()[0];
        assert_eq!(one.steps, cv.steps);
        // This zigzag's changes of displacement correlate at −½: a gate above smooths it, one
        // below keeps constant velocity.
        let gated = |g: f64| {
            MeanVelocity {
                window: 2,
                gate: Some(g),
            }
            .predict(&[&h], &opts)
            .unwrap_or_default()[0]
                .steps
                .clone()
        };
        assert_eq!(gated(-0.4), two.steps);
        assert_eq!(gated(-0.6), cv.steps);
    }
}
