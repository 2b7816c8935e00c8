//! A track's and the server's lifecycle: ended and idle tracks freed, model info, health and
//! shutdown, tested against a real server on a real port through the generated tonic client.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use tokio_stream::StreamExt;
use tonic::transport::Channel;
use tpose_api::{self as api, error::Code};

use common::server::*;

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ended_and_idle_tracks_are_freed() {
    use tpose::server::session::Session;
    let server = start(config()).await;
    let tracks = zara1();
    let p = &tracks[0].poses;
    // The session itself, with the clock passed in: the TTL is 10 s of wall time.
    let mut s = Session::new(server.state.clone());
    let now = tokio::time::Instant::now();
    let f =
        |i: usize, ids: &[&str]| frame(p[i].t, ids.iter().map(|id| obs(id, &p[i])).collect(), None);
    s.process(f(0, &["a", "b"]), now, true);
    s.process(f(1, &["a", "b"]), now, true);
    assert_eq!(s.track_count(), 2);
    assert_eq!(server.state.metrics.tracks.get(), 2, "active tracks gauge");
    let mut end = f(2, &["a"]);
    end.ended_track_ids = vec!["b".into()];
    let r = s.process(end, now + std::time::Duration::from_secs(1), true);
    prediction(&r.results[0]);
    assert_eq!(s.track_count(), 1, "ended track freed");
    // 11 s later, b's replacement and a are idle past the TTL: freed; a restarts cold.
    let r = s.process(f(3, &["c"]), now + std::time::Duration::from_secs(12), true);
    assert_eq!(s.track_count(), 1);
    assert_eq!(error_code(&r.results[0]), Code::WarmingUp);
    let r = s.process(f(4, &["a"]), now + std::time::Duration::from_secs(12), true);
    assert_eq!(
        error_code(&r.results[0]),
        Code::WarmingUp,
        "an idle track was freed and starts over"
    );
    drop(s);
    assert_eq!(server.state.metrics.tracks.get(), 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn model_info_health_and_shutdown() {
    let server = start(config()).await;
    let mut c = server.client().await;
    let info = c.get_model_info(api::GetModelInfoRequest {}).await.unwrap();
    assert!(info.metadata().get("x-tpose-replica").is_some());
    let info = info.into_inner();
    assert_eq!(info.default_model, "default");
    // The cards' sizes: the default one layer of 64 units, default-l3 the paper's 3 × 128.
    let sizes: Vec<(&str, u32, u32)> = info
        .models
        .iter()
        .map(|m| (m.name.as_str(), m.layers, m.hidden))
        .collect();
    assert_eq!(sizes, [("default", 1, 64), ("default-l3", 3, 128)]);
    let m = &info.models[0];
    assert_eq!(
        (m.variant.as_str(), m.position_mode.as_str(), m.dt),
        ("pose", "relative", 0.4)
    );
    assert_eq!(m.features, ["dx", "dy", "qz", "qw"]);
    // The default smooths jittery histories: base window 6 behind the jitter gate -0.05.
    assert_eq!(
        (
            m.feature_spec_version,
            m.base_window,
            m.min_history,
            m.base_gate
        ),
        (3, 6, 2, Some(-0.05))
    );
    assert!(
        m.validation
            .get("ade")
            .is_some_and(|a| *a > 0.0 && *a < 1.0)
    );
    let ch = Channel::from_shared(server.addr.clone())
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut h = tonic_health::pb::health_client::HealthClient::new(ch);
    let st = h
        .check(tonic_health::pb::HealthCheckRequest {
            service: "tpose.v1.Predictor".into(),
        })
        .await
        .unwrap();
    assert_eq!(
        st.into_inner().status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    // An open stream at shutdown ends with UNAVAILABLE, and serve returns.
    let (tx, rx) = tokio::sync::mpsc::channel(2);
    let mut s = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let _ = tx.send(frame(0.0, vec![], None)).await;
    let _ = s.next().await;
    let state = server.state.clone();
    let stopper = tokio::spawn(server.stop());
    let end = tokio::time::timeout(std::time::Duration::from_secs(10), s.next())
        .await
        .unwrap_or_else(|_| panic!("stream not ended"));
    match end {
        Some(Err(st)) => assert_eq!(st.code(), tonic::Code::Unavailable),
        other => panic!("expected UNAVAILABLE, got {other:?}"),
    }
    drop(tx);
    tokio::time::timeout(std::time::Duration::from_secs(10), stopper)
        .await
        .unwrap_or_else(|_| panic!("serve did not return"))
        .unwrap();
    assert!(state.stop.shutdown.is_cancelled());
}
