//! Headless Chromium driven over WebDriver, for tests of what a person sees in a browser (the
//! dashboard of `ilc-client dashboard`): Debian's `chromium` and `chromium-driver`, a
//! chromedriver of the test's own on a free loopback port, and a [`fantoccini`] session on it.
//!
//! [`ready`] installs the two packages where they are missing and the test runs as root with
//! apt-get at hand (as CI and the project's machines do), so that `cargo test --workspace`
//! runs the browser tests on a fresh machine by itself, the way [`crate::python_env`] makes its
//! own virtual environment; anywhere else it fails with the packages to install.
//!
//! Each [`Browser`] has its own chromedriver, in a process group of its own, and its own
//! profile directory, so tests run side by side; dropping it kills the group, chromedriver
//! and the Chromium it started, before the profile is removed.

use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use fantoccini::wd::WebDriverCompatibleCommand;
use fantoccini::{Client, ClientBuilder};
use hyper_util::client::legacy::connect::HttpConnector;
use serde_json::{json, Value};

/// Debian's `chromium`: a launcher script for /usr/lib/chromium/chromium.
pub const CHROMIUM: &str = "/usr/bin/chromium";
/// Debian's `chromium-driver`, of the same build as [`CHROMIUM`].
pub const CHROMEDRIVER: &str = "/usr/bin/chromedriver";
/// The Debian packages that hold them.
pub const PACKAGES: [&str; 2] = ["chromium", "chromium-driver"];

/// Most a fresh install may take (some 100 MB of packages).
const INSTALL_TIMEOUT: Duration = Duration::from_secs(900);
/// Most chromedriver may take to answer its /status.
const DRIVER_TIMEOUT: Duration = Duration::from_secs(20);
/// Most one /status request may take.
const STATUS_TIMEOUT: Duration = Duration::from_secs(2);

/// Chromium's flags. Headless without a sandbox (tests run as root, and in containers that
/// have no user namespaces), no GPU, and nothing that reaches off the machine by itself
/// (QUIC, background fetches, component updates, sync), so a page talks only to loopback.
const CHROMIUM_ARGS: [&str; 9] = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--window-size=1400,1000",
];

/// Checks that [`CHROMIUM`] and [`CHROMEDRIVER`] are there, installing [`PACKAGES`] first
/// where they are not and this runs as root with apt-get (once per test process).
pub fn ready() -> Result<()> {
    static READY: OnceLock<std::result::Result<(), String>> = OnceLock::new();
    READY
        .get_or_init(|| ensure().map_err(|e| format!("{e:#}")))
        .clone()
        .map_err(|e| anyhow!(e))
}

fn installed() -> bool {
    Path::new(CHROMIUM).exists() && Path::new(CHROMEDRIVER).exists()
}

fn ensure() -> Result<()> {
    if installed() {
        return Ok(());
    }
    let packages = PACKAGES.join(" ");
    if !is_root() || !Path::new("/usr/bin/apt-get").exists() {
        bail!(
            "the browser tests need {CHROMIUM} and {CHROMEDRIVER}: install Debian's \
             packages `{packages}` (apt-get install {packages}), as root"
        );
    }
    let apt = |args: &[&str]| {
        let mut cmd = Command::new("apt-get");
        // Wait for another apt or dpkg (an unattended upgrade) instead of failing at once.
        cmd.args(["-o", "DPkg::Lock::Timeout=300"])
            .args(args)
            .env("DEBIAN_FRONTEND", "noninteractive");
        cmd
    };
    step(apt(&["update", "-qq"]), "apt-get update")?;
    let mut install = vec!["install", "-y", "-qq"];
    install.extend(PACKAGES);
    step(apt(&install), &format!("apt-get install {packages}"))?;
    if !installed() {
        bail!("apt-get installed `{packages}`, but {CHROMIUM} or {CHROMEDRIVER} is still missing");
    }
    Ok(())
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .is_ok_and(|out| String::from_utf8_lossy(&out.stdout).trim() == "0")
}

fn step(cmd: Command, what: &str) -> Result<()> {
    let out = crate::run(cmd, INSTALL_TIMEOUT).with_context(|| what.to_string())?;
    if !out.status.success() {
        bail!(
            "{what} failed ({}):\n{}{}",
            out.status,
            String::from_utf8_lossy(&out.stdout),
            String::from_utf8_lossy(&out.stderr)
        );
    }
    Ok(())
}

/// A headless Chromium with its own chromedriver and profile, for one test.
pub struct Browser {
    client: Client,
    driver: Child,
    /// Chromium's `--user-data-dir`, and chromedriver's log (`chromedriver.log`).
    profile: tempfile::TempDir,
}

impl Browser {
    /// Starts chromedriver on a free loopback port and opens a session in a fresh profile.
    /// Needs a tokio runtime (fantoccini runs the session as a task on it), either flavour.
    pub async fn start() -> Result<Browser> {
        // The install, the process start and the wait for /status block: not on a worker.
        let (driver, port, profile) = tokio::task::spawn_blocking(|| {
            ready()?;
            start_driver()
        })
        .await??;
        let mut capabilities = serde_json::Map::new();
        let mut args: Vec<String> = CHROMIUM_ARGS.iter().map(|a| a.to_string()).collect();
        args.push(format!("--user-data-dir={}", profile.path().display()));
        capabilities.insert(
            "goog:chromeOptions".into(),
            json!({ "binary": CHROMIUM, "args": args }),
        );
        // Chromedriver keeps the console's messages only when asked to.
        capabilities.insert("goog:loggingPrefs".into(), json!({ "browser": "ALL" }));
        let connected = ClientBuilder::new(HttpConnector::new())
            .capabilities(capabilities)
            .connect(&format!("http://127.0.0.1:{port}"))
            .await;
        let mut browser = Browser {
            client: match connected {
                Ok(client) => client,
                Err(e) => {
                    let log = log_tail(&profile.path().join("chromedriver.log"));
                    kill_group(driver);
                    bail!("opening a Chromium session on chromedriver: {e}\n{log}");
                }
            },
            driver,
            profile,
        };
        if let Some(status) = browser.driver.try_wait()? {
            bail!("chromedriver exited ({status}) right after the session opened");
        }
        Ok(browser)
    }

    /// The WebDriver session, for navigation, finding elements, running scripts.
    pub fn client(&self) -> &Client {
        &self.client
    }

    /// The console messages of level error (chromedriver's SEVERE: `console.error`, uncaught
    /// exceptions, failed loads) logged since the previous call, or since the start:
    /// chromedriver hands each entry out once. Each reads like
    /// `http://127.0.0.1:PORT/page.html 12:16 "boom"` (where, then the arguments: strings
    /// JSON-quoted, an object as `Object`), `… 0:110 Uncaught Error: …`, or
    /// `http://…/favicon.ico - Failed to load resource: the server responded with a status of
    /// 404 (Not Found)`: Chromium asks every page's server for /favicon.ico unless the page
    /// names an icon (`<link rel="icon" href="data:,">` names none).
    pub async fn console_errors(&self) -> Result<Vec<String>> {
        let entries = self
            .client
            .issue_cmd(SessionPost {
                path: "se/log",
                body: json!({ "type": "browser" }),
            })
            .await
            .context("reading the browser's console log")?;
        let entries = entries
            .as_array()
            .with_context(|| format!("the browser log is no list: {entries}"))?;
        Ok(entries
            .iter()
            .filter(|entry| entry["level"] == "SEVERE")
            .map(|entry| match &entry["message"] {
                Value::String(message) => message.clone(),
                other => other.to_string(),
            })
            .collect())
    }

    /// Runs the DevTools protocol command `method` with `params` on the page (chromedriver's
    /// `goog/cdp/execute`) and returns its result, e.g. `Performance.getMetrics`.
    pub async fn devtools(&self, method: &str, params: Value) -> Result<Value> {
        let reply = self
            .client
            .issue_cmd(SessionPost {
                path: "goog/cdp/execute",
                body: json!({ "cmd": method, "params": params }),
            })
            .await
            .with_context(|| format!("DevTools command {method}"))?;
        Ok(reply)
    }

    /// Saves a PNG of the page's viewport at `path`: 1400×857, the 1400×1000 window less
    /// the browser's frame, which headless Chromium still counts.
    pub async fn screenshot(&self, path: impl AsRef<Path>) -> Result<()> {
        let path = path.as_ref();
        let png = self
            .client
            .screenshot()
            .await
            .context("taking a screenshot")?;
        std::fs::write(path, png).with_context(|| format!("writing {}", path.display()))
    }

    /// Ends the session (chromedriver closes Chromium), then stops chromedriver. Dropping a
    /// `Browser` stops both too, by killing them.
    pub async fn close(self) -> Result<()> {
        self.client
            .clone()
            .close()
            .await
            .context("closing the WebDriver session")
    }

    /// Chromium's profile directory, with chromedriver's log `chromedriver.log` in it.
    pub fn profile_dir(&self) -> PathBuf {
        self.profile.path().to_path_buf()
    }
}

impl Drop for Browser {
    fn drop(&mut self) {
        // The whole group: chromedriver, Chromium and its helpers; then the profile goes.
        let pgid = self.driver.id();
        let _ = Command::new("kill")
            .args(["-KILL", "--", &format!("-{pgid}")])
            .status();
        let _ = self.driver.kill();
        let _ = self.driver.wait();
    }
}

/// Kills a chromedriver's process group and reaps it, for a start that failed half-way.
fn kill_group(mut driver: Child) {
    let _ = Command::new("kill")
        .args(["-KILL", "--", &format!("-{}", driver.id())])
        .status();
    let _ = driver.kill();
    let _ = driver.wait();
}

/// Chromedriver on a free loopback port, answering /status: (process, port, profile).
fn start_driver() -> Result<(Child, u16, tempfile::TempDir)> {
    let profile = tempfile::Builder::new().prefix("ilc-chromium-").tempdir()?;
    let log = profile.path().join("chromedriver.log");
    let mut last_error = None;
    // The port was free a moment ago; another process may take it first, so try a few.
    for _ in 0..3 {
        let port = crate::free_port();
        let mut cmd = Command::new(CHROMEDRIVER);
        cmd.arg(format!("--port={port}"))
            .arg(format!("--log-path={}", log.display()))
            .stdin(Stdio::null())
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            // Its own group, so that Drop kills Chromium with it.
            .process_group(0);
        let mut driver = cmd
            .spawn()
            .with_context(|| format!("starting {CHROMEDRIVER}"))?;
        match wait_for_status(&mut driver, port) {
            Ok(()) => return Ok((driver, port, profile)),
            Err(e) => {
                kill_group(driver);
                last_error = Some(e);
            }
        }
    }
    let e = last_error.expect("three tries");
    Err(e.context(format!("chromedriver did not start\n{}", log_tail(&log))))
}

/// Polls chromedriver's `GET /status` until it says it is ready.
fn wait_for_status(driver: &mut Child, port: u16) -> Result<()> {
    let deadline = Instant::now() + DRIVER_TIMEOUT;
    loop {
        if let Some(status) = driver.try_wait()? {
            bail!("chromedriver on port {port} exited ({status})");
        }
        let addr = format!("127.0.0.1:{port}");
        if let Ok((status, body)) = crate::http::request(&addr, "GET", "/status", STATUS_TIMEOUT) {
            let ready = serde_json::from_str::<Value>(&body)
                .is_ok_and(|reply| reply["value"]["ready"] == true);
            if status == 200 && ready {
                return Ok(());
            }
        }
        if Instant::now() > deadline {
            bail!("chromedriver on port {port} not ready within {DRIVER_TIMEOUT:?}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// The last lines of chromedriver's log, for an error message.
fn log_tail(log: &Path) -> String {
    let text = std::fs::read_to_string(log).unwrap_or_default();
    let lines: Vec<&str> = text.lines().collect();
    let tail = lines[lines.len().saturating_sub(30)..].join("\n");
    format!("chromedriver's log ({}):\n{tail}", log.display())
}

/// A chromedriver command of its own (not in WebDriver): a POST of `body` to
/// `session/{id}/{path}`. `se/log` reads the console log, `goog/cdp/execute` runs a DevTools
/// protocol command.
#[derive(Debug)]
struct SessionPost {
    path: &'static str,
    body: Value,
}

impl WebDriverCompatibleCommand for SessionPost {
    fn endpoint(
        &self,
        base_url: &url::Url,
        session_id: Option<&str>,
    ) -> Result<url::Url, url::ParseError> {
        let session = session_id.unwrap_or_default();
        base_url.join(&format!("session/{session}/{}", self.path))
    }

    fn method_and_body(&self, _request_url: &url::Url) -> (http::Method, Option<String>) {
        (http::Method::POST, Some(self.body.to_string()))
    }
}
