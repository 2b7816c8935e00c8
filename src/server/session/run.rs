//! Running a frame's jobs through the model: new grid poses fed in one batched call per step,
//! every warm track's rollout in one batched call per step, and the states committed.

use super::{Job, MIN_ROWS_PER_THREAD, Session, error, prediction_seed};
use crate::server::answer::prediction;
use crate::server::batch::BatchKey;
use crate::server::metrics::Timed;
use crate::server::options::Options;
use crate::server::registry::ServedModel;
use crate::server::schedule::MAX_ROWS_PER_TURN;
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::error::Error;
use tpose_core::model::SplitStep;
use tpose_core::pose::Pose;
use tpose_core::region::last_speed;
use tpose_core::rollout::{RolloutOptions, WarmState, advance, rollout_full};

impl Session {
    /// Feeds the new grid poses of every job through the model (one batched call per step),
    /// predicts every warm track (one batched call per step) unless `predict` is false (a newer
    /// frame waits: those tracks are answered `SKIPPED`), and commits the states.
    pub(super) fn run(
        &mut self,
        mut jobs: Vec<Job>,
        opts: &Options,
        model: &ServedModel,
        predict: bool,
        results: &mut [api::TrackResult],
    ) {
        let meta = model.meta();
        // Every part of every step waits for this client's turn on a core.
        let cores = self
            .state
            .cores
            .frame(self.client.name.clone(), self.cancel.clone());
        let layers = meta.layers.max(1);
        let timed = Timed {
            inner: &*model.step,
            metrics: &self.state.metrics,
        };
        let split = SplitStep {
            inner: &timed,
            pool: &self.state.pool,
            min_rows: if self.state.cfg.split_steps {
                MIN_ROWS_PER_THREAD.div_ceil(layers)
            } else {
                usize::MAX
            },
            max_rows: (MAX_ROWS_PER_TURN / layers).max(1),
            cores: &cores,
        };
        let ring_len = self.state.cfg.ring_len;
        // Which jobs have something for the model: a state and new poses, or from scratch the
        // poses its first prediction needs (two, or three for `heading` features).
        let needs = meta.features.min_history();
        let mut failed = vec![false; jobs.len()];
        let feeding: Vec<usize> = (0..jobs.len())
            .filter(|&j| match &jobs[j].start {
                Some(_) => !jobs[j].feed.is_empty(),
                None => jobs[j].feed.len() >= needs,
            })
            .collect();
        if !feeding.is_empty() {
            let starts: Vec<Option<WarmState>> =
                feeding.iter().map(|&j| jobs[j].start.clone()).collect();
            let seqs: Vec<&[Pose]> = feeding.iter().map(|&j| jobs[j].feed.as_slice()).collect();
            match advance(&split, &meta.features, starts, &seqs) {
                Ok(states) => {
                    for (&j, w) in feeding.iter().zip(states) {
                        if finite_state(&w) {
                            jobs[j].track.warm = Some(w);
                        } else {
                            // Not committed: the track keeps its state from before this pose.
                            failed[j] = true;
                            results[jobs[j].index].result =
                                Some(api::track_result::Result::Error(error(
                                    Code::Internal,
                                    "the model's state became non-finite on this pose; the \
                                     track keeps its state from before it",
                                )));
                        }
                    }
                }
                Err(e) => {
                    self.count_cancelled(&e);
                    for &j in &feeding {
                        let r = &mut results[jobs[j].index];
                        r.result = Some(api::track_result::Result::Error(error(
                            Code::Internal,
                            e.to_string(),
                        )));
                    }
                    return;
                }
            }
        }
        for job in &mut jobs {
            let feed = std::mem::take(&mut job.feed);
            job.track.push_grid(&feed, ring_len);
            job.track.scores.score(&job.track.ring, &self.state.metrics);
        }
        let ready: Vec<usize> = (0..jobs.len())
            .filter(|&j| !failed[j] && jobs[j].track.warm.is_some())
            .collect();
        let warm: Vec<WarmState> = ready
            .iter()
            .filter_map(|&j| jobs[j].track.warm.clone())
            .collect();
        let seeds: Vec<u64> = ready
            .iter()
            .zip(&warm)
            .map(|(&j, w)| {
                let t = w.recent.as_slice().last().map_or(0.0, |p| p.t);
                prediction_seed(opts.seed, &model.version, &jobs[j].id, t)
            })
            .collect();
        let ro = RolloutOptions {
            horizon: opts.horizon,
            dt: meta.dt,
            mode: opts.mode,
            sigma_scale: meta.sigma_scale,
            standstill_step: 0.2 * meta.dt,
        };
        let rolled = if !predict {
            for &j in &ready {
                results[jobs[j].index].result = Some(api::track_result::Result::Error(error(
                    Code::Skipped,
                    "a newer frame of this stream was waiting: the pose is taken in, the \
                     newest frame is predicted",
                )));
            }
            Ok(Vec::new())
        } else if warm.is_empty() {
            Ok(Vec::new())
        } else if self.state.cfg.batch_rollouts {
            // With the client's other frames that are ready now.
            let key = BatchKey {
                client: self.client.name.clone(),
                model: model.name.clone(),
                version: model.version.clone(),
                horizon: ro.horizon,
                mode: ro.mode,
            };
            self.state
                .batcher
                .rollout(key, &split, &cores, &meta.features, &warm, &seeds, &ro)
        } else {
            rollout_full(&split, &meta.features, &warm, &seeds, &ro)
        };
        match rolled {
            Ok(rolled) => {
                for ((&j, r), w) in ready.iter().zip(rolled).zip(&warm) {
                    let speed = last_speed(w.recent.as_slice());
                    let class = (speed, w.smooth);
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
            Err(e) => {
                self.count_cancelled(&e);
                for &j in &ready {
                    results[jobs[j].index].result = Some(api::track_result::Result::Error(error(
                        Code::Internal,
                        e.to_string(),
                    )));
                }
            }
        }
        for (job, failed) in jobs.into_iter().zip(failed) {
            if failed {
                continue;
            }
            let r = &mut results[job.index];
            if r.result.is_none() {
                r.result = Some(api::track_result::Result::Error(error(
                    Code::WarmingUp,
                    format!(
                        "{} grid step(s) of {} s seen; the model needs {needs}",
                        job.track.grid_steps, meta.dt
                    ),
                )));
            }
            self.tracks.insert(job.id, job.track);
        }
    }
}

impl Session {
    fn count_cancelled(&self, e: &Error) {
        if matches!(e, Error::Cancelled(_)) {
            self.state.metrics.frames_cancelled.inc();
        }
    }
}

/// Whether a state the model returned is usable (a fault inside inference shows as NaN or ∞).
fn finite_state(w: &WarmState) -> bool {
    w.h.iter()
        .chain(&w.c)
        .chain(&w.params)
        .all(|v| v.is_finite())
}

/// Whether every number of a prediction is finite.
fn finite_prediction(p: &api::Prediction) -> bool {
    p.steps.iter().all(|s| {
        [s.x, s.y, s.yaw, s.cov_xx, s.cov_xy, s.cov_yy, s.yaw_spread]
            .iter()
            .all(|v| v.is_finite())
    })
}
