//! The deployment log: every frame a tpose server takes in, recorded as MCAP files (the
//! robotics log format Foxglove Studio opens and ROS 2 records its bags in) whose channel
//! `/tpose/frames` carries `tpose.v1.LoggedFrame` with the proto's own descriptors as its
//! protobuf schema, and `/tpose/decisions` the server's audit records (shadow promotions and
//! rollbacks) as JSON.
//!
//! - [`config`]: what to keep and for how long (`[log]` of the server's configuration).
//! - [`writer`]: the bounded queue and the thread that writes, flushes, rotates and prunes; a
//!   full queue drops the record (counted), never blocks inference.
//! - [`files`]: file names, the folder's listing, the disk bound and the retention.
//! - [`read`]: the frames back from a file or folder, a file cut short by a kill read up to its
//!   last complete chunk; and as tracks for training, through the loaders' own rules.
#![forbid(unsafe_code)]

pub mod config;
pub mod files;
pub mod read;
pub mod writer;

pub use config::LogConfig;
pub use writer::{DeployLog, LogCounters};

/// The topic of the frames.
pub const TOPIC: &str = "/tpose/frames";

/// The schema name of the frames (the protobuf message's full name).
pub const SCHEMA: &str = "tpose.v1.LoggedFrame";

/// The topic of the audit records (the server's shadow decisions), JSON.
pub const DECISIONS_TOPIC: &str = "/tpose/decisions";

/// Their schema's name.
pub const DECISIONS_SCHEMA: &str = "tpose.v1.ShadowDecision";

/// Errors of the log.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("{path}: {source}")]
    Io {
        path: std::path::PathBuf,
        source: std::io::Error,
    },
    #[error("{path}: mcap: {source}")]
    Mcap {
        path: std::path::PathBuf,
        source: mcap::McapError,
    },
    #[error("{0}")]
    Invalid(String),
}

pub type Result<T> = std::result::Result<T, Error>;
