//! Access-control denials, told at INFO.
//!
//! Zenoh's access control (in a server, or in a router of several) says that it refused a
//! message only at TRACE, once per session, subject, action and key expression before it
//! caches the decision. [`Denials`] listens to exactly those events of that one module and
//! tells each again as an INFO line of ours naming the subject, its Zenoh session, what it was
//! refused and on which key, so that an operator sees who was turned away without turning on
//! Zenoh's trace. Zenoh's cached repeats are not told again.

use std::fmt::{self, Write as _};

use tracing::field::{Field, Visit};
use tracing::{Event, Level, Subscriber};
use tracing_subscriber::filter::Targets;
use tracing_subscriber::layer::{Context, Layer};

/// The module whose TRACE events carry Zenoh's access-control decisions.
const ACL_TARGET: &str = "zenoh::net::routing::interceptor::access_control";

/// The layer; add it with [`Denials::filter`] so that only Zenoh's access-control events reach
/// it.
pub struct Denials;

impl Denials {
    /// TRACE for Zenoh's access-control module, nothing else.
    pub fn filter() -> Targets {
        Targets::new().with_target(ACL_TARGET, Level::TRACE)
    }
}

impl<S: Subscriber> Layer<S> for Denials {
    fn on_event(&self, event: &Event<'_>, _ctx: Context<'_, S>) {
        let mut message = Message::default();
        event.record(&mut message);
        if let Some(d) = Denial::parse(&message.0) {
            tracing::info!(
                subject = d.subject,
                session = d.session,
                key = d.key,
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

/// One refusal as Zenoh 1.x words it: `{zid} on {subject} is unauthorized to {action} on
/// {key}`.
#[derive(Debug, PartialEq)]
struct Denial<'a> {
    session: &'a str,
    subject: &'a str,
    action: &'a str,
    key: &'a str,
}

impl<'a> Denial<'a> {
    fn parse(message: &'a str) -> Option<Denial<'a>> {
        let (who, what) = message.split_once(" is unauthorized to ")?;
        let (session, subject) = who.split_once(" on ")?;
        let (action, key) = what.rsplit_once(" on ")?;
        // A cached decision names the session only and was told the first time.
        if session.contains(' ') {
            return None;
        }
        Some(Denial {
            session,
            subject,
            action,
            key,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_first_denial_names_session_subject_action_and_key() {
        let d = Denial::parse("8f1e0c on plant-x is unauthorized to Query on ilc/axis/y/trial");
        assert_eq!(
            d,
            Some(Denial {
                session: "8f1e0c",
                subject: "plant-x",
                action: "Query",
                key: "ilc/axis/y/trial",
            })
        );
    }

    #[test]
    fn allowed_and_cached_decisions_are_not_denials() {
        assert_eq!(
            Denial::parse("8f1e0c on plant-x is authorized to Query on ilc/axis/x/trial"),
            None
        );
        assert_eq!(
            Denial::parse(
                "Using cached result: 8f1e0c is unauthorized to Query on ilc/axis/y/trial"
            ),
            None
        );
    }
}
