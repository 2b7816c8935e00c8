//! The offline bridge: every tracker message of a bag through a server, in log-time order, on
//! one `Track` stream, and a new bag with the input topic and the predictions beside it.

use std::path::Path;

use crate::Result;
use crate::answer::{OutputOptions, outputs};
use crate::bag::{OutputTopics, PredictionsBag, read_frames};
use crate::config::BridgeConfig;
use crate::session::{Session, prediction_options};

/// What a replay did.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize)]
pub struct ReplayReport {
    pub frames: usize,
    pub predictions: usize,
    /// Tracks answered with an error (warming up included), and frames the server refused.
    pub track_errors: usize,
    pub frame_errors: usize,
}

pub async fn replay(
    cfg: &BridgeConfig,
    input: &Path,
    topic: &str,
    output: &Path,
) -> Result<ReplayReport> {
    let frames = read_frames(input, topic, cfg.skip_occluded)?;
    let topics = OutputTopics {
        objects: cfg.objects_topic.clone(),
        poses: cfg.poses_topic.clone(),
        markers: cfg.markers_topic.clone(),
        cloud: cfg.cloud_topic.clone(),
    };
    let options = prediction_options(&cfg.options, cfg.samples_as_paths);
    let mut session = Session::new();
    let mut tracker = tpose_client::Tracker::new(cfg.client()?, options.clone(), cfg.rewarm_poses);
    tracker.connect().await?;
    let mut bag = PredictionsBag::create(output)?;
    let mut report = ReplayReport::default();
    for f in &frames {
        bag.write_raw(topic, &f.type_name, f.log_time, &f.data)?;
        let answer = tracker
            .send(session.request(&f.frame, &options))
            .await?
            .response;
        report.frames += 1;
        report.frame_errors += usize::from(answer.frame_error.is_some());
        for r in &answer.results {
            match r.result {
                Some(tpose_api::track_result::Result::Prediction(_)) => report.predictions += 1,
                _ => report.track_errors += 1,
            }
        }
        bag.write_outputs(
            &topics,
            f.log_time,
            &outputs(
                &f.frame,
                &answer,
                // A bag gets the Foxglove scene beside the ROS 2 topics.
                OutputOptions {
                    scene: true,
                    ..cfg.outputs()
                },
                &session,
            ),
        )?;
    }
    bag.finish()?;
    Ok(report)
}
