//! The prediction service's predictions, tested against a real server on a real port with the
//! shipped models, through the generated tonic client (limits, bad input and lifecycle:
//! `server_limits.rs`).
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use tpose_api::{self as api, error::Code, track_result::Result as R};

use common::server::*;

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
    let regions = tpose_core::model::TractModel::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
    )
    .unwrap()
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
    use tpose_core::predictor::LstmPredictor;
    let server = start(config()).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let offline = LstmPredictor::load(
        &std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/default.onnx"),
    )
    .unwrap();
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
        .unwrap()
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
                .unwrap()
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
/// A `heading`-features model (three poses per feature) served beside the default: its tracks
/// warm up until their third pose, a new track's two poses do not fail the frame's other tracks,
/// and the mean prediction equals the offline evaluator's.
#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_heading_model_warms_up_on_three_poses() {
    use tpose_core::features::{FeatureSpec, PositionMode, Variant};
    use tpose_core::model::{TractModel, export_onnx};
    use tpose_core::predictor::LstmPredictor;
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let mut meta = TractModel::load(&root.join("models/default.onnx"))
        .unwrap()
        .meta;
    let tracks = zara1();
    meta.features = FeatureSpec::new(Variant::Pose, PositionMode::Heading, 0).fit(&tracks[..20]);
    meta.layers = 1;
    let mut w = tpose_core::model::init_weights(4, meta.hidden, 1, 9);
    // A head that turns and slows: the heading frame changes the answer.
    let mut k = 0.41f32;
    for v in w.head_w.iter_mut() {
        k = (k * 7.13).fract();
        *v = (k - 0.5) * 0.05;
    }
    let dir = std::env::temp_dir().join(format!("tpose-heading-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("heading.onnx");
    export_onnx(&path, &w, &meta).unwrap();
    let mut cfg = config();
    cfg.models
        .push(tpose::server::config::ModelEntry::file("heading", &path));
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
    let offline = LstmPredictor::load(&path).unwrap();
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
    use tpose_core::predictor::LstmPredictor;
    let path = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("models/lcas-pose.onnx");
    let offline = LstmPredictor::load(&path).unwrap();
    assert_eq!(offline.meta().features.base_window, 6);
    let mut cfg = config();
    cfg.models
        .push(tpose::server::config::ModelEntry::file("lcas", path));
    let server = start(cfg).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let hist = &long_track(&tracks).poses[..10];
    let o = mean_opts_of("lcas");
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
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

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn gzip_frames_and_answers_equal_plain_ones() {
    use tonic::codec::CompressionEncoding::Gzip;
    let tracks = zara1();
    let hist = &long_track(&tracks).poses[..12];
    let o = opts(12, 20, api::RolloutMode::Sampled);
    let request = || api::PredictRequest {
        options: o.clone(),
        track_id: "g".into(),
        history: timed(hist),
    };
    let plain_server = start(config()).await;
    let mut plain = plain_server.client().await;
    let expected = plain.predict(request()).await.unwrap().into_inner();
    let streamed = stream(&mut plain, track_frames("g", hist, o.clone())).await;
    // A client that compresses its requests, against the default server: understood, and
    // answered plainly although the client accepts gzip.
    let mut zipping = plain.clone().send_compressed(Gzip).accept_compressed(Gzip);
    let r = zipping.predict(request()).await.unwrap();
    assert_eq!(r.metadata().get("grpc-encoding"), None);
    assert_eq!(r.into_inner(), expected);
    assert_eq!(
        stream(&mut zipping, track_frames("g", hist, o.clone())).await,
        streamed
    );
    plain_server.stop().await;

    // With compress_answers the answers go out in gzip, to clients that accept it.
    let mut cfg = config();
    cfg.compress_answers = true;
    let server = start(cfg).await;
    let mut c = server.client().await.accept_compressed(Gzip);
    let r = c.predict(request()).await.unwrap();
    assert_eq!(
        r.metadata().get("grpc-encoding").map(|v| v.as_bytes()),
        Some(&b"gzip"[..])
    );
    assert_eq!(r.into_inner(), expected);
    assert_eq!(
        stream(&mut c, track_frames("g", hist, o.clone())).await,
        streamed
    );
    server.stop().await;
}
