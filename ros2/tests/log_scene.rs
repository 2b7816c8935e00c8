//! A deployment log as a Foxglove scene: a real server logs what a real client streams (the
//! first frames of zara1's real people); `log_scene` answers the logged streams again on a
//! second server and writes each answer as a `foxglove.SceneUpdate`, which PyPI `mcap` with
//! `mcap-protobuf-support` decodes from the file's own schema: one entity per predicted person,
//! at its logged pose, its mean path the one the first server answered the client with.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;
use std::time::Duration;

use tpose::server::config::{ModelEntry, ServerConfig};
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_api as api;
use tpose_ros2::config::BridgeConfig;
use tpose_testkit::{python_venv, repo_root};

async fn start(
    log: Option<&Path>,
) -> (
    String,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<impl Sized>,
) {
    let mut cfg = ServerConfig {
        metrics_listen: String::new(),
        ..ServerConfig::default()
    };
    cfg.online.enabled = false;
    cfg.models = vec![ModelEntry::file(
        "default",
        repo_root().join("models/default.onnx"),
    )];
    if let Some(l) = log {
        cfg.log.dir = l.to_path_buf();
        cfg.log.flush_s = 0.2;
    }
    let state = AppState::new(cfg.clone(), Registry::load(&cfg).unwrap()).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = format!("http://{}", listener.local_addr().unwrap());
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(tpose::server::serve(listener, state, async {
        let _ = stopped.await;
    }));
    (addr, stop, server)
}

/// zara1's first `n` frames: every person seen at a time in one request.
fn frames(n: usize) -> Vec<api::TrackRequest> {
    tpose_testkit::zara1_frames().into_iter().take(n).collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_logged_stream_becomes_the_scene_of_its_answers() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    let (addr, stop, server) = start(Some(&log)).await;
    let client = tpose_client::Client::connect(&tpose_client::ClientConfig::new(&addr))
        .await
        .unwrap();
    let mut stream = client.track();
    let sent = frames(80);
    // What the client was answered: per stamp, per person, the mean path.
    let mut want: BTreeMap<String, BTreeMap<String, Vec<[f64; 2]>>> = BTreeMap::new();
    for f in &sent {
        let a = stream.call(f.clone()).await.unwrap();
        for r in a.results {
            if let Some(api::track_result::Result::Prediction(p)) = r.result {
                let (sec, ns) = (f.stamp.floor(), ((f.stamp - f.stamp.floor()) * 1e9).round());
                want.entry(format!("{}.{:09}", sec as i64, ns as u64))
                    .or_default()
                    .insert(r.track_id, p.steps.iter().map(|s| [s.x, s.y]).collect());
            }
        }
    }
    drop(stream);
    let on_disk = || tpose_deploylog::read::read_frames(&log).map_or(0, |(f, _)| f.len());
    let t = std::time::Instant::now();
    while on_disk() < sent.len() {
        assert!(t.elapsed() < Duration::from_secs(10), "frames not logged");
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let _ = stop.send(());
    let _ = server.await;

    // Answered again by another server (the same model), written as a scene.
    let (addr, stop, server) = start(None).await;
    let cfg = BridgeConfig {
        server: addr,
        ..BridgeConfig::default()
    };
    let out = dir.path().join("scene.mcap");
    let report = tpose_ros2::log_scene::log_scene(&cfg, &log, &out, "map")
        .await
        .unwrap();
    let _ = stop.send(());
    let _ = server.await;
    assert_eq!(
        (report.sessions, report.frames),
        (1, sent.len()),
        "{report:?}"
    );
    assert_eq!(report.frame_errors, 0);

    let json = dir.path().join("scene.json");
    let o = Command::new(python_venv())
        .arg(repo_root().join("tests/py/ros2_bag.py"))
        .args(["read".as_ref(), out.as_os_str(), json.as_os_str()])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let got: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(got["types"]["/tpose/scene"], "foxglove.SceneUpdate");
    assert_eq!(got["counts"]["/tpose/scene"], sent.len());
    let mut compared = 0;
    for f in &sent {
        let (sec, ns) = (f.stamp.floor(), ((f.stamp - f.stamp.floor()) * 1e9).round());
        let key = format!("{}.{:09}", sec as i64, ns as u64);
        let scene = got["scenes"][&key].as_array().cloned().unwrap_or_default();
        let answered = want.get(&key).cloned().unwrap_or_default();
        assert_eq!(scene.len(), answered.len(), "{key}");
        for e in &scene {
            let id = e["id"].as_str().unwrap();
            assert_eq!(e["frame_id"], "map");
            let o = f.poses.iter().find(|o| o.track_id == id).unwrap();
            assert_eq!(e["person"], serde_json::json!([o.x, o.y]), "{key} {id}");
            let mean: Vec<[f64; 2]> = serde_json::from_value(e["mean"].clone()).unwrap();
            let path = &answered[id];
            assert_eq!(mean.len(), path.len());
            for (m, p) in mean.iter().zip(path) {
                assert!(
                    (m[0] - p[0]).abs() < 1e-9 && (m[1] - p[1]).abs() < 1e-9,
                    "{key} {id}"
                );
            }
            compared += 1;
        }
    }
    assert!(compared > 200, "{compared}");
}
