//! The crate's one error type.

use thiserror::Error;

use crate::messages::{ErrorCode, ErrorReply};

/// Everything that can go wrong encoding, decoding or checking wire data.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProtoError {
    /// The payload does not start with [`MAGIC`](crate::codec::MAGIC).
    #[error("not an ILC payload: magic bytes are {found:02x?}, expected {expected:02x?}")]
    BadMagic { found: [u8; 4], expected: [u8; 4] },
    /// The peer speaks another protocol version.
    #[error("protocol version mismatch: ours is {ours}, theirs is {theirs}")]
    Version { ours: u16, theirs: u16 },
    /// The payload is larger than [`MAX_MESSAGE_BYTES`](crate::limits::MAX_MESSAGE_BYTES).
    #[error("payload of {len} bytes exceeds the limit of {max} bytes")]
    Oversize { len: usize, max: usize },
    /// The header is fine but the body does not decode.
    #[error("malformed payload: {0}")]
    Malformed(String),
    /// A message could not be encoded.
    #[error("cannot encode {message}: {reason}")]
    Encode {
        message: &'static str,
        reason: String,
    },
    /// A message the peer's protocol version does not have.
    #[error("{message} does not exist in protocol {version}")]
    NotInVersion { message: &'static str, version: u16 },
    /// The payload decoded, but to a different message than the caller needs.
    #[error("expected a {expected}, got a {got}")]
    Unexpected {
        expected: &'static str,
        got: &'static str,
    },
    /// The peer answered with an [`ErrorReply`].
    #[error("peer replied with error {0}")]
    Remote(ErrorReply),
    /// See [`validate_axis_id`](crate::limits::validate_axis_id).
    #[error("invalid axis id {id:?}: {reason}")]
    InvalidAxisId { id: String, reason: &'static str },
    /// See [`validate_task_name`](crate::limits::validate_task_name).
    #[error("invalid task name {name:?}: {reason}")]
    InvalidTaskName { name: String, reason: &'static str },
    /// See [`validate_server_name`](crate::keys::validate_server_name).
    #[error("invalid server name {name:?}: {reason}")]
    InvalidServerName { name: String, reason: &'static str },
    /// See [`Keys::new`](crate::keys::Keys::new).
    #[error("invalid key namespace {namespace:?}: {reason}")]
    InvalidNamespace {
        namespace: String,
        reason: &'static str,
    },
}

impl ProtoError {
    /// The code to put in an [`ErrorReply`] for this error.
    pub fn code(&self) -> ErrorCode {
        match self {
            ProtoError::BadMagic { .. } | ProtoError::Malformed(_) => ErrorCode::Malformed,
            ProtoError::Version { .. } => ErrorCode::BadVersion,
            ProtoError::Oversize { .. } => ErrorCode::Oversize,
            ProtoError::Encode { .. } => ErrorCode::Internal,
            ProtoError::Unexpected { .. } | ProtoError::NotInVersion { .. } => {
                ErrorCode::UnexpectedMessage
            }
            ProtoError::Remote(reply) => reply.code,
            ProtoError::InvalidAxisId { .. }
            | ProtoError::InvalidTaskName { .. }
            | ProtoError::InvalidServerName { .. }
            | ProtoError::InvalidNamespace { .. } => ErrorCode::InvalidConfig,
        }
    }
}

impl From<&ProtoError> for ErrorReply {
    /// The reply a server sends when a request fails with `err`; a remote error is passed on.
    fn from(err: &ProtoError) -> Self {
        match err {
            ProtoError::Remote(reply) => reply.clone(),
            other => ErrorReply {
                code: other.code(),
                message: other.to_string(),
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reply_carries_code_and_text() {
        let err = ProtoError::Version { ours: 1, theirs: 7 };
        let reply = ErrorReply::from(&err);
        assert_eq!(reply.code, ErrorCode::BadVersion);
        assert_eq!(
            reply.message,
            "protocol version mismatch: ours is 1, theirs is 7"
        );
    }

    #[test]
    fn remote_error_passes_through_unchanged() {
        let inner = ErrorReply {
            code: ErrorCode::UnknownAxis,
            message: "no axis \"q\"".into(),
        };
        let err = ProtoError::Remote(inner.clone());
        assert_eq!(err.code(), ErrorCode::UnknownAxis);
        assert_eq!(ErrorReply::from(&err), inner);
        assert_eq!(
            err.to_string(),
            "peer replied with error unknown-axis: no axis \"q\""
        );
    }

    #[test]
    fn bad_magic_shows_bytes_in_hex() {
        let err = ProtoError::BadMagic {
            found: *b"GET ",
            expected: *b"ILC\0",
        };
        assert_eq!(
            err.to_string(),
            "not an ILC payload: magic bytes are [47, 45, 54, 20], expected [49, 4c, 43, 00]"
        );
    }
}
