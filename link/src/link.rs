//! An open Zenoh session bound to one namespace, with request/reply in ILC messages.

use std::collections::HashMap;
use std::net::TcpListener;
use std::sync::{Mutex, MutexGuard};
use std::time::Duration;

use ilc_proto::{codec, Keys, Message};
use zenoh::qos::CongestionControl;
use zenoh::query::{ConsolidationMode, QueryTarget};
use zenoh::Wait;

use crate::config::{Exposure, LinkConfig, Mode};
use crate::error::{Error, Unanswered};
use crate::handler::QuietFifo;
use crate::owner::Owners;
use crate::tokens;

/// A query that Zenoh closes, unanswered, within this fraction of the timeout was finished
/// by a router rather than timed out: see [`Error::Denied`]. Denials come back in
/// milliseconds; Zenoh's own timeout closes the channel at the full timeout.
const DENIED_FRACTION: u32 = 2;

/// How long [`Link::request`] looks for a server's liveliness token before calling a
/// query closed unanswered a denial.
const SERVER_CHECK: Duration = Duration::from_secs(1);

pub struct Link {
    session: zenoh::Session,
    keys: Keys,
    config: LinkConfig,
    /// The owner tokens last seen per axis, for [`Link::request_from_owner`].
    owners: Mutex<HashMap<String, Owners>>,
}

impl Link {
    /// Opens the session. Multicast scouting is always off and gossip is off unless a Zenoh
    /// file turns it on, so peers only meet through the endpoints given. A client that
    /// reaches none of its endpoints within `timeout` fails with [`Error::Open`].
    pub async fn open(mut config: LinkConfig) -> Result<Link, Error> {
        let keys = Keys::new(&config.namespace).map_err(|e| Error::Config(e.to_string()))?;
        config.listen = config
            .listen
            .iter()
            .map(|e| with_free_port(e))
            .collect::<Result<_, _>>()?;
        let zenoh_config = zenoh_config(&config)?;
        check_exposure(&zenoh_config, config.exposure)?;
        // The file's or `--cfg`'s own endpoints, so that `locators` and errors name them.
        if config.listen.is_empty() || !config.cfg.is_empty() {
            config.listen = crate::security::endpoints_in_use(&zenoh_config, "listen/endpoints");
        }
        if config.connect.is_empty() || !config.cfg.is_empty() {
            config.connect = crate::security::endpoints_in_use(&zenoh_config, "connect/endpoints");
        }
        tracing::debug!(mode = config.mode.as_str(), connect = ?config.connect, listen = ?config.listen, "opening zenoh session");
        if config.mode == Mode::Client {
            if let Some(reason) = crate::reach::all_refused(&config.connect).await {
                return Err(Error::Open {
                    mode: config.mode.as_str(),
                    connect: config.connect.clone(),
                    listen: config.listen.clone(),
                    reason,
                });
            }
        }
        let session = zenoh::open(zenoh_config).await.map_err(|e| Error::Open {
            mode: config.mode.as_str(),
            connect: config.connect.clone(),
            listen: config.listen.clone(),
            reason: crate::error::zenoh_reason(e),
        })?;
        Ok(Link {
            session,
            keys,
            config,
            owners: Mutex::default(),
        })
    }

    pub fn session(&self) -> &zenoh::Session {
        &self.session
    }

    pub fn keys(&self) -> &Keys {
        &self.keys
    }

    pub fn config(&self) -> &LinkConfig {
        &self.config
    }

    /// Where this session listens, with any port 0 already replaced by the real port.
    ///
    /// Zenoh only reports its locators through an unstable API, so [`Link::open`] picks the
    /// free port itself (bind to port 0, read it back, release it) before handing the
    /// endpoint to Zenoh; the window in between is the usual free-port race.
    pub fn locators(&self) -> Vec<String> {
        self.config.listen.clone()
    }

    /// Sends `msg` to the queryable on `key` and decodes the first reply. An `ErrorReply`
    /// comes back as [`Error::Refused`].
    pub async fn request(&self, key: &str, msg: &Message) -> Result<Message, Error> {
        self.first_reply(key, msg, None).await
    }

    /// [`request`](Self::request) on one of `axis`'s keys, taking only a reply from the
    /// session that holds the axis's owner token (see [`crate::owner`]): any other reply is
    /// logged and dropped while the owner's may still come, and if none does the request
    /// fails with [`Error::NotOwner`].
    pub async fn request_from_owner(
        &self,
        axis: &str,
        key: &str,
        msg: &Message,
    ) -> Result<Message, Error> {
        self.first_reply(key, msg, Some(axis)).await
    }

    /// The first reply, of the owner of `owner_of` if given.
    ///
    /// A query closed unanswered at once, with the key's server visible, is sent once more
    /// before it is called a denial: a router's denial repeats, while a query sent in the
    /// moment a dropped link was being re-established (the route not yet back, the server's
    /// tokens already seen) is answered the second time.
    async fn first_reply(
        &self,
        key: &str,
        msg: &Message,
        owner_of: Option<&str>,
    ) -> Result<Message, Error> {
        let mut sent_again = false;
        loop {
            let sent = tokio::time::Instant::now();
            let closed = match self.attempt(key, msg, owner_of).await? {
                Attempt::Answered(reply) => return Ok(*reply),
                Attempt::Unanswered { closed } => closed,
            };
            let after = sent.elapsed();
            if !closed {
                return Err(self.no_reply(key, self.timed_out()));
            }
            let unanswered = Unanswered::Closed {
                after_ms: after.as_millis(),
            };
            if after >= self.config.timeout / DENIED_FRACTION {
                return Err(self.no_reply(key, unanswered));
            }
            // A router with no server behind it (one restarting, say) closes the query just
            // as fast; only with the key's server up is it a denial, and a plant retries a
            // no-reply but stops at a denial.
            if !self.server_visible(key).await {
                return Err(self.no_reply(key, unanswered));
            }
            if sent_again {
                return Err(Error::Denied {
                    key: key.to_string(),
                    after_ms: after.as_millis(),
                    timeout_ms: self.config.timeout.as_millis(),
                });
            }
            tracing::debug!(
                key,
                "query closed unanswered with its server visible: sending it once more"
            );
            sent_again = true;
        }
    }

    /// One query: its first reply (of the owner of `owner_of` if given), or how it ended
    /// without one.
    async fn attempt(
        &self,
        key: &str,
        msg: &Message,
        owner_of: Option<&str>,
    ) -> Result<Attempt, Error> {
        let sent = tokio::time::Instant::now();
        let replies = self.query(key, msg, QueryTarget::BestMatching).await?;
        let deadline = sent + self.config.timeout + tokens::GRACE;
        // Why the last reply not taken was not.
        let mut dropped: Option<String> = None;
        let closed = loop {
            let reply = match tokio::time::timeout_at(deadline, replies.recv_async()).await {
                Ok(Ok(reply)) => reply,
                // The channel closed: Zenoh finished the query without a reply.
                Ok(Err(_)) => break true,
                Err(_) => break false,
            };
            // Zenoh ends a query that timed out with an error reply of its own.
            if is_timeout(&reply) {
                break false;
            }
            let Some(axis) = owner_of else {
                return decode_reply(reply).map(|m| Attempt::Answered(Box::new(m)));
            };
            match self.admit(axis, &reply).await {
                Ok(()) => return decode_reply(reply).map(|m| Attempt::Answered(Box::new(m))),
                Err(reason) => {
                    tracing::warn!(axis, key, %reason, "dropping a reply that does not come from the axis's owner");
                    dropped = Some(reason);
                }
            }
        };
        match dropped {
            Some(reason) => Err(Error::NotOwner {
                key: key.to_string(),
                reason,
            }),
            None => Ok(Attempt::Unanswered { closed }),
        }
    }

    /// Whether `reply` to a request on `axis` may be taken: where the link can tell, only
    /// from the session the axis's owner token names. The owners are looked up again only
    /// when a reply comes from a session not seen owning the axis before.
    async fn admit(&self, axis: &str, reply: &zenoh::query::Reply) -> Result<(), String> {
        let Some(replier) = reply.replier_id() else {
            return Ok(());
        };
        let replier = replier.zid().to_string();
        let known = lock(&self.owners)
            .get(axis)
            .is_some_and(|o| o.sessions.contains(&replier));
        if known {
            return Ok(());
        }
        let owners = self.owners_now(axis).await;
        let verdict = owners.admit(axis, &replier);
        lock(&self.owners).insert(axis.to_string(), owners);
        verdict
    }

    /// The owner tokens of `axis` visible now; none if the liveliness query fails.
    async fn owners_now(&self, axis: &str) -> Owners {
        let timeout = self.config.timeout.min(SERVER_CHECK);
        // What a query that did not finish saw is still the best view there is.
        let Ok(read) = tokens::read(&self.session, &self.keys.owners_of(axis), timeout).await
        else {
            return Owners::default();
        };
        Owners::from_keys(&self.keys, axis, read.keys.iter().map(String::as_str))
    }

    /// Sends `msg` to every queryable matching `key` (a wildcard status key, say) and decodes
    /// every reply that arrives within the timeout. Any `ErrorReply` fails the whole call.
    pub async fn request_all(&self, key: &str, msg: &Message) -> Result<Vec<Message>, Error> {
        let replies = self.query(key, msg, QueryTarget::All).await?;
        let deadline = tokio::time::Instant::now() + self.config.timeout + tokens::GRACE;
        let mut out = Vec::new();
        while let Ok(Ok(reply)) = tokio::time::timeout_at(deadline, replies.recv_async()).await {
            out.push(decode_reply(reply)?);
        }
        Ok(out)
    }

    async fn query(
        &self,
        key: &str,
        msg: &Message,
        target: QueryTarget,
    ) -> Result<flume::Receiver<zenoh::query::Reply>, Error> {
        let payload = codec::encode(msg)?;
        let session = self.session.clone();
        let timeout = self.config.timeout;
        let owned_key = key.to_string();
        // With blocking congestion control Zenoh may block the calling thread until its queue
        // drains; keep that off the async workers, which may be serving the other end.
        tokio::task::spawn_blocking(move || {
            session
                .get(&owned_key)
                .payload(payload)
                .target(target)
                // Replies for distinct keys all count; the server sends one per axis.
                .consolidation(ConsolidationMode::None)
                // Zenoh's default drops messages when its queue is full; a request (and its
                // reply, which inherits this) must wait instead, or a burst loses replies.
                .congestion_control(CongestionControl::Block)
                .timeout(timeout)
                // `request` stops listening at the first reply.
                .with(QuietFifo)
                .wait()
        })
        .await
        .map_err(|e| Error::zenoh(format!("query {key}"), e))?
        .map_err(|e| Error::zenoh(format!("query {key}"), e))
    }

    /// Whether the server of `key` is visible: for a per-axis key the owner token of its
    /// axis, for any other key some server's liveliness token. A server declares either only
    /// once it answers the keys it stands for; with several servers on one namespace, the
    /// others say nothing about an axis one of them serves, so only its owner's token tells
    /// a denial from a server that is down.
    async fn server_visible(&self, key: &str) -> bool {
        let wanted = match self.keys.axis_of(key) {
            Some(axis) => self.keys.owners_of(axis),
            None => self.keys.server_tokens(),
        };
        let timeout = self.config.timeout.min(SERVER_CHECK);
        tokens::any(&self.session, &wanted, timeout)
            .await
            .unwrap_or(false)
    }

    fn timed_out(&self) -> Unanswered {
        Unanswered::TimedOut {
            timeout_ms: self.config.timeout.as_millis(),
        }
    }

    fn no_reply(&self, key: &str, ended: Unanswered) -> Error {
        let endpoints = if self.config.connect.is_empty() {
            self.config.listen.clone()
        } else {
            self.config.connect.clone()
        };
        Error::NoReply {
            key: key.to_string(),
            endpoints,
            ended,
        }
    }

    /// Closes the session, undeclaring everything declared on it.
    pub async fn close(self) -> Result<(), Error> {
        self.session
            .close()
            .await
            .map_err(|e| Error::zenoh("close the session", e))
    }
}

/// How one query ended.
enum Attempt {
    Answered(Box<Message>),
    /// No reply taken; `closed` when Zenoh closed the query rather than it timing out.
    Unanswered {
        closed: bool,
    },
}

fn lock<T>(m: &Mutex<T>) -> MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

/// Refuses, or warns about, the endpoints beyond loopback that nobody authenticates on.
fn check_exposure(z: &zenoh::Config, exposure: Exposure) -> Result<(), Error> {
    let open = crate::security::unauthenticated(z);
    let Some(first) = open.first() else {
        return Ok(());
    };
    match exposure {
        Exposure::Unchecked => Ok(()),
        Exposure::Refused { setting } => Err(Error::Unauthenticated {
            endpoints: open
                .iter()
                .map(|e| e.describe())
                .collect::<Vec<_>>()
                .join(", "),
            risk: first.risk(),
            setting,
        }),
        Exposure::Allowed => {
            for e in &open {
                tracing::warn!(
                    "{} without authentication (allow_unauthenticated is set): {}",
                    e.describe(),
                    e.risk()
                );
            }
            Ok(())
        }
    }
}

/// The error reply Zenoh makes itself when a query's timeout passes.
fn is_timeout(reply: &zenoh::query::Reply) -> bool {
    reply
        .result()
        .err()
        .is_some_and(|e| e.payload().to_bytes().as_ref() == b"Timeout")
}

fn decode_reply(reply: zenoh::query::Reply) -> Result<Message, Error> {
    match reply.into_result() {
        Ok(sample) => match codec::decode(&sample.payload().to_bytes())? {
            Message::ErrorReply(e) => Err(Error::Refused {
                code: e.code,
                message: e.message,
            }),
            msg => Ok(msg),
        },
        Err(err) => Err(Error::Zenoh {
            what: "answer the query".into(),
            reason: String::from_utf8_lossy(&err.payload().to_bytes()).into_owned(),
        }),
    }
}

/// Builds the Zenoh configuration: the file if any, then our fields on top.
fn zenoh_config(config: &LinkConfig) -> Result<zenoh::Config, Error> {
    let mut z = match &config.zenoh_config {
        Some(path) => zenoh::Config::from_file(path).map_err(|e| Error::ZenohFile {
            path: path.display().to_string(),
            reason: crate::error::zenoh_reason(e),
        })?,
        None => {
            let mut z = zenoh::Config::default();
            insert(&mut z, "scouting/gossip/enabled", "false")?;
            z
        }
    };
    insert(&mut z, "scouting/multicast/enabled", "false")?;
    let file_sets_mode =
        config.zenoh_config.is_some() && z.get_json("mode").ok().as_deref() != Some("\"peer\"");
    // A file's own mode stands unless the caller asked for client (or router) mode.
    if !file_sets_mode || config.mode != Mode::Peer {
        insert(&mut z, "mode", &json(config.mode.as_str()))?;
    }
    if !config.connect.is_empty() {
        insert(&mut z, "connect/endpoints", &json_list(&config.connect))?;
    }
    if !config.listen.is_empty() {
        insert(&mut z, "listen/endpoints", &json_list(&config.listen))?;
    } else if config.zenoh_config.is_none() {
        // Zenoh's default peer listens on every interface; we listen only where told to.
        insert(&mut z, "listen/endpoints", "[]")?;
    }
    if config.mode == Mode::Client {
        // Keep trying the endpoints for one request timeout, then fail instead of hanging.
        let ms = config.timeout.as_millis().to_string();
        insert(&mut z, "connect/timeout_ms", &ms)?;
        insert(&mut z, "connect/exit_on_failure", "true")?;
    }
    crate::transport::apply(&mut z)?;
    for (key, value) in &config.cfg {
        z.insert_json5(key, value)
            .map_err(|e| Error::Config(format!("--cfg {key}:{value}: {e}")))?;
    }
    crate::security::check(&z)?;
    Ok(z)
}

fn insert(z: &mut zenoh::Config, key: &str, value: &str) -> Result<(), Error> {
    z.insert_json5(key, value)
        .map_err(|e| Error::Config(format!("zenoh `{key}` = {value}: {e}")))
}

fn json(s: &str) -> String {
    format!("{s:?}")
}

fn json_list(items: &[String]) -> String {
    let items: Vec<String> = items.iter().map(|s| json(s)).collect();
    format!("[{}]", items.join(","))
}

/// `tcp/HOST:0` or `tls/HOST:0` (optionally followed by `#…` options) with 0 replaced by a port that is free
/// now; any other endpoint unchanged.
fn with_free_port(endpoint: &str) -> Result<String, Error> {
    let (address, options) = match endpoint.split_once('#') {
        Some((a, o)) => (a, Some(o)),
        None => (endpoint, None),
    };
    let Some((protocol @ ("tcp" | "tls"), socket)) = address.split_once('/') else {
        return Ok(endpoint.to_string());
    };
    let Some((host, "0")) = socket.rsplit_once(':') else {
        return Ok(endpoint.to_string());
    };
    let port = TcpListener::bind((host.trim_matches(['[', ']']), 0))
        .and_then(|l| l.local_addr())
        .map_err(|e| Error::Config(format!("cannot find a free port for {endpoint}: {e}")))?
        .port();
    let mut out = format!("{protocol}/{host}:{port}");
    if let Some(options) = options {
        out.push('#');
        out.push_str(options);
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn port_zero_becomes_a_real_port() {
        let e = with_free_port("tcp/127.0.0.1:0").unwrap();
        let port: u16 = e.strip_prefix("tcp/127.0.0.1:").unwrap().parse().unwrap();
        assert_ne!(port, 0);
        let e = with_free_port("tcp/[::1]:0#iface=lo").unwrap();
        assert!(
            e.starts_with("tcp/[::1]:") && e.ends_with("#iface=lo"),
            "{e}"
        );
        assert!(!e.contains(":0#"), "{e}");
        assert_eq!(
            with_free_port("tcp/127.0.0.1:7447").unwrap(),
            "tcp/127.0.0.1:7447"
        );
        assert!(!with_free_port("tls/localhost:0").unwrap().ends_with(":0"));
    }

    #[test]
    fn cfg_settings_go_in_last_and_a_bad_one_is_named() {
        let config = LinkConfig {
            mode: Mode::Client,
            connect: vec!["tcp/127.0.0.1:9".into()],
            cfg: vec![
                ("transport/unicast/max_links".into(), "2".into()),
                ("connect/endpoints".into(), r#"["tcp/127.0.0.1:10"]"#.into()),
            ],
            ..LinkConfig::default()
        };
        let z = zenoh_config(&config).unwrap();
        assert_eq!(z.get_json("transport/unicast/max_links").unwrap(), "2");
        assert_eq!(
            z.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:10\"]",
            "--cfg goes in after the fields"
        );
        for (key, value, named) in [
            (
                "transport/unicast/max_linkz",
                "2",
                "--cfg transport/unicast/max_linkz:2: ",
            ),
            (
                "transport/unicast/max_links",
                "\"two\"",
                "--cfg transport/unicast/max_links:\"two\": ",
            ),
        ] {
            let config = LinkConfig {
                cfg: vec![(key.into(), value.into())],
                ..LinkConfig::default()
            };
            let err = zenoh_config(&config).unwrap_err().to_string();
            assert!(
                err.starts_with(&format!("invalid link configuration: {named}")),
                "{err}"
            );
        }
    }

    #[test]
    fn config_turns_scouting_off_and_sets_endpoints() {
        let config = LinkConfig {
            mode: Mode::Client,
            connect: vec!["tcp/127.0.0.1:9".into()],
            ..LinkConfig::default()
        };
        let z = zenoh_config(&config).unwrap();
        assert_eq!(z.get_json("scouting/multicast/enabled").unwrap(), "false");
        assert_eq!(z.get_json("scouting/gossip/enabled").unwrap(), "false");
        assert_eq!(z.get_json("mode").unwrap(), "\"client\"");
        assert_eq!(
            z.get_json("connect/endpoints").unwrap(),
            "[\"tcp/127.0.0.1:9\"]"
        );
    }

    #[test]
    fn an_exposed_endpoint_is_refused_naming_it_and_the_setting_unless_allowed() {
        let config = LinkConfig {
            mode: Mode::Peer,
            listen: vec!["tcp/0.0.0.0:7447".into()],
            connect: vec!["tcp/127.0.0.1:7448".into()],
            ..LinkConfig::default()
        };
        let z = zenoh_config(&config).unwrap();
        let setting = "--allow-unauthenticated";
        let err = check_exposure(&z, Exposure::Refused { setting })
            .unwrap_err()
            .to_string();
        assert!(
            err.starts_with("listens on tcp/0.0.0.0:7447 without authentication: anyone who reaches the port may drive or answer the axes.")
                && err.ends_with("accept the risk with --allow-unauthenticated")
                && !err.contains("7448"),
            "{err}"
        );
        check_exposure(&z, Exposure::Allowed).unwrap();
        check_exposure(&z, Exposure::Unchecked).unwrap();
        let loopback = LinkConfig::listener("tcp/127.0.0.1:7447");
        check_exposure(
            &zenoh_config(&loopback).unwrap(),
            Exposure::Refused { setting },
        )
        .unwrap();
    }
}
