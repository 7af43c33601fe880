//! The server crate's one error type.

use ilc_proto::{ErrorCode, ErrorReply, ProtoError};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// A law, reference or sample check of the pure core.
    #[error(transparent)]
    Core(#[from] ilc_core::Error),
    /// Stored state that the current law or reference cannot take.
    #[error("stored state of axis {axis:?} does not fit")]
    StoredState {
        axis: String,
        #[source]
        source: ilc_core::Error,
    },
    #[error("cannot resume stored axis {axis:?}")]
    Resume {
        axis: String,
        #[source]
        source: Box<Error>,
    },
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
        use ilc_core::Error as Core;
        match self {
            Error::Core(e) => match e {
                Core::WrongLength { .. } => ErrorCode::WrongLength,
                Core::NonFinite { .. } => ErrorCode::NonFinite,
                Core::BadIteration(_) => ErrorCode::Malformed,
                Core::InvalidLaw(_)
                | Core::InvalidReference(_)
                | Core::Csv { .. }
                | Core::CsvContent { .. }
                | Core::InFile { .. }
                | Core::Plant(_)
                | Core::NotStable
                | Core::EmptyTrial => ErrorCode::InvalidConfig,
                Core::LawState(_) | Core::StateEncoding(_) => ErrorCode::Storage,
                // The axis answers resends itself; a law refusing a trial as learned means the
                // two disagree, which is the server's fault, not the store's.
                Core::AlreadyLearned { .. }
                | Core::Fft(_)
                | Core::Trial { .. }
                | Core::LengthMismatch { .. }
                | Core::InputLength { .. }
                | Core::NoTrials => ErrorCode::Internal,
            },
            Error::StoredState { .. } | Error::Resume { .. } => ErrorCode::Storage,
            Error::File { .. } | Error::InvalidAxis(_) => ErrorCode::InvalidConfig,
            Error::UnknownAxis(_) => ErrorCode::UnknownAxis,
            Error::AxisExists(_) => ErrorCode::AxisExists,
            Error::FutureIteration { .. } => ErrorCode::FutureIteration,
            Error::AxisStopped { .. } => ErrorCode::AxisStopped,
            Error::Unexpected(_) => ErrorCode::UnexpectedMessage,
            Error::Proto(e) => e.code(),
            Error::Storage(_) => ErrorCode::Storage,
            Error::Link(_) | Error::ShuttingDown => ErrorCode::Internal,
        }
    }

    pub(crate) fn storage(err: impl std::fmt::Display) -> Self {
        Error::Storage(err.to_string())
    }
}

impl From<&Error> for ErrorReply {
    /// The message is the whole chain of causes, since the peer sees no source chain.
    fn from(err: &Error) -> Self {
        ErrorReply {
            code: err.code(),
            message: chain(err),
        }
    }
}

/// `err: cause: cause …`, each cause once (a transparent wrapper's message is its source's).
pub fn chain(err: &dyn std::error::Error) -> String {
    let mut message = err.to_string();
    let mut source = err.source();
    while let Some(cause) = source {
        let text = cause.to_string();
        if !message.ends_with(&text) {
            message.push_str(": ");
            message.push_str(&text);
        }
        source = cause.source();
    }
    message
}
