//! Zenoh key expressions, all under one namespace so several deployments can share a router.
//!
//! Axis ids passed in here must already satisfy
//! [`validate_axis_id`](crate::limits::validate_axis_id()); the server checks them when an axis
//! is created, and a wildcard in an id would widen the key.

use crate::error::ProtoError;
use crate::limits::validate_axis_id;

/// Namespace used when none is configured.
pub const DEFAULT_NAMESPACE: &str = "ilc";

/// Last chunk of each per-axis key, `<ns>/axis/<id>/<leaf>`.
const AXIS_LEAVES: [&str; 5] = ["trial", "status", "progress", "history", "export"];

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

    /// Liveliness token a plant holds while it drives `axis`.
    pub fn plant_token(&self, axis: &str) -> String {
        format!("{}/alive/plant/{axis}", self.namespace)
    }

    /// Every [`plant_token`](Self::plant_token).
    pub fn plant_tokens(&self) -> String {
        self.plant_token("*")
    }

    /// Liveliness token a server instance holds while it runs.
    pub fn server_token(&self, name: &str) -> String {
        format!("{}/alive/server/{name}", self.namespace)
    }

    /// Every [`server_token`](Self::server_token).
    pub fn server_tokens(&self) -> String {
        self.server_token("*")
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
        assert_eq!(k.plant_token("x1"), "ilc/alive/plant/x1");
        assert_eq!(k.plant_tokens(), "ilc/alive/plant/*");
        assert_eq!(k.server_token("main"), "ilc/alive/server/main");
        assert_eq!(k.server_tokens(), "ilc/alive/server/*");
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
