//! The configuration's errors: each names the key and, where it helps, where the key came from.

use std::fmt;
use std::path::PathBuf;

pub type Result<T> = std::result::Result<T, Error>;

/// Where a key was set.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Origin {
    /// The TOML file.
    File(PathBuf),
    /// An environment variable (its name).
    Env(String),
    /// A `--set KEY=VALUE` flag (or a flag standing for one).
    Flag,
}

impl fmt::Display for Origin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Origin::File(p) => write!(f, "in {}", p.display()),
            Origin::Env(v) => write!(f, "in the environment variable {v}"),
            Origin::Flag => write!(f, "on the command line"),
        }
    }
}

#[derive(Debug, thiserror::Error)]
pub enum Error {
    #[error("configuration file {0} does not exist")]
    MissingFile(PathBuf),
    /// A key no field takes (a misspelt key would otherwise be silently ignored).
    #[error("unknown configuration key `{key}` {origin}{}", nearest.as_ref().map(|n| format!(" (did you mean `{n}`?)")).unwrap_or_default())]
    UnknownKey {
        key: String,
        origin: Origin,
        nearest: Option<String>,
    },
    /// A value out of the range in which the program works, or of the wrong type.
    #[error("configuration: {key}: {message}")]
    Invalid { key: String, message: String },
    /// The file does not parse, or a value is of the wrong type (the message names the key).
    #[error("configuration: {0}")]
    Parse(String),
}

impl Error {
    /// A value error for `key`.
    pub fn invalid(key: impl Into<String>, message: impl Into<String>) -> Error {
        Error::Invalid {
            key: key.into(),
            message: message.into(),
        }
    }

    /// The key the error is about, where it names one.
    pub fn key(&self) -> Option<&str> {
        match self {
            Error::UnknownKey { key, .. } | Error::Invalid { key, .. } => Some(key),
            _ => None,
        }
    }
}
