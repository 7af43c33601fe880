//! The server crate's one error type.

use ilc_proto::{ErrorCode, ErrorReply, ProtoError};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("{what} has {got} samples, expected {expected}")]
    WrongLength {
        what: &'static str,
        expected: usize,
        got: usize,
    },
    #[error("{what}[{index}] is {value}, not a finite number")]
    NonFinite {
        what: &'static str,
        index: usize,
        value: f64,
    },
    #[error("iteration numbers start at 1, got {0}")]
    BadIteration(u64),
    #[error("invalid law: {0}")]
    InvalidLaw(String),
    #[error("invalid reference: {0}")]
    InvalidReference(String),
    #[error("law state does not fit this law: {0}")]
    LawState(String),
    #[error("FFT failed: {0}")]
    Fft(String),
    #[error("{path}: {message}")]
    File { path: String, message: String },
    #[error("no axis {0:?}")]
    UnknownAxis(String),
    #[error("axis {0:?} already exists")]
    AxisExists(String),
    #[error("axis {axis:?}: report for iteration {got}, but the current input is for iteration {current}")]
    FutureIteration {
        axis: String,
        got: u64,
        current: u64,
    },
    #[error("axis {axis:?} has stopped learning ({reason}); reset it to start again")]
    AxisStopped { axis: String, reason: String },
    #[error("invalid axis configuration: {0}")]
    InvalidAxis(String),
    #[error("{0}")]
    Unexpected(String),
    #[error(transparent)]
    Proto(#[from] ProtoError),
    #[error("state store: {0}")]
    Storage(String),
    #[error(transparent)]
    Link(#[from] ilc_link::Error),
    #[error("the server is shutting down")]
    ShuttingDown,
}

impl Error {
    /// The code an [`ErrorReply`] for this error carries.
    pub fn code(&self) -> ErrorCode {
        match self {
            Error::WrongLength { .. } => ErrorCode::WrongLength,
            Error::NonFinite { .. } => ErrorCode::NonFinite,
            Error::BadIteration(_) => ErrorCode::Malformed,
            Error::InvalidLaw(_)
            | Error::InvalidReference(_)
            | Error::File { .. }
            | Error::InvalidAxis(_) => ErrorCode::InvalidConfig,
            Error::UnknownAxis(_) => ErrorCode::UnknownAxis,
            Error::AxisExists(_) => ErrorCode::AxisExists,
            Error::FutureIteration { .. } => ErrorCode::FutureIteration,
            Error::AxisStopped { .. } => ErrorCode::AxisStopped,
            Error::Unexpected(_) => ErrorCode::UnexpectedMessage,
            Error::Proto(e) => e.code(),
            Error::Storage(_) | Error::LawState(_) => ErrorCode::Storage,
            Error::Fft(_) | Error::Link(_) | Error::ShuttingDown => ErrorCode::Internal,
        }
    }

    pub(crate) fn storage(err: impl std::fmt::Display) -> Self {
        Error::Storage(err.to_string())
    }
}

impl From<&Error> for ErrorReply {
    fn from(err: &Error) -> Self {
        ErrorReply {
            code: err.code(),
            message: err.to_string(),
        }
    }
}
