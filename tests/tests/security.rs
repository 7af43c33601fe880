//! Zenoh's own security with the real binaries on loopback: a lab made by `ilc-server certs`
//! (mutual TLS, access control by certificate common name), a peer without a certificate,
//! user/password authentication with the files in deploy/, the secure factory layout (servers
//! behind a router that enforces the rules) against a rogue peer with a plant's certificate,
//! and the refusal to open beyond loopback without authentication.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};
use std::time::Duration;

use ilc_link::{Link, LinkConfig, Mode};
use ilc_proto::{Message, NextInput};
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

    /// The server, its log into `stderr` (a file).
    fn start_server_logged(&self, stderr: &Path) -> Proc {
        let mut sh = Command::new("sh");
        sh.arg("-c")
            .arg("exec \"$0\" \"$@\" 2>\"$ILC_TEST_STDERR\"")
            .arg(binary("ilc-server"))
            .arg("--zenoh-config")
            .arg(self.file("server"))
            .env("ILC_TEST_STDERR", stderr);
        self.rig.start_server_from(sh).unwrap()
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
    let log = lab.rig.dir.path().join("server.log");
    let server = lab.start_server_logged(&log);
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
    // The server tells who was turned away from what, at INFO, without its false alarm.
    let told = read(&log);
    assert!(
        told.lines().any(|l| l.contains(" INFO ")
            && l.contains("access control denied x to")
            && l.contains("ilc/axis/y/trial")),
        "{told}"
    );
    assert!(!told.contains("Unknown token"), "{told}");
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

/// The drive of plant-sim/README.md's protocol 2 (y = u/2), which also writes each trial's
/// iteration and max |u| to `log`: what reached the "motor". `pause` seconds a trial.
fn logging_drive(dir: &Path, log: &Path, pause: f64) -> String {
    let script = dir.join("drive.py");
    std::fs::write(
        &script,
        format!(
            r#"import sys, time
assert sys.stdin.readline().split() == ["ilc-bridge", "2"]
for header in sys.stdin:
    trial = dict(field.split("=", 1) for field in header.split()[1:])
    n, period = int(trial["n"]), float(trial["t"])
    u = [float(v) for v in sys.stdin.readline().split()]
    with open({log:?}, "a") as f:
        f.write(f"{{trial['iteration']}} {{max(abs(v) for v in u)!r}}\n")
    time.sleep({pause})
    print(" ".join(repr(0.5 * v) for v in u))
    print("status=0x0000")
    print("end", flush=True)
"#,
            log = log.display().to_string(),
        ),
    )
    .unwrap();
    format!("python3 {}", script.display())
}

/// (iteration, max |u|) of every trial the drive of [`logging_drive`] was handed.
fn driven(log: &Path) -> Vec<(u64, f64)> {
    std::fs::read_to_string(log)
        .unwrap_or_default()
        .lines()
        .map(|line| {
            let (i, u) = line.split_once(' ').unwrap();
            (i.parse().unwrap(), u.parse().unwrap())
        })
        .collect()
}

/// The bridge's own limits, wide enough that only the network decides what is driven.
const WIDE_BRIDGE_LIMITS: [&str; 6] = ["--u-min", "-1000", "--u-max", "1000", "--max-slew", "1000"];

#[test]
fn bridge_protocol_2_and_the_python_plant_complete_trials_in_the_mtls_lab() {
    let lab = Lab::new();
    let _server = lab.start_server();
    let log = lab.rig.dir.path().join("driven.txt");
    let drive = logging_drive(lab.rig.dir.path(), &log, 0.0);
    let mut args: Vec<&str> = vec!["bridge", "--axis", "x", "--exec", &drive, "--trials", "3"];
    args.extend(WIDE_BRIDGE_LIMITS);
    let out = run(lab.command("ilc-plant-sim", "x", &args), WAIT).unwrap();
    ok(&out);
    let iterations: Vec<u64> = driven(&log).iter().map(|d| d.0).collect();
    assert_eq!(iterations, [1, 2, 3]);
    assert_eq!(iteration(&lab, "x"), 3);

    // ilc.Plant, from the checkout's python/src, with plant y's file.
    let root = Path::new(env!("CARGO_MANIFEST_DIR")).parent().unwrap();
    let script = lab.rig.dir.path().join("plant.py");
    std::fs::write(
        &script,
        "import sys, ilc\n\
         plant = ilc.Plant('y', zenoh_config_file=sys.argv[1], until=3, timeout=20.0)\n\
         done = 0\n\
         for trial in plant:\n\
         \x20   trial.report(0.5 * trial.u)\n\
         \x20   done = trial.iteration\n\
         print('trials', done, 'reference', len(plant.reference))\n",
    )
    .unwrap();
    // The tests' own environment (numpy, eclipse-zenoh): a fresh machine's python3 has
    // neither, and this test ran only where an earlier install had left them.
    let interpreter = ilc_tests::python_env::ready().unwrap_or_else(|e| panic!("{e:#}"));
    let mut python = Command::new(interpreter);
    python
        .arg(&script)
        .arg(lab.file("y"))
        .env("PYTHONPATH", root.join("python/src"))
        .env("PYTHONDONTWRITEBYTECODE", "1");
    let stdout = ok(&run(python, WAIT).unwrap());
    // The reference came from the axis's definition (ConfigRequest), 500 samples.
    assert_eq!(stdout.trim(), "trials 3 reference 500");
    assert_eq!(iteration(&lab, "y"), 3);
}

/// README.md's secure factory layout on loopback: a lab made by `ilc-server certs --server
/// shard-a,shard-b` (plants x and y, viewer ops, admin lab), `ilc-router` enforcing the rules
/// on `tls/127.0.0.1:PORT`, and each server a client of it with its own certificate.
struct Factory {
    dir: tempfile::TempDir,
    certs: PathBuf,
    _router: Proc,
}

impl Factory {
    fn new() -> Factory {
        let dir = tempfile::tempdir().unwrap();
        let certs = dir.path().join("lab");
        let endpoint = format!("tls/127.0.0.1:{}", ilc_tests::free_port());
        let mut cmd = Command::new(binary("ilc-server"));
        cmd.args(["certs", "--out"]).arg(&certs).args([
            "--plant",
            "x,y",
            "--viewer",
            "ops",
            "--admin",
            "lab",
            "--server",
            "shard-a,shard-b",
            "--endpoint",
            &endpoint,
        ]);
        let printed = ok(&run(cmd, WAIT).unwrap());
        assert!(
            printed.starts_with("router: ilc-router --zenoh-config ")
                && printed.contains("shard-a: ilc-server --name shard-a --zenoh-config "),
            "{printed}"
        );
        let mut router = Command::new(binary("ilc-router"));
        router.arg("--zenoh-config").arg(certs.join("router.json5"));
        let router = Proc::spawn(router).unwrap();
        router
            .wait_for_line(&format!("ilc-router listening on {endpoint}"), WAIT)
            .unwrap();
        Factory {
            dir,
            certs,
            _router: router,
        }
    }

    fn file(&self, name: &str) -> PathBuf {
        self.certs.join(format!("{name}.json5"))
    }

    /// Starts server `name` (its TOML: that name, its own store, `axes`) with its
    /// certificate's file, and waits until it is connected to the router.
    fn start_server(&self, name: &str, axes: &str) -> Proc {
        let toml = self.dir.path().join(format!("{name}.toml"));
        std::fs::write(
            &toml,
            format!(
                "name = \"{name}\"\nstate_dir = \"{state}\"\n\n{axes}",
                state = self.dir.path().join(format!("{name}-state")).display()
            ),
        )
        .unwrap();
        let mut cmd = Command::new(binary("ilc-server"));
        cmd.arg("--config")
            .arg(&toml)
            .arg("--zenoh-config")
            .arg(self.file(name));
        let server = Proc::spawn(cmd).unwrap();
        server
            .wait_for_line("ilc-server connected to", Duration::from_secs(30))
            .unwrap_or_else(|e| panic!("{name}: {e}"));
        server
    }

    fn command(&self, binary_name: &str, subject: &str, args: &[&str]) -> Command {
        with_file(binary_name, &self.file(subject), args)
    }

    /// `ilc-client status --json` as the viewer, by axis id.
    fn status(&self) -> std::collections::BTreeMap<String, serde_json::Value> {
        let out = ok(&run(
            self.command("ilc-client", "ops", &["status", "--json"]),
            WAIT,
        )
        .unwrap());
        let rows: Vec<serde_json::Value> = serde_json::from_str(&out).unwrap();
        rows.into_iter()
            .map(|row| (row["id"].as_str().unwrap().to_string(), row))
            .collect()
    }
}

/// What a peer holding plant x's certificate tries, on a session of its own: a queryable on
/// every axis's trial key answering with u = 50 everywhere, the server token of shard-a (so a
/// restarted shard-a would think itself running), owner tokens for x and y, and a claim on x
/// under a name that sorts before every server's.
struct Rogue {
    _held: (
        Link,
        zenoh::query::Queryable<()>,
        Vec<zenoh::liveliness::LivelinessToken>,
    ),
    _runtime: tokio::runtime::Runtime,
}

/// The value the rogue's inputs have: 25 times the axis's limit.
const ROGUE_U: f64 = 50.0;

impl Rogue {
    fn start(certificate_file: &Path, n: usize) -> Rogue {
        let runtime = tokio::runtime::Runtime::new().unwrap();
        let held = runtime.block_on(async {
            let link = Link::open(LinkConfig {
                mode: Mode::Client,
                zenoh_config: Some(certificate_file.to_path_buf()),
                ..LinkConfig::default()
            })
            .await
            .unwrap();
            let keys = link.keys().clone();
            let session = link.session().clone();
            let queryable = session
                .declare_queryable(keys.trial("*"))
                .callback(move |query| {
                    use zenoh::Wait;
                    let Some(Ok(asked)) = query
                        .payload()
                        .map(|p| ilc_proto::codec::decode(&p.to_bytes()))
                    else {
                        return;
                    };
                    let (axis, iteration) = match asked {
                        Message::TrialReport(r) => (r.axis, r.iteration + 1),
                        Message::InputRequest(r) => (r.axis, 1),
                        _ => return,
                    };
                    // Through serde, so that fields added to NextInput later stay None.
                    let forged: NextInput = serde_json::from_value(serde_json::json!({
                        "axis": axis, "iteration": iteration, "u": vec![ROGUE_U; n],
                    }))
                    .unwrap();
                    let bytes = ilc_proto::codec::encode(&Message::NextInput(forged)).unwrap();
                    let _ = query.reply(query.key_expr().clone(), bytes).wait();
                })
                .await
                .unwrap();
            let mut tokens = Vec::new();
            for key in [
                keys.server_token("shard-a"),
                keys.owner_token("x", "rogue"),
                keys.owner_token("y", "rogue"),
                keys.claim_token("x", "0rogue"),
            ] {
                tokens.push(session.liveliness().declare_token(key).await.unwrap());
            }
            (link, queryable, tokens)
        });
        // Long enough for anything the router let through to reach the servers.
        std::thread::sleep(Duration::from_secs(1));
        Rogue {
            _held: held,
            _runtime: runtime,
        }
    }
}

#[test]
fn a_rogue_with_a_plant_certificate_can_neither_answer_a_trial_nor_claim_an_axis() {
    const N: usize = 500;
    let factory = Factory::new();
    let x = ilc_tests::axis_toml("x", "mfiic", N) + "limits = { u_min = -2.0, u_max = 2.0 }\n\n";
    let _shard_b = factory.start_server("shard-b", &ilc_tests::axis_toml("y", "mfiic", N));
    let _rogue = Rogue::start(&factory.file("x"), N);

    // Its server token would make shard-a wait for "itself" and exit `already running`; its
    // claim and owner tokens would make shard-a refuse x.
    let shard_a = factory.start_server("shard-a", &x);
    let rows = factory.status();
    for (axis, server) in [("x", "shard-a"), ("y", "shard-b")] {
        assert_eq!(
            rows[axis]["servers"],
            serde_json::json!([server]),
            "{axis}: {rows:?}"
        );
        assert_eq!(rows[axis]["refused_by"], serde_json::json!([]), "{axis}");
    }

    // Plant x drives what the server sends, never the rogue's inputs; and when shard-a
    // restarts mid-run the plant waits for it (no reply) instead of stopping at a "denied"
    // that the rogue's owner token for x would make of the silence.
    let log = factory.dir.path().join("driven.txt");
    let drive = logging_drive(factory.dir.path(), &log, 0.3);
    let mut args: Vec<&str> = vec!["bridge", "--axis", "x", "--exec", &drive, "--trials", "10"];
    args.extend(WIDE_BRIDGE_LIMITS);
    let mut bridge = factory.command("ilc-plant-sim", "x", &args);
    bridge.env("RUST_LOG", "warn");
    let bridge = Proc::spawn(bridge).unwrap();
    let deadline = std::time::Instant::now() + WAIT;
    while driven(&log).len() < 4 {
        assert!(std::time::Instant::now() < deadline, "{:?}", driven(&log));
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(shard_a.terminate(WAIT).unwrap().success());
    let _shard_a = factory.start_server("shard-a", &x);
    let status = bridge.wait(WAIT).unwrap();
    assert!(status.success(), "the bridge stopped: {status}");

    let driven = driven(&log);
    let iterations: Vec<u64> = driven.iter().map(|d| d.0).collect();
    assert_eq!(iterations, (1..=10).collect::<Vec<_>>());
    for (i, max_u) in &driven {
        assert!(*max_u <= 2.0 + 1e-12, "trial {i} drove max |u| = {max_u}");
    }
    let rows = factory.status();
    assert_eq!(rows["x"]["servers"], serde_json::json!(["shard-a"]));
    assert_eq!(rows["x"]["iteration"], 10);
}

/// `binary ARGS` with stdout read line by line and stderr into `stderr` (a file), so that a
/// start-up warning can be read while the process runs.
fn spawn_logged(binary_name: &str, args: &[&str], stderr: &Path) -> Proc {
    let mut sh = Command::new("sh");
    sh.arg("-c")
        .arg("exec \"$0\" \"$@\" 2>\"$ILC_TEST_STDERR\"")
        .arg(binary(binary_name))
        .args(args)
        .env("ILC_TEST_STDERR", stderr);
    Proc::spawn(sh).unwrap()
}

fn read(path: &Path) -> String {
    std::fs::read_to_string(path).unwrap_or_default()
}

const RISK: &str = "anyone who reaches the port may drive or answer the axes";

#[test]
fn a_server_open_beyond_loopback_without_authentication_refuses_to_start_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let state = dir.path().join("state");
    let state = state.to_str().unwrap();
    let all = format!("tcp/0.0.0.0:{}", ilc_tests::free_port());

    let mut server = Command::new(binary("ilc-server"));
    server.args(["--listen", &all, "--state-dir", state]);
    let out = run(server, WAIT).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("listens on {all} without authentication"))
            && stderr.contains(RISK)
            && stderr.contains("allow_unauthenticated = true under [zenoh] in the server file, or --allow-unauthenticated"),
        "{stderr}"
    );
    assert!(out.stdout.is_empty(), "it never listened");

    // The flag, or the file's setting: it starts, and says what that means.
    for how in ["--allow-unauthenticated", "the file"] {
        let all = format!("tcp/0.0.0.0:{}", ilc_tests::free_port());
        let toml = dir.path().join("open.toml");
        std::fs::write(
            &toml,
            format!("state_dir = \"{state}\"\n[zenoh]\nlisten = [\"{all}\"]\nallow_unauthenticated = true\n"),
        )
        .unwrap();
        let args = match how {
            "the file" => vec!["--config", toml.to_str().unwrap()],
            flag => vec!["--listen", &all, "--state-dir", state, flag],
        };
        let log = dir.path().join("stderr.txt");
        let server = spawn_logged("ilc-server", &args, &log);
        server
            .wait_for_line(&format!("ilc-server listening on {all}"), WAIT)
            .unwrap_or_else(|e| panic!("{how}: {e}: {}", read(&log)));
        let stderr = read(&log);
        assert!(
            stderr.contains(&format!("listens on {all} without authentication"))
                && stderr.contains(RISK),
            "{how}: {stderr}"
        );
        assert!(server.terminate(WAIT).unwrap().success());
    }

    // Loopback is not checked, and not warned about.
    let log = dir.path().join("loopback.txt");
    let lo = format!("tcp/127.0.0.1:{}", ilc_tests::free_port());
    let server = spawn_logged("ilc-server", &["--listen", &lo, "--state-dir", state], &log);
    server
        .wait_for_line("ilc-server listening on", WAIT)
        .unwrap();
    assert!(
        !read(&log).contains("without authentication"),
        "{}",
        read(&log)
    );
}

#[test]
fn a_router_open_beyond_loopback_without_authentication_refuses_to_start_unless_allowed() {
    let dir = tempfile::tempdir().unwrap();
    let all = format!("tcp/0.0.0.0:{}", ilc_tests::free_port());
    let mut router = Command::new(binary("ilc-router"));
    router.args(["--listen", &all]);
    let out = run(router, WAIT).unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains(&format!("listens on {all} without authentication"))
            && stderr.contains(RISK)
            && stderr.contains("accept the risk with --allow-unauthenticated"),
        "{stderr}"
    );

    let log = dir.path().join("stderr.txt");
    let router = spawn_logged(
        "ilc-router",
        &["--listen", &all, "--allow-unauthenticated"],
        &log,
    );
    router
        .wait_for_line(&format!("ilc-router listening on {all}"), WAIT)
        .unwrap_or_else(|e| panic!("{e}: {}", read(&log)));
    assert!(read(&log).contains(RISK), "{}", read(&log));

    let log = dir.path().join("loopback.txt");
    let router = spawn_logged("ilc-router", &["--listen", "tcp/127.0.0.1:0"], &log);
    router
        .wait_for_line("ilc-router listening on", WAIT)
        .unwrap();
    assert!(
        !read(&log).contains("without authentication"),
        "{}",
        read(&log)
    );
}

/// The commands of README.md's `mtls-lab` block, each split into words, comments dropped.
fn readme_lab_commands() -> Vec<Vec<String>> {
    const README: &str = include_str!("../../README.md");
    let marker = "<!-- pinned: mtls-lab -->";
    let after = &README[README.find(marker).expect("README.md pins its mTLS lab") + marker.len()..];
    let block = after
        .split_once("```sh\n")
        .and_then(|(_, b)| b.split_once("```"))
        .expect("a sh block follows the marker")
        .0;
    block
        .lines()
        .filter(|l| !l.trim_start().starts_with('#') && !l.trim().is_empty())
        .map(|l| {
            let command = l.split_once(" #").map_or(l, |(c, _)| c);
            command.split_whitespace().map(str::to_string).collect()
        })
        .collect()
}

#[test]
fn the_readme_mtls_lab_runs_as_printed_and_keeps_its_keys_out_of_git() {
    let dir = tempfile::tempdir().unwrap();
    let git = run(
        {
            let mut git = Command::new("git");
            git.args(["init", "-q"]).current_dir(dir.path());
            git
        },
        WAIT,
    )
    .unwrap();
    assert!(git.status.success(), "git init: {git:?}");
    let commands = readme_lab_commands();
    assert_eq!(commands.len(), 6, "{commands:?}");
    // Port 7447 may be taken here: the README's own way to move the lab.
    let endpoint = format!("tls/localhost:{}", ilc_tests::free_port());
    let mut server = None;
    let mut printed = Vec::new();
    for words in &commands {
        let mut cmd = Command::new(binary(&words[0]));
        cmd.args(&words[1..]).current_dir(dir.path());
        if words[1] == "certs" {
            cmd.args(["--endpoint", &endpoint]);
        }
        if words[0] == "ilc-server" && words[1] != "certs" {
            let started = Proc::spawn(cmd).unwrap();
            started
                .wait_for_line("ilc-server listening on", WAIT)
                .unwrap();
            server = Some(started);
            continue;
        }
        let out = run(cmd, WAIT).unwrap();
        printed.push(ok(&out));
    }
    let [_certs, create, plant, status, reset] = &printed[..] else {
        panic!("{printed:?}")
    };
    assert!(create.contains('x'), "{create}");
    assert!(plant.contains("axis x: trials 1..=20 done"), "{plant}");
    let row = status
        .lines()
        .find(|l| l.starts_with("x "))
        .unwrap_or_else(|| panic!("{status}"));
    assert!(
        row.split_whitespace().any(|w| w == "20") && row.contains("ag-mfiic"),
        "{row}"
    );
    assert!(reset.contains("now in run 2"), "{reset}");
    drop(server);

    let untracked = run(
        {
            let mut git = Command::new("git");
            git.args(["status", "--porcelain", "--untracked-files=all"])
                .current_dir(dir.path());
            git
        },
        WAIT,
    )
    .unwrap();
    let untracked = ok(&untracked);
    assert!(untracked.contains("lab/ca.pem"), "{untracked}");
    assert!(!untracked.contains("-key.pem"), "{untracked}");
}
