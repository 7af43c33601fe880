//! The certs crate's one error type.

use std::path::PathBuf;

use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    #[error("certs: no subjects: give --plant, --viewer or --admin")]
    NoSubjects,
    /// A subject's name is its axis id for a plant, so every name must be a valid one.
    #[error("certs: subject name {name:?}")]
    SubjectName {
        name: String,
        #[source]
        source: ilc_proto::ProtoError,
    },
    /// Zenoh matches a subject by name: two subjects of one name would be one.
    #[error("certs: subject name {0:?} is used twice")]
    UsedTwice(String),
    #[error("certs: --endpoint {0} is not tls/HOST:PORT")]
    Endpoint(String),
    #[error("certs: --namespace")]
    Namespace(#[source] ilc_proto::ProtoError),
    /// A file or the output directory could not be made or written; an existing file is
    /// never overwritten.
    #[error("{}", path.display())]
    File {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("certs: cannot {what}")]
    Generate {
        what: String,
        #[source]
        source: rcgen::Error,
    },
}
