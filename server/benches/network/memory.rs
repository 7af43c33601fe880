//! The resident memory of a real `ilc-server` process holding many axes, driven from here.

use std::path::Path;
use std::process::Command;
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::bail;
use ilc_proto::{HistoryRequest, Message};
use ilc_tests::measure::{file_mb, proc_io_bytes, proc_status_kb};
use ilc_tests::{axis_toml, Rig};

use crate::in_process::client_of;
use crate::schedstat::Schedstat;
use crate::throughput::drive;
use crate::Args;

pub struct Memory {
    pub loaded_rss_mb: f64,
    pub rss_mb: f64,
    pub hwm_mb: f64,
    pub rate: f64,
    /// CPU time of the server process per trial, and its threads' wait for a CPU.
    pub server_cpu_ms: f64,
    pub server_waiting_ms: f64,
    pub history_records: usize,
    pub store_mb: f64,
    /// Bytes the kernel wrote to storage for the server during the trials, per trial.
    pub written_per_trial: f64,
}

/// The `ilc-server` binary cargo built for this bench: its profile (bench, i.e. release) and
/// its feature set, so running the bench builds nothing more.
const SERVER: &str = env!("CARGO_BIN_EXE_ilc-server");

/// The real `ilc-server` binary with `mem_axes` axes from its file, driven from here.
pub async fn memory(args: &Args, scratch: &Path) -> anyhow::Result<Memory> {
    let axes: String = (0..args.mem_axes)
        .map(|i| axis_toml(&format!("m{i}"), "ag-mfiic", args.n))
        .collect();
    let rig = Rig::new_in(scratch, &axes)?;
    let mut command = Command::new(SERVER);
    command.env("RUST_LOG", "warn");
    let server = rig.start_server_from(command)?;
    let pid = server.child.id();
    let loaded = proc_status_kb(pid, "VmRSS")?;

    let link = Arc::new(client_of(&rig.endpoint()).await?);
    // Plants in waves: the trials in flight at once, apart from the axes held.
    let wave = args.mem_plants.unwrap_or(args.mem_axes).max(1);
    let pid_text = pid.to_string();
    let before = Schedstat::of(&pid_text)?;
    let written_before = proc_io_bytes(pid, "write_bytes")?;
    let start = Instant::now();
    for first in (0..args.mem_axes).step_by(wave) {
        let axes = (first..(first + wave).min(args.mem_axes)).map(|i| format!("m{i}"));
        drive(&link, axes, args.mem_trials).await?;
    }
    let trials = (args.mem_axes as u64 * args.mem_trials) as f64;
    let rate = trials / start.elapsed().as_secs_f64();
    let spent = Schedstat::of(&pid_text)?.since(&before);
    let written = proc_io_bytes(pid, "write_bytes")? - written_before;
    let history = link
        .request(
            &link.keys().history("m0"),
            &HistoryRequest {
                axis: "m0".into(),
                from: 1,
                to: None,
                run: None,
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
    let store_mb = file_mb(&rig.state_dir().join(ilc_server::store::DB_FILE));
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    let status = server.terminate(Duration::from_secs(60))?;
    if !status.success() {
        bail!("ilc-server stopped with {status}");
    }
    let mb = |kb: u64| kb as f64 / 1024.0;
    Ok(Memory {
        loaded_rss_mb: mb(loaded),
        rss_mb: mb(rss),
        hwm_mb: mb(hwm),
        rate,
        server_cpu_ms: spent.cpu_ns as f64 / 1e6 / trials,
        server_waiting_ms: spent.waiting_ns as f64 / 1e6 / trials,
        history_records,
        store_mb,
        written_per_trial: written as f64 / trials,
    })
}
