//! `ilc-server certs`: a small CA for one lab, a certificate per subject, and Zenoh files that
//! turn on mutual TLS and access control by certificate common name.
//!
//! Zenoh matches an access-control subject by the common name of the peer's certificate, so
//! each plant, viewer and admin gets its own certificate with CN = its name; the server's
//! file lists those names in the three roles of the issue (plant: its own axis only;
//! viewer: read only; admin: the admin key too). Doing the same with openssl is a page of
//! flags a newcomer gets wrong, and a wrong CN fails as a silent denial.

use std::io::Write as _;
use std::path::{Path, PathBuf};

use rcgen::{
    BasicConstraints, CertificateParams, DnType, ExtendedKeyUsagePurpose, IsCa, KeyPair,
    KeyUsagePurpose,
};
use serde_json::{json, Value};

use crate::Error;

/// Common name of the server's own certificate.
pub const SERVER_NAME: &str = "ilc-server";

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
    /// Where the server listens and the others connect; the server's certificate is for
    /// localhost, 127.0.0.1 and ::1 (and this host, if it names another)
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
}

impl Roles {
    fn all(&self) -> impl Iterator<Item = &String> {
        self.plants.iter().chain(&self.viewers).chain(&self.admins)
    }

    /// Every name a valid axis id (so a plant's name is its axis) and no name twice.
    fn validate(&self) -> Result<(), Error> {
        let names: Vec<&String> = self.all().collect();
        if names.is_empty() {
            return Err(Error::Certs(
                "no subjects: give --plant, --viewer or --admin".into(),
            ));
        }
        for (i, name) in names.iter().enumerate() {
            ilc_proto::validate_axis_id(name)
                .map_err(|e| Error::Certs(format!("subject name {name:?}: {e}")))?;
            if names[..i].contains(name) || name.as_str() == SERVER_NAME {
                return Err(Error::Certs(format!("subject name {name:?} is used twice")));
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

/// The `access_control` block for `roles` in `namespace`: deny by default; the server sends
/// anything of its namespace; everyone may see that a server is up and which server serves
/// which axis (the tokens under `<ns>/owner/`); each plant may query its
/// own axis's trial key and hold its own liveliness token; viewers and admins may query
/// status, history (runs included) and export, and subscribe to progress and plant
/// liveliness; admins may also query the admin key (create, reset, hold, resume).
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
        json!({ "id": "server-sends", "flows": ["egress"], "permission": "allow",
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
        json!({ "id": "everyone", "rules": ["server-sends", "see-servers"],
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
    for plant in &roles.plants {
        let rule = format!("plant-{plant}");
        rules.push(json!({ "id": format!("{rule}-trial"), "flows": ["ingress"],
                           "permission": "allow", "messages": ["query"],
                           "key_exprs": [format!("{ns}/axis/{plant}/trial")] }));
        rules.push(json!({ "id": format!("{rule}-alive"), "flows": ["ingress"],
                           "permission": "allow", "messages": ["liveliness_token"],
                           "key_exprs": [format!("{ns}/alive/plant/{plant}")] }));
        policies.push(
            json!({ "id": rule, "rules": [format!("{rule}-trial"), format!("{rule}-alive")],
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
    /// The server's Zenoh file.
    pub server_config: PathBuf,
    /// One Zenoh file per subject, by name.
    pub subject_configs: Vec<(String, PathBuf)>,
}

/// Makes the CA, the server's certificate, one certificate per subject and the Zenoh files,
/// all in `args.out`.
pub fn write(args: &CertsArgs) -> Result<Written, Error> {
    let roles = Roles {
        plants: args.plant.clone(),
        viewers: args.viewer.clone(),
        admins: args.admin.clone(),
    };
    roles.validate()?;
    ilc_proto::Keys::new(&args.namespace)?;
    let host = tls_host(&args.endpoint)?;
    std::fs::create_dir_all(&args.out).map_err(|e| file_error(&args.out, e))?;
    let out = args
        .out
        .canonicalize()
        .map_err(|e| file_error(&args.out, e))?;
    let files = FileSet { dir: out.clone() };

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

    let mut sans: Vec<String> = vec!["localhost".into(), "127.0.0.1".into(), "::1".into()];
    if !sans.contains(&host) {
        sans.push(host);
    }
    leaf(SERVER_NAME, sans, ExtendedKeyUsagePurpose::ServerAuth)?;
    let ca_path = files.path("ca.pem");
    let server = json!({
        "mode": "peer",
        "listen": { "endpoints": [args.endpoint] },
        "transport": { "link": { "tls": {
            "root_ca_certificate": ca_path,
            "listen_certificate": files.path(&format!("{SERVER_NAME}.pem")),
            "listen_private_key": files.path(&format!("{SERVER_NAME}-key.pem")),
            "enable_mtls": true,
        } } },
        "access_control": access_control(&args.namespace, &roles, MatchBy::CertCommonName),
    });
    let server_config = files.create(
        "server.json5",
        &json5_file(
            "ilc-server --zenoh-config THIS_FILE: mutual TLS, and access control by certificate common name.",
            &server,
        ),
        false,
    )?;

    let mut subject_configs = Vec::new();
    for (role, names) in [
        ("plant", &roles.plants),
        ("viewer", &roles.viewers),
        ("admin", &roles.admins),
    ] {
        for name in names {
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
            let path = files.create(
                &format!("{name}.json5"),
                &json5_file(
                    &format!("The {role} {name}: --zenoh-config THIS_FILE for ilc-plant-sim or ilc-client."),
                    &config,
                ),
                false,
            )?;
            subject_configs.push((name.clone(), path));
        }
    }
    Ok(Written {
        server_config,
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
        .ok_or_else(|| Error::Certs(format!("--endpoint {endpoint} is not tls/HOST:PORT")))
}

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

fn file_error(path: &Path, e: std::io::Error) -> Error {
    Error::File {
        path: path.display().to_string(),
        message: e.to_string(),
    }
}

fn cert_error(what: impl Into<String>) -> impl FnOnce(rcgen::Error) -> Error {
    let what = what.into();
    move |source| Error::CertGen { what, source }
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
            endpoint: "tls/127.0.0.1:7447".into(),
            namespace: "ilc".into(),
        }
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
        let server = zenoh::Config::from_file(&written.server_config).unwrap();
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
        // Never over an old lab.
        assert!(matches!(write(&args(dir.path())), Err(Error::File { .. })));
    }

    #[test]
    fn a_plant_gets_its_own_axis_and_a_viewer_no_admin_key() {
        let roles = Roles {
            plants: vec!["x".into()],
            viewers: vec!["ops".into()],
            admins: vec![],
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
        let trial = rules.iter().find(|r| r["id"] == "plant-x-trial").unwrap();
        assert_eq!(trial["key_exprs"], json!(["ilc/axis/x/trial"]));
        assert_eq!(acl["subjects"][0]["usernames"], json!(["x"]));
    }

    #[test]
    fn the_deploy_examples_have_the_generated_rules_and_pass_the_start_up_checks() {
        let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
        let roles = Roles {
            plants: vec!["x".into(), "y".into()],
            viewers: vec!["ops".into()],
            admins: vec!["lab".into()],
        };
        for (file, by) in [
            ("server-mtls.json5", MatchBy::CertCommonName),
            ("server-usrpwd.json5", MatchBy::Username),
        ] {
            let z = zenoh::Config::from_file(deploy.join(file)).unwrap();
            let mut want = zenoh::Config::default();
            want.insert_json5(
                "access_control",
                &access_control("ilc", &roles, by).to_string(),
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
                files += 1;
            }
        }
        assert_eq!(files, 5);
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
        a.endpoint = "tcp/127.0.0.1:7447".into();
        assert!(write(&a).unwrap_err().to_string().contains("tls/HOST:PORT"));
    }
}
