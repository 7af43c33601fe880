//! The plant-sim crate's one error type.

use ilc_proto::ErrorCode;
use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("invalid plant: {0}")]
    Plant(String),
    /// Periodic trials need a periodic steady state, which only a stable plant has.
    #[error(
        "the plant is not stable (a pole on or outside the unit circle): it has no periodic \
         steady state, so periodic trial mode cannot be used; use transient trial mode"
    )]
    NotStable,
    /// A simulation is built for one trial length; this input has another.
    #[error("the input has {got} samples but the simulation was built for trials of {expected}")]
    InputLength { expected: usize, got: usize },
    /// A simulation was asked for trials of no samples.
    #[error("a trial needs at least one sample")]
    EmptyTrial,
    /// A plant description file could not be read or parsed.
    #[error("plant file {path}: {reason}")]
    PlantFile { path: String, reason: String },
    /// The axis id cannot name an axis.
    #[error("{0}")]
    AxisId(ilc_proto::ProtoError),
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
    /// The server answered with something other than a `NextInput`.
    #[error("axis {axis}: expected a NextInput from the server, got a {got}")]
    Unexpected { axis: String, got: &'static str },
    /// The link failed in a way retrying cannot fix (closed session, bad wire data).
    #[error("axis {axis}: {source}")]
    Link {
        axis: String,
        #[source]
        source: ilc_link::Error,
    },
    /// The liveliness token could not be declared.
    #[error("axis {axis}: cannot declare liveliness token {key}: {reason}")]
    Liveliness {
        axis: String,
        key: String,
        reason: String,
    },
}
