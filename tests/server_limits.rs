//! The prediction service's limits and in-band errors (bad input, far-apart times, the sizes of
//! frames and answers), tested against a real server on a real port through the generated tonic
//! client.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use tokio_stream::StreamExt;
use tpose_api::{self as api, error::Code, track_result::Result as R};
use tpose_core::pose::Pose;

use common::server::*;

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
    // Pose 4 again under options out of range: zero steps, too many steps, too many samples, a
    // model that is not loaded.
    let asking = |options: api::PredictionOptions| {
        let mut fr = frame(p[4].t, vec![good(4)], None);
        fr.options = Some(options);
        fr
    };
    let none = api::PredictionOptions::default;
    f.push(asking(api::PredictionOptions {
        horizon_steps: Some(0),
        ..none()
    }));
    f.push(asking(api::PredictionOptions {
        horizon_steps: Some(51),
        ..none()
    }));
    f.push(asking(api::PredictionOptions {
        samples: Some(101),
        ..none()
    }));
    f.push(asking(api::PredictionOptions {
        model: Some("nope".into()),
        ..none()
    }));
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
async fn far_apart_times_are_a_restart_and_out_of_range_values_are_refused() {
    let server = start(config()).await;
    let mut c = server.client().await;
    let tracks = zara1();
    let tr = long_track(&tracks);
    let recent = &tr.poses[..12];
    let o = opts(12, 20, api::RolloutMode::Sampled);
    let request = |history: Vec<api::TimedPose>| api::PredictRequest {
        options: o.clone(),
        track_id: "p".into(),
        history,
    };
    let mut c2 = c.clone();
    let mut predict = async move |history: Vec<api::TimedPose>| {
        c2.predict(request(history))
            .await
            .map(|r| r.into_inner().prediction.unwrap_or_default())
    };
    let alone = predict(timed(recent)).await.unwrap();
    // The same poses after one seen 1e9 s earlier: a restart, not 2.5e9 grid points to replay
    // (which once took the server down with them).
    let mut far = timed(&recent[..1]);
    far[0].t -= 1e9;
    far.extend(timed(recent));
    let after_gap = predict(far).await.unwrap();
    assert_eq!(after_gap.steps, alone.steps);
    assert_eq!(after_gap.observed_steps, alone.observed_steps);

    // A re-warm history with the same gap inside, and one that ends 1e9 s before its frame.
    let (last, before) = recent.split_last().unwrap_or_else(|| panic!("empty"));
    let rewarm = |id: &str, history: Vec<api::TimedPose>| api::Observation {
        history,
        ..obs(id, last)
    };
    let mut gap_inside = timed(&recent[..1]);
    gap_inside[0].t -= 1e9;
    gap_inside.extend(timed(before));
    let mut gap_before_frame = timed(before);
    for h in &mut gap_before_frame {
        h.t -= 1e9;
    }
    let good = |i: usize| obs("good", &recent[i]);
    let bad_x = api::Observation {
        x: 1e9,
        ..obs("far", last)
    };
    let r = stream(
        &mut c,
        vec![
            frame(recent[10].t, vec![good(10)], o.clone()),
            frame(
                last.t,
                vec![
                    good(11),
                    rewarm("p", gap_inside),
                    rewarm("before", gap_before_frame),
                    bad_x,
                ],
                None,
            ),
            frame(1.7e12, vec![good(11)], None),
            // The clock set back 100 s (a replayed log): a restart, not a stale track.
            frame(last.t - 100.0, vec![good(11)], None),
            frame(last.t - 99.6, vec![good(11)], None),
        ],
    )
    .await;
    assert_eq!(error_code(&r[3].results[0]), Code::WarmingUp);
    assert_eq!(prediction(&r[4].results[0]).observed_steps, 2);
    // Batched with another track, the re-warmed one runs on another plan than Predict's one row
    // (its floating-point sums in another order: 1e-9 apart on AVX-512, identical on AVX2).
    let apart = steps_apart(&prediction(&r[1].results[1]).steps, &alone.steps);
    assert!(apart < 1e-6, "{apart}");
    assert_eq!(error_code(&r[1].results[2]), Code::WarmingUp);
    assert_eq!(error_code(&r[1].results[3]), Code::InvalidPose);
    assert!(
        matches!(&r[1].results[3].result, Some(R::Error(e)) if e.message.contains("x = 1000000000 m is beyond")),
        "{:?}",
        r[1].results[3]
    );
    let e = r[2].frame_error.clone().unwrap_or_default();
    assert_eq!(e.code, Code::InvalidPose as i32);
    assert!(e.message.contains("milliseconds"), "{}", e.message);

    // Predict names the pose whose time is out of range; the server still answers as before.
    let mut ms = timed(&recent[..2]);
    ms[1].t = 1.7e12;
    let status = predict(ms)
        .await
        .err()
        .unwrap_or_else(|| panic!("accepted"));
    assert_eq!(status.code(), tonic::Code::InvalidArgument);
    assert!(
        status
            .message()
            .contains("history[1].t = 1700000000000 is beyond"),
        "{}",
        status.message()
    );
    let again = predict(timed(recent)).await.unwrap();
    assert_eq!(again.steps, alone.steps);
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
        .unwrap();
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
async fn an_answer_over_max_response_bytes_is_refused_whole() {
    let mut cfg = config();
    cfg.limits.max_response_bytes = 64 << 10;
    let server = start(cfg).await;
    let mut c = server.client().await;
    let at = |t: f64| -> Vec<api::Observation> {
        (0..25)
            .map(|i| obs(&format!("p{i}"), &Pose::new(t, t, i as f64, 0.0)))
            .collect()
    };
    let with_samples = api::PredictionOptions {
        return_samples: Some(true),
        ..opts(12, 20, api::RolloutMode::Sampled).unwrap_or_default()
    };
    let r = stream(
        &mut c,
        vec![
            frame(0.0, at(0.0), opts(12, 20, api::RolloutMode::Sampled)),
            // 25 tracks × 20 samples × 12 steps: about 250 KB.
            api::TrackRequest {
                options: Some(with_samples),
                ..frame(0.4, at(0.4), None)
            },
            // The same frame without the samples: the refused one consumed nothing.
            frame(0.4, at(0.4), None),
        ],
    )
    .await;
    let e = r[1].frame_error.clone().unwrap_or_default();
    assert_eq!(e.code, Code::LimitExceeded as i32);
    assert!(
        e.message
            .contains("limit limits.max_response_bytes = 65536"),
        "{}",
        e.message
    );
    assert!(r[1].results.is_empty());
    assert_eq!(r[2].results.len(), 25);
    for res in &r[2].results {
        let p = prediction(res);
        assert_eq!((p.steps.len(), p.samples.len()), (12, 0));
    }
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
    let resp = c.track(tokio_stream::iter(vec![big(800)])).await.unwrap();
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
