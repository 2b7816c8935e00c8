//! End-to-end service benchmark (not a test): `cargo bench --bench serve`.
//!
//! 0. The model step alone at batch 1, 20, 200, 1000.
//! 1. One track, 20 samples × 12 steps, one frame per 0.4 s grid step sent as soon as the last
//!    answer came: latency from send to reply, p50 / p99.
//! 2. A robot's frame: one stream of 20 tracks, 20 samples × 12 steps, on an idle server, back
//!    to back and at a robot's 10 Hz (the cores idle between frames), p50 / p99, beside the
//!    model steps the frame needs (one step of 20 rows to take the observation in, 11 of 420
//!    rows to roll out: 20 samples and, with the online correction on as by default, each
//!    track's mean), timed alone on the server's two cores as the server splits them, back to
//!    back and at the same 10 Hz: what the rest of the server costs. The two take turns in
//!    pairs of short blocks; the ratio is the median of the pairs'.
//! 3. N tracks at 2.5 Hz (streams of 10 tracks, each stream sending a frame every 400 ms, at
//!    spread phases) replaying real ETH/UCY tracks, for 10 s per level ([`tpose_load`]):
//!    p50 / p95 / p99 latency per frame; the largest N with p99 < 100 ms, no errors and every
//!    offered frame sent is what this machine sustains.
//!
//! Prints a markdown table. Reads `$TPOSE_DATA` (default `../shared/data`).

use std::sync::Arc;
use std::time::{Duration, Instant};

use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_core::model::StepPool;
use tpose_load::{LoadSpec, quantile, replay_tracks, run};

/// Pairs of blocks (1.5 s of a robot's frames back to back, 3 s at [`ROBOT_HZ`]; 40 frames of
/// their model steps alone back to back, 20 at [`ROBOT_HZ`]).
const ROBOT_PAIRS: usize = 10;
/// A planner's rate for the paced blocks.
const ROBOT_HZ: f64 = 10.0;

/// The model to serve: `$TPOSE_BENCH_MODEL`, or the shipped default.
fn model_path() -> std::path::PathBuf {
    std::env::var_os("TPOSE_BENCH_MODEL").map_or_else(
        || std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
        std::path::PathBuf::from,
    )
}

/// `path` as the table shows it: relative to the repository where it lies inside it.
fn shown(path: &std::path::Path) -> String {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    path.strip_prefix(root)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// The allocator the server runs with (see `src/bin/tpose-server.rs`), so that timings match.
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

#[tokio::main(flavor = "multi_thread", worker_threads = 2)]
async fn main() {
    let mut cfg = ServerConfig::default();
    // As the binary does, so that timings match.
    if let Err(e) = tpose::server::process::huge_pages(cfg.huge_pages) {
        eprintln!("huge_pages: not applied: {e}");
    }
    // The correction rolls each track's mean out beside its samples: one row more per track.
    let mean_row = cfg.online.enabled;
    cfg.models.truncate(1);
    cfg.models[0].path = Some(model_path());
    cfg.metrics_listen = String::new();
    let registry = match Registry::load(&cfg) {
        Ok(r) => r,
        Err(e) => return eprintln!("{e}"),
    };
    let served = registry.get(None).cloned();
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
    let eth = tpose_core::data_root().join("eth-ucy");
    let tracks = match replay_tracks(&[eth.join("zara1/test"), eth.join("univ/test")], 20) {
        Ok(t) if !t.is_empty() => t,
        _ => return eprintln!("no data at {}", eth.display()),
    };
    let tracks = Arc::new(tracks);
    let cpu = tpose_load::cpu_model();
    println!(
        "machine: {cpu}, {} cores; model {}, 20 samples × 12 steps\n",
        std::thread::available_parallelism().map_or(0, |n| n.get()),
        shown(&model_path())
    );
    // 0. The model step alone, as the server's rollouts call it after their first step (its
    // plans and wrappers, the state the previous step wrote; median of 200 calls).
    let served_step = served.as_ref().map(|m| m.step.clone());
    if let Some(m) = served {
        println!("| model step | batch | median (µs) | GFLOP/s |\n|---|---|---|---|");
        for b in [1usize, 20, 200, 1000] {
            let (f, l, h) = (m.step.input_dim(), m.step.layers(), m.step.hidden());
            let x = vec![0.1f32; b * f];
            let st = vec![0.0f32; l * b * h];
            let Ok(written) = m.step.step(&x, b, &st, &st) else {
                continue;
            };
            let mut t: Vec<f64> = (0..200)
                .map(|_| {
                    let t0 = Instant::now();
                    let _ = m.step.step_on(&x, b, &written.h, &written.c);
                    t0.elapsed().as_secs_f64() * 1e6
                })
                .collect();
            let med = quantile(&mut t, 0.5);
            let flop = 2.0 * (m.step.macs_per_row() * b) as f64;
            println!(
                "| tract, as the server calls it | {b} | {med:.0} | {:.1} |",
                flop / med / 1e3
            );
        }
        println!();
    }
    // 1. One track, back to back.
    let spec = |streams: usize, people: usize, rate_hz: f64, seconds: f64| LoadSpec {
        addr: addr.clone(),
        streams,
        tracks_per_stream: people,
        rate_hz,
        seconds,
        samples: 20,
        horizon_steps: 12,
        dt: 0.4,
        hold_s: 0.0,
        clients: 1,
        tokens: Vec::new(),
        reconnect: false,
    };
    let one = run(spec(1, 1, 0.0, 4.0), tracks.clone()).await;
    println!("| one track | frames | p50 (ms) | p99 (ms) |\n|---|---|---|---|");
    println!(
        "| 20 samples × 12 steps | {} | {:.2} | {:.2} |\n",
        one.frames, one.p50_ms, one.p99_ms
    );
    // 2. A robot's frame beside its model steps, in pairs of short blocks taking turns (the
    // served block first in every other pair): this machine's speed swings by up to 1.5× within
    // seconds, and the two blocks of a pair see the same moods. The ratio is the median of the
    // pairs' ratios.
    // The server's pool on its default config: two cores, pinned where they are the machine's.
    let pool = StepPool::new(2, ServerConfig::default().pin_threads);
    if let (Some(model), Ok(pool)) = (&served_step, &pool) {
        let per_track = 20 + usize::from(mean_row);
        let paced = Duration::from_secs_f64(1.0 / ROBOT_HZ);
        let steps_of = || {
            [
                frame_steps_ms(&**model, pool, (20, per_track, 12), 40, None),
                frame_steps_ms(&**model, pool, (20, per_track, 12), 20, Some(paced)),
            ]
        };
        // Back to back, and at a robot's own rate (the cores idle between its frames, and
        // waking them is part of what a robot waits for); the model steps the same two ways.
        let mut served: [Blocks; 2] = Default::default();
        let mut steps: [Blocks; 2] = Default::default();
        // Served ÷ steps at p50 and p99 for (served kind, steps kind): both kinds against the
        // steps back to back (the model's cost), the paced frames also against the paced steps.
        const AGAINST: [(usize, usize); 3] = [(0, 0), (1, 0), (1, 1)];
        let mut ratios: [(Vec<f64>, Vec<f64>); 3] = Default::default();
        for pair in 0..ROBOT_PAIRS {
            let early = (pair % 2 == 1).then(steps_of);
            let robot = [
                run(spec(1, 20, 0.0, 1.5), tracks.clone()).await,
                run(spec(1, 20, ROBOT_HZ, 3.0), tracks.clone()).await,
            ];
            let timed = early.unwrap_or_else(steps_of);
            for (b, r) in served.iter_mut().zip(&robot) {
                b.add(r.frames, r.p50_ms, r.p99_ms);
            }
            for ((b, t), n) in steps.iter_mut().zip(&timed).zip([40, 20]) {
                b.add(n, t.0, t.1);
            }
            for ((p50, p99), &(r, st)) in ratios.iter_mut().zip(&AGAINST) {
                p50.push(robot[r].p50_ms / timed[st].0);
                p99.push(robot[r].p99_ms / timed[st].0);
            }
        }
        let quartiles = |v: &mut Vec<f64>| {
            let (a, b) = (quantile(v, 0.25), quantile(v, 0.75));
            format!("{:.2} ({a:.2}-{b:.2})", quantile(v, 0.5))
        };
        println!(
            "| a robot's frame, 20 tracks × 20 samples × 12 steps ({ROBOT_PAIRS} pairs of blocks) | frames | p50 (ms) | p99 (ms) |\n|---|---|---|---|"
        );
        let hz = format!("at {ROBOT_HZ} Hz");
        let kinds = ["back to back", hz.as_str()];
        for (b, name) in served.iter_mut().zip(kinds) {
            b.print(&format!("served {name}"));
        }
        for (b, name) in steps.iter_mut().zip(kinds) {
            b.print(&format!("its model steps alone {name}, split over 2 cores"));
        }
        for ((p50, p99), &(r, st)) in ratios.iter_mut().zip(&AGAINST) {
            println!(
                "| served {} ÷ model steps {}, of the p50: median of the pairs (quartiles) | | {} | {} |",
                kinds[r],
                kinds[st],
                quartiles(p50),
                quartiles(p99)
            );
        }
        println!();
    }
    // 3. Load levels: streams of 10 tracks at 2.5 Hz, spread phases.
    println!(
        "| tracks at 2.5 Hz | streams | frames | p50 (ms) | p95 (ms) | p99 (ms) | errors |\n|---|---|---|---|---|---|---|"
    );
    let mut sustained = 0;
    for level in [25usize, 50, 100, 150, 200, 300, 400] {
        let r = run(spec(level.div_ceil(10), 10, 2.5, 10.0), tracks.clone()).await;
        let errors = r.stream_errors + r.track_errors;
        println!(
            "| {} | {} | {} | {:.1} | {:.1} | {:.1} | {errors} |",
            r.tracks, r.streams, r.frames, r.p50_ms, r.p95_ms, r.p99_ms
        );
        if r.p99_ms < 100.0 && errors == 0 && r.frames_per_s >= 0.95 * r.offered_frames_per_s {
            sustained = r.tracks;
        } else {
            break;
        }
    }
    println!("\nsustained with p99 < 100 ms: {sustained} tracks at 2.5 Hz");
}

/// One kind of block's frames, and the p50s and p99s of its blocks.
#[derive(Default)]
struct Blocks {
    frames: usize,
    p50: Vec<f64>,
    p99: Vec<f64>,
}

impl Blocks {
    fn add(&mut self, frames: usize, p50: f64, p99: f64) {
        self.frames += frames;
        self.p50.push(p50);
        self.p99.push(p99);
    }

    /// A table row: the frames, and the median of the blocks' p50s and p99s.
    fn print(&mut self, name: &str) {
        println!(
            "| {name} (median of the blocks) | {} | {:.2} | {:.2} |",
            self.frames,
            quantile(&mut self.p50, 0.5),
            quantile(&mut self.p99, 0.5)
        );
    }
}

/// The model steps of one frame of `tracks` tracks × `per_track` rows × `horizon` steps, as the
/// server runs them (one step of `tracks` rows from zero state, then `horizon - 1` of
/// `tracks × per_track` rows on the state the previous step wrote), on two cores of `pool`
/// split as the server splits them, each frame after `pace` of idling: median and p99 (ms) of
/// `frames` frames.
fn frame_steps_ms(
    model: &dyn tpose_core::model::StepModel,
    pool: &StepPool,
    (tracks, per_track, horizon): (usize, usize, usize),
    frames: usize,
    pace: Option<Duration>,
) -> (f64, f64) {
    use tpose_core::model::{SplitStep, StepModel, Unscheduled};
    let layers = model.layers().max(1);
    let split = SplitStep {
        inner: model,
        pool,
        min_rows: tpose::server::session::MIN_ROWS_PER_THREAD.div_ceil(layers),
        max_rows: (tpose::server::schedule::MAX_ROWS_PER_TURN / layers).max(1),
        cores: &Unscheduled { threads: 2 },
    };
    let (f, l, h) = (model.input_dim(), model.layers(), model.hidden());
    let rows = tracks * per_track;
    let (x_in, x_roll) = (vec![0.1f32; tracks * f], vec![0.1f32; rows * f]);
    let (zero_in, zero_roll) = (vec![0.0f32; l * tracks * h], vec![0.0f32; l * rows * h]);
    let Ok(first) = split.step(&x_roll, rows, &zero_roll, &zero_roll) else {
        return (f64::NAN, f64::NAN);
    };
    let mut t: Vec<f64> = (0..frames)
        .map(|_| {
            if let Some(p) = pace {
                std::thread::sleep(p);
            }
            let t0 = Instant::now();
            let _ = split.step(&x_in, tracks, &zero_in, &zero_in);
            for _ in 1..horizon {
                let _ = split.step_on(&x_roll, rows, &first.h, &first.c);
            }
            t0.elapsed().as_secs_f64() * 1e3
        })
        .collect();
    (quantile(&mut t, 0.5), quantile(&mut t, 0.99))
}
