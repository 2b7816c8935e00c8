//! A session: one client's stream of frames and its tracks. `process` answers one frame; it runs
//! on an inference thread, never on tokio's workers.

use std::collections::{HashMap, HashSet};
use std::sync::Arc;

use tokio::time::Instant;

use super::answer::{prediction, response_bound};
use super::options::Options;
use super::state::AppState;
use super::track::{TrackState, new_grid_poses};
use super::validate::{bad_pose, bad_time, rewarm_history};
use crate::api;
use crate::api::error::Code;
use crate::calibration::last_speed;
use crate::data::split::fnv1a;
use crate::model::SplitStep;
use crate::pose::Pose;
use crate::rollout::{RolloutOptions, WarmState, advance, rollout_full};
use crate::server::metrics::Timed;
use crate::track::Observation;

/// A step is split over idle inference threads only in parts of at least this many rows of a
/// one-layer model (a model of L layers: a L-th of it, its rows cost L times as much). A
/// hand-over costs about what 10-15 one-layer rows of compute do, so one track's 20 samples stay
/// whole (split in the one-layer model, its p50 was 2.6 ms against 2.0, on an Intel Xeon with two
/// cores); the three-layer model splits from 22 rows, two tracks' samples.
pub const MIN_ROWS_PER_THREAD: usize = 32;

/// Longest track id accepted.
pub const MAX_TRACK_ID_BYTES: usize = 128;

fn error(code: Code, message: impl Into<String>) -> api::Error {
    api::Error {
        code: code as i32,
        message: message.into(),
    }
}

/// One client's session.
#[derive(Debug)]
pub struct Session {
    state: Arc<AppState>,
    tracks: HashMap<String, TrackState>,
    defaults: Options,
    frames: u64,
}

/// A pose of the frame that passed validation, with what the model must see.
struct Job {
    index: usize,
    id: String,
    /// The grid poses to feed, and the state to feed them from.
    start: Option<WarmState>,
    feed: Vec<Pose>,
    track: TrackState,
}

impl Session {
    pub fn new(state: Arc<AppState>) -> Self {
        let defaults = Options::defaults(&state.cfg, &state.registry);
        Session {
            state,
            tracks: HashMap::new(),
            defaults,
            frames: 0,
        }
    }

    pub fn track_count(&self) -> usize {
        self.tracks.len()
    }

    fn set_tracks_gauge(&self, before: usize) {
        self.state
            .metrics
            .tracks
            .add(self.tracks.len() as i64 - before as i64);
    }

    /// Answers one frame. Nothing a client sends makes it panic; errors are in-band.
    pub fn process(&mut self, req: api::TrackRequest, now: Instant) -> api::TrackResponse {
        let before = self.tracks.len();
        let resp = self.process_inner(req, now);
        self.set_tracks_gauge(before);
        resp
    }

    fn process_inner(&mut self, req: api::TrackRequest, now: Instant) -> api::TrackResponse {
        let cfg = &self.state.cfg;
        let first = self.frames == 0;
        self.frames += 1;
        let mut resp = api::TrackResponse {
            frame_id: req.frame_id.clone(),
            stamp: req.stamp,
            results: Vec::new(),
            frame_error: None,
        };
        let opts = match self
            .defaults
            .overlay(req.options.as_ref(), cfg, &self.state.registry)
        {
            Ok(o) => o,
            Err(m) => {
                resp.frame_error = Some(error(Code::InvalidOptions, m));
                return resp;
            }
        };
        if first {
            self.defaults = opts.clone();
        }
        if let Some(m) = bad_time(req.stamp) {
            resp.frame_error = Some(error(Code::InvalidPose, format!("stamp {m}")));
            return resp;
        }
        let max_poses = cfg.limits.max_frame_poses;
        if req.poses.len() > max_poses {
            resp.frame_error = Some(error(
                Code::LimitExceeded,
                format!(
                    "{} poses in one frame: limit max_frame_poses = {max_poses}",
                    req.poses.len()
                ),
            ));
            return resp;
        }
        let max_bytes = cfg.limits.max_response_bytes;
        let bound = response_bound(&req, &opts);
        if bound > max_bytes {
            resp.frame_error = Some(error(
                Code::LimitExceeded,
                format!(
                    "the answer to {} poses could take {bound} bytes: limit \
                     limits.max_response_bytes = {max_bytes}; ask fewer steps or samples, leave \
                     return_samples off or split the frame",
                    req.poses.len()
                ),
            ));
            return resp;
        }
        for id in &req.ended_track_ids {
            self.tracks.remove(id);
        }
        let ttl = std::time::Duration::from_secs_f64(cfg.track_ttl_s);
        self.tracks.retain(|_, t| now.duration_since(t.seen) <= ttl);
        resp.results = req
            .poses
            .iter()
            .map(|o| api::TrackResult {
                track_id: o.track_id.clone(),
                result: None,
            })
            .collect();
        let jobs = self.validate(&req, &opts, now, &mut resp.results);
        self.run(jobs, &opts, &mut resp.results);
        for r in &resp.results {
            if let Some(api::track_result::Result::Error(e)) = &r.result {
                let code = Code::try_from(e.code).map_or("unknown", |c| c.as_str_name());
                self.state
                    .metrics
                    .track_errors
                    .with_label_values(&[code])
                    .inc();
            }
        }
        resp
    }

    /// Checks every pose; returns the jobs of the valid ones and writes errors for the others.
    fn validate(
        &mut self,
        req: &api::TrackRequest,
        opts: &Options,
        now: Instant,
        results: &mut [api::TrackResult],
    ) -> Vec<Job> {
        let cfg = &self.state.cfg;
        let Some(model) = self.state.registry.get(Some(&opts.model)) else {
            return Vec::new();
        };
        let dt = model.meta().dt;
        let min_step = 0.2 * dt;
        let mut seen = HashSet::new();
        let mut jobs = Vec::new();
        let mut new_tracks = 0usize;
        for (i, o) in req.poses.iter().enumerate() {
            let fail = |results: &mut [api::TrackResult], code: Code, m: String| {
                results[i].result = Some(api::track_result::Result::Error(error(code, m)));
            };
            if o.track_id.is_empty() || o.track_id.len() > MAX_TRACK_ID_BYTES {
                fail(
                    results,
                    Code::InvalidPose,
                    format!("track_id must be 1..={MAX_TRACK_ID_BYTES} bytes"),
                );
                continue;
            }
            if !seen.insert(o.track_id.as_str()) {
                fail(
                    results,
                    Code::DuplicateTrack,
                    format!("track `{}` appears twice in the frame", o.track_id),
                );
                continue;
            }
            if let Some(bad) = bad_pose(o.x, o.y, o.yaw) {
                fail(results, Code::InvalidPose, bad);
                continue;
            }
            let obs = Observation {
                t: req.stamp,
                x: o.x,
                y: o.y,
                yaw: o.yaw,
            };
            let existing = self
                .tracks
                .get(&o.track_id)
                .filter(|t| req.stamp - t.last_obs.t <= cfg.max_gap_s);
            let mut track = match existing {
                Some(t) if req.stamp <= t.last_obs.t => {
                    fail(
                        results,
                        Code::TimeNotIncreasing,
                        format!(
                            "stamp {} is not after this track's last {}",
                            req.stamp, t.last_obs.t
                        ),
                    );
                    continue;
                }
                Some(t) => t.clone(),
                None => {
                    let limit = cfg.limits.max_tracks_per_session;
                    if !self.tracks.contains_key(&o.track_id)
                        && self.tracks.len() + new_tracks >= limit
                    {
                        fail(
                            results,
                            Code::LimitExceeded,
                            format!("limit max_tracks_per_session = {limit} reached"),
                        );
                        continue;
                    }
                    new_tracks += 1;
                    let history = match rewarm_history(
                        &o.history,
                        req.stamp,
                        cfg.limits.max_history,
                        cfg.max_gap_s,
                    ) {
                        Ok(h) => h,
                        Err(m) => {
                            fail(results, Code::InvalidPose, m);
                            continue;
                        }
                    };
                    // Replay the re-warm history (if any) as if it had been streamed, then this pose.
                    let mut feed: Vec<Pose> = Vec::new();
                    let mut last: Option<Observation> = None;
                    for h in history.iter().chain([&obs]) {
                        let g = new_grid_poses(last.as_ref(), feed.last(), h, dt, min_step);
                        feed.extend(g);
                        last = Some(*h);
                    }
                    let track = TrackState::new(&opts.model, obs, now);
                    jobs.push(Job {
                        index: i,
                        id: o.track_id.clone(),
                        start: None,
                        feed,
                        track,
                    });
                    continue;
                }
            };
            let last_grid = track.last_grid().copied();
            let feed_new = new_grid_poses(
                Some(&track.last_obs),
                last_grid.as_ref(),
                &obs,
                dt,
                min_step,
            );
            track.last_obs = obs;
            track.seen = now;
            // A state of another model is rebuilt from the ring of grid poses.
            let (start, feed) = if track.model != opts.model || track.warm.is_none() {
                track.model = opts.model.clone();
                track.warm = None;
                let mut all: Vec<Pose> = track.ring.iter().copied().collect();
                track.ring.clear();
                track.grid_steps = 0;
                all.extend(feed_new);
                (None, all)
            } else {
                (track.warm.clone(), feed_new)
            };
            jobs.push(Job {
                index: i,
                id: o.track_id.clone(),
                start,
                feed,
                track,
            });
        }
        jobs
    }

    /// Feeds the new grid poses of every job through the model (one batched call per step),
    /// predicts every warm track (one batched call per step), and commits the states.
    fn run(&mut self, mut jobs: Vec<Job>, opts: &Options, results: &mut [api::TrackResult]) {
        let Some(model) = self.state.registry.get(Some(&opts.model)).cloned() else {
            return;
        };
        let meta = model.meta();
        // This frame holds one inference permit; each one free is an idle core.
        let inference = &self.state.inference;
        let threads_now = || inference.available_permits() + 1;
        let split = SplitStep {
            inner: &model.model,
            pool: &self.state.pool,
            min_rows: if self.state.cfg.split_steps {
                MIN_ROWS_PER_THREAD.div_ceil(meta.layers.max(1))
            } else {
                usize::MAX
            },
            threads_now: &threads_now,
        };
        let timed = Timed {
            inner: &split,
            metrics: &self.state.metrics,
        };
        let ring_len = self.state.cfg.ring_len;
        // Which jobs have something for the model: a state and new poses, or from scratch the
        // poses its first prediction needs (two, or three for `heading` features).
        let needs = meta.features.min_history();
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
            match advance(&timed, &meta.features, starts, &seqs) {
                Ok(states) => {
                    for (&j, w) in feeding.iter().zip(states) {
                        jobs[j].track.warm = Some(w);
                    }
                }
                Err(e) => {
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
        }
        let ready: Vec<usize> = (0..jobs.len())
            .filter(|&j| jobs[j].track.warm.is_some())
            .collect();
        let warm: Vec<WarmState> = ready
            .iter()
            .filter_map(|&j| jobs[j].track.warm.clone())
            .collect();
        let seeds: Vec<u64> = ready
            .iter()
            .map(|&j| track_seed(opts.seed, &jobs[j].id))
            .collect();
        let ro = RolloutOptions {
            horizon: opts.horizon,
            dt: meta.dt,
            mode: opts.mode,
            sigma_scale: meta.sigma_scale,
            standstill_step: 0.2 * meta.dt,
        };
        let rolled = if warm.is_empty() {
            Ok(Vec::new())
        } else {
            rollout_full(&timed, &meta.features, &warm, &seeds, &ro)
        };
        match rolled {
            Ok(rolled) => {
                for ((&j, r), w) in ready.iter().zip(rolled).zip(&warm) {
                    let speed = last_speed(w.recent.as_slice());
                    let class = (speed, w.smooth);
                    let p = prediction(&model.name, meta, jobs[j].track.grid_steps, class, r, opts);
                    results[jobs[j].index].result = Some(api::track_result::Result::Prediction(p));
                }
            }
            Err(e) => {
                for &j in &ready {
                    results[jobs[j].index].result = Some(api::track_result::Result::Error(error(
                        Code::Internal,
                        e.to_string(),
                    )));
                }
            }
        }
        for job in jobs {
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

impl Drop for Session {
    fn drop(&mut self) {
        self.state.metrics.tracks.sub(self.tracks.len() as i64);
    }
}

/// The seed of one track's sampling: the request's seed and the track id, so that a track's
/// prediction does not depend on which other tracks share its frame.
pub fn track_seed(seed: u64, track_id: &str) -> u64 {
    seed ^ fnv1a(track_id)
}
