//! Access-control denials, told at INFO.
//!
//! Zenoh's access control (in a server, or in the router of several) says what it refused
//! only at TRACE. It works in two steps: the first message on a key expression fills a cache
//! with every action's decision for that key (`caching permissions for `K` …`, then one
//! `ZID on SUBJECT is (un)authorized to ACTION on K` per action, most of them never asked
//! for), and each message is then decided from the cache (`Using cached result: ZID is
//! unauthorized to ACTION on K`), or where there is no cache, evaluated as it comes (the
//! `… on SUBJECT …` form). [`Denials`] listens to exactly that module's events, skips the
//! cache filling, and tells each refused message once per session, action and key as an INFO
//! line of ours naming the subject (its certificate's common name or user name when Zenoh
//! gives one), its session, the action and the key.

use std::collections::{HashMap, HashSet};
use std::fmt::{self, Write as _};
use std::sync::Mutex;

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::{Context, Layer};

/// The module whose TRACE events carry Zenoh's access-control decisions.
const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// Denials told before the told set is forgotten (a peer cycling through keys cannot grow it
/// without bound; after a reset a repeat is told once more).
const MAX_TOLD: usize = 4096;

/// The layer; add it with [`Denials::filter`] so that only Zenoh's access-control events reach
/// it.
#[derive(Default)]
pub struct Denials {
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    /// The key whose cache the events now arriving fill, per thread.
    filling: HashMap<std::thread::ThreadId, String>,
    /// Subject names by session id, learned from the evaluations that name both.
    subjects: HashMap<String, String>,
    /// (session, action, key) already told.
    told: HashSet<(String, String, String)>,
}

impl Denials {
    /// TRACE for Zenoh's access-control module, nothing else.
    pub fn filter() -> Targets {
        Targets::new().with_target(ACL_TARGET, Level::TRACE)
    }

    /// The denial to tell for one event's message, if any.
    fn observe(&self, thread: std::thread::ThreadId, message: &str) -> Option<Told> {
        // Every message through the enforcer logs one of these: out before the lock.
        if message.starts_with("Using cached result: ") && message.contains(" is authorized to ") {
            return None;
        }
        let mut state = self.state.lock().unwrap_or_else(|e| e.into_inner());
        let state = &mut *state;
        let decision = match Decision::parse(message) {
            Some(d) => d,
            None => {
                if let Some(key) = filling_key(message) {
                    state.filling.insert(thread, key.to_string());
                }
                return None;
            }
        };
        if let Some(subject) = decision.subject {
            state
                .subjects
                .insert(decision.session.to_string(), short_subject(subject));
        }
        let filling = state.filling.get(&thread).map(String::as_str);
        if decision.subject.is_some() && filling == Some(decision.key) {
            // The cache being filled: every action, asked for or not.
            return None;
        }
        state.filling.remove(&thread);
        if !decision.denied {
            return None;
        }
        if state.told.len() >= MAX_TOLD {
            state.told.clear();
        }
        let first = state.told.insert((
            decision.session.to_string(),
            decision.action.to_string(),
            decision.key.to_string(),
        ));
        first.then(|| Told {
            subject: decision
                .subject
                .map(short_subject)
                .or_else(|| state.subjects.get(decision.session).cloned())
                .unwrap_or_else(|| "an unknown subject".into()),
            session: decision.session.to_string(),
            action: decision.action.to_string(),
            key: decision.key.to_string(),
        })
    }
}

impl<S: Subscriber> Layer<S> for Denials {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let mut message = Message::default();
        event.record(&mut message);
        if let Some(d) = self.observe(std::thread::current().id(), &message.0) {
            tracing::info!(
                subject = %d.subject,
                session = %d.session,
                key = %d.key,
                "access control denied {} to {} on {}",
                d.subject,
                d.action,
                d.key
            );
        }
    }
}

#[derive(Default)]
struct Message(String);

impl Visit for Message {
    fn record_debug(&mut self, field: &Field, value: &dyn fmt::Debug) {
        if field.name() == "message" {
            let _ = write!(self.0, "{value:?}");
        }
    }
}

/// A denial to tell.
#[derive(Debug, PartialEq)]
struct Told {
    subject: String,
    session: String,
    action: String,
    key: String,
}

/// One decision as Zenoh 1.x words it: `ZID on SUBJECT is unauthorized to ACTION on KEY`
/// (evaluated) or `Using cached result: ZID is unauthorized to ACTION on KEY` (cached; an
/// undeclaration's key as `Some(KEY)`).
#[derive(Debug, PartialEq)]
struct Decision<'a> {
    session: &'a str,
    subject: Option<&'a str>,
    denied: bool,
    action: &'a str,
    key: &'a str,
}

impl<'a> Decision<'a> {
    fn parse(message: &'a str) -> Option<Decision<'a>> {
        let (cached, rest) = match message.strip_prefix("Using cached result: ") {
            Some(rest) => (true, rest),
            None => (false, message),
        };
        let (who, denied, what) = if let Some((who, what)) = rest.split_once(" is unauthorized to ")
        {
            (who, true, what)
        } else {
            let (who, what) = rest.split_once(" is authorized to ")?;
            (who, false, what)
        };
        let (session, subject) = match (cached, who.split_once(" on ")) {
            (true, _) => (who, None),
            (false, Some((session, subject))) => (session, Some(subject)),
            (false, None) => return None,
        };
        let (action, key) = what.rsplit_once(" on ")?;
        let key = key
            .strip_prefix("Some(")
            .and_then(|k| k.strip_suffix(')'))
            .unwrap_or(key);
        Some(Decision {
            session,
            subject,
            denied,
            action,
            key,
        })
    }
}

/// `K` of "ACL (ingress): caching permissions for `K` ...".
fn filling_key(message: &str) -> Option<&str> {
    let rest = message.split_once("caching permissions for `")?.1;
    rest.split_once('`').map(|(key, _)| key)
}

/// The certificate's common name or the user name in Zenoh's subject description
/// (`Interface(lo)+CertCommonName(x)+Transport(Tls)+…`), else the description itself.
fn short_subject(subject: &str) -> String {
    ["CertCommonName(", "Username("]
        .iter()
        .find_map(|prefix| {
            let rest = subject.split_once(prefix)?.1;
            rest.split_once(')').map(|(name, _)| name.to_string())
        })
        .unwrap_or_else(|| subject.to_string())
}

#[cfg(test)]
mod tests {
    use super::*;

    const ZID: &str = "98862cfe4ca6fab2";
    const SUBJECT: &str = "Interface(lo)+CertCommonName(x)+Transport(Tls)+98862cfe4ca6fab2";

    fn evaluated(verdict: &str, action: &str, key: &str) -> String {
        format!("{ZID} on {SUBJECT} is {verdict} to {action} on {key}")
    }

    #[test]
    fn the_cache_filling_is_not_told_and_a_cached_denial_is_told_once_naming_the_subject() {
        let d = Denials::default();
        let t = std::thread::current().id();
        assert_eq!(
            d.observe(
                t,
                "ACL (ingress): caching permissions for `ilc/axis/y/trial` ..."
            ),
            None
        );
        for (verdict, action) in [
            ("unauthorized", "Query (ingress)"),
            ("unauthorized", "Put (ingress)"),
            ("authorized", "Liveliness Query (ingress)"),
        ] {
            let fill = evaluated(verdict, action, "ilc/axis/y/trial");
            assert_eq!(d.observe(t, &fill), None, "{fill}");
        }
        let cached = format!(
            "Using cached result: {ZID} is unauthorized to Query (ingress) on ilc/axis/y/trial"
        );
        assert_eq!(
            d.observe(t, &cached),
            Some(Told {
                subject: "x".into(),
                session: ZID.into(),
                action: "Query (ingress)".into(),
                key: "ilc/axis/y/trial".into(),
            })
        );
        // Told once; an allowed message is never told.
        assert_eq!(d.observe(t, &cached), None);
        let allowed = format!(
            "Using cached result: {ZID} is authorized to Query (ingress) on ilc/axis/x/trial"
        );
        assert_eq!(d.observe(t, &allowed), None);
    }

    #[test]
    fn an_evaluated_denial_outside_a_cache_filling_is_told() {
        let d = Denials::default();
        let t = std::thread::current().id();
        let told = d
            .observe(
                t,
                &evaluated(
                    "unauthorized",
                    "Declare/Undeclare Liveliness Token (ingress)",
                    "Some(ilc/owner/axis/x/rogue)",
                ),
            )
            .unwrap();
        assert_eq!(told.subject, "x");
        assert_eq!(told.key, "ilc/owner/axis/x/rogue");
        assert_eq!(short_subject("Username(ops)+Interface(lo)"), "ops");
        assert_eq!(short_subject("plant-x"), "plant-x");
    }
}
