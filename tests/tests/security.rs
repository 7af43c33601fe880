//! Zenoh's own security with the real binaries on loopback: a lab made by `ilc-server certs`
//! (mutual TLS, access control by certificate common name), a peer without a certificate,
//! and user/password authentication with the files in deploy/.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use ilc_tests::{binary, run, Proc, Rig};

const WAIT: Duration = Duration::from_secs(60);

/// A server whose Zenoh file came from `ilc-server certs`: plants x and y, viewer ops,
/// admin lab, on `tls/127.0.0.1:PORT`.
struct Lab {
    rig: Rig,
    certs: PathBuf,
}

impl Lab {
    fn new() -> Lab {
        let axes =
            ilc_tests::axis_toml("x", "ag-mfiic", 500) + &ilc_tests::axis_toml("y", "mfiic", 500);
        let rig = Rig::new(&axes).unwrap();
        let certs = rig.dir.path().join("lab");
        let mut cmd = Command::new(binary("ilc-server"));
        cmd.args(["certs", "--out"]).arg(&certs).args([
            "--plant",
            "x,y",
            "--viewer",
            "ops",
            "--admin",
            "lab",
            "--endpoint",
            &format!("tls/127.0.0.1:{}", rig.port),
        ]);
        let out = run(cmd, WAIT).unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
        Lab { rig, certs }
    }

    fn file(&self, name: &str) -> PathBuf {
        self.certs.join(format!("{name}.json5"))
    }

    fn start_server(&self) -> Proc {
        let mut cmd = Command::new(binary("ilc-server"));
        cmd.arg("--zenoh-config").arg(self.file("server"));
        self.rig.start_server_from(cmd).unwrap()
    }

    /// `binary ARGS --zenoh-config FILE-OF-SUBJECT`, with no endpoint: the file has it.
    fn command(&self, binary_name: &str, subject: &str, args: &[&str]) -> Command {
        with_file(binary_name, &self.file(subject), args)
    }

    fn run_as(&self, subject: &str, args: &[&str]) -> Output {
        run(self.command("ilc-client", subject, args), WAIT).unwrap()
    }
}

fn with_file(binary_name: &str, file: &Path, args: &[&str]) -> Command {
    let mut cmd = Command::new(binary(binary_name));
    cmd.args(args)
        .arg("--zenoh-config")
        .arg(file)
        .args(["--timeout-ms", "3000"]);
    cmd
}

fn ok(out: &Output) -> String {
    assert!(
        out.status.success(),
        "failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8_lossy(&out.stdout).into_owned()
}

/// Fails, saying it was denied on `key`, and quickly: a denial is not a timeout.
fn denied(out: &Output, key: &str) {
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "succeeded: {stderr}");
    assert!(
        stderr.contains("denied by access control") && stderr.contains(key),
        "{stderr}"
    );
}

fn iteration(lab: &Lab, axis: &str) -> u64 {
    let out = ok(&lab.run_as("ops", &["status", "--json", "--axis", axis]));
    let all: serde_json::Value = serde_json::from_str(&out).unwrap();
    all[0]["iteration"].as_u64().unwrap()
}

#[test]
fn the_trial_loop_runs_over_mutual_tls_and_a_plant_only_reports_on_its_own_axis() {
    let lab = Lab::new();
    let server = lab.start_server();
    let plant = Proc::spawn(lab.command(
        "ilc-plant-sim",
        "x",
        &[
            "sim", "--axis", "x", "--noise", "0.1", "--seed", "1", "--trials", "20",
        ],
    ))
    .unwrap();
    assert!(plant.wait(WAIT).unwrap().success());
    assert_eq!(iteration(&lab, "x"), 20);

    // x's certificate, y's axis: refused at once, not retried until a timeout.
    let started = std::time::Instant::now();
    let out = run(
        lab.command(
            "ilc-plant-sim",
            "x",
            &["sim", "--axis", "y", "--trials", "1"],
        ),
        WAIT,
    )
    .unwrap();
    denied(&out, "ilc/axis/y/trial");
    assert!(
        started.elapsed() < Duration::from_secs(3),
        "{:?}",
        started.elapsed()
    );
    // Nor can it reset anything, its own axis included.
    denied(
        &lab.run_as("x", &["axis", "reset", "--axis", "x", "--yes"]),
        "ilc/admin",
    );
    denied(
        &lab.run_as("x", &["axis", "reset", "--axis", "y", "--yes"]),
        "ilc/admin",
    );
    assert_eq!(iteration(&lab, "x"), 20);
    assert_eq!(iteration(&lab, "y"), 0);
    drop(server);
}

#[test]
fn a_viewer_cannot_create_or_reset_and_an_admin_can() {
    let lab = Lab::new();
    let _server = lab.start_server();
    ok(&lab.run_as("ops", &["status"]));
    ok(&lab.run_as("ops", &["history", "--axis", "x", "--csv"]));
    denied(
        &lab.run_as("ops", &["axis", "reset", "--axis", "x", "--yes"]),
        "ilc/admin",
    );
    let create = [
        "axis",
        "create",
        "--id",
        "z",
        "--law",
        "mfiic",
        "--chirp-f1",
        "100",
    ];
    denied(&lab.run_as("ops", &create), "ilc/admin");
    denied(
        &lab.run_as("ops", &["axis", "hold", "--axis", "x"]),
        "ilc/admin",
    );

    ok(&lab.run_as("lab", &create));
    ok(&lab.run_as("lab", &["axis", "hold", "--axis", "x"]));
    ok(&lab.run_as("lab", &["axis", "resume", "--axis", "x"]));
    ok(&lab.run_as("lab", &["axis", "reset", "--axis", "x", "--yes"]));
    let status = ok(&lab.run_as("ops", &["status", "--json"]));
    assert!(status.contains("\"z\""), "{status}");
}

#[test]
fn a_peer_without_a_certificate_cannot_connect() {
    let lab = Lab::new();
    let _server = lab.start_server();
    // Trusts the lab's CA, but has no certificate of its own.
    let bare = lab.rig.dir.path().join("bare.json5");
    std::fs::write(
        &bare,
        format!(
            "{{ mode: \"client\", connect: {{ endpoints: [\"tls/127.0.0.1:{port}\"] }}, \
             transport: {{ link: {{ tls: {{ root_ca_certificate: \"{ca}\" }} }} }} }}",
            port = lab.rig.port,
            ca = lab.certs.join("ca.pem").display()
        ),
    )
    .unwrap();
    let out = run(with_file("ilc-client", &bare, &["status"]), WAIT).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("cannot open"), "{stderr}");
    // Plain TCP on the TLS port gets nowhere either.
    let mut tcp = Command::new(binary("ilc-client"));
    tcp.args([
        "status",
        "--timeout-ms",
        "2000",
        "--connect",
        &lab.rig.endpoint(),
    ]);
    assert!(!run(tcp, WAIT).unwrap().status.success());
    // The server is still there for those with certificates.
    ok(&lab.run_as("ops", &["status"]));
}

#[test]
fn usrpwd_from_deploy_admits_the_right_password_and_refuses_a_wrong_one() {
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let rig = Rig::new(&ilc_tests::axis_toml("x", "mfiic", 500)).unwrap();
    // deploy/server-usrpwd.json5 names deploy/users.txt from the repository root.
    let mut server = Command::new(binary("ilc-server"));
    server
        .current_dir(root)
        .arg("--zenoh-config")
        .arg("deploy/server-usrpwd.json5")
        .args(["--listen", &rig.endpoint()]);
    let _server = rig.start_server_from(server).unwrap();

    let client = |file: &Path, args: &[&str]| {
        let mut cmd = with_file("ilc-client", file, args);
        cmd.args(["--connect", &rig.endpoint()]);
        run(cmd, WAIT).unwrap()
    };
    let viewer = root.join("deploy/viewer-usrpwd.json5");
    ok(&client(&viewer, &["status"]));
    denied(
        &client(&viewer, &["axis", "reset", "--axis", "x", "--yes"]),
        "ilc/admin",
    );

    let wrong = rig.dir.path().join("wrong.json5");
    std::fs::write(
        &wrong,
        "{ mode: \"client\", transport: { auth: { usrpwd: { user: \"ops\", password: \"guess\" } } } }",
    )
    .unwrap();
    let out = client(&wrong, &["status"]);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(stderr.contains("cannot open"), "{stderr}");
}
