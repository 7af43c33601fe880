//! Harness for the multi-process tests: builds and starts the real binaries on loopback.

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Output, Stdio};
use std::sync::mpsc;
use std::sync::OnceLock;
use std::time::Duration;

use anyhow::{bail, Context, Result};

pub mod browser;
pub mod http;
pub mod measure;
pub mod python_env;

/// Path of a workspace binary, built (once per test process) as `cargo test --workspace`
/// builds it: the packages' own integration tests make cargo build their binaries, and asking
/// for exactly that build keeps the feature set, so under `cargo test --workspace` this is a
/// no-op instead of a second build of every dependency.
///
/// The cargo inside runs without the variables cargo sets for a test process
/// ([`outer_cargo`]): ring's build script reruns when `CARGO_MANIFEST_DIR` changes, so with
/// them the inner build rebuilt ring, rustls and all of zenoh, and the next outer build did it
/// again, some 7 minutes each way on two cores.
pub fn binary(name: &str) -> PathBuf {
    static BUILT: OnceLock<PathBuf> = OnceLock::new();
    let dir = BUILT.get_or_init(|| {
        let status = outer_cargo()
            .args(["test", "--workspace", "--no-run", "--quiet"])
            .current_dir(workspace_root())
            .status()
            .expect("cargo build of the binaries could not start");
        assert!(status.success(), "building the binaries failed");
        target_dir().join("debug")
    });
    dir.join(name)
}

/// `cargo` with the environment of the cargo that started this test, not the variables it
/// set for the test itself (the package's `CARGO_MANIFEST_DIR`, `CARGO_PKG_*`, …), which
/// build scripts may watch.
pub fn outer_cargo() -> Command {
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let mut cmd = Command::new(cargo);
    for (key, _) in std::env::vars_os() {
        let Some(key) = key.to_str() else { continue };
        let set_for_the_test = matches!(
            key,
            "CARGO_MANIFEST_DIR"
                | "CARGO_MANIFEST_PATH"
                | "CARGO_CRATE_NAME"
                | "CARGO_BIN_NAME"
                | "CARGO_PRIMARY_PACKAGE"
                | "CARGO_TARGET_TMPDIR"
                | "CARGO_RUSTC_CURRENT_DIR"
                | "OUT_DIR"
        ) || key.starts_with("CARGO_PKG_")
            || key.starts_with("CARGO_BIN_EXE_");
        if set_for_the_test {
            cmd.env_remove(key);
        }
    }
    cmd
}

pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .unwrap()
        .to_path_buf()
}

pub fn target_dir() -> PathBuf {
    std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("target"))
}

/// A loopback TCP port that was free a moment ago.
pub fn free_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("no free loopback port")
}

/// A child process that is killed when dropped, so a failing test leaves nothing behind.
pub struct Proc {
    pub child: Child,
    lines: mpsc::Receiver<String>,
}

impl Proc {
    /// Starts `cmd` with stdout captured line by line; stderr goes to the test's stderr.
    pub fn spawn(mut cmd: Command) -> Result<Proc> {
        let mut child = cmd
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting {cmd:?}"))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let (tx, lines) = mpsc::channel();
        std::thread::spawn(move || {
            for line in BufReader::new(stdout).lines().map_while(|l| l.ok()) {
                if tx.send(line).is_err() {
                    break;
                }
            }
        });
        Ok(Proc { child, lines })
    }

    /// Waits for a stdout line containing `needle` and returns it.
    pub fn wait_for_line(&self, needle: &str, timeout: Duration) -> Result<String> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.lines.recv_timeout(left) {
                Ok(line) if line.contains(needle) => return Ok(line),
                Ok(_) => continue,
                Err(_) => bail!("no line containing `{needle}` within {timeout:?}"),
            }
        }
    }

    /// Waits for the process to exit on its own.
    pub fn wait(mut self, timeout: Duration) -> Result<std::process::ExitStatus> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            if let Some(status) = self.child.try_wait()? {
                return Ok(status);
            }
            if std::time::Instant::now() > deadline {
                bail!("process still running after {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(20));
        }
    }

    /// SIGTERM, as an operator stopping it would, then waits for the exit.
    pub fn terminate(self, timeout: Duration) -> Result<std::process::ExitStatus> {
        let pid = self.child.id().to_string();
        let sent = Command::new("kill").args(["-TERM", &pid]).status()?;
        if !sent.success() {
            bail!("kill -TERM {pid} failed: {sent}");
        }
        self.wait(timeout)
    }

    /// SIGKILL, as a crash would.
    pub fn kill(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.kill();
    }
}

/// Runs a command to completion with a time limit, returning its output.
pub fn run(mut cmd: Command, timeout: Duration) -> Result<Output> {
    let child = cmd
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .stdin(Stdio::null())
        .spawn()
        .with_context(|| format!("starting {cmd:?}"))?;
    let pid = child.id();
    let (tx, rx) = mpsc::channel();
    std::thread::spawn(move || {
        let _ = tx.send(child.wait_with_output());
    });
    match rx.recv_timeout(timeout) {
        Ok(out) => Ok(out?),
        Err(_) => {
            let _ = Command::new("kill").args(["-9", &pid.to_string()]).status();
            bail!("{cmd:?} did not finish within {timeout:?}")
        }
    }
}

/// A server on a free loopback port with its own state directory, for one test.
pub struct Rig {
    pub dir: tempfile::TempDir,
    /// The server's listen port; 0 for a server behind a router, which listens nowhere.
    pub port: u16,
    /// Where plants and clients of this rig connect: the server itself, or its router.
    pub connect: String,
    /// The stdout line that says the server is up: it listens, or (behind a router, as a
    /// client) it is connected.
    ready: &'static str,
}

impl Rig {
    /// Writes a server configuration with the given `[[axis]]` tables.
    pub fn new(axes_toml: &str) -> Result<Rig> {
        Rig::new_in(&std::env::temp_dir(), axes_toml)
    }

    /// [`Rig::new`] with the state directory under `parent`, for a store on a chosen disk.
    pub fn new_in(parent: &Path, axes_toml: &str) -> Result<Rig> {
        let dir = tempfile::tempdir_in(parent)?;
        let port = free_port();
        let config = format!(
            "namespace = \"ilc\"\nstate_dir = \"{state}\"\n\n[zenoh]\nmode = \"peer\"\nlisten = [\"{endpoint}\"]\n\n{axes_toml}",
            state = dir.path().join("state").display(),
            endpoint = endpoint(port),
        );
        std::fs::write(dir.path().join("server.toml"), config)?;
        Ok(Rig {
            dir,
            port,
            connect: endpoint(port),
            ready: "ilc-server listening on",
        })
    }

    /// A server named `name`, a Zenoh client of the router at `router`, where this rig's
    /// plants and clients connect too (README.md: servers behind routers are clients).
    pub fn behind(router: &str, name: &str, axes_toml: &str) -> Result<Rig> {
        let dir = tempfile::tempdir()?;
        let config = format!(
            "namespace = \"ilc\"\nname = \"{name}\"\nstate_dir = \"{state}\"\n\n[zenoh]\n\
             mode = \"client\"\nconnect = [\"{router}\"]\n\n{axes_toml}",
            state = dir.path().join("state").display(),
        );
        std::fs::write(dir.path().join("server.toml"), config)?;
        Ok(Rig {
            dir,
            port: 0,
            connect: router.to_string(),
            ready: "ilc-server connected to",
        })
    }

    pub fn endpoint(&self) -> String {
        endpoint(self.port)
    }

    /// Starts `ilc-server` and waits until it listens.
    pub fn start_server(&self) -> Result<Proc> {
        self.start_server_from(Command::new(binary("ilc-server")))
    }

    /// [`Rig::start_server`] for a given `ilc-server` command: another build of it (a
    /// benchmark's release binary, say), or one with its own environment.
    pub fn start_server_from(&self, mut server: Command) -> Result<Proc> {
        server
            .arg("--config")
            .arg(self.dir.path().join("server.toml"));
        let server = Proc::spawn(server)?;
        server.wait_for_line(self.ready, Duration::from_secs(30))?;
        Ok(server)
    }

    /// The server's `state_dir`, as this rig's configuration gives it.
    pub fn state_dir(&self) -> PathBuf {
        self.dir.path().join("state")
    }

    /// An `ilc-plant-sim` (or other binary) command already pointed at this server (or at
    /// its router).
    pub fn command(&self, binary_name: &str, args: &[&str]) -> Command {
        let mut cmd = Command::new(binary(binary_name));
        cmd.args(args).args(["--connect", &self.connect]);
        cmd
    }

    /// Runs `ilc-client ARGS` and returns its stdout; fails on a non-zero exit.
    pub fn client(&self, args: &[&str]) -> Result<String> {
        let out = run(self.command("ilc-client", args), Duration::from_secs(30))?;
        if !out.status.success() {
            bail!(
                "ilc-client {args:?} failed: {}",
                String::from_utf8_lossy(&out.stderr)
            );
        }
        Ok(String::from_utf8(out.stdout)?)
    }

    /// The status of one axis as JSON.
    pub fn status(&self, axis: &str) -> Result<serde_json::Value> {
        let out = self.client(&["status", "--json", "--axis", axis])?;
        let all: serde_json::Value = serde_json::from_str(&out)?;
        all.as_array()
            .and_then(|a| a.first().cloned())
            .with_context(|| format!("no status for axis {axis} in {out}"))
    }

    /// The per-trial history of one axis: (iteration, e_rms, e_rms_noise_free).
    pub fn history(&self, axis: &str) -> Result<Vec<(u64, f64, Option<f64>)>> {
        let out = self.client(&["history", "--axis", axis, "--csv"])?;
        let mut reader = csv::Reader::from_reader(out.as_bytes());
        let mut rows = Vec::new();
        for record in reader.records() {
            let record = record?;
            let clean = record.get(2).filter(|s| !s.is_empty());
            rows.push((
                record[0].parse()?,
                record[1].parse()?,
                clean.map(str::parse).transpose()?,
            ));
        }
        Ok(rows)
    }

    /// Polls until the axis has completed `trials` trials.
    pub fn wait_for_iteration(&self, axis: &str, trials: u64, timeout: Duration) -> Result<()> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let done = self.status(axis)?["iteration"].as_u64().unwrap_or(0);
            if done >= trials {
                return Ok(());
            }
            if std::time::Instant::now() > deadline {
                bail!("axis {axis} at trial {done}, not {trials}, after {timeout:?}");
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }
}

/// An `ilc-router` on a free loopback port, for the servers, plants and clients of one test.
pub struct Router {
    pub proc: Proc,
    pub endpoint: String,
}

impl Router {
    /// Starts `ilc-router` and waits until it listens.
    pub fn start() -> Result<Router> {
        let endpoint = endpoint(free_port());
        let mut cmd = Command::new(binary("ilc-router"));
        cmd.args(["--listen", &endpoint]);
        let proc = Proc::spawn(cmd)?;
        proc.wait_for_line("ilc-router listening on", Duration::from_secs(30))?;
        Ok(Router { proc, endpoint })
    }
}

pub fn endpoint(port: u16) -> String {
    format!("tcp/127.0.0.1:{port}")
}

/// An `[[axis]]` table: `law` (a preset name) tracking a 0–100 Hz chirp of `n` samples at 1 kHz.
pub fn axis_toml(id: &str, law: &str, n: usize) -> String {
    format!(
        "[[axis]]\nid = \"{id}\"\nlaw = \"{law}\"\nreference = {{ kind = \"chirp\", amplitude = 1.0, \
         f0 = 0.0, f1 = 100.0, n = {n}, sample_period = 0.001 }}\n\n"
    )
}
