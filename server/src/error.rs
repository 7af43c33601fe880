//! The server crate's one error type.

use std::path::PathBuf;
use std::sync::Arc;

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
    /// The store file is there but is not a usable store. It is left as it is: a new store
    /// is made only where no file exists.
    #[error(
        "{} {problem}: not a state store; restore it from a backup, or move it away to start \
         with a new store",
        path.display()
    )]
    DamagedStore { path: PathBuf, problem: String },
    /// The store file could not be inspected or created.
    #[error("state store {}: {what}: {source}", path.display())]
    StoreFile {
        path: PathBuf,
        what: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// redb failed an operation on the store.
    #[error("state store {}: {what}: {source}", path.display())]
    Store {
        path: PathBuf,
        what: String,
        #[source]
        source: Box<redb::Error>,
    },
    /// A value in the store does not decode as what it should be.
    #[error("state store {}: {what}: {source}", path.display())]
    StoredValue {
        path: PathBuf,
        what: String,
        #[source]
        source: ProtoError,
    },
    /// The store was written by a newer server, with a layout this one does not know.
    #[error(
        "state store {}: schema version {found} is newer than this server's {supported}; run \
         an ilc-server that knows schema {found}, or restore a backup written by this one",
        path.display()
    )]
    StoreTooNew {
        path: PathBuf,
        found: u32,
        supported: u32,
    },
    /// One failure shared by every request of a group commit.
    #[error(transparent)]
    Batch(Arc<Error>),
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
            Error::Storage(_)
            | Error::DamagedStore { .. }
            | Error::StoreFile { .. }
            | Error::Store { .. }
            | Error::StoredValue { .. }
            | Error::StoreTooNew { .. }
            | Error::LawState(_) => ErrorCode::Storage,
            Error::Batch(e) => e.code(),
            Error::Fft(_) | Error::Link(_) | Error::ShuttingDown => ErrorCode::Internal,
        }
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
