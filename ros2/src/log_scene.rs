//! A deployment log as a Foxglove scene: each logged stream's frames sent again, in their order,
//! through a tpose server on a stream of their own (the answers recomputed: the same model
//! version gives the same answers, its draws being seeded by the track and time only), and every
//! answer written as a `foxglove.SceneUpdate` on [`SCENE_TOPIC`] of a new MCAP file, at the time
//! the server took the frame in. Foxglove or Lichtblick opens it with no layout work.

use std::collections::BTreeMap;
use std::path::Path;

use tpose_api as api;

use crate::bag::PredictionsBag;
use crate::config::BridgeConfig;
use crate::msg::Time;
use crate::scene::{SCENE_TOPIC, people, scene};
use crate::{Error, Result};

/// What a conversion did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct LogSceneReport {
    pub sessions: usize,
    pub frames: usize,
    pub predictions: usize,
    /// Tracks answered with an error (warming up included), and frames the server refused.
    pub track_errors: usize,
    pub frame_errors: usize,
}

/// Converts the log at `log` (a folder or file) into `out`, the scene in `frame_id`.
pub async fn log_scene(
    cfg: &BridgeConfig,
    log: &Path,
    out: &Path,
    frame_id: &str,
) -> Result<LogSceneReport> {
    let (frames, _skipped) =
        tpose_deploylog::read::read_frames(log).map_err(|e| Error::Bag(e.to_string()))?;
    // The streams in the order they began, each its frames in order.
    let mut order: Vec<String> = Vec::new();
    let mut by_session: BTreeMap<String, Vec<api::LoggedFrame>> = BTreeMap::new();
    for f in frames {
        if !by_session.contains_key(&f.session) {
            order.push(f.session.clone());
        }
        by_session.entry(f.session.clone()).or_default().push(f);
    }
    let client = tpose_client::Client::connect(&cfg.client()?).await?;
    let mut bag = PredictionsBag::create(out)?;
    let mut report = LogSceneReport::default();
    for id in &order {
        report.sessions += 1;
        let mut stream = client.track();
        for f in by_session.remove(id).unwrap_or_default() {
            let Some(req) = f.frame else { continue };
            let answer = stream.call(req.clone()).await?;
            report.frames += 1;
            report.frame_errors += usize::from(answer.frame_error.is_some());
            for r in &answer.results {
                match r.result {
                    Some(api::track_result::Result::Prediction(_)) => report.predictions += 1,
                    _ => report.track_errors += 1,
                }
            }
            let stamp = Time::from_secs(req.stamp).unwrap_or_default();
            let update = scene(stamp, frame_id, &people(&req, &answer));
            let log_time = (f.received_unix_s.max(0.0) * 1e9) as u64;
            bag.write_protobuf(SCENE_TOPIC, log_time, &update)?;
        }
    }
    bag.finish()?;
    Ok(report)
}
