//! The API form of a track's rollout: per step the mean pose, the covariance and the yaw spread
//! (from the samples, or the model's accumulated covariance), the radii of its 1σ / 2σ regions,
//! and the samples when asked.

use super::options::Options;
use crate::api;
use crate::calibration::RegionRadii;
use crate::forecast::summarize;
use crate::model::ModelMeta;
use crate::rollout::{RolloutMode, TrackRollout};

/// The API form of one track's rollout; `speed` is the track's last observed speed (m/s) and
/// `smoothed` whether the jitter gate smoothed its history, which pick the class of its regions.
pub(crate) fn prediction(
    model: &str,
    meta: &ModelMeta,
    steps_seen: u32,
    (speed, smoothed): (f64, bool),
    r: TrackRollout,
    opts: &Options,
) -> api::Prediction {
    let steps: Vec<api::PredictedStep> = match opts.mode {
        RolloutMode::Sampled { .. } => summarize(&r.trajectories)
            .into_iter()
            .enumerate()
            .map(|(h, s)| {
                let regions = meta.region_radii(h, speed, smoothed);
                let g = s
                    .position
                    .map(|g| g.cov)
                    .unwrap_or_else(nalgebra::Matrix2::zeros);
                api::PredictedStep {
                    t: s.t,
                    x: s.x,
                    y: s.y,
                    yaw: s.yaw.unwrap_or(0.0),
                    cov_xx: g[(0, 0)],
                    cov_xy: g[(0, 1)],
                    cov_yy: g[(1, 1)],
                    yaw_spread: s.yaw_spread.unwrap_or(0.0),
                    region_radius_1sigma: regions.inner,
                    region_radius_2sigma: regions.outer,
                }
            })
            .collect(),
        RolloutMode::Paper { .. } | RolloutMode::Mean => r
            .trajectories
            .first()
            .map(|t| {
                t.iter()
                    .zip(&r.accumulated_cov)
                    .map(|(p, c)| api::PredictedStep {
                        t: p.t,
                        x: p.x,
                        y: p.y,
                        yaw: p.yaw,
                        cov_xx: c[(0, 0)],
                        cov_xy: c[(0, 1)],
                        cov_yy: c[(1, 1)],
                        yaw_spread: 0.0,
                        region_radius_1sigma: RegionRadii::GAUSSIAN.inner,
                        region_radius_2sigma: RegionRadii::GAUSSIAN.outer,
                    })
                    .collect()
            })
            .unwrap_or_default(),
    };
    let samples = if opts.return_samples && matches!(opts.mode, RolloutMode::Sampled { .. }) {
        r.trajectories
            .iter()
            .map(|t| api::Trajectory {
                poses: t.iter().map(api::TimedPose::from).collect(),
            })
            .collect()
    } else {
        Vec::new()
    };
    api::Prediction {
        model: model.into(),
        dt: meta.dt,
        steps,
        samples,
        observed_steps: steps_seen,
    }
}
