//! `tpose-client`: the Rust client of a tpose server, the one the example planner, the ROS 2
//! bridge and the load generator use.
//!
//! - [`connect`]: [`ClientConfig`] (address, TLS, token, session key) and [`Client`] (Predict,
//!   GetModelInfo, new Track streams);
//! - [`stream`]: [`TrackStream`], one `Track` stream with one frame in flight;
//! - [`rewarm`]: [`Rewarm`], each track's ring of poses the server took in;
//! - [`tracker`]: [`Tracker`], a Track session across reconnects that re-warms its tracks.
//!
//! ```no_run
//! use tpose_client::{ClientConfig, Tracker, api};
//!
//! # async fn robot() -> tpose_client::Result<()> {
//! let config = ClientConfig {
//!     token: Some("robot-7-secret".into()),
//!     session_key: Some("robot-7".into()),
//!     ..ClientConfig::new("http://127.0.0.1:50051")
//! };
//! let options = api::PredictionOptions {
//!     horizon_steps: Some(12),
//!     samples: Some(20),
//!     ..Default::default()
//! };
//! let mut tracker = Tracker::new(config, options, 40);
//! for k in 0..100 {
//!     let t = 0.1 * f64::from(k);
//!     let frame = api::TrackRequest {
//!         stamp: t,
//!         poses: vec![api::Observation {
//!             track_id: "alice".into(),
//!             x: 1.2 * t,
//!             y: 0.0,
//!             ..Default::default()
//!         }],
//!         ..Default::default()
//!     };
//!     match tracker.send(frame).await {
//!         Ok(answer) => println!("{:?}", answer.response.results),
//!         // The next frame opens a new stream and re-warms alice from her recent poses.
//!         Err(e) if e.is_retryable() => eprintln!("{e}; reconnecting"),
//!         Err(e) => return Err(e),
//!     }
//! }
//! # Ok(())
//! # }
//! ```

#![forbid(unsafe_code)]

pub mod connect;
pub mod error;
pub mod rewarm;
pub mod stream;
pub mod tracker;

pub use connect::{Client, ClientConfig};
pub use error::{Error, Result};
pub use rewarm::Rewarm;
pub use stream::TrackStream;
/// The `tpose.v1` messages.
pub use tpose_api as api;
pub use tracker::{Answer, Tracker};

/// The README's examples, compiled as doc tests.
#[cfg(doctest)]
#[doc = include_str!("../README.md")]
struct ReadmeDoctests;
