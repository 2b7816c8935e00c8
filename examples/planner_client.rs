//! A planner's client, to copy: connect, stream frames, read predictions, and on a broken stream
//! reconnect and re-warm every track with its recent history, so predictions continue at once.
//!
//! Run a server (`cargo run --release --bin tpose-server`), then
//! `cargo run --release --example planner_client -- http://127.0.0.1:50051`.

use std::collections::{HashMap, VecDeque};
use std::time::Duration;

use tokio::sync::mpsc;
use tokio_stream::StreamExt;
use tokio_stream::wrappers::ReceiverStream;
use tonic::Request;
use tpose_api::{self as api, predictor_client::PredictorClient, track_result::Result as R};

/// Seconds of recent poses kept per track and sent as re-warm history after a reconnect: the
/// server's ring (40 grid steps of 0.4 s).
const HISTORY_S: f64 = 16.0;

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let addr = std::env::args()
        .nth(1)
        .unwrap_or_else(|| "http://127.0.0.1:50051".into());
    let mut recent: HashMap<String, VecDeque<api::TimedPose>> = HashMap::new();
    let mut t = 0.0f64;
    'reconnect: loop {
        let mut client = match PredictorClient::connect(addr.clone()).await {
            Ok(c) => c,
            Err(e) => {
                eprintln!("connect: {e}; retrying");
                tokio::time::sleep(Duration::from_millis(500)).await;
                continue;
            }
        };
        let (tx, rx) = mpsc::channel(4);
        let mut req = Request::new(ReceiverStream::new(rx));
        // Lets a proxy keep this robot's stream on one replica.
        req.metadata_mut()
            .insert("x-session-key", "robot-7".parse()?);
        let mut responses = client.track(req).await?.into_inner();
        let mut first = true;
        while t < 8.0 {
            t += 0.1; // a 10 Hz tracker; the model steps at 0.4 s
            let people = [("alice", 1.2 * t, 0.0), ("bob", 5.0, 0.8 * t)];
            let mut poses = Vec::new();
            for (id, x, y) in people {
                let hist = recent.entry(id.to_string()).or_default();
                // After a reconnect, the first frame re-warms each track with its history.
                let history = if first {
                    hist.iter().cloned().collect()
                } else {
                    Vec::new()
                };
                poses.push(api::Observation {
                    track_id: id.into(),
                    x,
                    y,
                    yaw: None,
                    history,
                });
                hist.push_back(api::TimedPose { t, x, y, yaw: None });
                while hist.front().is_some_and(|p| p.t < t - HISTORY_S) {
                    hist.pop_front();
                }
            }
            let options = first.then(|| api::PredictionOptions {
                horizon_steps: Some(12),
                samples: Some(20),
                ..Default::default()
            });
            first = false;
            if tx
                .send(api::TrackRequest {
                    options,
                    stamp: t,
                    poses,
                    ended_track_ids: vec![],
                    frame_id: format!("{t:.1}"),
                })
                .await
                .is_err()
            {
                continue 'reconnect;
            }
            match responses.next().await {
                Some(Ok(resp)) => {
                    for r in resp.results {
                        match r.result {
                            Some(R::Prediction(p)) => {
                                let last = p.steps.last().cloned().unwrap_or_default();
                                println!(
                                    "{} t={:.1}: in {:.1} s at ({:.2}, {:.2}) ± {:.2} m",
                                    r.track_id,
                                    t,
                                    last.t - t,
                                    last.x,
                                    last.y,
                                    last.cov_xx.max(last.cov_yy).sqrt()
                                );
                            }
                            Some(R::Error(e)) => {
                                println!("{}: {} ({})", r.track_id, e.message, e.code)
                            }
                            None => {}
                        }
                    }
                }
                // INTERNAL through a proxy, UNAVAILABLE at a server's shutdown: reconnect, re-warm.
                Some(Err(status)) => {
                    eprintln!("stream broke ({}): reconnecting", status.code());
                    // Drop the pose just sent; it is in `recent` and goes out as history.
                    continue 'reconnect;
                }
                None => continue 'reconnect,
            }
        }
        return Ok(());
    }
}
