//! What the site-loop tests share: a real server in process, a client, zara1's real frames.
#![allow(dead_code, clippy::unwrap_used, clippy::expect_used)]

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::Arc;
use std::time::Duration;

use tokio_stream::StreamExt;
use tpose::server::config::{ModelEntry, ServerConfig};
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_api as api;

pub fn train_bin() -> &'static str {
    env!("CARGO_BIN_EXE_tpose-train")
}

pub fn default_model() -> PathBuf {
    tpose_testkit::repo_root().join("models/default.onnx")
}

pub async fn start(
    cfg: ServerConfig,
) -> (
    Arc<AppState>,
    String,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<tpose::server::error::Result<()>>,
) {
    let registry = Registry::load(&cfg).unwrap();
    let state = AppState::new(cfg, registry).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = format!("http://{}", listener.local_addr().unwrap());
    let (tx, rx) = tokio::sync::oneshot::channel::<()>();
    let task = tokio::spawn(tpose::server::serve(listener, state.clone(), async move {
        let _ = rx.await;
    }));
    (state, addr, tx, task)
}

pub async fn client(
    addr: &str,
) -> api::predictor_client::PredictorClient<tonic::transport::Channel> {
    for _ in 0..100 {
        if let Ok(c) = api::predictor_client::PredictorClient::connect(addr.to_string()).await {
            return c;
        }
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    panic!("no server at {addr}")
}

pub use tpose_testkit::zara1_frames;

pub fn run(args: &[&str]) -> std::process::Output {
    Command::new(train_bin()).args(args).output().unwrap()
}

pub fn s(p: &Path) -> String {
    p.display().to_string()
}

/// Streams `frames` (one stream, each sent after the answer to the one before) through a
/// real server serving `served` with its deployment log in `log`, and waits until every frame
/// is on disk.
pub async fn record_log(frames: &[api::TrackRequest], served: &Path, log: &Path) {
    let mut cfg = ServerConfig {
        metrics_listen: String::new(),
        ..ServerConfig::default()
    };
    cfg.models = vec![ModelEntry {
        name: "default".into(),
        path: Some(served.to_path_buf()),
    }];
    cfg.log.dir = log.to_path_buf();
    cfg.log.flush_s = 0.2;
    let (_state, addr, stop, task) = start(cfg).await;
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let mut c = client(&addr).await;
    let mut answers = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    for (i, mut f) in frames.iter().cloned().enumerate() {
        if i == 0 {
            f.options = Some(api::PredictionOptions {
                samples: Some(1),
                mode: api::RolloutMode::Mean as i32,
                ..Default::default()
            });
        }
        tx.send(f).await.unwrap();
        answers.next().await.expect("stream ended").unwrap();
    }
    let on_disk = || tpose_deploylog::read::read_frames(log).map_or(0, |(f, _)| f.len());
    let t = std::time::Instant::now();
    while on_disk() < frames.len() {
        assert!(t.elapsed() < Duration::from_secs(10), "frames not logged");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    drop(tx);
    let _ = stop.send(());
    let _ = task.await;
}
