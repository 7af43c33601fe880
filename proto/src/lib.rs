//! Wire contract of the ILC trial server: messages, their byte encoding, the Zenoh key space
//! and size limits. See README.md for the layout in language-neutral terms.

pub mod codec;
pub mod drive;
pub mod error;
pub mod keys;
pub mod limits;
pub mod messages;
pub mod safety;
#[cfg(any(test, feature = "samples"))]
#[doc(hidden)]
pub mod samples;
pub mod spec;
pub mod tasks;
pub mod v7;

pub use codec::{decode, decode_as, encode, HEADER_LEN, MAGIC, PROTOCOL_VERSION};
pub use drive::{DriveReport, MAX_DRIVE_MESSAGE_LEN};
pub use error::ProtoError;
pub use keys::{validate_server_name, Keys, Ownership, OwnershipToken, DEFAULT_NAMESPACE};
pub use limits::{
    validate_axis_id, validate_task_name, MAX_AXIS_ID_LEN, MAX_HISTORY_RECORDS, MAX_MESSAGE_BYTES,
    MAX_RUNS, MAX_SAMPLES, MAX_TASKS,
};
pub use messages::*;
pub use safety::*;
pub use spec::*;
pub use tasks::*;
