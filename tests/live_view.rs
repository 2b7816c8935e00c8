//! The live view on a real server with client identities on: its gate refuses a viewer with no
//! token (401), a client that is no admin (403), what is no HTTP (400) and one viewer too many
//! (503); an independent Foxglove viewer (npm `@foxglove/ws-protocol` over `ws`, in
//! `tests/node/`) subscribes to the scene of a robot's Track stream of zara1's real people,
//! decodes each message with the schema the server advertised, and every scene it gets is the
//! server's answer to that frame: one entity per predicted person, at its observed pose, its
//! mean path through the answer's steps and its ellipses at the answer's region radii.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;
use std::io::{BufRead, Read, Write};
use std::net::SocketAddr;
use std::process::{Command, Stdio};
use std::time::Duration;

use serde_json::Value;
use tpose::server::auth::{ClientToken, sha256_hex};
use tpose::server::live_view::LiveViewSettings;
use tpose_api as api;

const ROBOT: &str = "robot-token";
const OPS: &str = "ops-token";

/// The status code of a WebSocket upgrade request to `addr` at `path` with `extra` headers.
fn upgrade(addr: SocketAddr, path: &str, extra: &str) -> u16 {
    let mut s = std::net::TcpStream::connect(addr).unwrap();
    s.set_read_timeout(Some(Duration::from_secs(10))).unwrap();
    let req = format!(
        "GET {path} HTTP/1.1\r\nHost: 127.0.0.1\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n{extra}\r\n"
    );
    s.write_all(req.as_bytes()).unwrap();
    status_line(&mut s)
}

fn status_line(s: &mut std::net::TcpStream) -> u16 {
    let mut head = Vec::new();
    let mut b = [0u8; 1];
    while !head.ends_with(b"\r\n") && s.read(&mut b).unwrap_or(0) == 1 {
        head.push(b[0]);
    }
    let line = String::from_utf8_lossy(&head);
    line.split_whitespace()
        .nth(1)
        .and_then(|c| c.parse().ok())
        .unwrap_or_else(|| panic!("no status line: {line:?}"))
}

/// A number of a decoded message, whatever protobufjs named the field.
fn num(v: &Value) -> f64 {
    v.as_f64().unwrap_or(0.0)
}

fn field<'a>(v: &'a Value, snake: &str) -> &'a Value {
    let camel: String = snake
        .split('_')
        .enumerate()
        .map(|(i, w)| {
            if i == 0 {
                w.to_string()
            } else {
                w[..1].to_uppercase() + &w[1..]
            }
        })
        .collect();
    v.get(snake)
        .or_else(|| v.get(&camel))
        .unwrap_or_else(|| panic!("no `{snake}` in {v}"))
}

fn xy(p: &Value) -> (f64, f64) {
    (num(field(p, "x")), num(field(p, "y")))
}

fn stamp_ms(ts: &Value) -> i64 {
    (num(field(ts, "seconds")) * 1000.0 + num(field(ts, "nanos")) / 1e6).round() as i64
}

/// One decoded scene against the server's answer to its frame.
fn check_scene(scene: &Value, req: &api::TrackRequest, answer: &api::TrackResponse) -> usize {
    let predicted: BTreeMap<&str, &api::Prediction> = answer
        .results
        .iter()
        .filter_map(|r| match &r.result {
            Some(api::track_result::Result::Prediction(p)) => Some((r.track_id.as_str(), p)),
            _ => None,
        })
        .collect();
    let observed: BTreeMap<&str, &api::Observation> =
        req.poses.iter().map(|o| (o.track_id.as_str(), o)).collect();
    let entities = field(scene, "entities").as_array().unwrap();
    assert_eq!(entities.len(), predicted.len(), "one entity per prediction");
    for e in entities {
        let id = field(e, "id").as_str().unwrap();
        let p = predicted
            .get(id)
            .unwrap_or_else(|| panic!("entity {id} was not predicted"));
        let o = observed[id];
        assert_eq!(field(e, "frame_id").as_str(), Some("map"));
        let cyl = &field(e, "cylinders")[0];
        let (cx, cy) = xy(field(field(cyl, "pose"), "position"));
        assert!(
            (cx - o.x).abs() < 1e-9 && (cy - o.y).abs() < 1e-9,
            "{id} at its pose"
        );
        assert_eq!(field(&field(e, "texts")[0], "text").as_str(), Some(id));
        let lines = field(e, "lines").as_array().unwrap();
        assert_eq!(
            lines.len(),
            1 + 2 * p.steps.len(),
            "{id}: the path and 2 ellipses a step"
        );
        let mean = field(&lines[0], "points").as_array().unwrap();
        assert_eq!(mean.len(), 1 + p.steps.len());
        for (q, s) in mean[1..].iter().zip(&p.steps) {
            let (x, y) = xy(q);
            assert!(
                (x - s.x).abs() < 1e-9 && (y - s.y).abs() < 1e-9,
                "{id}: mean path"
            );
        }
        for (k, s) in p.steps.iter().enumerate() {
            let det = s.cov_xx * s.cov_yy - s.cov_xy * s.cov_xy;
            for (line, r) in [
                (&lines[1 + 2 * k], s.region_radius_1sigma),
                (&lines[2 + 2 * k], s.region_radius_2sigma),
            ] {
                for q in field(line, "points").as_array().unwrap() {
                    let (dx, dy) = (xy(q).0 - s.x, xy(q).1 - s.y);
                    let m2 =
                        (s.cov_yy * dx * dx - 2.0 * s.cov_xy * dx * dy + s.cov_xx * dy * dy) / det;
                    assert!(
                        (m2.sqrt() - r).abs() < 1e-6 * r.max(1.0),
                        "{id} step {k}: ellipse at Mahalanobis {} for region radius {r}",
                        m2.sqrt()
                    );
                }
            }
        }
    }
    entities.len()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn an_independent_foxglove_viewer_sees_the_answers_and_the_gate_admits_admins_only() {
    let node_modules = tpose_testkit::node_modules();
    let mut cfg = common::server::config();
    cfg.auth.clients = vec![
        ClientToken {
            name: "robot".into(),
            sha256: sha256_hex(ROBOT),
        },
        ClientToken {
            name: "ops".into(),
            sha256: sha256_hex(OPS),
        },
    ];
    cfg.auth.admin_clients = vec!["ops".into()];
    cfg.foxglove = LiveViewSettings {
        enabled: true,
        listen: "127.0.0.1:0".into(),
        max_viewers: 1,
        ..LiveViewSettings::default()
    };
    let server = common::server::start(cfg).await;
    let live = server.state.live.as_ref().unwrap();
    assert!(common::eventually(10.0, || live.local_addr().is_some()).await);
    let view = live.local_addr().unwrap();

    // The gate, before anyone streams.
    assert_eq!(upgrade(view, "/", ""), 401, "no token");
    assert_eq!(upgrade(view, "/?token=nonsense", ""), 401, "unknown token");
    let robot = format!("Authorization: Bearer {ROBOT}\r\n");
    assert_eq!(upgrade(view, "/", &robot), 403, "a client that is no admin");
    let mut junk = std::net::TcpStream::connect(view).unwrap();
    junk.write_all(b"hello there\r\n\r\n").unwrap();
    assert_eq!(status_line(&mut junk), 400, "no HTTP");
    assert_eq!(
        upgrade(view, &format!("/?token={OPS}"), ""),
        101,
        "an admin's token in the query, as a browser viewer sends it"
    );

    // A robot's stream; its first frame opens the session (and its channel).
    let mut ccfg = tpose_client::ClientConfig::new(server.addr.clone());
    ccfg.token = Some(ROBOT.into());
    let client = tpose_client::Client::connect(&ccfg).await.unwrap();
    let mut stream = client.track();
    let frames = tpose_testkit::zara1_frames();
    let mut sent: BTreeMap<i64, (api::TrackRequest, api::TrackResponse)> = BTreeMap::new();
    let first = frames[0].clone();
    let a = stream.call(first.clone()).await.unwrap();
    sent.insert((first.stamp * 1000.0).round() as i64, (first, a));

    let want = 8;
    let mut viewer = common::Killer(
        Command::new("node")
            .arg(common::repo_root().join("tests/node/foxglove_viewer.cjs"))
            .arg(format!("ws://{view}"))
            .arg(OPS)
            .arg(want.to_string())
            .env("NODE_PATH", &node_modules)
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .expect("node (Node.js 20 or newer) runs the test's viewer"),
    );
    let (tx, rx) = std::sync::mpsc::channel::<Value>();
    let out = viewer.0.stdout.take().unwrap();
    std::thread::spawn(move || {
        for line in std::io::BufReader::new(out).lines().map_while(Result::ok) {
            if let Ok(v) = serde_json::from_str::<Value>(&line) {
                let _ = tx.send(v);
            }
        }
    });
    let subscribed = rx.recv_timeout(Duration::from_secs(30)).unwrap();
    assert!(
        subscribed["subscribed"]
            .as_str()
            .is_some_and(|t| t.starts_with("/tpose/sessions/")),
        "{subscribed}"
    );
    assert_eq!(subscribed["schema"], "foxglove.SceneUpdate");
    assert_eq!(
        upgrade(view, &format!("/?token={OPS}"), ""),
        503,
        "foxglove.max_viewers = 1 and one is connected"
    );

    for f in frames.into_iter().skip(1).take(400) {
        let a = stream.call(f.clone()).await.unwrap();
        sent.insert((f.stamp * 1000.0).round() as i64, (f, a));
        if viewer.0.try_wait().unwrap().is_some() {
            break;
        }
    }
    let status = viewer.0.wait().unwrap();
    let mut err = String::new();
    let _ = viewer.0.stderr.take().unwrap().read_to_string(&mut err);
    assert!(status.success(), "viewer: {status}: {err}");
    let scenes: Vec<Value> = rx.iter().filter(|v| v.get("scene").is_some()).collect();
    assert_eq!(scenes.len(), want, "every message decoded");
    let mut people = 0;
    for m in &scenes {
        assert_eq!(m["topic"], subscribed["subscribed"]);
        assert!(m["log_time"].as_str().unwrap().parse::<u64>().unwrap() > 0);
        let scene = &m["scene"];
        let deletion = &field(scene, "deletions")[0];
        let at = stamp_ms(field(deletion, "timestamp"));
        let (req, answer) = sent
            .get(&at)
            .unwrap_or_else(|| panic!("a scene at {at} ms, which no frame had"));
        people += check_scene(scene, req, answer);
    }
    assert!(people > 0, "the scenes held predicted people");
    drop(stream);
    drop(client);
    server.stop().await;
}
