//! End-to-end service benchmark (not a test): `cargo bench --bench serve`.
//!
//! 1. One track, 20 samples × 12 steps, one frame per 0.4 s grid step sent as soon as the last
//!    answer came: latency from send to reply, p50 / p99.
//! 2. N tracks at 2.5 Hz (streams of 10 tracks, each stream sending a frame every 400 ms) replaying
//!    real ETH/UCY tracks, for 10 s per level: p50 / p95 / p99 latency per frame; the largest N
//!    with p99 < 100 ms is what this machine sustains.
//!
//! Prints a markdown table. Reads `$TPOSE_DATA` (default `../shared/data`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tpose::api::{self, predictor_client::PredictorClient};
use tpose::data::{LoadOptions, load};
use tpose::pose::Pose;
use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;

fn pct(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn options() -> Option<api::PredictionOptions> {
    Some(api::PredictionOptions {
        horizon_steps: Some(12),
        samples: Some(20),
        seed: Some(1),
        ..Default::default()
    })
}

/// One stream of `people` persons replaying `tracks`, a frame every `period` for `secs`.
async fn stream_load(
    addr: String,
    tracks: Arc<Vec<Vec<Pose>>>,
    first: usize,
    people: usize,
    period: Duration,
    secs: f64,
    phase: Duration,
) -> (Vec<f64>, usize) {
    // Robots are not synchronised: each stream starts at its own phase of the period.
    tokio::time::sleep(phase).await;
    let Ok(mut c) = PredictorClient::connect(addr).await else {
        return (Vec::new(), 1);
    };
    let (tx, rx) = mpsc::channel(4);
    let Ok(resp) = c.track(ReceiverStream::new(rx)).await else {
        return (Vec::new(), 1);
    };
    let mut inbound = resp.into_inner();
    let mut lat = Vec::new();
    let mut errors = 0;
    let mut cursor: Vec<(usize, usize, usize)> = (0..people)
        .map(|i| ((first + i) % tracks.len(), 0, 0))
        .collect();
    let start = Instant::now();
    let mut tick = tokio::time::interval(period);
    let mut k = 0usize;
    while start.elapsed().as_secs_f64() < secs {
        tick.tick().await;
        let stamp = 0.4 * k as f64;
        let mut poses = Vec::with_capacity(people);
        let mut ended = Vec::new();
        for (slot, c) in cursor.iter_mut().enumerate() {
            let tr = &tracks[c.0];
            if c.1 >= tr.len() {
                ended.push(format!("{slot}-{}", c.2));
                c.0 = (c.0 + people) % tracks.len();
                c.1 = 0;
                c.2 += 1;
            }
            let p = tracks[c.0][c.1];
            c.1 += 1;
            poses.push(api::Observation {
                track_id: format!("{slot}-{}", c.2),
                x: p.x,
                y: p.y,
                yaw: Some(p.yaw),
                history: vec![],
            });
        }
        let f = api::TrackRequest {
            options: if k == 0 { options() } else { None },
            stamp,
            poses,
            ended_track_ids: ended,
            frame_id: k.to_string(),
        };
        let t = Instant::now();
        if tx.send(f).await.is_err() {
            errors += 1;
            break;
        }
        match inbound.next().await {
            Some(Ok(_)) => lat.push(t.elapsed().as_secs_f64() * 1e3),
            _ => {
                errors += 1;
                break;
            }
        }
        k += 1;
    }
    (lat, errors)
}

/// The model to serve: `$TPOSE_BENCH_MODEL`, or the shipped default.
fn model_path() -> std::path::PathBuf {
    std::env::var_os("TPOSE_BENCH_MODEL").map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
        std::path::PathBuf::from,
    )
}

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let mut cfg = ServerConfig::default();
    cfg.models.truncate(1);
    cfg.models[0].path = model_path();
    cfg.metrics_listen = String::new();
    let registry = match Registry::load(&cfg) {
        Ok(r) => r,
        Err(e) => return eprintln!("{e}"),
    };
    let state = match AppState::new(cfg, registry) {
        Ok(s) => s,
        Err(e) => return eprintln!("{e}"),
    };
    let Ok(listener) = tokio::net::TcpListener::bind("127.0.0.1:0").await else {
        return;
    };
    let Ok(local) = listener.local_addr() else {
        return;
    };
    let addr = format!("http://{local}");
    tokio::spawn(tpose::server::serve(
        listener,
        state,
        std::future::pending(),
    ));
    tokio::time::sleep(Duration::from_millis(300)).await;
    let data = tpose::data_root();
    let mut tracks: Vec<Vec<Pose>> = Vec::new();
    for scene in ["zara1/test", "univ/test"] {
        if let Ok(ds) = load(
            &data.join("eth-ucy").join(scene),
            None,
            &LoadOptions::default(),
        ) {
            tracks.extend(
                ds.tracks
                    .into_iter()
                    .filter(|t| t.len() >= 20)
                    .map(|t| t.poses),
            );
        }
    }
    if tracks.is_empty() {
        return eprintln!("no data at {}", data.display());
    }
    let tracks = Arc::new(tracks);
    let cpu = std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default();
    println!(
        "machine: {cpu}, {} cores; model {}, 20 samples × 12 steps\n",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        model_path().display()
    );
    // 0. The model step alone, as the server calls it (median of 200 calls).
    if let Some(m) = Registry::load(&{
        let mut c = ServerConfig::default();
        c.models.truncate(1);
        c.models[0].path = model_path();
        c
    })
    .ok()
    .and_then(|r| r.get(None).cloned())
    {
        use tpose::model::StepModel;
        println!("| model step | batch | median (µs) | GFLOP/s |\n|---|---|---|---|");
        for b in [1usize, 20, 200, 1000] {
            let (f, l, h) = (m.model.input_dim(), m.model.layers(), m.model.hidden());
            let x = vec![0.1f32; b * f];
            let st = vec![0.0f32; l * b * h];
            let mut t: Vec<f64> = (0..200)
                .map(|_| {
                    let t0 = Instant::now();
                    let _ = m.model.step(&x, b, &st, &st);
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            let med = pct(&mut t, 0.5);
            // 2·MACs: embedding F·H, per layer 2·H·4H, head H·7.
            let flop = 2.0 * (f * h + l * 8 * h * h + h * 7) as f64 * b as f64;
            println!(
                "| tract, symbolic batch | {b} | {med:.0} | {:.1} |",
                flop / med / 1e3
            );
        }
        println!();
    }
    // 1. One track, back to back.
    let (mut one, _) = stream_load(
        addr.clone(),
        tracks.clone(),
        0,
        1,
        Duration::from_millis(1),
        4.0,
        Duration::ZERO,
    )
    .await;
    let n = one.len();
    println!("| one track | frames | p50 (ms) | p99 (ms) |\n|---|---|---|---|");
    println!(
        "| 20 samples × 12 steps | {n} | {:.2} | {:.2} |\n",
        pct(&mut one, 0.5),
        pct(&mut one, 0.99)
    );
    // 2. Load levels.
    println!(
        "| tracks at 2.5 Hz | streams | frames | p50 (ms) | p95 (ms) | p99 (ms) | errors |\n|---|---|---|---|---|---|---|"
    );
    let mut sustained = 0;
    for level in [25usize, 50, 100, 150, 200, 300, 400] {
        let streams = level.div_ceil(10);
        let mut tasks = Vec::new();
        for s in 0..streams {
            let people = (level - 10 * s).min(10);
            tasks.push(tokio::spawn(stream_load(
                addr.clone(),
                tracks.clone(),
                s * 10,
                people,
                Duration::from_millis(400),
                10.0,
                Duration::from_millis(400) * s as u32 / streams as u32,
            )));
        }
        let mut lat = Vec::new();
        let mut errors = 0;
        for t in tasks {
            if let Ok((l, e)) = t.await {
                lat.extend(l);
                errors += e;
            }
        }
        let frames = lat.len();
        let (p50, p95, p99) = (pct(&mut lat, 0.5), pct(&mut lat, 0.95), pct(&mut lat, 0.99));
        println!("| {level} | {streams} | {frames} | {p50:.1} | {p95:.1} | {p99:.1} | {errors} |");
        if p99 < 100.0 && errors == 0 {
            sustained = level;
        } else {
            break;
        }
    }
    println!("\nsustained with p99 < 100 ms: {sustained} tracks at 2.5 Hz");
}
