//! Bearer-token authentication against a real server on a real port: calls without a token or
//! with an unknown one are refused, a known one is served, health stays open, and reflection
//! is behind the tokens or switched off.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use tokio_stream::StreamExt;
use tonic::Request;
use tonic::transport::Channel;
use tpose::server::auth::{ClientToken, sha256_hex};
use tpose_api::{self as api, predictor_client::PredictorClient};
use tpose_core::pose::Pose;

use common::server::*;

/// A connection to the server, once it listens.
async fn channel(server: &Server) -> Channel {
    let _ = server.client().await;
    Channel::from_shared(server.addr.clone())
        .unwrap()
        .connect()
        .await
        .unwrap()
}

fn predict_request() -> api::PredictRequest {
    api::PredictRequest {
        track_id: "w".into(),
        history: timed(
            &(0..4)
                .map(|k| Pose::new(0.4 * k as f64, 0.5 * k as f64, 0.0, 0.0))
                .collect::<Vec<_>>(),
        ),
        options: None,
    }
}

/// Puts `header` (if any) on `req` as its `authorization`.
fn authorize<T>(req: &mut Request<T>, header: Option<&str>) {
    if let Some(h) = header
        && let Ok(v) = h.parse()
    {
        req.metadata_mut().insert("authorization", v);
    }
}

async fn predict_with(channel: Channel, header: Option<&'static str>) -> tonic::Code {
    let mut c = PredictorClient::with_interceptor(channel, move |mut r: Request<()>| {
        authorize(&mut r, header);
        Ok(r)
    });
    match c.predict(predict_request()).await {
        Ok(_) => tonic::Code::Ok,
        Err(st) => st.code(),
    }
}

async fn list_services(channel: Channel, header: Option<&'static str>) -> tonic::Code {
    use tonic_reflection::pb::v1::server_reflection_client::ServerReflectionClient;
    use tonic_reflection::pb::v1::{
        ServerReflectionRequest, server_reflection_request::MessageRequest,
    };
    let mut c = ServerReflectionClient::new(channel);
    let mut req = Request::new(tokio_stream::iter(vec![ServerReflectionRequest {
        host: String::new(),
        message_request: Some(MessageRequest::ListServices(String::new())),
    }]));
    authorize(&mut req, header);
    match c.server_reflection_info(req).await {
        Ok(resp) => {
            let mut s = resp.into_inner();
            match s.message().await {
                Ok(_) => tonic::Code::Ok,
                Err(st) => st.code(),
            }
        }
        Err(st) => st.code(),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_known_tokens_are_served_and_health_stays_open() {
    let mut cfg = config();
    cfg.auth.clients = vec![ClientToken {
        name: "robot-7".into(),
        sha256: sha256_hex("s3cret"),
    }];
    let server = start(cfg).await;
    let ch = channel(&server).await;
    assert_eq!(
        predict_with(ch.clone(), None).await,
        tonic::Code::Unauthenticated
    );
    assert_eq!(
        predict_with(ch.clone(), Some("Bearer wrong")).await,
        tonic::Code::Unauthenticated
    );
    assert_eq!(
        predict_with(ch.clone(), Some("Bearer s3cret")).await,
        tonic::Code::Ok
    );
    // Reflection is behind the tokens too.
    assert_eq!(
        list_services(ch.clone(), None).await,
        tonic::Code::Unauthenticated
    );
    assert_eq!(
        list_services(ch.clone(), Some("Bearer s3cret")).await,
        tonic::Code::Ok
    );
    // Health needs no token: probes carry none.
    let mut health = tonic_health::pb::health_client::HealthClient::new(ch.clone());
    let st = health
        .check(tonic_health::pb::HealthCheckRequest {
            service: String::new(),
        })
        .await
        .unwrap_or_else(|e| panic!("health behind the tokens: {e}"));
    assert_eq!(st.into_inner().status, 1, "SERVING");
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn reflection_can_be_switched_off() {
    let mut cfg = config();
    cfg.auth.reflection = false;
    let server = start(cfg).await;
    let ch = channel(&server).await;
    assert_eq!(
        list_services(ch.clone(), None).await,
        tonic::Code::Unimplemented
    );
    // Without tokens configured every client is served, as the README's first command is.
    assert_eq!(predict_with(ch, None).await, tonic::Code::Ok);
    server.stop().await;
}

/// A PredictorClient that sends `token` as its bearer token.
async fn client_with(
    server: &Server,
    token: &'static str,
) -> PredictorClient<
    tonic::service::interceptor::InterceptedService<
        Channel,
        impl FnMut(Request<()>) -> Result<Request<()>, tonic::Status> + Clone,
    >,
> {
    let ch = channel(server).await;
    PredictorClient::with_interceptor(ch, move |mut r: Request<()>| {
        authorize(&mut r, Some(&format!("Bearer {token}")));
        Ok(r)
    })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn quotas_hold_per_client_and_name_themselves() {
    use tpose::server::quota::Quota;
    let mut cfg = config();
    cfg.auth.clients = vec![
        ClientToken {
            name: "small".into(),
            sha256: sha256_hex("small-token"),
        },
        ClientToken {
            name: "big".into(),
            sha256: sha256_hex("big-token"),
        },
    ];
    cfg.quotas.clients.insert(
        "small".into(),
        Quota {
            sessions: 1,
            tracks: 3,
            frames_per_s: 5.0,
            rows_per_s: 1e6,
            frames_in_flight: 2,
        },
    );
    let server = start(cfg).await;
    let mut small = client_with(&server, "small-token").await;
    let mut big = client_with(&server, "big-token").await;
    // Sessions: small's one stream is its quota; big opens two beside it.
    let (tx, rx) = tokio::sync::mpsc::channel(8);
    let mut first = small
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let second = small
        .track(tokio_stream::iter(vec![frame(0.0, vec![], None)]))
        .await
        .err()
        .unwrap_or_else(|| panic!("a second session over the quota was opened"));
    assert_eq!(second.code(), tonic::Code::ResourceExhausted);
    assert!(
        second
            .message()
            .contains("quota sessions = 1 of client `small`"),
        "{}",
        second.message()
    );
    let p = |t: f64, i: usize| obs(&format!("p{i}"), &Pose::new(t, t, i as f64, 0.0));
    let big_frames: Vec<api::TrackRequest> = (0..3)
        .map(|k| {
            frame(
                0.4 * k as f64,
                (0..5).map(|i| p(0.4 * k as f64, i)).collect(),
                None,
            )
        })
        .collect();
    let b1: Vec<_> = big
        .track(tokio_stream::iter(big_frames.clone()))
        .await
        .unwrap()
        .into_inner()
        .collect()
        .await;
    assert!(
        b1.iter()
            .all(|a| a.as_ref().is_ok_and(|a| a.frame_error.is_none()))
    );
    // Tracks: small holds 3 at most across its streams; the fourth is refused in-band.
    let _ = tx
        .send(frame(0.0, (0..4).map(|i| p(0.0, i)).collect(), None))
        .await;
    let a = first.message().await.unwrap().unwrap_or_default();
    let codes: Vec<i32> = a
        .results
        .iter()
        .map(|r| match &r.result {
            Some(tpose_api::track_result::Result::Error(e)) => e.code,
            _ => 0,
        })
        .collect();
    assert_eq!(
        codes[3],
        tpose_api::error::Code::LimitExceeded as i32,
        "{a:?}"
    );
    // Frames per second: 5 a second; a burst of 20 sent one after another gets the quota named.
    let mut limited = 0;
    for k in 1..=20 {
        let _ = tx
            .send(frame(0.1 * k as f64, vec![p(0.1 * k as f64, 0)], None))
            .await;
        let a = first.message().await.unwrap().unwrap_or_default();
        if let Some(e) = a.frame_error {
            assert!(
                e.message
                    .contains("quota frames_per_s = 5 of client `small`"),
                "{}",
                e.message
            );
            limited += 1;
        }
    }
    assert!(
        limited >= 10,
        "only {limited} of 20 frames over the quota refused"
    );
    // Big is untouched by small's quotas.
    let b2: Vec<_> = big
        .track(tokio_stream::iter(big_frames))
        .await
        .unwrap()
        .into_inner()
        .collect()
        .await;
    assert_eq!(b2.len(), 3);
    assert!(
        b2.iter()
            .all(|a| a.as_ref().is_ok_and(|a| a.frame_error.is_none()))
    );
    // The metrics name the client and the quota (configured names only).
    let m = &server.state.metrics;
    let refused = |q: &str| m.client_refused.with_label_values(&["small", q]).get();
    assert_eq!(refused("sessions"), 1);
    assert!(refused("tracks") >= 1 && refused("frames_per_s") >= 10);
    assert_eq!(refused("rows_per_s"), 0);
    assert_eq!(m.client_sessions.with_label_values(&["small"]).get(), 1);
    assert!(m.client_frames.with_label_values(&["big"]).get() >= 6);
    drop(tx);
    drop((small, big, first));
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_binary_takes_tokens_from_the_environment_and_requires_one() {
    use std::process::{Command, Stdio};
    let bin = env!("CARGO_BIN_EXE_tpose-server");
    let port = common::free_port();
    let addr = format!("127.0.0.1:{port}");
    let args = |extra: &[&str]| {
        let mut c = Command::new(bin);
        c.args(["--listen", &addr, "--metrics-listen", ""])
            .args([
                "--set",
                "auth.tokens_env=ROBOT_TOKENS",
                "--set",
                "auth.required=true",
            ])
            .args(extra)
            .env_remove("ROBOT_TOKENS");
        c
    };
    // Required, and the variable it names is not set: refused before anything binds.
    let out = args(&[]).output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("ROBOT_TOKENS"), "{err}");
    let pairs = format!(
        "robot-7:{}, planner:{}",
        sha256_hex("s3cret"),
        sha256_hex("other")
    );
    let child = args(&[])
        .env("ROBOT_TOKENS", pairs)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _server = common::Killer(child);
    common::wait_serving(&addr);
    let ch = Channel::from_shared(format!("http://{addr}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    assert_eq!(
        predict_with(ch.clone(), None).await,
        tonic::Code::Unauthenticated
    );
    assert_eq!(
        predict_with(ch.clone(), Some("Bearer other")).await,
        tonic::Code::Ok
    );
    assert_eq!(
        predict_with(ch, Some("Bearer s3cret")).await,
        tonic::Code::Ok
    );
}

/// A fleet as the load generator offers it: streams spread over clients, each client sending
/// its own token (`tpose-load --clients N --tokens-file FILE`). Every client is served as
/// itself, none refused, and the server counts each one's frames.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_fleet_of_clients_each_with_its_own_token_is_served_as_itself() {
    let names = ["robot-0", "robot-1", "robot-2"];
    let tokens: Vec<String> = names.iter().map(|n| format!("{n}-secret")).collect();
    let mut cfg = config();
    cfg.auth.clients = names
        .iter()
        .zip(&tokens)
        .map(|(n, t)| ClientToken {
            name: (*n).into(),
            sha256: sha256_hex(t),
        })
        .collect();
    let server = start(cfg).await;
    let _ = server.client().await;
    let root = tpose_testkit::data_root().join("eth-ucy");
    let tracks = tpose_load::replay_tracks(&[root.join("zara1/test")], 20).unwrap();
    let spec = tpose_load::LoadSpec {
        addr: server.addr.clone(),
        streams: 6,
        tracks_per_stream: 2,
        rate_hz: 5.0,
        seconds: 2.0,
        samples: 4,
        horizon_steps: 6,
        dt: 0.4,
        hold_s: 0.0,
        clients: names.len(),
        tokens,
        reconnect: false,
    };
    let r = tpose_load::run(spec, std::sync::Arc::new(tracks)).await;
    assert_eq!((r.stream_errors, r.track_errors), (0, 0), "{r:?}");
    assert_eq!(r.clients, 3);
    assert!(r.frames >= 6 * 8, "{r:?}");
    let text = server.state.metrics.render();
    for n in names {
        // Two streams each, so each client's frames are about a third of them.
        let frames: f64 = text
            .lines()
            .find(|l| {
                l.starts_with("tpose_client_frames_total") && l.contains(&format!("client=\"{n}\""))
            })
            .and_then(|l| l.rsplit(' ').next())
            .and_then(|v| v.parse().ok())
            .unwrap_or_else(|| panic!("no frames of {n}:\n{text}"));
        assert!(
            frames >= r.frames as f64 / 6.0,
            "{n}: {frames} of {}",
            r.frames
        );
    }
    assert!(!text.contains("client=\"anonymous\""), "{text}");
    server.stop().await;
}
