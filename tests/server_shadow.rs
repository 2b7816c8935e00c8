//! Shadow scoring on a real server streamed zara1's real people (every person of a frame in one
//! request, each frame after the answer to the one before): a candidate better for them than
//! the served model is scored beside it, promoted by itself under the open stream (the file
//! written over the served one, the stream answering with the new version without ending),
//! and the decision is in the metrics, GetModelInfo and the deployment log's decisions
//! channel; a worse candidate is rejected and never answers anyone; and a promoted model that
//! turns out worse than the one it replaced (the tracker starts sending yaw 0, which the promoted
//! model reads and the replaced one does not) is rolled back by itself, audited the same way.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use std::path::{Path, PathBuf};

use common::server::{config, start, stream};
use tpose::server::config::ModelEntry;
use tpose_api as api;

fn model(name: &str) -> PathBuf {
    common::repo_root().join("models").join(name)
}

fn version(path: &Path) -> String {
    tpose::server::registry::version_of(&std::fs::read(path).unwrap())
}

/// The versions the answers' predictions came from, in order of the frames.
fn versions(answers: &[api::TrackResponse]) -> Vec<String> {
    answers
        .iter()
        .filter_map(|a| {
            a.results.iter().find_map(|r| match &r.result {
                Some(api::track_result::Result::Prediction(p)) => Some(p.model_version.clone()),
                _ => None,
            })
        })
        .collect()
}

/// The JSON records of a deployment log's decisions channel.
fn logged_decisions(log: &Path) -> Vec<serde_json::Value> {
    let mut out = Vec::new();
    for f in std::fs::read_dir(log).unwrap() {
        let bytes = std::fs::read(f.unwrap().path()).unwrap();
        for m in mcap::MessageStream::new(&bytes).unwrap() {
            let m = m.unwrap();
            if m.channel.topic == tpose_deploylog::DECISIONS_TOPIC {
                assert_eq!(m.channel.message_encoding, "json");
                out.push(serde_json::from_slice(&m.data).unwrap());
            }
        }
    }
    out
}

fn shadowed(
    dir: &Path,
    served: &str,
    candidate: &str,
) -> (tpose::server::config::ServerConfig, PathBuf, PathBuf) {
    let served_path = dir.join("serving.onnx");
    let cand_path = dir.join("candidate.onnx");
    std::fs::copy(model(served), &served_path).unwrap();
    std::fs::copy(model(candidate), &cand_path).unwrap();
    let mut cfg = config();
    cfg.models = vec![ModelEntry::file("default", &served_path)];
    cfg.shadow.candidate = Some(cand_path.clone());
    cfg.shadow.min_outcomes = 3000;
    // The replaced version stays watched to the end of the stream (GetModelInfo shows it).
    cfg.shadow.rollback_outcomes = 1 << 30;
    cfg.log.dir = dir.join("log");
    cfg.log.flush_s = 0.2;
    (cfg, served_path, cand_path)
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_better_candidate_is_promoted_under_an_open_stream_and_audited() {
    let dir = tempfile::tempdir().unwrap();
    // Served: the L-CAS model (a lab, 2-D); candidate: the default, which knows crowds.
    let (cfg, served, cand) = shadowed(dir.path(), "lcas-2d.onnx", "default.onnx");
    let (v_served, v_cand) = (version(&served), version(&cand));
    let server = start(cfg).await;
    let mut c = server.client().await;
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
        .into_inner();
    let sh = info.models[0].shadow.clone().expect("the shadow runs");
    assert_eq!(
        (sh.version.as_str(), sh.role.as_str()),
        (v_cand.as_str(), "candidate")
    );
    assert_eq!(sh.served_version, v_served);

    let answers = stream(&mut c, tpose_testkit::zara1_frames()).await;
    let seen = versions(&answers);
    let first_new = seen.iter().position(|v| *v == v_cand);
    assert_eq!(seen.first(), Some(&v_served));
    let first_new = first_new.expect("the stream never answered with the promoted version");
    assert!(seen[first_new..].iter().all(|v| *v == v_cand), "{seen:?}");
    assert_eq!(
        version(&served),
        v_cand,
        "the served file is the candidate's"
    );
    assert_eq!(
        version(&served.with_extension("replaced.onnx")),
        v_served,
        "the replaced version is kept"
    );

    let m = server.state.metrics.render();
    assert!(
        m.contains(r#"tpose_shadow_decisions_total{decision="promoted",model="default"} 1"#),
        "{m}"
    );
    assert!(m.contains("tpose_shadow_error_sum_m{"), "{m}");
    // After the promotion the replaced version is the new one's shadow (worse: not back).
    let info = c
        .get_model_info(api::GetModelInfoRequest {})
        .await
        .unwrap()
        .into_inner();
    assert_eq!(info.models[0].version, v_cand);
    let sh = info.models[0]
        .shadow
        .clone()
        .expect("the replaced version is watched");
    assert_eq!(
        (sh.version.as_str(), sh.role.as_str()),
        (v_served.as_str(), "replaced")
    );
    let last: serde_json::Value = serde_json::from_str(&sh.last_decision).unwrap();
    assert_eq!(last["decision"], "promoted");
    assert!(last["outcomes"].as_u64().unwrap() >= 3000);
    assert!(
        last["shadow_error_m"].as_f64().unwrap() < 0.98 * last["served_error_m"].as_f64().unwrap(),
        "{last}"
    );
    assert!(!m.contains(r#"decision="rolled_back""#), "{m}");
    server.stop().await;
    let logged = logged_decisions(&dir.path().join("log"));
    assert!(
        logged.iter().any(|d| d["decision"] == "promoted"
            && d["served_version"] == v_served.as_str()
            && d["shadow_version"] == v_cand.as_str()),
        "{logged:?}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_worse_candidate_is_rejected_and_never_answers() {
    let dir = tempfile::tempdir().unwrap();
    let (cfg, served, _) = shadowed(dir.path(), "default.onnx", "lcas-2d.onnx");
    let v_served = version(&served);
    let server = start(cfg).await;
    let mut c = server.client().await;
    let answers = stream(&mut c, tpose_testkit::zara1_frames()).await;
    assert!(versions(&answers).iter().all(|v| *v == v_served));
    assert_eq!(version(&served), v_served);
    let m = server.state.metrics.render();
    assert!(
        m.contains(r#"tpose_shadow_decisions_total{decision="rejected",model="default"} 1"#),
        "{m}"
    );
    assert!(!m.contains(r#"decision="promoted""#), "{m}");
    server.stop().await;
}

/// zara1's frames as a tracker that estimates no orientation but sends 0 for it (instead of
/// leaving it out) reports them: the real positions, every yaw 0.
fn with_yaw_zero(frames: Vec<api::TrackRequest>) -> Vec<api::TrackRequest> {
    frames
        .into_iter()
        .map(|mut f| {
            for o in &mut f.poses {
                o.yaw = Some(0.0);
            }
            f
        })
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_promoted_model_worse_than_the_one_it_replaced_is_rolled_back_by_itself() {
    let dir = tempfile::tempdir().unwrap();
    let (mut cfg, served, cand) = shadowed(dir.path(), "lcas-2d.onnx", "default.onnx");
    cfg.shadow.rollback_outcomes = 50_000;
    let (v_old, v_new) = (version(&served), version(&cand));
    let server = start(cfg).await;
    let mut c = server.client().await;
    // Zara1's people as they are: the default (which reads the yaw) is promoted over the 2-D
    // L-CAS model, as in the test above.
    let first = stream(&mut c, tpose_testkit::zara1_frames()).await;
    assert_eq!(versions(&first).last(), Some(&v_new), "promoted");
    // Then the site's tracker sends yaw 0 for everyone: the promoted model reads it and is
    // worse, the replaced one (positions only) is not, and the server puts it back under the
    // open stream.
    let second = stream(&mut c, with_yaw_zero(tpose_testkit::zara1_frames())).await;
    let seen = versions(&second);
    let back = seen
        .iter()
        .position(|v| *v == v_old)
        .unwrap_or_else(|| panic!("never rolled back: {seen:?}"));
    assert!(seen[..back].iter().all(|v| *v == v_new), "{seen:?}");
    assert!(seen[back..].iter().all(|v| *v == v_old), "{seen:?}");
    assert_eq!(
        version(&served),
        v_old,
        "the served file is the old one's again"
    );
    let m = server.state.metrics.render();
    assert!(
        m.contains(r#"tpose_shadow_decisions_total{decision="rolled_back",model="default"} 1"#),
        "{m}"
    );
    server.stop().await;
    let logged = logged_decisions(&dir.path().join("log"));
    let rollback = logged
        .iter()
        .find(|d| d["decision"] == "rolled_back")
        .unwrap_or_else(|| panic!("{logged:?}"));
    assert_eq!(rollback["served_version"], v_new.as_str());
    assert_eq!(rollback["shadow_version"], v_old.as_str());
    assert!(
        rollback["shadow_error_m"].as_f64().unwrap() < rollback["served_error_m"].as_f64().unwrap(),
        "{rollback}"
    );
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_shadow_with_no_share_of_the_cores_runs_nothing_and_says_so() {
    let dir = tempfile::tempdir().unwrap();
    let (mut cfg, served, _) = shadowed(dir.path(), "lcas-2d.onnx", "default.onnx");
    cfg.shadow.max_share = 0.0;
    let v_served = version(&served);
    let server = start(cfg).await;
    let mut c = server.client().await;
    let answers = stream(&mut c, tpose_testkit::zara1_frames()).await;
    assert!(
        versions(&answers).iter().all(|v| *v == v_served),
        "never promoted"
    );
    let m = server.state.metrics.render();
    let skipped: f64 = m
        .lines()
        .filter(|l| l.starts_with("tpose_shadow_skipped_total{") && l.contains(r#"reason="share""#))
        .filter_map(|l| l.rsplit(" ").next()?.parse::<f64>().ok())
        .sum();
    assert!(skipped > 100.0, "{m}");
    assert!(
        !m.contains("tpose_shadow_outcomes_total{"),
        "no pair scored: {m}"
    );
    server.stop().await;
}
