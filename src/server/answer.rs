//! The API form of a track's forecast as served: per step the mean pose, the covariance and the
//! yaw spread (from the samples, or the model's accumulated covariance), the radii of its 1σ /
//! 2σ regions, what the online correction served, and the samples when asked.

use super::options::Options;
use super::registry::{ServedModel, VERSION_HEX};
use tpose_api as api;
use tpose_core::forecast::Forecast;
use tpose_core::online::serve::ServedStep;
use tpose_core::pose::Pose;
use tpose_core::rollout::RolloutMode;

/// Encoded bytes of one `PredictedStep` at most: fifteen doubles (tag + 8 bytes) and its own
/// tag and length.
const STEP_BYTES: usize = 15 * 9 + 2;
/// Encoded bytes of one sampled `TimedPose` at most: four doubles, tag and length.
const SAMPLE_POSE_BYTES: usize = 4 * 9 + 2;
/// Encoded bytes of a result besides its id, model name, steps and samples, at most: the
/// message headers, `dt`, `observed_steps`, or an error's code and message instead.
const RESULT_BYTES: usize = 384;
/// Encoded bytes of a prediction's model version: the hex digits, tag and length.
const VERSION_BYTES: usize = VERSION_HEX + 2;
/// Encoded bytes of a prediction's online scope at most: a site's name (64 bytes) behind
/// `site:`, or a client's name (64), tag and length.
const SCOPE_BYTES: usize = 5 + 64 + 2;

/// An upper bound on the encoded size of the answer to `req` under `opts`, known before any of
/// it is computed, so that a frame whose answer no client could decode is refused whole.
pub(crate) fn response_bound(req: &api::TrackRequest, opts: &Options) -> usize {
    let h = opts.horizon;
    let samples = if opts.return_samples && matches!(opts.mode, RolloutMode::Sampled { .. }) {
        opts.mode.trajectories() * (4 + h * SAMPLE_POSE_BYTES)
    } else {
        0
    };
    let per_track =
        RESULT_BYTES + opts.model.len() + VERSION_BYTES + SCOPE_BYTES + h * STEP_BYTES + samples;
    let ids: usize = req.poses.iter().map(|o| o.track_id.len()).sum();
    64 + req.frame_id.len() + ids + req.poses.len() * per_track
}

/// The API form of one track's forecast as served (`served`: what the online correction
/// applied to each step, [`tpose_core::online::serve::correct`]), from the scope `scope`
/// (empty: the correction is off).
pub(crate) fn prediction(
    model: &ServedModel,
    steps_seen: u32,
    f: &Forecast,
    served: &[ServedStep],
    opts: &Options,
    scope: &str,
) -> api::Prediction {
    let steps = f
        .steps
        .iter()
        .zip(served)
        .map(|(s, c)| {
            let g = s.position.map_or_else(nalgebra::Matrix2::zeros, |g| g.cov);
            api::PredictedStep {
                t: s.t,
                x: s.x,
                y: s.y,
                yaw: s.yaw.unwrap_or(0.0),
                cov_xx: g[(0, 0)],
                cov_xy: g[(0, 1)],
                cov_yy: g[(1, 1)],
                yaw_spread: s.yaw_spread.unwrap_or(0.0),
                region_radius_1sigma: s.regions.inner,
                region_radius_2sigma: s.regions.outer,
                region_scale_1sigma: c.scale[0],
                region_scale_2sigma: c.scale[1],
                weight_model: c.weights[0],
                weight_cv: c.weights[1],
                weight_gated: c.weights[2],
            }
        })
        .collect();
    let samples = if opts.return_samples && matches!(opts.mode, RolloutMode::Sampled { .. }) {
        f.samples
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
        dt: model.meta.dt,
        steps,
        samples,
        observed_steps: steps_seen,
        online_scope: scope.to_string(),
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
            region_scale_1sigma: v,
            region_scale_2sigma: v,
            weight_model: v,
            weight_cv: v,
            weight_gated: v,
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
                online_scope: format!("site:{}", "s".repeat(64)),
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
