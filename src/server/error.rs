//! The server's one error type: what fails at start (configuration, binding, models, TLS, the
//! log) and what a request is refused with. Mapped to a `tonic::Status` in one place
//! ([`From<Error> for Status`]), so that every rpc answers the same fault with the same code.

use std::path::PathBuf;

use tonic::{Code, Status};

#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration (a key and what is wrong with it).
    #[error(transparent)]
    Config(#[from] tpose_config::Error),
    /// An address could not be bound.
    #[error("cannot listen on {addr} ({what}): {source}")]
    Bind {
        what: &'static str,
        addr: String,
        #[source]
        source: std::io::Error,
    },
    /// A model file, or the model's work (tpose-core's errors).
    #[error(transparent)]
    Core(#[from] tpose_core::Error),
    /// A file the configuration names (TLS certificates, a tokens file) or what it holds.
    #[error("{0}")]
    ConfigFile(String),
    /// The deployment log could not start.
    #[error("log.dir {dir}: {message}")]
    Log { dir: PathBuf, message: String },
    /// The gRPC transport failed (the listener, a connection's setup).
    #[error("transport: {0}")]
    Transport(#[from] tonic::transport::Error),
    /// What a client sent is wrong.
    #[error("{0}")]
    InvalidArgument(String),
    /// A limit or a quota (the message names it and its value).
    #[error("{0}")]
    Exhausted(String),
    /// The caller may not do this.
    #[error("{0}")]
    PermissionDenied(String),
    /// The server is shutting down.
    #[error("{0}")]
    Unavailable(String),
    /// A wait the configuration bounds ran out.
    #[error("{0}")]
    DeadlineExceeded(String),
    /// A fault of the server's own.
    #[error("{0}")]
    Internal(String),
}

pub type Result<T, E = Error> = std::result::Result<T, E>;

impl Error {
    /// The gRPC code this error answers with.
    pub fn code(&self) -> Code {
        match self {
            Error::InvalidArgument(_) => Code::InvalidArgument,
            Error::Exhausted(_) => Code::ResourceExhausted,
            Error::PermissionDenied(_) => Code::PermissionDenied,
            Error::Unavailable(_) => Code::Unavailable,
            Error::DeadlineExceeded(_) => Code::DeadlineExceeded,
            Error::Core(tpose_core::Error::Cancelled(_)) => Code::Cancelled,
            Error::Core(tpose_core::Error::InvalidArgument(_)) => Code::InvalidArgument,
            Error::Config(_)
            | Error::Bind { .. }
            | Error::Core(_)
            | Error::ConfigFile(_)
            | Error::Log { .. }
            | Error::Transport(_)
            | Error::Internal(_) => Code::Internal,
        }
    }

    /// The code's name as the request metrics label it (`ResourceExhausted`).
    pub fn code_name(&self) -> &'static str {
        code_name(self.code())
    }
}

/// A gRPC code's name as the request metrics label it.
pub fn code_name(code: Code) -> &'static str {
    match code {
        Code::Ok => "Ok",
        Code::Cancelled => "Cancelled",
        Code::InvalidArgument => "InvalidArgument",
        Code::DeadlineExceeded => "DeadlineExceeded",
        Code::ResourceExhausted => "ResourceExhausted",
        Code::PermissionDenied => "PermissionDenied",
        Code::Unauthenticated => "Unauthenticated",
        Code::Unavailable => "Unavailable",
        Code::Internal => "Internal",
        _ => "Unknown",
    }
}

impl From<Error> for Status {
    fn from(e: Error) -> Status {
        Status::new(e.code(), e.to_string())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_refusal_has_its_code_and_keeps_its_message() {
        let s: Status = Error::Exhausted("limit max_sessions = 1 reached".into()).into();
        assert_eq!(s.code(), Code::ResourceExhausted);
        assert_eq!(s.message(), "limit max_sessions = 1 reached");
        let s: Status = Error::Core(tpose_core::Error::Cancelled("gone".into())).into();
        assert_eq!(s.code(), Code::Cancelled);
        assert_eq!(
            Error::PermissionDenied(String::new()).code_name(),
            "PermissionDenied"
        );
    }
}
