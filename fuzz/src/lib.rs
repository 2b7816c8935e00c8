//! What the fuzz targets share: one server state on the shipped default model, with limits
//! small enough that every input runs in about a millisecond, and the check that a frame's
//! answer is one a client may get (the session catches panics inside inference and answers
//! them in-band: here that is a finding).

#![forbid(unsafe_code)]

use std::sync::{Arc, OnceLock};

use tpose::server::config::ServerConfig;
use tpose::server::registry::Registry;
use tpose::server::state::AppState;
use tpose_api as api;

/// The state every input is served from (made once per process).
pub fn state() -> Arc<AppState> {
    static STATE: OnceLock<Arc<AppState>> = OnceLock::new();
    STATE
        .get_or_init(|| {
            let mut cfg = ServerConfig::default();
            cfg.metrics_listen = String::new();
            cfg.inference_threads = 1;
            cfg.split_steps = false;
            cfg.limits.max_frame_poses = 8;
            cfg.limits.max_history = 24;
            cfg.limits.max_horizon_steps = 12;
            cfg.limits.max_samples = 8;
            cfg.limits.max_rows_per_frame = 4096;
            // Quotas are per client and every input is the anonymous client: not a limit here.
            cfg.quotas.default.frames_per_s = 1e12;
            cfg.quotas.default.rows_per_s = 1e15;
            let registry = Registry::load(&cfg).unwrap_or_else(|e| panic!("registry: {e}"));
            AppState::new(cfg, registry).unwrap_or_else(|e| panic!("state: {e}"))
        })
        .clone()
}

/// Panics (a finding) where an answer is not one a client may get: a panic caught inside
/// the session, or results that do not match the frame's poses.
pub fn check_answer(req_poses: usize, resp: &api::TrackResponse) {
    if let Some(e) = &resp.frame_error {
        assert!(
            !e.message.contains("panic"),
            "a panic inside the session: {}",
            e.message
        );
        return;
    }
    assert_eq!(resp.results.len(), req_poses, "one result per pose");
    for r in &resp.results {
        if let Some(api::track_result::Result::Prediction(p)) = &r.result {
            for s in &p.steps {
                assert!(
                    [s.x, s.y, s.yaw, s.cov_xx, s.cov_xy, s.cov_yy]
                        .iter()
                        .all(|v| v.is_finite()),
                    "a non-finite prediction was answered"
                );
            }
        }
    }
}
