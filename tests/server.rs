//! The prediction service, tested against a real server on a real port with the shipped default
//! model, through the generated tonic client.

mod common;

use std::sync::Arc;

use tokio::net::TcpListener;
use tokio::sync::oneshot;
use tokio_stream::StreamExt;
use tonic::transport::Channel;
use tpose::api::{self, error::Code, predictor_client::PredictorClient, track_result::Result as R};
use tpose::data::{LoadOptions, load};
use tpose::pose::Pose;
use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;

struct Server {
    addr: String,
    state: Arc<AppState>,
    stop: Option<oneshot::Sender<()>>,
    task: tokio::task::JoinHandle<tpose::Result<()>>,
}

fn config() -> ServerConfig {
    let mut cfg = ServerConfig::default();
    for m in &mut cfg.models {
        m.path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join(&m.path);
    }
    cfg.metrics_listen = String::new();
    cfg.listen = "127.0.0.1:0".into();
    cfg
}

async fn start(cfg: ServerConfig) -> Server {
    let registry = Registry::load(&cfg).unwrap_or_else(|e| panic!("{e}"));
    let state = AppState::new(cfg, registry).unwrap_or_else(|e| panic!("{e}"));
    let listener = TcpListener::bind("127.0.0.1:0")
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    let addr = format!(
        "http://{}",
        listener.local_addr().unwrap_or_else(|e| panic!("{e}"))
    );
    let (tx, rx) = oneshot::channel::<()>();
    let task = tokio::spawn(tpose::server::serve(listener, state.clone(), async move {
        let _ = rx.await;
    }));
    Server {
        addr,
        state,
        stop: Some(tx),
        task,
    }
}

impl Server {
    async fn client(&self) -> PredictorClient<Channel> {
        for _ in 0..100 {
            if let Ok(c) = PredictorClient::connect(self.addr.clone()).await {
                return c;
            }
            tokio::time::sleep(std::time::Duration::from_millis(20)).await;
        }
        panic!("server at {} never came up", self.addr)
    }

    async fn stop(mut self) {
        if let Some(s) = self.stop.take() {
            let _ = s.send(());
        }
        let r = self.task.await.unwrap_or_else(|e| panic!("{e}"));
        assert!(r.is_ok(), "serve ended with {r:?}");
    }
}

fn obs(id: &str, p: &Pose) -> api::Observation {
    api::Observation {
        track_id: id.into(),
        x: p.x,
        y: p.y,
        yaw: Some(p.yaw),
        history: vec![],
    }
}

/// A track's poses as a re-warm / Predict history.
fn timed(poses: &[Pose]) -> Vec<api::TimedPose> {
    poses.iter().map(api::TimedPose::from).collect()
}

fn opts(horizon: u32, samples: u32, mode: api::RolloutMode) -> Option<api::PredictionOptions> {
    Some(api::PredictionOptions {
        horizon_steps: Some(horizon),
        samples: Some(samples),
        seed: Some(7),
        mode: mode as i32,
        ..Default::default()
    })
}

fn frame(
    stamp: f64,
    poses: Vec<api::Observation>,
    options: Option<api::PredictionOptions>,
) -> api::TrackRequest {
    api::TrackRequest {
        options,
        stamp,
        poses,
        ended_track_ids: vec![],
        frame_id: format!("f{stamp:.1}"),
    }
}

/// One frame per pose of one track `id`, the options on the first frame (the stream's defaults).
fn track_frames(
    id: &str,
    poses: &[Pose],
    options: Option<api::PredictionOptions>,
) -> Vec<api::TrackRequest> {
    poses
        .iter()
        .enumerate()
        .map(|(i, p)| {
            frame(
                p.t,
                vec![obs(id, p)],
                if i == 0 { options.clone() } else { None },
            )
        })
        .collect()
}

/// Streams `frames` on one stream and returns every response.
async fn stream(
    c: &mut PredictorClient<Channel>,
    frames: Vec<api::TrackRequest>,
) -> Vec<api::TrackResponse> {
    let n = frames.len();
    let resp = c
        .track(tokio_stream::iter(frames))
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    let mut s = resp.into_inner();
    let mut out = Vec::new();
    while let Some(r) = s.next().await {
        out.push(r.unwrap_or_else(|e| panic!("stream failed: {e}")));
    }
    assert_eq!(out.len(), n, "one response per frame");
    out
}

fn zara1() -> Vec<tpose::track::Track> {
    load(
        &common::data_root().join("eth-ucy/zara1/test"),
        None,
        &LoadOptions::default(),
    )
    .unwrap_or_else(|e| panic!("{e}"))
    .tracks
}

/// Asserts that a served 12-step mean prediction is the offline evaluator's within 0.1 mm, and
/// returns the offline steps.
fn assert_offline_mean(
    served: &api::Prediction,
    offline: &tpose::predictor::LstmPredictor,
    hist: &[Pose],
) -> Vec<tpose::forecast::StepForecast> {
    use tpose::predictor::{PredictOptions, Predictor};
    let po = PredictOptions {
        horizon: 12,
        dt: 0.4,
        samples: 0,
        seed: 0,
    };
    let mut f = offline
        .predict(&[hist], &po)
        .unwrap_or_else(|e| panic!("{e}"));
    let steps = f.pop().map(|f| f.steps).unwrap_or_default();
    for (s, o) in served.steps.iter().zip(&steps) {
        assert!(
            (s.x - o.x).abs() < 1e-4 && (s.y - o.y).abs() < 1e-4,
            "served {s:?} offline {o:?}"
        );
    }
    steps
}

/// The first track of at least 12 poses.
fn long_track(tracks: &[tpose::track::Track]) -> &tpose::track::Track {
    tracks
        .iter()
        .find(|t| t.len() >= 12)
        .unwrap_or_else(|| panic!("no track of 12 poses"))
}

/// 12 steps in mean mode from the model named `model`.
fn mean_opts_of(model: &str) -> Option<api::PredictionOptions> {
    let mut o = opts(12, 1, api::RolloutMode::Mean);
    if let Some(o) = o.as_mut() {
        o.model = Some(model.into());
    }
    o
}

fn prediction(r: &api::TrackResult) -> &api::Prediction {
    match &r.result {
        Some(R::Prediction(p)) => p,
        other => panic!("{}: expected a prediction, got {other:?}", r.track_id),
    }
}

fn error_code(r: &api::TrackResult) -> Code {
    match &r.result {
        Some(R::Error(e)) => Code::try_from(e.code).unwrap_or(Code::Unspecified),
        other => panic!("{}: expected an error, got {other:?}", r.track_id),
    }
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn real_tracks_stream_frame_by_frame() {
    let server = start(config()).await;
    let mut c = server.client().await;
    let tracks = zara1();
    // Frames at every grid time of the first 60 s, with every person seen then.
    let t0 = tracks
        .iter()
        .map(|t| t.poses[0].t)
        .fold(f64::INFINITY, f64::min);
    let mut frames = Vec::new();
    for k in 0..150 {
        let t = t0 + 0.4 * k as f64;
        let poses: Vec<_> = tracks
            .iter()
            .filter_map(|tr| {
                tr.poses
                    .iter()
                    .find(|p| (p.t - t).abs() < 1e-6)
                    .map(|p| obs(&tr.id, p))
            })
            .collect();
        let o = if k == 0 {
            opts(12, 20, api::RolloutMode::Sampled)
        } else {
            None
        };
        let mut f = frame(t, poses, o);
        if k % 10 == 5 {
            f.options = Some(api::PredictionOptions {
                return_samples: Some(true),
                ..Default::default()
            });
        }
        frames.push(f);
    }
    let responses = stream(&mut c, frames.clone()).await;
    let regions = tpose::model::TractModel::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
    )
    .unwrap_or_else(|e| panic!("{e}"))
    .meta
    .regions
    .unwrap_or_else(|| panic!("the default model has no fitted regions"));
    let mut predictions = 0;
    let mut classes_seen = std::collections::BTreeSet::new();
    for (f, r) in frames.iter().zip(&responses) {
        assert_eq!(r.frame_id, f.frame_id);
        assert_eq!(r.results.len(), f.poses.len());
        for (o, res) in f.poses.iter().zip(&r.results) {
            assert_eq!(res.track_id, o.track_id);
            let Some(R::Prediction(p)) = &res.result else {
                assert_eq!(
                    error_code(res),
                    Code::WarmingUp,
                    "only new tracks may lack a prediction"
                );
                continue;
            };
            predictions += 1;
            assert_eq!(p.steps.len(), 12);
            for (k, s) in p.steps.iter().enumerate() {
                // The default model's calibrated regions, step by step, of one speed class
                // (of the histories the jitter gate smoothed or of the others).
                let served = (s.region_radius_1sigma, s.region_radius_2sigma);
                let class = regions
                    .classes
                    .iter()
                    .chain(&regions.smoothed)
                    .position(|c| (c.inner[k], c.outer[k]) == served)
                    .unwrap_or_else(|| panic!("step {k}: {served:?} is no class's radii"));
                if k == 0 {
                    classes_seen.insert(class);
                }
                let want_t = f.stamp + 0.4 * (k + 1) as f64;
                assert!(
                    (s.t - want_t).abs() < 1e-6,
                    "step {k} at {} not on the grid {want_t}",
                    s.t
                );
                for v in [s.x, s.y, s.yaw, s.cov_xx, s.cov_xy, s.cov_yy, s.yaw_spread] {
                    assert!(v.is_finite());
                }
                let det = s.cov_xx * s.cov_yy - s.cov_xy * s.cov_xy;
                assert!(
                    s.cov_xx >= 0.0 && s.cov_yy >= 0.0 && det >= -1e-12,
                    "covariance not PSD: {s:?}"
                );
            }
            let want_samples = if f
                .options
                .as_ref()
                .and_then(|o| o.return_samples)
                .unwrap_or(false)
            {
                20
            } else {
                0
            };
            assert_eq!(p.samples.len(), want_samples);
            assert!(p.samples.iter().all(|t| t.poses.len() == 12));
        }
    }
    assert!(predictions > 500, "{predictions} predictions");
    assert!(
        classes_seen.len() >= 2,
        "standing and walking people get their own regions: {classes_seen:?}"
    );
    assert!(
        !regions.smoothed.is_empty() && classes_seen.iter().any(|&c| c >= regions.classes.len()),
        "jittery histories get the smoothed classes' regions: {classes_seen:?}"
    );
    server.stop().await;
}

/// Train/serve parity: the mean-mode prediction streamed through the server equals the offline
/// evaluator's for the same window (features from the shared module on both sides).
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn mean_mode_equals_the_offline_evaluator() {
    use tpose::predictor::LstmPredictor;
    let server = start(config()).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let offline = LstmPredictor::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
    )
    .unwrap_or_else(|e| panic!("{e}"));
    for tr in tracks.iter().filter(|t| t.len() >= 20).take(5) {
        let hist = &tr.poses[..8];
        let frames: Vec<_> = track_frames("a", hist, opts(12, 1, api::RolloutMode::Mean));
        let r = stream(&mut c, frames).await;
        let served = prediction(&r[7].results[0]).clone();
        let f = assert_offline_mean(&served, &offline, hist);
        for (s, o) in served.steps.iter().zip(&f) {
            assert!((s.t - o.t).abs() < 1e-9);
            // The regions are fitted for the sampled mode; the mean mode states a Gaussian's.
            assert_eq!((s.region_radius_1sigma, s.region_radius_2sigma), (1.0, 2.0));
        }
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn predict_equals_track_and_rewarm_equals_a_fresh_stream() {
    let server = start(config()).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let tr = tracks
        .iter()
        .find(|t| t.len() >= 50)
        .unwrap_or_else(|| panic!("no long track"));
    let ring = 40; // the server's default ring_len
    let hist = &tr.poses[10..10 + ring];
    let o = opts(12, 20, api::RolloutMode::Sampled);
    // Track: the history as frames, one pose each.
    let frames: Vec<_> = track_frames("p", hist, o.clone());
    let streamed = prediction(&stream(&mut c, frames).await[ring - 1].results[0]).clone();
    // Predict: the same history in one request.
    let history = timed(hist);
    let predicted = c
        .predict(api::PredictRequest {
            options: o.clone(),
            track_id: "p".into(),
            history: history.clone(),
        })
        .await
        .unwrap_or_else(|e| panic!("{e}"))
        .into_inner()
        .prediction
        .unwrap_or_default();
    assert_eq!(
        predicted.steps, streamed.steps,
        "Predict and Track differ for the same history"
    );
    // Re-warm: a new stream whose first frame carries the history.
    let (last, before) = history.split_last().unwrap_or_else(|| panic!("empty"));
    let mut first = frame(
        last.t,
        vec![api::Observation {
            track_id: "p".into(),
            x: last.x,
            y: last.y,
            yaw: last.yaw,
            history: before.to_vec(),
        }],
        o.clone(),
    );
    first.frame_id = "rewarm".into();
    let rewarmed = prediction(&stream(&mut c, vec![first]).await[0].results[0]).clone();
    assert_eq!(
        rewarmed.steps, streamed.steps,
        "re-warm differs from a fresh stream of the same history"
    );
    // Against the unbroken stream, which has seen the whole track, over every long zara1 track:
    // Predict with the whole history is that stream (Predict = Track above); re-warm sends the
    // last `ring` poses.
    let mut diffs = Vec::new();
    for tr in tracks.iter().filter(|t| t.len() >= ring + 10) {
        let mut means = Vec::new();
        for h in [&tr.poses[..], &tr.poses[tr.len() - ring..]] {
            let p = c
                .predict(api::PredictRequest {
                    options: opts(12, 1, api::RolloutMode::Mean),
                    track_id: "p".into(),
                    history: timed(h),
                })
                .await
                .unwrap_or_else(|e| panic!("{e}"))
                .into_inner()
                .prediction
                .unwrap_or_default();
            means.push(p.steps);
        }
        let diff = means[0]
            .iter()
            .zip(&means[1])
            .map(|(a, b)| (a.x - b.x).hypot(a.y - b.y))
            .fold(0.0, f64::max);
        diffs.push(diff);
    }
    diffs.sort_by(f64::total_cmp);
    let n = diffs.len();
    assert!(n >= 10, "{n} long tracks");
    let (median, p95, max) = (diffs[n / 2], diffs[n * 95 / 100], diffs[n - 1]);
    println!(
        "re-warm with {ring} grid poses vs the unbroken stream, {n} tracks: max mean difference over 12 steps median {median:.4} m, p95 {p95:.4} m, max {max:.4} m"
    );
    assert!(
        max < common::REWARM_TOLERANCE_M,
        "re-warm tolerance: {max} m"
    );
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn sessions_are_independent_and_bad_input_stays_in_band() {
    let server = start(config()).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let a = &tracks[0].poses;
    let b = &tracks[3].poses;
    let mk = |poses: &[Pose]| -> Vec<api::TrackRequest> {
        track_frames("1", &poses[..6], opts(6, 10, api::RolloutMode::Sampled))
    };
    let alone_a = stream(&mut c, mk(a)).await;
    let alone_b = stream(&mut c, mk(b)).await;
    // The same ids on two concurrent streams.
    let mut c2 = server.client().await;
    let (ra, rb) = tokio::join!(stream(&mut c, mk(a)), stream(&mut c2, mk(b)));
    assert_eq!(
        prediction(&ra[5].results[0]).steps,
        prediction(&alone_a[5].results[0]).steps
    );
    assert_eq!(
        prediction(&rb[5].results[0]).steps,
        prediction(&alone_b[5].results[0]).steps
    );
    assert_ne!(
        prediction(&ra[5].results[0]).steps,
        prediction(&rb[5].results[0]).steps
    );

    // Bad input, each case in-band; the stream goes on and a good track keeps predicting.
    let p = &tracks[0].poses;
    let good = |i: usize| obs("good", &p[i]);
    let bad = |id: &str, x: f64, y: f64, yaw: Option<f64>| api::Observation {
        track_id: id.into(),
        x,
        y,
        yaw,
        history: vec![],
    };
    let mut f = vec![
        frame(
            p[0].t,
            vec![good(0)],
            opts(12, 20, api::RolloutMode::Sampled),
        ),
        frame(
            p[1].t,
            vec![
                good(1),
                bad("nan", f64::NAN, 0.0, None),
                bad("inf", f64::INFINITY, 0.0, None),
                bad("ninf", 0.0, f64::NEG_INFINITY, None),
                bad("yaw", 0.0, 0.0, Some(f64::NAN)),
            ],
            None,
        ),
        frame(p[2].t, vec![good(2), good(2)], None),
        frame(p[1].t, vec![good(1)], None),
        frame(p[3].t, vec![], None),
    ];
    let mut zero = frame(p[4].t, vec![good(4)], None);
    zero.options = Some(api::PredictionOptions {
        horizon_steps: Some(0),
        ..Default::default()
    });
    f.push(zero);
    let mut over = frame(p[4].t, vec![good(4)], None);
    over.options = Some(api::PredictionOptions {
        horizon_steps: Some(51),
        ..Default::default()
    });
    f.push(over);
    let mut many = frame(p[4].t, vec![good(4)], None);
    many.options = Some(api::PredictionOptions {
        samples: Some(101),
        ..Default::default()
    });
    f.push(many);
    let mut unknown = frame(p[4].t, vec![good(4)], None);
    unknown.options = Some(api::PredictionOptions {
        model: Some("nope".into()),
        ..Default::default()
    });
    f.push(unknown);
    f.push(frame(p[5].t, vec![good(5)], None));
    let r = stream(&mut c, f).await;
    assert_eq!(error_code(&r[0].results[0]), Code::WarmingUp);
    assert_eq!(prediction(&r[1].results[0]).steps.len(), 12);
    for res in &r[1].results[1..] {
        assert_eq!(error_code(res), Code::InvalidPose, "{}", res.track_id);
    }
    assert!(matches!(&r[1].results[1].result, Some(R::Error(e)) if e.message.contains("x is NaN")));
    prediction(&r[2].results[0]);
    assert_eq!(error_code(&r[2].results[1]), Code::DuplicateTrack);
    assert_eq!(
        error_code(&r[3].results[0]),
        Code::TimeNotIncreasing,
        "time backwards"
    );
    assert!(
        r[4].results.is_empty() && r[4].frame_error.is_none(),
        "an empty frame is fine"
    );
    for (i, needle) in [
        (5, "max_horizon_steps"),
        (6, "max_horizon_steps = 50"),
        (7, "max_samples = 100"),
        (8, "unknown model `nope`"),
    ] {
        let e = r[i]
            .frame_error
            .as_ref()
            .unwrap_or_else(|| panic!("frame {i} has no error"));
        assert_eq!(e.code, Code::InvalidOptions as i32);
        assert!(e.message.contains(needle), "{}", e.message);
    }
    // The stream survived all of it and the track kept its state.
    let last = prediction(&r[9].results[0]);
    assert!(last.observed_steps >= 5, "{}", last.observed_steps);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn limits_answer_with_the_limit_named() {
    let mut cfg = config();
    cfg.limits.max_sessions = 1;
    cfg.limits.max_tracks_per_session = 2;
    cfg.limits.max_frame_poses = 3;
    let server = start(cfg).await;
    let mut c = server.client().await;
    let p = Pose::new(0.0, 0.0, 0.0, 0.0);
    let poses: Vec<_> = (0..4).map(|i| obs(&i.to_string(), &p)).collect();
    let (tx, rx) = tokio::sync::mpsc::channel(4);
    let open = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    let mut s = open.into_inner();
    let _ = tx.send(frame(0.0, poses.clone(), None)).await;
    let r = s.next().await.and_then(Result::ok).unwrap_or_default();
    let e = r.frame_error.unwrap_or_default();
    assert_eq!(e.code, Code::LimitExceeded as i32);
    assert!(e.message.contains("max_frame_poses = 3"), "{}", e.message);
    let _ = tx.send(frame(0.4, poses[..3].to_vec(), None)).await;
    let r = s.next().await.and_then(Result::ok).unwrap_or_default();
    assert_eq!(error_code(&r.results[2]), Code::LimitExceeded);
    assert!(
        matches!(&r.results[2].result, Some(R::Error(e)) if e.message.contains("max_tracks_per_session = 2"))
    );
    // A second stream while the first is open: the session limit.
    let mut c2 = server.client().await;
    let second = c2
        .track(tokio_stream::iter(vec![frame(0.0, vec![], None)]))
        .await;
    let status = match second {
        Err(st) => st,
        Ok(resp) => match resp.into_inner().next().await {
            Some(Err(st)) => st,
            other => panic!("second session accepted: {other:?}"),
        },
    };
    assert_eq!(status.code(), tonic::Code::ResourceExhausted);
    assert!(
        status.message().contains("max_sessions = 1"),
        "{}",
        status.message()
    );
    drop(tx);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_message_over_max_message_bytes_names_the_limit() {
    let mut cfg = config();
    cfg.limits.max_message_bytes = 65536;
    let server = start(cfg).await;
    let mut c = server.client().await;
    let p = Pose::new(0.0, 1.0, 2.0, 0.0);
    // Track ids of 100 bytes: about 130 bytes per pose.
    let big = |n: usize| {
        let poses = (0..n).map(|i| obs(&format!("{i:0>100}"), &p)).collect();
        frame(0.0, poses, None)
    };
    let fits = stream(&mut c, vec![big(300)]).await;
    assert_eq!(fits[0].results.len(), 300, "a 40 kB frame fits");
    let resp = c
        .track(tokio_stream::iter(vec![big(800)]))
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    let mut s = resp.into_inner();
    match s.next().await {
        Some(Err(st)) => {
            assert_eq!(st.code(), tonic::Code::ResourceExhausted, "{st}");
            assert!(
                st.message()
                    .contains("limit limits.max_message_bytes = 65536"),
                "{st}"
            );
        }
        other => panic!("a 100 kB frame over a 64 KiB limit: {other:?}"),
    }
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn ended_and_idle_tracks_are_freed() {
    use tpose::server::session::Session;
    let server = start(config()).await;
    let tracks = zara1();
    let p = &tracks[0].poses;
    // The session itself, with the clock passed in: the TTL is 10 s of wall time.
    let mut s = Session::new(server.state.clone());
    let now = tokio::time::Instant::now();
    let f =
        |i: usize, ids: &[&str]| frame(p[i].t, ids.iter().map(|id| obs(id, &p[i])).collect(), None);
    s.process(f(0, &["a", "b"]), now);
    s.process(f(1, &["a", "b"]), now);
    assert_eq!(s.track_count(), 2);
    assert_eq!(server.state.metrics.tracks.get(), 2, "active tracks gauge");
    let mut end = f(2, &["a"]);
    end.ended_track_ids = vec!["b".into()];
    let r = s.process(end, now + std::time::Duration::from_secs(1));
    prediction(&r.results[0]);
    assert_eq!(s.track_count(), 1, "ended track freed");
    // 11 s later, b's replacement and a are idle past the TTL: freed; a restarts cold.
    let r = s.process(f(3, &["c"]), now + std::time::Duration::from_secs(12));
    assert_eq!(s.track_count(), 1);
    assert_eq!(error_code(&r.results[0]), Code::WarmingUp);
    let r = s.process(f(4, &["a"]), now + std::time::Duration::from_secs(12));
    assert_eq!(
        error_code(&r.results[0]),
        Code::WarmingUp,
        "an idle track was freed and starts over"
    );
    drop(s);
    assert_eq!(server.state.metrics.tracks.get(), 0);
    server.stop().await;
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn model_info_health_and_shutdown() {
    let server = start(config()).await;
    let mut c = server.client().await;
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(info.metadata().get("x-tpose-replica").is_some());
    let info = info.into_inner();
    assert_eq!(info.default_model, "default");
    let layers: Vec<(&str, u32)> = info
        .models
        .iter()
        .map(|m| (m.name.as_str(), m.layers))
        .collect();
    assert_eq!(layers, [("default", 1), ("default-l3", 3)]);
    let m = &info.models[0];
    assert_eq!(
        (m.variant.as_str(), m.position_mode.as_str(), m.dt),
        ("pose", "relative", 0.4)
    );
    assert_eq!(m.features, ["dx", "dy", "qz", "qw"]);
    // The default smooths jittery histories: base window 4 behind the jitter gate -0.1.
    assert_eq!(
        (
            m.feature_spec_version,
            m.base_window,
            m.min_history,
            m.base_gate
        ),
        (3, 4, 2, Some(-0.1))
    );
    assert!(
        m.validation
            .get("ade")
            .is_some_and(|a| *a > 0.0 && *a < 1.0)
    );
    let ch = Channel::from_shared(server.addr.clone())
        .unwrap_or_else(|e| panic!("{e}"))
        .connect()
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    let mut h = tonic_health::pb::health_client::HealthClient::new(ch);
    let st = h
        .check(tonic_health::pb::HealthCheckRequest {
            service: "tpose.v1.Predictor".into(),
        })
        .await
        .unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(
        st.into_inner().status,
        tonic_health::pb::health_check_response::ServingStatus::Serving as i32
    );
    // An open stream at shutdown ends with UNAVAILABLE, and serve returns.
    let (tx, rx) = tokio::sync::mpsc::channel(2);
    let mut s = c
        .track(tokio_stream::wrappers::ReceiverStream::new(rx))
        .await
        .unwrap_or_else(|e| panic!("{e}"))
        .into_inner();
    let _ = tx.send(frame(0.0, vec![], None)).await;
    let _ = s.next().await;
    let state = server.state.clone();
    let stopper = tokio::spawn(server.stop());
    let end = tokio::time::timeout(std::time::Duration::from_secs(10), s.next())
        .await
        .unwrap_or_else(|_| panic!("stream not ended"));
    match end {
        Some(Err(st)) => assert_eq!(st.code(), tonic::Code::Unavailable),
        other => panic!("expected UNAVAILABLE, got {other:?}"),
    }
    drop(tx);
    tokio::time::timeout(std::time::Duration::from_secs(10), stopper)
        .await
        .unwrap_or_else(|_| panic!("serve did not return"))
        .unwrap_or_else(|e| panic!("{e}"));
    assert!(state.shutdown.is_cancelled());
}

/// A `heading`-features model (three poses per feature) served beside the default: its tracks
/// warm up until their third pose, a new track's two poses do not fail the frame's other tracks,
/// and the mean prediction equals the offline evaluator's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_heading_model_warms_up_on_three_poses() {
    use tpose::features::{FeatureSpec, PositionMode, Variant};
    use tpose::model::{TractModel, export_onnx};
    use tpose::predictor::LstmPredictor;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut meta = TractModel::load(&root.join("models/default.onnx"))
        .unwrap_or_else(|e| panic!("{e}"))
        .meta;
    let tracks = zara1();
    meta.features = FeatureSpec::new(Variant::Pose, PositionMode::Heading, 0).fit(&tracks[..20]);
    meta.layers = 1;
    let mut w = tpose::train::init_weights(4, meta.hidden, 1, 9);
    // A head that turns and slows: the heading frame changes the answer.
    let mut k = 0.41f32;
    for v in w.head_w.iter_mut() {
        k = (k * 7.13).fract();
        *v = (k - 0.5) * 0.05;
    }
    let dir = std::env::temp_dir().join(format!("tpose-heading-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap_or_else(|e| panic!("{e}"));
    let path = dir.join("heading.onnx");
    export_onnx(&path, &w, &meta).unwrap_or_else(|e| panic!("{e}"));
    let mut cfg = config();
    cfg.models.push(tpose::server::config::ModelEntry {
        name: "heading".into(),
        path: path.clone(),
    });
    let server = start(cfg).await;
    let mut c = server.client().await;
    let hist = &long_track(&tracks).poses[..8];
    let o = mean_opts_of("heading");
    // Track "a" every frame; track "b" joins at frame 6 with its first pose.
    let mut frames = track_frames("a", hist, o);
    for (f, p) in frames.iter_mut().zip(hist).skip(5) {
        f.poses.push(obs("b", p));
    }
    let r = stream(&mut c, frames).await;
    for f in &r[..2] {
        assert_eq!(error_code(&f.results[0]), Code::WarmingUp);
    }
    for f in &r[2..] {
        prediction(&f.results[0]);
    }
    // "b" has 1, 2, 3 poses in frames 6, 7, 8: warming up, warming up, predicted; "a" unharmed.
    assert_eq!(error_code(&r[5].results[1]), Code::WarmingUp);
    assert_eq!(error_code(&r[6].results[1]), Code::WarmingUp);
    prediction(&r[7].results[1]);
    let served = prediction(&r[7].results[0]).clone();
    let offline = LstmPredictor::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_offline_mean(&served, &offline, hist);
    // Not constant velocity: the head's corrections are in the served answer.
    let (a, b) = (&hist[6], &hist[7]);
    let cv = (b.x + 12.0 * (b.x - a.x), b.y + 12.0 * (b.y - a.y));
    let last = &served.steps[11];
    assert!((last.x - cv.0).hypot(last.y - cv.1) > 0.05);
    server.stop().await;
    let _ = std::fs::remove_dir_all(&dir);
}

/// A model whose correction's base is the mean of the last 6 displacements (feature spec
/// version 2: the shipped L-CAS model), streamed one pose a frame: it warms up until it has 7
/// poses, then answers what the offline evaluator predicts from the same history.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_base_window_model_streamed_pose_by_pose_is_the_offline_one() {
    use tpose::predictor::LstmPredictor;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/lcas-pose.onnx");
    let offline = LstmPredictor::load(&path).unwrap_or_else(|e| panic!("{e}"));
    assert_eq!(offline.meta().features.base_window, 6);
    let mut cfg = config();
    cfg.models.push(tpose::server::config::ModelEntry {
        name: "lcas".into(),
        path,
    });
    let server = start(cfg).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let hist = &long_track(&tracks).poses[..10];
    let o = mean_opts_of("lcas");
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap_or_else(|e| panic!("{e}"))
        .into_inner();
    let lcas = info.models.iter().find(|m| m.name == "lcas");
    assert_eq!(
        lcas.map(|m| (
            m.feature_spec_version,
            m.base_window,
            m.min_history,
            m.base_gate
        )),
        Some((2, 6, 7, None))
    );
    let r = stream(&mut c, track_frames("a", hist, o)).await;
    for f in &r[..6] {
        assert_eq!(error_code(&f.results[0]), Code::WarmingUp);
    }
    for (n, f) in r.iter().enumerate().skip(6) {
        assert_offline_mean(prediction(&f.results[0]), &offline, &hist[..=n]);
    }
    server.stop().await;
}
