//! The one tracing setup of every binary: logs to stderr, filtered by `RUST_LOG`.

use std::ffi::OsString;
use std::io::IsTerminal;

use tracing::Level;
use tracing_subscriber::layer::SubscriberExt;
use tracing_subscriber::util::SubscriberInitExt;
use tracing_subscriber::{EnvFilter, Layer};

use crate::denials::Denials;

/// Zenoh logs a routine "Gossip is disabled" warning at every peer start; at error level by
/// default, a zenoh line in the log always means trouble.
const ZENOH_DEFAULT: &str = "zenoh=error";

/// Zenoh 1.10 false alarms, off even under `RUST_LOG` unless it names their target.
///
/// `Unknown token`: when a liveliness token goes away, the router tells every client session
/// with a matching liveliness subscriber, also those that subscribed after the token appeared
/// and so never got its declaration (the session holding the token included); to those it
/// sends a one-off undeclaration by key with token id 0. The client session's routing
/// (`hat/client/token.rs`) finds no token 0, logs this ERROR, and then undeclares by the key
/// anyway, so nothing is lost. An `ilc-client watch` started while plants run prints it once
/// for every plant that stops later.
///
/// The same ERROR at a peer or router that enforces access control (`hat/peer`,
/// `hat/broker`): a session whose token declaration was denied undeclares it later, and the
/// enforcer, which never registered it, finds nothing to remove. The denial itself is logged
/// at INFO ([`crate::denials`]). These are those modules' only ERROR lines.
const ZENOH_FALSE_ALARMS: &str = "zenoh::net::routing::hat::client::token=off,\
                                  zenoh::net::routing::hat::peer::token=off,\
                                  zenoh::net::routing::hat::broker::token=off";

/// Installs the global subscriber for a binary: `RUST_LOG` if it parses, otherwise
/// `default_level` with zenoh at error level; ANSI colours only when stderr is a terminal
/// (and `NO_COLOR` is not set), so piped or redirected logs stay plain text.
///
/// Access-control denials are logged at INFO ([`crate::denials`]). A closed stdout ends the
/// binary quietly ([`crate::pipe`]).
///
/// Panics if a global subscriber is already installed (call it once, first thing in `main`).
pub fn init(default_level: Level) {
    crate::pipe::quiet_on_closed_stdout();
    let log = tracing_subscriber::fmt::layer()
        .with_writer(std::io::stderr)
        .with_ansi(use_ansi(
            std::io::stderr().is_terminal(),
            std::env::var_os("NO_COLOR"),
        ))
        .with_filter(filter(
            default_level,
            std::env::var("RUST_LOG").ok().as_deref(),
        ));
    tracing_subscriber::registry()
        .with(log)
        .with(Denials::default().with_filter(Denials::filter()))
        .init();
}

/// The false alarms go first so that a `RUST_LOG` directive for the same target replaces
/// them; an unparsable `RUST_LOG` falls back to the default, as it always has.
fn filter(default_level: Level, rust_log: Option<&str>) -> EnvFilter {
    rust_log
        .and_then(|env| {
            EnvFilter::builder()
                .parse(format!("{ZENOH_FALSE_ALARMS},{env}"))
                .ok()
        })
        .unwrap_or_else(|| {
            let level = default_level.as_str().to_ascii_lowercase();
            EnvFilter::new(format!("{level},{ZENOH_DEFAULT},{ZENOH_FALSE_ALARMS}"))
        })
}

fn use_ansi(stderr_is_terminal: bool, no_color: Option<OsString>) -> bool {
    stderr_is_terminal && no_color.is_none_or(|v| v.is_empty())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn directives(filter: EnvFilter) -> Vec<String> {
        let mut d: Vec<String> = filter.to_string().split(',').map(str::to_string).collect();
        d.sort();
        d
    }

    #[test]
    fn the_default_keeps_zenoh_at_error_and_its_false_alarm_off() {
        assert_eq!(
            directives(filter(Level::WARN, None)),
            [
                "warn",
                "zenoh::net::routing::hat::broker::token=off",
                "zenoh::net::routing::hat::client::token=off",
                "zenoh::net::routing::hat::peer::token=off",
                "zenoh=error"
            ]
        );
        // A RUST_LOG that does not parse is ignored, not half applied.
        assert_eq!(
            directives(filter(Level::INFO, Some("info,zenoh=loud"))),
            [
                "info",
                "zenoh::net::routing::hat::broker::token=off",
                "zenoh::net::routing::hat::client::token=off",
                "zenoh::net::routing::hat::peer::token=off",
                "zenoh=error"
            ]
        );
    }

    #[test]
    fn rust_log_wins_except_for_the_false_alarm_unless_it_names_it() {
        assert_eq!(
            directives(filter(Level::INFO, Some("debug"))),
            [
                "debug",
                "zenoh::net::routing::hat::broker::token=off",
                "zenoh::net::routing::hat::client::token=off",
                "zenoh::net::routing::hat::peer::token=off"
            ]
        );
        assert_eq!(
            directives(filter(
                Level::INFO,
                Some("info,zenoh::net::routing::hat::client::token=error")
            )),
            [
                "info",
                "zenoh::net::routing::hat::broker::token=off",
                "zenoh::net::routing::hat::client::token=error",
                "zenoh::net::routing::hat::peer::token=off"
            ]
        );
    }

    #[test]
    fn colours_only_on_a_terminal_without_no_color() {
        assert!(use_ansi(true, None));
        assert!(use_ansi(true, Some("".into())));
        assert!(!use_ansi(true, Some("1".into())));
        assert!(!use_ansi(false, None));
    }
}
