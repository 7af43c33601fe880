//! The client crate's one error type.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// The session could not be opened or a request failed (no reply names the endpoint).
    #[error(transparent)]
    Link(#[from] ilc_link::Error),
    /// The session opened but no ILC server holds its liveliness token.
    #[error("no ILC server is online in namespace {namespace:?} (tried {endpoints:?}); is the server running?")]
    NoServer {
        namespace: String,
        endpoints: Vec<String>,
    },
    /// No server of this name holds its liveliness token.
    #[error(
        "no ILC server named {name:?} is online in namespace {namespace:?} (tried {endpoints:?})"
    )]
    NoSuchServer {
        name: String,
        namespace: String,
        endpoints: Vec<String>,
    },
    /// The server sent a message other than the one the request calls for.
    #[error("expected a {expected} from the server, got a {got}")]
    Unexpected {
        expected: &'static str,
        got: &'static str,
    },
    /// Bad command-line or file input, found before anything was sent.
    #[error("{0}")]
    Input(String),
    /// A law or reference the core refused, before anything was sent.
    #[error(transparent)]
    Core(#[from] ilc_core::Error),
    #[error("{path}: {reason}")]
    File { path: String, reason: String },
    #[error("cannot draw the plot: {0}")]
    Plot(String),
    #[error("cannot write output: {0}")]
    Output(String),
    /// `--task NAME` names a task the axis does not have.
    #[error("axis {axis} has no task {task} (its tasks: {})", tasks.join(", "))]
    UnknownTask {
        axis: String,
        task: String,
        tasks: Vec<String>,
    },
    /// The dashboard shows no axis of this id.
    #[error("no axis {0:?} on this namespace")]
    NoSuchAxis(String),
    /// The dashboard has no signals to show for an axis: no trial yet, or none kept.
    #[error("{0}")]
    NoSignals(String),
    /// A hold or resume asked of a dashboard started without `--allow-admin`.
    #[error("admin is off: start the dashboard with --allow-admin to hold and resume axes")]
    AdminOff,
    /// The dashboard could not listen or serve.
    #[error("dashboard on {addr}: {source}")]
    Serve {
        addr: String,
        #[source]
        source: std::io::Error,
    },
}

impl Error {
    pub(crate) fn file(path: &std::path::Path, reason: impl std::fmt::Display) -> Self {
        Error::File {
            path: path.display().to_string(),
            reason: reason.to_string(),
        }
    }

    pub(crate) fn output(reason: impl std::fmt::Display) -> Self {
        Error::Output(reason.to_string())
    }
}
