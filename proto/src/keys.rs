//! Zenoh key expressions, all under one namespace so several deployments can share a router.
//!
//! Axis ids passed in here must already satisfy
//! [`validate_axis_id`](crate::limits::validate_axis_id()); the server checks them when an axis
//! is created, and a wildcard in an id would widen the key.

use crate::error::ProtoError;
use crate::limits::{validate_axis_id, MAX_AXIS_ID_LEN};

/// Namespace used when none is configured.
pub const DEFAULT_NAMESPACE: &str = "ilc";

/// The selector parameter naming the server a query is for: `<ns>/admin?server=<name>`
/// sends a `CreateAxis` to that server alone; see [`Keys::admin_for`].
pub const SERVER_PARAMETER: &str = "server";

/// Last chunk of each per-axis key, `<ns>/axis/<id>/<leaf>`.
const AXIS_LEAVES: [&str; 5] = ["trial", "status", "progress", "history", "export"];

/// What a server's token under `<ns>/owner/` says about one axis: the middle chunk of
/// `<ns>/owner/<kind>/<id>/<server>`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Ownership {
    /// `axis`: the server serves the axis (it answers every query on the axis's keys).
    Owner,
    /// `claim`: the server is deciding whether it may serve the axis.
    Claim,
    /// `refused`: the server has the axis in its configuration or store but does not serve
    /// it, because another server does.
    Refused,
}

impl Ownership {
    fn chunk(self) -> &'static str {
        match self {
            Ownership::Owner => "axis",
            Ownership::Claim => "claim",
            Ownership::Refused => "refused",
        }
    }

    fn from_chunk(chunk: &str) -> Option<Ownership> {
        [Ownership::Owner, Ownership::Claim, Ownership::Refused]
            .into_iter()
            .find(|o| o.chunk() == chunk)
    }
}

/// One token under `<ns>/owner/`, parsed by [`Keys::ownership_of`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct OwnershipToken<'k> {
    pub kind: Ownership,
    pub axis: &'k str,
    pub server: &'k str,
    /// The Zenoh session id (`Session::zid`, lowercase hex) of the server that declared an
    /// owner token, so that a plant can check a reply's source against it; `None` for claim
    /// and refused tokens and for the owner tokens of servers that do not say it.
    pub session: Option<&'k str>,
}

/// Checks that `name` can name a server in a key: the same rule as an axis id (1–64 ASCII
/// letters, digits, `-` or `_`).
pub fn validate_server_name(name: &str) -> Result<(), ProtoError> {
    validate_axis_id(name).map_err(|e| match e {
        ProtoError::InvalidAxisId { reason, .. } => ProtoError::InvalidServerName {
            name: name.chars().take(MAX_AXIS_ID_LEN + 8).collect(),
            reason,
        },
        other => other,
    })
}

/// Whether `chunk` can be a Zenoh session id as `Session::zid` prints it: 1–32 lowercase
/// hex digits.
fn is_session_id(chunk: &str) -> bool {
    (1..=32).contains(&chunk.len())
        && chunk
            .bytes()
            .all(|b| b.is_ascii_digit() || (b'a'..=b'f').contains(&b))
}

/// Builds and parses the keys of one namespace.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    namespace: String,
}

impl Default for Keys {
    fn default() -> Self {
        Keys {
            namespace: DEFAULT_NAMESPACE.to_string(),
        }
    }
}

impl Keys {
    /// `namespace` is one or more `/`-separated non-empty chunks without the wildcard and
    /// reserved characters `* $ ? #` or whitespace, e.g. `ilc` or `lab2/ilc`.
    pub fn new(namespace: &str) -> Result<Self, ProtoError> {
        let reason = if namespace.is_empty() {
            Some("is empty")
        } else if namespace.split('/').any(str::is_empty) {
            Some("has an empty chunk (leading, trailing or double '/')")
        } else if namespace
            .chars()
            .any(|c| matches!(c, '*' | '$' | '?' | '#') || c.is_whitespace() || c.is_control())
        {
            Some("contains one of '*', '$', '?', '#' or whitespace")
        } else {
            None
        };
        match reason {
            Some(reason) => Err(ProtoError::InvalidNamespace {
                namespace: namespace.to_string(),
                reason,
            }),
            None => Ok(Keys {
                namespace: namespace.to_string(),
            }),
        }
    }

    pub fn namespace(&self) -> &str {
        &self.namespace
    }

    fn axis_key(&self, axis: &str, leaf: &str) -> String {
        format!("{}/axis/{axis}/{leaf}", self.namespace)
    }

    /// Server queryable; TrialReport or InputRequest in, NextInput or ErrorReply out.
    pub fn trial(&self, axis: &str) -> String {
        self.axis_key(axis, "trial")
    }

    /// Server queryable; StatusRequest in, AxisStatus out.
    pub fn status(&self, axis: &str) -> String {
        self.axis_key(axis, "status")
    }

    /// [`status`](Self::status) of every axis.
    pub fn status_all(&self) -> String {
        self.axis_key("*", "status")
    }

    /// Server publication of Progress after each trial.
    pub fn progress(&self, axis: &str) -> String {
        self.axis_key(axis, "progress")
    }

    /// [`progress`](Self::progress) of every axis.
    pub fn progress_all(&self) -> String {
        self.axis_key("*", "progress")
    }

    /// Server queryable; HistoryRequest in, History out.
    pub fn history(&self, axis: &str) -> String {
        self.axis_key(axis, "history")
    }

    /// Server queryable; ExportRequest in, NextInput out.
    pub fn export(&self, axis: &str) -> String {
        self.axis_key(axis, "export")
    }

    /// Server queryable; CreateAxis or ResetAxis in, AxisStatus out.
    pub fn admin(&self) -> String {
        format!("{}/admin", self.namespace)
    }

    /// The selector of [`admin`](Self::admin) for server `name` alone (every server of a
    /// namespace serves the admin key).
    pub fn admin_for(&self, name: &str) -> String {
        format!("{}?{SERVER_PARAMETER}={name}", self.admin())
    }

    /// Liveliness token a plant holds while it drives `axis`.
    pub fn plant_token(&self, axis: &str) -> String {
        format!("{}/alive/plant/{axis}", self.namespace)
    }

    /// Every [`plant_token`](Self::plant_token).
    pub fn plant_tokens(&self) -> String {
        self.plant_token("*")
    }

    /// Liveliness token a server holds while it runs; `name` is the server's name, unique
    /// in the namespace.
    pub fn server_token(&self, name: &str) -> String {
        format!("{}/alive/server/{name}", self.namespace)
    }

    /// Every [`server_token`](Self::server_token).
    pub fn server_tokens(&self) -> String {
        self.server_token("*")
    }

    fn ownership_token(&self, kind: Ownership, axis: &str, server: &str) -> String {
        format!("{}/owner/{}/{axis}/{server}", self.namespace, kind.chunk())
    }

    /// The server name in a concrete [`server_token`](Self::server_token) of this namespace.
    pub fn server_of<'k>(&self, key: &'k str) -> Option<&'k str> {
        let name = key
            .strip_prefix(self.namespace.as_str())?
            .strip_prefix("/alive/server/")?;
        validate_server_name(name).ok().map(|()| name)
    }

    /// The owner token of `axis` for server `server` up to its session chunk: the whole key
    /// as servers that do not name their session declare it.
    pub fn owner_token(&self, axis: &str, server: &str) -> String {
        self.ownership_token(Ownership::Owner, axis, server)
    }

    /// Liveliness token a server holds while it serves `axis`: `server` is its name and
    /// `session` its Zenoh session id, which a plant checks a reply's source against.
    pub fn owner_token_at(&self, axis: &str, server: &str, session: &str) -> String {
        format!("{}/{session}", self.owner_token(axis, server))
    }

    /// Every owner token of one axis, with or without its session chunk.
    pub fn owners_of(&self, axis: &str) -> String {
        format!("{}/**", self.owner_token(axis, "*"))
    }

    /// Liveliness token a server holds while it claims `axis` (at start-up, on CreateAxis).
    pub fn claim_token(&self, axis: &str, server: &str) -> String {
        self.ownership_token(Ownership::Claim, axis, server)
    }

    /// Liveliness token a server holds while it refuses `axis` because another serves it.
    pub fn refused_token(&self, axis: &str, server: &str) -> String {
        self.ownership_token(Ownership::Refused, axis, server)
    }

    /// Every owner, claim and refused token of the namespace.
    pub fn ownership_tokens(&self) -> String {
        format!("{}/owner/**", self.namespace)
    }

    /// The kind, axis, server (and for an owner token the session) of a concrete owner,
    /// claim or refused token of this namespace. `None` for any other key.
    pub fn ownership_of<'k>(&self, key: &'k str) -> Option<OwnershipToken<'k>> {
        let rest = key
            .strip_prefix(self.namespace.as_str())?
            .strip_prefix("/owner/")?;
        let mut chunks = rest.split('/');
        let (kind, axis, server) = (chunks.next()?, chunks.next()?, chunks.next()?);
        let session = chunks.next();
        if chunks.next().is_some() {
            return None;
        }
        let kind = Ownership::from_chunk(kind)?;
        validate_axis_id(axis).ok()?;
        validate_server_name(server).ok()?;
        // Only an owner token names a session; servers before it named none.
        if let Some(session) = session {
            if kind != Ownership::Owner || !is_session_id(session) {
                return None;
            }
        }
        Some(OwnershipToken {
            kind,
            axis,
            server,
            session,
        })
    }

    /// The axis id in a concrete per-axis key or plant token of this namespace, e.g. the key
    /// of a reply to [`status_all`](Self::status_all). `None` for any other key.
    pub fn axis_of<'k>(&self, key: &'k str) -> Option<&'k str> {
        let rest = key
            .strip_prefix(self.namespace.as_str())?
            .strip_prefix('/')?;
        let id = if let Some(rest) = rest.strip_prefix("axis/") {
            let (id, leaf) = rest.split_once('/')?;
            AXIS_LEAVES.contains(&leaf).then_some(id)?
        } else {
            rest.strip_prefix("alive/plant/")?
        };
        validate_axis_id(id).ok().map(|()| id)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_namespace_keys() {
        let k = Keys::default();
        assert_eq!(k.namespace(), "ilc");
        assert_eq!(k.trial("x1"), "ilc/axis/x1/trial");
        assert_eq!(k.status("x1"), "ilc/axis/x1/status");
        assert_eq!(k.status_all(), "ilc/axis/*/status");
        assert_eq!(k.progress("x1"), "ilc/axis/x1/progress");
        assert_eq!(k.progress_all(), "ilc/axis/*/progress");
        assert_eq!(k.history("x1"), "ilc/axis/x1/history");
        assert_eq!(k.export("x1"), "ilc/axis/x1/export");
        assert_eq!(k.admin(), "ilc/admin");
        assert_eq!(k.admin_for("shard-a"), "ilc/admin?server=shard-a");
        assert_eq!(k.plant_token("x1"), "ilc/alive/plant/x1");
        assert_eq!(k.plant_tokens(), "ilc/alive/plant/*");
        assert_eq!(k.server_token("main"), "ilc/alive/server/main");
        assert_eq!(k.server_tokens(), "ilc/alive/server/*");
        assert_eq!(k.owner_token("x1", "shard-a"), "ilc/owner/axis/x1/shard-a");
        assert_eq!(
            k.owner_token_at("x1", "shard-a", "1f0e"),
            "ilc/owner/axis/x1/shard-a/1f0e"
        );
        assert_eq!(k.owners_of("x1"), "ilc/owner/axis/x1/*/**");
        assert_eq!(k.claim_token("x1", "shard-a"), "ilc/owner/claim/x1/shard-a");
        assert_eq!(
            k.refused_token("x1", "shard-a"),
            "ilc/owner/refused/x1/shard-a"
        );
        assert_eq!(k.ownership_tokens(), "ilc/owner/**");
        assert_eq!(k.server_of("ilc/alive/server/shard-a"), Some("shard-a"));
        for key in [
            "ilc/alive/server/*",
            "ilc/alive/server/a/b",
            "x/alive/server/a",
        ] {
            assert_eq!(k.server_of(key), None, "{key}");
        }
    }

    #[test]
    fn ownership_of_inverts_every_ownership_token() {
        let k = Keys::new("lab/ilc").unwrap();
        for (key, kind, session) in [
            (
                k.owner_token_at("a-1", "s_2", "c890603c16a445a037c4d5d7ce3de44d"),
                Ownership::Owner,
                Some("c890603c16a445a037c4d5d7ce3de44d"),
            ),
            // An owner token of a server that does not name its session.
            (k.owner_token("a-1", "s_2"), Ownership::Owner, None),
            (k.claim_token("a-1", "s_2"), Ownership::Claim, None),
            (k.refused_token("a-1", "s_2"), Ownership::Refused, None),
        ] {
            assert_eq!(
                k.ownership_of(&key),
                Some(OwnershipToken {
                    kind,
                    axis: "a-1",
                    server: "s_2",
                    session,
                }),
                "{key}"
            );
            assert_eq!(k.server_of(&key), None, "{key}");
            // Not an axis key, and not a token of another namespace.
            assert_eq!(k.axis_of(&key), None, "{key}");
            assert_eq!(Keys::default().ownership_of(&key), None, "{key}");
        }
    }

    #[test]
    fn ownership_of_rejects_other_keys() {
        let k = Keys::default();
        for key in [
            "ilc/owner/axis/x",
            "ilc/owner/axis/x/s/1f/extra",
            // A session id is lowercase hex, and only owner tokens carry one.
            "ilc/owner/axis/x/s/1F",
            "ilc/owner/axis/x/s/xyz",
            "ilc/owner/axis/x/s/0123456789abcdef0123456789abcdef0",
            "ilc/owner/claim/x/s/1f",
            "ilc/owner/other/x/s",
            "ilc/owner/axis/*/s",
            "ilc/owner/axis/x/*",
            "ilc/owner/axis//s",
            "ilc/alive/server/s",
            "ilc/axis/x/status",
            "ilcx/owner/axis/x/s",
        ] {
            assert_eq!(k.ownership_of(key), None, "{key}");
        }
    }

    #[test]
    fn server_names_follow_the_axis_id_rule() {
        for name in ["main", "shard-a", "S_2", "0123abcd"] {
            assert_eq!(validate_server_name(name), Ok(()), "{name}");
        }
        for name in ["", "a/b", "*", "a b", &"n".repeat(65)] {
            let err = validate_server_name(name).unwrap_err();
            assert!(
                matches!(err, ProtoError::InvalidServerName { .. }),
                "{name:?}: {err}"
            );
            assert!(err.to_string().contains("server name"), "{err}");
        }
    }

    #[test]
    fn nested_namespace() {
        let k = Keys::new("lab2/ilc").unwrap();
        assert_eq!(k.trial("y"), "lab2/ilc/axis/y/trial");
        assert_eq!(k.axis_of("lab2/ilc/axis/y/status"), Some("y"));
        assert_eq!(Keys::default().axis_of("lab2/ilc/axis/y/status"), None);
    }

    #[test]
    fn rejects_bad_namespaces() {
        for ns in [
            "", "/ilc", "ilc/", "a//b", "ilc/*", "**", "a$b", "a?", "a#", "a b",
        ] {
            assert!(
                matches!(Keys::new(ns), Err(ProtoError::InvalidNamespace { .. })),
                "{ns:?} accepted"
            );
        }
    }

    #[test]
    fn axis_of_inverts_every_axis_key() {
        let k = Keys::default();
        for key in [
            k.trial("a-1"),
            k.status("a-1"),
            k.progress("a-1"),
            k.history("a-1"),
            k.export("a-1"),
            k.plant_token("a-1"),
        ] {
            assert_eq!(k.axis_of(&key), Some("a-1"), "{key}");
        }
    }

    #[test]
    fn axis_of_rejects_other_keys() {
        let k = Keys::default();
        for key in [
            "ilc/admin",
            "ilc/alive/server/main",
            "ilc/axis/*/status",
            "ilc/alive/plant/*",
            "ilc/axis/a/unknown",
            "ilc/axis/a/status/extra",
            "ilc/axis/a",
            "ilc/axis//status",
            "ilcx/axis/a/status",
            "other/axis/a/status",
            "ilc/alive/plant/a/b",
        ] {
            assert_eq!(k.axis_of(key), None, "{key}");
        }
    }
}
