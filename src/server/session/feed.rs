//! Feeding: the new grid poses of every job through the model, one batched call per step, into
//! its warm state; then each track's ring of grid poses, and the live scoring of its earlier
//! predictions against them.

use std::sync::Arc;

use super::{Job, error};
use crate::server::accuracy::Tally;
use crate::server::metrics::Metrics;
use crate::server::online::Online;
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::error::Error;
use tpose_core::features::FeatureSpec;
use tpose_core::model::StepModel;
use tpose_core::pose::Pose;
use tpose_core::rollout::{WarmState, advance};

/// Feeds every job that has something for the model (a state and new poses, or from scratch
/// the poses its first prediction needs); returns, per job, whether its state could not be
/// committed (it became non-finite: the track keeps its state from before, its result says
/// so). Err: the call failed as a whole (every feeding job's result says so).
pub(super) fn feed(
    step: &dyn StepModel,
    spec: &FeatureSpec,
    jobs: &mut [Job],
    results: &mut [api::TrackResult],
) -> Result<Vec<bool>, Error> {
    let needs = spec.min_history();
    let mut failed = vec![false; jobs.len()];
    let feeding: Vec<usize> = (0..jobs.len())
        .filter(|&j| match &jobs[j].start {
            Some(_) => !jobs[j].feed.is_empty(),
            None => jobs[j].feed.len() >= needs,
        })
        .collect();
    if feeding.is_empty() {
        return Ok(failed);
    }
    let starts: Vec<Option<WarmState>> = feeding.iter().map(|&j| jobs[j].start.clone()).collect();
    let seqs: Vec<&[Pose]> = feeding.iter().map(|&j| jobs[j].feed.as_slice()).collect();
    match advance(step, spec, starts, &seqs) {
        Ok(states) => {
            for (&j, w) in feeding.iter().zip(states) {
                if finite_state(&w) {
                    jobs[j].track.warm = Some(w);
                } else {
                    failed[j] = true;
                    results[jobs[j].index].result = Some(api::track_result::Result::Error(error(
                        Code::Internal,
                        "the model's state became non-finite on this pose; the track keeps \
                         its state from before it",
                    )));
                }
            }
            Ok(failed)
        }
        Err(e) => {
            for &j in &feeding {
                results[jobs[j].index].result = Some(api::track_result::Result::Error(error(
                    Code::Internal,
                    e.to_string(),
                )));
            }
            Err(e)
        }
    }
}

/// Each job's fed poses into its track's ring (`ring_len` kept), and its earlier predictions
/// scored against them: counted in the metrics once per series for the frame, and learnt from
/// in the session's scope when the correction is on, under one short lock of the book taken
/// after the scoring (`accuracy::Tally`). Returns the steps scored for a shadow too.
pub(super) fn keep_grid(
    jobs: &mut [Job],
    ring_len: usize,
    metrics: &Metrics,
    online: Option<(&Online, &Arc<str>)>,
) -> Vec<crate::server::shadow::Pair> {
    let mut tally = Tally::new(online.is_some());
    for job in jobs {
        let feed = std::mem::take(&mut job.feed);
        job.track.push_grid(&feed, ring_len);
        job.track.scores.score(&job.track.ring, &mut tally);
    }
    tally.count(metrics);
    if let Some((online, scope)) = online {
        let mut book = online.book();
        tally.learn(&mut book, scope);
        metrics.online.scopes.set(book.len() as i64);
        metrics.online.evicted.set(book.evicted() as i64);
    }
    tally.pairs
}

/// Whether a state the model returned is usable (a fault inside inference shows as NaN or ∞).
fn finite_state(w: &WarmState) -> bool {
    w.h.iter()
        .chain(&w.c)
        .chain(&w.params)
        .all(|v| v.is_finite())
}
