//! Trials per second: one plant task per axis, all through one client session.

use std::path::Path;
use std::sync::Arc;
use std::time::Instant;

use ilc_link::Link;
use ilc_proto::InputRequest;
use ilc_server::{Durability, Server};

use crate::in_process::{client_of, server_config};
use crate::trial::{next, report_of};
use crate::Args;

/// `trials` trials on each of `axes` axes of an in-process server; trials per second.
pub async fn throughput(
    args: &Args,
    scratch: &Path,
    durability: Durability,
    axes: usize,
    trials: u64,
) -> anyhow::Result<f64> {
    let (config, _dir) = server_config(scratch, durability, axes, args.n)?;
    let server = Server::start(config).await?;
    let link = Arc::new(client_of(&server.locators()[0]).await?);
    let rate = drive(&link, (0..axes).map(|i| format!("ax{i}")), trials).await?;
    Arc::try_unwrap(link)
        .map_err(|_| anyhow::anyhow!("link still shared"))?
        .close()
        .await?;
    server.shutdown().await?;
    Ok(rate)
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
    let mut input = next(&link, &key, InputRequest { axis }.into()).await?;
    for _ in 0..trials {
        input = next(&link, &key, report_of(&input, 0.9)).await?;
    }
    Ok(())
}
