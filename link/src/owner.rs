//! Whose reply a plant may take: only one from the session that holds the axis's owner token.
//!
//! A server serving axis `<id>` holds the liveliness token `<ns>/owner/axis/<id>/<name>/<zid>`,
//! `<zid>` its Zenoh session id. Every reply carries the id of the session that sent it
//! (`Reply::replier_id`, set by the replier's Zenoh and passed on unchanged by routers), so a
//! plant can tell the owner's reply from a peer that merely declared a queryable on the
//! axis's keys. Where the link cannot tell (a reply without an id, or owner tokens that name
//! no session, from servers before this check), the reply is taken as before. This holds
//! against a peer that answers queries; a peer that also declares a forged owner token is
//! kept out only by access control (README.md, "Secure deployment").

use std::collections::BTreeSet;

use ilc_proto::{Keys, Ownership};

/// The owner tokens of one axis visible now.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct Owners {
    /// The session ids the owner tokens name.
    pub sessions: BTreeSet<String>,
    /// Owner tokens that name no session.
    pub unnamed: usize,
}

impl Owners {
    /// Sorts the token keys of a liveliness query on `Keys::owners_of(axis)`.
    pub fn from_keys<'k>(
        keys: &Keys,
        axis: &str,
        token_keys: impl IntoIterator<Item = &'k str>,
    ) -> Owners {
        let mut owners = Owners::default();
        for key in token_keys {
            let Some(t) = keys.ownership_of(key) else {
                continue;
            };
            if t.kind != Ownership::Owner || t.axis != axis {
                continue;
            }
            match t.session {
                Some(session) => {
                    owners.sessions.insert(session.to_string());
                }
                None => owners.unnamed += 1,
            }
        }
        owners
    }

    /// Whether a reply to a request on `axis` from session `replier` may be taken; the
    /// error says why not.
    pub fn admit(&self, axis: &str, replier: &str) -> Result<(), String> {
        if self.sessions.contains(replier) {
            return Ok(());
        }
        if self.sessions.is_empty() {
            return match self.unnamed {
                // Owner tokens without a session id: the link cannot tell.
                1.. => Ok(()),
                0 => Err(format!(
                    "session {replier} answered for axis {axis}, but no server holds the owner \
                     token of axis {axis}"
                )),
            };
        }
        let holders: Vec<&str> = self.sessions.iter().map(String::as_str).collect();
        Err(format!(
            "session {replier} answered for axis {axis}, but the owner token of axis {axis} is \
             held by session {}",
            holders.join(", ")
        ))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn only_the_session_named_by_the_owner_token_is_admitted() {
        let keys = Keys::default();
        let tokens = [
            keys.owner_token_at("x", "main", "a1"),
            // Another axis's owner, and a claim: not owners of x.
            keys.owner_token_at("y", "other", "b2"),
            keys.claim_token("x", "other"),
        ];
        let owners = Owners::from_keys(&keys, "x", tokens.iter().map(String::as_str));
        assert_eq!(owners.sessions, BTreeSet::from(["a1".to_string()]));
        assert_eq!(owners.unnamed, 0);
        assert_eq!(owners.admit("x", "a1"), Ok(()));
        assert_eq!(
            owners.admit("x", "b2").unwrap_err(),
            "session b2 answered for axis x, but the owner token of axis x is held by session a1"
        );
    }

    #[test]
    fn without_any_owner_nobody_is_admitted_and_without_session_ids_everyone_is() {
        let keys = Keys::default();
        let none = Owners::from_keys(&keys, "x", []);
        assert_eq!(
            none.admit("x", "a1").unwrap_err(),
            "session a1 answered for axis x, but no server holds the owner token of axis x"
        );
        let old = keys.owner_token("x", "main");
        let unnamed = Owners::from_keys(&keys, "x", [old.as_str()]);
        assert_eq!(unnamed.unnamed, 1);
        assert_eq!(unnamed.admit("x", "anyone"), Ok(()));
    }
}
