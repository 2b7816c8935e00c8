//! A session: one client's stream of frames and its tracks. `process` answers one frame on an
//! inference thread, never on tokio's workers, through four rooms, each a value in, a value
//! out: [`admit`] (the frame and each pose checked, jobs made), [`feed`] (new grid poses into
//! the warm states), [`rollout`] (the predictions, batched) and [`answer`] (`Prediction`s); the
//! session then commits the tracks' states.

mod admit;
mod answer;
mod feed;
mod rollout;
mod shadow;

use std::collections::HashMap;
use std::sync::Arc;

use tokio::time::Instant;

use super::metrics::Timed;
use super::options::Options;
use super::quota::ClientUsage;
use super::registry::{Registry, ServedModel};
use super::schedule::MAX_ROWS_PER_TURN;
use super::state::AppState;
use super::track::TrackState;
use admit::{Admission, check_frame, fed_rows};
use rollout::Rollout;
use tpose_api as api;
use tpose_api::error::Code;
use tpose_core::error::Error;
use tpose_core::model::{Cores, SplitStep};
use tpose_core::pose::Pose;
use tpose_core::rollout::WarmState;

pub use admit::{MAX_FRAME_ID_BYTES, MAX_TRACK_ID_BYTES, frame_rows};
pub use tpose_core::rollout::prediction_seed;

/// A step is split over idle inference threads only in parts of at least this many rows of a
/// one-layer model (a model of L layers: a L-th of it, its rows cost L times as much). A
/// hand-over costs about what 10-15 one-layer rows of compute do, so one track's 20 samples stay
/// whole (split in the one-layer model, its p50 was 2.6 ms against 2.0, on an Intel Xeon with two
/// cores); the three-layer model splits from 22 rows, two tracks' samples.
pub const MIN_ROWS_PER_THREAD: usize = 32;

/// Tracks scored or answered between two checkpoints of the frame's core (about 1.5 ms of a
/// large frame's bookkeeping; [`tpose_core::model::Cores::checkpoint`]).
const PIECE_TRACKS: usize = 64;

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
    /// The scope of the online correction it learns in and is served from (None: off).
    scope: Option<Arc<str>>,
    /// Boxed: a map's table holds up to twice as many buckets as tracks, and each regrowth
    /// leaves the old table with the allocator; at 544 B a track inline that was 2-3 KiB a track.
    tracks: HashMap<String, Box<TrackState>>,
    defaults: Options,
    frames: u64,
    /// Cancelled when the stream ends (or the shutdown grace is over): a frame in the model
    /// stops at its next part.
    cancel: tokio_util::sync::CancellationToken,
    /// This session's channel of the live view, when it is on.
    scene: Option<crate::server::live_view::SessionScene>,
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
        let client = state.admission.quotas.client("anonymous");
        Self::for_client(state, client)
    }

    /// A session counted against `client`'s quotas.
    pub fn for_client(state: Arc<AppState>, client: Arc<ClientUsage>) -> Self {
        let defaults = Options::defaults(&state.cfg, &state.registry());
        let cancel = state.stop.abandon.child_token();
        let scope = state.online.as_ref().map(|o| o.scope_of(&client.name));
        let id = format!("{:032x}", rand::random::<u128>());
        let scene = state.live.as_ref().map(|v| v.session(&id, &client.name));
        Session {
            scope,
            scene,
            id,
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
        if let Some(scene) = &self.scene {
            scene.publish(&req, &resp, received);
        }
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
        check_frame(&self.defaults, &self.state.cfg, registry, req)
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
        let admission = Admission {
            cfg: &self.state.cfg,
            tracks: &self.tracks,
            client: &self.client,
        };
        let jobs = admission.admit(req, &opts, &model, now, &mut resp.results);
        self.model_work(jobs, &opts, &model, predict, &mut resp.results);
        let mut predicted = 0;
        for r in &resp.results {
            match &r.result {
                Some(api::track_result::Result::Error(e)) => {
                    let code = Code::try_from(e.code).map_or("unknown", |c| c.as_str_name());
                    self.state
                        .metrics
                        .track_errors
                        .with_label_values(&[code])
                        .inc();
                }
                Some(api::track_result::Result::Prediction(_)) => predicted += 1,
                None => {}
            }
        }
        self.state
            .metrics
            .predictions
            .with_label_values(&[&opts.model])
            .inc_by(predicted);
        resp
    }
}

impl Session {
    /// Feeds, rolls out and answers a frame's jobs on its model, one batched call per step
    /// (each part of a step waits for this client's turn on a core), then commits their states.
    /// With `predict` false (a newer frame waits) the poses are taken in and answered `SKIPPED`.
    fn model_work(
        &mut self,
        mut jobs: Vec<Job>,
        opts: &Options,
        model: &ServedModel,
        predict: bool,
        results: &mut [api::TrackResult],
    ) {
        let meta = model.meta();
        let cores = self
            .state
            .compute
            .cores
            .frame(self.client.name.clone(), self.cancel.clone());
        let layers = meta.layers.max(1);
        let timed = Timed {
            inner: &*model.step,
            metrics: &self.state.metrics,
        };
        let split = SplitStep {
            inner: &timed,
            pool: &self.state.compute.pool,
            min_rows: if self.state.cfg.split_steps {
                MIN_ROWS_PER_THREAD.div_ceil(layers)
            } else {
                usize::MAX
            },
            max_rows: (MAX_ROWS_PER_TURN / layers).max(1),
            cores: &cores,
        };
        let failed = match feed::feed(&split, &meta.features, &mut jobs, results) {
            Ok(failed) => failed,
            Err(e) => {
                self.count_cancelled(&e);
                return;
            }
        };
        let online = self.state.online.as_ref().zip(self.scope.as_ref());
        let mut pairs = Vec::new();
        for piece in jobs.chunks_mut(PIECE_TRACKS) {
            pairs.extend(feed::keep_grid(
                piece,
                self.state.cfg.ring_len,
                &self.state.metrics,
                online,
            ));
            cores.checkpoint();
        }
        if let Some(sh) = &self.state.shadow {
            sh.apply(&self.state, &self.client.name, pairs);
        }
        let ready: Vec<usize> = (0..jobs.len())
            .filter(|&j| !failed[j] && jobs[j].track.warm.is_some())
            .collect();
        let warm: Vec<WarmState> = ready
            .iter()
            .filter_map(|&j| jobs[j].track.warm.clone())
            .collect();
        if !predict {
            for &j in &ready {
                results[jobs[j].index].result = Some(api::track_result::Result::Error(error(
                    Code::Skipped,
                    "a newer frame of this stream was waiting: the pose is taken in, the \
                     newest frame is predicted",
                )));
            }
        } else if !warm.is_empty() {
            let ids: Vec<&str> = ready.iter().map(|&j| jobs[j].id.as_str()).collect();
            let rollout = Rollout {
                step: &split,
                cores: &cores,
                // With the client's other frames that are ready now.
                batcher: self
                    .state
                    .cfg
                    .batch_rollouts
                    .then_some(&self.state.compute.batcher),
                client: self.client.name.clone(),
                // The correction mixes the model's mean rollout (one more row a track).
                mean_row: online.is_some(),
            };
            match rollout.run(model, opts, &warm, &ids) {
                Ok(rolled) => {
                    let mut rolled = rolled.into_iter();
                    for (ready, warm) in ready.chunks(PIECE_TRACKS).zip(warm.chunks(PIECE_TRACKS)) {
                        let piece = rolled.by_ref().take(ready.len()).collect();
                        answer::answer(&mut jobs, ready, warm, piece, model, opts, online, results);
                        cores.checkpoint();
                    }
                    if let Some(sh) = &self.state.shadow
                        && let Some(run) = sh.active_for(&model.name, &model.version)
                    {
                        let busy = self.state.compute.cores.waiting() > 0;
                        shadow::shadow_frame(
                            &run,
                            &sh.budget,
                            busy,
                            &mut jobs,
                            &ready,
                            opts,
                            &self.state.metrics,
                        );
                    }
                }
                Err(e) => {
                    self.count_cancelled(&e);
                    for &j in &ready {
                        results[jobs[j].index].result = Some(api::track_result::Result::Error(
                            error(Code::Internal, e.to_string()),
                        ));
                    }
                }
            }
        }
        let needs = meta.features.min_history();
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
            self.tracks.insert(job.id, Box::new(job.track));
        }
    }

    fn count_cancelled(&self, e: &Error) {
        if matches!(e, Error::Cancelled(_)) {
            self.state.metrics.frames_cancelled.inc();
        }
    }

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
