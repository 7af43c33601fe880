//! Start-up checks of the security settings in a Zenoh configuration.
//!
//! Zenoh ignores what its build cannot do: a `usrpwd` block without `auth_usrpwd`, a `pubkey`
//! block without `auth_pubkey`, TLS files when no endpoint is `tls/`. A lab that meant to turn
//! security on would then run without it and never know. This build has `transport_tcp`,
//! `transport_tls` and `auth_usrpwd`; anything else security-related is refused here, naming
//! the setting, before the session opens.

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

fn unsupported(setting: String, reason: String) -> Error {
    Error::Unsupported { setting, reason }
}

/// The endpoints under `key` (`listen/endpoints` or `connect/endpoints`), of every mode.
pub(crate) fn endpoints(z: &zenoh::Config, key: &str) -> Vec<String> {
    endpoint_list(&get(z, key))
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
}
