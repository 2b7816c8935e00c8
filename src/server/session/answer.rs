//! The answer: each rolled-out track's forecast as its `Prediction` (served regions, the mean),
//! kept for live scoring; a prediction that is not finite answers INTERNAL instead.

use super::{Job, error};
use crate::server::answer::prediction;
use crate::server::options::Options;
use crate::server::registry::ServedModel;
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::region::last_speed;
use tpose_core::rollout::{TrackRollout, WarmState};

/// Writes the prediction of each job of `ready` (whose states are `warm`, rolled out to
/// `rolled`) into its result, and keeps it for scoring when its truth arrives.
pub(super) fn answer(
    jobs: &mut [Job],
    ready: &[usize],
    warm: &[WarmState],
    rolled: Vec<TrackRollout>,
    model: &ServedModel,
    opts: &Options,
    results: &mut [api::TrackResult],
) {
    for ((&j, r), w) in ready.iter().zip(rolled).zip(warm) {
        let class = (last_speed(w.recent.as_slice()), w.smooth);
        let p = prediction(model, jobs[j].track.grid_steps, class, r, opts);
        results[jobs[j].index].result = Some(if finite_prediction(&p) {
            let t = &mut jobs[j].track;
            t.scores.record(&t.ring, &p);
            api::track_result::Result::Prediction(p)
        } else {
            api::track_result::Result::Error(error(
                Code::Internal,
                "the model's prediction is not finite; the pose was taken in",
            ))
        });
    }
}

/// Whether every number of a prediction is finite.
fn finite_prediction(p: &api::Prediction) -> bool {
    p.steps.iter().all(|s| {
        [s.x, s.y, s.yaw, s.cov_xx, s.cov_xy, s.cov_yy, s.yaw_spread]
            .iter()
            .all(|v| v.is_finite())
    })
}
