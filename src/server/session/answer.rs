//! The answer: each rolled-out track's forecast corrected by its scope's online state (the
//! served mean, regions and samples: [`correct`]) and made its `Prediction`, kept for live
//! scoring; a prediction that is not finite answers INTERNAL instead.

use std::sync::Arc;

use super::{Job, error};
use crate::server::answer::prediction;
use crate::server::online::Online;
use crate::server::options::Options;
use crate::server::registry::ServedModel;
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::forecast::Forecast;
use tpose_core::online::ModeKind;
use tpose_core::online::pending::Pending;
use tpose_core::online::serve::{baselines, correct};
use tpose_core::pose::Pose;
use tpose_core::region::last_speed;
use tpose_core::rollout::{TrackRollout, WarmState};

/// Writes the prediction of each job of `ready` (whose states are `warm`, rolled out to
/// `rolled`) into its result, served from `online`'s scope when the correction is on, and
/// keeps it for scoring when its truth arrives.
#[allow(clippy::too_many_arguments)]
pub(super) fn answer(
    jobs: &mut [Job],
    ready: &[usize],
    warm: &[WarmState],
    rolled: Vec<TrackRollout>,
    model: &ServedModel,
    opts: &Options,
    online: Option<(&Online, &Arc<str>)>,
    results: &mut [api::TrackResult],
) {
    let meta = model.meta();
    let mode = ModeKind::of(opts.mode);
    // Each track's mean rollout (empty without the correction) beside its forecast.
    let (means, mut forecasts): (Vec<Vec<Pose>>, Vec<(u8, Forecast)>) = warm
        .iter()
        .zip(rolled)
        .map(|(w, mut r)| {
            let mean = std::mem::take(&mut r.mean_path);
            let speed = last_speed(w.recent.as_slice());
            let radii = |h| meta.region_radii(h, speed, w.smooth);
            let class = meta.region_class(speed, w.smooth);
            (
                mean,
                (class, Forecast::of_rollout(r, opts.mode, radii, w.smooth)),
            )
        })
        .unzip();
    let asks: Vec<(u8, usize)> = forecasts.iter().map(|(c, f)| (*c, f.steps.len())).collect();
    let served = match online {
        Some((o, scope)) => o.served(scope, &model.version, mode, &asks),
        None => vec![Vec::new(); asks.len()],
    };
    let scope = online.map_or("", |(_, s)| &**s);
    for ((((&j, w), (class, f)), served), mean) in ready
        .iter()
        .zip(warm)
        .zip(&mut forecasts)
        .zip(served)
        .zip(&means)
    {
        let recent = w.recent.as_slice();
        let Some(from) = recent.last().copied() else {
            continue;
        };
        let base = baselines(recent, meta.features.base_displacement(recent, w.smooth));
        let steps = correct(&mut f.steps, &mut f.samples, &from, base, &served, mean);
        let p = prediction(model, jobs[j].track.grid_steps, f, &steps, opts, scope);
        results[jobs[j].index].result = Some(if finite_prediction(&p) {
            let pending = Pending::new(
                model.version.clone(),
                (mode, *class),
                &from,
                meta.dt,
                base,
                &steps,
            );
            jobs[j].track.scores.record(&model.name, pending);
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
        [
            s.x,
            s.y,
            s.yaw,
            s.cov_xx,
            s.cov_xy,
            s.cov_yy,
            s.yaw_spread,
            s.region_radius_1sigma,
            s.region_radius_2sigma,
        ]
        .iter()
        .all(|v| v.is_finite())
    })
}
