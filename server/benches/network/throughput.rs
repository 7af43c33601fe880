//! Trials per second: one plant task per axis, all through one client session.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use ilc_link::Link;
use ilc_proto::InputRequest;
use ilc_server::{Durability, Server};

use crate::in_process::{client_of, server_config};
use crate::schedstat::Schedstat;
use crate::trial::{next, report_of};
use crate::Args;

pub struct Throughput {
    pub trials_per_s: f64,
    /// CPU time of this process (server and plants) per trial.
    pub cpu_ms: f64,
    /// Time its threads spent runnable but waiting for a CPU, per trial.
    pub waiting_ms: f64,
}

/// `trials` trials on each of `axes` axes of an in-process server.
pub async fn throughput(
    args: &Args,
    scratch: &Path,
    durability: Durability,
    axes: usize,
    trials: u64,
) -> anyhow::Result<Throughput> {
    let (config, _dir) = server_config(scratch, durability, axes, args.n)?;
    let server = Server::start(config).await?;
    let link = Arc::new(client_of(&server.locators()[0]).await?);
    let before = Schedstat::of("self")?;
    let trials_per_s = drive(&link, (0..axes).map(|i| format!("ax{i}")), trials).await?;
    let spent = Schedstat::of("self")?.since(&before);
    let per_trial = |ns: u64| ns as f64 / 1e6 / (axes as u64 * trials) as f64;
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    server.shutdown().await?;
    Ok(Throughput {
        trials_per_s,
        cpu_ms: per_trial(spent.cpu_ns),
        waiting_ms: per_trial(spent.waiting_ns),
    })
}

/// Runs `trials` trials on every axis concurrently; trials per second.
pub async fn drive(
    link: &Arc<Link>,
    axes: impl Iterator<Item = String>,
    trials: u64,
) -> anyhow::Result<f64> {
    let start = Instant::now();
    let plants: Vec<_> = axes
        .map(|axis| tokio::spawn(plant(link.clone(), axis, trials)))
        .collect();
    let count = plants.len() as u64;
    for p in plants {
        p.await??;
    }
    Ok((count * trials) as f64 / start.elapsed().as_secs_f64())
}

async fn plant(link: Arc<Link>, axis: String, trials: u64) -> anyhow::Result<()> {
    let key = link.keys().trial(&axis);
    let mut input = next(&link, &key, InputRequest { axis, task: None }.into()).await?;
    for _ in 0..trials {
        input = next(&link, &key, report_of(&input, 0.9)).await?;
    }
    Ok(())
}
