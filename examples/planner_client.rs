//! A planner's client, to copy: stream frames and read predictions through the client library
//! (`tpose-client`), which reconnects a broken stream and re-warms every track with its recent
//! accepted poses, so predictions continue at once.
//!
//! Run a server (`cargo run --release --bin tpose-server`), then
//! `cargo run --release --example planner_client -- http://127.0.0.1:50051`
//! (and `TPOSE_TOKEN=…` for a server with `[auth]`).

use std::time::Duration;

use tpose_client::api::{self, track_result::Result as R};
use tpose_client::{ClientConfig, Tracker};

/// Accepted poses kept per track for a re-warm: 16 s of a 10 Hz tracker (the server's ring is
/// 40 grid steps of 0.4 s).
const RING: usize = 160;

#[tokio::main]
async fn main() -> Result<(), Box<dyn std::error::Error>> {
    let config = ClientConfig {
        token: std::env::var("TPOSE_TOKEN").ok(),
        // Lets a proxy keep this robot's stream on one replica.
        session_key: Some("robot-7".into()),
        ..ClientConfig::new(
            std::env::args()
                .nth(1)
                .unwrap_or_else(|| "http://127.0.0.1:50051".into()),
        )
    };
    let options = api::PredictionOptions {
        horizon_steps: Some(12),
        samples: Some(20),
        ..Default::default()
    };
    let mut tracker = Tracker::new(config, options, RING);
    for k in 1..=80 {
        let t = 0.1 * f64::from(k); // a 10 Hz tracker; the model steps at 0.4 s
        let people = [("alice", 1.2 * t, 0.0), ("bob", 5.0, 0.8 * t)];
        let frame = api::TrackRequest {
            stamp: t,
            frame_id: format!("{t:.1}"),
            poses: people
                .iter()
                .map(|&(id, x, y)| api::Observation {
                    track_id: id.into(),
                    x,
                    y,
                    ..Default::default()
                })
                .collect(),
            ..Default::default()
        };
        let answer = match tracker.send(frame).await {
            Ok(a) => a.response,
            // UNAVAILABLE at a server's shutdown, INTERNAL through a proxy, no server yet: the
            // next frame opens a new stream and re-warms alice and bob.
            Err(e) if e.is_retryable() => {
                eprintln!("{e}: reconnecting");
                tokio::time::sleep(Duration::from_millis(500)).await;
                continue;
            }
            Err(e) => return Err(e.into()),
        };
        for r in answer.results {
            match r.result {
                Some(R::Prediction(p)) => {
                    let last = p.steps.last().cloned().unwrap_or_default();
                    println!(
                        "{} t={t:.1}: in {:.1} s at ({:.2}, {:.2}) ± {:.2} m",
                        r.track_id,
                        last.t - t,
                        last.x,
                        last.y,
                        last.cov_xx.max(last.cov_yy).sqrt()
                    );
                }
                Some(R::Error(e)) => println!("{}: {} ({})", r.track_id, e.message, e.code),
                None => {}
            }
        }
    }
    Ok(())
}
