//! The gRPC prediction service: `serve(listener, state, shutdown)` runs `tpose.v1.Predictor`,
//! `grpc.health.v1` and reflection (v1 and v1alpha) on a bound listener until `shutdown`
//! resolves, then drains: health NOT_SERVING, streams end with UNAVAILABLE after their in-flight
//! frame, and the server stops within the grace period.

pub mod accuracy;
pub mod answer;
pub mod auth;
pub mod batch;
pub mod builtin;
pub mod config;
pub mod error;
mod http;
pub mod live_view;
pub mod metrics;
pub mod online;
pub mod options;
pub mod process;
pub mod quota;
pub mod registry;
pub mod reload;
pub mod schedule;
pub mod service;
pub mod session;
pub mod shadow;
pub mod state;
mod stream;
pub mod tls;
pub mod track;
pub mod validate;

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use tokio::net::TcpListener;
use tonic::codec::CompressionEncoding;

use error::{Error, Result};
use state::AppState;
use tpose_api as api;

/// HTTP/2 connection window (bytes). h2 ends a whole connection (GOAWAY "too_many_data_frames")
/// when too many small DATA frames sit received but unread, a budget that grows with this
/// window: a proxy multiplexing many robots' streams, or a robot flushing a backlog, must not
/// reach it. Streams keep hyper's window; the sessions read their frames as they arrive.
pub const HTTP2_CONNECTION_WINDOW: u32 = 16 << 20;

/// The service name health reports on (besides the overall "").
pub const SERVICE_NAME: &str = "tpose.v1.Predictor";

/// Sets the overall status and the Predictor service's status together, and the HTTP port's
/// `/healthz` and `tpose_serving` with them.
async fn set_health(
    h: &tonic_health::server::HealthReporter,
    metrics: &metrics::Metrics,
    status: tonic_health::ServingStatus,
) {
    h.set_service_status("", status).await;
    h.set_service_status(SERVICE_NAME, status).await;
    metrics
        .serving
        .set(i64::from(status == tonic_health::ServingStatus::Serving));
}

/// Runs `job` on a blocking thread every `period` (the first one period after the start) until
/// shutdown (aborted with the HTTP port when `serve` returns): the model files' watch, the
/// online state's saves.
async fn every(state: Arc<AppState>, period: Duration, job: fn(&AppState)) {
    let mut tick = tokio::time::interval(period);
    tick.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
    tick.tick().await;
    loop {
        tokio::select! {
            _ = tick.tick() => {}
            _ = state.stop.shutdown.cancelled() => return,
        }
        let s = state.clone();
        let _ = tokio::task::spawn_blocking(move || job(&s)).await;
    }
}

/// Saves the online state, if it is kept (blocking); a failure is logged, the server goes on.
fn save_online(state: &AppState) {
    if let Some(Err(e)) = state.online.as_ref().map(|o| o.save()) {
        tracing::warn!(error = %e, "online state not saved");
    }
}

/// Reloads the model files at every SIGHUP, until shutdown (the binary runs it).
#[cfg(unix)]
pub async fn reload_on_sighup(state: Arc<AppState>) {
    use tokio::signal::unix::{SignalKind, signal};
    let mut hup = match signal(SignalKind::hangup()) {
        Ok(h) => h,
        Err(e) => {
            tracing::warn!(error = %e, "no SIGHUP handler: reload with ReloadModels");
            return;
        }
    };
    loop {
        tokio::select! {
            r = hup.recv() => if r.is_none() { return },
            _ = state.stop.shutdown.cancelled() => return,
        }
        let s = state.clone();
        let _ = tokio::task::spawn_blocking(move || s.reload_models("SIGHUP")).await;
    }
}

/// The predictor service, answering in gzip clients that accept it when `on`.
fn compression<T: api::predictor_server::Predictor>(
    svc: api::predictor_server::PredictorServer<T>,
    on: bool,
) -> api::predictor_server::PredictorServer<T> {
    if on {
        svc.send_compressed(CompressionEncoding::Gzip)
    } else {
        svc
    }
}

/// Serves until `shutdown` resolves; see the module documentation.
pub async fn serve(
    listener: TcpListener,
    state: Arc<AppState>,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<()> {
    let (health, health_service) = tonic_health::server::health_reporter();
    set_health(
        &health,
        &state.metrics,
        tonic_health::ServingStatus::NotServing,
    )
    .await;
    let refl = |e: tonic_reflection::server::Error| Error::Internal(format!("reflection: {e}"));
    let reflection_v1 = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(api::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1()
        .map_err(refl)?;
    let reflection_v1alpha = tonic_reflection::server::Builder::configure()
        .register_encoded_file_descriptor_set(api::FILE_DESCRIPTOR_SET)
        .register_encoded_file_descriptor_set(tonic_health::pb::FILE_DESCRIPTOR_SET)
        .build_v1alpha()
        .map_err(refl)?;
    // Warm-up: one prediction through every model before reporting SERVING, from as many poses
    // as its first prediction needs.
    for m in state.registry().all() {
        m.test_step()
            .map_err(|e| Error::Internal(format!("model {}: warm-up step: {e}", m.name)))?;
    }
    // Tests bind the gRPC port themselves; the HTTP port comes from the configuration. It is
    // aborted when `serve` returns, so that a server that stopped answers no probe as alive.
    let mut http_port = tokio::task::JoinSet::new();
    if !state.cfg.metrics_listen.is_empty() {
        let l = TcpListener::bind(&state.cfg.metrics_listen)
            .await
            .map_err(|source| Error::Bind {
                what: "metrics_listen",
                addr: state.cfg.metrics_listen.clone(),
                source,
            })?;
        http_port.spawn(http::serve_http(l, state.metrics.clone()));
    }
    // Bound before SERVING, so that a port in use fails the start, not a later viewer.
    let live = match &state.live {
        Some(v) => Some(
            v.start(
                &state.replica,
                state.admission.tokens.clone(),
                state.cfg.auth.admin_clients.clone(),
            )
            .await?,
        ),
        None => None,
    };
    set_health(
        &health,
        &state.metrics,
        tonic_health::ServingStatus::Serving,
    )
    .await;
    tracing::info!(addr = ?listener.local_addr().ok(), replica = %state.replica, "serving");
    if state.cfg.models_watch_s > 0.0 {
        let period = Duration::from_secs_f64(state.cfg.models_watch_s);
        http_port.spawn(every(state.clone(), period, |s| {
            s.reload_models("watch");
        }));
    }
    if state.cfg.online.state_file.is_some() && state.online.is_some() {
        let period = Duration::from_secs_f64(state.cfg.online.save_interval_s);
        http_port.spawn(every(state.clone(), period, save_online));
    }

    let svc = service::PredictorService {
        state: state.clone(),
    };
    let token = state.stop.shutdown.clone();
    let grace = Duration::from_secs_f64(state.cfg.shutdown_grace_s);
    let drain_health = health.clone();
    let drain_metrics = state.metrics.clone();
    let signal = async move {
        shutdown.await;
        tracing::info!("shutting down: draining");
        set_health(
            &drain_health,
            &drain_metrics,
            tonic_health::ServingStatus::NotServing,
        )
        .await;
        token.cancel();
    };
    let max_message = state.cfg.limits.max_message_bytes;
    // Everything but health is behind the tokens (when there are any).
    let auth = auth::Authenticate {
        tokens: state.admission.tokens.clone(),
    };
    let intercepted = |s| tonic::service::interceptor::InterceptedService::new(s, auth.clone());
    let reflection = state.cfg.auth.reflection;
    let server = state
        .cfg
        .tls
        .apply(tonic::transport::Server::builder())?
        .http2_keepalive_interval(Some(Duration::from_secs(30)))
        .initial_connection_window_size(Some(HTTP2_CONNECTION_WINDOW))
        .max_concurrent_streams(Some(state.cfg.limits.max_concurrent_streams))
        .add_service(health_service)
        .add_optional_service(reflection.then(|| {
            tonic::service::interceptor::InterceptedService::new(reflection_v1, auth.clone())
        }))
        .add_optional_service(reflection.then(|| {
            tonic::service::interceptor::InterceptedService::new(reflection_v1alpha, auth.clone())
        }))
        .add_service(intercepted(
            // Clients that compress their frames (grpcio's `compression=Gzip`, grpc-go's
            // `UseCompressor(gzip)`) are understood; answers go out compressed only where the
            // configuration asks for it, since the client's offer alone would cost every stream
            // the server's CPU.
            compression(
                api::predictor_server::PredictorServer::new(svc)
                    .max_decoding_message_size(max_message)
                    .accept_compressed(CompressionEncoding::Gzip),
                state.cfg.compress_answers,
            ),
        ))
        // Without TCP_NODELAY a small answer waits for the client's delayed ACK: 40 ms tails.
        .serve_with_incoming_shutdown(
            tonic::transport::server::TcpIncoming::from(listener).with_nodelay(Some(true)),
            signal,
        );
    let cancelled = state.stop.shutdown.clone();
    tokio::pin!(server);
    let served = tokio::select! {
        r = &mut server => r.map_err(Error::Transport),
        _ = async { cancelled.cancelled().await; tokio::time::sleep(grace).await } => {
            tracing::warn!("grace period over: stopping with streams still open");
            // What is still in the model stops at its next part.
            state.stop.abandon.cancel();
            Ok(())
        }
    };
    drop(live);
    let s = state.clone();
    let _ = tokio::task::spawn_blocking(move || save_online(&s)).await;
    // The log's queued frames are written and its file closed with its summary.
    if state.log.is_some() {
        let s = state.clone();
        let _ = tokio::task::spawn_blocking(move || {
            if let Some(log) = &s.log {
                log.close();
            }
        })
        .await;
    }
    served
}
