//! The server crate's one error type.

use std::path::PathBuf;
use std::sync::Arc;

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
    /// Another server of the namespace serves the axis.
    #[error("axis {axis:?} already exists: server {owner:?} serves it")]
    OwnedElsewhere { axis: String, owner: String },
    /// Another running server has this server's name.
    #[error(
        "a server named {name:?} is already running on namespace {namespace:?}: give each \
         server of a namespace its own `name`"
    )]
    NameTaken { name: String, namespace: String },
    /// A liveliness query that did not complete: what it returned is not the whole picture.
    #[error("the liveliness tokens under {key:?} could not all be read: {reason}")]
    TokensUnread { key: String, reason: String },
    #[error("cannot create axis {axis:?}: the server holds its maximum of {max} axes (max_axes)")]
    TooManyAxes { axis: String, max: usize },
    #[error("cannot reset axis {axis:?}: it has its maximum of {max} runs")]
    TooManyRuns { axis: String, max: usize },
    #[error("axis {axis:?} has no task {task:?}; its tasks: {tasks}")]
    UnknownTask {
        axis: String,
        task: String,
        tasks: String,
    },
    /// A report of a task whose input was not sent: the axis is on another one.
    #[error(
        "axis {axis:?}: a report of task {task:?}, but the axis is on task {current:?}: ask for \
         task {task:?}'s input first (an input request naming it)"
    )]
    NotCurrentTask {
        axis: String,
        task: String,
        current: String,
    },
    #[error("axis {axis:?}: report for iteration {got}, but the current input is for iteration {current}")]
    FutureIteration {
        axis: String,
        got: u64,
        current: u64,
    },
    /// A report for a trial already recorded with another y: a second plant on the axis.
    #[error(
        "axis {axis:?}: the report for trial {iteration} differs from the trial recorded in run \
         {run}: another plant is driving this axis; the recorded trial stands"
    )]
    Conflict {
        axis: String,
        run: u64,
        iteration: u64,
    },
    /// A trial report whose drive report does not hold together; `code` says how.
    #[error("axis {axis:?}: the drive report of trial {iteration} is refused: {problem}")]
    BadDriveReport {
        axis: String,
        iteration: u64,
        code: ErrorCode,
        problem: String,
    },
    /// A frequency-response request of an axis whose law has no model to give; `why` says
    /// why.
    #[error("axis {axis:?}: no plant model: {why}")]
    NoModel { axis: String, why: String },
    /// A signals request the server cannot answer; `why` says why.
    #[error("axis {axis:?}: no signals of trial {iteration} of run {run}: {why}")]
    NoSignals {
        axis: String,
        run: u64,
        iteration: u64,
        why: String,
    },
    #[error("axis {axis:?} has stopped learning ({reason}); reset it to start again")]
    AxisStopped { axis: String, reason: String },
    #[error("invalid axis configuration: {0}")]
    InvalidAxis(String),
    /// A hold of a held axis, or a resume of one that is not held.
    #[error("{0}")]
    HoldState(String),
    #[error("axis {axis:?} has no run {run} (its runs are 1 to {current})")]
    UnknownRun {
        axis: String,
        run: u64,
        current: u64,
    },
    /// A remove of an axis whose plant is online.
    #[error(
        "axis {0:?} is in use: its plant is online; stop the plant (or hold the axis and stop \
         it) before removing the axis"
    )]
    AxisInUse(String),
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
    /// A stored value that fails its checksum or does not decode, or one of an axis's two
    /// records (its record and its law's state) without the other.
    #[error("state store {}: the record {key} of table {table:?} {problem}", path.display())]
    DamagedRecord {
        path: PathBuf,
        table: String,
        key: String,
        problem: String,
    },
    /// A stored input that does not meet the stored limits: never sent.
    #[error("axis {axis:?}: the stored input for trial {iteration} breaks the axis's limits: {violation}")]
    RestoredInput {
        axis: String,
        iteration: u64,
        violation: String,
    },
    /// An axis this server has but cannot serve: its stored state is damaged (`reason`
    /// names the record). It answers every query with this, and no other server takes it.
    #[error(
        "axis {axis:?} is out of service on this server: {reason}; restore the state store \
         from a backup (the other axes serve on)"
    )]
    OutOfService { axis: String, reason: String },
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
    /// A value of an older schema that does not convert; the store stays as it was.
    #[error("state store {}: cannot upgrade {what}", path.display())]
    Upgrade {
        path: PathBuf,
        what: String,
        #[source]
        source: Box<Error>,
    },
    /// One failure shared by every request of a group commit.
    #[error(transparent)]
    Batch(Arc<Error>),
    #[error(transparent)]
    Link(#[from] ilc_link::Error),
    /// The metrics endpoint could not listen where `metrics_listen` says.
    #[error("metrics_listen {addr}: cannot listen there")]
    Metrics {
        addr: String,
        #[source]
        source: std::io::Error,
    },
    #[error("the server is shutting down")]
    ShuttingDown,
    /// A trial-key request past the axis's queue: not taken, nothing changed.
    #[error("axis {axis:?}: busy: {queued} requests are queued already; send again after a pause")]
    Busy { axis: String, queued: usize },
    /// Blocking work ([`crate::blocking::off_worker`]) that panicked; `what` names it.
    #[error("{what} panicked")]
    Panicked {
        what: &'static str,
        #[source]
        source: tokio::task::JoinError,
    },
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
                | Core::InvalidAxis(_)
                | Core::InvalidReference(_)
                | Core::Csv { .. }
                | Core::CsvContent { .. }
                | Core::InFile { .. }
                | Core::Plant(_)
                | Core::NotStable
                | Core::EmptyTrial
                | Core::InvalidLimits(_)
                | Core::InvalidGuard(_) => ErrorCode::InvalidConfig,
                Core::LawState(_) | Core::UnknownStateLayout { .. } | Core::StateEncoding(_) => {
                    ErrorCode::Storage
                }
                // The axis answers resends itself; a law refusing a trial as learned means the
                // two disagree, which is the server's fault, not the store's.
                Core::AlreadyLearned { .. }
                | Core::Fft(_)
                | Core::Trial { .. }
                | Core::LengthMismatch { .. }
                | Core::InputLength { .. }
                | Core::NoTrials
                | Core::InfeasiblePrevious(_)
                | Core::Unprojectable(_) => ErrorCode::Internal,
            },
            Error::StoredState { .. } | Error::Resume { .. } => ErrorCode::Storage,
            Error::File { .. } | Error::InvalidAxis(_) => ErrorCode::InvalidConfig,
            Error::UnknownAxis(_) => ErrorCode::UnknownAxis,
            Error::AxisExists(_) | Error::OwnedElsewhere { .. } => ErrorCode::AxisExists,
            Error::TooManyAxes { .. } => ErrorCode::TooManyAxes,
            Error::TooManyRuns { .. } => ErrorCode::TooManyRuns,
            Error::FutureIteration { .. } | Error::NotCurrentTask { .. } => {
                ErrorCode::FutureIteration
            }
            Error::UnknownTask { .. } => ErrorCode::UnknownTask,
            Error::Conflict { .. } => ErrorCode::Conflict,
            Error::BadDriveReport { code, .. } => *code,
            Error::NoSignals { .. } => ErrorCode::NoSignals,
            Error::NoModel { .. } => ErrorCode::NoModel,
            Error::AxisStopped { .. } => ErrorCode::AxisStopped,
            Error::HoldState(_) => ErrorCode::HoldState,
            Error::UnknownRun { .. } => ErrorCode::UnknownRun,
            Error::Unexpected(_) => ErrorCode::UnexpectedMessage,
            Error::AxisInUse(_) => ErrorCode::AxisInUse,
            Error::Proto(e) => e.code(),
            Error::Storage(_)
            | Error::DamagedStore { .. }
            | Error::StoreFile { .. }
            | Error::Store { .. }
            | Error::StoredValue { .. }
            | Error::DamagedRecord { .. }
            | Error::RestoredInput { .. }
            | Error::StoreTooNew { .. }
            | Error::Upgrade { .. } => ErrorCode::Storage,
            Error::OutOfService { .. } => ErrorCode::OutOfService,
            Error::Busy { .. } => ErrorCode::Busy,
            Error::Batch(e) => e.code(),
            Error::Link(_)
            | Error::Panicked { .. }
            | Error::ShuttingDown
            | Error::NameTaken { .. }
            | Error::TokensUnread { .. }
            | Error::Metrics { .. } => ErrorCode::Internal,
        }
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

/// A failed Zenoh call of the server's own, as the link's error.
pub(crate) fn zenoh_err(what: &str, e: impl std::fmt::Display) -> Error {
    Error::Link(ilc_link::Error::zenoh(what, e))
}
