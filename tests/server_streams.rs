//! Streams that cannot wedge the server: idle streams ended and their permits freed, a client
//! that stops reading ended, a burst taken in whole with the newest frame predicted, many
//! bursting streams on one connection, and the per-frame work budget — against a real server on
//! a real port through the generated tonic client.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tpose_api::{self as api, error::Code, track_result::Result as R};
use tpose_core::pose::Pose;

use common::eventually;
use common::server::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn silent_streams_are_ended_and_a_new_client_is_admitted() {
    let mut cfg = config();
    cfg.limits.max_sessions = 4;
    cfg.session_idle_s = 0.5;
    let server = start(cfg).await;
    let c = server.client().await;
    // Four streams that open and never send: every session permit.
    let mut silent = Vec::new();
    for _ in 0..4 {
        let (tx, rx) = mpsc::channel::<api::TrackRequest>(1);
        let resp = c.clone().track(ReceiverStream::new(rx)).await.unwrap();
        silent.push((tx, resp.into_inner()));
    }
    assert!(eventually(2.0, || server.state.metrics.sessions.get() == 4).await);
    let refused = c
        .clone()
        .track(tokio_stream::iter(vec![frame(0.0, vec![], None)]))
        .await;
    let status = match refused {
        Err(st) => st,
        Ok(resp) => match resp.into_inner().next().await {
            Some(Err(st)) => st,
            other => panic!("a fifth session accepted: {other:?}"),
        },
    };
    assert_eq!(status.code(), tonic::Code::ResourceExhausted);
    // Each silent stream ends with a status that says why, without another frame.
    for (_tx, mut s) in silent.drain(..) {
        let end = tokio::time::timeout(Duration::from_secs(5), s.next()).await;
        match end {
            Ok(Some(Err(st))) => {
                assert_eq!(st.code(), tonic::Code::DeadlineExceeded, "{st:?}");
                assert!(st.message().contains("session_idle_s"), "{}", st.message());
            }
            other => panic!("silent stream not ended: {other:?}"),
        }
    }
    assert!(eventually(2.0, || server.state.metrics.sessions.get() == 0).await);
    let ended = server
        .state
        .metrics
        .streams_ended
        .with_label_values(&["idle"])
        .get();
    assert_eq!(ended, 4);
    // A new client gets a session and its answers.
    let tracks = zara1();
    let mut c2 = server.client().await;
    let frames = track_frames(
        "1",
        &tracks[0].poses[..3],
        opts(4, 5, api::RolloutMode::Sampled),
    );
    let answers = stream(&mut c2, frames).await;
    assert!(matches!(
        answers[2].results[0].result,
        Some(R::Prediction(_))
    ));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_that_stops_reading_is_ended_and_holds_nothing() {
    let mut cfg = config();
    cfg.send_timeout_s = 0.5;
    let server = start(cfg).await;
    let c = server.client().await;
    // 50 people re-warmed on the first frame, 100 samples returned: answers of about 2 MB,
    // which the client's windows stop taking after the first few.
    let people = 50usize;
    let pose = |i: usize, k: usize| Pose::new(0.4 * k as f64, 0.5 * k as f64, i as f64, 0.0);
    let (tx, rx) = mpsc::channel::<api::TrackRequest>(4);
    let resp = c.clone().track(ReceiverStream::new(rx)).await.unwrap();
    let _unread = resp.into_inner();
    let sender = tokio::spawn(async move {
        for k in 8..200 {
            let poses = (0..people)
                .map(|i| {
                    let mut o = obs(&format!("p{i}"), &pose(i, k));
                    if k == 8 {
                        o.history = timed(&(0..8).map(|j| pose(i, j)).collect::<Vec<_>>());
                    }
                    o
                })
                .collect();
            let mut f = frame(0.4 * k as f64, poses, None);
            if k == 8 {
                f.options = Some(api::PredictionOptions {
                    horizon_steps: Some(12),
                    samples: Some(100),
                    return_samples: Some(true),
                    ..Default::default()
                });
            }
            if tx.send(f).await.is_err() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
    });
    let m = server.state.clone();
    assert!(
        eventually(20.0, || m
            .metrics
            .streams_ended
            .with_label_values(&["send_timeout"])
            .get()
            == 1)
        .await,
        "the non-reading client's stream was not ended"
    );
    assert!(eventually(5.0, || m.metrics.sessions.get() == 0).await);
    assert!(eventually(5.0, || m.metrics.tracks.get() == 0).await);
    sender.abort();
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_burst_is_taken_in_whole_and_its_newest_frame_predicted() {
    let server = start(config()).await;
    let tracks = zara1();
    let track = tracks
        .iter()
        .find(|t| t.len() >= 30)
        .unwrap_or_else(|| panic!("no track of 30 poses"));
    // Heavy frames (100 samples × 50 steps each) sent all at once: the server falls behind.
    let frames = track_frames(
        "1",
        &track.poses[..30],
        opts(50, 100, api::RolloutMode::Sampled),
    );
    let mut c = server.client().await;
    let burst = burst(&mut c, frames.clone()).await;
    let stepwise = stream(&mut c, frames).await;
    let skipped = burst
        .iter()
        .filter(
            |a| matches!(&a.results[0].result, Some(R::Error(e)) if e.code == Code::Skipped as i32),
        )
        .count();
    assert!(
        skipped > 0,
        "no frame of a burst of 30 heavy frames was skipped"
    );
    // Every frame taken in without a rollout is counted (the first, still warming up, may be
    // one of them: its answer says WARMING_UP).
    let counted = server.state.metrics.frames_skipped.get() as usize;
    assert!(
        counted == skipped || counted == skipped + 1,
        "{counted} counted, {skipped} answered SKIPPED"
    );
    for (b, s) in burst.iter().zip(&stepwise) {
        assert_eq!(b.frame_id, s.frame_id, "answered in order");
    }
    // Every skipped frame's pose was taken in: the newest prediction is the one a client that
    // waited for every answer got (the same seed).
    let last = |a: &[api::TrackResponse]| prediction(&a[29].results[0]).steps.clone();
    assert_eq!(last(&burst), last(&stepwise));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn fifty_bursting_streams_on_one_connection_all_go_on() {
    let server = start(config()).await;
    // One channel is one HTTP/2 connection, as a proxy multiplexes many clients' streams.
    let c = server.client().await;
    let mut tasks = Vec::new();
    for s in 0..50 {
        let mut c = c.clone();
        tasks.push(tokio::spawn(async move {
            let frames: Vec<api::TrackRequest> = (0..500)
                .map(|k| {
                    let t = 0.1 * k as f64;
                    frame(
                        t,
                        vec![obs("a", &Pose::new(t, 0.3 * t, s as f64, 0.0))],
                        None,
                    )
                })
                .collect();
            burst(&mut c, frames).await
        }));
    }
    // 25 000 frames at once from one (anonymous) client are over its frames_per_s quota: the
    // frames past it are refused in-band, naming the quota; no stream ends.
    let mut predicted = 0;
    for t in tasks {
        let answers = t.await.unwrap_or_else(|e| panic!("a stream failed: {e}"));
        assert_eq!(answers.len(), 500);
        for a in &answers {
            if let Some(e) = &a.frame_error {
                assert_eq!(e.code, Code::LimitExceeded as i32, "{e:?}");
                assert!(e.message.contains("quota"), "{}", e.message);
            }
            predicted += a
                .results
                .iter()
                .filter(|r| matches!(r.result, Some(R::Prediction(_))))
                .count();
        }
    }
    assert!(predicted > 0, "no prediction at all");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_rows_budget_and_the_frame_id_limit_are_named() {
    let mut cfg = config();
    cfg.limits.max_rows_per_frame = 5_000;
    let server = start(cfg).await;
    let mut c = server.client().await;
    let at = |t: f64| -> Vec<api::Observation> {
        (0..10)
            .map(|i| obs(&format!("p{i}"), &Pose::new(t, t, i as f64, 0.0)))
            .collect()
    };
    // 10 tracks × 100 samples × 12 steps = 12 000 rollout rows, plus 10 poses.
    let heavy = frame(0.0, at(0.0), opts(12, 100, api::RolloutMode::Sampled));
    let mut long_id = frame(0.4, at(0.4), None);
    long_id.frame_id = "x".repeat(200);
    let fine = frame(0.8, at(0.8), opts(12, 20, api::RolloutMode::Sampled));
    let answers = stream(&mut c, vec![heavy, long_id, fine]).await;
    let e = answers[0].frame_error.clone().unwrap_or_default();
    assert_eq!(e.code, Code::LimitExceeded as i32);
    assert!(
        e.message.contains("12010 model rows")
            && e.message.contains("limits.max_rows_per_frame = 5000"),
        "{}",
        e.message
    );
    let e = answers[1].frame_error.clone().unwrap_or_default();
    assert_eq!(e.code, Code::LimitExceeded as i32);
    assert!(e.message.contains("frame_id is 200 bytes"), "{}", e.message);
    assert_eq!(
        answers[1].frame_id, "",
        "a frame id over the limit is not echoed"
    );
    assert!(answers[2].frame_error.is_none());
    // Predict: the same budget (4 history poses, the last, 100 samples × 50 steps: 5005 rows),
    // refused before it waits for the model.
    let history: Vec<api::TimedPose> = timed(
        &(0..5)
            .map(|k| Pose::new(0.4 * k as f64, 0.5 * k as f64, 0.0, 0.0))
            .collect::<Vec<_>>(),
    );
    let st = c
        .predict(api::PredictRequest {
            track_id: "w".into(),
            history,
            options: opts(50, 100, api::RolloutMode::Sampled),
        })
        .await
        .err()
        .unwrap_or_else(|| panic!("a Predict over the rows budget was answered"));
    assert_eq!(st.code(), tonic::Code::ResourceExhausted);
    assert!(
        st.message().contains("limits.max_rows_per_frame"),
        "{}",
        st.message()
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_predict_flood_is_refused_at_once_not_queued() {
    let mut cfg = config();
    cfg.inference_threads = 1;
    cfg.limits.max_predicts_in_flight = 2;
    let server = start(cfg).await;
    let c = server.client().await;
    let history = timed(
        &(0..8)
            .map(|k| Pose::new(0.4 * k as f64, 0.5 * k as f64, 0.0, 0.0))
            .collect::<Vec<_>>(),
    );
    let mut calls = Vec::new();
    for _ in 0..40 {
        let mut c = c.clone();
        let history = history.clone();
        calls.push(tokio::spawn(async move {
            c.predict(api::PredictRequest {
                track_id: "w".into(),
                history,
                options: opts(50, 100, api::RolloutMode::Sampled),
            })
            .await
        }));
    }
    let (mut ok, mut refused) = (0, 0);
    for call in calls {
        match call.await.unwrap() {
            Ok(_) => ok += 1,
            Err(st) => {
                assert_eq!(st.code(), tonic::Code::ResourceExhausted, "{st:?}");
                assert!(
                    st.message().contains("limits.max_predicts_in_flight = 2"),
                    "{}",
                    st.message()
                );
                refused += 1;
            }
        }
    }
    assert!(ok >= 2 && refused >= 1, "{ok} answered, {refused} refused");
    server.stop().await;
}
