//! Seeded answers do not depend on load: the proto promises that the same seed, model, history
//! and options give the same prediction. One real stream of zara1 frames is sent in lockstep, as
//! a burst (so that frames are skipped) and beside a twin stream with the same track ids, and
//! every (track, stamp) answered in two of those runs is compared bit for bit.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::BTreeMap;

use common::server::{burst, config, frame, lockstep_as, obs, start, step_fields, stream, zara1};
use tpose_api::{self as api, track_result::Result as R};
use tpose_core::pose::Pose;

/// A scene's frames at the grid's 0.4 s: every pose of every track seen at that stamp (the
/// first 40 stamps with poses of zara1's test scene), a seeded sampled rollout.
const FRAMES: usize = 200;

fn scene_frames() -> Vec<api::TrackRequest> {
    let tracks = zara1();
    let mut at: BTreeMap<i64, Vec<(String, Pose)>> = BTreeMap::new();
    for (i, t) in tracks.iter().enumerate() {
        for p in &t.poses {
            at.entry((p.t * 10.0).round() as i64)
                .or_default()
                .push((format!("p{i}"), *p));
        }
    }
    let options = Some(api::PredictionOptions {
        horizon_steps: Some(12),
        samples: Some(20),
        seed: Some(42),
        mode: api::RolloutMode::Sampled as i32,
        ..Default::default()
    });
    at.into_values()
        .filter(|poses| poses.len() >= 3)
        .take(FRAMES)
        .enumerate()
        .map(|(k, poses)| {
            let stamp = poses[0].1.t;
            let obs = poses.iter().map(|(id, p)| obs(id, p)).collect();
            frame(stamp, obs, if k == 0 { options.clone() } else { None })
        })
        .collect()
}

/// Every prediction answered, by (track, stamp bits), as the bits of every number in it.
fn answered(resps: &[api::TrackResponse]) -> BTreeMap<(String, u64), Vec<u64>> {
    let mut out = BTreeMap::new();
    for r in resps {
        for t in &r.results {
            if let Some(R::Prediction(p)) = &t.result {
                let bits = p
                    .steps
                    .iter()
                    .flat_map(step_fields)
                    .map(f64::to_bits)
                    .collect();
                out.insert((t.track_id.clone(), r.stamp.to_bits()), bits);
            }
        }
    }
    out
}

/// The (track, stamp) answered in both runs, and how many of them differ in any bit.
fn compare(
    a: &BTreeMap<(String, u64), Vec<u64>>,
    b: &BTreeMap<(String, u64), Vec<u64>>,
) -> (usize, Vec<String>) {
    let mut common = 0;
    let mut differ = Vec::new();
    for (k, va) in a {
        if let Some(vb) = b.get(k) {
            common += 1;
            if va != vb {
                differ.push(format!("{} at {}", k.0, f64::from_bits(k.1)));
            }
        }
    }
    (common, differ)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn seeded_answers_are_the_same_in_lockstep_in_a_burst_and_beside_a_twin() {
    let s = start(config()).await;
    let frames = scene_frames();
    assert_eq!(frames.len(), FRAMES);
    let mut c = s.client().await;

    let lockstep = answered(&stream(&mut c, frames.clone()).await);
    let again = answered(&stream(&mut c, frames.clone()).await);
    assert!(lockstep.len() > 100, "{} predictions", lockstep.len());
    assert_eq!(lockstep, again, "two lockstep runs differ");

    let mut skipped_some = false;
    for round in 0..3 {
        let resps = burst(&mut c, frames.clone()).await;
        skipped_some |= resps.iter().any(|r| {
            r.results.iter().any(|t| {
                matches!(&t.result, Some(R::Error(e)) if e.code == api::error::Code::Skipped as i32)
            })
        });
        let (common, differ) = compare(&lockstep, &answered(&resps));
        assert!(common > 0, "burst {round}: nothing answered in common");
        assert!(
            differ.is_empty(),
            "burst {round}: {} of {common} differ: {differ:?}",
            differ.len()
        );
    }
    assert!(
        skipped_some,
        "no burst skipped a frame: the test did not test skipping"
    );

    // Beside a twin stream of the same client with the same track ids, sent at once.
    let (mut c1, mut c2) = (c.clone(), c.clone());
    let (f1, f2) = (frames.clone(), frames.clone());
    let (a, b) = tokio::join!(burst(&mut c1, f1), burst(&mut c2, f2));
    for (name, resps) in [("stream", a), ("its twin", b)] {
        let (common, differ) = compare(&lockstep, &answered(&resps));
        assert!(common > 0, "{name}: nothing answered in common");
        assert!(
            differ.is_empty(),
            "beside a twin, {name}: {} of {common} differ: {differ:?}",
            differ.len()
        );
    }
    s.stop().await;
}

/// Frames of different clients that are ready together roll out in one batch (the batcher
/// joins another client's batch); a track's answer must not depend on it: two clients sending
/// the same frames at once each get the answers one of them gets alone, bit for bit.
#[tokio::test(flavor = "multi_thread", worker_threads = 4)]
async fn seeded_answers_do_not_depend_on_another_clients_frames_beside_them() {
    use tpose::server::auth::{ClientToken, sha256_hex};
    let mut cfg = config();
    cfg.auth.clients = ["a", "b"]
        .iter()
        .map(|n| ClientToken {
            name: (*n).into(),
            sha256: sha256_hex(&format!("{n}-token")),
        })
        .collect();
    let s = start(cfg).await;
    let _ = s.client().await;
    let frames = scene_frames();
    let alone = answered(&lockstep_as(&s.addr, Some("a-token"), &frames).await);
    assert!(alone.len() > 100, "{} predictions", alone.len());
    let (a, b) = tokio::join!(
        lockstep_as(&s.addr, Some("a-token"), &frames),
        lockstep_as(&s.addr, Some("b-token"), &frames)
    );
    for (name, resps) in [("client a", a), ("client b", b)] {
        let got = answered(&resps);
        assert_eq!(got.len(), alone.len(), "{name}");
        let (common, differ) = compare(&alone, &got);
        assert!(
            differ.is_empty(),
            "beside another client, {name}: {} of {common} differ: {differ:?}",
            differ.len()
        );
    }
    s.stop().await;
}
