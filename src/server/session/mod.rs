//! A session: one client's stream of frames and its tracks. `process` answers one frame
//! (`admit` turns its poses into jobs, `run` puts them through the model) on an inference
//! thread, never on tokio's workers.

mod admit;
mod run;

use std::collections::HashMap;
use std::sync::Arc;

use tokio::time::Instant;

use super::answer::response_bound;
use super::options::Options;
use super::quota::ClientUsage;
use super::registry::{Registry, ServedModel};
use super::state::AppState;
use super::track::TrackState;
use super::validate::bad_time;
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::pose::Pose;
use tpose_core::rollout::WarmState;

/// A step is split over idle inference threads only in parts of at least this many rows of a
/// one-layer model (a model of L layers: a L-th of it, its rows cost L times as much). A
/// hand-over costs about what 10-15 one-layer rows of compute do, so one track's 20 samples stay
/// whole (split in the one-layer model, its p50 was 2.6 ms against 2.0, on an Intel Xeon with two
/// cores); the three-layer model splits from 22 rows, two tracks' samples.
pub const MIN_ROWS_PER_THREAD: usize = 32;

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
fn fed_rows(req: &api::TrackRequest) -> usize {
    req.poses.iter().map(|o| 1 + o.history.len()).sum()
}

/// The frame id an answer echoes: none for one over [`MAX_FRAME_ID_BYTES`].
fn echoed(frame_id: &str) -> String {
    if frame_id.len() <= MAX_FRAME_ID_BYTES {
        frame_id.to_string()
    } else {
        String::new()
    }
}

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
    /// An opaque id of this stream in the deployment log: random, so it says nothing of the
    /// client or its address.
    id: String,
    /// The client whose quotas this session counts against.
    client: Arc<ClientUsage>,
    tracks: HashMap<String, TrackState>,
    defaults: Options,
    frames: u64,
    /// Cancelled when the stream ends (or the shutdown grace is over): a frame in the model
    /// stops at its next part.
    cancel: tokio_util::sync::CancellationToken,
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
    /// A session of the anonymous client.
    pub fn new(state: Arc<AppState>) -> Self {
        let client = state.quotas.client("anonymous");
        Self::for_client(state, client)
    }

    /// A session counted against `client`'s quotas.
    pub fn for_client(state: Arc<AppState>, client: Arc<ClientUsage>) -> Self {
        let defaults = Options::defaults(&state.cfg, &state.registry());
        let cancel = state.abandon.child_token();
        Session {
            id: format!("{:032x}", rand::random::<u128>()),
            client,
            state,
            tracks: HashMap::new(),
            defaults,
            frames: 0,
            cancel,
        }
    }

    /// The client whose quotas (and turns on the cores) this session counts against.
    pub fn client(&self) -> &Arc<ClientUsage> {
        &self.client
    }

    /// Fires when this session's work is no longer wanted.
    pub fn cancel_token(&self) -> &tokio_util::sync::CancellationToken {
        &self.cancel
    }

    pub fn track_count(&self) -> usize {
        self.tracks.len()
    }

    fn set_tracks_gauge(&self, before: usize) {
        let delta = self.tracks.len() as i64 - before as i64;
        self.state.metrics.tracks.add(delta);
        self.client.add_tracks(delta);
    }

    /// Answers one frame. Nothing a client sends makes it panic; errors are in-band. With
    /// `predict` false (a newer frame is waiting) the poses are taken in but not predicted:
    /// their results say `SKIPPED`.
    pub fn process(
        &mut self,
        req: api::TrackRequest,
        now: Instant,
        predict: bool,
    ) -> api::TrackResponse {
        let before = self.tracks.len();
        let (frame_id, stamp) = (req.frame_id.clone(), req.stamp);
        let received = std::time::SystemTime::now();
        let mut answered_by = None;
        // A panic inside inference ends this frame, not the stream: the tracks it took out of
        // the session are not put back, the others keep their state from before the frame.
        let resp = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
            self.process_inner(&req, now, predict, &mut answered_by)
        }))
        .unwrap_or_else(|_| api::TrackResponse {
            frame_id: echoed(&frame_id),
            stamp,
            results: Vec::new(),
            frame_error: Some(error(
                Code::Internal,
                "the model failed on this frame (a panic inside inference); the stream goes on",
            )),
        });
        self.set_tracks_gauge(before);
        log_errors(&resp);
        if let Some(log) = &self.state.log {
            let (model, model_version) = answered_by
                .map(|m: Arc<ServedModel>| (m.name.clone(), m.version.to_string()))
                .unwrap_or_default();
            log.record(api::LoggedFrame {
                session: self.id.clone(),
                client: self.client.name.to_string(),
                received_unix_s: received
                    .duration_since(std::time::UNIX_EPOCH)
                    .map_or(0.0, |d| d.as_secs_f64()),
                replica: self.state.replica.clone(),
                model,
                model_version,
                frame: Some(req),
            });
        }
        resp
    }

    /// The frame's options and the checks of the whole frame, before any work: its options,
    /// stamp, frame id, pose count, answer size and model rows. The error is the frame's.
    pub fn check(&self, req: &api::TrackRequest) -> Result<Options, api::Error> {
        self.check_on(req, &self.state.registry())
    }

    /// As [`Session::check`], against the models of `registry`.
    fn check_on(
        &self,
        req: &api::TrackRequest,
        registry: &Registry,
    ) -> Result<Options, api::Error> {
        let cfg = &self.state.cfg;
        let opts = self
            .defaults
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

    fn process_inner(
        &mut self,
        req: &api::TrackRequest,
        now: Instant,
        predict: bool,
        answered_by: &mut Option<Arc<ServedModel>>,
    ) -> api::TrackResponse {
        let first = self.frames == 0;
        self.frames += 1;
        let mut resp = api::TrackResponse {
            frame_id: echoed(&req.frame_id),
            stamp: req.stamp,
            results: Vec::new(),
            frame_error: None,
        };
        // The models of this frame, to its end: a reload meanwhile serves the next frame.
        let registry = self.state.registry();
        let opts = match self.check_on(req, &registry) {
            Ok(o) => o,
            Err(e) => {
                resp.frame_error = Some(e);
                return resp;
            }
        };
        let Some(model) = registry.get(Some(&opts.model)).cloned() else {
            resp.frame_error = Some(error(Code::InvalidOptions, "no such model"));
            return resp;
        };
        *answered_by = Some(model.clone());
        let rows = if predict {
            frame_rows(req, &opts)
        } else {
            fed_rows(req)
        };
        if let Err(m) = self.client.charge(rows) {
            resp.frame_error = Some(error(Code::LimitExceeded, m));
            return resp;
        }
        if first {
            self.defaults = opts.clone();
        }
        for id in &req.ended_track_ids {
            self.tracks.remove(id);
        }
        self.drop_idle(now);
        resp.results = req
            .poses
            .iter()
            .map(|o| api::TrackResult {
                track_id: o.track_id.clone(),
                result: None,
            })
            .collect();
        let jobs = self.admit(req, &opts, &model, now, &mut resp.results);
        self.run(jobs, &opts, &model, predict, &mut resp.results);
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
}

impl Session {
    /// Frees the tracks not seen for `track_ttl_s` (the stream's sweeper calls it between
    /// frames, so an idle track is freed without waiting for the next frame).
    pub fn expire_idle(&mut self, now: Instant) {
        let before = self.tracks.len();
        self.drop_idle(now);
        self.set_tracks_gauge(before);
    }

    fn drop_idle(&mut self, now: Instant) {
        let ttl = std::time::Duration::from_secs_f64(self.state.cfg.track_ttl_s);
        self.tracks.retain(|_, t| now.duration_since(t.seen) <= ttl);
    }
}

impl Drop for Session {
    fn drop(&mut self) {
        self.state.metrics.tracks.sub(self.tracks.len() as i64);
        self.client.add_tracks(-(self.tracks.len() as i64));
    }
}

/// Every error the answer carries, logged once (the session's span names its client): frame
/// errors and track errors, but for `SKIPPED` and `WARMING_UP`, which are no fault of anyone's.
fn log_errors(resp: &api::TrackResponse) {
    let name = |c: i32| Code::try_from(c).map_or("unknown", |c| c.as_str_name());
    if let Some(e) = &resp.frame_error {
        tracing::info!(code = name(e.code), message = %e.message, "frame refused");
    }
    for r in &resp.results {
        if let Some(api::track_result::Result::Error(e)) = &r.result
            && e.code != Code::Skipped as i32
            && e.code != Code::WarmingUp as i32
        {
            tracing::info!(code = name(e.code), track = %r.track_id, message = %e.message, "track error");
        }
    }
}

/// The seed of one prediction's draws: a function of what the promise names (the request's
/// seed, the model version, the track and the time the prediction starts from, the last grid
/// pose of its history) and of nothing else: not of the other tracks of its frame or batch, not
/// of how many predictions came before. FNV-1a over those, then SplitMix64's finaliser so that
/// neighbouring stamps give unrelated streams.
pub fn prediction_seed(seed: u64, model_version: &str, track_id: &str, t: f64) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for &b in bytes {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0000_0100_0000_01b3);
        }
    };
    eat(&seed.to_le_bytes());
    eat(model_version.as_bytes());
    eat(&[0xff]);
    eat(track_id.as_bytes());
    eat(&[0xff]);
    eat(&t.to_bits().to_le_bytes());
    let mut z = h.wrapping_add(0x9e37_79b9_7f4a_7c15);
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}
