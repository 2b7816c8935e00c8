//! One Track stream's life: its frames read off the transport as they arrive into a bounded
//! queue, its session's turns (every waiting frame taken in, the newest predicted) on an
//! inference thread, its answers sent with a timeout, and the statuses that end it (idle, a
//! client that stopped reading, shutdown, a broken transport).

use std::sync::Arc;
use std::time::Duration;

use tokio::sync::{OwnedSemaphorePermit, mpsc};
use tonic::{Status, Streaming};
use tracing::{Instrument, info_span};

use super::error::Error;
use super::quota::{ClientUsage, SessionGuard};
use super::session::Session;
use super::state::AppState;
use tpose_api as api;

/// The longest wait the stream's timers take (a configured wait of centuries must not overflow
/// the clock).
const LONGEST_WAIT: Duration = Duration::from_secs(365 * 86_400);

/// What an open stream holds until it ends: its server-wide session permit and its client's.
pub(super) type Held = (OwnedSemaphorePermit, SessionGuard);

/// The answers of a stream, as its response body reads them.
pub(super) type Answers = mpsc::Receiver<Result<api::TrackResponse, Status>>;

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

/// A frame as it came off the transport, with when it came.
pub(super) type Arrived = (tokio::time::Instant, api::TrackRequest);

/// Runs a session's waiting frames, oldest first, on one blocking thread under one of its
/// client's `frames_in_flight` permits (each part of a step then waits for the client's turn on
/// a core): every frame's poses are taken in, only the newest is predicted (the older ones are
/// answered `SKIPPED`). Gives the session back.
pub(super) async fn run_frames(
    state: &Arc<AppState>,
    mut session: Session,
    frames: Vec<Arrived>,
) -> Result<(Session, Vec<api::TrackResponse>), Status> {
    let permit = session
        .client()
        .frames
        .clone()
        .acquire_owned()
        .await
        .map_err(|_| Error::Unavailable("server shutting down".into()))?;
    // Dropped before it is done (its caller gone), the frame stops at its next part.
    let cancel_if_dropped = session.cancel_token().clone().drop_guard();
    let now = tokio::time::Instant::now();
    let n: usize = frames.iter().map(|(_, f)| f.poses.len()).sum();
    let span = info_span!("frames", frames = frames.len(), tracks = n);
    let metrics = state.metrics.clone();
    let done = tokio::task::spawn_blocking(move || {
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
    .map_err(|e| Error::Internal(format!("frame task failed: {e}")).into());
    cancel_if_dropped.disarm();
    done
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
                Error::DeadlineExceeded(format!(
                    "answers not read for send_timeout_s = {} s: stream ended",
                    timeout.as_secs_f64()
                ))
                .into(),
            );
            false
        }
    }
}

/// `after` from now, [`LONGEST_WAIT`] at most.
fn deadline(after: Duration) -> tokio::time::Instant {
    tokio::time::Instant::now() + after.min(LONGEST_WAIT)
}

/// A decoding error of an inbound message, with an over-size one named as the limit it hit.
fn transport_status(st: Status, state: &AppState) -> Status {
    if st.code() == tonic::Code::OutOfRange && st.message().contains("message length too large") {
        let limit = state.cfg.limits.max_message_bytes;
        Error::Exhausted(format!(
            "{}: limit limits.max_message_bytes = {limit}",
            st.message()
        ))
        .into()
    } else {
        st
    }
}

/// Runs the stream of `inbound` for `client` until it ends; returns its answers.
pub(super) fn open(
    state: Arc<AppState>,
    mut inbound: Streaming<api::TrackRequest>,
    held: Held,
    usage: Arc<ClientUsage>,
    client: &str,
) -> Answers {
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
            let _held = held;
            state.metrics.sessions.inc();
            let idle = Duration::from_secs_f64(state.cfg.session_idle_s);
            let send_timeout = Duration::from_secs_f64(state.cfg.send_timeout_s);
            // Idle tracks are freed on this tick, not only when the next frame comes.
            let every = Duration::from_secs_f64(state.cfg.track_ttl_s / 2.0);
            let mut sweep = tokio::time::interval(every.min(LONGEST_WAIT));
            sweep.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
            let mut idle_until = deadline(idle);
            let mut session = Some(Session::for_client(state.clone(), usage));
            loop {
                let msg = tokio::select! {
                    biased;
                    _ = state.stop.shutdown.cancelled() => {
                        end_stream(&tx, Error::Unavailable("server shutting down: reconnect and re-warm".into()).into());
                        break;
                    }
                    _ = tokio::time::sleep_until(idle_until) => {
                        state.metrics.streams_ended.with_label_values(&["idle"]).inc();
                        end_stream(&tx, Error::DeadlineExceeded(format!(
                            "no frame for session_idle_s = {} s: stream ended; its tracks are freed",
                            idle.as_secs_f64()
                        )).into());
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
                // A client that is gone drops its turn: the frame stops at its next part.
                let done = tokio::select! {
                    r = run_frames(&state, s, batch) => r,
                    _ = tx.closed() => {
                        state.metrics.streams_ended.with_label_values(&["client_gone"]).inc();
                        tracing::info!("client gone: its frame in the model is cancelled");
                        break;
                    }
                };
                let answers = match done {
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
        .instrument(info_span!("session", client, session = next_session_id())),
    );
    rx
}
