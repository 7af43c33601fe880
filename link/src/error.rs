//! The crate's one error type.

use ilc_proto::{ErrorCode, ProtoError};
use thiserror::Error;

/// How a request ended without a reply.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Unanswered {
    /// Zenoh's own timeout ended it.
    TimedOut { timeout_ms: u128 },
    /// Zenoh closed it with no reply long before the timeout.
    Closed { after_ms: u128 },
}

impl std::fmt::Display for Unanswered {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Unanswered::TimedOut { timeout_ms } => write!(f, "none within {timeout_ms} ms"),
            Unanswered::Closed { after_ms } => write!(
                f,
                "closed unanswered after {after_ms} ms, as when nothing reachable serves the key"
            ),
        }
    }
}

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
    /// Nobody answered a request: it timed out, or Zenoh closed it unanswered at once
    /// because nothing reachable serves the key (no route yet, or a router with no server
    /// behind it).
    #[error("no reply on {key}: {ended} (endpoints {endpoints:?}); is the server running?")]
    NoReply {
        key: String,
        endpoints: Vec<String>,
        ended: Unanswered,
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
    /// A Zenoh call's failure, its text without Zenoh's source locations ([`zenoh_reason`]).
    pub fn zenoh(what: impl Into<String>, err: impl std::fmt::Display) -> Self {
        Error::Zenoh {
            what: what.into(),
            reason: zenoh_reason(err),
        }
    }
}

/// A Zenoh error's text without the `at …/orchestrator.rs:388.` that Zenoh appends to each
/// cause: where in Zenoh's source it was raised says nothing to a user.
pub fn zenoh_reason(err: impl std::fmt::Display) -> String {
    let text = err.to_string();
    let mut out = String::with_capacity(text.len());
    let mut rest = text.as_str();
    while let Some(at) = rest.find(" at ") {
        let after = &rest[at + 4..];
        let token = &after[..after.find(' ').unwrap_or(after.len())];
        out.push_str(&rest[..at]);
        // Zenoh writes `at FILE:LINE.`; what follows its full stop (`]` and the like) belongs
        // to the text around it.
        let location = token.trim_end_matches(|c: char| !c.is_ascii_digit());
        if is_source_location(location) {
            let tail = &token[location.len()..];
            out.push_str(tail.strip_prefix('.').unwrap_or(tail));
        } else {
            out.push_str(" at ");
            out.push_str(token);
        }
        rest = &after[token.len()..];
    }
    out.push_str(rest);
    out
}

/// `path/file.rs:123`.
fn is_source_location(token: &str) -> bool {
    token
        .rsplit_once(".rs:")
        .is_some_and(|(_, line)| !line.is_empty() && line.bytes().all(|b| b.is_ascii_digit()))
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn zenoh_source_locations_are_dropped_and_the_rest_kept() {
        assert_eq!(
            zenoh_reason(
                "Timeout! at /root/.cargo/registry/src/index/zenoh-1.10.2/src/net/runtime/orchestrator.rs:388. - Caused by refused at tcp/127.0.0.1:7447"
            ),
            "Timeout! - Caused by refused at tcp/127.0.0.1:7447"
        );
        assert_eq!(zenoh_reason("no route at all"), "no route at all");
        assert_eq!(zenoh_reason("bad at x.rs:12"), "bad");
        assert_eq!(
            zenoh_reason("[127.0.0.1:1: Address already in use (os error 98) at /z/tcp.rs:61.]."),
            "[127.0.0.1:1: Address already in use (os error 98)]."
        );
    }
}
