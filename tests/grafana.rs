//! The shipped Grafana dashboard (`deploy/grafana/dashboards/tpose.json`) against the real
//! thing: Debian's prometheus, running `deploy/prometheus/prometheus.yml`, scrapes a
//! `tpose-server` under load (two streams of real tracks at 2.5 Hz, one over its tracks quota,
//! a model reload midway), and every panel's query, with Grafana's interval variable set,
//! returns series.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use common::prometheus::prometheus;
use common::{Killer, free_port, wait_serving};
use tpose_load::{LoadSpec, replay_tracks, run};

fn root() -> &'static Path {
    Path::new(env!("CARGO_MANIFEST_DIR"))
}

/// Every target's PromQL in a dashboard, with the panel's title.
fn queries(dashboard: &serde_json::Value) -> Vec<(String, String)> {
    let mut out = Vec::new();
    for p in dashboard["panels"].as_array().into_iter().flatten() {
        for t in p["targets"].as_array().into_iter().flatten() {
            if let Some(e) = t["expr"].as_str() {
                out.push((
                    p["title"].as_str().unwrap_or("?").to_string(),
                    e.to_string(),
                ));
            }
        }
    }
    out
}

/// An instant query of prometheus's HTTP API: how many series it returned (None: an error).
fn series(port: u16, query: &str) -> Option<usize> {
    let path = format!("/api/v1/query?query={}", urlencode(query));
    let v: serde_json::Value = serde_json::from_str(&common::http_get(port, &path)).ok()?;
    (v["status"] == "success").then(|| v["data"]["result"].as_array().map_or(0, Vec::len))
}

fn urlencode(s: &str) -> String {
    s.bytes()
        .map(|b| match b {
            b'A'..=b'Z' | b'a'..=b'z' | b'0'..=b'9' | b'-' | b'_' | b'.' | b'~' => {
                (b as char).to_string()
            }
            _ => format!("%{b:02X}"),
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn every_dashboard_panel_returns_series_from_a_prometheus_scraping_a_loaded_server() {
    let dashboard: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(root().join("deploy/grafana/dashboards/tpose.json")).unwrap(),
    )
    .unwrap();
    let queries = queries(&dashboard);
    assert!(queries.len() >= 12, "{queries:?}");

    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("default.onnx");
    std::fs::copy(root().join("models/default.onnx"), &model).unwrap();
    let (port, mport, pport) = (free_port(), free_port(), free_port());
    let server = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .arg("--listen")
        .arg(format!("127.0.0.1:{port}"))
        .arg(format!("--metrics-listen=127.0.0.1:{mport}"))
        .arg("--model")
        .arg(format!("default={}", model.display()))
        // 20 tracks against a quota of 15: the refusals panel has something to show.
        .args(["--set", "quotas.default.tracks=15"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let server_pid = server.id();
    let _server = Killer(server);
    let _prom = prometheus(dir.path(), mport, pport);
    wait_serving(&format!("127.0.0.1:{port}"));

    let eth = tpose_core::data_root().join("eth-ucy");
    let tracks = replay_tracks(&[eth.join("zara1/test"), eth.join("univ/test")], 40).unwrap();
    let spec = LoadSpec {
        addr: format!("http://127.0.0.1:{port}"),
        streams: 2,
        tracks_per_stream: 10,
        rate_hz: 2.5,
        seconds: 60.0,
        samples: 20,
        horizon_steps: 12,
        dt: 0.4,
        hold_s: 0.0,
        clients: 1,
        tokens: Vec::new(),
        reconnect: false,
    };
    let load = tokio::spawn(run(spec, std::sync::Arc::new(tracks)));
    // A reload midway, of a changed file: the reloads panel counts it.
    tokio::time::sleep(Duration::from_secs(5)).await;
    std::fs::copy(root().join("models/default-eth-ucy.onnx"), &model).unwrap();
    assert!(
        Command::new("kill")
            .args(["-HUP", &server_pid.to_string()])
            .status()
            .unwrap()
            .success()
    );

    // Grafana's $__rate_interval is at least four scrape intervals; 20 s here.
    let t0 = Instant::now();
    let missing = loop {
        let missing: Vec<&(String, String)> = queries
            .iter()
            .filter(|(_, q)| {
                series(pport, &q.replace("$__rate_interval", "20s")).is_none_or(|n| n == 0)
            })
            .collect();
        if missing.is_empty() || t0.elapsed() > Duration::from_secs(50) {
            break missing;
        }
        tokio::time::sleep(Duration::from_secs(2)).await;
    };
    assert!(
        missing.is_empty(),
        "panels whose queries returned no series after {:?}: {missing:#?}",
        t0.elapsed()
    );
    println!(
        "all {} panel queries returned series after {:?}",
        queries.len(),
        t0.elapsed()
    );
    load.abort();
}
