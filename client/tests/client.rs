//! The client library against a real server on a real port: a Tracker that outlives a server
//! restart and re-warms its tracks from only the poses the server took in, and a connection
//! with TLS and a bearer token.
// Tests may unwrap: a panic is how a test fails.
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::sync::Arc;

use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tpose::server::auth::{ClientToken, sha256_hex};
use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_client::api::{self, track_result::Result as R};
use tpose_client::{Client, ClientConfig, Error, Tracker};
use tpose_core::data::{LoadOptions, load};

type Serving = (oneshot::Sender<()>, tokio::task::JoinHandle<()>);

/// A server on `listener` with the shipped models (the online correction off: the test
/// compares a re-warmed answer with the model's own to the same history).
fn serve(listener: TcpListener, mut cfg: ServerConfig) -> Serving {
    cfg.metrics_listen = String::new();
    cfg.online.enabled = false;
    let registry = Registry::load(&cfg).unwrap();
    let state: Arc<AppState> = AppState::new(cfg, registry).unwrap();
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(async move {
        let r = tpose::server::serve(listener, state, async move {
            let _ = rx.await;
        })
        .await;
        assert!(r.is_ok(), "serve: {r:?}");
    });
    (tx, task)
}

async fn stop((tx, task): Serving) {
    let _ = tx.send(());
    task.await.unwrap();
}

fn mean_options() -> api::PredictionOptions {
    api::PredictionOptions {
        horizon_steps: Some(12),
        mode: api::RolloutMode::Mean as i32,
        ..Default::default()
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_tracker_survives_a_server_restart_re_warming_only_accepted_poses() {
    // Three real zara1 test tracks, a frame per grid step (0.4 s).
    let dir = tpose_testkit::data_root().join("eth-ucy/zara1/test");
    let tracks: Vec<_> = load(&dir, None, &LoadOptions::default())
        .unwrap()
        .tracks
        .into_iter()
        .filter(|t| t.len() >= 32)
        .take(3)
        .collect();
    assert_eq!(tracks.len(), 3);
    let ids = ["a", "b", "c"];
    let frame = |k: usize, stamp: f64| api::TrackRequest {
        stamp,
        frame_id: k.to_string(),
        poses: tracks
            .iter()
            .zip(ids)
            .map(|(t, id)| api::Observation {
                track_id: id.into(),
                x: t.poses[k].x,
                y: t.poses[k].y,
                yaw: Some(t.poses[k].yaw),
                ..Default::default()
            })
            .collect(),
        ..Default::default()
    };
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let first = serve(listener, ServerConfig::default());
    let mut tracker = Tracker::new(
        ClientConfig::new(format!("http://{addr}")),
        mean_options(),
        40,
    );
    // What "a" had accepted: every pose but a NaN one (k = 12) and those of a frame whose
    // stamp repeats the last (after k = 20).
    let mut accepted = Vec::new();
    for k in 0..30 {
        let mut f = frame(k, 0.4 * k as f64);
        if k == 12 {
            f.poses[0].x = f64::NAN;
        }
        let a = tracker.send(f).await.unwrap();
        let r = &a.response.results[0];
        if k == 12 {
            assert!(
                matches!(&r.result, Some(R::Error(e)) if e.code == api::error::Code::InvalidPose as i32),
                "{r:?}"
            );
        } else {
            accepted.push(api::TimedPose {
                t: 0.4 * k as f64,
                x: tracks[0].poses[k].x,
                y: tracks[0].poses[k].y,
                yaw: Some(tracks[0].poses[k].yaw),
            });
        }
        if k == 20 {
            let repeat = tracker.send(frame(k + 1, 0.4 * k as f64)).await.unwrap();
            let refused = repeat.response.frame_error.is_some()
                || repeat
                    .response
                    .results
                    .iter()
                    .all(|r| matches!(&r.result, Some(R::Error(_))));
            assert!(
                refused,
                "a repeated stamp was served: {:?}",
                repeat.response
            );
        }
    }
    assert_eq!(tracker.rings().ring("a").count(), 29);

    // The server goes away; a new one comes up on the same port and knows none of the tracks.
    stop(first).await;
    let second = serve(
        TcpListener::bind(addr).await.unwrap(),
        ServerConfig::default(),
    );
    let mut answer = None;
    let mut failures = Vec::new();
    for _ in 0..20 {
        match tracker.send(frame(30, 12.0)).await {
            Ok(a) => {
                answer = Some(a);
                break;
            }
            Err(e) => {
                assert!(e.is_retryable(), "{e}");
                failures.push(e.to_string());
                tokio::time::sleep(std::time::Duration::from_millis(50)).await;
            }
        }
    }
    let answer = answer.unwrap_or_else(|| panic!("never served again: {failures:?}"));
    assert!(
        answer.new_stream && tracker.reconnects() >= 1,
        "{failures:?}"
    );
    // a: 30 frames less the NaN; b and c: all 30 (the repeated stamp was refused for all three).
    assert_eq!(answer.history, vec![29, 30, 30]);
    // Every track predicts at once, and "a"'s answer is the model's to its accepted poses
    // (the NaN and the repeated stamp re-sent would have restarted it cold).
    for r in &answer.response.results {
        assert!(matches!(&r.result, Some(R::Prediction(_))), "{r:?}");
    }
    accepted.push(api::TimedPose {
        t: 12.0,
        x: tracks[0].poses[30].x,
        y: tracks[0].poses[30].y,
        yaw: Some(tracks[0].poses[30].yaw),
    });
    let mut client = tracker.connect().await.unwrap().clone();
    let predicted = client
        .predict(api::PredictRequest {
            track_id: "a".into(),
            history: accepted,
            options: Some(mean_options()),
        })
        .await
        .unwrap()
        .prediction
        .unwrap();
    let Some(R::Prediction(rewarmed)) = &answer.response.results[0].result else {
        unreachable!()
    };
    assert_eq!(rewarmed.steps, predicted.steps);
    drop(tracker);
    stop(second).await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_and_a_token_connect_and_a_missing_token_is_refused() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    tpose_testkit::write_certificates(dir, &[("server", &["localhost", "127.0.0.1"])]);
    let path = |n: &str| dir.join(n).to_string_lossy().to_string();
    let mut cfg = ServerConfig::default();
    cfg.tls.cert = path("server.pem");
    cfg.tls.key = path("server-key.pem");
    cfg.auth.clients = vec![ClientToken {
        name: "robot-7".into(),
        sha256: sha256_hex("s3cret"),
    }];
    let listener = TcpListener::bind("127.0.0.1:0").await.unwrap();
    let port = listener.local_addr().unwrap().port();
    let server = serve(listener, cfg);
    let config = ClientConfig {
        tls_ca: Some(dir.join("ca.pem")),
        tls_domain: Some("localhost".into()),
        ..ClientConfig::new(format!("https://127.0.0.1:{port}"))
    };
    let request = api::PredictRequest {
        track_id: "w".into(),
        history: (0..4)
            .map(|k| api::TimedPose {
                t: 0.4 * f64::from(k),
                x: 0.5 * f64::from(k),
                ..Default::default()
            })
            .collect(),
        options: None,
    };
    let mut anonymous = Client::connect(&config).await.unwrap();
    match anonymous.predict(request.clone()).await {
        Err(Error::Status(s)) if s.code() == tonic::Code::Unauthenticated => {
            assert!(!Error::Status(s).is_retryable());
        }
        other => panic!("served without a token: {other:?}"),
    }
    let mut robot = Client::connect(&ClientConfig {
        token: Some("s3cret".into()),
        ..config.clone()
    })
    .await
    .unwrap();
    let p = robot.predict(request).await.unwrap();
    assert!(p.prediction.is_some_and(|p| !p.steps.is_empty()));
    // A CA for a plain address, and a plain client of a TLS port: clear errors, not a hang.
    let plain = ClientConfig {
        tls_ca: Some(dir.join("ca.pem")),
        ..ClientConfig::new(format!("http://127.0.0.1:{port}"))
    };
    assert!(matches!(Client::connect(&plain).await, Err(Error::Config(m)) if m.contains("https")));
    drop((anonymous, robot));
    stop(server).await;
}

/// The data's default folder holds from the folder cargo runs this crate's tests in, with no
/// `TPOSE_DATA` (the README's test command as a new user runs it).
#[test]
fn default_data_root_resolves_from_this_crates_folder() {
    tpose_testkit::assert_default_data_root();
}
