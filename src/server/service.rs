//! The gRPC handlers: thin, over sessions; frames run on blocking threads under an inference
//! permit, never on tokio's workers.

use std::pin::Pin;
use std::sync::Arc;
use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::{Instrument, info_span};

use super::session::Session;
use super::state::AppState;
use super::validate::bad_time;
use tpose_api as api;

/// The `tpose.v1.Predictor` service.
#[derive(Debug, Clone)]
pub struct PredictorService {
    pub state: Arc<AppState>,
}

/// Ends a Track stream with `status` (queued behind its answers; a slot is always free for
/// it), logged once with the session's client.
fn end_stream(tx: &mpsc::Sender<Result<api::TrackResponse, Status>>, status: Status) {
    tracing::info!(code = ?status.code(), message = status.message(), "stream ended");
    let _ = tx.try_send(Err(status));
}

/// A number for each Track stream, for its log lines.
fn next_session_id() -> u64 {
    static NEXT: std::sync::atomic::AtomicU64 = std::sync::atomic::AtomicU64::new(1);
    NEXT.fetch_add(1, std::sync::atomic::Ordering::Relaxed)
}

/// The client the authentication named (`anonymous` with it off).
fn client_of<T>(req: &Request<T>) -> String {
    req.extensions()
        .get::<super::auth::Client>()
        .map_or_else(|| "anonymous".to_string(), |c| c.0.clone())
}

fn with_replica<T>(state: &AppState, msg: T) -> Response<T> {
    let mut r = Response::new(msg);
    if let Ok(v) = state.replica.parse() {
        r.metadata_mut().insert("x-tpose-replica", v);
    }
    r
}

/// A frame as it came off the transport, with when it came.
type Arrived = (tokio::time::Instant, api::TrackRequest);

/// Runs a session's waiting frames, oldest first, on one blocking thread under one inference
/// permit: every frame's poses are taken in, only the newest is predicted (the older ones are
/// answered `SKIPPED`). Gives the session back.
async fn run_frames(
    state: &Arc<AppState>,
    mut session: Session,
    frames: Vec<Arrived>,
) -> Result<(Session, Vec<api::TrackResponse>), Status> {
    let permit = state
        .inference
        .clone()
        .acquire_owned()
        .await
        .map_err(|_| Status::unavailable("server shutting down"))?;
    let now = tokio::time::Instant::now();
    let n: usize = frames.iter().map(|(_, f)| f.poses.len()).sum();
    let span = info_span!("frames", frames = frames.len(), tracks = n);
    let metrics = state.metrics.clone();
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        let _g = span.enter();
        let last = frames.len().saturating_sub(1);
        let mut answers = Vec::with_capacity(frames.len());
        for (i, (arrived, frame)) in frames.into_iter().enumerate() {
            metrics
                .queue_wait_seconds
                .observe(now.saturating_duration_since(arrived).as_secs_f64());
            let predict = i == last;
            if !predict {
                metrics.frames_skipped.inc();
            }
            let t = std::time::Instant::now();
            answers.push(session.process(frame, now, predict));
            let secs = t.elapsed().as_secs_f64();
            metrics.frame_seconds.observe(secs);
            tracing::debug!(inference_ms = secs * 1e3, predict, "frame answered");
        }
        (session, answers)
    })
    .await
    .map_err(|e| Status::internal(format!("frame task failed: {e}")))
}

/// Sends one answer, waiting at most `timeout` for the client to take earlier ones. A slot of
/// the channel is always kept free, so that the status that ends a stream can still be queued
/// behind the answers of a client that stopped reading. False: the stream is over.
async fn send_answer(
    tx: &mpsc::Sender<Result<api::TrackResponse, Status>>,
    answer: Result<api::TrackResponse, Status>,
    timeout: Duration,
    metrics: &super::metrics::Metrics,
) -> bool {
    match tokio::time::timeout(timeout, tx.reserve_many(2)).await {
        Ok(Ok(mut permits)) => {
            if let Some(p) = permits.next() {
                p.send(answer);
            }
            true
        }
        Ok(Err(_)) => false,
        Err(_) => {
            metrics
                .streams_ended
                .with_label_values(&["send_timeout"])
                .inc();
            end_stream(
                tx,
                Status::deadline_exceeded(format!(
                    "answers not read for send_timeout_s = {} s: stream ended",
                    timeout.as_secs_f64()
                )),
            );
            false
        }
    }
}

/// A Predict's frame error as its status: a limit or quota is RESOURCE_EXHAUSTED, the rest the
/// client's argument. `code` counts it.
fn frame_status(e: api::Error, code: impl Fn(&str)) -> Status {
    if e.code == api::error::Code::LimitExceeded as i32 {
        code("ResourceExhausted");
        Status::resource_exhausted(e.message)
    } else {
        code("InvalidArgument");
        Status::invalid_argument(e.message)
    }
}

/// `after` from now; a year at most (a configured wait of centuries must not overflow the clock).
fn deadline(after: Duration) -> tokio::time::Instant {
    tokio::time::Instant::now() + after.min(Duration::from_secs(365 * 86_400))
}

/// A decoding error of an inbound message, with an over-size one named as the limit it hit.
fn transport_status(st: Status, state: &AppState) -> Status {
    if st.code() == tonic::Code::OutOfRange && st.message().contains("message length too large") {
        let limit = state.cfg.limits.max_message_bytes;
        Status::resource_exhausted(format!(
            "{}: limit limits.max_message_bytes = {limit}",
            st.message()
        ))
    } else {
        st
    }
}

type TrackStream = Pin<Box<dyn Stream<Item = Result<api::TrackResponse, Status>> + Send>>;

#[tonic::async_trait]
impl api::predictor_server::Predictor for PredictorService {
    type TrackStream = TrackStream;

    async fn track(
        &self,
        req: Request<Streaming<api::TrackRequest>>,
    ) -> Result<Response<TrackStream>, Status> {
        let client = client_of(&req);
        let state = self.state.clone();
        let usage = state.quotas.client(&client);
        let quota_guard = usage.open_session().map_err(|m| {
            state
                .metrics
                .requests
                .with_label_values(&["Track", "ResourceExhausted"])
                .inc();
            Status::resource_exhausted(m)
        })?;
        let permit = state.sessions.clone().try_acquire_owned().map_err(|_| {
            state
                .metrics
                .requests
                .with_label_values(&["Track", "ResourceExhausted"])
                .inc();
            Status::resource_exhausted(format!(
                "limit max_sessions = {} reached: no more Track streams",
                state.cfg.limits.max_sessions
            ))
        })?;
        let mut inbound = req.into_inner();
        // Answers: two slots at least, one kept free for the status that ends the stream.
        let (tx, rx) = mpsc::channel(8);
        // Frames are read off the transport as they arrive, into the session's own bounded
        // queue: unread frames in HTTP/2's buffers count against the connection's budget for
        // small frames, and past it h2 ends every stream of the connection.
        let (frames_tx, mut frames_rx) =
            mpsc::channel::<Result<Arrived, Status>>(state.cfg.limits.max_queued_frames);
        let reader = tokio::spawn(async move {
            loop {
                let m = match inbound.message().await {
                    Ok(Some(f)) => Ok((tokio::time::Instant::now(), f)),
                    Ok(None) => break,
                    Err(st) => Err(st),
                };
                let end = m.is_err();
                if frames_tx.send(m).await.is_err() || end {
                    break;
                }
            }
        });
        let task_state = state.clone();
        tokio::spawn(
            async move {
                let state = task_state;
                let _permit = permit;
                let _quota = quota_guard;
                state.metrics.sessions.inc();
                let idle = Duration::from_secs_f64(state.cfg.session_idle_s);
                let send_timeout = Duration::from_secs_f64(state.cfg.send_timeout_s);
                // Idle tracks are freed on this tick, not only when the next frame comes.
                let every = Duration::from_secs_f64(state.cfg.track_ttl_s / 2.0);
                let mut sweep =
                    tokio::time::interval(every.min(Duration::from_secs(365 * 86_400)));
                sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
                let mut idle_until = deadline(idle);
                let mut session = Some(Session::for_client(state.clone(), usage));
                loop {
                    let msg = tokio::select! {
                        biased;
                        _ = state.shutdown.cancelled() => {
                            end_stream(&tx, Status::unavailable("server shutting down: reconnect and re-warm"));
                            break;
                        }
                        _ = tokio::time::sleep_until(idle_until) => {
                            state.metrics.streams_ended.with_label_values(&["idle"]).inc();
                            end_stream(&tx, Status::deadline_exceeded(format!(
                                "no frame for session_idle_s = {} s: stream ended; its tracks are freed",
                                idle.as_secs_f64()
                            )));
                            break;
                        }
                        _ = sweep.tick() => {
                            if let Some(s) = session.as_mut() {
                                s.expire_idle(tokio::time::Instant::now());
                            }
                            continue;
                        }
                        m = frames_rx.recv() => m,
                    };
                    let first = match msg {
                        Some(Ok(f)) => f,
                        None => break,
                        // A message the transport could not take (too large, malformed): say
                        // why, then end the stream (its framing is lost).
                        Some(Err(st)) => {
                            end_stream(&tx, transport_status(st, &state));
                            break;
                        }
                    };
                    idle_until = deadline(idle);
                    // Every frame already waiting joins this turn; a transport error after them
                    // ends the stream once they are answered.
                    let mut batch = vec![first];
                    let mut broken = None;
                    while let Ok(m) = frames_rx.try_recv() {
                        match m {
                            Ok(f) => batch.push(f),
                            Err(st) => {
                                broken = Some(st);
                                break;
                            }
                        }
                    }
                    let Some(s) = session.take() else { break };
                    let answers = match run_frames(&state, s, batch).await {
                        Ok((s, answers)) => {
                            session = Some(s);
                            answers
                        }
                        Err(st) => {
                            end_stream(&tx, st);
                            break;
                        }
                    };
                    let mut open = true;
                    for a in answers {
                        state.metrics.requests.with_label_values(&["Track", "Ok"]).inc();
                        if !send_answer(&tx, Ok(a), send_timeout, &state.metrics).await {
                            open = false;
                            break;
                        }
                    }
                    if let Some(st) = broken.filter(|_| open) {
                        end_stream(&tx, transport_status(st, &state));
                        break;
                    }
                    if !open {
                        break;
                    }
                }
                reader.abort();
                drop(session);
                state.metrics.sessions.dec();
                tracing::debug!("stream ended");
            }
            .instrument(info_span!("session", client = %client, session = next_session_id())),
        );
        Ok(with_replica(
            &state,
            Box::pin(ReceiverStream::new(rx)) as TrackStream,
        ))
    }

    async fn predict(
        &self,
        req: Request<api::PredictRequest>,
    ) -> Result<Response<api::PredictResponse>, Status> {
        let client = client_of(&req);
        let state = self.state.clone();
        let req = req.into_inner();
        let code = |c: &str| {
            state
                .metrics
                .requests
                .with_label_values(&["Predict", c])
                .inc()
        };
        let Some((last, history)) = req.history.split_last() else {
            code("InvalidArgument");
            return Err(Status::invalid_argument(
                "history is empty: send the track's recent poses",
            ));
        };
        if let Some(m) = bad_time(last.t) {
            code("InvalidArgument");
            return Err(Status::invalid_argument(format!(
                "history[{}].t {m}",
                history.len()
            )));
        }
        // The same path as a Track stream's first frame with a re-warm history.
        let frame = api::TrackRequest {
            options: req.options,
            stamp: last.t,
            poses: vec![api::Observation {
                track_id: req.track_id.clone(),
                x: last.x,
                y: last.y,
                yaw: last.yaw,
                history: history.to_vec(),
            }],
            ended_track_ids: Vec::new(),
            frame_id: String::new(),
        };
        // Bounded, and checked before it waits for the model: a flood of Predicts is refused at
        // once rather than queued, and a bad one never takes an inference permit.
        let Ok(_permit) = state.predicts.clone().try_acquire_owned() else {
            code("ResourceExhausted");
            return Err(Status::resource_exhausted(format!(
                "limit limits.max_predicts_in_flight = {} reached: retry later",
                state.cfg.limits.max_predicts_in_flight
            )));
        };
        let session = Session::for_client(state.clone(), state.quotas.client(&client));
        if let Err(e) = session.check(&frame) {
            return Err(frame_status(e, code));
        }
        let (_, mut answers) =
            run_frames(&state, session, vec![(tokio::time::Instant::now(), frame)]).await?;
        let Some(resp) = answers.pop() else {
            code("Internal");
            return Err(Status::internal("no answer"));
        };
        if let Some(e) = resp.frame_error {
            return Err(frame_status(e, code));
        }
        match resp.results.into_iter().next().and_then(|r| r.result) {
            Some(api::track_result::Result::Prediction(p)) => {
                code("Ok");
                Ok(with_replica(
                    &state,
                    api::PredictResponse {
                        prediction: Some(p),
                    },
                ))
            }
            Some(api::track_result::Result::Error(e)) => {
                let internal = e.code == api::error::Code::Internal as i32;
                code(if internal {
                    "Internal"
                } else {
                    "InvalidArgument"
                });
                Err(if internal {
                    Status::internal(e.message)
                } else {
                    Status::invalid_argument(e.message)
                })
            }
            None => {
                code("Internal");
                Err(Status::internal("no result"))
            }
        }
    }

    async fn get_model_info(
        &self,
        _req: Request<api::GetModelInfoRequest>,
    ) -> Result<Response<api::GetModelInfoResponse>, Status> {
        let s = &self.state;
        s.metrics
            .requests
            .with_label_values(&["GetModelInfo", "Ok"])
            .inc();
        let models = s
            .registry
            .all()
            .map(|m| {
                let meta = m.meta();
                let v = &meta.validation;
                let mut validation = std::collections::HashMap::new();
                validation.insert("ade".to_string(), v.ade);
                validation.insert("fde".to_string(), v.fde);
                for (k, x) in [
                    ("aede_deg", v.aede_deg),
                    ("coverage_1sigma", v.coverage_1sigma),
                    ("coverage_2sigma", v.coverage_2sigma),
                ] {
                    if let Some(x) = x {
                        validation.insert(k.to_string(), x);
                    }
                }
                api::ModelInfo {
                    name: m.name.clone(),
                    dt: meta.dt,
                    variant: meta.features.variant.name().into(),
                    position_mode: meta.features.position_mode.name().into(),
                    max_horizon_steps: s.cfg.limits.max_horizon_steps as u32,
                    features: meta
                        .features
                        .names()
                        .into_iter()
                        .map(String::from)
                        .collect(),
                    feature_spec_version: meta.features.version,
                    trained_horizon_steps: meta.trained_horizon as u32,
                    layers: meta.layers as u32,
                    hidden: meta.hidden as u32,
                    validation,
                    sigma_scale: meta.sigma_scale,
                    data: meta.data.clone(),
                    split: meta.split.clone(),
                    utc_offset_s: meta.features.utc_offset_s,
                    base_window: meta.features.base_window as u32,
                    min_history: meta.features.min_history() as u32,
                    base_gate: meta.features.base_gate,
                }
            })
            .collect();
        Ok(with_replica(
            s,
            api::GetModelInfoResponse {
                models,
                default_model: s.registry.default_name().into(),
                replica: s.replica.clone(),
            },
        ))
    }
}
