//! The API form of a track's rollout: per step the mean pose, the covariance and the yaw spread
//! (from the samples, or the model's accumulated covariance), the radii of its 1σ / 2σ regions,
//! and the samples when asked.

use super::options::Options;
use super::registry::{ServedModel, VERSION_HEX};
use tpose_api as api;
use tpose_core::forecast::summarize;
use tpose_core::pose::Pose;
use tpose_core::region::RegionRadii;
use tpose_core::rollout::{RolloutMode, TrackRollout};

/// Encoded bytes of one `PredictedStep` at most: ten doubles (tag + 8 bytes) and its own tag and
/// length.
const STEP_BYTES: usize = 10 * 9 + 2;
/// Encoded bytes of one sampled `TimedPose` at most: four doubles, tag and length.
const SAMPLE_POSE_BYTES: usize = 4 * 9 + 2;
/// Encoded bytes of a result besides its id, model name, steps and samples, at most: the
/// message headers, `dt`, `observed_steps`, or an error's code and message instead.
const RESULT_BYTES: usize = 384;
/// Encoded bytes of a prediction's model version: the hex digits, tag and length.
const VERSION_BYTES: usize = VERSION_HEX + 2;

/// An upper bound on the encoded size of the answer to `req` under `opts`, known before any of
/// it is computed, so that a frame whose answer no client could decode is refused whole.
pub(crate) fn response_bound(req: &api::TrackRequest, opts: &Options) -> usize {
    let h = opts.horizon;
    let samples = if opts.return_samples && matches!(opts.mode, RolloutMode::Sampled { .. }) {
        opts.mode.trajectories() * (4 + h * SAMPLE_POSE_BYTES)
    } else {
        0
    };
    let per_track = RESULT_BYTES + opts.model.len() + VERSION_BYTES + h * STEP_BYTES + samples;
    let ids: usize = req.poses.iter().map(|o| o.track_id.len()).sum();
    64 + req.frame_id.len() + ids + req.poses.len() * per_track
}

/// The API form of one track's rollout; `speed` is the track's last observed speed (m/s) and
/// `smoothed` whether the jitter gate smoothed its history, which pick the class of its regions.
pub(crate) fn prediction(
    model: &ServedModel,
    steps_seen: u32,
    (speed, smoothed): (f64, bool),
    r: TrackRollout,
    opts: &Options,
) -> api::Prediction {
    let meta = &model.meta;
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
                poses: t.iter().map(timed_pose).collect(),
            })
            .collect()
    } else {
        Vec::new()
    };
    api::Prediction {
        model: model.name.clone(),
        model_version: model.version.to_string(),
        dt: meta.dt,
        steps,
        samples,
        observed_steps: steps_seen,
    }
}

/// A pose of the rollout as the API's timed pose (yaw always set: the model predicts it).
pub fn timed_pose(p: &Pose) -> api::TimedPose {
    api::TimedPose {
        t: p.t,
        x: p.x,
        y: p.y,
        yaw: Some(p.yaw),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use prost::Message;

    #[test]
    fn the_bound_holds_for_the_largest_answer() {
        let opts = Options {
            horizon: 50,
            samples: 100,
            return_samples: true,
            seed: 1,
            model: "a-model-name".into(),
            mode: RolloutMode::Sampled { samples: 100 },
        };
        // Every field nonzero and of full length, as no real answer is.
        let v = -1.234_567_890_123e300;
        let step = api::PredictedStep {
            t: v,
            x: v,
            y: v,
            yaw: v,
            cov_xx: v,
            cov_xy: v,
            cov_yy: v,
            yaw_spread: v,
            region_radius_1sigma: v,
            region_radius_2sigma: v,
        };
        let pose = api::TimedPose {
            t: v,
            x: v,
            y: v,
            yaw: Some(v),
        };
        let id = "x".repeat(128);
        let result = api::TrackResult {
            track_id: id.clone(),
            result: Some(api::track_result::Result::Prediction(api::Prediction {
                model: opts.model.clone(),
                dt: v,
                steps: vec![step; 50],
                samples: vec![
                    api::Trajectory {
                        poses: vec![pose; 50]
                    };
                    100
                ],
                observed_steps: u32::MAX,
                model_version: "f".repeat(VERSION_HEX),
            })),
        };
        let poses: Vec<api::Observation> = (0..3)
            .map(|_| api::Observation {
                track_id: id.clone(),
                ..Default::default()
            })
            .collect();
        let req = api::TrackRequest {
            poses,
            frame_id: "f".repeat(300),
            ..Default::default()
        };
        let resp = api::TrackResponse {
            frame_id: req.frame_id.clone(),
            stamp: v,
            results: vec![result; 3],
            frame_error: None,
        };
        let bound = response_bound(&req, &opts);
        assert!(
            resp.encoded_len() <= bound,
            "{} > {bound}",
            resp.encoded_len()
        );
        assert!(
            resp.encoded_len() * 11 / 10 > bound,
            "a loose bound: {bound}"
        );
    }
}
