//! The deployment, for real: two `tpose-server` replicas behind Debian's nginx running the shipped
//! `deploy/nginx/nginx.conf` (sticky sessions by `x-session-key`, failover with re-warm), and
//! Debian's prometheus running `deploy/prometheus/prometheus.yml` against a server.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::prometheus::{need, prometheus};
use common::{Killer, free_port, wait_serving};
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;
use tonic::transport::Channel;
use tonic::{Code, Request, Streaming};
use tpose_api::{self as api, predictor_client::PredictorClient, track_result::Result as R};
use tpose_core::pose::Pose;
use tpose_load::replay_tracks;

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

fn replica(id: &str, port: u16, metrics_port: Option<u16>) -> Killer {
    let metrics = metrics_port.map_or(String::new(), |p| format!("127.0.0.1:{p}"));
    let child = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .current_dir(root())
        .arg("--listen")
        .arg(format!("127.0.0.1:{port}"))
        .arg(format!("--metrics-listen={metrics}"))
        .args(["--set", &format!("replica_id={id}")])
        // The streams here wait between frames while nginx and the other replica are checked,
        // which on a loaded machine took over a minute: not an idle client to reap (that is
        // tests/server_streams.rs's).
        .args(["--set", "session_idle_s=600"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    Killer(child)
}

/// A shipped config file with `edits` (old → new) applied; each edit must match.
fn edited(file: &str, edits: &[(&str, String)], dir: &Path) -> PathBuf {
    let mut text = std::fs::read_to_string(root().join(file)).unwrap();
    for (old, new) in edits {
        assert!(text.contains(old), "{file} no longer has `{old}`");
        text = text.replace(old, new);
    }
    let out = dir.join(Path::new(file).file_name().unwrap_or_default());
    std::fs::write(&out, text).unwrap();
    out
}

fn wait_port(port: u16) {
    let t0 = Instant::now();
    while std::net::TcpStream::connect(("127.0.0.1", port)).is_err() {
        assert!(t0.elapsed() < Duration::from_secs(20), "nothing on :{port}");
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Long real tracks (ETH/UCY zara1, zara2 test scenes), `n` of them with at least `len` poses.
fn long_tracks(n: usize, len: usize) -> Vec<Vec<Pose>> {
    let eth = common::data_root().join("eth-ucy");
    let mut t = replay_tracks(&[eth.join("zara1/test"), eth.join("zara2/test")], len).unwrap();
    t.truncate(n);
    assert_eq!(t.len(), n, "not enough long tracks");
    t
}

/// One client's tracks: (track id, its poses).
type Tracks = Vec<(String, Vec<Pose>)>;

fn mean_options() -> Option<api::PredictionOptions> {
    Some(api::PredictionOptions {
        horizon_steps: Some(12),
        samples: Some(1),
        seed: Some(3),
        mode: api::RolloutMode::Mean as i32,
        ..Default::default()
    })
}

/// Frame `k` of a client's tracks (stamps on one clock, 0.4 s apart), with the last `history`
/// poses of each track as re-warm history when `history > 0`.
fn frame(tracks: &Tracks, k: usize, history: usize) -> api::TrackRequest {
    let tp = |p: &Pose, j: usize| api::TimedPose {
        t: 0.4 * j as f64,
        x: p.x,
        y: p.y,
        yaw: Some(p.yaw),
    };
    api::TrackRequest {
        options: if k == 0 || history > 0 {
            mean_options()
        } else {
            None
        },
        stamp: 0.4 * k as f64,
        poses: tracks
            .iter()
            .map(|(id, poses)| api::Observation {
                track_id: id.clone(),
                x: poses[k].x,
                y: poses[k].y,
                yaw: Some(poses[k].yaw),
                history: (k.saturating_sub(history)..k)
                    .filter(|_| history > 0)
                    .map(|j| tp(&poses[j], j))
                    .collect(),
            })
            .collect(),
        ended_track_ids: vec![],
        frame_id: k.to_string(),
    }
}

/// An open Track stream of one session key.
struct Session {
    tx: mpsc::Sender<api::TrackRequest>,
    rx: Streaming<api::TrackResponse>,
    replica: String,
}

async fn open(c: &mut PredictorClient<Channel>, key: Option<&str>) -> Session {
    let (tx, rx) = mpsc::channel(4);
    let mut req = Request::new(ReceiverStream::new(rx));
    if let Some(k) = key {
        req.metadata_mut()
            .insert("x-session-key", k.parse().unwrap());
    }
    let resp = c.track(req).await.unwrap();
    let replica = resp
        .metadata()
        .get("x-tpose-replica")
        .and_then(|v| v.to_str().ok())
        .unwrap_or_default()
        .to_string();
    Session {
        tx,
        rx: resp.into_inner(),
        replica,
    }
}

async fn exchange(
    s: &mut Session,
    f: api::TrackRequest,
) -> Result<api::TrackResponse, tonic::Status> {
    // A send fails once the call is over; its status is then on the response side.
    let _ = s.tx.send(f).await;
    match s.rx.message().await {
        Ok(Some(r)) => Ok(r),
        Ok(None) => Err(tonic::Status::unknown("stream ended")),
        Err(st) => Err(st),
    }
}

fn means(r: &api::TrackResponse) -> BTreeMap<String, Vec<(f64, f64)>> {
    r.results
        .iter()
        .map(|t| match &t.result {
            Some(R::Prediction(p)) => (
                t.track_id.clone(),
                p.steps.iter().map(|s| (s.x, s.y)).collect(),
            ),
            other => panic!("{}: no prediction: {other:?}", t.track_id),
        })
        .collect()
}

async fn model_info_replica(c: &mut PredictorClient<Channel>, key: &str) -> String {
    let mut req = Request::new(api::GetModelInfoRequest {});
    req.metadata_mut()
        .insert("x-session-key", key.parse().unwrap());
    c.get_model_info(req).await.unwrap().into_inner().replica
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn nginx_pins_session_keys_and_a_lost_replica_costs_a_reconnect_not_the_tracks() {
    need(&["nginx"]);
    let dir = tempfile::tempdir().unwrap();
    let (pa, pb, pn) = (free_port(), free_port(), free_port());
    let mut replicas = BTreeMap::from([
        ("replica-a".to_string(), replica("replica-a", pa, None)),
        ("replica-b".to_string(), replica("replica-b", pb, None)),
    ]);
    let ports = BTreeMap::from([("replica-a", pa), ("replica-b", pb)]);
    let conf = edited(
        "deploy/nginx/nginx.conf",
        &[
            ("server 127.0.0.1:50051", format!("server 127.0.0.1:{pa}")),
            ("server 127.0.0.1:50052", format!("server 127.0.0.1:{pb}")),
            ("listen 127.0.0.1:8080", format!("listen 127.0.0.1:{pn}")),
        ],
        dir.path(),
    );
    let nginx = Command::new("nginx")
        .arg("-p")
        .arg(dir.path())
        .arg("-c")
        .arg(&conf)
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap_or_else(|e| panic!("nginx: {e}"));
    let _nginx = Killer(nginx);
    wait_serving(&format!("127.0.0.1:{pa}"));
    wait_serving(&format!("127.0.0.1:{pb}"));
    wait_port(pn);
    let front = Channel::from_shared(format!("http://127.0.0.1:{pn}"))
        .unwrap()
        .connect()
        .await
        .unwrap();
    let mut c = PredictorClient::new(front);

    // 16 clients of 2 real tracks each; 45 frames before the failure, then re-warm with the
    // server's ring (40 grid poses).
    let (keys, per_key, before, ring) = (16usize, 2usize, 45usize, 40usize);
    let tracks = long_tracks(keys * per_key, before + 1);
    // Where the proxy sends each of 64 candidate keys (GetModelInfo names the replica); take 8
    // keys of each replica, so that both serve sessions whatever the ring looks like for
    // this run's ports (ketama over two servers can split the keys 1:3).
    let mut by_replica: BTreeMap<String, Vec<String>> = BTreeMap::new();
    for k in 0..64 {
        let key = format!("robot-{k}");
        let r = model_info_replica(&mut c, &key).await;
        by_replica.entry(r).or_default().push(key);
    }
    assert_eq!(
        by_replica.len(),
        2,
        "64 keys all on one replica: {by_replica:?}"
    );
    let chosen: Vec<String> = by_replica
        .values()
        .flat_map(|ks| {
            assert!(ks.len() >= keys / 2, "{} keys on one replica", ks.len());
            ks.iter().take(keys / 2).cloned()
        })
        .collect();
    let clients: Vec<(String, Tracks)> = chosen
        .into_iter()
        .enumerate()
        .map(|(k, key)| {
            let mine = (0..per_key)
                .map(|j| (format!("p{j}"), tracks[k * per_key + j].clone()))
                .collect();
            (key, mine)
        })
        .collect();
    let mut sessions = Vec::new();
    for (key, _) in &clients {
        let s = open(&mut c, Some(key)).await;
        assert!(ports.contains_key(s.replica.as_str()), "{}", s.replica);
        sessions.push(s);
    }
    for k in 0..before {
        for ((key, mine), s) in clients.iter().zip(&mut sessions) {
            let r = exchange(s, frame(mine, k, 0))
                .await
                .unwrap_or_else(|e| panic!("{key} frame {k}: {e}"));
            if k > 0 {
                means(&r);
            }
        }
    }
    // Every call of a key reaches the replica of its stream (and of the first GetModelInfo).
    for ((key, _), s) in clients.iter().zip(&sessions) {
        assert_eq!(model_info_replica(&mut c, key).await, s.replica, "{key}");
        let again = open(&mut c, Some(key)).await;
        assert_eq!(again.replica, s.replica, "{key}: a second stream moved");
    }
    let used: BTreeSet<&str> = sessions.iter().map(|s| s.replica.as_str()).collect();
    assert_eq!(
        used.len(),
        2,
        "the streams did not follow GetModelInfo: {used:?}"
    );

    // Kill the replica of the first key, mid-session.
    let dead = sessions[0].replica.clone();
    let alive = ports
        .keys()
        .find(|r| **r != dead)
        .map(|r| r.to_string())
        .unwrap_or_default();
    drop(replicas.remove(&dead));
    let mut moved = 0;
    for ((key, mine), s) in clients.iter().zip(&mut sessions) {
        match exchange(s, frame(mine, before, 0)).await {
            Ok(r) => {
                assert_eq!(
                    s.replica, alive,
                    "{key}: its replica is dead, yet it answered"
                );
                means(&r);
            }
            Err(st) => {
                assert_eq!(s.replica, dead, "{key}: failed on the live replica: {st}");
                assert_eq!(st.code(), Code::Internal, "{key}: through nginx: {st}");
                let failed = Instant::now();
                // Reconnect with the same key and re-warm every track with its recent poses.
                let mut fresh = open(&mut c, Some(key)).await;
                assert_eq!(fresh.replica, alive, "{key}");
                let r = exchange(&mut fresh, frame(mine, before, ring))
                    .await
                    .unwrap_or_else(|e| panic!("{key} after reconnect: {e}"));
                let waited = failed.elapsed();
                let rewarmed = means(&r);
                assert_eq!(rewarmed.len(), per_key, "{key}: every track predicts");
                assert!(waited < Duration::from_secs(1), "{key}: {waited:?}");
                // Against an unbroken stream of the same tracks, straight to the live replica.
                let mut direct =
                    PredictorClient::connect(format!("http://127.0.0.1:{}", ports[alive.as_str()]))
                        .await
                        .unwrap();
                let mut unbroken = open(&mut direct, None).await;
                let mut last = None;
                for k in 0..=before {
                    last = Some(exchange(&mut unbroken, frame(mine, k, 0)).await);
                }
                let reference = match last {
                    Some(Ok(r)) => means(&r),
                    other => panic!("reference stream: {other:?}"),
                };
                let diff = rewarmed
                    .values()
                    .zip(reference.values())
                    .flat_map(|(a, b)| a.iter().zip(b))
                    .map(|(a, b)| (a.0 - b.0).hypot(a.1 - b.1))
                    .fold(0.0, f64::max);
                println!(
                    "{key}: {dead} lost, predictions again after {:.0} ms on {alive}; re-warm vs unbroken {diff:.4} m",
                    waited.as_secs_f64() * 1e3
                );
                // The bound of the service's own re-warm test (tests/server.rs).
                assert!(
                    diff < common::REWARM_TOLERANCE_M,
                    "{key}: re-warm differs by {diff} m"
                );
                moved += 1;
            }
        }
    }
    assert!(moved > 0, "no session was on the killed replica");
}

/// A query of the prometheus HTTP API, its JSON answer.
fn prometheus_query(port: u16, query: &str) -> serde_json::Value {
    serde_json::from_str(&common::http_get(
        port,
        &format!("/api/v1/query?query={query}"),
    ))
    .unwrap_or(serde_json::Value::Null)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn prometheus_scrapes_the_active_tracks_of_a_running_server() {
    let dir = tempfile::tempdir().unwrap();
    let (port, mport, pport) = (free_port(), free_port(), free_port());
    let _server = replica("scraped", port, Some(mport));
    let _prom = prometheus(dir.path(), mport, pport);
    let addr = format!("127.0.0.1:{port}");
    wait_serving(&addr);
    // A client with 5 tracks, its stream left open.
    let mut c = PredictorClient::connect(format!("http://{addr}"))
        .await
        .unwrap();
    let mine: Tracks = long_tracks(5, 4)
        .into_iter()
        .enumerate()
        .map(|(i, t)| (format!("t{i}"), t))
        .collect();
    let mut s = open(&mut c, None).await;
    for k in 0..3 {
        exchange(&mut s, frame(&mine, k, 0)).await.unwrap();
    }
    let t0 = Instant::now();
    let value = loop {
        let v = prometheus_query(pport, "tpose_active_tracks");
        let found = v["data"]["result"][0]["value"][1]
            .as_str()
            .map(str::to_string);
        if found.as_deref() == Some("5") {
            break found;
        }
        if t0.elapsed() > Duration::from_secs(60) {
            break found;
        }
        tokio::time::sleep(Duration::from_millis(250)).await;
    };
    assert_eq!(
        value.as_deref(),
        Some("5"),
        "prometheus's tpose_active_tracks after {:?}",
        t0.elapsed()
    );
    let job = prometheus_query(pport, "up");
    assert_eq!(job["data"]["result"][0]["metric"]["job"], "tpose", "{job}");
    println!(
        "prometheus saw tpose_active_tracks = 5 after {:?}",
        t0.elapsed()
    );
}
