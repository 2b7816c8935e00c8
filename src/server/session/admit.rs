//! Admission: a frame checked whole before any work (options, stamp, frame id, pose count,
//! answer size, model rows), then each of its poses (id, duplicates, values, time, the session's
//! track limit and its client's quota, a re-warm history), turned into a job with the grid poses
//! the model must see, or an in-band error for that track alone.

use std::collections::{HashMap, HashSet};

use tokio::time::Instant;

use super::{Job, error};
use crate::server::answer::response_bound;
use crate::server::config::ServerConfig;
use crate::server::options::Options;
use crate::server::quota::ClientUsage;
use crate::server::registry::{Registry, ServedModel};
use crate::server::track::{TrackState, new_grid_poses};
use crate::server::validate::{bad_pose, bad_time, rewarm_history};
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::pose::Pose;
use tpose_core::track::Observation;

/// Longest track id accepted.
pub const MAX_TRACK_ID_BYTES: usize = 128;

/// Longest frame id accepted (and echoed).
pub const MAX_FRAME_ID_BYTES: usize = 128;

/// Model rows a frame costs with options `opts`: every pose's re-warm history and new pose fed
/// once, and its rollout (steps × trajectories). Counted before any work.
pub fn frame_rows(req: &api::TrackRequest, opts: &Options) -> usize {
    let rollout = opts.horizon.saturating_mul(opts.mode.trajectories());
    fed_rows(req).saturating_add(req.poses.len().saturating_mul(rollout))
}

/// The rows of a frame that is taken in but not rolled out (a newer one waits).
pub(super) fn fed_rows(req: &api::TrackRequest) -> usize {
    req.poses.iter().map(|o| 1 + o.history.len()).sum()
}

/// The frame's options (the session's `defaults` overlaid with its own) and the checks of the
/// whole frame, before any work: its options, stamp, frame id, pose count, answer size and
/// model rows, against the models of `registry`. The error is the frame's.
pub(super) fn check_frame(
    defaults: &Options,
    cfg: &ServerConfig,
    registry: &Registry,
    req: &api::TrackRequest,
) -> Result<Options, api::Error> {
    let opts = defaults
        .overlay(req.options.as_ref(), cfg, registry)
        .map_err(|m| error(Code::InvalidOptions, m))?;
    if req.frame_id.len() > MAX_FRAME_ID_BYTES {
        return Err(error(
            Code::LimitExceeded,
            format!(
                "frame_id is {} bytes: limit {MAX_FRAME_ID_BYTES}",
                req.frame_id.len()
            ),
        ));
    }
    if let Some(m) = bad_time(req.stamp) {
        return Err(error(Code::InvalidPose, format!("stamp {m}")));
    }
    let max_poses = cfg.limits.max_frame_poses;
    if req.poses.len() > max_poses {
        return Err(error(
            Code::LimitExceeded,
            format!(
                "{} poses in one frame: limit max_frame_poses = {max_poses}",
                req.poses.len()
            ),
        ));
    }
    let max_bytes = cfg.limits.max_response_bytes;
    let bound = response_bound(req, &opts);
    if bound > max_bytes {
        return Err(error(
            Code::LimitExceeded,
            format!(
                "the answer to {} poses could take {bound} bytes: limit \
                 limits.max_response_bytes = {max_bytes}; ask fewer steps or samples, leave \
                 return_samples off or split the frame",
                req.poses.len()
            ),
        ));
    }
    let max_rows = cfg.limits.max_rows_per_frame;
    let rows = frame_rows(req, &opts);
    if rows > max_rows {
        return Err(error(
            Code::LimitExceeded,
            format!(
                "the frame costs {rows} model rows (poses and histories fed, steps × \
                 samples rolled out): limit limits.max_rows_per_frame = {max_rows}; ask \
                 fewer steps or samples, send shorter histories or split the frame"
            ),
        ));
    }
    Ok(opts)
}

/// What admitting a frame's poses reads of its session.
pub(super) struct Admission<'a> {
    pub cfg: &'a ServerConfig,
    pub tracks: &'a HashMap<String, Box<TrackState>>,
    pub client: &'a ClientUsage,
}

impl Admission<'_> {
    /// Checks every pose; returns the jobs of the valid ones and writes errors for the others.
    pub(super) fn admit(
        &self,
        req: &api::TrackRequest,
        opts: &Options,
        model: &ServedModel,
        now: Instant,
        results: &mut [api::TrackResult],
    ) -> Vec<Job> {
        let cfg = self.cfg;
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
            // A gap longer than max_gap_s either way restarts the track: forwards, the person
            // was lost; backwards, the client's clock was reset or its log replayed, and waiting
            // for the idle TTL would answer TIME_NOT_INCREASING until then.
            let existing = self
                .tracks
                .get(&o.track_id)
                .filter(|t| (req.stamp - t.last_obs.t).abs() <= cfg.max_gap_s);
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
                Some(t) => (**t).clone(),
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
                    let quota = self.client.quota.tracks;
                    if !self.tracks.contains_key(&o.track_id)
                        && self.client.tracks() + new_tracks >= quota
                    {
                        fail(
                            results,
                            Code::LimitExceeded,
                            self.client.refuse(
                                "tracks",
                                format!(
                                    "quota tracks = {quota} of client `{}` reached",
                                    self.client.name
                                ),
                            ),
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
                    let track = TrackState::new(&opts.model, &model.version, obs, now);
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
            // A state of another model, or of another version of it (a reload), is rebuilt from
            // the ring of grid poses: what a fresh stream given that history would hold.
            let other = track.model != opts.model || track.version != model.version;
            let (start, feed) = if other || track.warm.is_none() {
                track.model = opts.model.clone();
                track.version = model.version.clone();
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
}
