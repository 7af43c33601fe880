//! Start-up checks of the security settings in a Zenoh configuration.
//!
//! Zenoh ignores what its build cannot do: a `usrpwd` block without `auth_usrpwd`, a `pubkey`
//! block without `auth_pubkey`, TLS files when no endpoint is `tls/`. A lab that meant to turn
//! security on would then run without it and never know. This build has `transport_tcp`,
//! `transport_tls` and `auth_usrpwd`; anything else security-related is refused here, naming
//! the setting, before the session opens.
//!
//! [`unauthenticated`] finds the endpoints a server or router would open beyond loopback with
//! nobody proving who they are: there, anyone who reaches the port may drive or answer the
//! axes, so [`Link::open`](crate::Link::open) refuses them unless allowed
//! ([`Exposure`](crate::Exposure)).

use std::net::IpAddr;

use serde_json::Value;

use crate::error::Error;

/// Link protocols this build can open.
pub const PROTOCOLS: &[&str] = &["tcp", "tls"];

/// Authentication methods this build can honour, under `transport/auth`.
pub const AUTH_METHODS: &[&str] = &["usrpwd"];

/// Checks `z` (after our own fields are applied) and names the first setting this build
/// cannot honour.
pub fn check(z: &zenoh::Config) -> Result<(), Error> {
    let endpoints: Vec<String> = ["listen/endpoints", "connect/endpoints"]
        .iter()
        .flat_map(|key| endpoints(z, key))
        .collect();
    for endpoint in &endpoints {
        let protocol = endpoint.split_once('/').map_or(endpoint.as_str(), |p| p.0);
        if !PROTOCOLS.contains(&protocol) {
            return Err(unsupported(
                format!("endpoint {endpoint}"),
                format!(
                    "this build has no `{protocol}/` transport (it has {})",
                    PROTOCOLS.join(", ")
                ),
            ));
        }
    }

    if let Value::Object(methods) = get(z, "transport/auth") {
        for (method, settings) in methods {
            let set = is_set(&settings);
            if !AUTH_METHODS.contains(&method.as_str()) && set {
                return Err(unsupported(
                    format!("transport/auth/{method}"),
                    format!(
                        "this build authenticates only with {}",
                        AUTH_METHODS.join(", ")
                    ),
                ));
            }
        }
    }

    let tls = get(z, "transport/link/tls");
    if is_set(&tls) && !endpoints.iter().any(|e| e.starts_with("tls/")) {
        let first = first_set(&tls).unwrap_or_default();
        return Err(unsupported(
            format!("transport/link/tls/{first}"),
            "no listen or connect endpoint is tls/, so the TLS settings would not apply".into(),
        ));
    }
    Ok(())
}

/// Which way an [`Unauthenticated`] endpoint faces.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Direction {
    Listen,
    Connect,
}

/// An endpoint beyond loopback that nobody has to authenticate on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Unauthenticated {
    pub direction: Direction,
    pub endpoint: String,
}

impl Unauthenticated {
    /// "listens on tcp/0.0.0.0:7447", "connects to tcp/line1:7447".
    pub fn describe(&self) -> String {
        match self.direction {
            Direction::Listen => format!("listens on {}", self.endpoint),
            Direction::Connect => format!("connects to {}", self.endpoint),
        }
    }

    /// Who may then drive or answer the axes.
    pub fn risk(&self) -> &'static str {
        match self.direction {
            Direction::Listen => "anyone who reaches the port may drive or answer the axes",
            Direction::Connect => "whoever answers at that address may drive or answer the axes",
        }
    }
}

/// The endpoints of `z`'s own mode that reach beyond loopback without authentication.
///
/// Authenticated means: mutual TLS (`enable_mtls`) on a `tls/` endpoint, or usrpwd, which
/// checks those who connect against a `dictionary_file` and connects with a `user` and
/// `password`. Loopback is `localhost`, 127.0.0.0/8 and ::1; every other host, `0.0.0.0`
/// and `[::]` included, is not. Zenoh's default listener of a peer or router (`tcp/[::]`)
/// counts when no endpoint is given.
pub fn unauthenticated(z: &zenoh::Config) -> Vec<Unauthenticated> {
    let mtls = get(z, "transport/link/tls/enable_mtls") == Value::Bool(true);
    let text = |key: &str| get(z, key).as_str().is_some_and(|s| !s.is_empty());
    let checks_who_connects = text("transport/auth/usrpwd/dictionary_file");
    let proves_itself =
        text("transport/auth/usrpwd/user") && text("transport/auth/usrpwd/password");
    let mut out = Vec::new();
    for (direction, key, usrpwd) in [
        (Direction::Listen, "listen/endpoints", checks_who_connects),
        (Direction::Connect, "connect/endpoints", proves_itself),
    ] {
        for endpoint in endpoints_in_use(z, key) {
            let authenticated = usrpwd || (mtls && endpoint.starts_with("tls/"));
            if !(authenticated || is_loopback(&endpoint)) {
                out.push(Unauthenticated {
                    direction,
                    endpoint,
                });
            }
        }
    }
    out
}

/// Whether `endpoint` (`PROTOCOL/HOST:PORT`, maybe with `?metadata` or `#config`) names a
/// loopback host.
pub fn is_loopback(endpoint: &str) -> bool {
    let address = endpoint.split(['?', '#']).next().unwrap_or(endpoint);
    let Some((host, _port)) = address
        .split_once('/')
        .and_then(|(_, socket)| socket.rsplit_once(':'))
    else {
        return false;
    };
    let host = host.trim_start_matches('[').trim_end_matches(']');
    host.eq_ignore_ascii_case("localhost")
        || host
            .parse::<IpAddr>()
            .is_ok_and(|ip| ip.to_canonical().is_loopback())
}

/// `z`'s mode: `peer`, `client` or `router` (Zenoh's default is peer).
fn mode(z: &zenoh::Config) -> String {
    get(z, "mode").as_str().unwrap_or("peer").to_string()
}

/// The endpoints under `key` that `mode` uses: a list, or the mode's own entry of a per-mode
/// map.
fn endpoints_of_mode(z: &zenoh::Config, key: &str, mode: &str) -> Vec<String> {
    match get(z, key) {
        Value::Object(per_mode) => per_mode.get(mode).map(endpoint_list).unwrap_or_default(),
        other => endpoint_list(&other),
    }
}

fn unsupported(setting: String, reason: String) -> Error {
    Error::Unsupported { setting, reason }
}

/// The endpoints under `key` (`listen/endpoints` or `connect/endpoints`), of every mode.
pub(crate) fn endpoints(z: &zenoh::Config, key: &str) -> Vec<String> {
    endpoint_list(&get(z, key))
}

/// The endpoints under `key` that `z`'s own mode opens.
pub(crate) fn endpoints_in_use(z: &zenoh::Config, key: &str) -> Vec<String> {
    endpoints_of_mode(z, key, &mode(z))
}

fn get(z: &zenoh::Config, key: &str) -> Value {
    z.get_json(key)
        .ok()
        .and_then(|s| serde_json::from_str(&s).ok())
        .unwrap_or(Value::Null)
}

/// Endpoints are a list, or per mode `{ router: [...], peer: [...], client: [...] }`.
fn endpoint_list(v: &Value) -> Vec<String> {
    match v {
        Value::Array(items) => items
            .iter()
            .filter_map(|i| i.as_str().map(str::to_string))
            .collect(),
        Value::Object(per_mode) => per_mode.values().flat_map(endpoint_list).collect(),
        _ => Vec::new(),
    }
}

/// A setting is in use when anything under it is other than null or false: Zenoh's defaults
/// for the auth and TLS blocks are all null (`enable_mtls`, `verify_name_on_connect` and
/// `close_link_on_expiration` included).
fn is_set(v: &Value) -> bool {
    match v {
        Value::Null | Value::Bool(false) => false,
        Value::Object(fields) => fields.values().any(is_set),
        Value::Array(items) => !items.is_empty(),
        _ => true,
    }
}

fn first_set(v: &Value) -> Option<String> {
    match v {
        Value::Object(fields) => fields.iter().find(|f| is_set(f.1)).map(|f| f.0.clone()),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(json5: &str) -> zenoh::Config {
        zenoh::Config::from_json5(json5).unwrap()
    }

    fn refused(json5: &str) -> String {
        match check(&config(json5)) {
            Err(e @ Error::Unsupported { .. }) => e.to_string(),
            other => panic!("expected Unsupported for {json5}, got {other:?}"),
        }
    }

    #[test]
    fn tcp_tls_and_usrpwd_pass() {
        check(&config(
            r#"{ listen: { endpoints: ["tcp/127.0.0.1:7447"] } }"#,
        ))
        .unwrap();
        check(&config(
            r#"{ connect: { endpoints: ["tls/localhost:7447"] },
                 transport: { link: { tls: { root_ca_certificate: "ca.pem" } },
                              auth: { usrpwd: { user: "ops", password: "pw" } } } }"#,
        ))
        .unwrap();
        check(&zenoh::Config::default()).unwrap();
    }

    #[test]
    fn an_endpoint_this_build_cannot_open_is_named() {
        let e = refused(r#"{ connect: { endpoints: ["quic/127.0.0.1:7447"] } }"#);
        assert!(
            e.contains("quic/127.0.0.1:7447") && e.contains("no `quic/`"),
            "{e}"
        );
        let e = refused(r#"{ listen: { endpoints: { peer: ["udp/127.0.0.1:7447"] } } }"#);
        assert!(e.contains("udp/127.0.0.1:7447"), "{e}");
    }

    #[test]
    fn an_auth_method_this_build_lacks_is_named() {
        let e = refused(
            r#"{ transport: { auth: { pubkey: { public_key_file: "k.pem", private_key_file: "k" } } } }"#,
        );
        assert!(e.contains("transport/auth/pubkey"), "{e}");
    }

    #[test]
    fn an_unknown_auth_method_is_refused_when_the_file_loads() {
        let err =
            zenoh::Config::from_json5(r#"{ transport: { auth: { kerberos: { user: "a" } } } }"#)
                .unwrap_err();
        assert!(err.to_string().contains("kerberos"), "{err}");
    }

    #[test]
    fn tls_settings_without_a_tls_endpoint_are_refused() {
        let e = refused(
            r#"{ listen: { endpoints: ["tcp/127.0.0.1:7447"] },
                 transport: { link: { tls: { enable_mtls: true } } } }"#,
        );
        assert!(e.contains("transport/link/tls/enable_mtls"), "{e}");
    }

    fn open(json5: &str) -> Vec<String> {
        unauthenticated(&config(json5))
            .iter()
            .map(Unauthenticated::describe)
            .collect()
    }

    #[test]
    fn loopback_is_localhost_127_8_and_1() {
        for e in [
            "tcp/127.0.0.1:7447",
            "tcp/127.8.9.1:1",
            "tls/localhost:7447",
            "tcp/LOCALHOST:7447",
            "tcp/[::1]:7447#iface=lo",
            "tcp/[::ffff:127.0.0.1]:1",
            "tls/127.0.0.1:7447?prio=1",
        ] {
            assert!(is_loopback(e), "{e}");
        }
        for e in [
            "tcp/0.0.0.0:7447",
            "tcp/[::]:0",
            "tcp/10.0.0.2:7447",
            "tcp/line1:7447",
            "tcp/localhost.example:7447",
            "tcp/127.0.0.1",
            "garbage",
        ] {
            assert!(!is_loopback(e), "{e}");
        }
    }

    #[test]
    fn endpoints_beyond_loopback_without_authentication_are_found() {
        assert_eq!(
            open(
                r#"{ mode: "router", listen: { endpoints: ["tcp/0.0.0.0:7447", "tcp/127.0.0.1:7448"] },
                     connect: { endpoints: ["tcp/line1:7447"] } }"#
            ),
            ["listens on tcp/0.0.0.0:7447", "connects to tcp/line1:7447"]
        );
        // Zenoh's own default listener of a peer is every interface.
        assert_eq!(
            open(r#"{ mode: "peer" }"#),
            ["listens on tcp/[::]:0"],
            "a peer with no listen endpoints"
        );
        // ... but a client's is nothing.
        assert!(
            open(r#"{ mode: "client", connect: { endpoints: ["tcp/127.0.0.1:1"] } }"#).is_empty()
        );
        // TLS without client certificates lets anyone in.
        assert_eq!(
            open(
                r#"{ listen: { endpoints: ["tls/0.0.0.0:7447"] },
                     transport: { link: { tls: { listen_certificate: "s.pem" } } } }"#
            ),
            ["listens on tls/0.0.0.0:7447"]
        );
        // A password to connect with does not check those who connect.
        assert_eq!(
            open(
                r#"{ listen: { endpoints: ["tcp/0.0.0.0:7447"] },
                     transport: { auth: { usrpwd: { user: "a", password: "b" } } } }"#
            ),
            ["listens on tcp/0.0.0.0:7447"]
        );
    }

    #[test]
    fn mtls_or_usrpwd_authenticates() {
        assert!(open(
            r#"{ mode: "router", listen: { endpoints: ["tls/0.0.0.0:7447"] },
                 connect: { endpoints: ["tls/line1:7447"] },
                 transport: { link: { tls: { enable_mtls: true } } } }"#
        )
        .is_empty());
        assert!(open(
            r#"{ listen: { endpoints: ["tcp/0.0.0.0:7447"] },
                 transport: { auth: { usrpwd: { dictionary_file: "users.txt" } } } }"#
        )
        .is_empty());
        assert!(open(
            r#"{ mode: "client", connect: { endpoints: ["tcp/line1:7447"] },
                 transport: { auth: { usrpwd: { user: "a", password: "b" } } } }"#
        )
        .is_empty());
        // mTLS covers tls/ endpoints only.
        assert_eq!(
            open(
                r#"{ listen: { endpoints: ["tls/0.0.0.0:7447", "tcp/0.0.0.0:7448"] },
                     transport: { link: { tls: { enable_mtls: true } } } }"#
            ),
            ["listens on tcp/0.0.0.0:7448"]
        );
    }
}
