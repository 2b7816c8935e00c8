//! `tpose-ros2`: a ROS 2 bridge to a tpose server, so that a robot's tracker and planner use tpose
//! unchanged. It is a gRPC client like any other; the ROS 2 side is DDS through `ros2-client`,
//! with ROS 2's own type names and topic mangling.
//!
//! Data flow, one way: tracker message ([`msg::input`]) → [`session`] (a `Track` frame; ended
//! tracks) → `tpose_client::Tracker` (the server; reconnects, re-warm rings) → [`answer`] (PredictedObjects,
//! PredictedPoses, MarkerArray: [`msg::output`]) → publishers ([`bridge`], feature `dds`) or a
//! bag ([`bag`], [`replay`]).
//!
//! - [`config`]: typed configuration, layered as the server's (feature `client`, with
//!   [`replay`]: the gRPC side; without it, messages and bags only, what the
//!   trainer reads robot bags with); [`options`]: the prediction options of every frame.
//! - [`names`]: ROS 2 topic names and their DDS mangling.
//! - [`grid`]: the server's steps (on its Δt grid) moved onto the message's `stamp + i · dt`.
//! - [`cloud`]: the people's predicted 2σ regions as a PointCloud2 (Nav2's obstacle layer).
//! - [`scene`]: the people as a `foxglove.SceneUpdate` beside the ROS 2 topics of a bag.
//! - [`log_scene`]: a deployment log's frames answered again, as a Foxglove scene file.

#![forbid(unsafe_code)]

pub mod answer;
pub mod bag;
#[cfg(feature = "dds")]
pub mod bridge;
pub mod cloud;
#[cfg(feature = "client")]
pub mod config;
pub mod grid;
#[cfg(feature = "client")]
pub mod log_scene;
pub mod markers;
pub mod msg;
pub mod names;
pub mod options;
#[cfg(feature = "client")]
pub mod replay;
pub mod scene;
pub mod session;

/// What can go wrong, by where.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The bridge's own configuration (a key and what is wrong with it).
    #[cfg(feature = "client")]
    #[error(transparent)]
    Settings(#[from] tpose_config::Error),
    /// The stream to the server (`tpose-client`'s error).
    #[cfg(feature = "client")]
    #[error("server: {0}")]
    Client(#[from] tpose_client::Error),
    #[error("configuration: {0}")]
    Config(String),
    #[error("DDS: {0}")]
    Dds(String),
    #[error("server: {0}")]
    Server(String),
    #[error("bag: {0}")]
    Bag(String),
}

pub type Result<T> = std::result::Result<T, Error>;
