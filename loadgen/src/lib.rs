//! A load generator for the `Track` API, in the manner of ghz or Triton's perf_analyzer in
//! sequence mode: N streams × M tracks each, a frame per stream every 1/R s for T s, replaying
//! real tracks; latency from a frame's send to its reply. Works against any server of the
//! `tpose.v1` API (this one, the Python peer under `benches/peer/`).

#![forbid(unsafe_code)]

use std::sync::Arc;
use std::time::{Duration, Instant};

use tpose_client::api::{self, track_result::Result as R};
use tpose_client::{ClientConfig, Tracker};
use tpose_core::pose::Pose;

/// What load to offer.
#[derive(Debug, Clone)]
pub struct LoadSpec {
    /// `http://host:port`.
    pub addr: String,
    pub streams: usize,
    pub tracks_per_stream: usize,
    /// Frames per second per stream; 0: back to back (each frame as soon as the last answer came).
    pub rate_hz: f64,
    pub seconds: f64,
    pub samples: u32,
    pub horizon_steps: u32,
    /// Δt between a track's replayed poses, the stamps' spacing (s).
    pub dt: f64,
    /// Keep every stream (and so its tracks) open this long after the load (s): for measuring
    /// the memory of idle tracks.
    pub hold_s: f64,
    /// Clients (identities) the streams are spread over, stream `s` being client `s % clients`'s.
    pub clients: usize,
    /// Client `i`'s bearer token (`authorization: bearer …`) is `tokens[i]`, for servers with
    /// `[auth]`; one token: every client's; none: anonymous.
    pub tokens: Vec<String>,
    /// Open a failed stream again and re-warm its tracks, instead of counting it failed.
    pub reconnect: bool,
}

/// What the load achieved.
#[derive(Debug, Clone, Default, serde::Serialize)]
pub struct LoadReport {
    pub clients: usize,
    pub streams: usize,
    pub tracks: usize,
    pub offered_frames_per_s: f64,
    pub frames: usize,
    pub frames_per_s: f64,
    pub predictions_per_s: f64,
    pub p50_ms: f64,
    pub p95_ms: f64,
    pub p99_ms: f64,
    /// Streams that failed (connect, status).
    pub stream_errors: usize,
    /// In-band errors other than warming up.
    pub track_errors: usize,
    /// Streams opened again after one failed (`reconnect`).
    pub reconnects: usize,
    /// Tracks answered WARMING_UP on the first frame after a reconnect although that frame
    /// re-warmed them with their recent poses.
    pub tracks_lost: usize,
}

/// The CPU's model name, for the benchmarks' reports (empty where /proc/cpuinfo has none).
pub fn cpu_model() -> String {
    std::fs::read_to_string("/proc/cpuinfo")
        .ok()
        .and_then(|s| {
            s.lines()
                .find(|l| l.starts_with("model name"))
                .map(|l| l.split(':').nth(1).unwrap_or("").trim().to_string())
        })
        .unwrap_or_default()
}

/// The `p` quantile (0..=1) of `v` (sorted in place); NaN when empty.
pub fn quantile(v: &mut [f64], p: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    if v.is_empty() {
        return f64::NAN;
    }
    v[((v.len() - 1) as f64 * p).round() as usize]
}

#[derive(Debug, Default)]
struct StreamResult {
    latencies_ms: Vec<f64>,
    predictions: usize,
    track_errors: usize,
    failed: bool,
    reconnects: usize,
    tracks_lost: usize,
}

/// The grid poses of a track a reconnecting client resends (the server's ring: 16 s).
const REWARM_POSES: usize = 40;

/// One stream: `people` tracks from `tracks[first..]`, each replaced by the next unused track
/// when it ends (and named as ended), a frame per period, starting after `phase`. With
/// `spec.reconnect`, a stream that fails is opened again and its first frame re-warms every
/// track with its recent poses (the client library's [`Tracker`]), as a robot client does after
/// a replica is lost.
async fn one_stream(
    spec: Arc<LoadSpec>,
    tracks: Arc<Vec<Vec<Pose>>>,
    first: usize,
    phase: Duration,
    start: Instant,
) -> StreamResult {
    let mut out = StreamResult::default();
    tokio::time::sleep(phase).await;
    let end = start + phase + Duration::from_secs_f64(spec.seconds);
    let m = spec.tracks_per_stream;
    let n = tracks.len().max(1);
    // (track index, next pose, generation) per slot.
    let mut slots: Vec<(usize, usize, usize)> = (0..m).map(|i| ((first + i) % n, 0, 0)).collect();
    let mut tick = (spec.rate_hz > 0.0).then(|| {
        let mut t = tokio::time::interval(Duration::from_secs_f64(1.0 / spec.rate_hz));
        t.set_missed_tick_behavior(tokio::time::MissedTickBehavior::Delay);
        t
    });
    let client = (first / m.max(1)) % spec.clients.max(1);
    let token = match spec.tokens.as_slice() {
        [] => None,
        [one] => Some(one.clone()),
        many => many.get(client).cloned(),
    };
    let config = ClientConfig {
        token,
        session_key: Some(format!("load-{client}-{first}")),
        ..ClientConfig::new(spec.addr.clone())
    };
    let mut tracker = Tracker::new(config, stream_options(&spec), REWARM_POSES);
    let mut k = 0usize;
    while Instant::now() < end {
        // Connected before the clock starts: a frame's latency is the server's, not a handshake.
        if tracker.connect().await.is_err() {
            if spec.reconnect {
                tokio::time::sleep(Duration::from_millis(100)).await;
                continue;
            }
            out.failed = true;
            return out;
        }
        if let Some(t) = tick.as_mut() {
            t.tick().await;
        }
        let frame = next_frame(&tracks, &mut slots, k, spec.dt);
        k += 1;
        let sent = Instant::now();
        match tracker.send(frame).await {
            Ok(a) => {
                out.latencies_ms.push(sent.elapsed().as_secs_f64() * 1e3);
                let rewarmed = a.new_stream && k > 1;
                for (i, t) in a.response.results.iter().enumerate() {
                    match &t.result {
                        Some(R::Prediction(_)) => out.predictions += 1,
                        Some(R::Error(e)) if e.code == api::error::Code::WarmingUp as i32 => {
                            // Re-warmed with its recent poses, a track predicts at once.
                            if rewarmed && a.history.get(i).is_some_and(|&h| h >= 3) {
                                out.tracks_lost += 1;
                            }
                        }
                        _ => out.track_errors += 1,
                    }
                }
            }
            Err(_) if spec.reconnect && Instant::now() < end => {
                out.reconnects += 1;
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            Err(_) => {
                out.failed = true;
                return out;
            }
        }
    }
    if spec.hold_s > 0.0 {
        tokio::time::sleep(Duration::from_secs_f64(spec.hold_s)).await;
    }
    drop(tracker);
    out
}

/// The options each stream's first frame carries.
fn stream_options(spec: &LoadSpec) -> api::PredictionOptions {
    api::PredictionOptions {
        horizon_steps: Some(spec.horizon_steps),
        samples: Some(spec.samples),
        seed: Some(1),
        ..Default::default()
    }
}

/// The next frame of a stream: one pose per slot; a slot whose track ended takes the next
/// unused track (and the ended id is named).
fn next_frame(
    tracks: &[Vec<Pose>],
    slots: &mut [(usize, usize, usize)],
    k: usize,
    dt: f64,
) -> api::TrackRequest {
    let m = slots.len();
    let n = tracks.len().max(1);
    let mut poses = Vec::with_capacity(m);
    let mut ended = Vec::new();
    for (slot, s) in slots.iter_mut().enumerate() {
        if s.1 >= tracks.get(s.0).map_or(0, Vec::len) {
            ended.push(format!("{slot}-{}", s.2));
            s.0 = (s.0 + m) % n;
            s.1 = 0;
            s.2 += 1;
        }
        let Some(p) = tracks.get(s.0).and_then(|t| t.get(s.1)) else {
            continue;
        };
        s.1 += 1;
        poses.push(api::Observation {
            track_id: format!("{slot}-{}", s.2),
            x: p.x,
            y: p.y,
            yaw: Some(p.yaw),
            history: vec![],
        });
    }
    api::TrackRequest {
        options: None,
        stamp: dt * k as f64,
        poses,
        ended_track_ids: ended,
        frame_id: k.to_string(),
    }
}

/// Offers `spec`'s load, replaying `tracks` (each a real track on the grid of `spec.dt`).
pub async fn run(spec: LoadSpec, tracks: Arc<Vec<Vec<Pose>>>) -> LoadReport {
    let spec = Arc::new(spec);
    let start = Instant::now();
    let period = if spec.rate_hz > 0.0 {
        1.0 / spec.rate_hz
    } else {
        0.0
    };
    // Independent robots are not synchronised: streams start at spread phases of the period.
    let tasks: Vec<_> = (0..spec.streams)
        .map(|s| {
            let phase = Duration::from_secs_f64(period * s as f64 / spec.streams.max(1) as f64);
            tokio::spawn(one_stream(
                spec.clone(),
                tracks.clone(),
                s * spec.tracks_per_stream,
                phase,
                start,
            ))
        })
        .collect();
    let mut lat = Vec::new();
    let mut report = LoadReport {
        clients: spec.clients.clamp(1, spec.streams.max(1)),
        streams: spec.streams,
        tracks: spec.streams * spec.tracks_per_stream,
        offered_frames_per_s: spec.streams as f64 * spec.rate_hz,
        ..Default::default()
    };
    let mut predictions = 0;
    for t in tasks {
        match t.await {
            Ok(r) => {
                lat.extend(r.latencies_ms);
                predictions += r.predictions;
                report.track_errors += r.track_errors;
                report.stream_errors += usize::from(r.failed);
                report.reconnects += r.reconnects;
                report.tracks_lost += r.tracks_lost;
            }
            Err(_) => report.stream_errors += 1,
        }
    }
    let secs = spec.seconds.max(1e-9);
    report.frames = lat.len();
    report.frames_per_s = lat.len() as f64 / secs;
    report.predictions_per_s = predictions as f64 / secs;
    report.p50_ms = quantile(&mut lat, 0.5);
    report.p95_ms = quantile(&mut lat, 0.95);
    report.p99_ms = quantile(&mut lat, 0.99);
    report
}

/// Real tracks to replay: every track of at least `min_len` poses under `dirs`.
pub fn replay_tracks(
    dirs: &[std::path::PathBuf],
    min_len: usize,
) -> tpose_core::Result<Vec<Vec<Pose>>> {
    let mut out = Vec::new();
    for d in dirs {
        let ds = tpose_core::data::load(d, None, &tpose_core::data::LoadOptions::default())?;
        out.extend(
            ds.tracks
                .into_iter()
                .filter(|t| t.len() >= min_len)
                .map(|t| t.poses),
        );
    }
    Ok(out)
}
