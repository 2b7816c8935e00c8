//! Fairness between clients, and many small streams (not a test): `cargo bench --bench fairness`.
//!
//! The real `tpose-server` binary on the shipped default model, with two bearer-token clients:
//!
//! 1. `robot`, well-behaved: one stream of 20 tracks × 20 samples × 12 steps at 2.5 Hz, for 20 s,
//!    alone; then beside `hostile`: 4 streams (its `frames_in_flight`) sending worst-case frames
//!    back to back, 1000 tracks × 20 samples × 12 steps (241 000 model rows a frame, inside
//!    `limits.max_rows_per_frame`), with rate quotas lifted so that the cores' scheduler, not a
//!    quota, is what protects the robot; then the same robot stream under the hostile's token
//!    (one client: its streams share one turn, as they should). The robot's p50 / p99, and p99
//!    beside the hostile over p99 alone.
//! 2. 200 streams × 5 tracks beside 20 streams × 50 tracks (1000 tracks either way) at 2.5 Hz,
//!    20 samples × 12 steps, 10 s each: frames and predictions per second against those offered.
//!
//! Each client runs on its own runtime, as two programs would (they share the machine's cores
//! with the server, as the load generator always does here).
//!
//! Prints a markdown table. Reads `$TPOSE_DATA` (default `../shared/data`).

use std::process::{Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use tpose::server::auth::sha256_hex;
use tpose_load::{LoadReport, LoadSpec, replay_tracks, run};
use tpose_testkit::{Killer, free_port};

const ROBOT: &str = "robot-token";
const HOSTILE: &str = "hostile-token";

fn config(port: u16) -> String {
    format!(
        r#"listen = "127.0.0.1:{port}"
metrics_listen = ""
inference_threads = 2

[[auth.clients]]
name = "robot"
sha256 = "{}"

[[auth.clients]]
name = "hostile"
sha256 = "{}"

[quotas.clients.hostile]
frames_per_s = 1e9
rows_per_s = 1e12
"#,
        sha256_hex(ROBOT),
        sha256_hex(HOSTILE)
    )
}

fn spec(
    addr: &str,
    token: &str,
    streams: usize,
    tracks: usize,
    rate_hz: f64,
    secs: f64,
) -> LoadSpec {
    LoadSpec {
        addr: addr.to_string(),
        streams,
        tracks_per_stream: tracks,
        rate_hz,
        seconds: secs,
        samples: 20,
        horizon_steps: 12,
        dt: 0.4,
        hold_s: 0.0,
        clients: 1,
        tokens: vec![token.to_string()],
        reconnect: false,
    }
}

/// A load run as another program would: on its own thread and runtime. On the robot's runtime
/// the hostile client's decoding of its 1000-track answers held the workers that the robot's
/// answers waited for, and the robot's latency measured the two clients' shared queue, not the
/// server.
fn elsewhere(
    spec: LoadSpec,
    tracks: Arc<Vec<Vec<tpose_core::pose::Pose>>>,
) -> std::thread::JoinHandle<LoadReport> {
    std::thread::spawn(move || {
        match tokio::runtime::Builder::new_multi_thread()
            .worker_threads(2)
            .enable_all()
            .build()
        {
            Ok(rt) => rt.block_on(run(spec, tracks)),
            Err(e) => {
                eprintln!("the hostile client's runtime: {e}");
                LoadReport::default()
            }
        }
    })
}

fn row(label: &str, r: &LoadReport) -> String {
    format!(
        "| {label} | {} | {:.1} | {:.1} | {:.1} | {} |",
        r.frames,
        r.p50_ms,
        r.p99_ms,
        r.predictions_per_s,
        r.stream_errors + r.track_errors
    )
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let dir = match tempfile::tempdir() {
        Ok(d) => d,
        Err(e) => return eprintln!("{e}"),
    };
    let port = free_port();
    let path = dir.path().join("tpose.toml");
    if let Err(e) = std::fs::write(&path, config(port)) {
        return eprintln!("{e}");
    }
    let server = Command::new(env!("CARGO_BIN_EXE_tpose-server"))
        .arg("--config")
        .arg(&path)
        .current_dir(env!("CARGO_MANIFEST_DIR"))
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn();
    let _server = match server {
        Ok(s) => Killer(s),
        Err(e) => return eprintln!("tpose-server: {e}"),
    };
    let addr = format!("http://127.0.0.1:{port}");
    let t0 = std::time::Instant::now();
    while tpose_api::predictor_client::PredictorClient::connect(addr.clone())
        .await
        .is_err()
    {
        if t0.elapsed() > Duration::from_secs(60) {
            return eprintln!("the server did not start");
        }
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    let eth = tpose_core::data_root().join("eth-ucy");
    let tracks = match replay_tracks(&[eth.join("zara1/test"), eth.join("univ/test")], 20) {
        Ok(t) if !t.is_empty() => Arc::new(t),
        _ => return eprintln!("no data at {}", eth.display()),
    };
    let cpu = tpose_load::cpu_model();
    println!(
        "machine: {cpu}, {} cores; tpose-server, default model, inference_threads = 2\n",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
    );

    // 1. The robot alone, beside the hostile client, and under the hostile's own name.
    println!(
        "| robot: 1 stream × 20 tracks at 2.5 Hz, 20 s | frames | p50 (ms) | p99 (ms) | predictions/s | errors |\n|---|---|---|---|---|---|"
    );
    let alone = run(spec(&addr, ROBOT, 1, 20, 2.5, 20.0), tracks.clone()).await;
    println!("{}", row("alone", &alone));
    let mut beside = Vec::new();
    for (label, token) in [
        ("beside the hostile client", ROBOT),
        ("under the hostile's token (one client)", HOSTILE),
    ] {
        let hostile = elsewhere(spec(&addr, HOSTILE, 4, 1000, 0.0, 26.0), tracks.clone());
        // The hostile streams are warm (their tracks past warming up) before the robot starts.
        tokio::time::sleep(Duration::from_secs(3)).await;
        let robot = run(spec(&addr, token, 1, 20, 2.5, 20.0), tracks.clone()).await;
        println!("{}", row(label, &robot));
        let h = hostile.join().unwrap_or_default();
        println!(
            "| … the hostile client meanwhile: 4 streams × 1000 tracks back to back | {} | {:.1} | {:.1} | {:.1} | {} |",
            h.frames,
            h.p50_ms,
            h.p99_ms,
            h.predictions_per_s,
            h.stream_errors + h.track_errors
        );
        beside.push(robot.p99_ms);
    }
    println!(
        "\nrobot p99 beside the hostile client / alone: {:.2} (under the hostile's token: {:.2})\n",
        beside[0] / alone.p99_ms,
        beside[1] / alone.p99_ms
    );

    // 2. Many small streams against few large ones, the same tracks at the same rate.
    println!(
        "| 1000 tracks at 2.5 Hz, 10 s | offered frames/s | frames/s | predictions/s | p50 (ms) | p99 (ms) | errors |\n|---|---|---|---|---|---|---|"
    );
    for (streams, per) in [(200usize, 5usize), (20, 50)] {
        let r = run(spec(&addr, ROBOT, streams, per, 2.5, 10.0), tracks.clone()).await;
        println!(
            "| {streams} streams × {per} tracks | {:.0} | {:.1} | {:.0} | {:.1} | {:.1} | {} |",
            r.offered_frames_per_s,
            r.frames_per_s,
            r.predictions_per_s,
            r.p50_ms,
            r.p99_ms,
            r.stream_errors + r.track_errors
        );
    }
}
