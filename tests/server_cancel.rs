//! Work that nobody waits for any more stops at the next model step: a frame of a stream whose
//! client went away, and a frame still in the model when the shutdown grace is over — against
//! a real server on a real port through the generated tonic client.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tpose::server::config::ServerConfig;
use tpose_api as api;
use tpose_core::pose::Pose;

use common::eventually;
use common::server::*;

/// One inference thread and room for a frame of several seconds of work.
fn slow_config() -> ServerConfig {
    let mut cfg = config();
    cfg.inference_threads = 1;
    cfg.limits.max_rows_per_frame = 1 << 24;
    cfg.limits.max_response_bytes = 64 << 20;
    cfg.limits.max_message_bytes = 64 << 20;
    cfg.quotas.default.rows_per_s = 1e9;
    cfg
}

/// A frame of 1000 people re-warmed from 8 poses each, 100 samples × 50 steps: 5 M rows of
/// rollout, seconds of one core.
fn heavy_frame() -> api::TrackRequest {
    let pose = |i: usize, k: usize| Pose::new(0.4 * k as f64, 0.5 * k as f64, i as f64, 0.0);
    let poses = (0..1000)
        .map(|i| {
            let mut o = obs(&format!("p{i}"), &pose(i, 8));
            o.history = timed(&(0..8).map(|j| pose(i, j)).collect::<Vec<_>>());
            o
        })
        .collect();
    let mut f = frame(3.2, poses, None);
    f.options = Some(api::PredictionOptions {
        horizon_steps: Some(50),
        samples: Some(100),
        ..Default::default()
    });
    f
}

/// Opens a Track stream and sends the heavy frame; returns what keeps the stream open.
async fn send_heavy(
    server: &Server,
) -> (
    mpsc::Sender<api::TrackRequest>,
    tonic::Streaming<api::TrackResponse>,
) {
    let (tx, rx) = mpsc::channel::<api::TrackRequest>(2);
    let _ = tx.send(heavy_frame()).await;
    let resp = server
        .client()
        .await
        .track(ReceiverStream::new(rx))
        .await
        .unwrap();
    (tx, resp.into_inner())
}

/// Until the frame is in the model (its steps have begun).
async fn in_the_model(server: &Server) -> bool {
    let m = server.state.clone();
    eventually(10.0, || m.metrics.batch_size.get_sample_count() > 0).await
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_frame_of_a_client_that_left_stops_at_its_next_step() {
    let server = start(slow_config()).await;
    let (tx, answers) = send_heavy(&server).await;
    assert!(
        in_the_model(&server).await,
        "the frame never reached the model"
    );
    let started = Instant::now();
    drop(answers);
    drop(tx);
    let m = server.state.clone();
    assert!(
        eventually(10.0, || m.metrics.frames_cancelled.get() == 1).await,
        "the frame of the stream that ended was not cancelled"
    );
    let cancelled_after = started.elapsed();
    // The core is free again: a Predict is answered while the cancelled frame would still run.
    let mut c = server.client().await;
    let walk: Vec<Pose> = (0..8)
        .map(|k| Pose::new(0.4 * k as f64, 0.5 * k as f64, 0.0, 0.0))
        .collect();
    let r = c
        .predict(api::PredictRequest {
            track_id: "w".into(),
            history: timed(&walk),
            ..Default::default()
        })
        .await;
    assert!(r.is_ok(), "{r:?}");
    assert!(eventually(5.0, || m.metrics.sessions.get() == 0).await);
    assert!(eventually(5.0, || m.metrics.tracks.get() == 0).await);
    eprintln!("cancelled {cancelled_after:?} after the client left");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_frame_in_the_model_when_the_grace_ends_is_cancelled_and_the_server_stops() {
    let mut cfg = slow_config();
    cfg.shutdown_grace_s = 0.3;
    let server = start(cfg).await;
    let (_tx, _answers) = send_heavy(&server).await;
    assert!(
        in_the_model(&server).await,
        "the frame never reached the model"
    );
    let m = server.state.clone();
    let t0 = Instant::now();
    // `stop` asserts that serve returned Ok.
    server.stop().await;
    let stopped = t0.elapsed();
    assert!(
        eventually(5.0, || m.metrics.frames_cancelled.get() == 1).await,
        "the frame still in the model after the grace was not cancelled"
    );
    assert!(
        stopped < Duration::from_secs(3),
        "the server took {stopped:?} to stop with a 0.3 s grace"
    );
}
