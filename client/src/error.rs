//! The client's one error type.

/// What can go wrong on the client's side of a call.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// The configuration cannot make a connection (an address, a CA file, a token).
    #[error("client configuration: {0}")]
    Config(String),
    /// The server could not be reached (the next call tries again).
    #[error("connect to {server}: {message}")]
    Connect { server: String, message: String },
    /// The server answered the call with a status (a refused stream, an unauthenticated
    /// caller, a broken stream's status).
    #[error("{:?}: {}", .0.code(), .0.message())]
    Status(#[from] tonic::Status),
    /// The stream ended (the server closed it, or it broke without a status).
    #[error("the stream ended")]
    Closed,
}

impl Error {
    /// Whether a new stream may succeed where this one failed: the server was unreachable, the
    /// stream broke, or the server said it is unavailable, shutting down or overloaded.
    pub fn is_retryable(&self) -> bool {
        use tonic::Code;
        match self {
            Error::Config(_) => false,
            Error::Connect { .. } | Error::Closed => true,
            Error::Status(s) => matches!(
                s.code(),
                Code::Unavailable
                    | Code::Internal
                    | Code::Unknown
                    | Code::Aborted
                    | Code::ResourceExhausted
                    | Code::Cancelled
                    | Code::DeadlineExceeded
            ),
        }
    }
}

pub type Result<T> = std::result::Result<T, Error>;
