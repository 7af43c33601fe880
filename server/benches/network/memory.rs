//! The resident memory of a real `ilc-server` process holding many axes, driven from here.

use std::io::{BufRead, BufReader, Write as _};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::Arc;
use std::time::Duration;

use anyhow::{bail, Context};
use ilc_proto::{HistoryRequest, Message};

use crate::in_process::client_of;
use crate::throughput::drive;
use crate::Args;

pub struct Memory {
    pub loaded_rss_mb: f64,
    pub rss_mb: f64,
    pub hwm_mb: f64,
    pub rate: f64,
    pub history_records: usize,
    pub store_mb: f64,
}

/// The real `ilc-server` binary with `mem_axes` axes from its file, driven from here.
pub async fn memory(args: &Args, scratch: &Path) -> anyhow::Result<Memory> {
    let binary = server_binary()?;
    let dir = tempfile::tempdir_in(scratch)?;
    let port = std::net::TcpListener::bind("127.0.0.1:0")?
        .local_addr()?
        .port();
    let mut toml = format!(
        "namespace = \"ilc\"\nstate_dir = \"{}\"\n\n[zenoh]\nmode = \"peer\"\n\
         listen = [\"tcp/127.0.0.1:{port}\"]\n",
        dir.path().join("state").display()
    );
    for i in 0..args.mem_axes {
        toml.push_str(&format!(
            "\n[[axis]]\nid = \"m{i}\"\nlaw = \"ag-mfiic\"\nreference = {{ kind = \"chirp\", \
             amplitude = 1.0, f0 = 0.0, f1 = 100.0, n = {}, sample_period = 0.001 }}\n",
            args.n
        ));
    }
    let config = dir.path().join("server.toml");
    std::fs::write(&config, toml)?;
    let mut server = ServerProcess::start(&binary, &config)?;
    let pid = server.child.id();
    let loaded = proc_status_kb(pid, "VmRSS")?;

    let link = Arc::new(client_of(&format!("tcp/127.0.0.1:{port}")).await?);
    let rate = drive(
        &link,
        (0..args.mem_axes).map(|i| format!("m{i}")),
        args.mem_trials,
    )
    .await?;
    let history = link
        .request(
            &link.keys().history("m0"),
            &HistoryRequest {
                axis: "m0".into(),
                from: 1,
                to: None,
            }
            .into(),
        )
        .await?;
    let history_records = match history {
        Message::History(h) => h.records.len(),
        other => bail!("expected History, got {}", other.name()),
    };
    // Let the server drop what the finished queries held before reading its memory.
    tokio::time::sleep(Duration::from_millis(500)).await;
    let rss = proc_status_kb(pid, "VmRSS")?;
    let hwm = proc_status_kb(pid, "VmHWM")?;
    let store_mb = std::fs::metadata(dir.path().join("state").join(ilc_server::store::DB_FILE))
        .map_or(0.0, |m| m.len() as f64 / 1e6);
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    server.stop()?;
    let mb = |kb: u64| kb as f64 / 1024.0;
    Ok(Memory {
        loaded_rss_mb: mb(loaded),
        rss_mb: mb(rss),
        hwm_mb: mb(hwm),
        rate,
        history_records,
        store_mb,
    })
}

/// `target/release/ilc-server`, built now so it matches this source.
fn server_binary() -> anyhow::Result<PathBuf> {
    let manifest = Path::new(env!("CARGO_MANIFEST_DIR"));
    let target = std::env::var_os("CARGO_TARGET_DIR")
        .map(PathBuf::from)
        .unwrap_or_else(|| manifest.parent().expect("a workspace").join("target"));
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    eprintln!("building the ilc-server binary (release) for the memory run");
    let status = Command::new(&cargo)
        .args([
            "build",
            "--release",
            "-p",
            "ilc-server",
            "--bin",
            "ilc-server",
        ])
        .current_dir(manifest)
        .status()
        .with_context(|| format!("running {cargo} build"))?;
    let binary = target.join("release").join("ilc-server");
    if !status.success() || !binary.exists() {
        bail!(
            "no ilc-server binary at {}; build it with `cargo build --release -p ilc-server` \
             or pass --skip-memory",
            binary.display()
        );
    }
    Ok(binary)
}

/// A server child process, killed if the bench fails half-way.
struct ServerProcess {
    child: Child,
}

impl ServerProcess {
    fn start(binary: &Path, config: &Path) -> anyhow::Result<ServerProcess> {
        let mut child = Command::new(binary)
            .arg("--config")
            .arg(config)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit())
            .stdin(Stdio::null())
            .spawn()
            .with_context(|| format!("starting {}", binary.display()))?;
        let stdout = child.stdout.take().expect("piped stdout");
        let mut process = ServerProcess { child };
        let mut lines = BufReader::new(stdout).lines();
        loop {
            match lines.next() {
                Some(Ok(line)) if line.contains("ilc-server listening on") => break,
                Some(Ok(_)) => continue,
                _ => {
                    let status = process.child.wait()?;
                    bail!("ilc-server exited ({status}) before listening");
                }
            }
        }
        std::thread::spawn(move || lines.for_each(drop));
        Ok(process)
    }

    /// SIGTERM, then wait for the clean shutdown.
    fn stop(&mut self) -> anyhow::Result<()> {
        Command::new("kill")
            .args(["-TERM", &self.child.id().to_string()])
            .status()?;
        let status = self.child.wait()?;
        std::io::stdout().flush()?;
        if !status.success() {
            bail!("ilc-server stopped with {status}");
        }
        Ok(())
    }
}

impl Drop for ServerProcess {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
            let _ = self.child.wait();
        }
    }
}

fn proc_status_kb(pid: u32, field: &str) -> anyhow::Result<u64> {
    let status = std::fs::read_to_string(format!("/proc/{pid}/status"))?;
    status
        .lines()
        .find_map(|l| l.strip_prefix(field)?.strip_prefix(':'))
        .and_then(|v| v.split_whitespace().next()?.parse().ok())
        .with_context(|| format!("no {field} in /proc/{pid}/status"))
}
