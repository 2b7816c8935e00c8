//! `tpose-train adapt`, the site loop's job, on real logs of a real server: a log whose tracker
//! swapped the people's ids every frame (wrong data) never gets its candidate promoted, and the
//! served file stays as it was; a log of zara1's real tracks gets a candidate and a verdict with
//! both gates' numbers, and the next turn without new tracks trains nothing.
// Tests may unwrap: a panic is how a test fails (clippy.toml covers #[test] bodies only).
#![allow(clippy::unwrap_used, clippy::expect_used)]

mod common;

use common::{record_log, run, s, zara1_frames};
use rand::SeedableRng;
use rand::seq::SliceRandom;

/// A served model that rehearses little: ETH/UCY's (its training files are small).
fn served_model() -> std::path::PathBuf {
    tpose_testkit::repo_root().join("models/default-eth-ucy.onnx")
}

fn adapt(log: &std::path::Path, served: &std::path::Path, out: &std::path::Path) -> Vec<String> {
    let o = run(&[
        "adapt",
        "--log",
        &s(log),
        "--served",
        &s(served),
        "--out",
        &s(out),
        "--promote",
        "--min-new-tracks",
        "20",
        "--epochs",
        "3",
        "--epochs2",
        "0",
        "--stride",
        "4",
        "--val-windows",
        "400",
    ]);
    assert!(
        o.status.success(),
        "adapt: {}",
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout)
        .lines()
        .map(String::from)
        .collect()
}

fn verdicts(out: &std::path::Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(out.join("verdicts.jsonl"))
        .unwrap_or_default()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[tokio::test(flavor = "multi_thread", worker_threads = 2)]
async fn a_log_of_swapped_ids_is_never_promoted_and_a_real_one_is_gated_on_both_parts() {
    let dir = tempfile::tempdir().unwrap();
    let frames = zara1_frames();

    // A tracker that swaps identities: each frame's ids dealt to its poses at random.
    let mut rng = rand::rngs::StdRng::seed_from_u64(5);
    let swapped: Vec<_> = frames
        .iter()
        .map(|f| {
            let mut f = f.clone();
            let mut ids: Vec<String> = f.poses.iter().map(|p| p.track_id.clone()).collect();
            ids.shuffle(&mut rng);
            for (p, id) in f.poses.iter_mut().zip(ids) {
                p.track_id = id;
            }
            f
        })
        .collect();
    let served = dir.path().join("serving.onnx");
    std::fs::copy(served_model(), &served).unwrap();
    let before = std::fs::read(&served).unwrap();
    let bad_log = dir.path().join("swapped-log");
    record_log(&swapped, &served, &bad_log).await;
    let bad_out = dir.path().join("swapped-out");
    let lines = adapt(&bad_log, &served, &bad_out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    let v = &verdicts(&bad_out)[0];
    eprintln!("swapped ids: {v}");
    assert_eq!(v["passed"], false, "{v}");
    assert_eq!(v["promoted"], false, "{v}");
    assert_eq!(
        std::fs::read(&served).unwrap(),
        before,
        "the served file changed"
    );
    assert!(!bad_out.join("passed.onnx").exists());

    // The real tracks: a candidate, gated on the log's recent part and the old sites.
    let log = dir.path().join("log");
    record_log(&frames, &served, &log).await;
    let out = dir.path().join("out");
    let lines = adapt(&log, &served, &out);
    assert_eq!(lines.len(), 1, "{lines:?}");
    let v = &verdicts(&out)[0];
    eprintln!("real tracks: {v}");
    for key in ["current", "candidate"] {
        assert!(
            v["site"][key]["ade"].as_f64().is_some_and(f64::is_finite),
            "{v}"
        );
    }
    assert!(v["site"]["windows"].as_u64().is_some_and(|w| w > 50), "{v}");
    let (old_s, old_c) = (
        v["old_sites"]["served_ade"].as_f64().unwrap(),
        v["old_sites"]["candidate_ade"].as_f64().unwrap(),
    );
    assert_eq!(
        v["old_sites"]["no_worse"].as_bool(),
        Some(old_c <= old_s * 1.03),
        "{v}"
    );
    assert!(v["rehearsed_tracks"].as_u64().is_some_and(|n| n > 0), "{v}");
    let promoted = v["promoted"].as_bool().unwrap();
    assert_eq!(
        promoted,
        v["site"]["replace"].as_bool().unwrap() && v["old_sites"]["no_worse"].as_bool().unwrap()
    );
    assert_eq!(std::fs::read(&served).unwrap() != before, promoted, "{v}");
    if promoted {
        // What the next turn rehearses: the first model's data, not the log.
        let info = run(&["info", &s(&served)]);
        let meta: serde_json::Value = serde_json::from_slice(&info.stdout).unwrap();
        assert!(
            meta["training"]["rehearsal"]
                .as_str()
                .is_some_and(|d| d.starts_with("eth-ucy/")),
            "{meta}"
        );
    }

    // Nothing new in the log: the next turn trains nothing and writes no verdict.
    let lines = adapt(&log, &served, &out);
    assert!(lines.is_empty(), "{lines:?}");
    assert_eq!(verdicts(&out).len(), 1);
}
