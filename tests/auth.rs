//! Bearer-token authentication against a real server on a real port: calls without a token or
//! with an unknown one are refused, a known one is served, health stays open, and reflection
//! is behind the tokens or switched off.

mod common;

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
        .unwrap_or_else(|e| panic!("{e}"))
        .connect()
        .await
        .unwrap_or_else(|e| panic!("{e}"))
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

async fn predict_with(channel: Channel, header: Option<&'static str>) -> tonic::Code {
    let mut c = PredictorClient::with_interceptor(channel, move |mut r: Request<()>| {
        if let Some(h) = header
            && let Ok(v) = h.parse()
        {
            r.metadata_mut().insert("authorization", v);
        }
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
    if let Some(h) = header
        && let Ok(v) = h.parse()
    {
        req.metadata_mut().insert("authorization", v);
    }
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
