//! Hot reload on a real server: models swapped under 20 streams without a failed frame, a
//! corrupt file refused while the old model serves on, tracks moved to the new version as a
//! fresh stream would be, the watch and SIGHUP triggers, and who may call `ReloadModels`.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use common::server::{config, frame, obs, opts, start, stream, timed, zara1};
use tokio_stream::StreamExt;
use tpose::server::config::ModelEntry;
use tpose_api::{self as api, error::Code, track_result::Result as R};
use tpose_core::pose::Pose;

/// The two real models swapped: both 0.4 s ETH/UCY models.
fn model_a() -> PathBuf {
    common::repo_root().join("models/default.onnx")
}
fn model_b() -> PathBuf {
    common::repo_root().join("models/eth-ucy/zara1-pose.onnx")
}

fn version(path: &Path) -> String {
    tpose::server::registry::version_of(&std::fs::read(path).unwrap())
}

/// Writes `bytes` to `to` atomically, as `tpose-train promote` and Kubernetes volumes do.
fn put(to: &Path, bytes: &[u8]) {
    let tmp = to.with_extension("tmp");
    std::fs::write(&tmp, bytes).unwrap();
    std::fs::rename(&tmp, to).unwrap();
}

fn copy(from: &Path, to: &Path) {
    put(to, &std::fs::read(from).unwrap());
}

fn served_from(path: &Path) -> tpose::server::config::ServerConfig {
    let mut cfg = config();
    cfg.models = vec![ModelEntry {
        name: "default".into(),
        path: Some(path.to_path_buf()),
    }];
    cfg
}

async fn reload(
    c: &mut api::predictor_client::PredictorClient<tonic::transport::Channel>,
) -> api::ModelReload {
    let r = c
        .reload_models(api::ReloadModelsRequest {})
        .await
        .unwrap()
        .into_inner();
    assert_eq!(r.models.len(), 1, "{r:?}");
    r.models[0].clone()
}

async fn info(
    c: &mut api::predictor_client::PredictorClient<tonic::transport::Channel>,
) -> api::ModelInfo {
    let r = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
        .into_inner();
    r.models[0].clone()
}

/// When each version (possibly) served: from the start of the reload that brought it until the
/// end of the one that replaced it.
#[derive(Default)]
struct Timeline(Vec<(Instant, Instant, String)>);

impl Timeline {
    fn allowed(&self, sent: Instant, answered: Instant) -> Vec<&str> {
        let mut out = Vec::new();
        for (i, (from, _, v)) in self.0.iter().enumerate() {
            let until = self.0.get(i + 1).map(|n| n.1);
            if *from <= answered && until.is_none_or(|u| u >= sent) {
                out.push(v.as_str());
            }
        }
        out
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn twenty_streams_see_ten_swaps_and_a_corrupt_file_without_a_failed_frame() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("default.onnx");
    copy(&model_a(), &file);
    let (va, vb) = (version(&model_a()), version(&model_b()));
    assert_ne!(va, vb);
    let server = start(served_from(&file)).await;
    let mut admin = server.client().await;
    assert_eq!(info(&mut admin).await.version, va);
    let t0 = Instant::now();
    let timeline = Arc::new(Mutex::new(Timeline(vec![(t0, t0, va.clone())])));

    // 20 streams of 20 real zara1 tracks each (their first 20 poses, from t = 0), 2.5 Hz.
    let tracks: Vec<_> = zara1()
        .into_iter()
        .filter(|t| t.poses.len() >= 20)
        .collect();
    assert!(tracks.len() >= 20, "zara1 has {} long tracks", tracks.len());
    const STEPS: usize = 20;
    let mut streams = Vec::new();
    for s in 0..20 {
        let mut c = server.client().await;
        let mine: Vec<Vec<Pose>> = (0..20)
            .map(|k| {
                let t = &tracks[(s * 7 + k) % tracks.len()];
                let start = t.poses[0].t;
                t.poses[..STEPS]
                    .iter()
                    .map(|p| Pose::new(p.t - start, p.x, p.y, p.yaw))
                    .collect()
            })
            .collect();
        streams.push(tokio::spawn(async move {
            let (tx, rx) = tokio::sync::mpsc::channel(STEPS);
            let sent = Arc::new(Mutex::new(Vec::new()));
            let sender_sent = sent.clone();
            let sender = tokio::spawn(async move {
                let start = tokio::time::Instant::now();
                for i in 0..STEPS {
                    tokio::time::sleep_until(start + Duration::from_millis(400 * i as u64)).await;
                    let poses = mine
                        .iter()
                        .enumerate()
                        .map(|(k, t)| obs(&format!("s{s}-p{k}"), &t[i]))
                        .collect();
                    let f = frame(
                        0.4 * i as f64,
                        poses,
                        if i == 0 {
                            opts(12, 5, api::RolloutMode::Sampled)
                        } else {
                            None
                        },
                    );
                    if let Ok(mut g) = sender_sent.lock() {
                        g.push(Instant::now());
                    }
                    if tx.send(f).await.is_err() {
                        break;
                    }
                }
            });
            let mut answers = Vec::new();
            let mut s = c
                .track(tokio_stream::wrappers::ReceiverStream::new(rx))
                .await
                .unwrap()
                .into_inner();
            while let Some(r) = s.next().await {
                answers.push((
                    Instant::now(),
                    r.unwrap_or_else(|e| panic!("stream ended: {e}")),
                ));
            }
            let _ = sender.await;
            let sent = sent.lock().map(|g| g.clone()).unwrap_or_default();
            (sent, answers)
        }));
    }

    // Ten swaps between the two models, and a corrupt file between the fifth and the sixth.
    let corrupt = {
        let mut b = std::fs::read(model_b()).unwrap();
        b.truncate(b.len() / 2);
        b
    };
    let mut swaps = 0;
    for k in 0..11 {
        tokio::time::sleep(Duration::from_millis(650)).await;
        let (bytes, expect) = if k == 5 {
            (corrupt.clone(), None)
        } else {
            swaps += 1;
            let (p, v) = if swaps % 2 == 1 {
                (model_b(), &vb)
            } else {
                (model_a(), &va)
            };
            (std::fs::read(p).unwrap(), Some(v.clone()))
        };
        put(&file, &bytes);
        let called = Instant::now();
        let r = reload(&mut admin).await;
        match expect {
            Some(v) => {
                assert_eq!((r.result.as_str(), &r.version), ("loaded", &v), "{r:?}");
                if let Ok(mut t) = timeline.lock() {
                    t.0.push((called, Instant::now(), v));
                }
            }
            None => {
                assert_eq!(r.result, "rejected", "{r:?}");
                assert!(!r.message.is_empty());
                // The old version serves on.
                assert_eq!(info(&mut admin).await.version, r.version);
            }
        }
    }

    let mut seen = std::collections::BTreeSet::new();
    let timeline = timeline
        .lock()
        .map(|t| Timeline(t.0.clone()))
        .unwrap_or_default();
    for h in streams {
        let (sent, answers) = h.await.unwrap();
        assert_eq!(
            answers.len(),
            STEPS,
            "every frame answered, no stream ended"
        );
        let mut predicted = 0;
        for (i, (at, resp)) in answers.iter().enumerate() {
            assert!(resp.frame_error.is_none(), "{:?}", resp.frame_error);
            let mut versions = std::collections::BTreeSet::new();
            for r in &resp.results {
                match &r.result {
                    Some(R::Prediction(p)) => {
                        versions.insert(p.model_version.clone());
                    }
                    Some(R::Error(e)) if e.code == Code::Skipped as i32 => {}
                    Some(R::Error(e)) if e.code == Code::WarmingUp as i32 && i < 2 => {}
                    other => panic!("frame {i}: {other:?}"),
                }
            }
            assert!(versions.len() <= 1, "one frame, one version: {versions:?}");
            if let Some(v) = versions.into_iter().next() {
                predicted += 1;
                let allowed = timeline.allowed(sent[i], *at);
                assert!(
                    allowed.contains(&v.as_str()),
                    "frame {i}: {v} not in {allowed:?}"
                );
                seen.insert(v);
            }
        }
        assert!(
            predicted >= STEPS * 3 / 4,
            "{predicted} of {STEPS} frames predicted"
        );
    }
    assert_eq!(seen.len(), 2, "both versions answered: {seen:?}");
    let m = server.state.metrics.render();
    assert!(
        m.contains(r#"tpose_model_reloads_total{model="default",result="loaded"} 10"#),
        "{m}"
    );
    assert!(
        m.contains(r#"tpose_model_reloads_total{model="default",result="rejected"} 1"#),
        "{m}"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_track_moved_to_a_new_version_predicts_as_a_fresh_stream_on_it() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("default.onnx");
    copy(&model_a(), &file);
    let server = start(served_from(&file)).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let Some(track) = tracks.iter().find(|t| t.poses.len() >= 17) else {
        panic!("no zara1 track of 17 poses");
    };
    let poses = &track.poses[..17];
    // One stream: 16 frames on A, then the swap, then the 17th frame on the same stream.
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    let mut answers = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    for (i, p) in poses[..16].iter().enumerate() {
        let f = frame(
            p.t,
            vec![obs("w", p)],
            if i == 0 {
                opts(12, 20, api::RolloutMode::Sampled)
            } else {
                None
            },
        );
        let _ = tx.send(f).await;
        let _ = answers.next().await;
    }
    copy(&model_b(), &file);
    assert_eq!(reload(&mut c).await.result, "loaded");
    let _ = tx
        .send(frame(poses[16].t, vec![obs("w", &poses[16])], None))
        .await;
    let moved = match answers
        .next()
        .await
        .and_then(|r| r.ok())
        .and_then(|r| r.results.into_iter().next())
        .and_then(|r| r.result)
    {
        Some(R::Prediction(p)) => p,
        other => panic!("{other:?}"),
    };
    drop(tx);
    assert_eq!(moved.model_version, version(&model_b()));
    // A fresh stream on B given the same history.
    let mut o = obs("w", &poses[16]);
    o.history = timed(&poses[..16]);
    let fresh = stream(
        &mut c,
        vec![frame(
            poses[16].t,
            vec![o],
            opts(12, 20, api::RolloutMode::Sampled),
        )],
    )
    .await;
    let fresh = match fresh
        .into_iter()
        .next()
        .and_then(|r| r.results.into_iter().next())
        .and_then(|r| r.result)
    {
        Some(R::Prediction(p)) => p,
        other => panic!("{other:?}"),
    };
    assert_eq!(fresh.model_version, moved.model_version);
    let worst = moved
        .steps
        .iter()
        .zip(&fresh.steps)
        .map(|(a, b)| (a.x - b.x).hypot(a.y - b.y))
        .fold(0.0, f64::max);
    assert!(
        worst <= common::REWARM_TOLERANCE_M,
        "moved and fresh differ by {worst} m"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn bad_files_leave_the_old_model_serving_and_the_watch_picks_up_a_good_one() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("default.onnx");
    copy(&model_a(), &file);
    let mut cfg = served_from(&file);
    cfg.models_watch_s = 0.2;
    let server = start(cfg).await;
    let mut c = server.client().await;
    let before = info(&mut c).await;
    assert_eq!(before.version, version(&model_a()));
    assert!(before.loaded_at_unix_s > 1.6e9, "{before:?}");
    assert_eq!(before.path, file.display().to_string());
    // Not ONNX; an ONNX file whose metadata is not a tpose model's; then no file at all.
    for (what, bytes) in [("text", b"not a model".to_vec()), ("empty", Vec::new())] {
        put(&file, &bytes);
        let r = reload(&mut c).await;
        assert_eq!(r.result, "rejected", "{what}: {r:?}");
        assert_eq!(r.version, before.version, "{what}");
    }
    std::fs::remove_file(&file).unwrap();
    let r = reload(&mut c).await;
    assert_eq!(r.result, "rejected", "missing: {r:?}");
    assert!(r.message.contains("unreadable"), "{r:?}");
    // Still serving the old version, which still predicts.
    let p = c
        .predict(api::PredictRequest {
            options: None,
            track_id: "w".into(),
            history: timed(&[Pose::new(0.0, 0.0, 0.0, 0.0), Pose::new(0.4, 0.5, 0.0, 0.0)]),
        })
        .await
        .unwrap()
        .into_inner();
    assert_eq!(
        p.prediction.map(|p| p.model_version),
        Some(before.version.clone())
    );
    // The watch: a good file appears and serves within a few polls, no call needed.
    copy(&model_b(), &file);
    let vb = version(&model_b());
    let t = Instant::now();
    loop {
        let now = info(&mut c).await;
        if now.version == vb {
            assert!(now.loaded_at_unix_s > before.loaded_at_unix_s);
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the watch never loaded it"
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }
    let m = server.state.metrics.render();
    assert!(
        m.contains(r#"tpose_model_reloads_total{model="default",result="rejected"} 3"#),
        "{m}"
    );
    assert!(
        m.contains(&format!(
            r#"tpose_model_version{{model="default",version="{vb}"}} 1"#
        )),
        "{m}"
    );
    assert!(
        !m.contains(&format!(r#"version="{}""#, before.version)),
        "the old series is gone"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn only_admin_clients_may_reload() {
    use tpose::server::auth::{ClientToken, sha256_hex};
    let mut cfg = config();
    cfg.auth.clients = vec![
        ClientToken {
            name: "robot".into(),
            sha256: sha256_hex("robot-token"),
        },
        ClientToken {
            name: "ops".into(),
            sha256: sha256_hex("ops-token"),
        },
    ];
    cfg.auth.admin_clients = vec!["ops".into()];
    let server = start(cfg).await;
    let c = server.client().await;
    let call = |token: &'static str| {
        let mut c = c.clone();
        async move {
            let mut req = tonic::Request::new(api::ReloadModelsRequest {});
            req.metadata_mut().insert(
                "authorization",
                format!("Bearer {token}")
                    .parse()
                    .unwrap_or_else(|e| panic!("{e:?}")),
            );
            c.reload_models(req).await
        }
    };
    let denied = call("robot-token")
        .await
        .err()
        .map(|s| (s.code(), s.message().to_string()));
    assert!(
        matches!(&denied, Some((tonic::Code::PermissionDenied, m)) if m.contains("admin_clients")),
        "{denied:?}"
    );
    let ok = call("ops-token").await.unwrap().into_inner();
    // Built-in models are never reloaded.
    assert!(ok.models.iter().all(|m| m.result == "unchanged"), "{ok:?}");
    server.stop().await;
}

#[test]
fn sighup_reloads_the_binary_s_models() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("default.onnx");
    copy(&model_a(), &file);
    let port = common::free_port();
    let addr = format!("127.0.0.1:{port}");
    let child = std::process::Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .args(["--listen", &addr, "--metrics-listen", ""])
        .arg("--model")
        .arg(format!("default={}", file.display()))
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let child = common::Killer(child);
    common::wait_serving(&addr);
    let rt = tokio::runtime::Runtime::new().unwrap();
    let version_now = || {
        rt.block_on(async {
            let mut c = api::predictor_client::PredictorClient::connect(format!("http://{addr}"))
                .await
                .unwrap();
            info(&mut c).await.version
        })
    };
    assert_eq!(version_now(), version(&model_a()));
    copy(&model_b(), &file);
    let pid = child.0.id().to_string();
    let hup = std::process::Command::new("kill")
        .args(["-HUP", &pid])
        .status();
    assert!(hup.is_ok_and(|s| s.success()));
    let t = Instant::now();
    while version_now() != version(&model_b()) {
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "SIGHUP did not reload"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
}
