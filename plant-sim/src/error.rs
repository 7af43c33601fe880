//! The plant-sim crate's one error type.

use std::path::PathBuf;

use ilc_core::envelope::Violation;
use ilc_proto::ErrorCode;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// A plant or simulation the core refused.
    #[error(transparent)]
    Core(#[from] ilc_core::Error),
    /// A plant description file could not be read or parsed.
    #[error("plant file {path}: {reason}")]
    PlantFile { path: String, reason: String },
    /// The axis id cannot name an axis.
    #[error("{0}")]
    AxisId(ilc_proto::ProtoError),
    /// The tasks a plant was told to run cannot be run (see `TaskPlan::new`).
    #[error("{0}")]
    Tasks(String),
    /// The external drive program could not be started.
    #[error("cannot start drive program `{command}`: {reason}")]
    DriveSpawn { command: String, reason: String },
    /// A trial could not be run or its measurement is unusable.
    #[error("trial {trial}: {reason}")]
    Drive { trial: u64, reason: String },
    /// A trial of a running axis failed in its drive; the loop stops.
    #[error("axis {axis}: trial {trial}: {reason}")]
    Trial {
        axis: String,
        trial: u64,
        reason: String,
    },
    /// The server answered with an `ErrorReply`; the loop stops.
    #[error("axis {axis}: server refused: {code}: {message}")]
    Refused {
        axis: String,
        code: ErrorCode,
        message: String,
    },
    /// The server refused a trial as `conflict`: another plant drives the axis, and the
    /// trial it reported stands. The loop stops; the process exits non-zero.
    #[error(
        "axis {axis}: trial {trial} conflicts with the trial the server recorded: another plant \
         is driving axis {axis}, so this one stops ({message})"
    )]
    Conflict {
        axis: String,
        trial: u64,
        message: String,
    },
    /// The server answered with something other than the reply asked for.
    #[error("axis {axis}: expected a {expected} from the server, got a {got}")]
    Unexpected {
        axis: String,
        expected: &'static str,
        got: &'static str,
    },
    /// The link failed in a way retrying cannot fix (closed session, bad wire data).
    #[error("axis {axis}: {source}")]
    Link {
        axis: String,
        #[source]
        source: ilc_link::Error,
    },
    /// An input outside the limits the bridge was given: it was not driven and the loop stops.
    #[error("refusing to drive axis {axis} trial {trial}: {violation}")]
    Unsafe {
        axis: String,
        trial: u64,
        #[source]
        violation: Violation,
    },
    /// The file holding a previous input could not be read.
    #[error("cannot read the previous input {}", path.display())]
    PreviousRead {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    /// The file holding a previous input has something that is not a finite number.
    #[error("previous input {}, line {line}: {reason}", path.display())]
    PreviousContent {
        path: PathBuf,
        line: usize,
        reason: String,
    },
    /// The bridge's state file (the last input driven) could not be kept.
    #[error("state file {}: {reason}", path.display())]
    StateFile { path: PathBuf, reason: String },
    /// The reference file for a protocol-2 drive program could not be written.
    #[error("reference file {}: {reason}", path.display())]
    ReferenceFile { path: PathBuf, reason: String },
    /// The liveliness token could not be declared.
    #[error("axis {axis}: cannot declare liveliness token {key}: {reason}")]
    Liveliness {
        axis: String,
        key: String,
        reason: String,
    },
}
