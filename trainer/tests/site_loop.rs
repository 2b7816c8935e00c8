//! The site loop, small: a real server logs what a real client streams (zara1's real tracks,
//! frame by frame); `tpose-train train --format mcap --init` fine-tunes the default model on the
//! log's older part; `compare` scores both on its most recent part and gives a verdict (exit 0
//! or 3, the same as its JSON); `promote` installs the candidate atomically and the running
//! server's watch picks it up without a client reconnecting.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

use std::time::Duration;

use tokio_stream::StreamExt;
use tpose::server::config::{ModelEntry, ServerConfig};
use tpose::server::registry::version_of;
use tpose_api as api;

mod common;
use common::{client, default_model, run, s, start, zara1_frames};

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn log_train_compare_promote_and_the_server_reloads() {
    let dir = tempfile::tempdir().unwrap();
    let log = dir.path().join("log");
    let served = dir.path().join("serving.onnx");
    std::fs::copy(default_model(), &served).unwrap();
    let mut cfg = ServerConfig {
        metrics_listen: String::new(),
        models_watch_s: 0.2,
        ..ServerConfig::default()
    };
    cfg.models = vec![ModelEntry {
        name: "default".into(),
        path: Some(served.clone()),
    }];
    cfg.log.dir = log.clone();
    cfg.log.flush_s = 0.2;
    let (state, addr, stop, task) = start(cfg).await;

    // One stream, each frame sent after the answer to the one before; it stays open.
    let (tx, rx) = tokio::sync::mpsc::channel(1);
    let mut c = client(&addr).await;
    let mut answers = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap()
        .into_inner();
    let mut version = String::new();
    // The version of the frame's predictions (the last one's, when none).
    let next = |resp: api::TrackResponse, version: &mut String| {
        for r in resp.results {
            if let Some(api::track_result::Result::Prediction(p)) = r.result {
                *version = p.model_version;
            }
        }
    };
    let frames = zara1_frames();
    for (i, mut f) in frames.iter().cloned().enumerate() {
        if i == 0 {
            f.options = Some(api::PredictionOptions {
                samples: Some(1),
                mode: api::RolloutMode::Mean as i32,
                ..Default::default()
            });
        }
        tx.send(f).await.unwrap();
        let resp = answers.next().await;
        next(
            resp.unwrap_or_else(|| panic!("stream ended")).unwrap(),
            &mut version,
        );
    }
    let old_version = version_of(&std::fs::read(default_model()).unwrap());
    assert_eq!(version, old_version);
    // Every frame on disk.
    let on_disk = || tpose_deploylog::read::read_frames(&log).map_or(0, |(f, _)| f.len());
    let t = std::time::Instant::now();
    while on_disk() < frames.len() {
        assert!(
            t.elapsed() < Duration::from_secs(10),
            "{} of {} frames logged",
            on_disk(),
            frames.len()
        );
        tokio::time::sleep(Duration::from_millis(50)).await;
    }

    // Fine-tune the default model on the log (its older 80 %), briefly.
    let cand = dir.path().join("candidate.onnx");
    let out = run(&[
        "train",
        "--format",
        "mcap",
        "--data",
        &s(&log),
        "--init",
        &s(&default_model()),
        "--epochs",
        "1",
        "--epochs2",
        "0",
        "--stride",
        "4",
        "--val-windows",
        "500",
        "--quiet",
        "--out",
        &s(&cand),
    ]);
    assert!(
        out.status.success(),
        "train: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let summary: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert!(
        summary["validation"]["ade"]
            .as_f64()
            .is_some_and(f64::is_finite),
        "{summary}"
    );

    // Compare on the log's most recent part: the exit code is the JSON's verdict.
    let out = run(&[
        "compare",
        "--current",
        &s(&default_model()),
        "--candidate",
        &s(&cand),
        "--data",
        &s(&log),
        "--format",
        "mcap",
    ]);
    let verdict: serde_json::Value = serde_json::from_slice(&out.stdout)
        .unwrap_or_else(|e| panic!("{e}: {}", String::from_utf8_lossy(&out.stderr)));
    assert!(
        verdict["windows"].as_u64().is_some_and(|w| w > 50),
        "{verdict}"
    );
    let replace = verdict["replace"]
        .as_bool()
        .unwrap_or_else(|| panic!("{verdict}"));
    assert_eq!(
        out.status.code(),
        Some(if replace { 0 } else { 3 }),
        "{verdict}"
    );
    // The recent part is not what training saw: its windows are fewer than the whole log's.
    let all = run(&[
        "eval",
        "--format",
        "mcap",
        "--data",
        &s(&log),
        "--predictor",
        &s(&default_model()),
        "--samples",
        "0",
        "--json",
    ]);
    let all: serde_json::Value = serde_json::from_slice(&all.stdout).unwrap();
    assert!(
        verdict["windows"].as_u64() < all["windows"].as_u64(),
        "{verdict} {all}"
    );

    // Promote (whatever the verdict: this tests the mechanism) and see the stream move on.
    let out = run(&["promote", &s(&cand), &s(&served)]);
    assert!(
        out.status.success(),
        "promote: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let new_version = version_of(&std::fs::read(&cand).unwrap());
    assert_ne!(new_version, old_version);
    let t = std::time::Instant::now();
    let mut k = 0;
    loop {
        let mut f = frames[k % frames.len()].clone();
        f.stamp = frames.last().map_or(0.0, |l| l.stamp) + 0.4 * (k + 1) as f64;
        k += 1;
        tx.send(f).await.unwrap();
        let resp = answers.next().await;
        next(
            resp.unwrap_or_else(|| panic!("stream ended")).unwrap(),
            &mut version,
        );
        if version == new_version {
            break;
        }
        assert!(
            t.elapsed() < Duration::from_secs(20),
            "the watch never loaded the promoted model"
        );
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    let m = state.metrics.render();
    assert!(
        m.contains(r#"tpose_model_reloads_total{model="default",result="loaded"} 1"#),
        "{m}"
    );
    drop(tx);
    let _ = stop.send(());
    let _ = task.await;
}
