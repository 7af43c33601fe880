//! `ilc-server certs`: a small CA for one lab, a certificate per subject, and Zenoh files that
//! turn on mutual TLS and access control by certificate common name.
//!
//! Zenoh matches an access-control subject by the common name of the peer's certificate, so
//! each plant, viewer and admin gets its own certificate with CN = its name; the file that
//! enforces the rules lists those names in the roles of the issue (plant: its own axis only;
//! viewer: read only; admin: the admin key too). Doing the same with openssl is a page of
//! flags a newcomer gets wrong, and a wrong CN fails as a silent denial.
//!
//! Two layouts. Without `--server`, one server listens and enforces the rules itself
//! (`server.json5`): whatever its session declares is its own, and every peer is a subject.
//! With `--server NAME…` the servers are clients of a router that enforces them
//! (`router.json5`), so the router must also tell the servers from everyone else: the
//! `server` role (CN = the server's name) alone may declare queryables and reply under the
//! namespace and hold owner and server tokens. A peer with any other certificate (a plant's)
//! can then neither answer a query (its queryable never reaches the router's tables, so no
//! query is routed to it, and a router takes replies only from the faces it sent the query
//! to) nor claim an axis (its tokens are dropped on the way in).
//!
//! A crate of its own, with its own error type: it is offline tooling, and its failures
//! (a bad subject name, a file that exists already) mean nothing on the wire, so neither they
//! nor rcgen belong to the server's runtime error and its wire codes.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{json, Value};

mod error;

pub use error::Error;

/// Common name of the server's own certificate (without `--server`).
pub const SERVER_NAME: &str = "ilc-server";

/// Common name of the router's certificate (with `--server`).
pub const ROUTER_NAME: &str = "ilc-router";

#[derive(Debug, Clone, clap::Args)]
pub struct CertsArgs {
    /// Directory to write into (created if missing; existing files are never overwritten)
    #[arg(long, value_name = "DIR")]
    pub out: PathBuf,
    /// Plants, by axis id: each may report trials on its own axis only
    #[arg(long, value_name = "AXIS", value_delimiter = ',')]
    pub plant: Vec<String>,
    /// Viewers: status, history, export, progress; nothing that changes state
    #[arg(long, value_name = "NAME", value_delimiter = ',')]
    pub viewer: Vec<String>,
    /// Admins: what viewers may, and create, reset, hold and resume
    #[arg(long, value_name = "NAME", value_delimiter = ',')]
    pub admin: Vec<String>,
    /// Servers behind a router, by name (each runs with --name NAME): writes router.json5,
    /// which enforces the rules, and NAME.json5 per server instead of server.json5
    #[arg(long, value_name = "NAME", value_delimiter = ',')]
    pub server: Vec<String>,
    /// Where the server (or, with --server, the router) listens and the others connect; its
    /// certificate is for localhost, 127.0.0.1 and ::1 (and this host, if it names another)
    #[arg(long, value_name = "ENDPOINT", default_value = "tls/localhost:7447")]
    pub endpoint: String,
    /// Key namespace the access rules are written for
    #[arg(long, default_value = ilc_proto::DEFAULT_NAMESPACE)]
    pub namespace: String,
}

/// Who may do what: the names of each role.
#[derive(Debug, Clone, Default)]
pub struct Roles {
    pub plants: Vec<String>,
    pub viewers: Vec<String>,
    pub admins: Vec<String>,
    /// Servers behind a router; empty when the one server enforces the rules itself.
    pub servers: Vec<String>,
}

impl Roles {
    fn all(&self) -> impl Iterator<Item = &String> {
        self.plants
            .iter()
            .chain(&self.viewers)
            .chain(&self.admins)
            .chain(&self.servers)
    }

    /// Every name a valid axis id (so a plant's name is its axis) and no name twice.
    fn validate(&self) -> Result<(), Error> {
        let names: Vec<&String> = self.all().collect();
        if names.len() == self.servers.len() {
            return Err(Error::NoSubjects);
        }
        for (i, name) in names.iter().enumerate() {
            ilc_proto::validate_axis_id(name).map_err(|source| Error::SubjectName {
                name: name.to_string(),
                source,
            })?;
            if names[..i].contains(name) || [SERVER_NAME, ROUTER_NAME].contains(&name.as_str()) {
                return Err(Error::UsedTwice(name.to_string()));
            }
        }
        Ok(())
    }
}

/// How access-control subjects are recognised.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MatchBy {
    /// The common name of the peer's TLS certificate (mTLS).
    CertCommonName,
    /// The user of Zenoh's `usrpwd` authentication.
    Username,
}

/// The `access_control` block for `roles` in `namespace`: deny by default; anything of the
/// namespace may be delivered to a subject, and what comes in is what the rules allow:
/// everyone may see that a server is up and which server serves which axis (the tokens under
/// `<ns>/owner/`); each plant may query its own axis's trial key and its status key (for its
/// definition, `ConfigRequest`) and hold its own liveliness token; viewers and admins may
/// query status, history (runs included) and export, and subscribe to progress and plant
/// liveliness; admins may also query the admin key (create, reset, hold, resume). Servers
/// (behind a router) alone may declare queryables and reply under the namespace, hold owner
/// and server tokens and publish progress; they watch the plants' tokens as viewers do.
pub fn access_control(namespace: &str, roles: &Roles, by: MatchBy) -> Value {
    let ns = namespace;
    let all_messages = json!([
        "put",
        "delete",
        "declare_subscriber",
        "query",
        "declare_queryable",
        "reply",
        "liveliness_token",
        "declare_liveliness_subscriber",
        "liveliness_query"
    ]);
    let mut rules = vec![
        json!({ "id": "deliver", "flows": ["egress"], "permission": "allow",
                "messages": all_messages, "key_exprs": [format!("{ns}/**")] }),
        json!({ "id": "see-servers", "flows": ["ingress"], "permission": "allow",
                "messages": ["liveliness_query", "declare_liveliness_subscriber"],
                "key_exprs": [format!("{ns}/alive/server/*"), format!("{ns}/owner/**")] }),
        json!({ "id": "view", "flows": ["ingress"], "permission": "allow",
                "messages": ["query"],
                "key_exprs": [format!("{ns}/axis/*/status"), format!("{ns}/axis/*/history"),
                              format!("{ns}/axis/*/export")] }),
        json!({ "id": "watch", "flows": ["ingress"], "permission": "allow",
                "messages": ["declare_subscriber"],
                "key_exprs": [format!("{ns}/axis/*/progress")] }),
        json!({ "id": "watch-plants", "flows": ["ingress"], "permission": "allow",
                "messages": ["declare_liveliness_subscriber", "liveliness_query"],
                "key_exprs": [format!("{ns}/alive/plant/*")] }),
        json!({ "id": "administer", "flows": ["ingress"], "permission": "allow",
                "messages": ["query"], "key_exprs": [format!("{ns}/admin")] }),
    ];
    let subject_id = |name: &str| name.to_string();
    let subject = |name: &str| match by {
        MatchBy::CertCommonName => json!({ "id": subject_id(name), "cert_common_names": [name] }),
        MatchBy::Username => json!({ "id": subject_id(name), "usernames": [name] }),
    };
    let ids = |names: &[String]| names.iter().map(|n| subject_id(n)).collect::<Vec<_>>();
    let everyone: Vec<String> = roles.all().map(|n| subject_id(n)).collect();
    let readers: Vec<String> = ids(&roles.viewers)
        .into_iter()
        .chain(ids(&roles.admins))
        .collect();

    let mut policies = vec![
        json!({ "id": "everyone", "rules": ["deliver", "see-servers"],
                                    "subjects": everyone }),
    ];
    if !readers.is_empty() {
        policies.push(
            json!({ "id": "viewers", "rules": ["view", "watch", "watch-plants"],
                              "subjects": readers }),
        );
    }
    if !roles.admins.is_empty() {
        policies.push(json!({ "id": "admins", "rules": ["administer"],
                              "subjects": ids(&roles.admins) }));
    }
    if !roles.servers.is_empty() {
        rules.push(
            json!({ "id": "serve", "flows": ["ingress"], "permission": "allow",
                           "messages": ["declare_queryable", "reply"],
                           "key_exprs": [format!("{ns}/**")] }),
        );
        rules.push(json!({ "id": "server-tokens", "flows": ["ingress"], "permission": "allow",
                           "messages": ["liveliness_token"],
                           "key_exprs": [format!("{ns}/alive/server/*"), format!("{ns}/owner/**")] }));
        rules.push(json!({ "id": "publish-progress", "flows": ["ingress"],
                           "permission": "allow", "messages": ["put"],
                           "key_exprs": [format!("{ns}/axis/*/progress")] }));
        policies.push(json!({ "id": "servers",
                              "rules": ["serve", "server-tokens", "publish-progress", "watch-plants"],
                              "subjects": ids(&roles.servers) }));
    }
    for plant in &roles.plants {
        let rule = format!("plant-{plant}");
        rules.push(json!({ "id": format!("{rule}-trial"), "flows": ["ingress"],
                           "permission": "allow", "messages": ["query"],
                           "key_exprs": [format!("{ns}/axis/{plant}/trial")] }));
        // The plant's own axis's definition (ConfigRequest), which bridge protocol 2 and
        // ilc.Plant ask for; the status key also answers StatusRequest for that axis.
        rules.push(
            json!({ "id": format!("{rule}-config"), "flows": ["ingress"],
                           "permission": "allow", "messages": ["query"],
                           "key_exprs": [format!("{ns}/axis/{plant}/status")] }),
        );
        rules.push(json!({ "id": format!("{rule}-alive"), "flows": ["ingress"],
                           "permission": "allow", "messages": ["liveliness_token"],
                           "key_exprs": [format!("{ns}/alive/plant/{plant}")] }));
        policies.push(
            json!({ "id": rule, "rules": [format!("{rule}-trial"), format!("{rule}-config"),
                                          format!("{rule}-alive")],
                              "subjects": [subject_id(plant)] }),
        );
    }
    json!({
        "enabled": true,
        "default_permission": "deny",
        "rules": rules,
        "subjects": roles.all().map(|n| subject(n)).collect::<Vec<_>>(),
        "policies": policies,
    })
}

/// What [`write`] made.
#[derive(Debug)]
pub struct Written {
    /// The Zenoh file of the process that enforces the rules: `server.json5`, or
    /// `router.json5` with servers behind a router.
    pub enforcer: Enforcer,
    /// One Zenoh file per server behind the router, by name; empty without `--server`.
    pub server_configs: Vec<(String, PathBuf)>,
    /// One Zenoh file per subject, by name.
    pub subject_configs: Vec<(String, PathBuf)>,
}

/// Which process enforces the rules, and its Zenoh file.
#[derive(Debug)]
pub enum Enforcer {
    Server(PathBuf),
    Router(PathBuf),
}

/// Makes the CA, the certificate of the server (or of the router and each server), one
/// certificate per subject and the Zenoh files, all in `args.out`.
pub fn write(args: &CertsArgs) -> Result<Written, Error> {
    let roles = Roles {
        plants: args.plant.clone(),
        viewers: args.viewer.clone(),
        admins: args.admin.clone(),
        servers: args.server.clone(),
    };
    roles.validate()?;
    ilc_proto::Keys::new(&args.namespace).map_err(Error::Namespace)?;
    let host = tls_host(&args.endpoint)?;
    std::fs::create_dir_all(&args.out).map_err(|e| file_error(&args.out, e))?;
    let out = args
        .out
        .canonicalize()
        .map_err(|e| file_error(&args.out, e))?;
    let files = FileSet { dir: out.clone() };
    // First, so that a `git add .` in a work tree holding the lab never commits a key.
    files.create(".gitignore", GITIGNORE, false)?;

    let ca_key = KeyPair::generate().map_err(cert_error("generate the CA key"))?;
    let mut ca =
        CertificateParams::new(Vec::<String>::new()).map_err(cert_error("describe the CA"))?;
    ca.distinguished_name.push(DnType::CommonName, "ilc lab CA");
    ca.is_ca = IsCa::Ca(BasicConstraints::Unconstrained);
    ca.key_usages = vec![
        KeyUsagePurpose::KeyCertSign,
        KeyUsagePurpose::CrlSign,
        KeyUsagePurpose::DigitalSignature,
    ];
    let ca_cert = ca.self_signed(&ca_key).map_err(cert_error("sign the CA"))?;
    files.create("ca.pem", &ca_cert.pem(), false)?;
    files.create("ca-key.pem", &ca_key.serialize_pem(), true)?;

    let leaf = |name: &str, sans: Vec<String>, usage: ExtendedKeyUsagePurpose| {
        let key = KeyPair::generate().map_err(cert_error(format!("generate the key of {name}")))?;
        let mut params =
            CertificateParams::new(sans).map_err(cert_error(format!("describe {name}")))?;
        params.distinguished_name.push(DnType::CommonName, name);
        params.key_usages = vec![KeyUsagePurpose::DigitalSignature];
        params.extended_key_usages = vec![usage];
        let cert = params
            .signed_by(&key, &ca_cert, &ca_key)
            .map_err(cert_error(format!("sign the certificate of {name}")))?;
        files.create(&format!("{name}.pem"), &cert.pem(), false)?;
        files.create(&format!("{name}-key.pem"), &key.serialize_pem(), true)?;
        Ok::<_, Error>(())
    };
    let ca_path = files.path("ca.pem");
    // A client of the listener: its own certificate, and the CA to check the listener's.
    let client_file = |name: &str, comment: &str| {
        leaf(name, Vec::new(), ExtendedKeyUsagePurpose::ClientAuth)?;
        let config = json!({
            "mode": "client",
            "connect": { "endpoints": [args.endpoint] },
            "transport": { "link": { "tls": {
                "root_ca_certificate": ca_path,
                "connect_certificate": files.path(&format!("{name}.pem")),
                "connect_private_key": files.path(&format!("{name}-key.pem")),
                // Without it Zenoh's TLS client does not present its certificate.
                "enable_mtls": true,
            } } },
        });
        files.create(
            &format!("{name}.json5"),
            &json5_file(comment, &config),
            false,
        )
    };

    let mut sans: Vec<String> = vec!["localhost".into(), "127.0.0.1".into(), "::1".into()];
    if !sans.contains(&host) {
        sans.push(host);
    }
    let (listener, mode, file, comment) = if roles.servers.is_empty() {
        (
            SERVER_NAME,
            "peer",
            "server.json5",
            "ilc-server --zenoh-config THIS_FILE: mutual TLS, and access control by certificate common name.",
        )
    } else {
        (
            ROUTER_NAME,
            "router",
            "router.json5",
            "ilc-router --zenoh-config THIS_FILE: mutual TLS, and access control by certificate common name; the servers, plants and clients connect here.",
        )
    };
    leaf(listener, sans, ExtendedKeyUsagePurpose::ServerAuth)?;
    let enforcing = json!({
        "mode": mode,
        "listen": { "endpoints": [args.endpoint] },
        "transport": { "link": { "tls": {
            "root_ca_certificate": ca_path,
            "listen_certificate": files.path(&format!("{listener}.pem")),
            "listen_private_key": files.path(&format!("{listener}-key.pem")),
            "enable_mtls": true,
        } } },
        "access_control": access_control(&args.namespace, &roles, MatchBy::CertCommonName),
    });
    let enforcer_path = files.create(file, &json5_file(comment, &enforcing), false)?;
    let enforcer = if roles.servers.is_empty() {
        Enforcer::Server(enforcer_path)
    } else {
        Enforcer::Router(enforcer_path)
    };

    let mut server_configs = Vec::new();
    for name in &roles.servers {
        let comment = format!(
            "The server {name}, a client of the router: ilc-server --name {name} --zenoh-config THIS_FILE \
             (its certificate gives it the server role)."
        );
        server_configs.push((name.clone(), client_file(name, &comment)?));
    }
    let mut subject_configs = Vec::new();
    for (role, names) in [
        ("plant", &roles.plants),
        ("viewer", &roles.viewers),
        ("admin", &roles.admins),
    ] {
        for name in names {
            let comment = format!(
                "The {role} {name}: --zenoh-config THIS_FILE for ilc-plant-sim or ilc-client."
            );
            subject_configs.push((name.clone(), client_file(name, &comment)?));
        }
    }
    Ok(Written {
        enforcer,
        server_configs,
        subject_configs,
    })
}

/// The host of a `tls/HOST:PORT` endpoint, for the server certificate's names.
fn tls_host(endpoint: &str) -> Result<String, Error> {
    let address = endpoint.split('#').next().unwrap_or(endpoint);
    address
        .strip_prefix("tls/")
        .and_then(|a| a.rsplit_once(':'))
        .map(|(host, _)| host.trim_matches(['[', ']']).to_string())
        .ok_or_else(|| Error::Endpoint(endpoint.to_string()))
}

/// The output directory's `.gitignore`: every private key, the CA's included.
const GITIGNORE: &str =
    "# Written by `ilc-server certs`: private keys stay out of version control.\n*-key.pem\n";

fn json5_file(comment: &str, value: &Value) -> String {
    let body = serde_json::to_string_pretty(value).expect("a JSON value serialises");
    format!("// Written by `ilc-server certs`. {comment}\n{body}\n")
}

struct FileSet {
    dir: PathBuf,
}

impl FileSet {
    fn path(&self, name: &str) -> String {
        self.dir.join(name).display().to_string()
    }

    /// Writes a new file (never over an old one); keys readable by the owner only.
    fn create(&self, name: &str, contents: &str, secret: bool) -> Result<PathBuf, Error> {
        let path = self.dir.join(name);
        let mut options = std::fs::OpenOptions::new();
        options.write(true).create_new(true);
        if secret {
            use std::os::unix::fs::OpenOptionsExt as _;
            options.mode(0o600);
        }
        let mut file = options.open(&path).map_err(|e| file_error(&path, e))?;
        file.write_all(contents.as_bytes())
            .map_err(|e| file_error(&path, e))?;
        Ok(path)
    }
}

fn file_error(path: &Path, source: std::io::Error) -> Error {
    Error::File {
        path: path.into(),
        source,
    }
}

fn cert_error(what: impl Into<String>) -> impl FnOnce(rcgen::Error) -> Error {
    let what = what.into();
    move |source| Error::Generate { what, source }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn args(dir: &Path) -> CertsArgs {
        CertsArgs {
            out: dir.to_path_buf(),
            plant: vec!["x".into(), "y".into()],
            viewer: vec!["ops".into()],
            admin: vec!["lab".into()],
            server: vec![],
            endpoint: "tls/127.0.0.1:7447".into(),
            namespace: "ilc".into(),
        }
    }

    fn enforcer_config(written: &Written) -> zenoh::Config {
        let path = match &written.enforcer {
            Enforcer::Server(p) | Enforcer::Router(p) => p,
        };
        zenoh::Config::from_file(path).unwrap()
    }

    #[test]
    fn writes_a_ca_a_cert_per_subject_and_zenoh_files_that_load() {
        let dir = tempfile::tempdir().unwrap();
        let written = write(&args(dir.path())).unwrap();
        for name in ["ca", SERVER_NAME, "x", "y", "ops", "lab"] {
            let cert = std::fs::read_to_string(dir.path().join(format!("{name}.pem"))).unwrap();
            assert!(cert.starts_with("-----BEGIN CERTIFICATE-----"), "{name}");
            assert!(
                dir.path().join(format!("{name}-key.pem")).exists(),
                "{name}"
            );
        }
        let names: Vec<&str> = written
            .subject_configs
            .iter()
            .map(|s| s.0.as_str())
            .collect();
        assert_eq!(names, ["x", "y", "ops", "lab"]);
        assert!(matches!(written.enforcer, Enforcer::Server(_)));
        assert!(written.server_configs.is_empty());
        let server = enforcer_config(&written);
        assert_eq!(
            server.get_json("transport/link/tls/enable_mtls").unwrap(),
            "true"
        );
        assert_eq!(
            server
                .get_json("access_control/default_permission")
                .unwrap(),
            "\"deny\""
        );
        for (_, path) in &written.subject_configs {
            zenoh::Config::from_file(path).unwrap();
        }
        let ignored = std::fs::read_to_string(dir.path().join(".gitignore")).unwrap();
        assert!(ignored.lines().any(|l| l == "*-key.pem"), "{ignored}");
        // Never over an old lab.
        assert!(matches!(write(&args(dir.path())), Err(Error::File { .. })));
    }

    #[test]
    fn a_plant_gets_its_own_axis_and_a_viewer_no_admin_key() {
        let roles = Roles {
            plants: vec!["x".into()],
            viewers: vec!["ops".into()],
            ..Roles::default()
        };
        let acl = access_control("ilc", &roles, MatchBy::Username);
        let policies = acl["policies"].as_array().unwrap();
        let of = |id: &str| {
            policies
                .iter()
                .find(|p| p["id"] == id)
                .unwrap_or_else(|| panic!("no policy {id}"))
                .clone()
        };
        assert_eq!(of("plant-x")["subjects"], json!(["x"]));
        assert_eq!(of("viewers")["subjects"], json!(["ops"]));
        assert!(policies.iter().all(|p| p["id"] != "admins"));
        let rules = acl["rules"].as_array().unwrap();
        let rule = |id: &str| rules.iter().find(|r| r["id"] == id).unwrap();
        assert_eq!(
            rule("plant-x-trial")["key_exprs"],
            json!(["ilc/axis/x/trial"])
        );
        assert_eq!(
            rule("plant-x-config")["key_exprs"],
            json!(["ilc/axis/x/status"]),
            "its own axis's definition, for bridge protocol 2 and ilc.Plant"
        );
        assert_eq!(
            of("plant-x")["rules"],
            json!(["plant-x-trial", "plant-x-config", "plant-x-alive"])
        );
        assert_eq!(acl["subjects"][0]["usernames"], json!(["x"]));
        // Without servers behind a router, nobody but the enforcing server itself serves.
        assert!(policies.iter().all(|p| p["id"] != "servers"));
        assert!(rules.iter().all(|r| r["id"] != "serve"));
    }

    /// Every (flow, message, key) some rule of `acl` allows `subject`.
    fn allowed(acl: &Value, subject: &str) -> Vec<(String, String, String)> {
        let mut out = Vec::new();
        for policy in acl["policies"].as_array().unwrap() {
            if !policy["subjects"]
                .as_array()
                .unwrap()
                .contains(&json!(subject))
            {
                continue;
            }
            for id in policy["rules"].as_array().unwrap() {
                let rule = acl["rules"]
                    .as_array()
                    .unwrap()
                    .iter()
                    .find(|r| &r["id"] == id)
                    .unwrap();
                for flow in rule["flows"].as_array().unwrap() {
                    for message in rule["messages"].as_array().unwrap() {
                        for key in rule["key_exprs"].as_array().unwrap() {
                            out.push((
                                flow.as_str().unwrap().into(),
                                message.as_str().unwrap().into(),
                                key.as_str().unwrap().into(),
                            ));
                        }
                    }
                }
            }
        }
        out
    }

    #[test]
    fn behind_a_router_only_servers_declare_queryables_reply_and_hold_server_tokens() {
        let roles = Roles {
            plants: vec!["x".into()],
            viewers: vec!["ops".into()],
            admins: vec!["lab".into()],
            servers: vec!["shard-a".into(), "shard-b".into()],
        };
        let acl = access_control("lab2/ilc", &roles, MatchBy::CertCommonName);
        let server_only = ["declare_queryable", "reply", "liveliness_token", "put"];
        for server in ["shard-a", "shard-b"] {
            let may = allowed(&acl, server);
            for (message, key) in [
                ("declare_queryable", "lab2/ilc/**"),
                ("reply", "lab2/ilc/**"),
                ("liveliness_token", "lab2/ilc/owner/**"),
                ("liveliness_token", "lab2/ilc/alive/server/*"),
                ("put", "lab2/ilc/axis/*/progress"),
                ("declare_liveliness_subscriber", "lab2/ilc/alive/plant/*"),
            ] {
                assert!(
                    may.contains(&("ingress".into(), message.into(), key.into())),
                    "{server} may not {message} on {key}"
                );
            }
        }
        for subject in ["x", "ops", "lab"] {
            let coming_in: Vec<_> = allowed(&acl, subject)
                .into_iter()
                .filter(|(flow, message, _)| {
                    flow == "ingress" && server_only.contains(&message.as_str())
                })
                .collect();
            // A plant's own liveliness token is the only token anyone but a server holds.
            let expected: Vec<(String, String, String)> = if subject == "x" {
                vec![(
                    "ingress".into(),
                    "liveliness_token".into(),
                    "lab2/ilc/alive/plant/x".into(),
                )]
            } else {
                vec![]
            };
            assert_eq!(coming_in, expected, "{subject}");
        }
    }

    #[test]
    fn with_servers_the_router_enforces_and_each_server_gets_a_client_file() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = args(dir.path());
        a.server = vec!["shard-a".into(), "shard-b".into()];
        let written = write(&a).unwrap();
        let Enforcer::Router(router) = &written.enforcer else {
            panic!("the router enforces: {:?}", written.enforcer)
        };
        assert!(router.ends_with("router.json5"));
        assert!(!dir.path().join("server.json5").exists());
        let router = zenoh::Config::from_file(router).unwrap();
        assert_eq!(router.get_json("mode").unwrap(), "\"router\"");
        assert_eq!(
            router.get_json("listen/endpoints").unwrap(),
            "[\"tls/127.0.0.1:7447\"]"
        );
        assert!(router
            .get_json("transport/link/tls/listen_certificate")
            .unwrap()
            .contains("ilc-router.pem"));
        let servers: Vec<&str> = written
            .server_configs
            .iter()
            .map(|s| s.0.as_str())
            .collect();
        assert_eq!(servers, ["shard-a", "shard-b"]);
        for (name, path) in &written.server_configs {
            let z = zenoh::Config::from_file(path).unwrap();
            assert_eq!(z.get_json("mode").unwrap(), "\"client\"");
            assert!(z
                .get_json("transport/link/tls/connect_certificate")
                .unwrap()
                .contains(&format!("{name}.pem")));
            assert!(dir.path().join(format!("{name}-key.pem")).exists());
            ilc_link::security::check(&z).unwrap();
            assert!(ilc_link::security::unauthenticated(&z).is_empty());
        }
        assert!(ilc_link::security::unauthenticated(&router).is_empty());
        assert_eq!(written.subject_configs.len(), 4);
    }

    #[test]
    fn the_deploy_examples_have_the_generated_rules_and_pass_the_start_up_checks() {
        let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
        let roles = Roles {
            plants: vec!["x".into(), "y".into()],
            viewers: vec!["ops".into()],
            admins: vec!["lab".into()],
            servers: vec![],
        };
        let behind_router = Roles {
            servers: vec!["shard-a".into(), "shard-b".into()],
            ..roles.clone()
        };
        for (file, roles, by) in [
            ("server-mtls.json5", &roles, MatchBy::CertCommonName),
            ("server-usrpwd.json5", &roles, MatchBy::Username),
            ("router-mtls.json5", &behind_router, MatchBy::CertCommonName),
        ] {
            let z = zenoh::Config::from_file(deploy.join(file)).unwrap();
            let mut want = zenoh::Config::default();
            want.insert_json5(
                "access_control",
                &access_control("ilc", roles, by).to_string(),
            )
            .unwrap();
            assert_eq!(
                z.get_json("access_control").unwrap(),
                want.get_json("access_control").unwrap(),
                "{file}"
            );
        }
        let mut files = 0;
        for entry in std::fs::read_dir(&deploy).unwrap() {
            let path = entry.unwrap().path();
            if path.extension().is_some_and(|e| e == "json5") {
                let z = zenoh::Config::from_file(&path).unwrap();
                ilc_link::security::check(&z).unwrap_or_else(|e| panic!("{path:?}: {e}"));
                let open = ilc_link::security::unauthenticated(&z);
                assert!(open.is_empty(), "{path:?}: {open:?}");
                files += 1;
            }
        }
        assert_eq!(files, 7);
    }

    #[test]
    fn bad_subject_names_are_refused() {
        let dir = tempfile::tempdir().unwrap();
        let mut a = args(dir.path());
        a.viewer = vec!["x".into()];
        assert!(write(&a).unwrap_err().to_string().contains("used twice"));
        a.viewer = vec!["a/b".into()];
        assert!(write(&a).unwrap_err().to_string().contains("a/b"));
        a.viewer = vec![];
        a.server = vec!["x".into()];
        assert!(write(&a).unwrap_err().to_string().contains("used twice"));
        a.server = vec![ROUTER_NAME.into()];
        assert!(write(&a).unwrap_err().to_string().contains("used twice"));
        a.server = vec![];
        a.viewer = vec![];
        a.endpoint = "tcp/127.0.0.1:7447".into();
        assert!(write(&a).unwrap_err().to_string().contains("tls/HOST:PORT"));
    }
}
