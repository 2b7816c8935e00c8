//! The gRPC handlers: thin, over sessions; frames run on blocking threads under an inference
//! permit, never on tokio's workers.

use std::pin::Pin;
use std::sync::Arc;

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

fn with_replica<T>(state: &AppState, msg: T) -> Response<T> {
    let mut r = Response::new(msg);
    if let Ok(v) = state.replica.parse() {
        r.metadata_mut().insert("x-tpose-replica", v);
    }
    r
}

/// Runs one frame of a session on a blocking thread; gives the session back.
async fn run_frame(
    state: &Arc<AppState>,
    mut session: Session,
    frame: api::TrackRequest,
) -> Result<(Session, api::TrackResponse), Status> {
    let permit = state
        .inference
        .clone()
        .acquire_owned()
        .await
        .map_err(|_| Status::unavailable("server shutting down"))?;
    let now = tokio::time::Instant::now();
    let n = frame.poses.len();
    let span = info_span!("frame", tracks = n, frame_id = %frame.frame_id);
    let metrics = state.metrics.clone();
    tokio::task::spawn_blocking(move || {
        let _permit = permit;
        let _g = span.enter();
        let t = std::time::Instant::now();
        let resp = session.process(frame, now);
        let secs = t.elapsed().as_secs_f64();
        metrics.frame_seconds.observe(secs);
        tracing::debug!(inference_ms = secs * 1e3, "frame answered");
        (session, resp)
    })
    .await
    .map_err(|e| Status::internal(format!("frame task failed: {e}")))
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
        let state = self.state.clone();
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
        let (tx, rx) = mpsc::channel(8);
        let task_state = state.clone();
        tokio::spawn(
            async move {
                let state = task_state;
                let _permit = permit;
                state.metrics.sessions.inc();
                let mut session = Some(Session::new(state.clone()));
                loop {
                    let msg = tokio::select! {
                        biased;
                        _ = state.shutdown.cancelled() => {
                            let _ = tx.send(Err(Status::unavailable("server shutting down: reconnect and re-warm"))).await;
                            break;
                        }
                        m = inbound.message() => m,
                    };
                    match msg {
                        Ok(Some(frame)) => {
                            let Some(s) = session.take() else { break };
                            match run_frame(&state, s, frame).await {
                                Ok((s, resp)) => {
                                    session = Some(s);
                                    state.metrics.requests.with_label_values(&["Track", "Ok"]).inc();
                                    if tx.send(Ok(resp)).await.is_err() {
                                        break;
                                    }
                                }
                                Err(st) => {
                                    let _ = tx.send(Err(st)).await;
                                    break;
                                }
                            }
                        }
                        Ok(None) => break,
                        // A message the transport could not take (too large, malformed): say
                        // why, then end the stream (its framing is lost).
                        Err(st) => {
                            let _ = tx.send(Err(transport_status(st, &state))).await;
                            break;
                        }
                    }
                }
                drop(session);
                state.metrics.sessions.dec();
            }
            .in_current_span(),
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
        let (_, resp) = run_frame(&state, Session::new(state.clone()), frame).await?;
        if let Some(e) = resp.frame_error {
            code("InvalidArgument");
            return Err(Status::invalid_argument(e.message));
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
