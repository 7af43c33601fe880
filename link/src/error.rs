//! The crate's one error type.

use ilc_proto::{ErrorCode, ProtoError};
use thiserror::Error;

#[derive(Debug, Error)]
pub enum Error {
    /// The link configuration cannot work (bad namespace, bad endpoint, bad Zenoh key).
    #[error("invalid link configuration: {0}")]
    Config(String),
    /// The Zenoh json5 file given with `--zenoh-config` could not be loaded.
    #[error("zenoh config file {path}: {reason}")]
    ZenohFile { path: String, reason: String },
    /// The Zenoh session did not open, typically because no endpoint answered.
    #[error(
        "cannot open a zenoh {mode} session (connect {connect:?}, listen {listen:?}): {reason}"
    )]
    Open {
        mode: &'static str,
        connect: Vec<String>,
        listen: Vec<String>,
        reason: String,
    },
    /// Nobody answered a request in time.
    #[error("no reply on {key} within {timeout_ms} ms (endpoints {endpoints:?}); is the server running?")]
    NoReply {
        key: String,
        endpoints: Vec<String>,
        timeout_ms: u128,
    },
    /// The query was closed with no reply long before the timeout while the server of its key
    /// was visible (the owner token `<ns>/owner/axis/<id>/*` of a per-axis key, otherwise a
    /// server's liveliness token). Zenoh's access control does exactly this to a query it
    /// refuses (the router drops it and sends the querier its final message at once, with no
    /// error of its own), and so does a router that knows no queryable for the key; with the
    /// server up, which serves every key it owns under a wildcard, that leaves a denial.
    /// (Seeing the tokens needs `liveliness_query` on `<ns>/alive/server/*` and
    /// `<ns>/owner/**`, which every role of `ilc-server certs` has; without it a denial reads
    /// as [`Error::NoReply`].)
    #[error("request on {key} was denied by access control: the query closed with no reply after {after_ms} ms, long before the {timeout_ms} ms timeout (or nothing serves {key})")]
    Denied {
        key: String,
        after_ms: u128,
        timeout_ms: u128,
    },
    /// Every reply to a per-axis request came from a session other than the one holding
    /// the axis's owner token (see [`crate::owner`]), and none from the owner within the
    /// timeout. Nothing was taken; a plant asks again.
    #[error("no reply on {key} from the axis's owner: {reason}")]
    NotOwner { key: String, reason: String },
    /// A security setting this build cannot honour; refused before the session opens.
    #[error("zenoh setting {setting} cannot be honoured: {reason}")]
    Unsupported { setting: String, reason: String },
    /// A server or router would reach beyond loopback with nobody authenticated; refused
    /// before the session opens (see [`Exposure`](crate::Exposure)).
    #[error("{endpoints} without authentication: {risk}. Turn on mutual TLS (a tls/ endpoint with enable_mtls) or usrpwd (README: Secure deployment), keep to loopback, or accept the risk with {setting}")]
    Unauthenticated {
        /// "listens on tcp/0.0.0.0:7447", and any others, joined.
        endpoints: String,
        risk: &'static str,
        setting: &'static str,
    },
    /// The server answered with an `ErrorReply`.
    #[error("server refused: {code}: {message}")]
    Refused { code: ErrorCode, message: String },
    /// A reply (or a message to send) is not valid wire data.
    #[error(transparent)]
    Proto(ProtoError),
    /// Zenoh failed an operation other than opening.
    #[error("zenoh failed to {what}: {reason}")]
    Zenoh { what: String, reason: String },
}

impl Error {
    pub(crate) fn zenoh(what: impl Into<String>, err: impl std::fmt::Display) -> Self {
        Error::Zenoh {
            what: what.into(),
            reason: err.to_string(),
        }
    }
}

impl From<ProtoError> for Error {
    /// A remote `ErrorReply` becomes [`Error::Refused`], anything else stays a codec error.
    fn from(err: ProtoError) -> Self {
        match err {
            ProtoError::Remote(reply) => Error::Refused {
                code: reply.code,
                message: reply.message,
            },
            other => Error::Proto(other),
        }
    }
}
