//! The core's one error type: every fallible path of the core returns `Error`. The server wraps
//! it in its own (`tpose::server::error::Error`), which becomes a gRPC status in one place.

use std::path::PathBuf;

/// Everything that can go wrong in tpose, with enough context to act on.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A data file could not be read at all.
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// A row of a data file is malformed; `line` is 1-based.
    #[error("{path}:{line}: {msg}")]
    Parse {
        path: PathBuf,
        line: usize,
        msg: String,
    },
    /// The data format was not given and cannot be told from the path.
    #[error("{0}")]
    Format(String),
    /// An argument or option is out of its range.
    #[error("invalid argument: {0}")]
    InvalidArgument(String),
    /// A model file is missing, malformed or lacks what the server needs.
    #[error("model {path}: {msg}")]
    Model { path: String, msg: String },
    /// Inference failed inside the runtime.
    #[error("inference: {0}")]
    Inference(String),
    /// Work stopped before it was done, because whoever asked for it has gone.
    #[error("cancelled: {0}")]
    Cancelled(String),
}

impl Error {
    pub(crate) fn parse(path: &std::path::Path, line: usize, msg: impl Into<String>) -> Self {
        Error::Parse {
            path: path.to_path_buf(),
            line,
            msg: msg.into(),
        }
    }
}

/// Shorthand used across the crate.
pub type Result<T, E = Error> = std::result::Result<T, E>;
