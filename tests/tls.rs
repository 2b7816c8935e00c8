//! TLS on the gRPC port, with certificates made for the test (rcgen): a real server, the tonic
//! client, the server binary's health check and grpcurl; mutual TLS; a bad key refused before
//! anything binds.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

use tonic::transport::{Certificate, Channel, ClientTlsConfig, Endpoint, Identity};
use tpose_api::{self as api, predictor_client::PredictorClient};

use common::server::{config, start};
use common::{Killer, free_port};

/// A CA, a server certificate for localhost and 127.0.0.1, and client certificates (`client`:
/// SAN planner; `stranger`), as PEM files in `dir`.
fn make_certificates(dir: &Path) -> PathBuf {
    tpose_testkit::write_certificates(
        dir,
        &[
            ("server", &["localhost", "127.0.0.1"]),
            ("client", &["planner"]),
            ("stranger", &["stranger"]),
        ],
    );
    dir.to_path_buf()
}

fn read(dir: &Path, name: &str) -> Vec<u8> {
    std::fs::read(dir.join(name)).unwrap()
}

/// A client of `addr` (`127.0.0.1:PORT`) trusting the test CA, with the client certificate if
/// `identity`.
async fn client(
    addr: &str,
    dir: &Path,
    identity: bool,
) -> Result<PredictorClient<Channel>, tonic::transport::Error> {
    client_as(addr, dir, identity.then_some("client")).await
}

/// A client with the certificate `cert` (`client`: SAN planner, `stranger`), or none.
async fn client_as(
    addr: &str,
    dir: &Path,
    cert: Option<&str>,
) -> Result<PredictorClient<Channel>, tonic::transport::Error> {
    let mut tls = ClientTlsConfig::new()
        .ca_certificate(Certificate::from_pem(read(dir, "ca.pem")))
        .domain_name("localhost");
    if let Some(name) = cert {
        tls = tls.identity(Identity::from_pem(
            read(dir, &format!("{name}.pem")),
            read(dir, &format!("{name}-key.pem")),
        ));
    }
    let ch = Endpoint::from_shared(format!("https://{addr}"))?
        .tls_config(tls)?
        .connect()
        .await?;
    Ok(PredictorClient::new(ch))
}

fn walker() -> api::PredictRequest {
    api::PredictRequest {
        track_id: "w".into(),
        history: (0..8)
            .map(|i| api::TimedPose {
                t: 0.4 * i as f64,
                x: 0.5 * i as f64,
                y: 0.0,
                yaw: None,
            })
            .collect(),
        ..Default::default()
    }
}

fn tls_config(dir: &Path, mutual: bool) -> tpose::server::config::ServerConfig {
    let mut cfg = config();
    let path = |n: &str| dir.join(n).to_string_lossy().to_string();
    cfg.tls.cert = path("server.pem");
    cfg.tls.key = path("server-key.pem");
    if mutual {
        cfg.tls.client_ca = path("ca.pem");
    }
    cfg
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn tls_and_mutual_tls_serve_the_same_predictions() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = make_certificates(tmp.path());
    let plain_server = start(config()).await;
    let mut plain = plain_server.client().await;
    let expected = plain.predict(walker()).await.map(|r| r.into_inner());
    plain_server.stop().await;
    let expected = expected.unwrap();

    let server = start(tls_config(&dir, false)).await;
    let addr = server.addr.trim_start_matches("http://").to_string();
    let mut c = client(&addr, &dir, false)
        .await
        .unwrap_or_else(|e| panic!("{e:?}"));
    let got = c.predict(walker()).await.map(|r| r.into_inner());
    assert_eq!(got.unwrap(), expected);
    // A plaintext client gets no answer from a TLS port.
    let plaintext = match PredictorClient::connect(format!("http://{addr}")).await {
        Ok(mut p) => p.predict(walker()).await.is_ok(),
        Err(_) => false,
    };
    assert!(!plaintext, "a plaintext call was answered on the TLS port");
    server.stop().await;

    let server = start(tls_config(&dir, true)).await;
    let addr = server.addr.trim_start_matches("http://").to_string();
    let anonymous = match client(&addr, &dir, false).await {
        Ok(mut c) => c.predict(walker()).await.is_ok(),
        Err(_) => false,
    };
    assert!(
        !anonymous,
        "mutual TLS let a client without a certificate in"
    );
    let mut c = client(&addr, &dir, true)
        .await
        .unwrap_or_else(|e| panic!("{e:?}"));
    let got = c.predict(walker()).await.map(|r| r.into_inner());
    assert_eq!(got.unwrap(), expected);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_certificate_names_its_client() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = make_certificates(tmp.path());
    let mut cfg = tls_config(&dir, true);
    cfg.auth.certificate_clients = vec!["planner".into()];
    cfg.auth.clients = vec![tpose::server::auth::ClientToken {
        name: "robot".into(),
        sha256: tpose::server::auth::sha256_hex("robot-token"),
    }];
    let planner_quota = tpose::server::quota::Quota {
        frames_per_s: 1.0,
        ..Default::default()
    };
    cfg.quotas.clients.insert("planner".into(), planner_quota);
    let server = start(cfg).await;
    let addr = server.addr.trim_start_matches("http://").to_string();
    let mut planner = client_as(&addr, &dir, Some("client"))
        .await
        .unwrap_or_else(|e| panic!("{e:?}"));
    // The certificate's SAN `planner` is the client: its quota of one frame a second is what
    // refuses the second call, by name.
    let first = planner.predict(walker()).await;
    assert!(first.is_ok(), "{first:?}");
    let second = planner.predict(walker()).await.err();
    assert_eq!(
        second.as_ref().map(|s| s.code()),
        Some(tonic::Code::ResourceExhausted)
    );
    let msg = second.map(|s| s.message().to_string()).unwrap_or_default();
    assert!(msg.contains("client `planner`"), "{msg}");
    // A certificate of a name not listed, with no token: refused. With the token: that client.
    let mut stranger = client_as(&addr, &dir, Some("stranger"))
        .await
        .unwrap_or_else(|e| panic!("{e:?}"));
    let refused = stranger.predict(walker()).await.err().map(|s| s.code());
    assert_eq!(refused, Some(tonic::Code::Unauthenticated));
    let mut with_token = tonic::Request::new(walker());
    with_token.metadata_mut().insert(
        "authorization",
        tonic::metadata::MetadataValue::from_static("Bearer robot-token"),
    );
    let r = stranger.predict(with_token).await;
    assert!(r.is_ok(), "{r:?}");
    // A wrong token is refused even beside a listed certificate.
    let mut wrong = tonic::Request::new(walker());
    wrong.metadata_mut().insert(
        "authorization",
        tonic::metadata::MetadataValue::from_static("Bearer nope"),
    );
    let r = planner.predict(wrong).await.err().map(|s| s.code());
    assert_eq!(r, Some(tonic::Code::Unauthenticated));
    server.stop().await;
}

#[test]
fn the_binary_with_tls_answers_its_health_check_and_grpcurl() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = make_certificates(tmp.path());
    let p = |n: &str| dir.join(n).to_string_lossy().to_string();
    let root = Path::new(env!("CARGO_MANIFEST_DIR"));
    let run = |extra: &[String]| {
        let mut args = vec!["--metrics-listen".to_string(), String::new()];
        args.extend_from_slice(extra);
        let mut c = Command::new(env!("CARGO_BIN_EXE_tpose-server"));
        c.current_dir(root).args(args);
        c
    };
    // A key that is not one: refused, named, before anything binds.
    std::fs::write(dir.join("bad-key.pem"), "not a key").unwrap();
    let port = free_port();
    let mut bad = run(&[
        "--listen".into(),
        format!("127.0.0.1:{port}"),
        "--set".into(),
        format!("tls.cert={}", p("server.pem")),
        "--set".into(),
        format!("tls.key={}", p("bad-key.pem")),
    ]);
    let out = bad.output().unwrap();
    assert_eq!(out.status.code(), Some(2));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("bad-key.pem") && err.contains("tls"), "{err}");
    assert!(std::net::TcpListener::bind(("127.0.0.1", port)).is_ok());

    let addr = format!("127.0.0.1:{port}");
    let mut server = run(&[
        "--listen".into(),
        addr.clone(),
        "--set".into(),
        format!("tls.cert={}", p("server.pem")),
        "--set".into(),
        format!("tls.key={}", p("server-key.pem")),
    ]);
    let server = server
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let _server = Killer(server);
    let health = |args: &[&str]| {
        Command::new(env!("CARGO_BIN_EXE_tpose-server"))
            .arg("healthcheck")
            .args(args)
            .arg(&addr)
            .stderr(Stdio::null())
            .status()
            .is_ok_and(|s| s.success())
    };
    let ca = p("ca.pem");
    let t0 = std::time::Instant::now();
    while !health(&["--ca", &ca]) {
        assert!(
            t0.elapsed() < std::time::Duration::from_secs(30),
            "the TLS server never became SERVING"
        );
        std::thread::sleep(std::time::Duration::from_millis(100));
    }
    assert!(
        !health(&[]),
        "the plaintext health check passed on a TLS port"
    );

    // grpcurl, the real one, trusting the test CA.
    let py = common::python_venv();
    let grpcurl = Path::new(&py).with_file_name("grpcurl");
    let out = Command::new(&grpcurl)
        .args(["-cacert", &ca, &addr, "list"])
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success() && text.contains("tpose.v1.Predictor"),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = Command::new(&grpcurl)
        .args(["-plaintext", &addr, "list"])
        .output()
        .unwrap();
    assert!(
        !out.status.success(),
        "grpcurl -plaintext listed a TLS port"
    );
}
