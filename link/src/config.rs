//! What a [`Link`](crate::Link) needs to know: namespace, Zenoh mode and endpoints, timeout.

use std::path::PathBuf;
use std::time::Duration;

use ilc_proto::DEFAULT_NAMESPACE;
use serde::{Deserialize, Serialize};

/// Per-request timeout when none is configured.
pub const DEFAULT_TIMEOUT: Duration = Duration::from_secs(5);

/// Zenoh session mode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "kebab-case")]
pub enum Mode {
    /// Talks to other peers directly; the server's usual mode.
    Peer,
    /// Connects to one peer or router and routes everything through it.
    Client,
    /// Routes for the peers and clients connected to it; only `ilc-router` opens one, so
    /// neither the `--mode` flag nor a server file offers it.
    #[value(skip)]
    #[serde(skip)]
    Router,
}

impl Mode {
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

#[derive(Debug, Clone, PartialEq)]
pub struct LinkConfig {
    /// First chunk(s) of every key, e.g. `ilc` or `lab2/ilc`.
    pub namespace: String,
    pub mode: Mode,
    /// Zenoh endpoints to connect to, e.g. `tcp/127.0.0.1:7447`.
    pub connect: Vec<String>,
    /// Zenoh endpoints to listen on; port 0 is replaced by a free port at open.
    pub listen: Vec<String>,
    /// Zenoh's own json5 configuration file, applied first; the fields above override it.
    pub zenoh_config: Option<PathBuf>,
    /// Zenoh settings as (key, json5 value), as zenoh's `--cfg KEY:VALUE`: inserted last,
    /// over the file and the fields above.
    pub cfg: Vec<(String, String)>,
    /// How long a request waits for its reply (and a client for its first connection).
    pub timeout: Duration,
    /// Whether the session may reach beyond loopback without authentication.
    pub exposure: Exposure,
}

/// What [`Link::open`](crate::Link::open) does with an endpoint that is not loopback and has
/// no authentication (see [`security::unauthenticated`](crate::security::unauthenticated)).
///
/// Only the processes that others obey check it, the server and the router: a peer that
/// reaches either may drive or answer the axes. Plants and clients only risk themselves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Exposure {
    /// Not checked: plants and clients.
    #[default]
    Unchecked,
    /// Refused before the session opens; `setting` names how to allow it.
    Refused { setting: &'static str },
    /// Opened, with a warning naming the endpoint and the risk.
    Allowed,
}

impl Default for LinkConfig {
    /// Namespace `ilc`, peer mode, no endpoints, 5 s timeout.
    fn default() -> Self {
        LinkConfig {
            namespace: DEFAULT_NAMESPACE.to_string(),
            mode: Mode::Peer,
            connect: Vec::new(),
            listen: Vec::new(),
            zenoh_config: None,
            cfg: Vec::new(),
            timeout: DEFAULT_TIMEOUT,
            exposure: Exposure::Unchecked,
        }
    }
}

impl LinkConfig {
    /// A client session connecting to `endpoint`.
    pub fn client(endpoint: impl Into<String>) -> Self {
        LinkConfig {
            mode: Mode::Client,
            connect: vec![endpoint.into()],
            ..LinkConfig::default()
        }
    }

    /// A peer session listening on `endpoint`.
    pub fn listener(endpoint: impl Into<String>) -> Self {
        LinkConfig {
            listen: vec![endpoint.into()],
            ..LinkConfig::default()
        }
    }
}
