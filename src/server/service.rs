//! The gRPC handlers: thin, over sessions; frames run on blocking threads, their steps on the
//! cores' fair scheduler, never on tokio's workers.

use std::pin::Pin;
use std::sync::Arc;

use tokio_stream::Stream;
use tokio_stream::wrappers::ReceiverStream;
use tonic::{Request, Response, Status, Streaming};
use tracing::Instrument;

use super::error::Error;
use super::session::Session;
use super::state::AppState;
use super::stream;
use super::validate::predict_as_frame;
use tpose_api as api;

/// The `tpose.v1.Predictor` service.
#[derive(Debug, Clone)]
pub struct PredictorService {
    pub state: Arc<AppState>,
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

/// Counts a refusal of `rpc` by its code and answers it: the one place an [`Error`] becomes a
/// status ([`From<Error> for Status`]).
fn refuse(state: &AppState, rpc: &str, e: Error) -> Status {
    count(state, rpc, e.code_name());
    e.into()
}

fn count(state: &AppState, rpc: &str, code: &str) {
    state.metrics.requests.with_label_values(&[rpc, code]).inc();
}

/// A frame's (or a track's) in-band error as the error a unary call answers with: a limit or
/// quota is exhausted, a fault of the model's is internal, the rest the client's argument.
fn in_band(e: api::Error) -> Error {
    match api::error::Code::try_from(e.code) {
        Ok(api::error::Code::LimitExceeded) => Error::Exhausted(e.message),
        Ok(api::error::Code::Internal) => Error::Internal(e.message),
        _ => Error::InvalidArgument(e.message),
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
        let usage = state.admission.quotas.client(&client);
        let refused = |m: String| refuse(&state, "Track", Error::Exhausted(m));
        let quota_guard = usage.open_session().map_err(refused)?;
        let permit = state
            .admission
            .sessions
            .clone()
            .try_acquire_owned()
            .map_err(|_| {
                refused(format!(
                    "limit max_sessions = {} reached: no more Track streams",
                    state.cfg.limits.max_sessions
                ))
            })?;
        let rx = stream::open(
            state.clone(),
            req.into_inner(),
            (permit, quota_guard),
            usage,
            &client,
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
        let refused = |e: Error| refuse(&state, "Predict", e);
        let frame = predict_as_frame(req).map_err(|m| refused(Error::InvalidArgument(m)))?;
        // Bounded, and checked before it waits for the model: a flood of Predicts is refused at
        // once rather than queued, and a bad one never takes an inference permit.
        let Ok(_permit) = state.admission.predicts.clone().try_acquire_owned() else {
            return Err(refused(Error::Exhausted(format!(
                "limit limits.max_predicts_in_flight = {} reached: retry later",
                state.cfg.limits.max_predicts_in_flight
            ))));
        };
        let session = Session::for_client(state.clone(), state.admission.quotas.client(&client));
        session.check(&frame).map_err(|e| refused(in_band(e)))?;
        // Its log lines name the client, as a stream's do.
        let (_, mut answers) =
            stream::run_frames(&state, session, vec![(tokio::time::Instant::now(), frame)])
                .instrument(tracing::info_span!("predict", client = %client))
                .await?;
        let Some(resp) = answers.pop() else {
            return Err(refused(Error::Internal("no answer".into())));
        };
        if let Some(e) = resp.frame_error {
            return Err(refused(in_band(e)));
        }
        match resp.results.into_iter().next().and_then(|r| r.result) {
            Some(api::track_result::Result::Prediction(p)) => {
                count(&state, "Predict", "Ok");
                Ok(with_replica(
                    &state,
                    api::PredictResponse {
                        prediction: Some(p),
                    },
                ))
            }
            Some(api::track_result::Result::Error(e)) => Err(refused(in_band(e))),
            None => Err(refused(Error::Internal("no result".into()))),
        }
    }

    async fn get_model_info(
        &self,
        req: Request<api::GetModelInfoRequest>,
    ) -> Result<Response<api::GetModelInfoResponse>, Status> {
        let s = &self.state;
        count(s, "GetModelInfo", "Ok");
        let registry = s.registry();
        // A client sees its own scope's online state; an admin client (authentication on)
        // every scope's.
        let client = client_of(&req);
        let admin = !s.admission.tokens.is_empty() && s.cfg.auth.admin_clients.contains(&client);
        let online = s.online.as_ref().map(|o| {
            let scope = o.scope_of(&client);
            o.snapshot((!admin).then_some(&*scope))
        });
        let models = registry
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
                    version: m.version.to_string(),
                    loaded_at_unix_s: m
                        .loaded_at
                        .duration_since(std::time::UNIX_EPOCH)
                        .map_or(0.0, |d| d.as_secs_f64()),
                    path: m
                        .path
                        .as_ref()
                        .map(|p| p.display().to_string())
                        .unwrap_or_default(),
                    online: online
                        .as_ref()
                        .map(|snap| super::online::info_cells(snap, &m.version))
                        .unwrap_or_default(),
                    shadow: s.shadow.as_ref().and_then(|sh| sh.info(&m.name)),
                }
            })
            .collect();
        Ok(with_replica(
            s,
            api::GetModelInfoResponse {
                models,
                default_model: registry.default_name().into(),
                replica: s.replica.clone(),
            },
        ))
    }

    async fn reload_models(
        &self,
        req: Request<api::ReloadModelsRequest>,
    ) -> Result<Response<api::ReloadModelsResponse>, Status> {
        let s = self.state.clone();
        let refused = |e: Error| refuse(&s, "ReloadModels", e);
        admin_allowed(&s, &req).map_err(|m| refused(Error::PermissionDenied(m)))?;
        let client = client_of(&req);
        let worker = s.clone();
        let report =
            tokio::task::spawn_blocking(move || worker.reload_models(&format!("rpc by {client}")))
                .await
                .map_err(|e| refused(Error::Internal(format!("the reload failed: {e}"))))?;
        count(&s, "ReloadModels", "Ok");
        Ok(with_replica(
            &s,
            api::ReloadModelsResponse {
                models: report
                    .into_iter()
                    .map(|r| api::ModelReload {
                        model: r.model,
                        result: r.outcome.name().into(),
                        version: r.version,
                        message: r.message,
                    })
                    .collect(),
            },
        ))
    }
}

/// Whether the caller may reload models: a client of `auth.admin_clients` when clients are
/// configured, else a caller on loopback.
fn admin_allowed<T>(state: &AppState, req: &Request<T>) -> Result<(), String> {
    if !state.admission.tokens.is_empty() {
        let client = client_of(req);
        return if state.cfg.auth.admin_clients.contains(&client) {
            Ok(())
        } else {
            Err(format!(
                "client `{client}` may not reload models: only those of auth.admin_clients"
            ))
        };
    }
    match req.remote_addr() {
        Some(a) if a.ip().is_loopback() => Ok(()),
        a => Err(format!(
            "with no client identity configured, models are reloaded from loopback only \
             (this call came from {})",
            a.map_or_else(|| "an unknown address".to_string(), |a| a.ip().to_string())
        )),
    }
}
