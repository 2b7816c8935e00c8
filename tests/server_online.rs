//! The online correction through a real server and real clients: on people of a site the
//! served model never saw (L-CAS's validation persons, `models/default-eth-ucy.onnx`, trained
//! on ETH/UCY only) its regions move toward their targets; a client sending fabricated poses
//! beside a good one leaves the good one's answers bit for bit as they were; the state
//! survives a restart of the same model version; `online.enabled = false` serves the fitted
//! radii and the model's own mean.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::collections::{BTreeMap, HashMap};

use common::server::{Server, config, frame, lockstep_as, obs, start, step_fields};
use tpose::server::auth::{ClientToken, sha256_hex};
use tpose::server::config::{ModelEntry, ServerConfig};
use tpose_api as api;
use tpose_core::data::LoadOptions;
use tpose_core::data::site::{SitePart, load_site};
use tpose_core::online::pending::position_at;
use tpose_core::region::{GAUSSIAN2_2SIGMA, inside, mahalanobis2};
use tpose_core::track::Track;

const MODEL: &str = "models/default-eth-ucy.onnx";

fn served_by(model: &str) -> ServerConfig {
    let mut cfg = config();
    cfg.online = Default::default();
    cfg.models = vec![ModelEntry::file("default", common::repo_root().join(model))];
    cfg
}

fn lcas_val() -> Vec<Track> {
    let opts = LoadOptions {
        dt: Some(0.4),
        ..LoadOptions::default()
    };
    load_site(&common::data_root(), "lcas", SitePart::Val, &opts)
        .unwrap()
        .tracks
}

/// The tracks' poses as frames in time order (one frame per grid time), ended tracks named.
fn frames(tracks: &[Track]) -> Vec<api::TrackRequest> {
    let mut by_time: BTreeMap<i64, Vec<api::Observation>> = BTreeMap::new();
    for t in tracks {
        for p in &t.poses {
            by_time
                .entry((p.t * 1000.0).round() as i64)
                .or_default()
                .push(obs(&t.id, p));
        }
    }
    by_time
        .into_iter()
        .map(|(ms, poses)| frame(ms as f64 / 1000.0, poses, None))
        .collect()
}

/// Streams `frames` as the client of `token` (none: anonymous), each after the answer to the
/// one before, and returns the answers.
async fn stream_as(
    server: &Server,
    token: Option<&'static str>,
    frames: Vec<api::TrackRequest>,
) -> Vec<api::TrackResponse> {
    let out = lockstep_as(&server.addr, token, &frames).await;
    for r in &out {
        assert!(r.frame_error.is_none(), "{:?}", r.frame_error);
    }
    out
}

/// Per answer, in order: the share of its predictions' steps whose truth (the track's later
/// poses) fell inside the served 2σ region, as (inside, scored).
fn inside_2sigma(tracks: &[Track], answers: &[api::TrackResponse]) -> Vec<(usize, usize)> {
    let by_id: HashMap<&str, &Track> = tracks.iter().map(|t| (t.id.as_str(), t)).collect();
    answers
        .iter()
        .map(|a| {
            let (mut hit, mut n) = (0, 0);
            for r in &a.results {
                let Some(api::track_result::Result::Prediction(p)) = &r.result else {
                    continue;
                };
                let truth = &by_id[r.track_id.as_str()].poses;
                for s in &p.steps {
                    let Some([x, y]) = position_at(truth, s.t) else {
                        continue;
                    };
                    let cov = nalgebra::Matrix2::new(s.cov_xx, s.cov_xy, s.cov_xy, s.cov_yy);
                    let d2 = mahalanobis2(cov, nalgebra::Vector2::new(x - s.x, y - s.y));
                    n += 1;
                    hit += usize::from(inside(d2, s.region_radius_2sigma));
                }
            }
            (hit, n)
        })
        .collect()
}

fn share(v: &[(usize, usize)]) -> f64 {
    let (h, n) = v.iter().fold((0, 0), |(a, b), (h, n)| (a + h, b + n));
    h as f64 / n.max(1) as f64
}

fn predictions(answers: &[api::TrackResponse]) -> impl Iterator<Item = &api::Prediction> {
    answers
        .iter()
        .flat_map(|a| &a.results)
        .filter_map(|r| match &r.result {
            Some(api::track_result::Result::Prediction(p)) => Some(p),
            _ => None,
        })
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn at_a_site_no_model_saw_the_regions_move_toward_their_target() {
    let tracks = lcas_val();
    let fr = frames(&tracks);
    let mut off_cfg = served_by(MODEL);
    off_cfg.online.enabled = false;
    let off = start(off_cfg).await;
    let fitted = stream_as(&off, None, fr.clone()).await;
    off.stop().await;
    let on = start(served_by(MODEL)).await;
    let online = stream_as(&on, None, fr).await;
    let mut c = on.client().await;
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
        .into_inner();
    let text = on.state.metrics.render();
    on.stop().await;

    // Off: today's server, the fitted radii and the model's own mean.
    for p in predictions(&fitted) {
        assert_eq!(p.online_scope, "");
        for s in &p.steps {
            assert_eq!((s.region_scale_1sigma, s.region_scale_2sigma), (1.0, 1.0));
            assert_eq!(
                (s.weight_model, s.weight_cv, s.weight_gated),
                (1.0, 0.0, 0.0)
            );
        }
    }
    // The second half of each stream, after the warm-up.
    let half = |v: &[(usize, usize)]| share(&v[v.len() / 2..]);
    let (f, o) = (
        half(&inside_2sigma(&tracks, &fitted)),
        half(&inside_2sigma(&tracks, &online)),
    );
    eprintln!(
        "inside 2σ, second half: fitted {f:.3}, online {o:.3} (target {GAUSSIAN2_2SIGMA:.3})"
    );
    assert!(
        f < GAUSSIAN2_2SIGMA - 0.15,
        "the fitted regions were expected too narrow here: {f:.3}"
    );
    assert!(
        (GAUSSIAN2_2SIGMA - o) < 0.6 * (GAUSSIAN2_2SIGMA - f),
        "online {o:.3} did not move toward the target from {f:.3}"
    );
    // What was served says so: scales above 1 by the end, the scope named.
    let last: Vec<&api::Prediction> = predictions(&online).collect();
    let end = last.last().unwrap();
    assert_eq!(end.online_scope, "anonymous");
    assert!(
        end.steps.iter().all(|s| s.region_scale_2sigma > 1.05),
        "{:?}",
        end.steps
    );
    for s in &end.steps {
        let w = s.weight_model + s.weight_cv + s.weight_gated;
        assert!((w - 1.0).abs() < 1e-9, "weights sum to {w}");
    }
    let cells: Vec<&api::OnlineCell> = info.models.iter().flat_map(|m| &m.online).collect();
    assert!(!cells.is_empty() && cells.iter().all(|c| c.scope == "anonymous"));
    assert!(
        cells
            .iter()
            .any(|c| c.outcomes > 20 && c.region_scale_2sigma > 1.05),
        "{cells:?}"
    );
    assert!(
        text.contains("tpose_online_outcomes_total{"),
        "no online metrics"
    );
    assert!(
        text.contains("tpose_online_weight_sum{"),
        "no online metrics"
    );
}

/// Poses no person makes: a jump of tens of metres every frame.
fn fabricated(n: usize) -> Vec<api::TrackRequest> {
    (0..n)
        .map(|i| {
            let t = 1000.0 + 0.4 * i as f64;
            let x = if i % 2 == 0 { 0.0 } else { 40.0 };
            let poses = (0..5)
                .map(|k| api::Observation {
                    track_id: format!("ghost{k}"),
                    x: x + k as f64,
                    y: -x,
                    yaw: None,
                    history: vec![],
                })
                .collect();
            frame(t, poses, None)
        })
        .collect()
}

fn with_two_clients(mut cfg: ServerConfig) -> ServerConfig {
    cfg.auth.clients = vec![
        ClientToken {
            name: "good".into(),
            sha256: sha256_hex("good-token"),
        },
        ClientToken {
            name: "hostile".into(),
            sha256: sha256_hex("hostile-token"),
        },
    ];
    cfg
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_client_sending_fabricated_poses_moves_only_its_own_state() {
    let tracks = lcas_val();
    let fr = frames(&tracks);
    let alone = start(with_two_clients(served_by(MODEL))).await;
    let before = stream_as(&alone, Some("good-token"), fr.clone()).await;
    alone.stop().await;

    let beside = start(with_two_clients(served_by(MODEL))).await;
    let hostile = {
        let ghosts = fabricated(fr.len());
        let s = &beside;
        async move { stream_as(s, Some("hostile-token"), ghosts).await }
    };
    let good = stream_as(&beside, Some("good-token"), fr);
    let (after, ghosts) = tokio::join!(good, hostile);
    let snap = beside.state.online.as_ref().unwrap().snapshot(None);
    beside.stop().await;

    // The hostile client did learn (its own scope), the good one's answers are unchanged.
    let scopes: Vec<&str> = snap.scopes.iter().map(|s| s.scope.as_str()).collect();
    assert_eq!(scopes, ["good", "hostile"]);
    assert!(predictions(&ghosts).count() > 0);
    assert!(predictions(&ghosts).all(|p| p.online_scope == "hostile"));
    // Every number of every step: the model's and what the correction served.
    let fields = |p: &api::Prediction| -> Vec<([f64; 10], [f64; 5])> {
        p.steps
            .iter()
            .map(|s| {
                let served = [
                    s.region_scale_1sigma,
                    s.region_scale_2sigma,
                    s.weight_model,
                    s.weight_cv,
                    s.weight_gated,
                ];
                (step_fields(s), served)
            })
            .collect()
    };
    let (a, b): (Vec<_>, Vec<_>) = (
        predictions(&before).map(fields).collect(),
        predictions(&after).map(fields).collect(),
    );
    assert!(a.len() > 300, "{} predictions", a.len());
    assert_eq!(
        a, b,
        "the good client's answers changed beside the hostile one"
    );
    // And the good client moved: its last answers are not the fitted ones.
    assert!(predictions(&after).last().unwrap().steps[11].region_scale_2sigma != 1.0);
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn the_state_survives_a_restart_of_the_same_version_and_not_a_new_one() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("online.json");
    let tracks = lcas_val();
    let mut cfg = served_by(MODEL);
    cfg.online.state_file = Some(file.clone());
    let first = start(cfg.clone()).await;
    stream_as(&first, None, frames(&tracks)).await;
    let learnt = first.state.online.as_ref().unwrap().snapshot(None);
    first.stop().await;
    assert!(file.exists(), "no state saved at shutdown");

    let again = start(cfg.clone()).await;
    let restored = again.state.online.as_ref().unwrap().snapshot(None);
    // The next prediction is served from the restored state, not the fitted radii.
    let mut c = again.client().await;
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
        .into_inner();
    again.stop().await;
    assert_eq!(restored, learnt);
    assert!(info.models[0].online.iter().any(|c| c.outcomes > 0));

    // Another model version starts from its own fitted radii.
    let mut other = cfg;
    other.models = vec![ModelEntry::file(
        "default",
        common::repo_root().join("models/default.onnx"),
    )];
    let fresh = start(other).await;
    let mut c = fresh.client().await;
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
        .into_inner();
    fresh.stop().await;
    assert!(
        info.models[0].online.is_empty(),
        "{:?}",
        info.models[0].online
    );

    // A state file that is not one is refused at start, naming the key.
    std::fs::write(&file, b"{\"format\": 1, \"scopes\": [{\"scope\": \"x\"").unwrap();
    let mut bad = served_by(MODEL);
    bad.online.state_file = Some(file);
    let registry = tpose::server::registry::Registry::load(&bad).unwrap();
    let err = tpose::server::state::AppState::new(bad, registry).unwrap_err();
    assert!(err.to_string().contains("online.state_file"), "{err}");
}
