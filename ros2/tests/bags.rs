//! The offline bridge on a real robot bag: a rosbag2 bag of zara1's real tracks written by PyPI
//! `rosbags` replays through a real server (on a port of its own) into a predictions bag, which
//! PyPI `mcap-ros2-support` decodes from the bag's own ros2msg schemas: the input topic copied,
//! one PredictedObjects and MarkerArray per input message, one PredictedPoses per prediction,
//! and the paths the server gave the same frames on a stream of the test's own.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::collections::BTreeMap;
use std::path::Path;
use std::process::Command;

use tpose::server::config::{ModelEntry, ServerConfig};
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_api::track_result::Result as R;
use tpose_ros2::bag::read_frames;
use tpose_ros2::config::{BridgeConfig, Options, Validate};
use tpose_ros2::grid;
use tpose_ros2::replay::replay;
use tpose_ros2::session::{Session, prediction_options};
use tpose_testkit::{python_venv, repo_root};

fn py(args: &[&std::ffi::OsStr]) {
    let out = Command::new(python_venv())
        .arg(repo_root().join("tests/py/ros2_bag.py"))
        .args(args)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
}

/// The first `frames` frames of zara1 as a rosbag2 bag written by PyPI `rosbags` in `dir`; its
/// MCAP file.
fn write_bag(dir: &Path, frames: usize) -> std::path::PathBuf {
    let bag_dir = dir.join("walk");
    let data = tpose_testkit::data_root().join("eth-ucy/zara1/test/crowds_zara01.txt");
    let frames = frames.to_string();
    py(&[
        "write".as_ref(),
        data.as_os_str(),
        frames.as_ref(),
        bag_dir.as_os_str(),
        // Stamps 0.2 s off the model's 0.4 s grid, as a real tracker's are.
        "200000000".as_ref(),
    ]);
    bag_dir.join("walk.mcap")
}

/// A real server on a port of its own, on the shipped default model.
async fn start(
    mut cfg: ServerConfig,
) -> (
    std::net::SocketAddr,
    tokio::sync::oneshot::Sender<()>,
    tokio::task::JoinHandle<impl Sized>,
) {
    cfg.metrics_listen = String::new();
    // The bags are compared with a second session's answers to the same poses: with the online
    // correction on, the anonymous scope they share moves between them.
    cfg.online.enabled = false;
    cfg.models = vec![ModelEntry {
        name: "default".into(),
        path: Some(repo_root().join("models/default.onnx")),
    }];
    let registry = Registry::load(&cfg).unwrap();
    let state = AppState::new(cfg, registry).unwrap();
    let listener = tokio::net::TcpListener::bind("127.0.0.1:0").await.unwrap();
    let addr = listener.local_addr().unwrap();
    let (stop, stopped) = tokio::sync::oneshot::channel::<()>();
    let server = tokio::spawn(tpose::server::serve(listener, state, async {
        let _ = stopped.await;
    }));
    (addr, stop, server)
}

/// A CA and a server certificate for localhost, as PEM files in `dir`.
fn certificates(dir: &Path) {
    tpose_testkit::write_certificates(dir, &[("server", &["localhost"])]);
}

/// As a compose or Kubernetes sidecar meets the server: TLS and a bearer token, both from
/// mounted files; a wrong token is refused by name.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_bridge_speaks_tls_with_a_token_file() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_bag(dir.path(), 10);
    certificates(dir.path());
    let mut cfg = ServerConfig::default();
    let path = |n: &str| dir.path().join(n).to_string_lossy().to_string();
    cfg.tls.cert = path("server.pem");
    cfg.tls.key = path("server-key.pem");
    cfg.auth.required = true;
    cfg.auth.clients = vec![tpose::server::auth::ClientToken {
        name: "robot".into(),
        sha256: tpose::server::auth::sha256_hex("robot-token"),
    }];
    let (addr, stop, server) = start(cfg).await;
    let token = dir.path().join("token");
    std::fs::write(&token, "robot-token\n").unwrap();
    let bridge = BridgeConfig {
        server: format!("https://localhost:{}", addr.port()),
        tls_ca: Some(dir.path().join("ca.pem")),
        token_file: Some(token.clone()),
        ..BridgeConfig::default()
    };
    bridge.validate().unwrap();
    let out = dir.path().join("walk.predictions.mcap");
    let report = replay(&bridge, &input, "/tracked_persons", &out)
        .await
        .unwrap();
    assert_eq!((report.frames, report.frame_errors), (10, 0), "{report:?}");
    assert!(report.predictions > 0, "{report:?}");

    std::fs::write(&token, "not-the-token").unwrap();
    let refused = replay(&bridge, &input, "/tracked_persons", &out).await;
    let err = refused
        .map(|r| format!("{r:?}"))
        .unwrap_or_else(|e| e.to_string());
    assert!(err.contains("Unauthenticated"), "{err}");
    let _ = stop.send(());
    let _ = server.await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_bag_replays_into_a_predictions_bag_that_mcap_ros2_reads_back() {
    let dir = tempfile::tempdir().unwrap();
    let input = write_bag(dir.path(), 60);

    let (addr, stop, server) = start(ServerConfig::default()).await;

    let bridge = BridgeConfig {
        server: format!("http://{addr}"),
        options: Options {
            mode: Some("mean".into()),
            ..Options::default()
        },
        ..BridgeConfig::default()
    };
    let out = dir.path().join("walk.predictions.mcap");
    let report = replay(&bridge, &input, "/tracked_persons", &out)
        .await
        .unwrap();
    assert_eq!(report.frames, 60);
    assert_eq!(report.frame_errors, 0);
    assert!(report.predictions > 300, "{report:?}");

    // The server's own answers to the same frames, on a stream of the test's own.
    let frames = read_frames(&input, "/tracked_persons", true).unwrap();
    let mut stream = tpose_client::Client::connect(&bridge.client().unwrap())
        .await
        .unwrap()
        .track();
    let mut session = Session::new();
    let options = prediction_options(&bridge.options, false);
    let mut want: BTreeMap<String, Vec<Vec<(f64, f64)>>> = BTreeMap::new();
    for f in &frames {
        let a = stream
            .call(session.request(&f.frame, &options))
            .await
            .unwrap();
        // The bag's paths are the server's means at stamp + i · dt (the stamps of this bag lie
        // off the model's grid); `tests/py/ros2_peer.py` checks the same independently.
        let paths = a
            .results
            .iter()
            .filter_map(|r| match &r.result {
                Some(R::Prediction(p)) => {
                    let now = f.frame.persons.iter().find(|q| q.id == r.track_id)?;
                    let start = (now.x, now.y, now.yaw.unwrap_or(0.0));
                    let steps = grid::on_stamp_grid(f.frame.stamp(), start, &p.steps, p.dt);
                    Some(steps.iter().map(|s| (s.x, s.y)).collect())
                }
                _ => None,
            })
            .collect();
        want.insert(
            format!("{}.{:09}", f.frame.time.sec, f.frame.time.nanosec),
            paths,
        );
    }
    let _ = stop.send(());
    let _ = server.await;

    let json = dir.path().join("read.json");
    py(&["read".as_ref(), out.as_os_str(), json.as_os_str()]);
    let got: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let counts = &got["counts"];
    assert_eq!(counts["/tracked_persons"], 60, "{counts}");
    assert_eq!(counts["/tpose/predicted_objects"], 60, "{counts}");
    assert_eq!(counts["/tpose/markers"], 60, "{counts}");
    assert_eq!(
        counts["/tpose/predicted_poses"], report.predictions,
        "{counts}"
    );
    assert_eq!(
        got["types"]["/tpose/predicted_objects"],
        "autoware_perception_msgs/msg/PredictedObjects"
    );
    let mut compared = 0;
    for (stamp, paths) in &want {
        let bag_paths = got["paths"][stamp]
            .as_array()
            .unwrap_or_else(|| panic!("no PredictedObjects at {stamp}"));
        assert_eq!(bag_paths.len(), paths.len(), "{stamp}");
        for (bp, wp) in bag_paths.iter().zip(paths) {
            let bp = bp.as_array().map(Vec::as_slice).unwrap_or_default();
            assert_eq!(bp.len(), wp.len());
            for (b, (x, y)) in bp.iter().zip(wp) {
                let (bx, by) = (
                    b[0].as_f64().unwrap_or(f64::NAN),
                    b[1].as_f64().unwrap_or(f64::NAN),
                );
                assert!((bx - x).abs() < 1e-9 && (by - y).abs() < 1e-9, "{stamp}");
                compared += 1;
            }
        }
    }
    assert!(compared > 3000, "{compared}");
    // The Foxglove scene beside them: one entity per predicted person, named by its track,
    // a cylinder at the observed pose, its mean path the PredictedObjects path, two ellipses a
    // step.
    assert_eq!(counts["/tpose/scene"], 60, "{counts}");
    assert_eq!(got["types"]["/tpose/scene"], "foxglove.SceneUpdate");
    let mut entities = 0;
    for f in &frames {
        let stamp = format!("{}.{:09}", f.frame.time.sec, f.frame.time.nanosec);
        let scene = got["scenes"][&stamp]
            .as_array()
            .cloned()
            .unwrap_or_default();
        let paths = got["paths"][&stamp].as_array().cloned().unwrap_or_default();
        assert_eq!(scene.len(), paths.len(), "{stamp}");
        for (e, path) in scene.iter().zip(&paths) {
            let id = e["id"].as_str().unwrap_or_default();
            assert_eq!(e["label"], id);
            assert_eq!(e["frame_id"], f.frame.frame_id.as_str());
            let person = f.frame.persons.iter().find(|p| p.id == id).unwrap();
            assert_eq!(
                e["person"],
                serde_json::json!([person.x, person.y]),
                "{stamp} {id}"
            );
            assert_eq!(&e["mean"], path, "{stamp} {id}");
            let steps = path.as_array().map_or(0, Vec::len);
            assert_eq!(e["ellipses"], 2 * steps, "{stamp} {id}");
            entities += 1;
        }
    }
    assert!(entities > 300, "{entities}");
}

/// The data's default folder holds from the folder cargo runs this crate's tests in, with no
/// `TPOSE_DATA` (the README's test command as a new user runs it).
#[test]
fn default_data_root_resolves_from_this_crates_folder() {
    tpose_testkit::assert_default_data_root();
}
